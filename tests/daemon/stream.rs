//! Stream sessions (`{"source": {"kind": "stream"}}`) on a daemon at 127.0.0.1:0:
//! - `stagecal acquire --to URL` drives one to `finished`, and the report the daemon
//!   stored is `replay` of the recording it wrote (the library's and the CLI's);
//! - malformed streams (no session header, a schema that is not format v1, samples
//!   going backwards, a topic that is the daemon's own) each get 422 naming the topic,
//!   field and time, and the session `failed` with a complete recording of everything
//!   received before;
//! - a connection closed mid-stream leaves an `interrupted` session and a complete
//!   recording of every chunk received; a second producer gets 409; a stream request
//!   that is not the kind alone gets 422; a stream longer than `max_body_bytes` and
//!   `request_timeout_s` goes through;
//! - a stream whose header names an overdue instrument is refused (422) unless its
//!   request allowed it.

use crate::common;

use common::{config, get, post, request, start, wait_for};
use serde_json::{json, Value};
use stagecal::format::{FrameReader, RecordingWriter};
use stagecal::model::Frame;
use stagecal::pipeline::replay::replay_file;
use stagecal::report::{Report, RunReport};
use stagecal::source::sim::{SimConfig, Simulation};
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::AsyncWriteExt;

const LONG: Duration = Duration::from_secs(60);

async fn create_stream(addr: SocketAddr) -> String {
    let r = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "stream"}}),
    )
    .await;
    assert_eq!(r.status, 201, "create: {}", r.text());
    let v = r.json();
    assert_eq!(v["state"], "running", "{v}");
    // The source as shown is what was asked for: not the twin's default preset and
    // pace, which a stream session never uses.
    assert_eq!(v["source"], json!({"kind": "stream"}), "{v}");
    v["id"].as_str().unwrap().to_string()
}

async fn wait_ended(addr: SocketAddr, id: &str) -> Value {
    wait_for("the session to end", LONG, || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["state"] != "running").then_some(v)
    })
    .await
}

/// The twin's frames (2048 S/s, paper-resolution-x, 25 s), its header first.
fn twin() -> Vec<Frame> {
    let mut c = SimConfig::preset("paper-resolution-x").unwrap();
    c.daq.sample_rate_hz = 2048.0;
    c.seed = 5;
    c.session.started_ns = 1_797_000_000_000_000_000;
    Simulation::new(c).unwrap().collect()
}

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

/// `frames` as a format-v1 stream, a chunk closed after each block of the last
/// channel; `finish`: with its footer, else cut after the last closed chunk.
fn stream_of(frames: &[Frame], finish: bool) -> Vec<u8> {
    let sink = Sink::default();
    let mut w = RecordingWriter::streaming("test stream", sink.clone()).unwrap();
    for f in frames {
        w.write_frame(f).unwrap();
        if matches!(f, Frame::Block { block, .. } if block.channel == 3) {
            w.flush().unwrap();
        }
    }
    w.flush().unwrap();
    if finish {
        w.finish().unwrap();
    }
    let bytes = sink.0.lock().unwrap().clone();
    bytes
}

fn blocks(frames: &[Frame]) -> usize {
    frames
        .iter()
        .filter(|f| matches!(f, Frame::Block { .. }))
        .count()
}

/// The session's recording: complete (it has its summary), and its frames.
fn recorded(dir: &std::path::Path, id: &str) -> (PathBuf, Vec<Frame>) {
    let path = dir.join("recordings").join(format!("{id}.mcap"));
    let info = stagecal::format::info::info(&path).unwrap();
    // A stream refused before its first message leaves a finished file with none.
    let empty = info.summary_messages == Some(0);
    assert!(
        info.complete || empty,
        "{}: not complete: {info:?}",
        path.display()
    );
    let frames: Vec<Frame> = FrameReader::open(&path)
        .unwrap()
        .filter_map(Result::ok)
        .collect();
    (path, frames)
}

