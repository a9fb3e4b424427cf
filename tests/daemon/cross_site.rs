//! Issue 27 item 6: a page of another site, open in a browser on the lab PC, cannot
//! drive the daemon, and a name rebound to 127.0.0.1 (DNS rebinding) reaches nothing.
//! In process (`Server::start` on 127.0.0.1:0, the default configuration: no token),
//! over real TCP, every route of `deploy/openapi.json` (which `tests/contracts/openapi.rs` holds
//! equal to the router's, so a new route is covered here by being documented):
//!
//! - a mutating request whose body is not of the route's media type (`text/plain`,
//!   a form, multipart, none stated) is 415, and nothing happened (no session, no
//!   report, no recording);
//! - a `Host` the daemon does not serve is 421 on every route, reads included;
//! - a mutating request from a foreign `Origin` (another site, `null`, another port of
//!   loopback) is 403, and nothing happened;
//! - what the daemon's own pages and clients send still passes: its own origin with
//!   `application/json` (parameters and case aside), a POST without a body, the
//!   stream's `application/x-mcap`, no `Host` at all (HTTP/1.0), and a name listed in
//!   `daemon.allowed_hosts`.

use crate::common;

use common::{assert_error, get, start, Resp};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::path::Path;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const SPEC: &str = include_str!("../../deploy/openapi.json");
const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];

/// A documented route: its method, its template, and a path with the template's
/// parameters filled in (names of nothing that exists).
#[derive(Debug, Clone)]
struct Route {
    method: String,
    template: String,
    path: String,
}

impl Route {
    fn mutating(&self) -> bool {
        !matches!(self.method.as_str(), "GET" | "HEAD" | "OPTIONS")
    }

    fn stream(&self) -> bool {
        self.template.ends_with("/stream")
    }

    /// A body the route would act on if it were let through: for creating a session,
    /// one that starts one.
    fn body(&self) -> Vec<u8> {
        let v = match self.template.as_str() {
            "/api/v1/sessions" => json!({
                "kind": "interactive",
                "source": {"kind": "sim", "preset": "paper-resolution-x", "sample_rate_hz": 2048},
                "record": true
            }),
            "/api/v1/sessions/{id}/commands" => json!({"axis": "x", "target_deg": 90}),
            _ => json!({}),
        };
        serde_json::to_vec(&v).unwrap()
    }

    fn label(&self) -> String {
        format!("{} {}", self.method, self.template)
    }
}

/// Every documented route, from `deploy/openapi.json`'s paths.
fn routes() -> Vec<Route> {
    let spec: Value = serde_json::from_str(SPEC).unwrap();
    let mut out = Vec::new();
    for (template, item) in spec["paths"].as_object().unwrap() {
        let mut path = template.clone();
        for (param, value) in [
            ("{id}", "nope"),
            ("{name}", "nope.mcap"),
            ("{date}", "2026-01-01"),
            ("{file}", "index.html"),
            ("{number}", "NOPE"),
        ] {
            path = path.replace(param, value);
        }
        assert!(
            !path.contains('{'),
            "{template}: a parameter this test does not fill"
        );
        for m in METHODS {
            if item[m].is_object() {
                out.push(Route {
                    method: m.to_uppercase(),
                    template: template.clone(),
                    path: path.clone(),
                });
            }
        }
    }
    assert!(out.len() >= 17, "{out:?}");
    out
}

fn mutating() -> Vec<Route> {
    let m: Vec<Route> = routes().into_iter().filter(Route::mutating).collect();
    assert!(m.len() >= 5, "{m:?}");
    m
}

