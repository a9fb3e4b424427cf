//! Every error status (400, 401, 404, 405, 409, 413, 422) with its JSON body, and the
//! bearer token: mutating requests need it, reads do not.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_request_has_its_status_and_a_json_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.max_sessions = 2;
    cfg.daemon.max_body_bytes = 1024;
    let server = start(&cfg).await;
    let addr = server.addr;
    let raw = |method: &'static str, path: &'static str, body: &'static [u8]| async move {
        request(addr, method, path, &[], Some(body)).await
    };

    // 400: not JSON, truncated JSON, no body; a recording name that is not one.
    assert_error(
        &raw("POST", "/api/v1/sessions", b"not json").await,
        400,
        "malformed",
    );
    assert_error(
        &raw("POST", "/api/v1/sessions", b"{\"source\":").await,
        400,
        "truncated",
    );
    assert_error(
        &post_empty(addr, "/api/v1/sessions").await,
        400,
        "empty body",
    );
    for bad in [
        "..%2Fetc%2Fpasswd",
        "x.txt",
        ".hidden.mcap",
        "a%20b.mcap",
        "..mcap",
    ] {
        for route in [
            format!("/api/v1/recordings/{bad}/report"),
            format!("/api/v1/recordings/{bad}"),
        ] {
            assert_error(&get(addr, &route).await, 400, &route);
        }
    }
    // Neither a missing file nor a symbolic link in the recordings directory (it could
    // name any file) is served; a directory named like a recording neither.
    let recs = &cfg.daemon.recordings_dir;
    std::fs::create_dir_all(recs).unwrap();
    let outside = dir.path().join("outside.mcap");
    std::fs::write(&outside, b"not the daemon's").unwrap();
    std::os::unix::fs::symlink(&outside, recs.join("link.mcap")).unwrap();
    std::fs::create_dir(recs.join("dir.mcap")).unwrap();
    for name in ["none.mcap", "link.mcap", "dir.mcap"] {
        for route in [
            format!("/api/v1/recordings/{name}"),
            format!("/api/v1/recordings/{name}/report"),
        ] {
            assert_error(&get(addr, &route).await, 404, &route);
        }
    }
    std::fs::remove_file(recs.join("link.mcap")).unwrap();
    std::fs::remove_dir(recs.join("dir.mcap")).unwrap();

    // 404: unknown session, route, recording.
    for (method, path) in [
        ("GET", "/api/v1/sessions/nope"),
        ("GET", "/api/v1/sessions/nope/events"),
        ("POST", "/api/v1/sessions/nope/stop"),
        ("GET", "/nope"),
        ("GET", "/api/v2/sessions"),
        ("GET", "/api/v1/recordings/none.mcap/report"),
    ] {
        let r = request(addr, method, path, &[], None).await;
        assert_error(&r, 404, path);
    }
    // Unknown session before a bad body.
    let r = raw("POST", "/api/v1/sessions/nope/commands", b"{").await;
    assert_error(&r, 404, "commands to an unknown session");
    // 405 is JSON too.
    let r = get(addr, "/api/v1/sessions/nope/stop").await;
    assert_error(&r, 405, "GET of a POST route");

    // 413: a body over max_body_bytes.
    let big = json!({"source": {"kind": "sim"}, "pad": "x".repeat(2000)});
    let msg = assert_error(
        &post(addr, "/api/v1/sessions", &big).await,
        413,
        "body too large",
    );
    assert!(
        msg.contains("daemon.max_body_bytes = 1024 bytes"),
        "the 413 states the limit: {msg}"
    );

    // 422: well-formed, but not a session this daemon can run.
    // Each with the field its `error.field` names (a form places the message there).
    let bad_sources = [
        (
            json!({"source": {"kind": "sim", "preset": "paper-z"}}),
            Some("source.preset"),
        ),
        (
            json!({"source": {"kind": "sim", "speed": 0}}),
            Some("source.speed"),
        ),
        (
            json!({"source": {"kind": "sim", "speed": -1}}),
            Some("source.speed"),
        ),
        (
            json!({"source": {"kind": "sim", "speed": 1e9}}),
            Some("source.speed"),
        ),
        (
            json!({"source": {"kind": "sim", "speed": "fast"}}),
            Some("source.speed"),
        ),
        (
            json!({"source": {"kind": "sim", "seed": -3}}),
            Some("source.seed"),
        ),
        (
            json!({"source": {"kind": "sim", "seed": 1.5}}),
            Some("source.seed"),
        ),
        (
            json!({"source": {"kind": "sim"}, "record": "yes"}),
            Some("record"),
        ),
        (
            json!({"source": {"kind": "sim", "colour": "red"}}),
            Some("source.colour"),
        ),
        (
            json!({"source": {"kind": "sim"}, "colour": "red"}),
            Some("colour"),
        ),
        (json!({"source": {"kind": "daq"}}), Some("source.kind")),
        (
            json!({"source": {"kind": "sim", "sample_rate_hz": 10}}),
            Some("source.sample_rate_hz"),
        ),
        (
            json!({"source": {"kind": "sim", "hold_s": 0}}),
            Some("source.hold_s"),
        ),
        (
            json!({"source": {"kind": "sim", "targets_um": []}}),
            Some("source.targets_um"),
        ),
        (
            json!({"source": {"kind": "sim", "targets_um": [1e6]}}),
            Some("source.targets_um[0]"),
        ),
        (
            // The element out of range is the field, as a shape error names it.
            json!({"source": {"kind": "sim", "targets_um": [1, 2, 5000]}}),
            Some("source.targets_um[2]"),
        ),
        (
            json!({"source": {"kind": "sim", "targets_um": [10, "x"]}}),
            Some("source.targets_um[1]"),
        ),
        (
            json!({"kind": "batch", "source": {"kind": "sim"}}),
            Some("kind"),
        ),
        (
            // An empty key names no field a page could place: the message names it.
            json!({"": 1, "source": {"kind": "sim"}}),
            None,
        ),
        (json!({"record": true}), Some("source")),
        (json!({"source": {}}), Some("source.kind")),
        (json!([1, 2, 3]), None),
        (json!([]), None),
        (json!("session"), None),
        (json!(null), None),
        (json!({"kind": 1, "source": {"kind": "sim"}}), Some("kind")),
        (
            json!({"source": {"kind": "sim", "axis": 1}}),
            Some("source.axis"),
        ),
        (
            json!({"kind": "interactive", "source": {"kind": "stream"}}),
            Some("kind"),
        ),
        (
            json!({"source": {"kind": "stream", "seed": 1}}),
            Some("source.seed"),
        ),
    ];
    for (b, field) in &bad_sources {
        let msg = assert_error_field(
            &post(addr, "/api/v1/sessions", b).await,
            422,
            *field,
            &b.to_string(),
        );
        assert!(
            !msg.contains("expected u64") && !msg.contains("expected f64"),
            "{b}: in the API's words, not serde's type names: {msg}"
        );
    }
    // A body that is not an object is said so in the API's words.
    for b in [json!([]), json!([1, 2, 3]), json!(7), json!(null)] {
        let r = post(addr, "/api/v1/sessions", &b).await;
        let msg = assert_error_field(&r, 422, None, &b.to_string());
        assert!(msg.contains("a JSON object is expected"), "{b}: {msg}");
        assert!(!msg.contains("struct"), "{b}: serde's words: {msg}");
    }
    // A key given twice in one object is refused, naming it (JSON parsers keep the
    // last one silently, which would start a session its sender did not mean).
    for (raw, field) in [
        (
            r#"{"source": {"kind": "sim", "kind": "stream"}}"#,
            "source.kind",
        ),
        (
            r#"{"source": {"kind": "stream"}, "source": {"kind": "sim"}}"#,
            "source",
        ),
        (
            r#"{"source": {"kind": "sim", "targets_um": [1, 2], "targets_um": [3]}}"#,
            "source.targets_um",
        ),
    ] {
        let r = request(
            addr,
            "POST",
            "/api/v1/sessions",
            &[("Content-Type", "application/json")],
            Some(raw.as_bytes()),
        )
        .await;
        let msg = assert_error_field(&r, 422, Some(field), raw);
        assert!(msg.contains("twice"), "{raw}: {msg}");
    }
    // The source's own messages, word for word: each names its field, in the message
    // and in `error.field`, whichever order the keys come in.
    let not_for_stream = |f: &str| {
        format!(
            "source.{f}: unknown field `{f}`, which does not apply to a stream source: the producer's /session header and its pace set it; send {{\"kind\": \"stream\"}} (and allow_overdue) only"
        )
    };
    let source_messages = [
        (
            json!({"source": {"kind": "daq"}}),
            "source.kind",
            "source.kind: \"daq\" is not available: this daemon has the simulated NI USB-4432 (\"sim\") and external producers (\"stream\")".to_string(),
        ),
        (
            json!({"source": {"seed": 3}}),
            "source.kind",
            "source.kind: missing field `kind`".to_string(),
        ),
        (
            json!({"source": {"kind": "stream", "seed": 3}}),
            "source.seed",
            not_for_stream("seed"),
        ),
        (
            // `axis` comes before `kind` in the parsed object.
            json!({"source": {"axis": "y", "kind": "stream"}}),
            "source.axis",
            not_for_stream("axis"),
        ),
        (
            json!({"source": {"kind": "stream", "speed": 1}}),
            "source.speed",
            not_for_stream("speed"),
        ),
        (
            json!({"source": {"kind": "stream", "colour": "red"}}),
            "source.colour",
            "source.colour: unknown field `colour`, expected `kind` or `allow_overdue`".to_string(),
        ),
        (
            json!({"source": {"kind": "sim", "colour": "red"}}),
            "source.colour",
            "source.colour: unknown field `colour`, expected one of `kind`, `preset`, `seed`, `speed`, `sample_rate_hz`, `targets_um`, `axis`, `hold_s`, `stage`, `instruments`, `allow_overdue`".to_string(),
        ),
        (
            json!({"source": {"kind": "sim", "seed": "three"}}),
            "source.seed",
            "source.seed: invalid type: string \"three\", expected a whole number from 0 to 18446744073709551615".to_string(),
        ),
    ];
    for (b, field, want) in &source_messages {
        let msg = assert_error_field(
            &post(addr, "/api/v1/sessions", b).await,
            422,
            Some(field),
            &b.to_string(),
        );
        assert_eq!(&msg, want, "{b}");
    }
    assert_eq!(
        server.app.store.list_sessions().unwrap().len(),
        0,
        "no rejected request made a session"
    );

    // A quick program session: when it is over, it cannot take a stop or a command.
    let quick = create(addr, &program(QUICK, 1)).await;
    let quick_id = id_of(&quick);
    assert_eq!(wait_ended(addr, &quick_id).await["state"], "finished");
    let r = post_empty(addr, &format!("/api/v1/sessions/{quick_id}/stop")).await;
    assert_error(&r, 409, "stop of a finished session");
    let cmd = json!({"axis": "x", "target_deg": 10});
    let r = post(addr, &format!("/api/v1/sessions/{quick_id}/commands"), &cmd).await;
    assert_error(&r, 409, "command to a finished program session");

    // Two running sessions: a slow program and an interactive one.
    let prog = id_of(&create(addr, &program(1.0, 2)).await);
    let inter = id_of(&create(addr, &interactive(1.0, 2)).await);
    let r = post(addr, &format!("/api/v1/sessions/{prog}/commands"), &cmd).await;
    assert_error(&r, 409, "command to a program session");
    let r = post(addr, "/api/v1/sessions", &program(1.0, 3)).await;
    assert_error(&r, 409, "more sessions than max_sessions");
    // Commands of the wrong shape or axis to the interactive session.
    let url = format!("/api/v1/sessions/{inter}/commands");
    for (body, field) in [
        (json!({"axis": "y", "target_deg": 10}), "axis"),
        (json!({"axis": "q", "target_deg": 10}), "axis"),
        (json!({"axis": 0, "target_deg": 10}), "axis"),
        (
            json!({"axis": "x", "target_deg": 10, "direction": 1}),
            "direction",
        ),
        (json!({"axis": "x", "target_deg": "ten"}), "target_deg"),
        (json!({"axis": "x", "target_deg": 1e6}), "target_deg"),
        (
            json!({"axis": "x", "target_deg": 10, "direction": "sideways"}),
            "direction",
        ),
        (json!({"axis": "x", "target_deg": 10, "speed": 3}), "speed"),
        (json!({"axis": "x"}), "target_deg"),
    ] {
        let r = post(addr, &url, &body).await;
        assert_error_field(&r, 422, Some(field), &body.to_string());
    }
    let r = request(addr, "POST", &url, &[], Some(b"{]")).await;
    assert_error_field(&r, 400, None, "malformed command");
    assert_error(&post_empty(addr, &url).await, 400, "empty command");
    // Following a session that is not running in this daemon: 409 (stored, not live)
    // is covered by the restart test of daemon_process; here a live one streams.
    let r = get(addr, "/api/v1/sessions").await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["sessions"].as_array().unwrap().len(), 3);

    assert_eq!(server.shutdown().await.unwrap(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_mutating_requests_need_it_and_reads_do_not() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.daemon.auth_token = Some("s3cret-token".into());
    let server = start(&cfg).await;
    let addr = server.addr;
    let body = serde_json::to_vec(&program(QUICK, 1)).unwrap();

    for (what, headers) in [
        ("no Authorization", vec![]),
        ("a wrong token", vec![("Authorization", "Bearer nope")]),
        (
            "a longer token",
            vec![("Authorization", "Bearer s3cret-token2")],
        ),
        (
            "another scheme",
            vec![("Authorization", "Basic s3cret-token")],
        ),
        ("no scheme", vec![("Authorization", "s3cret-token")]),
    ] {
        let r = request(addr, "POST", "/api/v1/sessions", &headers, Some(&body)).await;
        assert_error(&r, 401, what);
        let r = request(addr, "POST", "/api/v1/sessions/x/stop", &headers, None).await;
        assert_error(&r, 401, what);
    }
    assert!(server.app.store.list_sessions().unwrap().is_empty());
    // A missing token and a wrong one are told apart.
    let r = request(addr, "POST", "/api/v1/sessions/x/stop", &[], None).await;
    assert!(
        r.text().contains("send Authorization: Bearer"),
        "{}",
        r.text()
    );
    let wrong = [("Authorization", "Bearer nope")];
    let r = request(addr, "POST", "/api/v1/sessions/x/stop", &wrong, None).await;
    assert!(
        r.text()
            .contains("neither a user's (stagecal users add) nor the daemon's auth_token"),
        "{}",
        r.text()
    );
    // The scheme in any case (RFC 7235): past the check, to the unknown session's 404.
    for scheme in ["bearer", "BEARER"] {
        let h = format!("{scheme} s3cret-token");
        let r = request(
            addr,
            "POST",
            "/api/v1/sessions/x/stop",
            &[("Authorization", h.as_str())],
            None,
        )
        .await;
        assert_error(&r, 404, scheme);
    }
    // Reads need no token.
    assert_eq!(get(addr, "/api/v1/sessions").await.status, 200);
    assert_eq!(get(addr, "/api/v1/recordings").await.status, 200);
    assert_eq!(get(addr, "/healthz").await.status, 200);
    assert_error(
        &get(addr, "/api/v1/sessions/nope").await,
        404,
        "read of an unknown id",
    );
    // The right token works.
    let auth = [("Authorization", "Bearer s3cret-token")];
    let r = request(addr, "POST", "/api/v1/sessions", &auth, Some(&body)).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = id_of(&r.json());
    assert_eq!(wait_ended(addr, &id).await["state"], "finished");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// Every operation of the description with a JSON body: a body of blanks is no JSON
/// document, and is refused with a 400 (an operation whose body is optional takes no
/// body at all, never blanks, as its default).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_of_blanks_is_no_json_on_every_route_that_takes_json() {
    let spec: Value = serde_json::from_str(include_str!("../../deploy/openapi.json")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let mut tried = Vec::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            if op["requestBody"]["content"]
                .get("application/json")
                .is_none()
            {
                continue;
            }
            // A placeholder is filled with a name no resource has: a route that looks
            // the resource up first answers 404, never a success. The two whose body
            // is optional read it first.
            let placeholder = path.contains('{');
            let optional = op["requestBody"]["required"] != true;
            let path = path
                .split('/')
                .map(|s| if s.starts_with('{') { "none" } else { s })
                .collect::<Vec<_>>()
                .join("/");
            let method = method.to_uppercase();
            for blanks in [&b"\t"[..], b" ", b"\r\n", b"  \n "] {
                let r = request(server.addr, &method, &path, &[], Some(blanks)).await;
                let refused = r.status == 400 || (placeholder && !optional && r.status == 404);
                assert!(
                    refused,
                    "{method} {path} {blanks:?}: {} {}",
                    r.status,
                    r.text()
                );
            }
            tried.push(format!("{method} {path}"));
        }
    }
    assert!(
        tried.iter().any(|t| t == "POST /api/v1/reports"),
        "{tried:?}"
    );
    assert!(
        tried
            .iter()
            .any(|t| t == "POST /api/v1/certificates/none/sign"),
        "{tried:?}"
    );
    server.shutdown().await.unwrap();
}
