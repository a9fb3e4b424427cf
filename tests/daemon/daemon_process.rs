//! The daemon as a process: `stagecal serve --config FILE --bind 127.0.0.1:PORT`,
//! stopped by signals while a session runs.
//!
//! - SIGTERM: the process stops the session, finalizes its recording and exits 0
//!   within `shutdown_timeout_s`; the stored session is `stopped`.
//! - SIGKILL: nothing is finalized; the next start recovers the recording in place,
//!   analyzes it and marks the session `interrupted`. The data lost is at most about
//!   the recorder's flush interval (1 s) — measured and printed (`--nocapture`).

use crate::common;

use common::get;
use common::process::{
    dirs, serve, start_session, wait_elapsed, Dirs, FLUSH_INTERVAL_S, SHUTDOWN_TIMEOUT_S,
};
use serde_json::Value;
use stagecal::format::info::info;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn recording(d: &Dirs, view: &Value) -> (String, PathBuf) {
    let name = view["recording"].as_str().unwrap().to_string();
    let path = d.recordings.join(&name);
    (name, path)
}

fn stored_state(data: &Path, id: &str) -> String {
    let store = stagecal::store::Store::open(data).unwrap();
    store.get_session(id).unwrap().expect("stored").state
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_stops_the_running_session_and_exits_zero() {
    let d = dirs();
    let mut daemon = serve(&d, "sigterm").await;
    let addr = daemon.addr;
    let view = start_session(addr, 21).await;
    let id = view["id"].as_str().unwrap().to_string();
    let (name, path) = recording(&d, &view);
    wait_elapsed(addr, &id, 1.0).await;

    let t = Instant::now();
    daemon.signal("TERM");
    let status = daemon
        .wait(Duration::from_secs_f64(SHUTDOWN_TIMEOUT_S + 5.0))
        .await;
    let took = t.elapsed();
    println!(
        "SIGTERM during a session: {status} after {:.3} s (shutdown_timeout_s = {SHUTDOWN_TIMEOUT_S})",
        took.as_secs_f64()
    );
    assert_eq!(status.code(), Some(0), "stderr:\n{}", daemon.log());
    assert!(
        took < Duration::from_secs_f64(SHUTDOWN_TIMEOUT_S),
        "{took:?}"
    );
    // The shutdown report is the daemon's output, on stdout (issue 14: stderr is the
    // log's, JSON lines only with `--log-format json`).
    assert!(
        daemon.out().contains("stopped 1 running session(s)"),
        "stdout:\n{}\nstderr:\n{}",
        daemon.out(),
        daemon.log()
    );

    // The recording is complete, the stored session stopped with its report.
    let i = info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
    assert_eq!(stored_state(&d.data, &id), "stopped");

    // A restarted daemon serves the stored session and recovers nothing.
    let mut again = serve(&d, "after-sigterm").await;
    let v = get(again.addr, &format!("/api/v1/sessions/{id}"))
        .await
        .json();
    assert_eq!(v["state"], "stopped", "{v}");
    assert_eq!(v["report"]["runs"].as_array().unwrap().len(), 1, "{v}");
    assert!(!again.log().contains("recovered an interrupted recording"));
    let list = get(again.addr, "/api/v1/recordings").await.json();
    assert_eq!(list["recordings"][0]["name"], name.as_str());
    assert_eq!(list["recordings"][0]["complete"], true);
    again.signal("TERM");
    assert_eq!(again.wait(Duration::from_secs(10)).await.code(), Some(0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_kill_9_the_next_start_recovers_the_recording_and_loses_at_most_a_flush_interval() {
    let d = dirs();
    let mut daemon = serve(&d, "killed").await;
    let addr = daemon.addr;
    let view = start_session(addr, 22).await;
    let id = view["id"].as_str().unwrap().to_string();
    let created_ns = view["created_ns"].as_u64().unwrap();
    let (name, path) = recording(&d, &view);
    // The recorder flushes once a second of wall time from its start, with the data's
    // start: a kill at 3.8 s falls late in a flush interval, near the worst case.
    // `elapsed_s` counts the samples that reached the pipeline (which feeds the
    // recorder): what the daemon had said it acquired, a lower bound on what it had.
    let acquired_s = wait_elapsed(addr, &id, 3.8).await;

    daemon.signal("KILL");
    // After `kill` returned the process is dead or dying: an upper bound on the
    // moment of death, so the loss below is, if anything, overstated.
    let killed_ns = now_ns();
    let status = daemon.wait(Duration::from_secs(10)).await;
    assert_eq!(status.code(), None, "killed by a signal: {status}");
    let before = info(&path).unwrap();
    assert!(
        !before.complete,
        "a killed recorder cannot have finished the file"
    );

    // The next start recovers it in place, analyzes it, marks the session interrupted.
    let mut again = serve(&d, "restarted").await;
    assert!(
        again.log().contains("recovered an interrupted recording"),
        "{}",
        again.log()
    );
    let after = info(&path).unwrap();
    assert!(after.complete, "{:?}", after.problem);
    assert!(!d.recordings.join(format!("{name}.recovering")).exists());
    let v = get(again.addr, &format!("/api/v1/sessions/{id}"))
        .await
        .json();
    assert_eq!(v["state"], "interrupted", "{v}");
    assert!(v["error"].as_str().unwrap().contains("recovered"), "{v}");
    let runs = v["report"]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "{v}");
    assert_eq!(runs[0]["recording"], path.display().to_string());
    // Finding 6: the run says it was recovered and how much of the program it holds.
    let cov = &runs[0]["coverage"];
    assert_eq!(cov["recovered"], true, "{cov}");
    assert_eq!(cov["complete"], false, "{cov}");
    let why = cov.to_string();
    assert!(why.contains("recovered after the daemon stopped"), "{why}");
    assert!(
        runs[0]["warnings"].as_array().is_some_and(|w| w
            .iter()
            .any(|w| w.as_str().unwrap_or("").contains("recovered"))),
        "{}",
        runs[0]["warnings"]
    );
    assert_eq!(stored_state(&d.data, &id), "interrupted");
    // It is not live in this daemon: nothing to follow.
    let r = get(again.addr, &format!("/api/v1/sessions/{id}/events")).await;
    common::assert_error(&r, 409, "events of a stored session");
    // Listed as complete; its report comes from the analysis made at recovery.
    let list = get(again.addr, "/api/v1/recordings").await.json();
    assert_eq!(list["recordings"][0]["name"], name.as_str());
    assert_eq!(list["recordings"][0]["complete"], true);
    let r = get(again.addr, &format!("/api/v1/recordings/{name}/report")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["runs"][0], runs[0]);

    // What was lost: what the daemon had said it acquired before the kill against what
    // the recovered file keeps, by the kept samples and by the kept log times (the
    // simulator's blocks carry log times on its own sample clock, from the session's
    // start). Measured against the wall clock instead, a machine too busy to start the
    // session at once would count its late start as loss.
    let (first_ns, last_ns) = after.log_time_range.unwrap();
    let kept = after
        .topics
        .iter()
        .filter(|(t, _)| t.starts_with("/daq/"))
        .map(|(_, s)| s.samples)
        .max()
        .unwrap();
    let kept_s = kept as f64 / 2048.0;
    let lost_by_samples = acquired_s - kept_s;
    let lost_by_time = acquired_s - (last_ns - first_ns) as f64 * 1e-9;
    let wall_s = (killed_ns - created_ns) as f64 * 1e-9;
    println!(
        "kill -9 after {wall_s:.2} s of a real-time session ({acquired_s:.3} s acquired): \
         {lost_by_samples:.3} s of samples lost ({kept} kept), {lost_by_time:.3} s by log \
         time; flush interval {FLUSH_INTERVAL_S} s"
    );
    assert!(before.log_time_range.is_some());
    assert!(
        last_ns <= killed_ns + 100_000_000,
        "log times after the kill? {last_ns} vs {killed_ns}"
    );
    assert!(
        lost_by_samples <= FLUSH_INTERVAL_S + 0.5,
        "lost {lost_by_samples:.3} s of samples"
    );
    assert!(
        lost_by_time <= FLUSH_INTERVAL_S + 0.5,
        "lost {lost_by_time:.3} s of data by log time"
    );

    again.signal("TERM");
    assert_eq!(again.wait(Duration::from_secs(10)).await.code(), Some(0));
}

/// Issue 10: SIGTERM always ends the process within `shutdown_timeout_s`, whatever is
/// open: running sessions, an event-stream viewer, and a client that never finishes
/// its request (which, before, held the graceful shutdown until the timeout and the
/// process beyond it).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_exits_within_the_timeout_with_sessions_viewers_and_stalled_clients_open() {
    let d = dirs();
    let mut daemon = serve(&d, "sigterm-busy").await;
    let addr = daemon.addr;
    let mut views = Vec::new();
    for seed in [31, 32, 33] {
        views.push(start_session(addr, seed).await);
    }
    let id = views[0]["id"].as_str().unwrap().to_string();
    wait_elapsed(addr, &id, 1.0).await;
    let _viewer = common::Sse::open(addr, &format!("/api/v1/sessions/{id}/events")).await;
    let _stalled = common::stalled(addr).await;
    let t = Instant::now();
    daemon.signal("TERM");
    let st = daemon
        .wait(Duration::from_secs_f64(SHUTDOWN_TIMEOUT_S + 1.0))
        .await;
    let took = t.elapsed();
    println!("SIGTERM with 3 sessions, a viewer and a stalled client: exit {st} in {took:?}");
    assert!(st.success(), "{st}:\n{}", daemon.log());
    assert!(
        took.as_secs_f64() <= SHUTDOWN_TIMEOUT_S,
        "took {took:?}:\n{}",
        daemon.log()
    );
    for v in &views {
        let (_, path) = recording(&d, v);
        assert!(info(&path).unwrap().complete, "{}", path.display());
        assert_eq!(stored_state(&d.data, v["id"].as_str().unwrap()), "stopped");
    }
}

/// A second signal ends the process at once, without waiting for the graceful part.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_signal_exits_at_once() {
    let d = dirs();
    let mut daemon = serve(&d, "second-signal").await;
    let _stalled = common::stalled(daemon.addr).await;
    let t = Instant::now();
    daemon.signal("TERM");
    tokio::time::sleep(Duration::from_millis(100)).await;
    daemon.signal("INT");
    let st = daemon.wait(Duration::from_secs(3)).await;
    let took = t.elapsed();
    assert!(took < Duration::from_secs(2), "took {took:?} ({st})");
    // The stalled client holds the graceful part to its deadline (4.5 s): the exit
    // within 2 s is the second signal's, with its status 1 and its sentence.
    assert_eq!(st.code(), Some(1), "{st}:\n{}", daemon.log());
    assert!(daemon.log().contains("second signal"), "{}", daemon.log());
}

/// Issue 11, finding 7: with no `--config`, inside a git work tree, `serve` says where it
/// writes (its defaults are directories relative to where it runs), once, at start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_without_a_config_in_a_git_work_tree_says_where_it_writes() {
    let tree = tempfile::tempdir().unwrap();
    std::fs::create_dir(tree.path().join(".git")).unwrap();
    let sub = tree.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let stderr = tree.path().join("stderr.txt");
    let stdout = tree.path().join("stdout.txt");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["serve", "--bind", "127.0.0.1:0"])
        .current_dir(&sub)
        .stdin(std::process::Stdio::null())
        .stdout(std::fs::File::create(&stdout).unwrap())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .unwrap();
    common::process::listening_addr(&mut child, &stdout).expect("the daemon listens");
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    assert!(child.wait().unwrap().success());
    let log = std::fs::read_to_string(&stderr).unwrap();
    let want = format!(
        "inside the git work tree {}: writing recordings to ./recordings and the store to ./var",
        tree.path().display()
    );
    assert!(log.contains(&want), "{log}");
    assert!(sub.join("recordings").is_dir() && sub.join("var").is_dir());
}