/// One request exactly as given: `head` is the request line and header lines (no
/// `Host` unless it holds one), then `Content-Length` when there is a body.
async fn send(addr: SocketAddr, head: &str, body: Option<&[u8]>) -> Resp {
    let mut text = format!("{head}\r\nConnection: close\r\n");
    if let Some(b) = body {
        text.push_str(&format!("Content-Length: {}\r\n", b.len()));
    } else if head.starts_with("POST") {
        text.push_str("Content-Length: 0\r\n");
    }
    text.push_str("\r\n");
    let mut bytes = text.into_bytes();
    bytes.extend_from_slice(body.unwrap_or_default());
    let work = async {
        let mut s = tokio::net::TcpStream::connect(addr).await?;
        // The daemon may answer before it read a body it refuses; a reset is fine then.
        let _ = s.write_all(&bytes).await;
        let mut raw = Vec::new();
        let _ = s.read_to_end(&mut raw).await;
        Ok::<_, std::io::Error>(raw)
    };
    let raw = tokio::time::timeout(common::REQUEST_TIMEOUT, work)
        .await
        .unwrap_or_else(|_| panic!("{head}: no answer"))
        .unwrap();
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| {
            panic!(
                "{head}: no response head in {:?}",
                String::from_utf8_lossy(&raw)
            )
        });
    let head_text = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = head_text.split("\r\n");
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Resp {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    }
}

/// The default configuration with every directory in `dir`, and no schedule (whose
/// catch-up at start would make a report of its own).
fn config(dir: &Path) -> stagecal::config::Config {
    let mut c = common::config(dir);
    c.nightly.out_dir = dir.join("reports");
    c.nightly.enabled = false;
    c
}

