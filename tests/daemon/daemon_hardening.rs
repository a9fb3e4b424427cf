//! Issue 10: no request can stall the daemon. In process (`Server::start` on
//! 127.0.0.1:0, real SQLite, real recordings), over real TCP:
//!
//! - the absurd-but-well-formed request of the issue (`hold_s` 3.4e16) and every other
//!   out-of-range field is answered 422 at once, naming the field and its range, and
//!   the daemon stays healthy (no file written, no session row);
//! - the physical bounds (input sensor span) hold for targets and interactive commands;
//! - a client that trickles its request head is disconnected at the header timeout; one
//!   that never finishes its body gets 503 at the request timeout; neither holds a
//!   worker (`/healthz` answers meanwhile);
//! - the connection limit holds: past it, a client waits to be accepted until one closes;
//! - shutdown closes a stalled connection at its deadline instead of waiting for it;
//! - a server dropped without its shutdown stops its sessions (nothing waits for ever).

use crate::common;

use common::{assert_error, config, get, post, stalled, start};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

fn sim(source: Value) -> Value {
    let mut s = json!({"kind": "sim", "preset": "paper-resolution-x", "sample_rate_hz": 2048});
    for (k, v) in source.as_object().unwrap() {
        s[k] = v.clone();
    }
    json!({ "source": s, "record": true })
}

/// `/healthz` answers, and how long it took.
async fn healthy(addr: SocketAddr) -> Duration {
    let t = Instant::now();
    let r = get(addr, "/healthz").await;
    assert_eq!(r.status, 200, "{}", r.text());
    t.elapsed()
}

/// Recording files in the recordings directory (its lock file is not one).
fn recordings(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("recordings"))
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
                .count()
        })
        .unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_absurd_hold_is_refused_at_once_and_the_daemon_stays_healthy() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    // The request of the issue: before, it was never answered and wedged the runtime.
    let t = Instant::now();
    let r = post(addr, "/api/v1/sessions", &sim(json!({"hold_s": 3.4e16}))).await;
    let took = t.elapsed();
    let m = assert_error(&r, 422, "hold_s 3.4e16");
    assert!(
        m.contains("source.hold_s = 3.4e16") && m.contains("0.05 to 600 s"),
        "{m}"
    );
    assert!(took < Duration::from_secs(5), "answered in {took:?}");
    // Two at once (the issue: two such requests blocked the whole 2-core runtime).
    let (a, b) = (
        sim(json!({"hold_s": 3.4e16})),
        sim(json!({"hold_s": 1e300})),
    );
    let (a, b) = tokio::join!(
        post(addr, "/api/v1/sessions", &a),
        post(addr, "/api/v1/sessions", &b)
    );
    assert_error(&a, 422, "first");
    assert_error(&b, 422, "second");
    healthy(addr).await;
    let list = get(addr, "/api/v1/sessions").await.json();
    assert_eq!(list["sessions"].as_array().unwrap().len(), 0, "{list}");
    assert_eq!(
        recordings(dir.path()),
        0,
        "no file is written for a refused request"
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_numeric_field_is_checked_against_its_documented_range() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let cases: Vec<(Value, &str)> = vec![
        (
            json!({"speed": 0.05}),
            "source.speed = 0.05: must be from 0.1 to 1000",
        ),
        (json!({"speed": 1000.5}), "source.speed = 1000.5"),
        (
            json!({"sample_rate_hz": 2047}),
            "source.sample_rate_hz = 2047: must be from 2048 to 102400 Hz",
        ),
        (
            json!({"sample_rate_hz": 102401}),
            "source.sample_rate_hz = 102401",
        ),
        (
            json!({"hold_s": 0.04}),
            "source.hold_s = 0.04: must be from 0.05 to 600 s",
        ),
        (json!({"hold_s": 601}), "source.hold_s = 601"),
        (json!({"targets_um": []}), "source.targets_um is empty"),
        // The finding 4: 1e9 µm of input was accepted and "captured".
        (
            json!({"targets_um": [0, 1e9]}),
            "source.targets_um = [1] = 1000000000: must be an input from -60 to 440 µm",
        ),
        (
            json!({"targets_um": [-60.5]}),
            "source.targets_um = [0] = -60.5",
        ),
        (json!({"targets_um": vec![1.0; 1001]}), "1001 targets"),
        // Each field in range, but the program lasts 1000 × (move + 600 s) > 24 h.
        (
            json!({"targets_um": vec![1.0; 1000], "hold_s": 600}),
            "lasting",
        ),
        (json!({"seed": -1}), "source.seed"),
        (json!({"seed": 1.5}), "source.seed"),
        (json!({"axis": "z"}), "source.axis"),
    ];
    for (source, want) in cases {
        let r = post(addr, "/api/v1/sessions", &sim(source.clone())).await;
        let m = assert_error(&r, 422, &source.to_string());
        assert!(m.contains(want), "{source}: {m:?} should contain {want:?}");
    }
    // The ends of each range are accepted (then stopped at once).
    for source in [
        json!({"speed": 0.1, "sample_rate_hz": 2048, "hold_s": 0.05, "targets_um": [-60, 440]}),
        json!({"speed": 1000, "sample_rate_hz": 102400, "hold_s": 600, "targets_um": [0]}),
    ] {
        let r = post(addr, "/api/v1/sessions", &sim(source.clone())).await;
        assert_eq!(r.status, 201, "{source}: {}", r.text());
        let id = r.json()["id"].as_str().unwrap().to_string();
        let r = post(addr, &format!("/api/v1/sessions/{id}/stop"), &json!({})).await;
        assert_eq!(r.status, 200, "{}", r.text());
    }
    healthy(addr).await;
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interactive_commands_stay_within_the_input_sensors_span() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let mut body = sim(json!({"speed": 20}));
    body["kind"] = json!("interactive");
    let r = post(addr, "/api/v1/sessions", &body).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    let path = format!("/api/v1/sessions/{id}/commands");
    // 440 µm / 200 µm per turn × 360° = 792°; −60 µm = −108°. Before: ±3600°. The
    // bounds are inclusive and exact: the next float past 792 is out (schemathesis in
    // CI found 792.0000000000001 accepted through a tolerance).
    for deg in [
        792.5,
        -108.5,
        3600.0,
        792.0f64.next_up(),
        (-108.0f64).next_down(),
    ] {
        let r = post(addr, &path, &json!({"axis": "x", "target_deg": deg})).await;
        let m = assert_error(&r, 422, &format!("{deg}°"));
        assert!(
            m.contains("target_deg") && m.contains("-108 to 792°"),
            "{m}"
        );
    }
    let r = post(addr, &path, &json!({"axis": "x", "target_deg": 792})).await;
    assert_eq!(r.status, 202, "{}", r.text());
    let r = post(addr, &format!("/api/v1/sessions/{id}/stop"), &json!({})).await;
    assert_eq!(r.status, 200, "{}", r.text());
    server.shutdown().await.unwrap();
}

