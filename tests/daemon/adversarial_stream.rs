//! Live sessions never lose a received sample (issue 27, items 2 and 4), for every way
//! a session ends early and every source:
//! - a stream session stopped by `POST .../stop`, or by the daemon's shutdown (SIGTERM),
//!   while its producer is still connected: the recording holds every message of every
//!   chunk the daemon received, and the live view was within a second of them before
//!   the stop (the reader holds a live stream back at most `STREAM_HOLD_S`);
//! - a simulated session asked for a pace beyond the machine: every sample, every
//!   point, no drop, and the pace it achieved in the view.

use crate::common;

use common::{config, get, post, post_empty, start, wait_for};
use serde_json::{json, Value};
use stagecal::format::{FrameReader, RecordingWriter};
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation};
use std::io::Write;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const LONG: Duration = Duration::from_secs(120);

#[derive(Clone, Default)]
struct Sink(Arc<Mutex<Vec<u8>>>);

impl Write for Sink {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The twin's frames (paper-resolution-x at 2048 S/s: 25 s of data) as a format-v1
/// stream cut after its last chunk (no footer: the producer is still "acquiring"),
/// a chunk closed after each read, as `acquire --to` and the bridge write.
fn producer_stream() -> (Vec<u8>, usize, usize) {
    let mut c = SimConfig::preset("paper-resolution-x").unwrap();
    c.daq.sample_rate_hz = 2048.0;
    c.seed = 9;
    c.session.started_ns = 1_797_000_000_000_000_000;
    let frames: Vec<Frame> = Simulation::new(c).unwrap().collect();
    let sink = Sink::default();
    let mut w = RecordingWriter::streaming("producer", sink.clone()).unwrap();
    for f in &frames {
        w.write_frame(f).unwrap();
        if matches!(f, Frame::Block { block, .. } if block.channel == 3) {
            w.flush().unwrap();
        }
    }
    w.flush().unwrap();
    let blocks = frames
        .iter()
        .filter(|f| matches!(f, Frame::Block { .. }))
        .count();
    let commands = frames
        .iter()
        .filter(|f| matches!(f, Frame::Command { .. }))
        .count();
    let bytes = sink.0.lock().unwrap().clone();
    (bytes, blocks, commands)
}

/// Opens the stream request and sends `bytes` as one chunk of a chunked body, leaving
/// the body open (the producer is still connected).
async fn open_stream(addr: SocketAddr, id: &str, bytes: &[u8]) -> tokio::net::TcpStream {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST /api/v1/sessions/{id}/stream HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/x-mcap\r\nTransfer-Encoding: chunked\r\n\r\n{:x}\r\n",
        bytes.len()
    );
    s.write_all(head.as_bytes()).await.unwrap();
    s.write_all(bytes).await.unwrap();
    s.write_all(b"\r\n").await.unwrap();
    s.flush().await.unwrap();
    s
}

/// The blocks and commands of a session's recording, which must be complete.
fn recorded(dir: &std::path::Path, id: &str) -> (usize, usize) {
    let path = dir.join("recordings").join(format!("{id}.mcap"));
    let info = stagecal::format::info::info(&path).unwrap();
    assert!(info.complete, "{}: not complete: {info:?}", path.display());
    let mut blocks = 0;
    let mut commands = 0;
    for f in FrameReader::open(&path).unwrap() {
        match f.unwrap() {
            Frame::Block { .. } => blocks += 1,
            Frame::Command { .. } => commands += 1,
            _ => {}
        }
    }
    (blocks, commands)
}

/// How a stream session is ended while its producer is connected.
#[derive(Debug, Clone, Copy)]
enum End {
    StopRequest,
    Shutdown,
}

