//! The daemon end to end, in process: `Server::start` on `127.0.0.1:0` with its
//! directories in a temporary directory, driven over real TCP by the tiny HTTP/1.1
//! client of `common` (mini-redis style).
//!
//! - a program session streams its points over SSE, and its live report is the replay
//!   of the recording it wrote; `/recordings` lists the file and serves its report
//!   from the store's cache;
//! - an interactive session captures nothing until commands are posted, then one point
//!   per command at the posted targets;
//! - every error status (400, 401, 404, 405, 409, 413, 422) with its JSON body;
//! - `/metrics` and `/healthz`;
//! - `Server::shutdown` stops running sessions (recordings complete) within the
//!   configured timeout, also when a connection never finishes its request;
//! - regressions of the bugs found while writing these tests (named after them).
//!
//! The daemon's timers on tokio's paused clock (flush cadence, shutdown timeout) are
//! in tests/daemon_pause.rs; the shutdown timeout is also tested here on the real
//! clock, with a short timeout.

mod common;

use common::{
    assert_error, config, get, metric, post, post_empty, request, start, wait_for, Resp, Sse,
};
use serde_json::{json, Value};
use stagecal::config::Config;
use stagecal::daemon::Server;
use stagecal::format::info::info;
use stagecal::pipeline::replay::replay_file;
use stagecal::report::{Report, RunReport};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(20);
/// The pace of short program sessions: 25 s of data in half a second. Faster is not
/// safer: the live pacing drops a read that is more than 2 s of data late (the device
/// FIFO), which at speed 200 is 10 ms of wall time on a loaded machine.
const QUICK: f64 = 50.0;

/// A program session of `paper-resolution-x` (21 points over 25 s of data).
fn program(speed: f64, seed: u64) -> Value {
    json!({
        "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": speed,
                   "seed": seed, "sample_rate_hz": 2048},
        "record": true
    })
}

fn interactive(speed: f64, seed: u64) -> Value {
    json!({
        "kind": "interactive",
        "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": speed,
                   "seed": seed, "sample_rate_hz": 2048},
        "record": true
    })
}

async fn create(addr: SocketAddr, body: &Value) -> Value {
    let r = post(addr, "/api/v1/sessions", body).await;
    assert_eq!(r.status, 201, "create: {}", r.text());
    let v = r.json();
    assert_eq!(v["state"], "running", "{v}");
    v
}

fn id_of(v: &Value) -> String {
    v["id"].as_str().expect("an id").to_string()
}

