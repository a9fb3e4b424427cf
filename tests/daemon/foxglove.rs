//! The Foxglove live view, in process: a WebSocket client speaking the Foxglove protocol
//! (subprotocol `foxglove.sdk.v1`, tokio-tungstenite) against `Server::start` with
//! `[foxglove]` on `127.0.0.1:0`, and against the live view's own API.
//!
//! - a session at speed 20: every message decoded with the advertised schema (protobuf
//!   dynamically, from the advertised descriptor set; JSON checked against its schema's
//!   name), the points equal to the stored report's, every message byte-equal (with its
//!   log time) to one of the recording's;
//! - a slow subscriber (it never reads) costs the session no sample, and a fast one next
//!   to it still gets every point;
//! - a full queue drops and counts, never waits;
//! - the latency from a block's tap call to its arrival at a subscriber (printed:
//!   `cargo test --test daemon foxglove::latency -- --nocapture`).

use crate::common;

use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use serde_json::{json, Value};
use stagecal::daemon::foxglove::Foxglove;
use stagecal::format::recorder::RecordMsg;
use stagecal::format::TopicKind;
use stagecal::pipeline::tap::Tap;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

const SUBPROTOCOL: &str = "foxglove.sdk.v1";

fn b64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let bytes: Vec<u8> = s.bytes().filter(|&c| c != b'=').collect();
    let mut out = Vec::new();
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= (val(c) as u32) << (18 - 6 * i);
        }
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

/// One message received on a subscription.
#[derive(Debug, Clone)]
struct Data {
    channel: u64,
    log_time: u64,
    payload: Vec<u8>,
    at: Instant,
}

/// A Foxglove client.
struct Viewer {
    ws: WebSocketStream<MaybeTlsStream<TcpStream>>,
    /// Advertised channels by id.
    channels: HashMap<u64, Value>,
    /// Unadvertised channel ids.
    gone: BTreeSet<u64>,
    /// Subscription id → channel id.
    subs: HashMap<u32, u64>,
    next_sub: u32,
}

impl Viewer {
    async fn connect(addr: SocketAddr) -> Viewer {
        Viewer::connect_with(addr, None).await
    }

    /// A client whose socket receive buffer is `rcvbuf` bytes (a slow reader's socket
    /// then fills at once, and the server's outbox for it soon after).
    async fn connect_with(addr: SocketAddr, rcvbuf: Option<u32>) -> Viewer {
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut()
            .insert("sec-websocket-protocol", SUBPROTOCOL.parse().unwrap());
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        if let Some(n) = rcvbuf {
            sock.set_recv_buffer_size(n).unwrap();
        }
        let stream = sock.connect(addr).await.unwrap();
        let (ws, resp) = tokio_tungstenite::client_async(req, MaybeTlsStream::Plain(stream))
            .await
            .unwrap();
        assert_eq!(
            resp.headers()
                .get("sec-websocket-protocol")
                .and_then(|v| v.to_str().ok()),
            Some(SUBPROTOCOL)
        );
        let mut v = Viewer {
            ws,
            channels: HashMap::new(),
            gone: BTreeSet::new(),
            subs: HashMap::new(),
            next_sub: 1,
        };
        match v.next(Duration::from_secs(10)).await {
            Some(Err(info)) => assert_eq!(info["op"], "serverInfo", "{info}"),
            other => panic!("expected serverInfo first, got {other:?}"),
        }
        v
    }

