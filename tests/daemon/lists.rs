//! The lists, newest first with their dates: `/recordings` by each file's header start
//! (a file without a header by its modification time), with the header's program;
//! `/sessions` by creation; a stored session's view names its recording's program
//! after a restart.

use super::*;
use stagecal::format::RecordingWriter;
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation};

/// Writes a recording of only the twin's `/session` header, started at `started_ns`.
fn header_only(path: &std::path::Path, started_ns: u64) -> stagecal::model::Session {
    let mut c = SimConfig::preset("paper-resolution-x").unwrap();
    c.session.started_ns = started_ns;
    c.session.session_id = format!("s-{started_ns}");
    let first = Simulation::new(c).unwrap().next().unwrap();
    let Frame::Session { session, .. } = &first else {
        panic!("the twin starts with its header")
    };
    let f = std::fs::File::create(path).unwrap();
    let mut w =
        RecordingWriter::new(path.display().to_string(), std::io::BufWriter::new(f)).unwrap();
    w.write_frame(&first).unwrap();
    w.finish().unwrap();
    session.clone()
}

fn mtime_ns(path: &std::path::Path) -> u64 {
    let t = std::fs::metadata(path).unwrap().modified().unwrap();
    t.duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recordings_and_sessions_are_listed_newest_first_with_their_dates() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let recs = cfg.daemon.recordings_dir.clone();
    std::fs::create_dir_all(&recs).unwrap();
    // Name order is not date order.
    let starts = [
        ("b-old.mcap", 1_700_000_000_000_000_000u64),
        ("a-new.mcap", 1_700_000_300_000_000_000),
        ("c-mid.mcap", 1_700_000_100_000_000_000),
    ];
    for (name, t) in starts {
        header_only(&recs.join(name), t);
    }
    // No header: listed by its modification time (now: after all three starts).
    std::fs::write(recs.join("z-junk.mcap"), b"not a recording").unwrap();

    let server = start(&cfg).await;
    let addr = server.addr;
    let list = get(addr, "/api/v1/recordings").await.json();
    let l = list["recordings"].as_array().unwrap();
    let names: Vec<_> = l.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["z-junk.mcap", "a-new.mcap", "c-mid.mcap", "b-old.mcap"],
        "{list}"
    );
    for r in l {
        let name = r["name"].as_str().unwrap();
        assert_eq!(r["modified_ns"], mtime_ns(&recs.join(name)), "{r}");
        match starts.iter().find(|(n, _)| *n == name) {
            Some((_, t)) => {
                assert_eq!(r["started_ns"], *t, "{r}");
                assert_eq!(r["session_id"], format!("s-{t}"), "{r}");
                assert_eq!(r["program"]["name"], "paper-resolution-x", "{r}");
                assert_eq!(r["program"]["planned"]["commands"], 21, "{r}");
            }
            None => {
                assert!(r["started_ns"].is_null() && r["program"].is_null(), "{r}");
                assert_eq!(r["complete"], false, "{r}");
            }
        }
    }

    // Two sessions: the later one first, in both lists.
    let mut ids = Vec::new();
    for seed in [1, 2] {
        let v = create(addr, &program(QUICK, seed)).await;
        let id = id_of(&v);
        wait_for("the session to end", LONG, || async {
            let v = session(addr, &id).await;
            (v["state"] != "running").then_some(())
        })
        .await;
        ids.push(id);
    }
    let sessions = get(addr, "/api/v1/sessions").await.json();
    let order: Vec<_> = sessions["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(order, [ids[1].clone(), ids[0].clone()], "{sessions}");
    let created: Vec<u64> = sessions["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["created_ns"].as_u64().unwrap())
        .collect();
    assert!(created[0] >= created[1], "{created:?}");
    let list = get(addr, "/api/v1/recordings").await.json();
    let first: Vec<_> = list["recordings"].as_array().unwrap()[..2]
        .iter()
        .map(|r| r["name"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        first,
        [format!("{}.mcap", ids[1]), format!("{}.mcap", ids[0])]
    );
    // A twin session's view names its header's program, live and stored.
    let live = session(addr, &ids[0]).await;
    assert_eq!(live["program"]["name"], "paper-resolution-x", "{live}");
    assert_eq!(live["program"]["planned"]["commands"], 21, "{live}");
    server.shutdown().await.unwrap();

    let server = start(&cfg).await;
    let stored = session(server.addr, &ids[0]).await;
    assert!(stored["progress"].is_null(), "from the store: {stored}");
    assert_eq!(stored["program"], live["program"], "{stored}");
    server.shutdown().await.unwrap();
}
