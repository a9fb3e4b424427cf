//! A live daemon with an `auth_token` against the document: every route, every
//! documented error, the SSE stream, the 409 of a recording being written, report
//! dates, and a restart (sessions of an earlier run).

use super::code::strings;
use super::spec;
use crate::client::*;
use serde_json::{json, Value};
use stagecal::daemon::Server;
use std::net::SocketAddr;

#[test]
fn a_live_daemon_answers_as_documented() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let rt = Rt::new();
    let bind: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let server = rt
        .block_on(Server::start(config(dir.path()), bind))
        .unwrap();
    let a = server.addr;
    let sessions = "/api/v1/sessions";
    let session = "/api/v1/sessions/{id}";

    let health = conforms(
        &spec,
        "/healthz",
        "get",
        &http(a, "GET", "/healthz", None, None),
    );
    assert_eq!(health["status"], "ok");
    let list = conforms(
        &spec,
        sessions,
        "get",
        &http(a, "GET", sessions, None, None),
    );
    assert_eq!(list["sessions"], json!([]));

    // Creating: auth, malformed bodies, wrong shapes, too large, then a session.
    let create = |token: Option<&str>, body: &[u8]| http(a, "POST", sessions, token, Some(body));
    let good = br#"{"kind": "interactive", "source": {"kind": "sim", "speed": 20}}"#;
    for (token, body, status) in [
        (None, &good[..], 401),
        (Some("wrong"), &good[..], 401),
        (Some(TOKEN), &b""[..], 400),
        (Some(TOKEN), &b"{\"source\":"[..], 400),
        (
            Some(TOKEN),
            &br#"{"source": {"kind": "sim"}, "colour": 1}"#[..],
            422,
        ),
        (Some(TOKEN), &br#"{"source": {"kind": "daq"}}"#[..], 422),
        (
            Some(TOKEN),
            &br#"{"source": {"kind": "sim", "speed": 0}}"#[..],
            422,
        ),
        (
            Some(TOKEN),
            &br#"{"source": {"kind": "sim", "preset": "nope"}}"#[..],
            422,
        ),
        (Some(TOKEN), &vec![b' '; 5000][..], 413),
    ] {
        let r = create(token, body);
        assert_eq!(r.status, status, "{}", String::from_utf8_lossy(&r.body));
        conforms(&spec, sessions, "post", &r);
    }
    out_of_range_is_422(&spec, a, sessions, None);
    let r = create(Some(TOKEN), good);
    assert_eq!(r.status, 201);
    let view = conforms(&spec, sessions, "post", &r);
    assert_eq!(view["state"], "running");
    assert_eq!(view["kind"], "interactive");
    let id = view["id"].as_str().unwrap().to_string();
    let r = create(Some(TOKEN), br#"{"source": {"kind": "sim"}}"#);
    assert_eq!(r.status, 409, "max_sessions = 1");
    conforms(&spec, sessions, "post", &r);

    let r = http(a, "GET", &format!("{sessions}/{id}"), None, None);
    assert_eq!(r.status, 200);
    conforms(&spec, session, "get", &r);
    let r = http(a, "GET", &format!("{sessions}/nope"), None, None);
    assert_eq!(r.status, 404);
    conforms(&spec, session, "get", &r);

    // Follow the session while commanding it.
    let events_path = format!("{sessions}/{id}/events");
    let follower = std::thread::spawn(move || http(a, "GET", &events_path, None, None));
    // The handler answers right after subscribing, and the answer is counted then.
    wait_for("the follower to subscribe", || {
        let m = http(a, "GET", "/metrics", None, None);
        String::from_utf8_lossy(&m.body)
            .contains(r#"route="/api/v1/sessions/{id}/events",status="200""#)
    });
    let commands = "/api/v1/sessions/{id}/commands";
    let command = |a: SocketAddr, sid: &str, token: Option<&str>, body: &[u8]| {
        http(
            a,
            "POST",
            &format!("{sessions}/{sid}/commands"),
            token,
            Some(body),
        )
    };
    let turn = br#"{"axis": "x", "target_deg": 90}"#;
    for (sid, token, body, status) in [
        (id.as_str(), None, &turn[..], 401),
        ("nope", Some(TOKEN), &b"not json"[..], 404),
        (id.as_str(), Some(TOKEN), &b"not json"[..], 400),
        (id.as_str(), Some(TOKEN), &br#"{"axis": "x"}"#[..], 422),
        (
            id.as_str(),
            Some(TOKEN),
            &br#"{"axis": "y", "target_deg": 90}"#[..],
            422,
        ),
        (
            id.as_str(),
            Some(TOKEN),
            &br#"{"axis": "x", "target_deg": 9000}"#[..],
            422,
        ),
        (id.as_str(), Some(TOKEN), &vec![b' '; 5000][..], 413),
    ] {
        let r = command(a, sid, token, body);
        assert_eq!(r.status, status, "{}", String::from_utf8_lossy(&r.body));
        conforms(&spec, commands, "post", &r);
    }
    out_of_range_is_422(&spec, a, "/api/v1/sessions/{id}/commands", Some(&id));
    for (n, deg) in [(1, 90), (2, 180)] {
        let r = command(
            a,
            &id,
            Some(TOKEN),
            format!(r#"{{"axis": "x", "target_deg": {deg}}}"#).as_bytes(),
        );
        assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
        let c = conforms(&spec, commands, "post", &r);
        assert_eq!(c["command"]["target_deg"], json!(deg as f64));
        wait_for("a point", || {
            let v = http(a, "GET", &format!("{sessions}/{id}"), None, None).json();
            v["progress"]["points"].as_u64().unwrap_or(0) >= n
        });
    }

    // Its recording is being written: 409, not an analysis of half a file.
    let report = "/api/v1/recordings/{name}/report";
    let r = http(
        a,
        "GET",
        &format!("/api/v1/recordings/{id}.mcap/report"),
        None,
        None,
    );
    assert_eq!(r.status, 409, "{}", String::from_utf8_lossy(&r.body));
    let e = conforms(&spec, report, "get", &r);
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("still being written"),
        "{e}"
    );

    let stop = "/api/v1/sessions/{id}/stop";
    let r = http(a, "POST", &format!("{sessions}/{id}/stop"), None, None);
    assert_eq!(r.status, 401);
    conforms(&spec, stop, "post", &r);
    let r = http(a, "POST", "/api/v1/sessions/nope/stop", Some(TOKEN), None);
    assert_eq!(r.status, 404);
    conforms(&spec, stop, "post", &r);
    let r = http(
        a,
        "POST",
        &format!("{sessions}/{id}/stop"),
        Some(TOKEN),
        None,
    );
    assert_eq!(r.status, 200);
    let stopped = conforms(&spec, stop, "post", &r);
    assert_eq!(stopped["state"], "stopped");
    assert!(stopped["report"].is_object());
    let r = http(
        a,
        "POST",
        &format!("{sessions}/{id}/stop"),
        Some(TOKEN),
        None,
    );
    assert_eq!(r.status, 409);
    conforms(&spec, stop, "post", &r);
    let r = command(a, &id, Some(TOKEN), turn);
    assert_eq!(r.status, 409);
    conforms(&spec, commands, "post", &r);

    // The stream ended with the `state` event; every event is as documented.
    let events = "/api/v1/sessions/{id}/events";
    let r = follower.join().unwrap();
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("text/event-stream"));
    assert_eq!(r.header("cache-control"), Some("no-cache"));
    let text = conforms(&spec, events, "get", &r);
    let sse = sse_events(&spec, text.as_str().unwrap());
    let names: Vec<&str> = sse.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names.first(), Some(&"session"), "{names:?}");
    assert_eq!(names.last(), Some(&"state"), "{names:?}");
    assert_eq!(
        names.iter().filter(|n| **n == "point").count(),
        2,
        "{names:?}"
    );
    assert!(names.contains(&"progress"), "{names:?}");
    let r = http(a, "GET", "/api/v1/sessions/nope/events", None, None);
    assert_eq!(r.status, 404);
    conforms(&spec, events, "get", &r);

    // Recordings and reports.
    let recordings = conforms(
        &spec,
        "/api/v1/recordings",
        "get",
        &http(a, "GET", "/api/v1/recordings", None, None),
    );
    let rec = &recordings["recordings"][0];
    assert_eq!(rec["name"], json!(format!("{id}.mcap")));
    assert_eq!(rec["complete"], true);
    let r = http(
        a,
        "GET",
        &format!("/api/v1/recordings/{id}.mcap/report"),
        None,
        None,
    );
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let rep = conforms(&spec, report, "get", &r);
    assert_eq!(rep["runs"][0]["points"].as_array().map(Vec::len), Some(2));
    std::fs::write(dir.path().join("recordings/junk.mcap"), b"not a recording").unwrap();
    for (name, status) in [
        ("notes.txt", 400),
        (".hidden.mcap", 400),
        ("nope.mcap", 404),
        ("junk.mcap", 422),
    ] {
        let r = http(
            a,
            "GET",
            &format!("/api/v1/recordings/{name}/report"),
            None,
            None,
        );
        assert_eq!(
            r.status,
            status,
            "{name}: {}",
            String::from_utf8_lossy(&r.body)
        );
        conforms(&spec, report, "get", &r);
    }
    // (Crash recovery at start reads every *.mcap and refuses to start on one that is
    // not MCAP, so the junk goes before the restart below.)
    std::fs::remove_file(dir.path().join("recordings/junk.mcap")).unwrap();

    report_dates(&spec, a);

    // Metrics: the documented families.
    let m = conforms(
        &spec,
        "/metrics",
        "get",
        &http(a, "GET", "/metrics", None, None),
    );
    let m = m.as_str().unwrap();
    let desc = spec["paths"]["/metrics"]["get"]["description"]
        .as_str()
        .unwrap();
    for family in m.lines().filter_map(|l| l.strip_prefix("# TYPE ")) {
        let name = family.split(' ').next().unwrap();
        assert!(
            desc.contains(&format!("`{name}")),
            "/metrics description lacks {name}"
        );
    }

    // Outside the documented routes: still the Error object.
    let error = json!({"$ref": "#/components/schemas/Error"});
    for (method, path, token, status) in [
        ("GET", "/nope", None, 404),
        ("DELETE", sessions, Some(TOKEN), 405),
        // A method the route does not have is 405 before (and without) any token.
        ("DELETE", sessions, None, 405),
        ("TRACE", "/healthz", None, 405),
        ("POST", "/healthz", None, 405),
        ("POST", "/api/v1/recordings", None, 405),
    ] {
        let r = http(a, method, path, token, None);
        assert_eq!(r.status, status);
        assert_valid(&spec, &error, &r.json(), &format!("{method} {path}"));
    }
    rt.block_on(server.shutdown()).unwrap();

    // A second daemon run: the session is in the store only.
    let server = rt
        .block_on(Server::start(config(dir.path()), bind))
        .unwrap();
    let a = server.addr;
    let r = http(a, "GET", &format!("{sessions}/{id}"), None, None);
    assert_eq!(r.status, 200);
    let stored = conforms(&spec, session, "get", &r);
    assert_eq!(stored["progress"], Value::Null);
    assert_eq!(stored["state"], "stopped");
    let r = http(a, "GET", &format!("{sessions}/{id}/events"), None, None);
    assert_eq!(r.status, 409);
    conforms(&spec, events, "get", &r);
    let r = http(
        a,
        "POST",
        &format!("{sessions}/{id}/stop"),
        Some(TOKEN),
        None,
    );
    assert_eq!(r.status, 409);
    conforms(&spec, stop, "post", &r);
    let r = command(a, &id, Some(TOKEN), turn);
    assert_eq!(r.status, 409, "{}", String::from_utf8_lossy(&r.body));
    conforms(&spec, commands, "post", &r);
    let list = conforms(
        &spec,
        sessions,
        "get",
        &http(a, "GET", sessions, None, None),
    );
    assert_eq!(list["sessions"].as_array().map(Vec::len), Some(1));
    rt.block_on(server.shutdown()).unwrap();
}

/// Each numeric request field of the route `template` just outside its documented
/// range (read from the document): 422 naming the field, for a new session (`id`
/// None) or a command to the running session `id`.
fn out_of_range_is_422(spec: &Value, a: SocketAddr, template: &str, id: Option<&str>) {
    let body_schema =
        &spec["paths"][template]["post"]["requestBody"]["content"]["application/json"]["schema"];
    let mut fields = Vec::new();
    super::numeric_fields(spec, body_schema, "", &mut fields);
    assert!(!fields.is_empty(), "{template}: no numeric field");
    let path = id.map_or_else(|| template.to_string(), |id| template.replace("{id}", id));
    for (at, s) in &fields {
        let lo = s["minimum"].as_f64().expect("minimum");
        let hi = s["maximum"].as_f64().expect("maximum");
        let integer = s["type"] == "integer" || strings(&s["type"]).contains("integer");
        let below = if integer {
            lo - 1.0
        } else {
            lo - lo.abs().max(1.0) * 1e-3
        };
        let above = if integer {
            hi * 2.0
        } else {
            hi + hi.abs().max(1.0) * 1e-3
        };
        let field = at.trim_start_matches('.').trim_end_matches("[]");
        let name = field.rsplit('.').next().unwrap();
        for v in [below, above] {
            let value = if at.ends_with("[]") {
                json!([v])
            } else {
                json!(v)
            };
            let mut body = match id {
                None => json!({"source": {"kind": "sim"}}),
                Some(_) => json!({"axis": "x", "target_deg": 90}),
            };
            match id {
                None => body["source"][name] = value,
                Some(_) => body[name] = value,
            }
            let r = http(
                a,
                "POST",
                &path,
                Some(TOKEN),
                Some(body.to_string().as_bytes()),
            );
            assert_eq!(
                r.status,
                422,
                "{body}: {}",
                String::from_utf8_lossy(&r.body)
            );
            let e = conforms(spec, template, "post", &r);
            let msg = e["error"]["message"].as_str().unwrap();
            // The seed is a u64: serde rejects what does not fit, without a field name.
            if name != "seed" {
                assert!(
                    msg.contains(name),
                    "{body}: the message names {name}: {msg}"
                );
            }
        }
    }
}

/// Report dates: not of the shape YYYY-MM-DD is 400; of the shape but not a calendar
/// date, or a calendar date without a report, is 404 (nothing was reported here).
fn report_dates(spec: &Value, a: SocketAddr) {
    let param = &spec["paths"]["/api/v1/reports/{date}"]["parameters"][0];
    assert_eq!(param["name"], "date");
    let shape = jsonschema::draft202012::new(&param["schema"]).unwrap();
    for (date, status) in [
        ("2026-1-1", 400),
        ("20261216", 400),
        ("2026-12-1x", 400),
        ("0000-00-00", 404),
        ("2026-02-30", 404),
        ("2026-13-01", 404),
        ("2026-12-16", 404),
    ] {
        // The documented pattern is the line between the two.
        assert_eq!(shape.is_valid(&json!(date)), status == 404, "{date}");
        for (template, path) in [
            ("/api/v1/reports/{date}", format!("/api/v1/reports/{date}")),
            (
                "/api/v1/reports/{date}/{file}",
                format!("/api/v1/reports/{date}/report.json"),
            ),
        ] {
            let r = http(a, "GET", &path, None, None);
            assert_eq!(
                r.status,
                status,
                "{path}: {}",
                String::from_utf8_lossy(&r.body)
            );
            conforms(spec, template, "get", &r);
        }
    }
}
