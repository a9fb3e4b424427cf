//! A tiny HTTP/1.1 client for the daemon tests (one request per connection,
//! `Connection: close`), with an incremental reader of `text/event-stream` bodies.
//! No dependencies beyond tokio and serde_json. [`process`]: the daemon as a child
//! process.

#![allow(dead_code)]

pub mod postgres;
pub mod process;
pub mod s3;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// The newest audit-log hash `stagecal verify --store` printed in `out` (what a lab
/// keeps and gives as `--expect` next time).
pub fn newest_audit_hash(out: &str) -> String {
    out.split("the newest is ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .unwrap_or_else(|| panic!("no newest hash in {out}"))
        .to_string()
}
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The daemon's default configuration with its directories in `dir` (`recordings/`,
/// `var/`).
pub fn config(dir: &std::path::Path) -> stagecal::config::Config {
    let mut c = stagecal::config::Config::default();
    c.daemon.recordings_dir = dir.join("recordings");
    c.daemon.data_dir = dir.join("var");
    c
}

/// `Server::start` of `config` on `127.0.0.1:0`.
pub async fn start(config: &stagecal::config::Config) -> stagecal::daemon::Server {
    stagecal::daemon::Server::start(config.clone(), "127.0.0.1:0".parse().unwrap())
        .await
        .expect("the daemon starts")
}

/// A connection that sent a request's headers and part of its body, and never the
/// rest: it keeps the server's graceful shutdown waiting (until the timeout).
pub async fn stalled(addr: SocketAddr) -> TcpStream {
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(
        format!(
            "POST /api/v1/sessions HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\n\
             Content-Length: 100\r\n\r\n{{\"source\":"
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    // The server accepts connections in order: once a later one is answered, this one
    // has been accepted and is open in the server (a test that signals the daemon right
    // after would otherwise race the accept on a loaded machine).
    let health = get(addr, "/healthz").await;
    assert_eq!(health.status, 200, "GET /healthz after the stalled request");
    // And its task has had the time to read the headers (a connection whose request
    // has not been read yet is idle to a graceful shutdown, closed at once). Wall time,
    // not tokio's: on a paused clock a tokio sleep would move the daemon's time on.
    tokio::task::spawn_blocking(|| std::thread::sleep(Duration::from_millis(200)))
        .await
        .unwrap();
    s
}

/// The longest any single request may take in these tests.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// A parsed response.
#[derive(Debug, Clone)]
pub struct Resp {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Resp {
    /// The first header of this name (case-insensitive).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    /// The body as text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    /// The body as JSON (panics with the body when it is not).
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "status {}: body is not JSON ({e}): {:?}",
                self.status,
                self.text()
            )
        })
    }
}

/// Writes one request. `headers` come after Host (the daemon's address, unless
/// `headers` has one) and Connection.
async fn send_head(
    s: &mut TcpStream,
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: Option<&[u8]>,
) -> std::io::Result<()> {
    let mut req = format!("{method} {path} HTTP/1.1\r\n");
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        req.push_str(&format!("Host: {addr}\r\n"));
    }
    req.push_str("Connection: close\r\n");
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    if let Some(b) = body {
        if !headers
            .iter()
            .any(|(k, _)| k.eq_ignore_ascii_case("content-type"))
        {
            req.push_str("Content-Type: application/json\r\n");
        }
        req.push_str(&format!("Content-Length: {}\r\n", b.len()));
    } else if method == "POST" {
        req.push_str("Content-Length: 0\r\n");
    }
    req.push_str("\r\n");
    let mut bytes = req.into_bytes();
    if let Some(b) = body {
        bytes.extend_from_slice(b);
    }
    s.write_all(&bytes).await?;
    s.flush().await
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Status and headers of a response head (the text before the blank line).
fn parse_head(head: &[u8]) -> (u16, Vec<(String, String)>) {
    let head = String::from_utf8_lossy(head);
    let mut lines = head.split("\r\n");
    let status_line = lines.next().unwrap_or_default();
    let mut parts = status_line.splitn(3, ' ');
    let version = parts.next().unwrap_or_default();
    assert!(
        version.starts_with("HTTP/1."),
        "not an HTTP/1 status line: {status_line:?}"
    );
    let status = parts
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("bad status line {status_line:?}"));
    let headers = lines
        .filter(|l| !l.is_empty())
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    (status, headers)
}

