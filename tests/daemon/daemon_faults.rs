//! Issue 11, faults during recording: a write error mid-session (a file-size limit on a
//! child `stagecal serve`, as `prlimit --fsize` sets it) fails that session with the
//! reason, keeps the other sessions and the API running, and leaves the recording
//! recoverable to its last flush; a results store deleted under a running daemon, or made
//! read-only under it (`chattr +i`), shows on `/healthz` and loses no recording.

use crate::common;

use common::{get, post, wait_for};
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
        why.contains("a write to the results database failed"),
        "{why}"
    );
    let rec = dir
        .path()
        .join("recordings")
        .join(v["recording"].as_str().unwrap());
    let info = stagecal::format::info::info(&rec).unwrap();
    assert!(info.complete, "{info:?}");
    drop(guard);
    server.shutdown().await.unwrap();
}