async fn session(addr: SocketAddr, id: &str) -> Value {
    let r = get(addr, &format!("/api/v1/sessions/{id}")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    r.json()
}

/// Polls the session until it is no longer running; returns its view.
async fn wait_ended(addr: SocketAddr, id: &str) -> Value {
    wait_for("the session to end", LONG, || async {
        let v = session(addr, id).await;
        (v["state"] != "running").then_some(v)
    })
    .await
}

/// Waits until the daemon has persisted and analyzed a session's recording (the
/// finisher's last step); returns the run row's `analyzed_ns`.
async fn wait_analyzed(server: &Server, name: &str) -> u64 {
    let store = server.app.store.clone();
    let name = name.to_string();
    wait_for("the recording's analysis in the store", LONG, || {
        let (store, name) = (store.clone(), name.clone());
        async move { store.get_run(&name).unwrap().map(|r| r.analyzed_ns) }
    })
    .await
}

fn live_run(view: &Value) -> RunReport {
    let report: Report =
        serde_json::from_value(view["report"].clone()).expect("the view's report is report v1");
    assert_eq!(report.runs.len(), 1);
    report.runs.into_iter().next().unwrap()
}

fn recording_path(config: &Config, view: &Value) -> (String, PathBuf) {
    let name = view["recording"].as_str().expect("a recording").to_string();
    let path = config.daemon.recordings_dir.join(&name);
    (name, path)
}

/// The runs agree where the analysis is concerned: the recording string, points and
/// statistics (and everything else, which is computed from them).
fn assert_same_run(live: &RunReport, replayed: &RunReport, what: &str) {
    assert_eq!(live.recording, replayed.recording, "{what}: recording");
    assert_eq!(live.points, replayed.points, "{what}: points");
    assert_eq!(live.stats, replayed.stats, "{what}: stats");
    assert_eq!(live, replayed, "{what}: the whole run");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn program_session_streams_points_and_its_report_is_the_replay_of_its_recording() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;

    let created = create(addr, &program(50.0, 3)).await;
    let id = id_of(&created);
    assert_eq!(created["kind"], "program");
    assert_eq!(created["record"], true);
    assert_eq!(created["progress"]["planned"], 21);
    let (name, path) = recording_path(&cfg, &created);
    assert!(name.ends_with(".mcap") && !name.contains('/'), "{name}");

    // Follow it: a `session` event first, then points and progress, then `state`.
    let mut sse = Sse::open(addr, &format!("/api/v1/sessions/{id}/events")).await;
    assert_eq!(sse.status, 200);
    assert!(
        sse.headers
            .iter()
            .any(|(k, v)| k.eq_ignore_ascii_case("content-type")
                && v.starts_with("text/event-stream"))
    );
    let first = sse.next(LONG).await.expect("a first event");
    assert_eq!(first.event, "session");
    let first = first.json();
    assert_eq!(first["id"], id.as_str());
    let points_before = first["progress"]["points"].as_u64().unwrap();
    let mut points = Vec::new();
    let mut progress = 0;
    let mut state = None;
    while let Some(ev) = sse.next(LONG).await {
        let v = ev.json();
        assert_eq!(v["type"], ev.event.as_str(), "{v}");
        match ev.event.as_str() {
            "point" => points.push(
                serde_json::from_value::<stagecal::model::Point>(v["point"].clone()).unwrap(),
            ),
            "progress" => {
                progress += 1;
                assert!(v["progress"]["samples"].as_u64().unwrap() > 0);
            }
            "warning" => assert!(v["message"].is_string()),
            "state" => {
                state = Some(v["state"].as_str().unwrap().to_string());
            }
            other => panic!("unexpected event {other:?}: {v}"),
        }
        if state.is_some() {
            // The stream ends after the state event.
            assert!(
                sse.next(LONG).await.is_none(),
                "the stream ends after `state`"
            );
            break;
        }
    }
    assert_eq!(state.as_deref(), Some("finished"));
    assert!(!points.is_empty(), "points arrive over SSE");
    assert!(progress > 0, "progress events arrive");

    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "finished", "{view}");
    assert!(view["error"].is_null());
    let live = live_run(&view);
    assert_eq!(view["progress"]["points"], live.points.len());
    if view["progress"]["dropped_samples"] == 0 {
        assert_eq!(live.points.len(), 21);
    } else {
        // The machine was too slow for the pace: reads were lost, as a real DAQ loses
        // them; the comparisons below hold all the same.
        println!("reads dropped at speed {QUICK}: {}", view["progress"]);
    }
    // What SSE delivered is the run's points from where the follower joined.
    let (n, m) = (live.points.len(), points.len());
    assert!(
        n - m <= points_before as usize,
        "{n} points, {m} over SSE, {points_before} before"
    );
    assert_eq!(
        points[..],
        live.points[n - m..],
        "SSE points are the report's"
    );

    // The live report is the replay of the recording the daemon wrote.
    assert!(info(&path).unwrap().complete);
    let replayed = replay_file(&path, &cfg.capture, &|_| {}).unwrap();
    assert_eq!(replayed.recording, path.display().to_string());
    assert_same_run(&live, &replayed, "live vs replay");

    // `/recordings` lists it as complete.
    let r = get(addr, "/api/v1/recordings").await;
    assert_eq!(r.status, 200);
    let list = r.json();
    let entry = list["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == name.as_str())
        .unwrap_or_else(|| panic!("{name} listed in {list}"))
        .clone();
    assert_eq!(entry["complete"], true);
    assert_eq!(entry["bytes"], std::fs::metadata(&path).unwrap().len());

    // Its report: the same run, from the store's cache (the finisher analyzed it).
    let analyzed = wait_analyzed(&server, &name).await;
    let url = format!("/api/v1/recordings/{name}/report");
    let r1 = get(addr, &url).await;
    assert_eq!(r1.status, 200, "{}", r1.text());
    let report: Report = serde_json::from_slice(&r1.body).unwrap();
    assert_eq!(report.runs.len(), 1);
    assert_same_run(&report.runs[0], &replayed, "/recordings report vs replay");
    let r2 = get(addr, &url).await;
    assert_eq!(r2.status, 200);
    assert_eq!(r1.body, r2.body, "the second report is the same");
    let row = server.app.store.get_run(&name).unwrap().unwrap();
    assert_eq!(
        row.analyzed_ns, analyzed,
        "both reports were served from the cache"
    );

    // The stored session holds the same result.
    let stored = server.app.store.get_session(&id).unwrap().unwrap();
    assert_eq!(stored.state, "finished");
    let stored: Report = serde_json::from_str(stored.report_json.as_deref().unwrap()).unwrap();
    assert_same_run(&stored.runs[0], &replayed, "stored vs replay");

    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interactive_session_captures_one_point_per_posted_command() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;

    let created = create(addr, &interactive(10.0, 5)).await;
    let id = id_of(&created);
    assert_eq!(created["kind"], "interactive");
    assert!(created["progress"]["planned"].is_null());
    let (_, path) = recording_path(&cfg, &created);

    // Data flows, nothing is captured: nobody turned the screw.
    wait_for("samples", LONG, || async {
        let v = session(addr, &id).await;
        (v["progress"]["elapsed_s"].as_f64().unwrap() > 2.0).then_some(())
    })
    .await;
    let v = session(addr, &id).await;
    assert_eq!(v["state"], "running");
    assert_eq!(v["progress"]["points"], 0, "{v}");
    assert!(v["progress"]["samples"].as_u64().unwrap() > 0);

    let targets = [10.0, 20.0, 30.0, 40.0];
    let url = format!("/api/v1/sessions/{id}/commands");
    for (i, t) in targets.iter().enumerate() {
        let r = post(
            addr,
            &url,
            &json!({"axis": "x", "target_deg": t, "direction": "up"}),
        )
        .await;
        assert_eq!(r.status, 202, "{}", r.text());
        let c = r.json();
        // The target goes through µm and back: equal to rounding.
        let got = c["command"]["target_deg"].as_f64().unwrap();
        assert!((got - t).abs() < 1e-9, "target_deg {got} for {t}");
        assert_eq!(c["command"]["axis"], "x");
        assert_eq!(c["command"]["direction"], "up");
        assert_eq!(c["command"]["command_id"], i as u64);
        wait_for("the command's point", LONG, || async {
            let v = session(addr, &id).await;
            (v["progress"]["points"].as_u64().unwrap() == i as u64 + 1).then_some(())
        })
        .await;
    }

    let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let v = r.json();
    assert_eq!(v["state"], "stopped");
    assert_eq!(session(addr, &id).await["state"], "stopped");
    assert_eq!(
        server.app.store.get_session(&id).unwrap().unwrap().state,
        "stopped"
    );

    // The recording is complete and its points are the posted targets.
    assert!(info(&path).unwrap().complete);
    let replayed = replay_file(&path, &cfg.capture, &|_| {}).unwrap();
    assert_eq!(
        replayed.points.len(),
        targets.len(),
        "{:?}",
        replayed.stats.warnings
    );
    for (p, t) in replayed.points.iter().zip(targets) {
        let want = (t - targets[0]) / 360.0 * 200.0;
        assert!(
            (p.commanded_input_um - want).abs() < 1e-9,
            "commanded {} want {want}",
            p.commanded_input_um
        );
        // The twin's input sensor sees the screw's move (within a micrometre).
        assert!(
            (p.input_um - want).abs() < 1.0,
            "input {} want {want}",
            p.input_um
        );
    }
    assert_same_run(&live_run(&v), &replayed, "interactive live vs replay");

    // It is over: no more commands, no second stop.
    let r = post(addr, &url, &json!({"axis": "x", "target_deg": 50.0})).await;
    assert_error(&r, 409, "command to a stopped session");
    let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
    assert_error(&r, 409, "stop of a stopped session");

    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_request_has_its_status_and_a_json_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.max_sessions = 2;
    cfg.daemon.max_body_bytes = 1024;
    let server = start(&cfg).await;
    let addr = server.addr;
    let raw = |method: &'static str, path: &'static str, body: &'static [u8]| async move {
        request(addr, method, path, &[], Some(body)).await
    };

    // 400: not JSON, truncated JSON, no body; a recording name that is not one.
    assert_error(
        &raw("POST", "/api/v1/sessions", b"not json").await,
        400,
        "malformed",
    );
    assert_error(
        &raw("POST", "/api/v1/sessions", b"{\"source\":").await,
        400,
        "truncated",
    );
    assert_error(
        &post_empty(addr, "/api/v1/sessions").await,
        400,
        "empty body",
    );
    for bad in [
        "..%2Fetc%2Fpasswd",
        "x.txt",
        ".hidden.mcap",
        "a%20b.mcap",
        "..mcap",
    ] {
        let r = get(addr, &format!("/api/v1/recordings/{bad}/report")).await;
        assert_error(&r, 400, bad);
    }

    // 404: unknown session, route, recording.
    for (method, path) in [
        ("GET", "/api/v1/sessions/nope"),
        ("GET", "/api/v1/sessions/nope/events"),
        ("POST", "/api/v1/sessions/nope/stop"),
        ("GET", "/nope"),
        ("GET", "/api/v2/sessions"),
        ("GET", "/api/v1/recordings/none.mcap/report"),
    ] {
        let r = request(addr, method, path, &[], None).await;
        assert_error(&r, 404, path);
    }
    // Unknown session before a bad body.
    let r = raw("POST", "/api/v1/sessions/nope/commands", b"{").await;
    assert_error(&r, 404, "commands to an unknown session");
    // 405 is JSON too.
    let r = get(addr, "/api/v1/sessions/nope/stop").await;
    assert_error(&r, 405, "GET of a POST route");

    // 413: a body over max_body_bytes.
    let big = json!({"source": {"kind": "sim"}, "pad": "x".repeat(2000)});
    assert_error(
        &post(addr, "/api/v1/sessions", &big).await,
        413,
        "body too large",
    );

    // 422: well-formed, but not a session this daemon can run.
    let bad_sources = [
        json!({"source": {"kind": "sim", "preset": "paper-z"}}),
        json!({"source": {"kind": "sim", "speed": 0}}),
        json!({"source": {"kind": "sim", "speed": -1}}),
        json!({"source": {"kind": "sim", "speed": 1e9}}),
        json!({"source": {"kind": "sim", "speed": "fast"}}),
        json!({"source": {"kind": "sim", "seed": -3}}),
        json!({"source": {"kind": "sim"}, "record": "yes"}),
        json!({"source": {"kind": "sim", "colour": "red"}}),
        json!({"source": {"kind": "sim"}, "colour": "red"}),
        json!({"source": {"kind": "daq"}}),
        json!({"source": {"kind": "sim", "sample_rate_hz": 10}}),
        json!({"source": {"kind": "sim", "targets_um": []}}),
        json!({"kind": "batch", "source": {"kind": "sim"}}),
        json!({"record": true}),
        json!([1, 2, 3]),
        json!({"kind": 1, "source": {"kind": "sim"}}),
        json!({"source": {"kind": "sim", "axis": 1}}),
    ];
    for b in &bad_sources {
        assert_error(
            &post(addr, "/api/v1/sessions", b).await,
            422,
            &b.to_string(),
        );
    }
    assert_eq!(
        server.app.store.list_sessions().unwrap().len(),
        0,
        "no rejected request made a session"
    );

    // A quick program session: when it is over, it cannot take a stop or a command.
    let quick = create(addr, &program(QUICK, 1)).await;
    let quick_id = id_of(&quick);
    assert_eq!(wait_ended(addr, &quick_id).await["state"], "finished");
    let r = post_empty(addr, &format!("/api/v1/sessions/{quick_id}/stop")).await;
    assert_error(&r, 409, "stop of a finished session");
    let cmd = json!({"axis": "x", "target_deg": 10});
    let r = post(addr, &format!("/api/v1/sessions/{quick_id}/commands"), &cmd).await;
    assert_error(&r, 409, "command to a finished program session");

    // Two running sessions: a slow program and an interactive one.
    let prog = id_of(&create(addr, &program(1.0, 2)).await);
    let inter = id_of(&create(addr, &interactive(1.0, 2)).await);
    let r = post(addr, &format!("/api/v1/sessions/{prog}/commands"), &cmd).await;
    assert_error(&r, 409, "command to a program session");
    let r = post(addr, "/api/v1/sessions", &program(1.0, 3)).await;
    assert_error(&r, 409, "more sessions than max_sessions");
    // Commands of the wrong shape or axis to the interactive session.
    let url = format!("/api/v1/sessions/{inter}/commands");
    for (body, status) in [
        (json!({"axis": "y", "target_deg": 10}), 422),
        (json!({"axis": "q", "target_deg": 10}), 422),
        (json!({"axis": 0, "target_deg": 10}), 422),
        (json!({"axis": "x", "target_deg": 10, "direction": 1}), 422),
        (json!({"axis": "x", "target_deg": "ten"}), 422),
        (json!({"axis": "x", "target_deg": 1e6}), 422),
        (
            json!({"axis": "x", "target_deg": 10, "direction": "sideways"}),
            422,
        ),
        (json!({"axis": "x", "target_deg": 10, "speed": 3}), 422),
        (json!({"axis": "x"}), 422),
    ] {
        assert_error(&post(addr, &url, &body).await, status, &body.to_string());
    }
    let r = request(addr, "POST", &url, &[], Some(b"{]")).await;
    assert_error(&r, 400, "malformed command");
    assert_error(&post_empty(addr, &url).await, 400, "empty command");
    // Following a session that is not running in this daemon: 409 (stored, not live)
    // is covered by the restart test of daemon_process; here a live one streams.
    let r = get(addr, "/api/v1/sessions").await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["sessions"].as_array().unwrap().len(), 3);

    assert_eq!(server.shutdown().await.unwrap(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_mutating_requests_need_it_and_reads_do_not() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.auth_token = Some("s3cret-token".into());
    let server = start(&cfg).await;
    let addr = server.addr;
    let body = serde_json::to_vec(&program(QUICK, 1)).unwrap();

    for (what, headers) in [
        ("no Authorization", vec![]),
        ("a wrong token", vec![("Authorization", "Bearer nope")]),
        (
            "a longer token",
            vec![("Authorization", "Bearer s3cret-token2")],
        ),
        (
            "another scheme",
            vec![("Authorization", "Basic s3cret-token")],
        ),
        ("no scheme", vec![("Authorization", "s3cret-token")]),
    ] {
        let r = request(addr, "POST", "/api/v1/sessions", &headers, Some(&body)).await;
        assert_error(&r, 401, what);
        let r = request(addr, "POST", "/api/v1/sessions/x/stop", &headers, None).await;
        assert_error(&r, 401, what);
    }
    assert!(server.app.store.list_sessions().unwrap().is_empty());
    // Reads need no token.
    assert_eq!(get(addr, "/api/v1/sessions").await.status, 200);
    assert_eq!(get(addr, "/api/v1/recordings").await.status, 200);
    assert_eq!(get(addr, "/healthz").await.status, 200);
    assert_error(
        &get(addr, "/api/v1/sessions/nope").await,
        404,
        "read of an unknown id",
    );
    // The right token works.
    let auth = [("Authorization", "Bearer s3cret-token")];
    let r = request(addr, "POST", "/api/v1/sessions", &auth, Some(&body)).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = id_of(&r.json());
    assert_eq!(wait_ended(addr, &id).await["state"], "finished");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_sessions_samples_points_and_requests() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;

    let r = get(addr, "/healthz").await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["status"], "ok");
    assert_eq!(r.json()["version"], env!("CARGO_PKG_VERSION"));

    let scrape = || async move {
        let r = get(addr, "/metrics").await;
        assert_eq!(r.status, 200);
        assert!(
            r.header("content-type")
                .is_some_and(|v| v.starts_with("text/plain; version=0.0.4")),
            "{:?}",
            r.header("content-type")
        );
        r.text()
    };
    let m = scrape().await;
    for state in ["running", "finished", "stopped", "interrupted", "failed"] {
        assert_eq!(
            metric(&m, &format!("stagecal_sessions{{state=\"{state}\"}}")),
            Some(0.0)
        );
    }
    assert_eq!(metric(&m, "stagecal_samples_ingested_total"), Some(0.0));
    assert_eq!(metric(&m, "stagecal_points_captured_total"), Some(0.0));
    assert!(m.contains("# TYPE stagecal_samples_ingested_total counter"));

    // A program session to its end.
    let done = id_of(&create(addr, &program(QUICK, 4)).await);
    let view = wait_ended(addr, &done).await;
    assert_eq!(view["state"], "finished");
    let (name, _) = recording_path(&cfg, &view);
    wait_analyzed(&server, &name).await;
    let samples_done = view["progress"]["samples"].as_u64().unwrap() as f64;
    let points_done = view["progress"]["points"].as_u64().unwrap() as f64;
    let dropped_done = view["progress"]["dropped_samples"].as_u64().unwrap() as f64;
    assert!(samples_done > 0.0);
    assert_eq!(points_done, live_run(&view).points.len() as f64);
    // An interactive session, running, then stopped.
    let inter = id_of(&create(addr, &interactive(10.0, 4)).await);
    wait_for("samples of the interactive session", LONG, || async {
        let v = session(addr, &inter).await;
        (v["progress"]["samples"].as_u64().unwrap() > 0).then_some(())
    })
    .await;
    let m = scrape().await;
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"running\"}"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"finished\"}"),
        Some(1.0),
        "{m}"
    );
    assert!(
        metric(&m, "stagecal_samples_ingested_total").unwrap() > samples_done,
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_points_captured_total"),
        Some(points_done),
        "{m}"
    );
    let r = post_empty(addr, &format!("/api/v1/sessions/{inter}/stop")).await;
    assert_eq!(r.status, 200);
    let samples_inter = r.json()["progress"]["samples"].as_u64().unwrap() as f64;
    let dropped_inter = r.json()["progress"]["dropped_samples"].as_u64().unwrap() as f64;
    // Some errors to count.
    assert_eq!(get(addr, "/nope").await.status, 404);
    assert_eq!(get(addr, "/api/v1/sessions/nope").await.status, 404);

    let m = scrape().await;
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"running\"}"),
        Some(0.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"finished\"}"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"stopped\"}"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_samples_ingested_total"),
        Some(samples_done + samples_inter),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_points_captured_total"),
        Some(points_done),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_samples_dropped_total"),
        Some(dropped_done + dropped_inter),
        "{m}"
    );
    assert!(
        metric(&m, "stagecal_recorder_bytes_total").unwrap() > 0.0,
        "{m}"
    );
    let http = |route: &str, status: u16| {
        metric(
            &m,
            &format!("stagecal_http_requests_total{{route=\"{route}\",status=\"{status}\"}}"),
        )
    };
    assert_eq!(http("/api/v1/sessions", 201), Some(2.0), "{m}");
    assert_eq!(http("/api/v1/sessions/{id}/stop", 200), Some(1.0), "{m}");
    assert_eq!(http("/api/v1/sessions/{id}", 404), Some(1.0), "{m}");
    assert_eq!(http("(unmatched)", 404), Some(1.0), "{m}");
    assert_eq!(http("/healthz", 200), Some(1.0), "{m}");
    assert!(http("/api/v1/sessions/{id}", 200).unwrap() >= 2.0, "{m}");
    // This scrape is counted after it is rendered: two before it.
    assert_eq!(http("/metrics", 200), Some(2.0), "{m}");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_stops_a_running_session_and_completes_its_recording() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.shutdown_timeout_s = 5.0;
    let server = start(&cfg).await;
    let addr = server.addr;
    let app = server.app.clone();

    let created = create(addr, &program(1.0, 6)).await;
    let id = id_of(&created);
    let (_, path) = recording_path(&cfg, &created);
    let mut sse = Sse::open(addr, &format!("/api/v1/sessions/{id}/events")).await;
    assert_eq!(sse.next(LONG).await.unwrap().event, "session");
    wait_for("samples", LONG, || async {
        let v = session(addr, &id).await;
        (v["progress"]["elapsed_s"].as_f64().unwrap() > 0.5).then_some(())
    })
    .await;

    let t = Instant::now();
    let stopped = server.shutdown().await.unwrap();
    let took = t.elapsed();
    assert_eq!(stopped, 1);
    assert!(
        took < Duration::from_secs_f64(cfg.daemon.shutdown_timeout_s),
        "{took:?}"
    );
    println!("Server::shutdown with one running session took {took:?}");

    let view = app.get(&id).unwrap();
    assert_eq!(view.state, "stopped");
    assert_eq!(
        app.store.get_session(&id).unwrap().unwrap().state,
        "stopped"
    );
    assert!(info(&path).unwrap().complete, "the recording is complete");
    // The follower saw the end, then the stream closed.
    let mut last = None;
    while let Some(ev) = sse.next(LONG).await {
        last = Some(ev);
    }
    let last = last.expect("events before the end");
    assert_eq!(last.event, "state");
    assert_eq!(last.json()["state"], "stopped");
    // And the port is closed.
    assert!(tokio::net::TcpStream::connect(addr).await.is_err());
}

