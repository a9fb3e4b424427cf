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
//! The tests are in `tests/daemon/`: `sessions`, `ids`, `lists`, `reports`, `errors`, `metrics`,
//! `shutdown`; the
//! helpers they share are here. The same test binary holds the daemon's other subjects
//! as modules: faults, hardening, paused timers, the daemon as a process, data safety,
//! stream sessions, the Foxglove live view and cross-site requests.
//!
//! The daemon's timers on tokio's paused clock (flush cadence, shutdown timeout) are
//! in tests/daemon/daemon_pause.rs; the shutdown timeout is also tested here on the real
//! clock, with a short timeout.

#[path = "../common/mod.rs"]
mod common;

use common::{
    assert_error, assert_error_field, config, get, metric, post, post_empty, request, start,
    wait_for, Resp, Sse,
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

// The daemon's other subjects, each a module of this one test binary (each binary
// links the whole crate, so fewer binaries build and link faster).
mod adversarial_stream;
mod archive;
mod assets;
mod central;
mod cross_site;
mod daemon_faults;
mod daemon_hardening;
mod daemon_pause;
mod daemon_process;
mod data_safety;
mod foxglove;
mod stream;
mod tls;
mod users;

mod compare;
mod confined;
mod errors;
mod ids;
mod lists;
mod metrics;
mod reports;
mod sessions;
mod shutdown;
