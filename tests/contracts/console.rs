//! The operator console's routes against a live daemon (port 0, temp dirs): `/` and
//! every embedded file served with its media type and the console's headers, exactly
//! the files the pages reference and the document lists, an unknown file a JSON 404,
//! the `preview` events of the SSE stream at about `console.preview_hz` (their data
//! documented), and an out-of-range `preview_hz` refused by `stagecal serve`.
//!
//! The browser tests are `tests/console.sh` (Playwright and Debian's chromium).

use crate::client;

use client::{conforms, http, sse_events, Rt};
use serde_json::{json, Value};
use stagecal::config::Config;
use stagecal::daemon::console::{ASSETS, CONFIG_JSON};
use stagecal::daemon::Server;
use std::collections::BTreeSet;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

fn spec() -> Value {
    serde_json::from_str(include_str!("../../deploy/openapi.json")).unwrap()
}

fn config(dir: &std::path::Path) -> Config {
    let mut c = Config::default();
    c.daemon.recordings_dir = dir.join("recordings");
    c.daemon.data_dir = dir.join("var");
    c.nightly.out_dir = dir.join("reports");
    c
}

fn start(rt: &Rt, c: Config) -> Server {
    rt.block_on(Server::start(c, "127.0.0.1:0".parse().unwrap()))
        .unwrap()
}

#[test]
fn the_console_and_its_files_are_served_with_their_media_types() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let rt = Rt::new();
    let server = start(&rt, config(dir.path()));
    let a = server.addr;
    let r = http(a, "GET", "/", None, None);
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("text/html; charset=utf-8"));
    let index = ASSETS.iter().find(|x| x.name == "index.html").unwrap();
    assert_eq!(r.body, index.bytes, "/ is index.html");
    conforms(&spec, "/", "get", &r);
    let csp = r.header("content-security-policy").unwrap();
    assert!(csp.contains("default-src 'self'") && csp.contains("script-src 'self'"));
    assert_eq!(r.header("x-content-type-options"), Some("nosniff"));
    for asset in ASSETS {
        let r = http(a, "GET", &format!("/console/{}", asset.name), None, None);
        assert_eq!(r.status, 200, "{}", asset.name);
        assert_eq!(
            r.header("content-type"),
            Some(asset.media_type),
            "{}",
            asset.name
        );
        assert_eq!(r.body, asset.bytes, "{}", asset.name);
        conforms(&spec, "/console/{file}", "get", &r);
    }
    let by_ext = |ext: &str| {
        ASSETS
            .iter()
            .filter(|x| x.name.ends_with(ext))
            .map(|x| x.media_type)
            .collect::<BTreeSet<_>>()
    };
    assert_eq!(
        by_ext(".html"),
        BTreeSet::from(["text/html; charset=utf-8"])
    );
    assert_eq!(by_ext(".css"), BTreeSet::from(["text/css; charset=utf-8"]));
    assert_eq!(
        by_ext(".js"),
        BTreeSet::from(["text/javascript; charset=utf-8"])
    );
    // config.json: the presets with their plans, the capture parameters, the rate.
    let r = http(a, "GET", "/console/config.json", None, None);
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("application/json"));
    let c = conforms(&spec, "/console/{file}", "get", &r);
    assert_eq!(c["preview_hz"], 20.0);
    assert_eq!(c["capture"]["band_um"], Config::default().capture.band_um);
    let names: Vec<&str> = c["presets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, stagecal::source::sim::PRESETS.to_vec());
    rt.block_on(server.shutdown()).unwrap();
}

#[test]
fn an_unknown_console_file_is_a_json_404() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let rt = Rt::new();
    let server = start(&rt, config(dir.path()));
    let a = server.addr;
    for path in [
        "/console/nope.js",
        "/console/INDEX.HTML",
        "/console/.%2e%2fCargo.toml",
        "/console/index.html%00",
    ] {
        let r = http(a, "GET", path, None, None);
        assert_eq!(r.status, 404, "{path}");
        let body = conforms(&spec, "/console/{file}", "get", &r);
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .starts_with("the console has no file"),
            "{path}: {body}"
        );
    }
    // Outside the route: the API's own 404.
    for path in ["/console/", "/console/a/b.js", "/console"] {
        let r = http(a, "GET", path, None, None);
        assert_eq!(r.status, 404, "{path}");
        assert!(r.json()["error"]["message"].is_string());
    }
    rt.block_on(server.shutdown()).unwrap();
}