/// Decodes as many complete chunks of a chunked body as `raw` holds into `out`,
/// removing them from `raw`. Returns true at the last (zero-size) chunk.
fn dechunk(raw: &mut Vec<u8>, out: &mut Vec<u8>) -> bool {
    loop {
        let Some(eol) = find(raw, b"\r\n") else {
            return false;
        };
        let size_text = String::from_utf8_lossy(&raw[..eol]).into_owned();
        let size_hex = size_text.split(';').next().unwrap_or_default().trim();
        let size = usize::from_str_radix(size_hex, 16)
            .unwrap_or_else(|_| panic!("bad chunk size line {size_text:?}"));
        if size == 0 {
            raw.clear();
            return true;
        }
        if raw.len() < eol + 2 + size + 2 {
            return false;
        }
        out.extend_from_slice(&raw[eol + 2..eol + 2 + size]);
        raw.drain(..eol + 2 + size + 2);
    }
}

/// Sends one request and reads the whole response (the server closes the connection).
pub async fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: Option<&[u8]>,
) -> Resp {
    let work = async {
        let mut s = TcpStream::connect(addr).await?;
        send_head(&mut s, addr, method, path, headers, body).await?;
        let mut raw = Vec::new();
        s.read_to_end(&mut raw).await?;
        Ok::<_, std::io::Error>(raw)
    };
    let raw = tokio::time::timeout(REQUEST_TIMEOUT, work)
        .await
        .unwrap_or_else(|_| panic!("{method} {path}: no response within {REQUEST_TIMEOUT:?}"))
        .unwrap_or_else(|e| panic!("{method} {path}: {e}"));
    let split = find(&raw, b"\r\n\r\n")
        .unwrap_or_else(|| panic!("{method} {path}: no response head in {raw:?}"));
    let (status, headers) = parse_head(&raw[..split]);
    let mut rest = raw[split + 4..].to_vec();
    let chunked = headers.iter().any(|(k, v)| {
        k.eq_ignore_ascii_case("transfer-encoding") && v.to_ascii_lowercase().contains("chunked")
    });
    let body = if chunked {
        let mut out = Vec::new();
        dechunk(&mut rest, &mut out);
        out
    } else {
        if let Some(n) = headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case("content-length"))
            .and_then(|(_, v)| v.parse::<usize>().ok())
        {
            assert_eq!(rest.len(), n, "{method} {path}: body length");
        }
        rest
    };
    Resp {
        status,
        headers,
        body,
    }
}

/// `GET path`.
pub async fn get(addr: SocketAddr, path: &str) -> Resp {
    request(addr, "GET", path, &[], None).await
}

/// `POST path` with a JSON body.
pub async fn post(addr: SocketAddr, path: &str, body: &serde_json::Value) -> Resp {
    let b = serde_json::to_vec(body).unwrap();
    request(addr, "POST", path, &[], Some(&b)).await
}

/// `POST path` with no body.
pub async fn post_empty(addr: SocketAddr, path: &str) -> Resp {
    request(addr, "POST", path, &[], None).await
}

/// One server-sent event.
#[derive(Debug, Clone)]
pub struct SseEvent {
    pub event: String,
    pub data: String,
}

impl SseEvent {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.data).unwrap_or_else(|e| {
            panic!(
                "event {:?}: data is not JSON ({e}): {}",
                self.event, self.data
            )
        })
    }
}

/// A `text/event-stream` response read incrementally.
pub struct Sse {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    stream: TcpStream,
    raw: Vec<u8>,
    body: Vec<u8>,
    chunked: bool,
    ended: bool,
}

impl Sse {
    /// Opens `GET path` and reads the response head.
    pub async fn open(addr: SocketAddr, path: &str) -> Sse {
        let mut stream = TcpStream::connect(addr).await.unwrap();
        send_head(
            &mut stream,
            addr,
            "GET",
            path,
            &[("Accept", "text/event-stream")],
            None,
        )
        .await
        .unwrap();
        let mut raw = Vec::new();
        let deadline = Instant::now() + REQUEST_TIMEOUT;
        let split = loop {
            if let Some(i) = find(&raw, b"\r\n\r\n") {
                break i;
            }
            let mut buf = [0u8; 4096];
            let n = tokio::time::timeout_at(deadline.into(), stream.read(&mut buf))
                .await
                .expect("SSE response head in time")
                .unwrap();
            assert!(n > 0, "connection closed before the response head: {raw:?}");
            raw.extend_from_slice(&buf[..n]);
        };
        let (status, headers) = parse_head(&raw[..split]);
        let raw = raw[split + 4..].to_vec();
        let chunked = headers.iter().any(|(k, v)| {
            k.eq_ignore_ascii_case("transfer-encoding")
                && v.to_ascii_lowercase().contains("chunked")
        });
        Sse {
            status,
            headers,
            stream,
            raw,
            body: Vec::new(),
            chunked,
            ended: false,
        }
    }

