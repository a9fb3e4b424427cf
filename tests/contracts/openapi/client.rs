//! Checking replies against the description: schema validation inside the document,
//! a small HTTP/1.1 client (one request per connection), the check that a reply is a
//! documented status, content type and body, and the SSE reader.

use serde_json::{json, Value};
use stagecal::config::Config;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant};

/// A validator of `#/components/schemas/name` (refs resolve inside the document).
pub fn validator(spec: &Value, pointer: &str) -> jsonschema::Validator {
    let root = json!({
        "$ref": pointer,
        "components": { "schemas": spec["components"]["schemas"].clone() },
    });
    jsonschema::draft202012::new(&root).unwrap_or_else(|e| panic!("{pointer}: {e}"))
}

pub fn assert_valid(spec: &Value, schema: &Value, instance: &Value, what: &str) {
    let v = match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => validator(spec, r),
        None => {
            let mut root = schema.clone();
            root["components"] = json!({ "schemas": spec["components"]["schemas"].clone() });
            jsonschema::draft202012::new(&root).unwrap_or_else(|e| panic!("{what}: {e}"))
        }
    };
    let errors: Vec<String> = v
        .iter_errors(instance)
        .map(|e| format!("at {}: {e}", e.instance_path))
        .collect();
    assert!(
        errors.is_empty(),
        "{what}: {instance:#} does not validate:\n{}",
        errors.join("\n")
    );
}

pub const TOKEN: &str = "openapi-test-token";

pub struct Reply {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!("{e}: {}", String::from_utf8_lossy(&self.body));
        })
    }
}

pub fn dechunk(mut raw: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let eol = raw
            .windows(2)
            .position(|w| w == b"\r\n")
            .expect("chunk size line");
        let size = std::str::from_utf8(&raw[..eol]).unwrap();
        let size = usize::from_str_radix(size.split(';').next().unwrap().trim(), 16).unwrap();
        raw = &raw[eol + 2..];
        if size == 0 {
            return out;
        }
        out.extend_from_slice(&raw[..size]);
        raw = &raw[size + 2..];
    }
}

/// One HTTP/1.1 request (`Connection: close`), the whole reply.
pub fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    token: Option<&str>,
    body: Option<&[u8]>,
) -> Reply {
    let auth = token.map(|t| format!("Bearer {t}"));
    let mut headers = Vec::new();
    if let Some(a) = &auth {
        headers.push(("Authorization", a.as_str()));
    }
    if body.is_some() {
        headers.push(("Content-Type", "application/json"));
    }
    http_with(addr, method, path, &headers, body)
}

/// [`http`] with the headers given (a `Host` among them replaces the daemon's address).
pub fn http_with(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: Option<&[u8]>,
) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let mut req = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        req.push_str(&format!("Host: {addr}\r\n"));
    }
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    if let Some(b) = body {
        req.push_str(&format!("Content-Length: {}\r\n", b.len()));
    } else if method == "POST" {
        req.push_str("Content-Length: 0\r\n");
    }
    req.push_str("\r\n");
    let mut bytes = req.into_bytes();
    bytes.extend_from_slice(body.unwrap_or_default());
    // The daemon may answer (413) before reading everything; a reset then is fine.
    let _ = s.write_all(&bytes);
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("{method} {path}: no reply ({} bytes)", raw.len()));
    let head = String::from_utf8_lossy(&raw[..split]).to_string();
    let mut lines = head.lines();
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let mut reply = Reply {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    };
    if reply
        .header("transfer-encoding")
        .is_some_and(|v| v.eq_ignore_ascii_case("chunked"))
    {
        reply.body = dechunk(&reply.body);
    }
    reply
}