/// Nothing was done: no session, no report, no recording.
async fn nothing_happened(addr: SocketAddr, dir: &Path, what: &str) {
    let sessions = get(addr, "/api/v1/sessions").await.json();
    assert_eq!(sessions["sessions"], json!([]), "{what}: {sessions}");
    let reports = get(addr, "/api/v1/reports").await.json();
    assert_eq!(reports["reports"], json!([]), "{what}: {reports}");
    let files: Vec<_> = std::fs::read_dir(dir.join("recordings"))
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert!(files.is_empty(), "{what}: {files:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mutating_request_of_another_media_type_is_415_and_does_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let multipart = b"--x\r\nContent-Disposition: form-data; name=\"a\"\r\n\r\n1\r\n--x--\r\n";
    for r in mutating() {
        let json_body = r.body();
        let cases: [(Option<&str>, &[u8]); 6] = [
            (Some("text/plain"), &json_body),
            (Some("text/plain;charset=UTF-8"), &json_body),
            (Some("application/x-www-form-urlencoded"), b"source=sim"),
            (Some("application/x-www-form-urlencoded"), b""),
            (Some("multipart/form-data; boundary=x"), multipart),
            (None, &json_body),
        ];
        for (ct, body) in cases {
            let what = format!("{} with {ct:?} and {} body bytes", r.label(), body.len());
            let mut head = format!("{} {} HTTP/1.1\r\nHost: {addr}", r.method, r.path);
            if let Some(ct) = ct {
                head.push_str(&format!("\r\nContent-Type: {ct}"));
            }
            let res = send(addr, &head, Some(body)).await;
            let m = assert_error(&res, 415, &what);
            let expected = if r.stream() {
                "application/x-mcap"
            } else {
                "application/json"
            };
            assert!(m.contains(expected), "{what}: {m}");
            match ct {
                Some(ct) => assert!(m.contains(&format!("{ct:?}")), "{what}: {m}"),
                None => assert!(m.contains("without a Content-Type"), "{what}: {m}"),
            }
        }
        // The stream route takes MCAP, not JSON; the others JSON, not MCAP.
        let other = if r.stream() {
            "application/json"
        } else {
            "application/x-mcap"
        };
        let head = format!(
            "{} {} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: {other}",
            r.method, r.path
        );
        assert_error(
            &send(addr, &head, Some(&json_body)).await,
            415,
            &format!("{} as {other}", r.label()),
        );
    }
    nothing_happened(addr, dir.path(), "after the refused requests").await;
    // What the daemon's clients send passes the check (and gets the route's answer).
    for (r, ct, body) in [
        (
            "/api/v1/sessions/nope/commands",
            Some("application/json; charset=utf-8"),
            true,
        ),
        (
            "/api/v1/sessions/nope/commands",
            Some("Application/JSON"),
            true,
        ),
        ("/api/v1/sessions/nope/stop", None, false),
        (
            "/api/v1/sessions/nope/stop",
            Some("application/json"),
            false,
        ),
        (
            "/api/v1/sessions/nope/stream",
            Some("application/x-mcap"),
            true,
        ),
        (
            "/api/v1/sessions/nope/stream",
            Some("application/octet-stream"),
            true,
        ),
    ] {
        let mut head = format!("POST {r} HTTP/1.1\r\nHost: {addr}");
        if let Some(ct) = ct {
            head.push_str(&format!("\r\nContent-Type: {ct}"));
        }
        let b = br#"{"axis": "x", "target_deg": 90}"#;
        let res = send(addr, &head, body.then_some(&b[..])).await;
        assert_error(&res, 404, &format!("POST {r} with {ct:?}"));
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_refuses_a_host_it_does_not_serve() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let port = addr.port();
    for r in routes() {
        for host in ["evil.example".to_string(), format!("evil.example:{port}")] {
            let what = format!("{} with Host: {host}", r.label());
            let mut head = format!("{} {} HTTP/1.1\r\nHost: {host}", r.method, r.path);
            let body = r.mutating().then(|| r.body());
            if body.is_some() {
                let ct = if r.stream() {
                    "application/x-mcap"
                } else {
                    "application/json"
                };
                head.push_str(&format!("\r\nContent-Type: {ct}"));
            }
            let res = send(addr, &head, body.as_deref()).await;
            let m = assert_error(&res, 421, &what);
            assert!(
                m.contains("\"evil.example\"") && m.contains("daemon.allowed_hosts"),
                "{what}: {m}"
            );
        }
    }
    // An absolute request target names the host too.
    let res = send(
        addr,
        &format!("GET http://evil.example/api/v1/sessions HTTP/1.1\r\nHost: {addr}"),
        None,
    )
    .await;
    assert_error(&res, 421, "an absolute target");
    nothing_happened(addr, dir.path(), "after the refused requests").await;
    // The names of loopback, in any case, with or without the port; and no Host at all.
    for host in [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        "LocalHost".to_string(),
        format!("[::1]:{port}"),
        "127.0.0.1".to_string(),
    ] {
        let res = send(
            addr,
            &format!("GET /healthz HTTP/1.1\r\nHost: {host}"),
            None,
        )
        .await;
        assert_eq!(res.status, 200, "Host: {host}: {}", res.text());
    }
    let res = send(addr, "GET /healthz HTTP/1.0", None).await;
    assert_eq!(res.status, 200, "HTTP/1.0 without Host: {}", res.text());
    // Other names, and other addresses than the one bound.
    for host in [
        "localhost.evil.example",
        "127.0.0.2",
        "192.168.1.20",
        "[::2]",
        "stage-pc.lab",
    ] {
        let res = send(
            addr,
            &format!("GET /healthz HTTP/1.1\r\nHost: {host}"),
            None,
        )
        .await;
        assert_error(&res, 421, &format!("Host: {host}"));
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mutating_request_from_a_foreign_origin_is_403_and_does_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&config(dir.path())).await;
    let addr = server.addr;
    let port = addr.port();
    let other = if port == 65535 { port - 1 } else { port + 1 };
    for r in mutating() {
        for origin in [
            "http://evil.example".to_string(),
            "null".to_string(),
            format!("http://127.0.0.1:{other}"),
            format!("http://evil.example:{port}"),
            format!("https://evil.example:{port}"),
        ] {
            let what = format!("{} from Origin: {origin}", r.label());
            let ct = if r.stream() {
                "application/x-mcap"
            } else {
                "application/json"
            };
            let head = format!(
                "{} {} HTTP/1.1\r\nHost: {addr}\r\nOrigin: {origin}\r\nContent-Type: {ct}",
                r.method, r.path
            );
            let res = send(addr, &head, Some(&r.body())).await;
            let m = assert_error(&res, 403, &what);
            assert!(m.contains(&format!("{origin:?}")), "{what}: {m}");
        }
        // Without a body too (`fetch(url, {method: "POST", mode: "no-cors"})`).
        let head = format!(
            "{} {} HTTP/1.1\r\nHost: {addr}\r\nOrigin: http://evil.example",
            r.method, r.path
        );
        assert_error(
            &send(addr, &head, None).await,
            403,
            &format!("{} bodyless", r.label()),
        );
    }
    nothing_happened(addr, dir.path(), "after the refused requests").await;
    // A read from another origin is answered (the browser keeps the answer from the
    // page: the daemon sends no CORS headers).
    let res = send(
        addr,
        &format!("GET /api/v1/sessions HTTP/1.1\r\nHost: {addr}\r\nOrigin: http://evil.example"),
        None,
    )
    .await;
    assert_eq!(res.status, 200, "{}", res.text());
    assert_eq!(res.header("access-control-allow-origin"), None);
    // The daemon's own origin, with JSON: accepted.
    let create = routes()
        .into_iter()
        .find(|r| r.method == "POST" && r.template == "/api/v1/sessions")
        .unwrap();
    for origin in [
        format!("http://127.0.0.1:{port}"),
        format!("http://localhost:{port}"),
    ] {
        let head = format!(
            "POST /api/v1/sessions HTTP/1.1\r\nHost: {addr}\r\nOrigin: {origin}\r\nContent-Type: application/json"
        );
        let res = send(addr, &head, Some(&create.body())).await;
        assert_eq!(res.status, 201, "Origin: {origin}: {}", res.text());
        let id = res.json()["id"].as_str().unwrap().to_string();
        let head =
            format!("POST /api/v1/sessions/{id}/stop HTTP/1.1\r\nHost: {addr}\r\nOrigin: {origin}");
        let res = send(addr, &head, None).await;
        assert_eq!(res.status, 200, "stop from {origin}: {}", res.text());
        assert_eq!(res.json()["state"], "stopped");
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn allowed_hosts_adds_a_name() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.daemon.allowed_hosts = vec!["stage-pc.lab".to_string()];
    let server = start(&c).await;
    let addr = server.addr;
    let port = addr.port();
    for host in [
        format!("stage-pc.lab:{port}"),
        "Stage-PC.lab".to_string(),
        format!("localhost:{port}"),
    ] {
        let res = send(
            addr,
            &format!("GET /api/v1/sessions HTTP/1.1\r\nHost: {host}"),
            None,
        )
        .await;
        assert_eq!(res.status, 200, "Host: {host}: {}", res.text());
    }
    // A POST from the console opened as http://stage-pc.lab:PORT/.
    let head = format!(
        "POST /api/v1/sessions/nope/stop HTTP/1.1\r\nHost: stage-pc.lab:{port}\r\nOrigin: http://stage-pc.lab:{port}"
    );
    assert_error(
        &send(addr, &head, None).await,
        404,
        "stop from stage-pc.lab",
    );
    // Still only what is listed.
    for host in ["other.lab", "stage-pc.lab.evil.example", "evil.example"] {
        let res = send(
            addr,
            &format!("GET /api/v1/sessions HTTP/1.1\r\nHost: {host}"),
            None,
        )
        .await;
        let m = assert_error(&res, 421, &format!("Host: {host}"));
        assert!(
            m.contains("stage-pc.lab"),
            "the served hosts are named: {m}"
        );
    }
    server.shutdown().await.unwrap();
}
