//! A live daemon in the default configuration (no `auth_token`) against the document:
//! the `{}` alternative of every POST's `security` is what holds, so each POST is
//! served without an `Authorization` header (and a stray one is ignored), and no
//! route answers 401.

use super::spec;
use crate::client::*;
use stagecal::daemon::Server;
use std::net::SocketAddr;

#[test]
fn without_auth_token_posts_need_no_token() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.daemon.auth_token = None;
    let rt = Rt::new();
    let bind: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let server = rt.block_on(Server::start(c, bind)).unwrap();
    let a = server.addr;
    let sessions = "/api/v1/sessions";
    // Every POST, with no token and with a token nobody configured: never 401.
    let body = br#"{"kind": "interactive", "source": {"kind": "sim", "speed": 20}}"#;
    let r = http(a, "POST", sessions, None, Some(body));
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let view = conforms(&spec, sessions, "post", &r);
    let id = view["id"].as_str().unwrap().to_string();
    let r = http(a, "POST", sessions, Some("anything"), Some(body));
    assert_eq!(r.status, 409, "max_sessions = 1, not 401");
    conforms(&spec, sessions, "post", &r);

    let commands = "/api/v1/sessions/{id}/commands";
    for token in [None, Some("anything")] {
        let r = http(
            a,
            "POST",
            &format!("{sessions}/{id}/commands"),
            token,
            Some(br#"{"axis": "x", "target_deg": 90}"#),
        );
        assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
        conforms(&spec, commands, "post", &r);
    }
    let r = http(a, "POST", &format!("{sessions}/{id}/stop"), None, None);
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let stopped = conforms(&spec, "/api/v1/sessions/{id}/stop", "post", &r);
    assert_eq!(stopped["state"], "stopped");

    let r = http(a, "POST", "/api/v1/reports", None, None);
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    conforms(&spec, "/api/v1/reports", "post", &r);
    // With a body: a date and a period; a malformed one (400), a future date (422).
    let today = chrono::Local::now().date_naive().to_string();
    for (body, status) in [
        (format!(r#"{{"date": "{today}", "period": "night"}}"#), 201),
        (r#"{"date": "2026-02-30"}"#.to_string(), 400),
        (r#"{"date": "2999-01-01"}"#.to_string(), 422),
    ] {
        let r = http(a, "POST", "/api/v1/reports", None, Some(body.as_bytes()));
        assert_eq!(
            r.status,
            status,
            "{body}: {}",
            String::from_utf8_lossy(&r.body)
        );
        conforms(&spec, "/api/v1/reports", "post", &r);
    }
    // The cross-site checks (`daemon::guard`) answer as documented, token or not.
    let health = "/healthz";
    for (method, template, path, headers, status) in [
        (
            "POST",
            sessions,
            sessions.to_string(),
            vec![("Content-Type", "text/plain")],
            415,
        ),
        (
            "POST",
            sessions,
            sessions.to_string(),
            vec![
                ("Content-Type", "application/json"),
                ("Origin", "http://evil.example"),
            ],
            403,
        ),
        (
            "GET",
            sessions,
            sessions.to_string(),
            vec![("Host", "evil.example")],
            421,
        ),
        (
            "GET",
            health,
            health.to_string(),
            vec![("Host", "evil.example:8750")],
            421,
        ),
        (
            "POST",
            "/api/v1/sessions/{id}/stream",
            format!("{sessions}/{id}/stream"),
            vec![("Content-Type", "application/json")],
            415,
        ),
    ] {
        let body = (method == "POST").then_some(&body[..]);
        let r = http_with(a, method, &path, &headers, body);
        assert_eq!(r.status, status, "{method} {path} {headers:?}");
        conforms(&spec, template, &method.to_lowercase(), &r);
    }
    rt.block_on(server.shutdown()).unwrap();
}
