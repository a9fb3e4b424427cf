//! `[assets] file` on the daemon: a twin session names its stage and sensors by the
//! register's serials (into the recording's header), a name the register does not
//! list is a 422 naming the field, an instrument past its due date today a 422 naming
//! it and the date unless `allow_overdue`, and then every report the daemon serves of
//! that run (the session's, the recording's) is budgeted with the certificates and
//! carries the warning. A stream source has no such fields (its producer's header
//! names its set-up).

use super::*;
use chrono::{Days, Utc};

/// A register whose sensor `S-X` was due yesterday and every other instrument in a
/// year (the dates relative to today, so that the test holds on any day).
pub(super) fn register(dir: &std::path::Path) -> PathBuf {
    let today = Utc::now().date_naive();
    let year = today.checked_add_days(Days::new(365)).unwrap();
    let yesterday = today.checked_sub_days(Days::new(1)).unwrap();
    let sensor = |serial: &str, due| {
        format!(
            "[[instrument]]\nserial = \"{serial}\"\nkind = \"ecl202\"\nmodel = \"ECL202\"\n[instrument.certificate]\nnumber = \"C-{serial}\"\nlab = \"L\"\ndate = 2026-01-01\ndue = {due}\nsensitivity_tolerance = 0.002\nlinearity_fs = 0.0005\n"
        )
    };
    let text = format!(
        "[lab]\nname = \"Lab\"\naddress = \"Here\"\n[[stage]]\nid = \"FPS-01\"\nmodel = \"M\"\nserial = \"1\"\nowner = \"O\"\n\
         [[instrument]]\nserial = \"SIM-4432-0001\"\nkind = \"usb4432\"\nmodel = \"NI USB-4432\"\n[instrument.certificate]\nnumber = \"C-DAQ\"\nlab = \"L\"\ndate = 2026-01-01\ndue = {year}\ngain_accuracy = 0.0005\noffset_accuracy_v = 0.0005\n{}{}{}",
        sensor("S-IN", year),
        sensor("S-X", yesterday),
        sensor("S-Y", year),
    ) + &sensor("S-X2", year)
        + &sensor("S-Z", year);
    let p = dir.join("assets.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_name_their_instruments_and_an_overdue_one_is_refused_or_warned_of() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    cfg.assets.file = Some(register(dir.path()));
    let server = start(&cfg).await;
    let addr = server.addr;
    let body = |source: Value| json!({ "source": source });
    let sim = |extra: Value| {
        let mut s = json!({"kind": "sim", "preset": "paper-resolution-x", "speed": 1000, "sample_rate_hz": 2048});
        for (k, v) in extra.as_object().unwrap() {
            s[k] = v.clone();
        }
        s
    };
    let refused = |r: &Resp, field: &str, want: &str| {
        let msg = assert_error_field(r, 422, Some(field), want);
        assert!(msg.contains(want), "{want:?} not in {msg}");
    };
    let post_s = |v: Value| async move { post(addr, "/api/v1/sessions", &v).await };

    let overdue = post_s(body(sim(
        json!({"instruments": {"input": "S-IN", "x": "S-X"}}),
    )))
    .await;
    let yesterday = Utc::now()
        .date_naive()
        .checked_sub_days(Days::new(1))
        .unwrap();
    refused(
        &overdue,
        "source.allow_overdue",
        &format!("instrument S-X is overdue for calibration: its certificate C-S-X was due on {yesterday}"),
    );
    let r = post_s(body(sim(json!({"instruments": {"y": "S-NONE"}})))).await;
    refused(
        &r,
        "source.instruments.y",
        "\"S-NONE\" is not in the asset register",
    );
    let r = post_s(body(sim(json!({"instruments": {"y": "SIM-4432-0001"}})))).await;
    refused(
        &r,
        "source.instruments.y",
        "is a usb4432 in the asset register",
    );
    let r = post_s(body(sim(json!({"stage": "OTHER"})))).await;
    refused(&r, "source.stage", "\"OTHER\" is not in the asset register");
    let r = post_s(body(sim(json!({"instruments": {"aux": "S-Y"}})))).await;
    refused(
        &r,
        "source.instruments.aux",
        "an aux channel is recorded, not measured",
    );
    let r = post_s(body(sim(json!({"instruments": {"x": "a\u{7}b"}})))).await;
    refused(
        &r,
        "source.instruments.x",
        "none of them a control character",
    );
    let r = post_s(body(sim(json!({"instruments": {"x": "S-Y", "y": "S-Y"}})))).await;
    refused(
        &r,
        "source.instruments.x",
        "\"S-Y\" is named for two channels",
    );
    // A stream's producer names its set-up in its own header.
    let r = post_s(body(json!({"kind": "stream", "instruments": {"x": "S-X"}}))).await;
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(
        r.text().contains("does not apply to a stream source"),
        "{}",
        r.text()
    );

    // Allowed: the session runs, and every report of its run says so.
    let r = post_s(body(sim(json!({
        "instruments": {"input": "S-IN", "x": "S-X", "y": "S-Y"},
        "allow_overdue": true
    }))))
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "finished", "{view}");
    assert_eq!(view["source"]["allow_overdue"], true, "{view}");
    // A viewer is told at once, as a `warning` event after the session's own.
    let mut sse = Sse::open(addr, &format!("/api/v1/sessions/{id}/events")).await;
    let names: Vec<(String, String)> = {
        let mut v = Vec::new();
        while let Some(e) = sse.next(LONG).await {
            v.push((e.event.clone(), e.data.clone()));
        }
        v
    };
    assert_eq!(
        names.iter().map(|(e, _)| e.as_str()).collect::<Vec<_>>(),
        ["session", "warning", "state"],
        "{names:?}"
    );
    let warning: Value = serde_json::from_str(&names[1].1).unwrap();
    let said = warning["message"].as_str().unwrap_or_default();
    assert!(
        said.starts_with(
            "instrument S-X is overdue for calibration: its certificate C-S-X was due on"
        ) && said.contains("this session runs with it (source.allow_overdue)"),
        "{warning}"
    );
    let (name, path) = recording_path(&cfg, &view);
    let check = |run: &RunReport, what: &str| {
        assert!(
            run.stats
                .warnings
                .iter()
                .any(|w| w.contains("instrument S-X is overdue for calibration")),
            "{what}: {:?}",
            run.stats.warnings
        );
        let source = &run.uncertainty.as_ref().unwrap().inputs.instruments;
        assert!(
            source.starts_with(
                "certificates C-DAQ (SIM-4432-0001), C-S-IN (S-IN), C-S-X (S-X), C-S-Y (S-Y)"
            ),
            "{what}: {source}"
        );
        let serials: Vec<_> = run
            .identity
            .as_ref()
            .unwrap()
            .sensors
            .iter()
            .map(|s| s.sensor_serial.clone())
            .collect();
        assert_eq!(
            serials,
            [
                Some("S-IN".into()),
                Some("S-X".into()),
                Some("S-Y".into()),
                None
            ],
            "{what}"
        );
    };
    check(&live_run(&view), "the session's report");
    wait_analyzed(&server, &name).await;
    let r = get(addr, &format!("/api/v1/recordings/{name}/report")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let report: Report = serde_json::from_slice(&r.body).unwrap();
    check(&report.runs[0], "the recording's report");
    // The header itself, as a replay reads it.
    let run = replay_file(&path, &cfg.capture, &|_| {}).unwrap();
    assert_eq!(
        run.identity.unwrap().sensors[1].sensor_serial.as_deref(),
        Some("S-X")
    );

    // A draft certificate of stored runs: refused for that run (its z sensor is not
    // named), made for one that names all four, each in date.
    let cert = |b: Value| async move { post(addr, "/api/v1/certificates", &b).await };
    let r = cert(json!({"recordings": [name.clone()], "number": "D-1"})).await;
    let msg = assert_error_field(&r, 422, Some("recordings"), "the z sensor unnamed");
    assert!(msg.contains("names no serial for the z sensor"), "{msg}");
    let r = post_s(body(sim(json!({
        "instruments": {"input": "S-IN", "x": "S-X2", "y": "S-Y", "z": "S-Z"}
    }))))
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let view = wait_ended(addr, r.json()["id"].as_str().unwrap()).await;
    let (good, good_path) = recording_path(&cfg, &view);
    wait_analyzed(&server, &good).await;
    let today = chrono::Local::now().date_naive().to_string();
    let r = cert(json!({"recordings": [good.clone()], "number": "D/2", "issued": today})).await;
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("application/pdf"));
    assert_eq!(
        r.header("content-disposition"),
        Some("attachment; filename=\"D_2.pdf\"")
    );
    assert!(r.body.starts_with(b"%PDF-"));
    assert!(r.body.windows(5).any(|w| w == b"DRAFT"), "a draft says so");
    let stated = stagecal::certificate::verify::read_pdf(&r.body).unwrap();
    let (sha, _) = stagecal::datadir::inputs::sha256_file(&good_path).unwrap();
    assert_eq!(stated.recording_sha256, vec![sha]);
    let embedded: Report = serde_json::from_slice(&stated.report_json).unwrap();
    assert!(embedded.runs[0]
        .uncertainty
        .as_ref()
        .unwrap()
        .inputs
        .instruments
        .starts_with("certificates C-DAQ"));
    for (b, status, field) in [
        (
            json!({"recordings": [good.clone(), good.clone()], "number": "D-3"}),
            422,
            Some("recordings[1]"),
        ),
        (
            json!({"recordings": [], "number": "D-3"}),
            422,
            Some("recordings"),
        ),
        (
            json!({"recordings": [good.clone()], "number": "D 3"}),
            422,
            Some("number"),
        ),
        (
            json!({"recordings": [good.clone()], "number": "D-3", "issued": "2026-02-30"}),
            422,
            Some("issued"),
        ),
        (
            json!({"recordings": [good.clone()], "number": "D-3", "issued": "2000-01-01"}),
            422,
            Some("issued"),
        ),
        (
            json!({"recordings": ["none.mcap"], "number": "D-3"}),
            404,
            None,
        ),
    ] {
        let r = cert(b.clone()).await;
        assert_eq!(r.status, status, "{b}: {}", r.text());
        assert_eq!(
            r.json()["error"]["field"].as_str(),
            field,
            "{b}: {}",
            r.text()
        );
    }
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_without_a_register_makes_no_certificate() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    let server = start(&cfg).await;
    let body = json!({"recordings": ["a.mcap"], "number": "N-1"});
    let r = post(server.addr, "/api/v1/certificates", &body).await;
    let msg = assert_error(&r, 409, "no register");
    assert!(msg.contains("no asset register ([assets] file)"), "{msg}");
    let r = post(
        server.addr,
        "/api/v1/certificates",
        &json!({"recordings": ["a.mcap"]}),
    )
    .await;
    assert_eq!(r.status, 422, "{}", r.text());
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_register_stops_the_daemon_at_start() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("assets.toml");
    std::fs::write(
        &p,
        "[lab]\nname = \"L\"\naddress = \"A\"\n[[instrument]]\nserial = \"S\"\nkind = \"ecl202\"\n",
    )
    .unwrap();
    let text = format!("[assets]\nfile = {:?}\n", p.display().to_string());
    let e = Config::from_toml("s.toml", &text).unwrap_err().to_string();
    assert!(
        e.starts_with("s.toml: [assets] file: asset register "),
        "{e}"
    );
    assert!(e.contains("assets.toml"), "{e}");
    let e = Config::from_toml("s.toml", "[assets]\nfile = \"/nonexistent/assets.toml\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/assets.toml"), "{e}");
    let e = Config::from_toml("s.toml", "[assets]\nfiles = \"x\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("files"), "{e}");
}
