//! Start and stop: shutdown stops running sessions with complete recordings and gives
//! up on a stalled connection at its timeout; an unrecoverable recording does not
//! prevent start; no session starts once `stop_all` began.

use super::*;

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
                    operator: None,
                    notes: None,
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
    // Both listed (their order, by modification time, is tests/daemon/lists.rs's).
    let mut names: Vec<_> = list["recordings"]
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
    names.sort_by(|a, b| a.0.cmp(&b.0));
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