/// The timeout path of `Server::shutdown`, on the real clock: a client that never
/// finishes its request body keeps its connection in flight, so the graceful shutdown
/// of the HTTP server can only end by the timeout; the session is still stopped and
/// its recording complete, and the whole shutdown stays within the timeout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_gives_up_on_a_stalled_connection_at_the_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.shutdown_timeout_s = 1.0;
    let server = start(&cfg).await;
    let addr = server.addr;
    let app = server.app.clone();
    let created = create(addr, &program(1.0, 7)).await;
    let id = id_of(&created);
    let (_, path) = recording_path(&cfg, &created);

    let stalled = common::stalled(addr).await;
    tokio::time::sleep(Duration::from_millis(300)).await;

    let t = Instant::now();
    let stopped = server.shutdown().await.unwrap();
    let took = t.elapsed();
    println!("Server::shutdown with a stalled connection took {took:?}");
    assert_eq!(stopped, 1);
    assert!(
        took >= Duration::from_millis(900),
        "the timeout path was taken: {took:?}"
    );
    assert!(
        took < Duration::from_secs_f64(cfg.daemon.shutdown_timeout_s + 0.25),
        "within the timeout: {took:?}"
    );
    assert_eq!(app.get(&id).unwrap().state, "stopped");
    assert!(info(&path).unwrap().complete);
    drop(stalled);
}

