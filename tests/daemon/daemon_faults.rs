//! Issue 11, faults during recording: a write error mid-session (a file-size limit on a
//! child `stagecal serve`, as `prlimit --fsize` sets it) fails that session with the
//! reason, keeps the other sessions and the API running, and leaves the recording
//! recoverable to its last flush; a results store deleted under a running daemon, or made
//! read-only under it (`chattr +i`), shows on `/healthz` and loses no recording; a store
//! whose write lock another process holds stalls no route, and the writes it could not
//! take (audit entries, session results) wait, across a restart too, and are written
//! once it can.

use crate::common;

use common::{get, post, post_empty, wait_for};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");

async fn state_of(addr: SocketAddr, id: &str) -> Value {
    let r = get(addr, &format!("/api/v1/sessions/{id}")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    r.json()
}

async fn ended(addr: SocketAddr, id: &str) -> Value {
    wait_for(
        &format!("session {id} to end"),
        Duration::from_secs(60),
        || async {
            let v = state_of(addr, id).await;
            (v["state"] != "running").then_some(v)
        },
    )
    .await
}

fn create_body(record: bool, speed: f64, rate: f64) -> Value {
    json!({"source": {"kind": "sim", "preset": "paper-resolution-x", "speed": speed,
                      "seed": 5, "sample_rate_hz": rate}, "record": record})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_write_error_fails_that_session_only_and_leaves_its_recording_recoverable() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("stagecal.toml");
    std::fs::write(
        &cfg,
        format!(
            "[daemon]\nrecordings_dir = {:?}\ndata_dir = {:?}\nflush_interval_s = 0.2\n",
            dir.path().join("recordings"),
            dir.path().join("var")
        ),
    )
    .unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    // 3 MB per file: the store stays far below, a full-rate recording passes it within
    // a second of data.
    const LIMIT: u64 = 3_000_000;
    let mut cmd = Command::new(BIN);
    cmd.args(["serve", "--config"])
        .arg(&cfg)
        .args(["--bind", &addr.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: only an async-signal-safe syscall between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                let lim = libc::rlimit {
                    rlim_cur: LIMIT,
                    rlim_max: LIMIT,
                };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    let mut child = cmd.spawn().unwrap();
    wait_for("the daemon to listen", Duration::from_secs(30), || async {
        tokio::net::TcpStream::connect(addr).await.ok().map(|_| ())
    })
    .await;
    // A: full rate, recorded: passes the limit. B: not recorded: must go on.
    let a = post(
        addr,
        "/api/v1/sessions",
        &create_body(true, 10.0, 102_400.0),
    )
    .await;
    assert_eq!(a.status, 201, "{}", a.text());
    let b = post(addr, "/api/v1/sessions", &create_body(false, 10.0, 2048.0)).await;
    assert_eq!(b.status, 201, "{}", b.text());
    let (a, b) = (a.json(), b.json());
    let a_id = a["id"].as_str().unwrap();
    let va = ended(addr, a_id).await;
    assert_eq!(va["state"], "failed", "{va}");
    let err = va["error"].as_str().unwrap_or_default();
    assert!(
        err.contains("the recording stopped") && err.contains("File too large"),
        "the reason is named: {err}"
    );
    // The daemon and the other session go on.
    assert_eq!(get(addr, "/healthz").await.status, 200);
    let vb = ended(addr, b["id"].as_str().unwrap()).await;
    assert_eq!(vb["state"], "finished", "{vb}");
    assert_eq!(vb["progress"]["points"], 21, "{vb}");
    // A's file holds what was flushed and is recoverable.
    let rec = dir
        .path()
        .join("recordings")
        .join(a["recording"].as_str().unwrap());
    let size = std::fs::metadata(&rec).unwrap().len();
    assert!(size <= LIMIT, "{size}");
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    let out = dir.path().join("recovered.mcap");
    let r = Command::new(BIN)
        .arg("recover")
        .arg(&rec)
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&r.stdout).to_string() + &String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{text}");
    let info = stagecal::format::info::info(&out).unwrap();
    assert!(info.complete, "{info:?}");
    assert!(info.duration_s > 0.0, "kept data: {info:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_deleted_under_the_daemon_shows_on_healthz_and_loses_no_recording() {
    let dir = tempfile::tempdir().unwrap();
    let server = common::start(&common::config(dir.path())).await;
    let addr = server.addr;
    assert_eq!(get(addr, "/healthz").await.status, 200);
    let v = post(addr, "/api/v1/sessions", &create_body(true, 50.0, 2048.0)).await;
    assert_eq!(v.status, 201, "{}", v.text());
    let v = v.json();
    for f in [
        "stagecal.sqlite",
        "stagecal.sqlite-wal",
        "stagecal.sqlite-shm",
    ] {
        let _ = std::fs::remove_file(dir.path().join("var").join(f));
    }
    let h = get(addr, "/healthz").await;
    assert_eq!(h.status, 503, "{}", h.text());
    let h = h.json();
    assert_eq!(h["status"], "degraded");
    let why = h["store"].as_str().unwrap_or_default();
    assert!(
        why.contains("deleted or replaced") && why.contains("stagecal.sqlite"),
        "{why}"
    );
    // The session goes on to its end and its recording is whole.
    let end = ended(addr, v["id"].as_str().unwrap()).await;
    assert_eq!(end["state"], "finished", "{end}");
    let rec = Path::new(&dir.path().join("recordings")).join(v["recording"].as_str().unwrap());
    let info = stagecal::format::info::info(&rec).unwrap();
    assert!(info.complete, "{info:?}");
    server.shutdown().await.unwrap();
}

/// Makes files immutable (`chattr +i`) until dropped: even root cannot write them, so
/// the results database becomes read-only under a running daemon as a remounted or
/// failing disk would make it.
struct Immutable(Vec<std::path::PathBuf>);

impl Immutable {
    /// None when `chattr` cannot set the flag here (not root, or a filesystem without
    /// it): the caller says so and skips.
    fn set(files: Vec<std::path::PathBuf>) -> Option<Immutable> {
        let mut set = Vec::new();
        for f in files {
            let ok = Command::new("chattr")
                .arg("+i")
                .arg(&f)
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if !ok {
                drop(Immutable(set));
                return None;
            }
            set.push(f);
        }
        Some(Immutable(set))
    }
}

impl Drop for Immutable {
    fn drop(&mut self) {
        for f in &self.0 {
            let _ = Command::new("chattr").arg("-i").arg(f).status();
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_store_shows_on_healthz_and_loses_no_recording() {
    let dir = tempfile::tempdir().unwrap();
    let server = common::start(&common::config(dir.path())).await;
    let addr = server.addr;
    assert_eq!(get(addr, "/healthz").await.status, 200);
    let v = post(addr, "/api/v1/sessions", &create_body(true, 50.0, 2048.0)).await;
    assert_eq!(v.status, 201, "{}", v.text());
    let v = v.json();
    let var = dir.path().join("var");
    // Not the -shm file: SQLite maps it into memory, and a write to a mapped page of an
    // immutable file is a SIGBUS, not an error (a read-only remount refuses while the
    // file is open for writing, so that is not what a lab meets).
    let files: Vec<_> = ["stagecal.sqlite", "stagecal.sqlite-wal"]
        .iter()
        .map(|f| var.join(f))
        .filter(|p| p.exists())
        .collect();
    let Some(guard) = Immutable::set(files) else {
        eprintln!("SKIPPED: chattr +i is not available here (needs root and ext4/xfs/btrfs)");
        server.shutdown().await.unwrap();
        return;
    };
    // The session ends; storing its result fails; the daemon says so and keeps the file.
    let end = ended(addr, v["id"].as_str().unwrap()).await;
    assert_eq!(end["state"], "finished", "{end}");
    let h = wait_for("healthz degraded", Duration::from_secs(20), || async {
        let h = get(addr, "/healthz").await;
        (h.status == 503).then_some(h)
    })
    .await;
    let h = h.json();
    assert_eq!(h["status"], "degraded", "{h}");
    let why = h["store"].as_str().unwrap_or_default();
    assert!(
        why.contains("for the results store") && why.contains("update session failed"),
        "{why}"
    );
    let rec = dir
        .path()
        .join("recordings")
        .join(v["recording"].as_str().unwrap());
    let info = stagecal::format::info::info(&rec).unwrap();
    assert!(info.complete, "{info:?}");
    // Writable again: the session's result is written, and the store is healthy.
    drop(guard);
    wait_for("healthz ok", Duration::from_secs(20), || async {
        (get(addr, "/healthz").await.status == 200).then_some(())
    })
    .await;
    let row = server
        .app
        .store
        .get_session(v["id"].as_str().unwrap())
        .unwrap()
        .unwrap();
    assert_eq!(row.state, "finished", "{row:?}");
    server.shutdown().await.unwrap();
}

/// What `sqlite3` holds inside `BEGIN IMMEDIATE`: the store's write lock, from
/// another process's connection, until dropped.
struct HeldLock(rusqlite::Connection);

impl HeldLock {
    fn on(db: &Path) -> HeldLock {
        let c = rusqlite::Connection::open(db).unwrap();
        c.execute_batch("BEGIN IMMEDIATE").unwrap();
        HeldLock(c)
    }
}

impl Drop for HeldLock {
    fn drop(&mut self) {
        let _ = self.0.execute_batch("ROLLBACK");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_locked_by_another_process_stalls_no_route_and_loses_no_audit_entry() {
    let dir = tempfile::tempdir().unwrap();
    let server = common::start(&common::config(dir.path())).await;
    let addr = server.addr;
    let var = dir.path().join("var");
    let journal = var.join(stagecal::daemon::pending::JOURNAL);
    let held = HeldLock::on(&var.join("stagecal.sqlite"));
    // The first write waits the busy timeout for the lock. Meanwhile `/healthz` and
    // the routes that read the store answer: no runtime worker waits with it, and the
    // reads have their own connection.
    let first = tokio::spawn(post_empty(addr, "/api/v1/sessions/gone-0/stop"));
    tokio::time::sleep(Duration::from_millis(300)).await;
    for _ in 0..3 {
        let r = get(addr, "/healthz").await;
        // Past a second of waiting, it says so.
        assert!(
            r.status == 200
                || (r.status == 503
                    && r.json()["store"]
                        .as_str()
                        .is_some_and(|s| s.contains("for the results database's write lock"))),
            "{} {}",
            r.status,
            r.text()
        );
        assert!(
            !first.is_finished(),
            "/healthz answered only after the write gave up"
        );
    }
    for path in ["/api/v1/sessions", "/metrics", "/api/v1/certificates"] {
        let r = get(addr, path).await;
        assert!(r.status == 200, "{path}: {} {}", r.status, r.text());
        assert!(
            !first.is_finished(),
            "{path} answered only after the write gave up"
        );
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    if !first.is_finished() {
        let r = get(addr, "/healthz").await;
        assert_eq!(r.status, 503, "a write waiting over a second: {}", r.text());
    }
    let r = first.await.unwrap();
    assert_eq!(r.status, 404, "{}", r.text());
    // Given up past the busy timeout: it waits, and so do the writes after it, at once.
    let h = get(addr, "/healthz").await;
    assert_eq!(h.status, 503, "{}", h.text());
    let why = h.json()["store"].as_str().unwrap_or_default().to_string();
    assert!(
        why.starts_with("1 write (audit entries, session results) waits"),
        "{why}"
    );
    for i in 1..4 {
        let r = post_empty(addr, &format!("/api/v1/sessions/gone-{i}/stop")).await;
        assert_eq!(r.status, 404, "{}", r.text());
    }
    let why = get(addr, "/healthz").await.json()["store"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(
        why.starts_with("4 writes (audit entries, session results) wait"),
        "{why}"
    );
    // A recording's report not yet stored is served all the same, its storing kept
    // with the writes that wait; a session cannot be started (its row is the store's).
    let shipped = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("recordings/paper-resolution-x.mcap");
    std::fs::copy(&shipped, dir.path().join("recordings/shipped.mcap")).unwrap();
    let r = get(addr, "/api/v1/recordings/shipped.mcap/report").await;
    assert_eq!(r.status, 200, "{}", r.text());
    let served: stagecal::report::Report = serde_json::from_slice(&r.body).unwrap();
    let replayed = stagecal::pipeline::replay::replay_file(
        &dir.path().join("recordings/shipped.mcap"),
        &Default::default(),
        &|_| {},
    )
    .unwrap();
    assert_eq!(served.runs[0].points, replayed.points);
    let r = post(addr, "/api/v1/sessions", &create_body(false, 50.0, 2048.0)).await;
    assert_eq!(r.status, 503, "{}", r.text());
    assert!(
        r.text().contains("the session cannot be started now"),
        "{}",
        r.text()
    );
    // While they wait, the routes that read the store answer (what waits is not
    // tried while the lock is held: it would hold the store's connection).
    for path in [
        "/api/v1/sessions",
        "/metrics",
        "/api/v1/recordings",
        "/api/v1/certificates",
    ] {
        let r = get(addr, path).await;
        assert!(r.status == 200, "{path}: {} {}", r.status, r.text());
    }
    // The four stops, the report's storing and the refused session's entry.
    let kept = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(kept.lines().count(), 6, "journalled: {kept}");
    assert!(
        kept.contains("\"write\":\"analyze\",\"recording\":\"shipped.mcap\""),
        "{kept}"
    );
    // The lock goes: they are written, in order, and the store is healthy again.
    drop(held);
    wait_for("healthz ok", Duration::from_secs(20), || async {
        (get(addr, "/healthz").await.status == 200).then_some(())
    })
    .await;
    assert!(!journal.exists());
    assert!(
        server.app.store.get_run("shipped.mcap").unwrap().is_some(),
        "its run, stored once the lock went"
    );
    let log = server.app.store.audit().unwrap();
    stagecal::store::check_chain(&log).unwrap();
    let actions: Vec<_> = log
        .iter()
        .filter(|e| e.who == "anyone")
        .map(|e| (e.action.as_str(), e.outcome.as_str()))
        .collect();
    let mut want: Vec<(String, &str)> = (0..4)
        .map(|i| (format!("POST /api/v1/sessions/gone-{i}/stop"), "404"))
        .collect();
    want.push(("POST /api/v1/sessions".into(), "503"));
    assert_eq!(
        actions,
        want.iter()
            .map(|(a, o)| (a.as_str(), *o))
            .collect::<Vec<_>>()
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn audit_entries_the_store_could_not_take_by_shutdown_are_written_at_the_next_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = common::config(dir.path());
    let server = common::start(&cfg).await;
    let addr = server.addr;
    let var = dir.path().join("var");
    let held = HeldLock::on(&var.join("stagecal.sqlite"));
    for i in 0..2 {
        let r = post_empty(addr, &format!("/api/v1/sessions/gone-{i}/stop")).await;
        assert_eq!(r.status, 404, "{}", r.text());
    }
    server.shutdown().await.unwrap();
    let journal = var.join(stagecal::daemon::pending::JOURNAL);
    assert_eq!(
        std::fs::read_to_string(&journal).unwrap().lines().count(),
        2
    );
    drop(held);
    // A journal that is not one refuses the start, and is kept.
    let good = std::fs::read_to_string(&journal).unwrap();
    std::fs::write(&journal, format!("{good}{{\"write\": \"audit\"}}\n")).unwrap();
    let refused = stagecal::daemon::Server::start(cfg.clone(), "127.0.0.1:0".parse().unwrap())
        .await
        .err()
        .expect("a damaged journal refuses the start");
    assert!(
        refused
            .to_string()
            .contains("line 3 is not a write stagecal makes"),
        "{refused}"
    );
    std::fs::write(&journal, good).unwrap();
    let server = common::start(&cfg).await;
    assert!(!journal.exists());
    let log = server.app.store.audit().unwrap();
    stagecal::store::check_chain(&log).unwrap();
    assert_eq!(
        log.iter().map(|e| e.action.as_str()).collect::<Vec<_>>(),
        [
            "POST /api/v1/sessions/gone-0/stop",
            "POST /api/v1/sessions/gone-1/stop"
        ]
    );
    assert_eq!(get(server.addr, "/healthz").await.status, 200);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_that_ends_while_the_store_is_held_gets_its_result_and_run_after_a_kill() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = common::config(dir.path());
    let server = common::start(&cfg).await;
    let addr = server.addr;
    let var = dir.path().join("var");
    let v = post(addr, "/api/v1/sessions", &create_body(true, 50.0, 2048.0)).await;
    assert_eq!(v.status, 201, "{}", v.text());
    let v = v.json();
    let id = v["id"].as_str().unwrap().to_string();
    let name = v["recording"].as_str().unwrap().to_string();
    let held = HeldLock::on(&var.join("stagecal.sqlite"));
    let end = ended(addr, &id).await;
    assert_eq!(end["state"], "finished", "{end}");
    let journal = var.join(stagecal::daemon::pending::JOURNAL);
    let kept = wait_for(
        "the session's writes kept",
        Duration::from_secs(30),
        || async {
            let t = std::fs::read_to_string(&journal).unwrap_or_default();
            (t.contains("\"write\":\"session\"") && t.contains("\"write\":\"analyze\""))
                .then_some(t)
        },
    )
    .await;
    assert!(kept.contains(&name), "{kept}");
    // Gone without its shutdown (what a kill leaves: nothing written at the end).
    drop(server);
    // Its tasks see the stop before the lock goes (a killed process has none left).
    tokio::time::sleep(Duration::from_secs(2)).await;
    drop(held);
    let server = common::start(&cfg).await;
    assert!(!journal.exists());
    let row = server.app.store.get_session(&id).unwrap().unwrap();
    assert_eq!(row.state, "finished", "{row:?}");
    let run = server.app.store.get_run(&name).unwrap().expect("its run");
    assert_eq!(server.app.store.run_revisions(&name).unwrap().len(), 1);
    let replayed = stagecal::pipeline::replay::replay_file(
        &cfg.daemon.recordings_dir.join(&name),
        &cfg.capture,
        &|_| {},
    )
    .unwrap();
    let stored: stagecal::report::RunReport = serde_json::from_str(&run.report_json).unwrap();
    assert_eq!(stored, replayed);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_answered_by_the_timeout_while_the_store_is_held_are_all_logged() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = common::config(dir.path());
    cfg.daemon.request_timeout_s = 1.0;
    let server = common::start(&cfg).await;
    let addr = server.addr;
    let token = server
        .app
        .store
        .add_user(
            "ad",
            stagecal::users::Role::Admin,
            1,
            "auth_token",
            "POST /api/v1/users",
        )
        .unwrap()
        .expose()
        .to_string();
    let held = HeldLock::on(&dir.path().join("var/stagecal.sqlite"));
    // The first write waits the busy timeout; the others' tokens are looked up behind
    // it, past the request timeout: answered 503, and on record all the same.
    let mut sent = Vec::new();
    for i in 0..6 {
        let token = token.clone();
        sent.push(tokio::spawn(async move {
            common::request(
                addr,
                "POST",
                &format!("/api/v1/sessions/gone-{i}/stop"),
                &[("Authorization", &format!("Bearer {token}"))],
                None,
            )
            .await
        }));
    }
    let mut statuses = Vec::new();
    for s in sent {
        statuses.push(s.await.unwrap().status);
    }
    assert!(
        statuses.iter().all(|s| *s == 404 || *s == 503),
        "{statuses:?}"
    );
    drop(held);
    let log = wait_for(
        "every request on record",
        Duration::from_secs(60),
        || async {
            let log = server.app.store.audit().unwrap();
            (log.iter().filter(|e| e.action.contains("/gone-")).count() == 6).then_some(log)
        },
    )
    .await;
    stagecal::store::check_chain(&log).unwrap();
    for i in 0..6 {
        let a = format!("POST /api/v1/sessions/gone-{i}/stop");
        let of: Vec<_> = log.iter().filter(|e| e.action == a).collect();
        assert_eq!(of.len(), 1, "{a}: {log:?}");
        assert_eq!(
            (of[0].who.as_str(), of[0].outcome.as_str()),
            ("user ad", "404")
        );
    }
    server.shutdown().await.unwrap();
}
