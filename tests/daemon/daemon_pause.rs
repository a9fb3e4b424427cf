//! The daemon's timers on tokio's paused clock (`start_paused`): the flush cadence of a
//! live session's recording and the shutdown timeout.
//!
//! The sessions are real: the twin runs on its own OS thread, paced by the wall clock,
//! and writes a real MCAP file through the recorder thread. Only the daemon's timers
//! are on tokio's clock, which stands still until the test moves it (`advance`) or
//! the runtime has nothing left to do (tokio then jumps to the next timer). While a
//! session runs, its finisher waits in `spawn_blocking`, which keeps tokio from
//! jumping; waits for the wall-clock side go through `spawn_blocking` too.

use crate::common;

use serde_json::json;
use stagecal::config::Config;
use stagecal::daemon::app::App;
use stagecal::daemon::sessions::{CreateSession, SessionView};
use stagecal::daemon::Server;
use stagecal::format::info::info;
use stagecal::format::{FormatError, FrameReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::time::{advance, Instant};

fn config(dir: &Path) -> Config {
    let mut c = Config::default();
    c.daemon.recordings_dir = dir.join("recordings");
    c.daemon.data_dir = dir.join("var");
    c.daemon.flush_interval_s = 1.0;
    c.daemon.shutdown_timeout_s = 10.0;
    c.nightly.enabled = false;
    c
}

/// A real-time program session (25 s of data at 2048 S/s × 5 channels).
fn program() -> CreateSession {
    serde_json::from_value(json!({
        "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 1.0,
                   "seed": 11, "sample_rate_hz": 2048},
        "record": true
    }))
    .unwrap()
}

/// A daemon on `127.0.0.1:0` in `dir`, running one real-time program session; the
/// session's view and its recording's path.
async fn start_with_session(dir: &Path) -> (Server, Arc<App>, SessionView, PathBuf) {
    let cfg = config(dir);
    let server = Server::start(cfg.clone(), "127.0.0.1:0".parse().unwrap())
        .await
        .unwrap();
    let app = server.app.clone();
    let view = app.create(program()).unwrap();
    let path = cfg
        .daemon
        .recordings_dir
        .join(view.recording.as_deref().unwrap());
    (server, app, view, path)
}