async fn stream_then(end: End) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let r = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "stream"}}),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    let (bytes, blocks, commands) = producer_stream();
    let mut conn = open_stream(addr, &id, &bytes).await;
    let view = settled_view(addr, &id).await;
    // The live view is within the reader's hold (1 s of log time) of what was sent,
    // not 256 messages (about 6 s here) behind it.
    let elapsed = view["progress"]["elapsed_s"].as_f64().unwrap();
    // A stream is paced by its producer: no pace of its own to report.
    assert!(view["progress"]["achieved_speed"].is_null(), "{view}");
    assert!(
        elapsed >= 25.0 - 1.6,
        "{end:?}: the live view shows {elapsed} s of the 25 s received: {view}"
    );
    match end {
        End::StopRequest => {
            let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
            assert!(
                r.status == 200 || r.status == 202,
                "stop: {} {}",
                r.status,
                r.text()
            );
            let v = wait_for("the session to end", LONG, || async {
                let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
                (v["state"] != "running").then_some(v)
            })
            .await;
            assert_eq!(v["state"], "stopped", "{v}");
            // The producer hears that the session was stopped (409), and that everything
            // received before is recorded.
            let mut answer = Vec::new();
            let _ = tokio::time::timeout(LONG, conn.read_to_end(&mut answer)).await;
            let answer = String::from_utf8_lossy(&answer);
            assert!(answer.starts_with("HTTP/1.1 409"), "{answer}");
            server.shutdown().await.unwrap();
        }
        End::Shutdown => {
            server.shutdown().await.unwrap();
        }
    }
    let (got_blocks, got_commands) = recorded(dir.path(), &id);
    assert_eq!(
        (got_blocks, got_commands),
        (blocks, commands),
        "{end:?}: blocks and commands recorded vs received"
    );
}

/// Waits until the session has taken in everything it will of what was sent: its
/// sample count stops growing (over a second of wall time).
async fn settled_view(addr: SocketAddr, id: &str) -> Value {
    let mut prev = -1i64;
    let deadline = tokio::time::Instant::now() + LONG;
    loop {
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        let n = v["progress"]["samples"].as_i64().unwrap_or(0);
        if n > 0 && n == prev {
            return v;
        }
        prev = n;
        assert!(
            tokio::time::Instant::now() < deadline,
            "the session never settled: {v}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_stopped_by_request_records_every_message_received() {
    stream_then(End::StopRequest).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_stopped_by_shutdown_records_every_message_received() {
    stream_then(End::Shutdown).await;
}

/// The instance: the throughput preset (102.4 kS/s, five channels, 43 s) at
/// 1000 times real time, far beyond this machine: a twin that kept a wall-clock pace by
/// dropping what it could not make in time would end `finished` with part of its 43 s
/// and commands without a point. Every sample and point must be there, and the view
/// say how fast it really ran.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_twin_faster_than_the_machine_loses_nothing_and_says_its_pace() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let r = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "sim", "preset": "throughput", "speed": 1000}, "record": true}),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    let v = wait_for("the session to end", Duration::from_secs(600), || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["state"] != "running").then_some(v)
    })
    .await;
    assert_eq!(v["state"], "finished", "{v}");
    let p = &v["progress"];
    assert_eq!(p["dropped_samples"], 0, "{v}");
    assert_eq!(p["points"], p["planned"], "{v}");
    let sim = Simulation::new(SimConfig::preset("throughput").unwrap()).unwrap();
    let want_s = sim.total_samples() as f64 / 102_400.0;
    let got_s = p["elapsed_s"].as_f64().unwrap();
    assert!((got_s - want_s).abs() < 0.2, "{got_s} s of {want_s} s: {v}");
    let pace = p["achieved_speed"].as_f64().unwrap();
    assert!(
        pace > 0.0 && pace < 1000.0,
        "this machine does not run 5 x 102.4 kS/s at 1000x real time; achieved_speed {pace}"
    );
    server.shutdown().await.unwrap();
    let (blocks, _) = recorded(dir.path(), &id);
    let per_channel = sim.total_samples().div_ceil(10_240);
    assert_eq!(blocks as u64, 5 * per_channel, "blocks recorded");
}