    /// The next message: `Ok` data, or `Err` a JSON op (advertisements are noted).
    async fn next(&mut self, timeout: Duration) -> Option<Result<Data, Value>> {
        loop {
            let msg = tokio::time::timeout(timeout, self.ws.next())
                .await
                .ok()??
                .expect("a WebSocket message");
            match msg {
                Message::Text(t) => {
                    let v: Value = serde_json::from_str(&t).unwrap();
                    match v["op"].as_str() {
                        Some("advertise") => {
                            for c in v["channels"].as_array().unwrap() {
                                self.channels.insert(c["id"].as_u64().unwrap(), c.clone());
                            }
                        }
                        // The SDK queues an advertisement before it registers the
                        // channel for the client: a subscription sent back at once can
                        // arrive in between. Forget it (`watch` subscribes again).
                        Some("status")
                            if v["message"]
                                .as_str()
                                .is_some_and(|m| m.starts_with("Unknown channel ID: ")) =>
                        {
                            let m = v["message"].as_str().unwrap();
                            let id: u64 = m.rsplit(' ').next().unwrap().parse().unwrap();
                            self.subs.retain(|_, c| *c != id);
                            tokio::time::sleep(Duration::from_millis(50)).await;
                        }
                        Some("unadvertise") => {
                            for id in v["channelIds"].as_array().unwrap() {
                                self.gone.insert(id.as_u64().unwrap());
                            }
                        }
                        _ => {}
                    }
                    return Some(Err(v));
                }
                Message::Binary(b) => {
                    assert_eq!(b[0], 1, "binary opcode");
                    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                    let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                    let channel = *self.subs.get(&sub).expect("a known subscription");
                    return Some(Ok(Data {
                        channel,
                        log_time,
                        payload: b[13..].to_vec(),
                        at: Instant::now(),
                    }));
                }
                _ => {}
            }
        }
    }

    /// The advertised channels whose metadata names `session`.
    fn of(&self, session: &str) -> Vec<u64> {
        let mut v: Vec<u64> = self
            .channels
            .iter()
            .filter(|(_, c)| c["metadata"]["session_id"] == session)
            .map(|(id, _)| *id)
            .collect();
        v.sort();
        v
    }

    async fn subscribe(&mut self, channels: &[u64]) {
        let mut subs = Vec::new();
        for &c in channels {
            if self.subs.values().any(|&s| s == c) {
                continue;
            }
            self.subs.insert(self.next_sub, c);
            subs.push(json!({"id": self.next_sub, "channelId": c}));
            self.next_sub += 1;
        }
        if !subs.is_empty() {
            let m = json!({"op": "subscribe", "subscriptions": subs}).to_string();
            self.ws.send(Message::Text(m.into())).await.unwrap();
        }
    }

    /// Subscribes to `session`'s channels as they come and collects its messages until
    /// they are all unadvertised (the session ended).
    async fn watch(&mut self, session: &str, deadline: Duration) -> Vec<Data> {
        let until = Instant::now() + deadline;
        let mut got = Vec::new();
        loop {
            let mine = self.of(session);
            if !mine.is_empty() && mine.iter().all(|c| self.gone.contains(c)) {
                return got;
            }
            assert!(
                Instant::now() < until,
                "session {session} did not end in time"
            );
            self.subscribe(&mine).await;
            if let Some(Ok(d)) = self.next(Duration::from_millis(500)).await {
                got.push(d);
            }
        }
    }
}

fn config(dir: &std::path::Path) -> stagecal::config::Config {
    let mut c = common::config(dir);
    c.foxglove.enabled = Some(true);
    c.foxglove.bind = "127.0.0.1:0".into();
    c
}

/// A program session at speed 20 of `targets` targets from 10 to 340 µm of input.
fn session_body(targets: usize) -> Value {
    let t: Vec<f64> = (0..targets)
        .map(|i| 10.0 + 330.0 * i as f64 / (targets.max(2) - 1) as f64)
        .collect();
    json!({
        "kind": "program",
        "source": {"kind": "sim", "preset": "paper-x", "seed": 5, "speed": 20, "targets_um": t},
        "record": true
    })
}