/// Issue 28, item 14: a start refused for a busy port (HTTP or the Foxglove live view)
/// changes no file: the truncated recording keeps its bytes and its modification time,
/// and no lock file is left. Started on a free port, the daemon recovers it in place
/// and the recovered file keeps the time it was written, so a night's crashed run stays
/// in that night's report.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_start_changes_no_file_and_recovery_keeps_the_written_time() {
    let d = dirs();
    std::fs::create_dir_all(&d.recordings).unwrap();
    let full = d.root.join("full.mcap");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["simulate", "--preset", "paper-resolution-x", "--seed", "2"])
        .args(["--sample-rate", "2048", "--out"])
        .arg(&full)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&full).unwrap();
    let cut = d.recordings.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let written = SystemTime::now() - Duration::from_secs(3 * 86_400);
    std::fs::File::options()
        .write(true)
        .open(&cut)
        .unwrap()
        .set_modified(written)
        .unwrap();
    let cut_bytes = std::fs::read(&cut).unwrap();
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy_at = busy.local_addr().unwrap().to_string();
    let free = format!("127.0.0.1:{}", common::process::free_port());
    for (what, bind, fox) in [
        ("the HTTP port", busy_at.as_str(), None),
        ("the Foxglove port", free.as_str(), Some(busy_at.as_str())),
    ] {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"));
        cmd.arg("serve")
            .arg("--config")
            .arg(&d.config)
            .args(["--bind", bind]);
        if let Some(f) = fox {
            cmd.args(["--foxglove", f]);
        }
        let o = cmd.stdin(std::process::Stdio::null()).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains("cannot listen"), "{what}: {err}");
        assert_eq!(std::fs::read(&cut).unwrap(), cut_bytes, "{what}: rewritten");
        let mtime = std::fs::metadata(&cut).unwrap().modified().unwrap();
        assert_eq!(mtime, written, "{what}: the modification time moved");
        assert!(
            !d.recordings.join("stagecal.lock").exists() && !d.data.exists(),
            "{what}: a refused start left a lock or a data directory"
        );
    }
    drop(busy);
    let mut daemon = serve(&d, "recovers").await;
    let i = info(&cut).unwrap();
    assert!(
        i.complete,
        "not recovered: {:?}\n{}",
        i.problem,
        daemon.log()
    );
    let mtime = std::fs::metadata(&cut).unwrap().modified().unwrap();
    assert_eq!(mtime, written, "the recovered file's time is not its own");
    daemon.signal("TERM");
    let st = daemon.wait(Duration::from_secs(20)).await;
    assert_eq!(st.code(), Some(0), "{}", daemon.log());
}