async fn post_stream(addr: SocketAddr, id: &str, bytes: &[u8]) -> common::Resp {
    request(
        addr,
        "POST",
        &format!("/api/v1/sessions/{id}/stream"),
        &[("Content-Type", "application/x-mcap")],
        Some(bytes),
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acquire_to_drives_a_stream_session_to_finished_and_its_report_is_the_replay() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let bin = env!("CARGO_BIN_EXE_stagecal");
    let mut cmd = std::process::Command::new(bin);
    cmd.args(["acquire", "--preset", "paper-resolution-x", "--seed", "3"])
        .args(["--sample-rate", "10240", "--speed", "50", "--to"])
        .arg(format!("http://{addr}"));
    let out = tokio::task::spawn_blocking(move || cmd.output())
        .await
        .unwrap()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "acquire --to: {:?}\nstdout: {text}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.starts_with("finished "), "{text}");
    let list = get(addr, "/api/v1/sessions").await.json();
    let id = list["sessions"][0]["id"].as_str().unwrap().to_string();
    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "finished", "{view}");
    assert_eq!(view["kind"], "program");
    let (path, frames) = recorded(dir.path(), &id);
    let Some(Frame::Session { session, .. }) = frames.first() else {
        panic!("the recording starts with its /session")
    };
    assert_eq!(
        session.session_id, id,
        "the twin's header names the daemon's session"
    );
    // The view names the producer's program, from its header: not "stream" alone.
    let program = session.program.as_ref().unwrap();
    assert_eq!(view["program"]["name"], program.name.as_str(), "{view}");
    let planned = program.planned.unwrap().commands;
    assert_eq!(view["program"]["planned"]["commands"], planned, "{view}");
    assert_eq!(view["progress"]["planned"], planned, "{view}");
    // The stored report (the store's row, once persisted) is the replay.
    let store = server.app.store.clone();
    let row = wait_for("the stored result", LONG, || {
        let (store, id) = (store.clone(), id.clone());
        async move {
            store
                .get_session(&id)
                .unwrap()
                .filter(|r| r.state == "finished")
        }
    })
    .await;
    assert_eq!(view["source"], json!({"kind": "stream"}), "{view}");
    assert_eq!(row.source_json, r#"{"kind":"stream"}"#);
    let stored: Report = serde_json::from_str(row.report_json.as_deref().unwrap()).unwrap();
    let stored: &RunReport = &stored.runs[0];
    let replayed = replay_file(&path, &cfg.capture, &|_| {}).unwrap();
    assert_eq!(stored.points.len(), 21, "{:?}", stored.stats.warnings);
    assert_eq!(
        stored, &replayed,
        "the stored run vs replay of its recording"
    );
    // And `stagecal replay` of the file says the same numbers.
    let out = std::process::Command::new(bin)
        .args(["replay", "--format", "json"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cli: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(cli["runs"][0], serde_json::to_value(stored).unwrap());
    server.shutdown().await.unwrap();
}

/// Posts `bytes` into a fresh stream session: asserts 422 with `needle` in the
/// message and a failed session with `needle` in its error; returns the recording's
/// frames.
async fn refused(
    addr: SocketAddr,
    dir: &std::path::Path,
    bytes: &[u8],
    needle: &str,
) -> Vec<Frame> {
    let id = create_stream(addr).await;
    let r = post_stream(addr, &id, bytes).await;
    assert_eq!(r.status, 422, "{}", r.text());
    let msg = r.json()["error"]["message"].as_str().unwrap().to_string();
    assert!(msg.contains(needle), "{needle:?} not in {msg:?}");
    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "failed", "{view}");
    assert!(view["error"].as_str().unwrap().contains(needle), "{view}");
    recorded(dir, &id).1
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_streams_get_the_readers_error_and_lose_nothing_received() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let frames = twin();
    let head: Vec<Frame> = frames[..41].to_vec();
    let sent = blocks(&head);
    assert!(sent >= 20, "{sent}");

    // No session header: nothing before it to keep.
    let rec = refused(
        addr,
        dir.path(),
        &stream_of(&frames[1..20], true),
        "no /session message before the first message (/daq/ai0",
    )
    .await;
    assert!(rec.is_empty(), "{} frames", rec.len());

    // Samples going backwards: every block before the bad one is recorded.
    let mut back = head.clone();
    let Some(Frame::Block {
        log_time,
        publish_time,
        block,
    }) = head
        .iter()
        .find(|f| matches!(f, Frame::Block { .. }))
        .cloned()
    else {
        unreachable!()
    };
    back.push(Frame::Block {
        log_time: log_time + 60_000_000_000 / 10,
        publish_time,
        block,
    });
    let rec = refused(
        addr,
        dir.path(),
        &stream_of(&back, true),
        "topic /daq/ai0, field first_sample",
    )
    .await;
    assert_eq!(blocks(&rec), sent, "the blocks received before");
    assert!(matches!(rec[0], Frame::Session { .. }));

    // A schema that is not format v1's.
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
    let Frame::Session { log_time, session } = &frames[0] else {
        unreachable!()
    };
    let spec = stagecal::format::TopicKind::Session.spec();
    let s = w
        .add_schema(spec.schema_name, spec.schema_encoding, spec.schema_data)
        .unwrap();
    let ch = w
        .add_channel(s, "/session", "json", &Default::default())
        .unwrap();
    let header = |channel_id, t| mcap::records::MessageHeader {
        channel_id,
        sequence: 0,
        log_time: t,
        publish_time: t,
    };
    w.write_to_known_channel(
        &header(ch, *log_time),
        &serde_json::to_vec(session).unwrap(),
    )
    .unwrap();
    let bad = w.add_schema("lab.Samples", "protobuf", b"x").unwrap();
    let ch = w
        .add_channel(bad, "/daq/ai0", "protobuf", &Default::default())
        .unwrap();
    w.write_to_known_channel(&header(ch, log_time + 100_000_000), &[8, 0])
        .unwrap();
    w.finish().unwrap();
    let bytes = w.into_inner().into_inner();
    let rec = refused(
        addr,
        dir.path(),
        &bytes,
        "topic /daq/ai0: unknown schema lab.Samples (protobuf), expected stagecal.v1.SampleBlock",
    )
    .await;
    // The header received before, and the daemon's word that the program is partial.
    assert!(matches!(rec[0], Frame::Session { .. }), "{rec:?}");
    assert!(
        matches!(&rec[1..], [Frame::Event { event, .. }] if event.code == "session_stopped"),
        "{rec:?}"
    );

    // A topic the daemon writes itself.
    let mut own = head.clone();
    own.push(Frame::Event {
        log_time: log_time + 200_000_000,
        event: stagecal::model::Event {
            level: stagecal::model::Level::Warn,
            code: "overrun".into(),
            message: "a producer's event".into(),
            channel: None,
        },
    });
    own.sort_by_key(Frame::log_time);
    let rec = refused(
        addr,
        dir.path(),
        &stream_of(&own, true),
        "topic /events, log time",
    )
    .await;
    assert!(matches!(rec[0], Frame::Session { .. }));
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_closed_connection_leaves_an_interrupted_session_and_a_complete_recording() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let frames = twin();
    // More than the reader's reorder window (256 messages), so frames flow before the end.
    let head: Vec<Frame> = frames[..601].to_vec();
    let bytes = stream_of(&head, false);
    let id = create_stream(addr).await;
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = format!(
        "POST /api/v1/sessions/{id}/stream HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/x-mcap\r\nContent-Length: {}\r\n\r\n",
        bytes.len() + 1_000_000
    );
    s.write_all(req.as_bytes()).await.unwrap();
    s.write_all(&bytes).await.unwrap();
    s.flush().await.unwrap();
    // A second producer meanwhile (once the first one's samples arrive, so that it is
    // attached): one per session.
    wait_for("the first producer's samples", LONG, || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["progress"]["samples"].as_u64() > Some(0)).then_some(())
    })
    .await;
    let r = post_stream(addr, &id, &bytes).await;
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("already streams"), "{}", r.text());
    drop(s);
    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "interrupted", "{view}");
    let err = view["error"].as_str().unwrap();
    assert!(err.contains("ended before its end"), "{err}");
    let (path, rec) = recorded(dir.path(), &id);
    assert_eq!(
        blocks(&rec),
        blocks(&head),
        "every block of the closed chunks"
    );
    // The recording is a partial program, and says so to a replay.
    let replayed = replay_file(&path, &Default::default(), &|_| {}).unwrap();
    let live: Report = serde_json::from_value(view["report"].clone()).unwrap();
    assert_eq!(
        live.runs[0], replayed,
        "live vs replay of an interrupted stream"
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_request_is_the_kind_alone_and_the_limits_do_not_cut_a_stream() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.request_timeout_s = 0.5;
    let server = start(&cfg).await;
    let addr = server.addr;
    for body in [
        json!({"kind": "interactive", "source": {"kind": "stream"}}),
        json!({"source": {"kind": "stream", "seed": 4}}),
    ] {
        let r = post(addr, "/api/v1/sessions", &body).await;
        assert_eq!(r.status, 422, "{body}: {}", r.text());
    }
    // Not a stream session: 409; an unknown one: 404.
    let r = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 1, "sample_rate_hz": 2048}}),
    )
    .await;
    let sim = r.json()["id"].as_str().unwrap().to_string();
    assert_eq!(post_stream(addr, &sim, b"x").await.status, 409);
    assert_eq!(post_stream(addr, "nope", b"x").await.status, 404);
    // A whole program (~1 MB, longer than max_body_bytes = 64 KiB), slowly: past the
    // request timeout of 0.5 s.
    let frames = twin();
    let bytes = stream_of(&frames, true);
    assert!(
        bytes.len() > cfg.daemon.max_body_bytes * 4,
        "{}",
        bytes.len()
    );
    let id = create_stream(addr).await;
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = format!(
        "POST /api/v1/sessions/{id}/stream HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/x-mcap\r\nContent-Length: {}\r\n\r\n",
        bytes.len()
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let (a, b) = bytes.split_at(bytes.len() / 2);
    s.write_all(a).await.unwrap();
    tokio::time::sleep(Duration::from_millis(800)).await;
    s.write_all(b).await.unwrap();
    let mut answer = Vec::new();
    tokio::io::AsyncReadExt::read_to_end(&mut s, &mut answer)
        .await
        .unwrap();
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "finished", "{view}");
    let (_, rec) = recorded(dir.path(), &id);
    assert_eq!(blocks(&rec), blocks(&frames));
    let _ = post(addr, &format!("/api/v1/sessions/{sim}/stop"), &json!({})).await;
    server.shutdown().await.unwrap();
}