/// Decodes one message with its channel's advertisement alone, as the app does.
fn decode(ad: &Value, payload: &[u8]) -> Value {
    match (ad["encoding"].as_str(), ad["schemaEncoding"].as_str()) {
        (Some("protobuf"), Some("protobuf")) => {
            let pool = prost_reflect::DescriptorPool::decode(
                b64(ad["schema"].as_str().unwrap()).as_slice(),
            )
            .expect("the advertised FileDescriptorSet");
            let desc = pool
                .get_message_by_name(ad["schemaName"].as_str().unwrap())
                .expect("the advertised schema name is in the set");
            let m = prost_reflect::DynamicMessage::decode(desc, payload).expect("a block");
            let field = |n: &str| m.get_field_by_name(n).expect(n).into_owned();
            let counts = match field("counts") {
                prost_reflect::Value::List(l) => l.len(),
                other => panic!("counts is {other:?}"),
            };
            json!({
                "channel": field("channel").as_u32(),
                "first_sample": field("first_sample").as_u64(),
                "counts": counts,
            })
        }
        (Some("json"), Some("jsonschema")) => {
            let schema: Value = serde_json::from_str(ad["schema"].as_str().unwrap()).unwrap();
            assert_eq!(schema["title"], ad["schemaName"]);
            let v: Value = serde_json::from_slice(payload).expect("a JSON message");
            assert!(v.is_object());
            v
        }
        other => panic!("unexpected encodings {other:?} on {}", ad["topic"]),
    }
}

/// Messages by topic: {(log time, bytes)}.
type Recorded = BTreeMap<String, BTreeSet<(u64, Vec<u8>)>>;