/// The files the document lists are the embedded ones and `config.json`; every file
/// a page or stylesheet references under `/console/` is one of them.
#[test]
fn the_pages_reference_only_files_that_are_served_and_the_document_lists_them() {
    let spec = spec();
    let documented: BTreeSet<String> = spec["paths"]["/console/{file}"]["parameters"][0]["schema"]
        ["enum"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let mut served: BTreeSet<String> = ASSETS.iter().map(|a| a.name.to_string()).collect();
    served.insert(CONFIG_JSON.to_string());
    assert_eq!(documented, served);
    let mut referenced = BTreeSet::new();
    for a in ASSETS.iter().filter(|a| !a.name.starts_with("uPlot")) {
        let text = std::str::from_utf8(a.bytes).unwrap();
        let mut rest = text;
        while let Some(i) = rest.find("/console/") {
            rest = &rest[i + "/console/".len()..];
            let end = rest
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '_'))
                .unwrap_or(rest.len());
            referenced.insert(rest[..end].to_string());
        }
        // Nothing from elsewhere: no absolute URL in a page or script.
        for scheme in ["http://", "https://", "//cdn"] {
            assert!(!text.contains(scheme), "{} refers to {scheme}", a.name);
        }
    }
    for r in &referenced {
        assert!(
            served.contains(r),
            "a page refers to /console/{r}, not served"
        );
    }
    for needed in [
        "session.html",
        "common.js",
        "uPlot.iife.min.js",
        CONFIG_JSON,
    ] {
        assert!(referenced.contains(needed), "{needed} is not referenced");
    }
}

/// Reads an event stream for `wall` and returns (arrival, name, data) per event.
fn follow(a: SocketAddr, path: &str, wall: Duration) -> Vec<(Instant, String)> {
    let mut s = TcpStream::connect(a).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {a}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    let end = Instant::now() + wall;
    let mut buf = Vec::new();
    let mut seen = 0;
    let mut out = Vec::new();
    let mut chunk = [0u8; 65536];
    while Instant::now() < end {
        match s.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(_) => {}
        }
        let now = Instant::now();
        let text = String::from_utf8_lossy(&buf);
        let count = text.matches("\n\n").count();
        // Each complete event (ended by a blank line) is stamped when first seen.
        for block in text.split("\n\n").skip(seen).take(count - seen) {
            out.push((now, block.to_string()));
        }
        seen = count;
    }
    out
}

/// Events of the stream with `event: preview`, and their data (checked against the
/// document by `sse_events`).
fn previews(spec: &Value, events: &[(Instant, String)]) -> Vec<(Instant, Value)> {
    let mut out = Vec::new();
    for (t, block) in events {
        // Strip the HTTP head and chunk framing: keep the SSE lines.
        let lines: Vec<&str> = block
            .lines()
            .map(|l| l.trim_end_matches('\r'))
            .filter(|l| l.starts_with("event:") || l.starts_with("data:"))
            .collect();
        if lines.first().is_some_and(|l| *l == "event: preview") {
            let parsed = sse_events(spec, &lines.join("\n"));
            assert_eq!(parsed.len(), 1);
            out.push((*t, parsed[0].1.clone()));
        }
    }
    out
}