// ---- regressions of bugs found while writing these tests ----

/// Following a session that has already ended used to hang: the stream subscribed
/// after the `state` event had been sent and then waited for events that never come.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_of_an_ended_session_end_with_its_state() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let id = id_of(&create(addr, &program(QUICK, 8)).await);
    assert_eq!(wait_ended(addr, &id).await["state"], "finished");

    let mut sse = Sse::open(addr, &format!("/api/v1/sessions/{id}/events")).await;
    assert_eq!(sse.status, 200);
    let first = sse.next(Duration::from_secs(5)).await.unwrap();
    assert_eq!(first.event, "session");
    assert_eq!(first.json()["state"], "finished");
    let ev = sse
        .next(Duration::from_secs(5))
        .await
        .expect("a state event");
    assert_eq!(ev.event, "state");
    assert_eq!(ev.json()["state"], "finished");
    assert!(
        sse.next(Duration::from_secs(5)).await.is_none(),
        "then the end"
    );
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// `/recordings/{name}/report` (and the finisher's and recovery's analyses) used the
/// default capture parameters instead of the daemon's `[capture]`, so its report
/// disagreed with the live report of the same session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recording_reports_use_the_configured_capture() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.capture.window_s = 0.12;
    cfg.capture.dwell_s = 0.1;
    let server = start(&cfg).await;
    let addr = server.addr;
    let view = create(addr, &program(QUICK, 9)).await;
    let id = id_of(&view);
    let view = wait_ended(addr, &id).await;
    let (name, path) = recording_path(&cfg, &view);
    let live = live_run(&view);
    let replayed = replay_file(&path, &cfg.capture, &|_| {}).unwrap();
    assert_same_run(
        &live,
        &replayed,
        "live vs replay with the configured capture",
    );
    let default = replay_file(&path, &Default::default(), &|_| {}).unwrap();
    assert_ne!(
        default.points, replayed.points,
        "the capture settings matter"
    );
    wait_analyzed(&server, &name).await;
    let r = get(addr, &format!("/api/v1/recordings/{name}/report")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let report: Report = serde_json::from_slice(&r.body).unwrap();
    assert_same_run(&report.runs[0], &replayed, "/recordings report vs live");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// `max_sessions` was checked and the session inserted without a lock in between,
/// so concurrent requests could all pass the check.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_creates_respect_max_sessions() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.max_sessions = 2;
    let server = start(&cfg).await;
    let addr = server.addr;
    let tasks: Vec<_> = (0..8)
        .map(|i| {
            tokio::spawn(async move { post(addr, "/api/v1/sessions", &interactive(1.0, i)).await })
        })
        .collect();
    let mut statuses = Vec::new();
    for t in tasks {
        let r: Resp = t.await.unwrap();
        if r.status != 201 {
            assert_error(&r, 409, "a create over max_sessions");
        }
        statuses.push(r.status);
    }
    statuses.sort();
    assert_eq!(statuses, [201, 201, 409, 409, 409, 409, 409, 409]);
    assert_eq!(server.shutdown().await.unwrap(), 2);
}