/// Checks a reply against the document: the status is documented for the route, the
/// content type is the documented one, a JSON body validates. Returns the JSON body.
pub fn conforms(spec: &Value, template: &str, method: &str, r: &Reply) -> Value {
    let at = format!("{} {template}", method.to_uppercase());
    let op = &spec["paths"][template][method];
    assert!(op.is_object(), "{at} is not documented");
    let doc = &op["responses"][r.status.to_string()];
    assert!(
        doc.is_object(),
        "{at} answered {} which is not documented: {}",
        r.status,
        String::from_utf8_lossy(&r.body)
    );
    let content = doc["content"].as_object().expect("content");
    let ct = r.header("content-type").unwrap_or_default();
    let media = content
        .keys()
        .find(|k| ct.starts_with(k.as_str()))
        .unwrap_or_else(|| {
            panic!(
                "{at} {}: content-type {ct:?} is not one of {:?}",
                r.status,
                content.keys()
            )
        });
    if media == "application/json" {
        let body = r.json();
        assert_valid(
            spec,
            &content[media]["schema"],
            &body,
            &format!("{at} {}", r.status),
        );
        if r.status >= 400 {
            assert_eq!(
                body["error"]["status"],
                json!(r.status),
                "{at}: error.status"
            );
        }
        body
    } else {
        Value::String(String::from_utf8(r.body.clone()).unwrap())
    }
}

/// The events of an SSE body, each checked against the route's `itemSchema`: the
/// event object `{event, data}` validates (a documented name), and its data is JSON
/// that validates against that event's `contentSchema`. Returns (name, data).
pub fn sse_events(spec: &Value, body: &str) -> Vec<(String, Value)> {
    let media = &spec["paths"]["/api/v1/sessions/{id}/events"]["get"]["responses"]["200"]
        ["content"]["text/event-stream"];
    let item = &media["itemSchema"];
    let mut out = Vec::new();
    for block in body.split("\n\n") {
        let mut name = None;
        let mut data = String::new();
        for line in block.lines() {
            if let Some(n) = line.strip_prefix("event:") {
                name = Some(n.trim().to_string());
            } else if let Some(d) = line.strip_prefix("data:") {
                data.push_str(d.strip_prefix(' ').unwrap_or(d));
            } else {
                assert!(
                    line.is_empty() || line.starts_with(':'),
                    "an SSE line the document does not describe: {line:?}"
                );
            }
        }
        let Some(name) = name else {
            assert!(data.is_empty(), "data without an event name: {data:?}");
            continue;
        };
        let event = json!({"event": name, "data": data});
        assert_valid(spec, item, &event, &format!("SSE event {name}"));
        let branch = item["oneOf"]
            .as_array()
            .unwrap()
            .iter()
            .find(|b| b["properties"]["event"]["const"] == json!(name))
            .unwrap();
        let value: Value = serde_json::from_str(&data)
            .unwrap_or_else(|e| panic!("event {name}: data is not JSON ({e}): {data}"));
        assert_valid(
            spec,
            &branch["properties"]["data"]["contentSchema"],
            &value,
            &format!("data of event {name}"),
        );
        out.push((name, value));
    }
    out
}

/// A tokio runtime that, when dropped (also while a failed assertion unwinds), does not
/// wait for the daemon's blocking tasks: a failing test then fails instead of hanging
/// on a session it never stopped.
pub struct Rt(Option<tokio::runtime::Runtime>);

impl Rt {
    pub fn new() -> Self {
        Rt(Some(tokio::runtime::Runtime::new().unwrap()))
    }
    pub fn block_on<F: std::future::Future>(&self, f: F) -> F::Output {
        self.0.as_ref().unwrap().block_on(f)
    }
}

impl Drop for Rt {
    fn drop(&mut self) {
        if let Some(rt) = self.0.take() {
            rt.shutdown_background();
        }
    }
}

pub fn config(dir: &Path) -> Config {
    let mut c = Config::default();
    c.daemon.recordings_dir = dir.join("recordings");
    c.daemon.data_dir = dir.join("var");
    c.nightly.out_dir = dir.join("reports");
    c.daemon.auth_token = Some(TOKEN.into());
    c.daemon.max_body_bytes = 4096;
    c.daemon.max_sessions = 1;
    c
}

pub fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