/// The recording's messages: topic → {(log time, bytes)}, and each topic's schema.
fn recorded(path: &std::path::Path) -> (Recorded, BTreeMap<String, (String, String, String)>) {
    let bytes = std::fs::read(path).unwrap();
    let mut msgs = Recorded::new();
    let mut specs = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let s = m.channel.schema.as_ref().unwrap();
        specs.insert(
            m.channel.topic.clone(),
            (
                s.name.clone(),
                s.encoding.clone(),
                m.channel.message_encoding.clone(),
            ),
        );
        msgs.entry(m.channel.topic.clone())
            .or_default()
            .insert((m.log_time, m.data.to_vec()));
    }
    (msgs, specs)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn live_session_in_foxglove_equals_its_report_and_recording() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = common::start(&cfg).await;
    let fox = server.foxglove.expect("the live view is on");
    let mut fast = Viewer::connect(fox).await;
    // The slow subscriber: connected and subscribed like the other, then reads nothing
    // until the session has ended (its socket buffer is small: the server's outbox for
    // it fills, and the SDK drops its oldest messages).
    let mut slow = Viewer::connect_with(fox, Some(4096)).await;

    // About 4000 messages (30 targets): more than the slow client's outbox and socket hold.
    let created = common::post(server.addr, "/api/v1/sessions", &session_body(30)).await;
    assert_eq!(created.status, 201, "{}", created.text());
    let id = created.json()["id"].as_str().unwrap().to_string();
    let until = Instant::now() + Duration::from_secs(10);
    while slow.of(&id).len() < 6 {
        assert!(
            Instant::now() < until,
            "the slow subscriber saw no advertisement"
        );
        slow.next(Duration::from_millis(200)).await;
    }
    let mine = slow.of(&id);
    slow.subscribe(&mine).await;

    let got = fast.watch(&id, Duration::from_secs(240)).await;
    // Now the slow one reads what it was left.
    let mut slow_got = 0usize;
    while let Some(m) = slow.next(Duration::from_secs(2)).await {
        slow_got += usize::from(m.is_ok());
    }
    assert!(
        slow_got > 0 && slow_got < got.len(),
        "the slow subscriber got {slow_got} messages, the fast one {}: it was not dropped from",
        got.len()
    );
    let view = common::wait_for("the session's result", Duration::from_secs(30), || async {
        let v = common::get(server.addr, &format!("/api/v1/sessions/{id}"))
            .await
            .json();
        (v["state"] != "running" && v["report"].is_object()).then_some(v)
    })
    .await;
    assert_eq!(view["state"], "finished", "{view}");
    assert_eq!(
        view["progress"]["dropped_samples"], 0,
        "a slow subscriber cost samples"
    );

    // The topics are the recording's, one set, with the recording's own names (a lone
    // session), schemas and encodings.
    let rec = dir.path().join("recordings").join(format!("{id}.mcap"));
    let (recorded, specs) = recorded(&rec);
    let mut by_topic: BTreeMap<String, Vec<&Data>> = BTreeMap::new();
    for d in &got {
        by_topic
            .entry(
                fast.channels[&d.channel]["topic"]
                    .as_str()
                    .unwrap()
                    .to_string(),
            )
            .or_default()
            .push(d);
    }
    for c in fast.of(&id) {
        let ad = &fast.channels[&c];
        let topic = ad["topic"].as_str().unwrap();
        let kind = TopicKind::parse(topic)
            .unwrap_or_else(|| panic!("{topic} is not a topic of the format"));
        let spec = kind.spec();
        assert_eq!(ad["schemaName"], spec.schema_name, "{topic}");
        assert_eq!(ad["encoding"], spec.message_encoding, "{topic}");
        assert_eq!(ad["schemaEncoding"], spec.schema_encoding, "{topic}");
        let schema = match spec.schema_encoding {
            "protobuf" => b64(ad["schema"].as_str().unwrap()),
            _ => ad["schema"].as_str().unwrap().as_bytes().to_vec(),
        };
        assert_eq!(schema, spec.schema_data, "{topic}: the schema bytes");
        if let Some((name, enc, msg_enc)) = specs.get(topic) {
            assert_eq!(
                (name.as_str(), enc.as_str(), msg_enc.as_str()),
                (
                    spec.schema_name,
                    spec.schema_encoding,
                    spec.message_encoding
                )
            );
        }
    }
    let advertised: BTreeSet<String> = fast
        .of(&id)
        .iter()
        .map(|c| fast.channels[c]["topic"].as_str().unwrap().to_string())
        .collect();
    let in_file: BTreeSet<String> = recorded.keys().cloned().collect();
    assert!(
        in_file.is_subset(&advertised),
        "recorded {in_file:?}, advertised {advertised:?}"
    );

    // Every message: decodable with its advertisement, and the recording's own.
    let mut total = 0;
    for (topic, msgs) in &by_topic {
        for d in msgs {
            decode(&fast.channels[&d.channel], &d.payload);
            assert!(
                recorded[topic].contains(&(d.log_time, d.payload.clone())),
                "{topic}: a message at log time {} is not in the recording",
                d.log_time
            );
            total += 1;
        }
    }
    // The header was sent again to the late subscriber.
    let header = decode(
        &fast.channels[&by_topic["/session"][0].channel],
        &by_topic["/session"][0].payload,
    );
    assert_eq!(header["session_id"], id.as_str());
    // The points are the stored report's: those captured before the subscription are
    // sent first on subscribing (in log-time order, as a plot shows them; one logged
    // while the subscription was being made may come twice, the same message).
    let mut pts: Vec<(u64, &[u8])> = by_topic["/calibration/point"]
        .iter()
        .map(|d| (d.log_time, d.payload.as_slice()))
        .collect();
    pts.sort();
    pts.dedup();
    let points: Vec<Value> = pts
        .iter()
        .map(|(_, p)| serde_json::from_slice(p).unwrap())
        .collect();
    assert_eq!(
        &Value::Array(points.clone()),
        &view["report"]["runs"][0]["points"]
    );
    assert!(points.len() >= 3, "{} points", points.len());
    // Raw blocks: contiguous from the first received, on every channel.
    let mut blocks = 0;
    for (topic, msgs) in by_topic.iter().filter(|(t, _)| t.starts_with("/daq/ai")) {
        let mut next = None;
        for d in msgs {
            let b = stagecal::model::SampleBlock::decode(d.payload.as_slice()).unwrap();
            if let Some(n) = next {
                assert_eq!(
                    b.first_sample, n,
                    "{topic}: the fast subscriber lost blocks"
                );
            }
            next = Some(b.first_sample + b.counts.len() as u64);
            blocks += 1;
        }
    }
    assert!(blocks > 0, "no raw block while subscribed");
    eprintln!(
        "foxglove: {total} messages, {} points, {blocks} raw blocks; the slow subscriber got {slow_got}",
        points.len()
    );

    let metrics = common::get(server.addr, "/metrics").await.text();
    let series = format!("stagecal_foxglove_session_messages_dropped_total{{session=\"{id}\"}}");
    assert_eq!(common::metric(&metrics, &series), Some(0.0), "{metrics}");
    assert!(
        common::metric(&metrics, "stagecal_foxglove_messages_published_total").unwrap()
            >= total as f64
    );
    assert_eq!(
        common::metric(&metrics, "stagecal_foxglove_clients"),
        Some(2.0)
    );
    drop(slow);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_session_is_namespaced_and_raw_blocks_wait_for_a_subscriber() {
    let dir = tempfile::tempdir().unwrap();
    let server = common::start(&config(dir.path())).await;
    let mut v = Viewer::connect(server.foxglove.unwrap()).await;
    let mut ids = Vec::new();
    for _ in 0..2 {
        let r = common::post(server.addr, "/api/v1/sessions", &session_body(3)).await;
        assert_eq!(r.status, 201, "{}", r.text());
        ids.push(r.json()["id"].as_str().unwrap().to_string());
    }
    let until = Instant::now() + Duration::from_secs(10);
    while v.of(&ids[0]).len() < 6 || v.of(&ids[1]).len() < 6 {
        assert!(Instant::now() < until, "both sessions advertised");
        v.next(Duration::from_millis(200)).await;
    }
    let topics = |id: &str| -> BTreeSet<String> {
        v.of(id)
            .iter()
            .map(|c| v.channels[c]["topic"].as_str().unwrap().to_string())
            .collect()
    };
    assert!(
        topics(&ids[0]).contains("/stage/preview"),
        "{:?}",
        topics(&ids[0])
    );
    let second = format!("/sessions/{}/stage/preview", ids[1]);
    assert!(topics(&ids[1]).contains(&second), "{:?}", topics(&ids[1]));
    // Nobody subscribed: nothing sent, nothing dropped.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let metrics = common::get(server.addr, "/metrics").await.text();
    assert_eq!(
        common::metric(&metrics, "stagecal_foxglove_messages_published_total"),
        Some(0.0),
        "{metrics}"
    );
    assert_eq!(
        common::metric(&metrics, "stagecal_foxglove_messages_dropped_total"),
        Some(0.0),
        "{metrics}"
    );
    server.shutdown().await.unwrap();
}