/// `preview` events arrive at about `console.preview_hz` a second of wall time, at
/// speed 1 (a window of 1/hz s of data each) and at speed 20 (a whole read each);
/// their data time advances and they hold the four roles.
#[test]
fn preview_events_arrive_at_about_the_configured_rate() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let rt = Rt::new();
    for (hz, speed) in [(10.0, 1.0), (40.0, 1.0), (20.0, 20.0)] {
        let mut c = config(&dir.path().join(format!("{hz}-{speed}")));
        c.console.preview_hz = hz;
        let server = start(&rt, c);
        let a = server.addr;
        let body = json!({"kind": "interactive", "record": false,
            "source": {"kind": "sim", "speed": speed}});
        let r = http(
            a,
            "POST",
            "/api/v1/sessions",
            None,
            Some(body.to_string().as_bytes()),
        );
        assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
        let id = r.json()["id"].as_str().unwrap().to_string();
        let events = follow(
            a,
            &format!("/api/v1/sessions/{id}/events"),
            Duration::from_secs(3),
        );
        let p = previews(&spec, &events);
        assert!(p.len() > 10, "hz {hz} speed {speed}: {} previews", p.len());
        // Skip the first second (the bucket starts full; the session starts up).
        let t0 = p[0].0 + Duration::from_secs(1);
        let late: Vec<_> = p.iter().filter(|(t, _)| *t >= t0).collect();
        let span = late.last().unwrap().0.duration_since(t0).as_secs_f64();
        let rate = late.len() as f64 / span.max(0.5);
        assert!(
            rate > 0.75 * hz && rate < 1.25 * hz,
            "hz {hz} speed {speed}: {rate:.1} previews a second ({} in {span:.2} s)",
            late.len()
        );
        let mut last_t = -1.0;
        for (_, d) in &p {
            let t = d["t_s"].as_f64().unwrap();
            assert!(t > last_t, "data time advances: {t} after {last_t}");
            last_t = t;
            for k in ["input_um", "x_um", "y_um", "z_um"] {
                assert!(d["preview"][k].is_number(), "{d}");
            }
            assert_eq!(d["command"], Value::Null, "no command was posted: {d}");
        }
        let w = p[p.len() / 2].1["window_s"].as_f64().unwrap();
        let expected = if speed == 1.0 { 1.0 / hz } else { 0.1 };
        assert!(
            (w - expected).abs() < 0.2 * expected,
            "hz {hz} speed {speed}: window {w} s"
        );
        let r = http(
            a,
            "POST",
            &format!("/api/v1/sessions/{id}/stop"),
            None,
            None,
        );
        assert_eq!(r.status, 200);
        rt.block_on(server.shutdown()).unwrap();
    }
}

/// A posted command shows in the previews: its id and a phase, then `capturing` with
/// the window filling.
#[test]
fn previews_carry_the_phase_of_the_command_in_hand() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let rt = Rt::new();
    let server = start(&rt, config(dir.path()));
    let a = server.addr;
    let body = json!({"kind": "interactive", "record": false,
        "source": {"kind": "sim", "speed": 5}});
    let r = http(
        a,
        "POST",
        "/api/v1/sessions",
        None,
        Some(body.to_string().as_bytes()),
    );
    let id = r.json()["id"].as_str().unwrap().to_string();
    let path = format!("/api/v1/sessions/{id}/events");
    let follower = std::thread::spawn(move || follow(a, &path, Duration::from_secs(4)));
    std::thread::sleep(Duration::from_millis(500));
    let cmd = br#"{"axis": "x", "target_deg": 36}"#;
    let r = http(
        a,
        "POST",
        &format!("/api/v1/sessions/{id}/commands"),
        None,
        Some(cmd),
    );
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let command_id = r.json()["command"]["command_id"].clone();
    let events = follower.join().unwrap();
    let p = previews(&spec, &events);
    let phases: Vec<String> = p
        .iter()
        .filter(|(_, d)| d["command"]["command_id"] == command_id)
        .map(|(_, d)| d["command"]["phase"].as_str().unwrap().to_string())
        .collect();
    assert!(
        phases.first().is_some_and(|f| f == "moving"),
        "phases {phases:?}"
    );
    assert!(phases.iter().any(|f| f == "capturing"), "phases {phases:?}");
    let fractions: Vec<f64> = p
        .iter()
        .filter_map(|(_, d)| d["command"]["window_fraction"].as_f64())
        .collect();
    assert!(
        fractions.iter().all(|f| (0.0..=1.0).contains(f)),
        "{fractions:?}"
    );
    let names: Vec<String> = events
        .iter()
        .filter_map(|(_, b)| {
            b.lines()
                .find_map(|l| l.strip_prefix("event: ").map(str::to_string))
        })
        .collect();
    assert!(names.iter().any(|n| n == "point"), "{names:?}");
    http(
        a,
        "POST",
        &format!("/api/v1/sessions/{id}/stop"),
        None,
        None,
    );
    rt.block_on(server.shutdown()).unwrap();
}

#[test]
fn serve_refuses_a_preview_rate_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    for bad in ["5", "51", "nan", "-20"] {
        let cfg = dir.path().join("bad.toml");
        std::fs::write(&cfg, format!("[console]\npreview_hz = {bad}\n")).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .args(["serve", "--bind", "127.0.0.1:0", "--config"])
            .arg(&cfg)
            .current_dir(dir.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "preview_hz = {bad}: {err}");
        assert!(
            err.contains("console.preview_hz must be between 10 and 50 Hz"),
            "preview_hz = {bad}: {err}"
        );
    }
}