/// Issue 28, item 21: `serve` with its defaults in a checkout writes only what the
/// repository's `.gitignore` covers (the store, the recordings, their lock files): a
/// real git work tree with that file, a session recorded, and `git status` shows
/// nothing new.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_in_a_checkout_leaves_nothing_git_would_track() {
    let tree = tempfile::tempdir().unwrap();
    let git = |args: &[&str]| {
        let o = std::process::Command::new("git")
            .args(args)
            .current_dir(tree.path())
            .output()
            .expect("git runs");
        assert!(
            o.status.success(),
            "git {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    git(&["init", "-q"]);
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(".gitignore"),
        tree.path().join(".gitignore"),
    )
    .unwrap();
    std::fs::create_dir(tree.path().join("recordings")).unwrap();
    // Its stdout outside the tree, which must stay clean.
    let out = tempfile::tempdir().unwrap();
    let stdout = out.path().join("stdout.txt");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--foxglove",
            "127.0.0.1:0",
        ])
        .current_dir(tree.path())
        .stdin(std::process::Stdio::null())
        .stdout(std::fs::File::create(&stdout).unwrap())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let addr = common::process::listening_addr(&mut child, &stdout).expect("the daemon listens");
    let view = common::process::start_session_at(addr, 3, 100.0).await;
    let id = view["id"].as_str().unwrap().to_string();
    common::wait_for("the session to end", Duration::from_secs(60), || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["state"] != "running").then_some(())
    })
    .await;
    let status = git(&["status", "--porcelain", "--untracked-files=all"]);
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    assert!(child.wait().unwrap().success());
    let left: Vec<&str> = status.lines().filter(|l| *l != "?? .gitignore").collect();
    assert!(
        left.is_empty(),
        "serve left files git would track: {left:?}"
    );
}