fn sim_session() -> stagecal::model::Session {
    let c = stagecal::source::sim::SimConfig::preset("paper-x").unwrap();
    stagecal::source::sim::Simulation::new(c)
        .unwrap()
        .session()
        .clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_queue_drops_and_counts_and_never_waits() {
    let fox = Foxglove::start_with("127.0.0.1:0".parse().unwrap(), 1)
        .await
        .unwrap();
    let tap = fox.open("q").unwrap();
    let session = sim_session();
    let n = 20_000u64;
    let t0 = Instant::now();
    for i in 0..n {
        // Headers are always wanted: every offer goes to the queue of one.
        tap.offer(RecordMsg::Session {
            log_time: i,
            session: Box::new(session.clone()),
        });
    }
    let took = t0.elapsed();
    let c = tap.counters();
    let queued = c.queued.load(std::sync::atomic::Ordering::Relaxed);
    let dropped = c.dropped.load(std::sync::atomic::Ordering::Relaxed);
    assert_eq!(queued + dropped, n);
    assert!(dropped > 0, "a queue of one kept up with {n} offers?");
    assert!(took < Duration::from_secs(5), "offers took {took:?}");
    assert_eq!(fox.figures().dropped_by_session["q"], dropped);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn latency_from_a_blocks_tap_call_to_a_subscriber() {
    let fox = Foxglove::start("127.0.0.1:0".parse().unwrap())
        .await
        .unwrap();
    let tap = fox.open("lat").unwrap();
    let session = sim_session();
    let mut v = Viewer::connect(fox.addr()).await;
    tap.offer(RecordMsg::Session {
        log_time: session.started_ns,
        session: Box::new(session.clone()),
    });
    let until = Instant::now() + Duration::from_secs(10);
    let ai0 = loop {
        assert!(Instant::now() < until, "no /daq/ai0 advertised");
        if let Some(c) = v
            .of("lat")
            .into_iter()
            .find(|c| v.channels[c]["topic"] == "/daq/ai0")
        {
            break c;
        }
        v.next(Duration::from_millis(200)).await;
    };
    assert!(
        !tap.wants(TopicKind::Daq(0)),
        "raw blocks are wanted before any subscriber"
    );
    v.subscribe(&[ai0]).await;
    let until = Instant::now() + Duration::from_secs(10);
    while !tap.wants(TopicKind::Daq(0)) {
        assert!(
            Instant::now() < until,
            "the subscription never reached the tap"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // 500 blocks of 512 samples at 100 per second, each stamped at its tap call.
    let n = 500u64;
    let sent = std::sync::Arc::new(std::sync::Mutex::new(HashMap::new()));
    let (tap2, sent2) = (tap.clone(), sent.clone());
    let rate = session.daq.sample_rate_hz;
    let producer = std::thread::spawn(move || {
        for i in 0..n {
            let block = stagecal::model::SampleBlock {
                channel: 0,
                first_sample: i * 512,
                sample_rate_hz: rate,
                counts: vec![i as i32; 512],
            };
            let msg = RecordMsg::Block {
                log_time: 1_000 + i,
                publish_time: 1_000 + i,
                block,
            };
            sent2.lock().unwrap().insert(i * 512, Instant::now());
            stagecal::pipeline::tap::offer(tap2.as_ref(), &msg);
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    let mut lat = Vec::new();
    while (lat.len() as u64) < n {
        let d = match v.next(Duration::from_secs(10)).await {
            Some(Ok(d)) => d,
            Some(Err(op)) => {
                assert_ne!(op["op"], "status", "{op}");
                continue;
            }
            None => panic!("{} of {n} blocks arrived", lat.len()),
        };
        let b = stagecal::model::SampleBlock::decode(d.payload.as_slice()).unwrap();
        assert_eq!(
            d.log_time,
            1_000 + b.first_sample / 512,
            "the log time is the message's"
        );
        let at = sent.lock().unwrap()[&b.first_sample];
        lat.push(d.at.duration_since(at).as_secs_f64() * 1e6);
    }
    producer.join().unwrap();
    lat.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize];
    eprintln!(
        "foxglove latency, tap call to subscriber, {n} blocks of 512 samples on loopback: median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        q(0.5),
        q(0.99),
        q(1.0)
    );
    assert!(q(0.99) < 250_000.0, "p99 {} µs", q(0.99));
    fox.stop(Duration::from_secs(1)).await;
}

/// Every message path of `deploy/foxglove-layout.json` names a topic of the recording
/// format and, after it, a field of that topic's schema (the layout works on recordings
/// and on a lone live session alike: the same names).
#[test]
fn the_layout_names_only_topics_and_fields_of_the_format() {
    let layout: Value =
        serde_json::from_str(include_str!("../../deploy/foxglove-layout.json")).unwrap();
    let mut paths = Vec::new();
    fn walk(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, v) in m {
                    match (k.as_str(), v) {
                        ("value" | "topicPath", Value::String(s)) if !s.is_empty() => {
                            out.push(s.clone())
                        }
                        _ => walk(v, out),
                    }
                }
            }
            Value::Array(a) => a.iter().for_each(|v| walk(v, out)),
            _ => {}
        }
    }
    walk(&layout["configById"], &mut paths);
    assert!(paths.len() >= 9, "{paths:?}");
    let mut topics = BTreeSet::new();
    for p in &paths {
        let (topic, field) = match p.split_once('.') {
            Some((t, f)) => (t, Some(f)),
            None => (p.as_str(), None),
        };
        let kind = TopicKind::parse(topic)
            .unwrap_or_else(|| panic!("{p}: {topic} is not a topic of the format"));
        topics.insert(topic.to_string());
        if let Some(f) = field {
            let schema: Value = serde_json::from_slice(kind.spec().schema_data).unwrap();
            assert!(
                schema["properties"].get(f).is_some(),
                "{p}: {topic} has no field {f}"
            );
        }
    }
    for t in ["/stage/preview", "/calibration/point", "/events"] {
        assert!(topics.contains(t), "the layout does not show {t}");
    }
    // Panels the layout tree places are all configured, and vice versa.
    let mut placed = Vec::new();
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(m) => {
                leaves(&m["first"], out);
                leaves(&m["second"], out);
            }
            _ => panic!("a layout node is {v}"),
        }
    }
    leaves(&layout["layout"], &mut placed);
    placed.sort();
    let mut configured: Vec<String> = layout["configById"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    configured.sort();
    assert_eq!(placed, configured);
}

/// The bytes the live view publishes are the recorder's, message by message.
#[test]
fn published_bytes_are_the_recorders() {
    let session = sim_session();
    let msgs = vec![
        RecordMsg::Session {
            log_time: 10,
            session: Box::new(session),
        },
        RecordMsg::Block {
            log_time: 20,
            publish_time: 15,
            block: stagecal::model::SampleBlock {
                channel: 1,
                first_sample: 512,
                sample_rate_hz: 5120.0,
                counts: vec![-3, 0, 7],
            },
        },
        RecordMsg::Preview {
            log_time: 30,
            preview: stagecal::model::Preview {
                input_um: Some(1.5),
                x_um: Some(0.25),
                ..Default::default()
            },
        },
        RecordMsg::Point {
            log_time: 40,
            point: json!({"command_id": 1, "input_um": 60.000000000001, "x_um": -0.1}),
        },
        RecordMsg::Event {
            log_time: 50,
            event: stagecal::model::Event {
                level: stagecal::model::Level::Warn,
                code: "c".into(),
                message: "m".into(),
                channel: Some(2),
            },
        },
    ];
    let mut w =
        stagecal::format::RecordingWriter::new("mem", std::io::Cursor::new(Vec::new())).unwrap();
    let mut ours = Vec::new();
    let mut buf = Vec::new();
    for m in &msgs {
        let (kind, log_time) = stagecal::daemon::foxglove::encode(m, &mut buf).unwrap();
        ours.push((kind.topic(), log_time, buf.clone()));
        match m.clone() {
            RecordMsg::Session { log_time, session } => w.write_session(log_time, &session),
            RecordMsg::Block {
                log_time,
                publish_time,
                block,
            } => w.write_block(log_time, publish_time, &block),
            RecordMsg::Preview { log_time, preview } => w.write_preview(log_time, &preview),
            RecordMsg::Point { log_time, point } => w.write_point(log_time, &point),
            RecordMsg::Event { log_time, event } => w.write_event(log_time, &event),
            _ => unreachable!(),
        }
        .unwrap();
    }
    let (_, cursor) = w.finish().unwrap();
    let bytes = cursor.into_inner();
    let theirs: Vec<(String, u64, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.to_vec())
        })
        .collect();
    assert_eq!(ours, theirs);
}