/// Waits on the wall clock (in the blocking pool, so tokio's clock stays put) until
/// `cond` holds or 10 s pass; returns whether it held.
async fn wall_wait(cond: impl Fn() -> bool + Send + 'static) -> bool {
    tokio::task::spawn_blocking(move || {
        let t = std::time::Instant::now();
        while !cond() {
            if t.elapsed() > Duration::from_secs(10) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        true
    })
    .await
    .unwrap()
}

/// Sleeps on the wall clock without moving tokio's.
async fn wall_sleep(d: Duration) {
    tokio::task::spawn_blocking(move || std::thread::sleep(d))
        .await
        .unwrap();
}

/// Messages readable from the complete chunks on disk (the file has no summary yet).
fn on_disk(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let mut n = 0;
    for item in FrameReader::new("live.mcap", &bytes[..]) {
        match item {
            Ok(_) => n += 1,
            Err(FormatError::Truncated { .. }) => break,
            Err(e) => panic!("{e}"),
        }
    }
    n
}

/// The recording's chunks are closed on the daemon's clock, once per
/// `flush_interval_s` of tokio time, and not by the wall clock: seconds of data go by
/// with tokio's clock stopped and nothing is closed; at 999 ms of tokio time still
/// nothing; at 1 s the first chunk is on disk; one more per second after that.
#[tokio::test(start_paused = true)]
async fn a_live_recording_is_flushed_once_per_interval_of_the_daemons_clock() {
    let dir = tempfile::tempdir().unwrap();
    // Tokio's clock stands still through the start: the session's start is its zero.
    let t0 = Instant::now();
    let (server, app, view, path) = start_with_session(dir.path()).await;
    let entry = app.entry(&view.id).unwrap();
    let flush = entry
        .flush
        .clone()
        .expect("a recorded session has a flush handle");

    // 1 s of data (2048 S/s on 5 channels) and half a second more on the wall clock,
    // with tokio's clock standing still: no close.
    let e = entry.clone();
    assert!(wall_wait(move || e.shared.snapshot().progress.samples >= 5 * 2048).await);
    wall_sleep(Duration::from_millis(500)).await;
    assert_eq!(t0.elapsed(), Duration::ZERO, "tokio's clock stood still");
    assert_eq!(flush.flushes(), 0, "no close on the wall clock's account");
    assert_eq!(on_disk(&path), 0, "nothing on disk before the first close");

    advance(Duration::from_millis(999)).await;
    wall_sleep(Duration::from_millis(200)).await;
    assert_eq!(flush.flushes(), 0, "none at 999 ms");

    advance(Duration::from_millis(1)).await;
    let f = flush.clone();
    assert!(wall_wait(move || f.flushes() >= 1).await, "a close at 1 s");
    assert_eq!(flush.flushes(), 1);
    assert_eq!(t0.elapsed(), Duration::from_secs(1));
    let first = on_disk(&path);
    assert!(
        first > 10,
        "the session and its blocks are on disk: {first} messages"
    );

    for k in 2..=3u64 {
        // More data arrives on the wall clock, then tokio's next second passes.
        let (e, before) = (entry.clone(), entry.shared.snapshot().progress.samples);
        assert!(wall_wait(move || e.shared.snapshot().progress.samples > before).await);
        wall_sleep(Duration::from_millis(150)).await;
        advance(Duration::from_millis(999)).await;
        wall_sleep(Duration::from_millis(100)).await;
        assert_eq!(flush.flushes(), k - 1, "none before {k} s");
        advance(Duration::from_millis(1)).await;
        let f = flush.clone();
        assert!(
            wall_wait(move || f.flushes() >= k).await,
            "a close at {k} s"
        );
        assert_eq!(flush.flushes(), k);
    }
    assert!(on_disk(&path) > first, "each close adds to the file");

    let stopped = app.stop(&view.id).await.unwrap();
    assert_eq!(stopped.state, "stopped");
    assert!(!flush.request(), "the recorder has finished");
    assert!(info(&path).unwrap().complete);
    let closes = flush.flushes();
    assert!(closes >= 3, "{closes}");
    assert_eq!(app.live_figures().flushes, closes, "/metrics counts them");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// The shutdown timeout on tokio's clock: a client that never finishes its request
/// holds the HTTP server's graceful shutdown, so `Server::shutdown` ends at exactly
/// `shutdown_timeout_s` of tokio time (in much less wall time: tokio jumps to the
/// deadline once nothing else can happen). The session was stopped first and its
/// recording is complete.
#[tokio::test(start_paused = true)]
async fn shutdown_gives_up_at_exactly_its_timeout_on_the_paused_clock() {
    let dir = tempfile::tempdir().unwrap();
    let (server, app, view, path) = start_with_session(dir.path()).await;
    let stalled = common::stalled(server.addr).await;
    // Let the server take the connection and start reading the body.
    wall_sleep(Duration::from_millis(300)).await;

    let (t, wall) = (Instant::now(), std::time::Instant::now());
    let stopped = server.shutdown().await.unwrap();
    let (took, wall_took) = (t.elapsed(), wall.elapsed());
    println!("shutdown: {took:?} of tokio time, {wall_took:?} of wall time");
    assert_eq!(stopped, 1);
    assert_eq!(took, Duration::from_secs(10), "ended by the timeout, at it");
    assert!(wall_took < Duration::from_secs(5), "{wall_took:?}");
    assert_eq!(app.get(&view.id).unwrap().state, "stopped");
    assert!(info(&path).unwrap().complete);
    drop(stalled);
}

/// Without a stalled connection the shutdown does not wait for its timeout: stopping
/// a running session and closing the server take no tokio time at all (the stop is
/// the session thread's, on the wall clock).
#[tokio::test(start_paused = true)]
async fn shutdown_without_a_stalled_connection_takes_none_of_its_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let (server, app, view, path) = start_with_session(dir.path()).await;
    let e = app.entry(&view.id).unwrap();
    assert!(wall_wait(move || e.shared.snapshot().progress.samples > 0).await);
    let t = Instant::now();
    assert_eq!(server.shutdown().await.unwrap(), 1);
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "{:?} of tokio time",
        t.elapsed()
    );
    assert_eq!(app.get(&view.id).unwrap().state, "stopped");
    assert!(info(&path).unwrap().complete);
}