/// A server dropped without its shutdown (here: as a test's failed assertion drops it)
/// stops its sessions, so the runtime under it can be dropped too. Before, a running
/// interactive session's thread, joined on the runtime's blocking pool, kept the
/// runtime's drop waiting for ever: a daemon test whose assertion failed hung instead
/// of failing.
#[test]
fn a_server_dropped_without_shutdown_stops_its_sessions() {
    let (done, finished) = flume::bounded(1);
    std::thread::spawn(move || {
        let dir = tempfile::tempdir().unwrap();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let server = start(&config(dir.path())).await;
            let mut body = sim(json!({"speed": 1}));
            body["kind"] = json!("interactive");
            let r = post(server.addr, "/api/v1/sessions", &body).await;
            assert_eq!(r.status, 201, "{}", r.text());
            drop(server);
        });
        drop(rt);
        let _ = done.send(());
    });
    match finished.recv_timeout(Duration::from_secs(60)) {
        Ok(()) => {}
        Err(flume::RecvTimeoutError::Timeout) => {
            panic!(
                "the runtime's drop still waits for the session 60 s after the server was dropped"
            )
        }
        Err(flume::RecvTimeoutError::Disconnected) => {
            panic!("the test's thread panicked before the server was dropped (see above)")
        }
    }
}

