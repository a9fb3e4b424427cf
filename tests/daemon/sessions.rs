//! Sessions end to end: a program session's points over SSE and its report against the
//! replay of its recording, an interactive session's points at the posted targets, the
//! events of an ended session, the configured capture of recording reports, and
//! `max_sessions` under concurrent creates.

use super::*;
use stagecal::analysis::coverage::ShortfallCode;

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
            // The console's live trace (tests/contracts/console.rs checks it).
            "preview" => assert!(v["t_s"].is_number() && v["preview"].is_object()),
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

    // The file itself: its bytes, its size, a download named after it.
    let r = get(addr, &format!("/api/v1/recordings/{name}")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let bytes = std::fs::read(&path).unwrap();
    assert!(r.body == bytes, "the download is the recording's bytes");
    assert_eq!(
        r.header("content-length"),
        Some(bytes.len().to_string().as_str())
    );
    assert_eq!(r.header("content-type"), Some("application/octet-stream"));
    assert_eq!(
        r.header("content-disposition"),
        Some(format!("attachment; filename=\"{name}\"").as_str())
    );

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
    // Its plan is the one upward pass the console guides by: 21 targets.
    assert_eq!(created["progress"]["planned"], 21, "{created}");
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

    // 120° and 30° do not survive µm and back (119.99999999999999°, 29.999999999999996°):
    // the command is echoed as posted.
    let targets = [10.0, 30.0, 120.0, 130.0];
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
        // Exactly the angle posted (the number and its JSON text).
        let got = c["command"]["target_deg"].as_f64().unwrap();
        assert_eq!(got, *t, "target_deg echoed as {got} for {t}");
        assert!(
            r.text().contains(&format!("\"target_deg\":{t:?}")),
            "{}",
            r.text()
        );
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

    // The recording is whole, its commands are the posted angles exactly and its
    // points are at the posted targets.
    assert!(info(&path).unwrap().complete);
    let recorded: Vec<f64> = stagecal::format::FrameReader::open(&path)
        .unwrap()
        .filter_map(|f| match f.unwrap() {
            stagecal::model::Frame::Command { command, .. } => Some(command.target_deg),
            _ => None,
        })
        .collect();
    assert_eq!(recorded, targets, "the recorded commands");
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
    // Stopped after 4 of its 21 planned steps: a partial run, live and replayed alike.
    let c = replayed.coverage.as_ref().expect("coverage");
    assert!(!c.complete, "{c:?}");
    assert_eq!(c.planned.map(|p| p.commands), Some(21));
    assert_eq!(c.reasons[0].code, ShortfallCode::Stopped, "{c:?}");
    assert!(
        c.why().contains("4 of 21 planned commands carried out"),
        "{}",
        c.why()
    );
    assert_eq!(v["report"]["runs"][0]["coverage"]["complete"], false, "{v}");

    // It is over: no more commands, no second stop.
    let r = post(addr, &url, &json!({"axis": "x", "target_deg": 50.0})).await;
    assert_error(&r, 409, "command to a stopped session");
    let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
    assert_error(&r, 409, "stop of a stopped session");

    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// An interactive session's plan (the targets it was given, here three) is in its
/// header, so its stop is judged as a program's is: stopped after all its steps it is
/// complete, stopped after two of three it is partial and says so, live, in the store
/// and in a replay of its recording.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_interactive_session_is_complete_only_when_its_plan_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let targets_um = [0.0, 50.0, 100.0];
    for posted in [3usize, 2] {
        let created = create(
            addr,
            &json!({
                "kind": "interactive",
                "source": {"kind": "sim", "preset": "paper-x", "speed": 10.0, "seed": 3,
                           "sample_rate_hz": 2048, "targets_um": targets_um},
                "record": true
            }),
        )
        .await;
        let id = id_of(&created);
        assert_eq!(created["progress"]["planned"], 3, "{created}");
        let (_, path) = recording_path(&cfg, &created);
        let url = format!("/api/v1/sessions/{id}/commands");
        for (i, um) in targets_um.iter().take(posted).enumerate() {
            let deg = um * 360.0 / 200.0;
            let r = post(
                addr,
                &url,
                &json!({"axis": "x", "target_deg": deg, "direction": "up"}),
            )
            .await;
            assert_eq!(r.status, 202, "{}", r.text());
            wait_for("the command's point", LONG, || async {
                let v = session(addr, &id).await;
                (v["progress"]["points"].as_u64().unwrap() == i as u64 + 1).then_some(())
            })
            .await;
            // Mid-run the coverage is progress, never a verdict.
            let v = session(addr, &id).await;
            let c = &v["report"]["runs"][0]["coverage"];
            assert_eq!(c["in_progress"], true, "{v}");
            assert_eq!(c["reasons"], json!([]), "{v}");
            assert!(
                !v["report"]["runs"][0]["warnings"]
                    .to_string()
                    .contains("partial run"),
                "{v}"
            );
        }
        let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
        assert_eq!(r.status, 200, "{}", r.text());
        let v = r.json();
        let live = &v["report"]["runs"][0]["coverage"];
        let replayed = replay_file(&path, &cfg.capture, &|_| {}).unwrap();
        let c = replayed.coverage.as_ref().expect("coverage");
        let planned = c.planned.expect("the header's plan");
        assert_eq!(planned.commands, 3);
        assert_eq!((planned.input_from_um, planned.input_to_um), (0.0, 100.0));
        assert!(live.get("in_progress").is_none(), "{v}");
        let stored = server.app.store.get_session(&id).unwrap().unwrap();
        let stored: Value = serde_json::from_str(stored.report_json.as_deref().unwrap()).unwrap();
        if posted == 3 {
            assert!(c.complete, "all 3 steps: {c:?}");
            assert_eq!(live["complete"], true, "{v}");
            assert_eq!(stored["runs"][0]["coverage"]["complete"], true);
        } else {
            assert!(!c.complete, "2 of 3 steps: {c:?}");
            assert_eq!(c.reasons[0].code, ShortfallCode::Stopped);
            assert!(
                c.why().contains("2 of 3 planned commands carried out"),
                "{}",
                c.why()
            );
            assert_eq!(live["complete"], false, "{v}");
            assert_eq!(live["reasons"][0]["code"], "stopped", "{v}");
            assert_eq!(stored["runs"][0]["coverage"]["complete"], false);
        }
    }
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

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