/// Issue 28, item 21: an error is told with each of its causes once. The Foxglove live
/// view's port taken (it is then off, and the daemon serves on): the log line names
/// the cause once, not twice.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_busy_foxglove_port_is_told_once() {
    let d = dirs();
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let mut config = std::fs::read_to_string(&d.config).unwrap();
    config.push_str(&format!(
        "[foxglove]\nbind = '{}'\n",
        busy.local_addr().unwrap()
    ));
    std::fs::write(&d.config, config).unwrap();
    let mut daemon = serve(&d, "fox-busy").await;
    daemon.signal("TERM");
    let st = daemon.wait(Duration::from_secs(20)).await;
    assert_eq!(st.code(), Some(0), "{}", daemon.log());
    let log = daemon.log();
    let line = log
        .lines()
        .find(|l| l.contains("the Foxglove live view is off"))
        .unwrap_or_else(|| panic!("no line says the live view is off:\n{log}"));
    assert_eq!(line.matches("os error 98").count(), 1, "{line}");
}

/// Every path in `dir`, recursively, sorted (what a refused start must leave as it was).
fn tree(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() && !p.is_symlink() {
                todo.push(p.clone());
            }
            out.push(p);
        }
    }
    out.sort();
    out
}

/// A start refused for its directories (a recordings directory that cannot be made,
/// is a file, or another daemon holds) changes no file: the data directory it would
/// have made first, and its lock file, are not left behind. Every case in one list.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_refused_for_its_directories_leaves_nothing() {
    let held = dirs();
    let mut holder = common::process::serve(&held, "holder").await;
    let file = tempfile::NamedTempFile::new().unwrap();
    let cases: Vec<(&str, String)> = vec![
        (
            "recordings cannot be made",
            "/proc/nonexistent/recordings".into(),
        ),
        ("recordings is a file", file.path().display().to_string()),
        (
            "recordings held by another daemon",
            held.recordings.display().to_string(),
        ),
    ];
    for (what, recordings) in cases {
        let d = tempfile::tempdir().unwrap();
        let config = d.path().join("c.toml");
        std::fs::write(
            &config,
            format!(
                "[daemon]\nrecordings_dir = '{recordings}'\ndata_dir = '{}'\n[foxglove]\nenabled = false\n",
                d.path().join("new/var").display()
            ),
        )
        .unwrap();
        let before = tree(d.path());
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .args(["serve", "--config"])
            .arg(&config)
            .args(["--bind", "127.0.0.1:0"])
            .current_dir(d.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {err}");
        assert_eq!(
            tree(d.path()),
            before,
            "{what}: the refused start left files ({err})"
        );
    }
    holder.signal("TERM");
    assert!(holder.wait(Duration::from_secs(30)).await.success());
}