/// Reads until the server closes; how long it took.
async fn closed_within(s: &mut TcpStream, limit: Duration) -> (Duration, Vec<u8>) {
    let t = Instant::now();
    let mut got = Vec::new();
    let r = tokio::time::timeout(limit, s.read_to_end(&mut got)).await;
    assert!(
        r.is_ok(),
        "the server kept the connection open past {limit:?}"
    );
    (t.elapsed(), got)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_clients_are_cut_off_at_the_request_timeout_and_hold_no_worker() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.daemon.request_timeout_s = 1.0;
    let server = start(&c).await;
    let addr = server.addr;
    // A head trickled a byte at a time, never finished.
    let mut trickle = TcpStream::connect(addr).await.unwrap();
    trickle
        .write_all(b"GET /healthz HTTP/1.1\r\nHo")
        .await
        .unwrap();
    // A body that never ends.
    let mut body = stalled(addr).await;
    // Meanwhile the daemon answers others at once.
    for _ in 0..5 {
        assert!(healthy(addr).await < Duration::from_millis(500));
    }
    let (t, _) = closed_within(&mut trickle, Duration::from_secs(5)).await;
    assert!(t >= Duration::from_millis(500), "closed after {t:?}");
    let (t, raw) = closed_within(&mut body, Duration::from_secs(5)).await;
    let text = String::from_utf8_lossy(&raw);
    assert!(text.starts_with("HTTP/1.1 503"), "{text}");
    assert!(text.contains("daemon.request_timeout_s = 1 s"), "{text}");
    assert!(t < Duration::from_secs(3), "answered after {t:?}");
    healthy(addr).await;
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_connection_limit_a_client_waits_until_one_closes() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.daemon.max_connections = 16;
    c.daemon.request_timeout_s = 60.0;
    let server = start(&c).await;
    let addr = server.addr;
    // 16 keep-alive connections, each having had one answer, then idle.
    let mut idle = Vec::new();
    for _ in 0..16 {
        let mut s = TcpStream::connect(addr).await.unwrap();
        s.write_all(format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
            .await
            .unwrap();
        let mut buf = [0u8; 512];
        let n = s.read(&mut buf).await.unwrap();
        assert!(buf[..n].starts_with(b"HTTP/1.1 200"));
        idle.push(s);
    }
    // The 17th connects (the kernel's queue) but is not served...
    let waiting = tokio::spawn(async move { get(addr, "/healthz").await.status });
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert!(!waiting.is_finished(), "served past the limit");
    // ...until one of the 16 closes.
    drop(idle.pop());
    let status = tokio::time::timeout(Duration::from_secs(5), waiting)
        .await
        .expect("served once a connection closed")
        .unwrap();
    assert_eq!(status, 200);
    drop(idle);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_closes_a_stalled_connection_at_its_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.daemon.shutdown_timeout_s = 1.0;
    c.daemon.request_timeout_s = 600.0;
    let server = start(&c).await;
    let mut s = stalled(server.addr).await;
    // Let the server accept it and read its head: a connection still in the kernel's
    // queue at shutdown is closed with the listener, and would prove nothing.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t = Instant::now();
    server.shutdown().await.unwrap();
    let took = t.elapsed();
    assert!(
        took >= Duration::from_millis(900) && took < Duration::from_secs(3),
        "{took:?}"
    );
    // The stalled connection was closed, not left to the process's end.
    let (_, _) = closed_within(&mut s, Duration::from_secs(2)).await;
}

/// A daemon left running for months keeps only the last `KEEP_ENDED` ended sessions in
/// memory (each holds its event buffer); older ones are served from the store, and the
/// counters of `/metrics` go on counting them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_last_ended_sessions_stay_in_memory_and_metrics_keep_counting() {
    use stagecal::daemon::sessions::KEEP_ENDED;
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.daemon.max_sessions = 4;
    let server = start(&c).await;
    let addr = server.addr;
    let n = KEEP_ENDED + 6;
    let mut ids = Vec::new();
    for seed in 0..n as u64 {
        let body = json!({"source": {"kind": "sim", "preset": "paper-resolution-x",
            "sample_rate_hz": 2048, "speed": 1000, "seed": seed, "targets_um": [100, 101]},
            "record": false});
        let r = post(addr, "/api/v1/sessions", &body).await;
        assert_eq!(r.status, 201, "{}", r.text());
        let id = r.json()["id"].as_str().unwrap().to_string();
        common::wait_for("the session to end", Duration::from_secs(30), || async {
            let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
            (v["state"] != "running").then_some(())
        })
        .await;
        ids.push(id);
    }
    // Retiring runs after each session's result is stored: wait for the last one.
    common::wait_for("retiring", Duration::from_secs(10), || async {
        server.app.entry(&ids[5]).is_none().then_some(())
    })
    .await;
    for (i, id) in ids.iter().enumerate() {
        let live = server.app.entry(id).is_some();
        assert_eq!(live, i >= n - KEEP_ENDED, "session {i} in memory: {live}");
        // Retired or not, the session is served, from the store if need be.
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        assert_eq!(v["state"], "finished", "{v}");
        assert_eq!(
            v["report"]["runs"][0]["points"].as_array().unwrap().len(),
            2
        );
    }
    let m = get(addr, "/metrics").await.text();
    let points = common::metric(&m, "stagecal_points_captured_total").unwrap();
    assert_eq!(
        points,
        (2 * n) as f64,
        "every session's points are still counted"
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn event_streams_never_take_more_than_half_the_connections() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.max_connections = 16;
    let server = start(&cfg).await;
    let addr = server.addr;
    let body = json!({
        "kind": "interactive",
        "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 1.0,
                   "seed": 1, "sample_rate_hz": 2048},
        "record": false
    });
    let r = post(addr, "/api/v1/sessions", &body).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    let path = format!("/api/v1/sessions/{id}/events");
    let mut open = Vec::new();
    for _ in 0..8 {
        let s = common::Sse::open(addr, &path).await;
        assert_eq!(s.status, 200);
        open.push(s);
    }
    let refused = common::Sse::open(addr, &path).await;
    assert_eq!(refused.status, 503);
    // The other half of the connections still serves everything else.
    for _ in 0..3 {
        assert_eq!(get(addr, "/healthz").await.status, 200);
        assert_eq!(get(addr, "/api/v1/sessions").await.status, 200);
    }
    // A stream closed gives its slot back.
    drop(open.pop());
    let again = common::wait_for("a slot again", Duration::from_secs(20), || async {
        let s = common::Sse::open(addr, &path).await;
        (s.status == 200).then_some(s)
    })
    .await;
    open.push(again);
    drop(open);
    server.shutdown().await.unwrap();
}