/// A recording that cannot be recovered (an empty or foreign `.mcap`, as a kill in the
/// first instants of a session leaves) used to stop the daemon from starting at all.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unrecoverable_recording_does_not_prevent_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    std::fs::create_dir_all(&cfg.daemon.recordings_dir).unwrap();
    std::fs::write(cfg.daemon.recordings_dir.join("empty.mcap"), b"").unwrap();
    std::fs::write(
        cfg.daemon.recordings_dir.join("junk.mcap"),
        b"not an mcap file",
    )
    .unwrap();
    {
        // Sessions that were running, recording to these files, when the daemon died.
        let store = stagecal::store::Store::open(&cfg.daemon.data_dir).unwrap();
        for (id, recording) in [
            ("killed-early", "junk.mcap"),
            ("killed-at-once", "empty.mcap"),
        ] {
            store
                .insert_session(&stagecal::store::SessionRow {
                    id: id.into(),
                    kind: "program".into(),
                    state: "running".into(),
                    source_json: "{}".into(),
                    record: true,
                    recording: Some(recording.into()),
                    created_ns: 1,
                    updated_ns: 1,
                    report_json: None,
                    error: None,
                })
                .unwrap();
        }
    }
    let server = start(&cfg).await;
    let addr = server.addr;
    // The foreign file is left as it was; its session says why.
    let v = session(addr, "killed-early").await;
    assert_eq!(v["state"], "interrupted", "{v}");
    assert!(v["report"].is_null(), "{v}");
    let error = v["error"].as_str().unwrap();
    assert!(error.contains("could not be recovered"), "{error}");
    assert_eq!(
        std::fs::read(cfg.daemon.recordings_dir.join("junk.mcap")).unwrap(),
        b"not an mcap file"
    );
    // The empty one is left untouched too (it used to be overwritten with an empty
    // MCAP and called recovered).
    let v = session(addr, "killed-at-once").await;
    assert_eq!(v["state"], "interrupted", "{v}");
    assert!(v["report"].is_null(), "{v}");
    let error = v["error"].as_str().unwrap();
    assert!(error.contains("left untouched"), "{error}");
    assert_eq!(
        std::fs::read(cfg.daemon.recordings_dir.join("empty.mcap")).unwrap(),
        b""
    );
    let list = get(addr, "/api/v1/recordings").await.json();
    let names: Vec<_> = list["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["name"].as_str().unwrap().to_string(),
                e["complete"].clone(),
            )
        })
        .collect();
    assert_eq!(
        names,
        [
            ("empty.mcap".to_string(), Value::Bool(false)),
            ("junk.mcap".to_string(), Value::Bool(false))
        ]
    );
    for name in ["empty.mcap", "junk.mcap"] {
        let r = get(addr, &format!("/api/v1/recordings/{name}/report")).await;
        assert_error(&r, 422, name);
    }
    // And the daemon works.
    let id = id_of(&create(addr, &program(QUICK, 10)).await);
    assert_eq!(wait_ended(addr, &id).await["state"], "finished");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// The counters summed the samples of running sessions and added those of an ended
