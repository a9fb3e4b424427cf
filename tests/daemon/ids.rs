//! Session ids: one scheme (`YYYY-MM-DDTHHMMSSZ-<program>[-N]`, the scheme of
//! `simulate` and `acquire`), unique across the daemon's restarts, in creation order,
//! and the recordings named after them.

use super::*;
use stagecal::store::SessionRow;

/// `(UTC start to the second, program, N)` of a daemon session id, `N` = 1 without a
/// suffix; panics when the id is not of the scheme.
fn parse_id(id: &str, program: &str) -> (String, u32) {
    let (stamp, rest) = id.split_at(18.min(id.len()));
    let b = stamp.as_bytes();
    let stamp_ok = b.len() == 18
        && b.iter().enumerate().all(|(i, c)| match i {
            4 | 7 => *c == b'-',
            10 => *c == b'T',
            17 => *c == b'Z',
            _ => c.is_ascii_digit(),
        });
    assert!(stamp_ok, "{id:?}: not YYYY-MM-DDTHHMMSSZ-...");
    let rest = rest
        .strip_prefix(&format!("-{program}"))
        .unwrap_or_else(|| panic!("{id:?}: not ...Z-{program}[-N]"));
    let n = match rest {
        "" => 1,
        s => s
            .strip_prefix('-')
            .and_then(|n| n.parse::<u32>().ok())
            .filter(|n| *n >= 2)
            .unwrap_or_else(|| panic!("{id:?}: the suffix is not -N, N >= 2")),
    };
    (stamp.to_string(), n)
}

/// Starts an interactive session and stops it; returns its id, after checking that
/// its recording is `<id>.mcap` and the recording's header carries the id.
async fn one_session(cfg: &Config, addr: SocketAddr, seed: u64) -> String {
    let v = create(addr, &interactive(1.0, seed)).await;
    let id = id_of(&v);
    assert_eq!(v["recording"], format!("{id}.mcap"), "{v}");
    let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let path = cfg.daemon.recordings_dir.join(format!("{id}.mcap"));
    let mut reader = stagecal::format::FrameReader::open(&path).unwrap();
    match reader.next() {
        Some(Ok(stagecal::model::Frame::Session { session, .. })) => {
            assert_eq!(session.session_id, id, "the recording's header")
        }
        other => panic!("{}: no session header first: {other:?}", path.display()),
    }
    id
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_ids_are_unique_across_restarts_and_in_creation_order() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let program = "paper-resolution-x";
    let mut ids = Vec::new();

    let server = start(&cfg).await;
    for seed in 0..3 {
        ids.push(one_session(&cfg, server.addr, seed).await);
    }
    // A refused request takes no id: the next session's suffix follows on.
    let bad = json!({"source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 0}});
    assert_error(
        &post(server.addr, "/api/v1/sessions", &bad).await,
        422,
        "speed 0",
    );
    ids.push(one_session(&cfg, server.addr, 3).await);
    server.shutdown().await.unwrap();

    // The next run: the first run's recordings were moved away (the store still has
    // its sessions), and the ids of the coming seconds are taken: `<base>` in the store
    // (sessions of an earlier run), `<base>-2` to `<base>-10` as recording files (put
    // there by hand). The daemon goes past all of them rather than reuse one.
    for id in &ids {
        std::fs::remove_file(cfg.daemon.recordings_dir.join(format!("{id}.mcap"))).unwrap();
    }
    let server = start(&cfg).await;
    let now = stagecal::clock::now_ns();
    for s in 0..30u64 {
        let base = stagecal::model::session_id(now + s * 1_000_000_000, program);
        for k in 2..=10 {
            let file = cfg.daemon.recordings_dir.join(format!("{base}-{k}.mcap"));
            std::fs::write(&file, b"").unwrap();
        }
        let store = &server.app.store;
        if store.get_session(&base).unwrap().is_some() {
            continue; // a session of the first run, this second
        }
        store
            .insert_session(&SessionRow {
                id: base.clone(),
                kind: "program".into(),
                state: "finished".into(),
                source_json: "{}".into(),
                record: false,
                recording: None,
                created_ns: now,
                updated_ns: now,
                report_json: None,
                error: None,
                operator: None,
                notes: None,
            })
            .unwrap();
    }
    let first_of_run = ids.len();
    for seed in 4..7 {
        ids.push(one_session(&cfg, server.addr, seed).await);
    }
    for id in &ids[first_of_run..] {
        let (_, n) = parse_id(id, program);
        assert!(
            n >= 11,
            "{id}: went past the stored ids and the files (-2 to -10)"
        );
    }
    server.shutdown().await.unwrap();

    eprintln!("IDS {ids:?}");
    let unique: std::collections::BTreeSet<&String> = ids.iter().collect();
    assert_eq!(unique.len(), ids.len(), "ids repeat: {ids:?}");
    let keys: Vec<(String, u32)> = ids.iter().map(|id| parse_id(id, program)).collect();
    for (w, id) in keys.windows(2).zip(ids.windows(2)) {
        assert!(
            w[0] < w[1],
            "not in creation order: {} then {}",
            id[0],
            id[1]
        );
    }
    // No number is skipped: within a second, the suffixes of one run count on from
    // the first free one.
    for w in keys[..first_of_run].windows(2) {
        if w[0].0 == w[1].0 {
            assert_eq!(w[1].1, w[0].1 + 1, "a skipped number: {ids:?}");
        }
    }
}