/// A stop while the producer is still sending: every byte the daemon says it read is
/// recorded. The answer's byte count, read back as a stream of that many bytes, holds
/// exactly the blocks the recording has (none lost between the connection and the
/// decoder).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stop_while_streaming_records_every_byte_the_daemon_read() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let bytes = stream_of(&twin(), false);
    let id = create_stream(addr).await;
    let s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let (mut rd, mut wr) = s.into_split();
    let req = format!(
        "POST /api/v1/sessions/{id}/stream HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/x-mcap\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        bytes.len()
    );
    wr.write_all(req.as_bytes()).await.unwrap();
    // The producer sends in small pieces, as a DAQ does, for a few seconds.
    let body = bytes.clone();
    let producer = tokio::spawn(async move {
        for piece in body.chunks(512) {
            if wr.write_all(piece).await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(3)).await;
        }
        wr
    });
    wait_for("the producer's samples", LONG, || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["progress"]["samples"].as_u64() > Some(0)).then_some(())
    })
    .await;
    let r = post(addr, &format!("/api/v1/sessions/{id}/stop"), &json!({})).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let mut answer = Vec::new();
    tokio::time::timeout(LONG, async {
        use tokio::io::AsyncReadExt;
        let mut buf = [0u8; 4096];
        while !String::from_utf8_lossy(&answer).contains("bytes read") {
            match rd.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => answer.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await
    .expect("the producer's answer");
    producer.abort();
    let answer = String::from_utf8_lossy(&answer).into_owned();
    assert!(answer.starts_with("HTTP/1.1 409"), "{answer}");
    let read: usize = answer
        .split("streamed (")
        .nth(1)
        .and_then(|t| t.split(" bytes read").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no byte count in {answer}"));
    assert!(read > 0 && read < bytes.len(), "{read} of {}", bytes.len());
    let view = wait_ended(addr, &id).await;
    assert_eq!(view["state"], "stopped", "{view}");
    let (_, rec) = recorded(dir.path(), &id);
    let taken: Vec<Frame> = FrameReader::new(
        "the bytes read",
        std::io::Cursor::new(bytes[..read].to_vec()),
    )
    .filter_map(Result::ok)
    .collect();
    assert_eq!(
        blocks(&rec),
        blocks(&taken),
        "blocks of the {read} bytes read that the recording lacks"
    );
    server.shutdown().await.unwrap();
}

/// A stream whose header names a sensor past its calibration due date in the register
/// (`S-X`, due yesterday) ends `failed` on its header, its producer answered 422 naming
/// the instrument and the date, the header recorded; asked with `allow_overdue`, the
/// same stream runs to `finished` and its report says the instrument was overdue.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_naming_an_overdue_instrument_is_refused_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.enabled = false;
    cfg.assets.file = Some(super::assets::register(dir.path()));
    let server = start(&cfg).await;
    let addr = server.addr;
    let mut c = SimConfig::preset("paper-resolution-x").unwrap();
    c.daq.sample_rate_hz = 2048.0;
    c.seed = 5;
    // Measured today: the instrument was overdue on the run's day too.
    c.session.started_ns = stagecal::clock::now_ns();
    for (role, serial) in [
        (stagecal::model::Role::Input, "S-IN"),
        (stagecal::model::Role::X, "S-X"),
        (stagecal::model::Role::Y, "S-Y"),
        (stagecal::model::Role::Z, "S-Z"),
    ] {
        c.session.sensor_serials.insert(role, serial.into());
    }
    let frames: Vec<Frame> = Simulation::new(c).unwrap().collect();
    let bytes = stream_of(&frames, true);
    let due = chrono::Utc::now()
        .date_naive()
        .checked_sub_days(chrono::Days::new(1))
        .unwrap();

    let id = create_stream(addr).await;
    let r = post_stream(addr, &id, &bytes).await;
    assert_eq!(r.status, 422, "{}", r.text());
    let want = format!(
        "instrument S-X is overdue for calibration: its certificate C-S-X was due on {due}"
    );
    assert!(r.text().contains(&want), "{}", r.text());
    assert!(r.text().contains("allow_overdue"), "{}", r.text());
    let v = wait_ended(addr, &id).await;
    assert_eq!(v["state"], "failed", "{v}");
    let (_, kept) = recorded(dir.path(), &id);
    assert!(
        matches!(kept.first(), Some(Frame::Session { .. })),
        "the header is recorded"
    );

    let r = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "stream", "allow_overdue": true}}),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(
        r.json()["source"],
        json!({"kind": "stream", "allow_overdue": true})
    );
    let id = r.json()["id"].as_str().unwrap().to_string();
    let r = post_stream(addr, &id, &bytes).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let v = wait_ended(addr, &id).await;
    assert_eq!(v["state"], "finished", "{v}");
    assert!(v.to_string().contains(&want), "the run warns: {v}");
    // A stream source has no other field of the twin's.
    let r = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "stream", "allow_overdue": true, "preset": "paper-x"}}),
    )
    .await;
    assert_eq!(r.status, 422, "{}", r.text());
    server.shutdown().await.unwrap();
}