/// session only when the finisher had stored it, so between the two they dipped (a
/// Prometheus counter must never decrease). Scrapes across a session's end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_counters_never_decrease_across_a_session_end() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let view = create(addr, &program(QUICK, 11)).await;
    let (name, _) = recording_path(&cfg, &view);
    let names = [
        "stagecal_samples_ingested_total",
        "stagecal_points_captured_total",
        "stagecal_samples_dropped_total",
        "stagecal_viewer_events_dropped_total",
        "stagecal_recorder_bytes_total",
    ];
    let mut last = [0.0; 5];
    let mut scrapes = 0;
    loop {
        let analyzed = server.app.store.get_run(&name).unwrap().is_some();
        let m = get(addr, "/metrics").await.text();
        scrapes += 1;
        for (i, n) in names.iter().enumerate() {
            let v = metric(&m, n).unwrap();
            assert!(
                v >= last[i],
                "{n} went from {} to {v} (scrape {scrapes})",
                last[i]
            );
            last[i] = v;
        }
        if analyzed {
            break;
        }
    }
    assert!(
        last[0] > 0.0 && last[4] > 0.0,
        "{last:?} after {scrapes} scrapes"
    );
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// A session could be started while `stop_all` ran: it was never told to stop, so the
/// shutdown waited for it until the timeout and the process then left its recording
/// unfinished.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_session_starts_once_stop_all_began() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let id = id_of(&create(addr, &interactive(1.0, 12)).await);
    assert_eq!(server.app.stop_all().await, 1);
    assert_eq!(session(addr, &id).await["state"], "stopped");
    let r = post(addr, "/api/v1/sessions", &program(QUICK, 12)).await;
    assert_error(&r, 409, "a session after stop_all");
    assert_eq!(server.app.store.list_sessions().unwrap().len(), 1);
    assert_eq!(server.shutdown().await.unwrap(), 0);
}