/// Every file and directory under `root` that another account could change (group or
/// other write), with its mode.
fn writable_by_others(root: &Path) -> Vec<String> {
    use std::os::unix::fs::PermissionsExt;
    let mut found = Vec::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for e in std::fs::read_dir(&dir).unwrap().map(Result::unwrap) {
            let meta = std::fs::symlink_metadata(e.path()).unwrap();
            let mode = meta.permissions().mode() & 0o777;
            if !meta.file_type().is_symlink() && mode & 0o022 != 0 {
                found.push(format!("{} {mode:o}", e.path().display()));
            }
            if meta.is_dir() {
                todo.push(e.path());
            }
        }
    }
    found
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn under_umask_000_nothing_the_daemon_makes_can_be_changed_by_another_account() {
    let d = dirs();
    let made = d.root.join("made");
    let reports = made.join("reports");
    let text = std::fs::read_to_string(&d.config)
        .unwrap()
        .replace(&d.root.display().to_string(), &made.display().to_string())
        + &format!("[nightly]\nout_dir = '{}'\n", reports.display());
    std::fs::write(&d.config, text).unwrap();
    let mut daemon = common::process::spawn_umask_000(&d.config, d.root.join("stderr-umask.txt"));
    let addr = daemon.addr;
    assert_ne!(addr.port(), 0, "{}", daemon.log());
    let body = serde_json::json!({
        "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 50.0,
                   "seed": 3, "sample_rate_hz": 2048},
        "record": true
    });
    let r = common::post(addr, "/api/v1/sessions", &body).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    common::wait_for("the session's end", Duration::from_secs(60), || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["state"] != "running").then_some(())
    })
    .await;
    let r = common::post_empty(addr, "/api/v1/reports").await;
    assert_eq!(r.status, 201, "{}", r.text());
    daemon.signal("TERM");
    assert_eq!(daemon.wait(Duration::from_secs(20)).await.code(), Some(0));
    // It made them all: directories, the store, the recording, the lock files, the
    // report's pages.
    for p in [
        made.join("var/stagecal.sqlite"),
        made.join("recordings/stagecal.lock"),
        reports.clone(),
    ] {
        assert!(p.exists(), "{}", p.display());
    }
    assert!(std::fs::read_dir(&reports).unwrap().count() > 0);
    assert_eq!(writable_by_others(&made), Vec::<String>::new());
}