    fn decode(&mut self) {
        if self.chunked {
            if dechunk(&mut self.raw, &mut self.body) {
                self.ended = true;
            }
        } else {
            self.body.append(&mut self.raw);
        }
    }

    /// The next event with a name or data (comments and keep-alives are skipped);
    /// `None` when the stream ends. Panics when nothing arrives within `timeout`.
    pub async fn next(&mut self, timeout: Duration) -> Option<SseEvent> {
        let deadline = Instant::now() + timeout;
        loop {
            self.decode();
            // Events end at a blank line (the server writes `\n`).
            if let Some(end) = find(&self.body, b"\n\n") {
                let block: Vec<u8> = self.body.drain(..end + 2).collect();
                let text = String::from_utf8_lossy(&block);
                let mut ev = SseEvent {
                    event: String::new(),
                    data: String::new(),
                };
                let mut has = false;
                for line in text.lines() {
                    if let Some(v) = line.strip_prefix("event:") {
                        ev.event = v.trim_start().to_string();
                        has = true;
                    } else if let Some(v) = line.strip_prefix("data:") {
                        if !ev.data.is_empty() {
                            ev.data.push('\n');
                        }
                        ev.data.push_str(v.strip_prefix(' ').unwrap_or(v));
                        has = true;
                    }
                }
                if has {
                    return Some(ev);
                }
                continue;
            }
            if self.ended {
                return None;
            }
            let mut buf = [0u8; 8192];
            let n = tokio::time::timeout_at(deadline.into(), self.stream.read(&mut buf))
                .await
                .unwrap_or_else(|_| panic!("no SSE event within {timeout:?}"))
                .unwrap_or(0);
            if n == 0 {
                // Closed: what is buffered still comes out, then `None`.
                self.ended = true;
                continue;
            }
            self.raw.extend_from_slice(&buf[..n]);
        }
    }
}

/// Polls `f` every 20 ms until it returns `Some`, panicking after `timeout`.
pub async fn wait_for<T, F, Fut>(what: &str, timeout: Duration, mut f: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Checks the JSON error shape `{"error":{"status":N,"message":"..."}}` and the status.
pub fn assert_error(r: &Resp, status: u16, what: &str) -> String {
    assert_eq!(r.status, status, "{what}: status; body {:?}", r.text());
    assert!(
        r.header("content-type")
            .is_some_and(|v| v.starts_with("application/json")),
        "{what}: content-type {:?}",
        r.header("content-type")
    );
    let v = r.json();
    assert_eq!(v["error"]["status"], status, "{what}: {v}");
    let msg = v["error"]["message"]
        .as_str()
        .unwrap_or_else(|| panic!("{what}: no message in {v}"));
    assert!(!msg.is_empty(), "{what}: empty message");
    assert_eq!(
        v.as_object().map(|o| o.len()),
        Some(1),
        "{what}: only `error`: {v}"
    );
    msg.to_string()
}

/// As [`assert_error`], and the error's `field` is `field` (`None`: absent).
pub fn assert_error_field(r: &Resp, status: u16, field: Option<&str>, what: &str) -> String {
    let msg = assert_error(r, status, what);
    let v = r.json();
    assert_eq!(
        v["error"]["field"].as_str(),
        field,
        "{what}: the field of {v}"
    );
    if let Some(f) = field {
        assert!(
            msg.contains(f.trim_start_matches("source.").split('[').next().unwrap()),
            "{what}: the message names the field {f}: {msg}"
        );
    }
    msg
}

/// A Prometheus sample's value: the line `name{labels} value` (or `name value`).
pub fn metric(text: &str, series: &str) -> Option<f64> {
    text.lines().filter(|l| !l.starts_with('#')).find_map(|l| {
        let (k, v) = l.rsplit_once(' ')?;
        (k == series).then(|| v.parse().ok())?
    })
}
