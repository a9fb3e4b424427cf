//! `deploy/openapi.json` describes the daemon's HTTP API as implemented:
//!
//! - the routes of `src/daemon/api/` (its `.route("...", ...)` calls and handlers, every
//!   file of it read at compile time) are exactly the documented paths and methods, request bodies and path
//!   parameters match the handlers' extractors, POSTs carry the optional bearer scheme,
//!   error statuses answer the `Error` object, and every `$ref` resolves;
//! - the documented schemas have the fields of the Rust types they describe (request
//!   bodies, `SessionView`, `Progress`, `Point`, ...), the enums their variants, every
//!   numeric request field a range, and the SSE events (`itemSchema`) the names and
//!   data of the handler;
//! - a live daemon (port 0, temp dirs) answers every documented route with a documented
//!   status, content type and body, SSE events included, in both configurations: with
//!   an `auth_token` and without one (`openapi/live.rs`, `openapi/live_default.rs`).
//!
//! Helpers: `openapi/code.rs` reads the code, `openapi/client.rs` talks to the daemon.

use crate::client;
// Also read by `docs` (the router's routes).
#[path = "openapi/code.rs"]
pub(crate) mod code;
#[path = "openapi/live.rs"]
mod live;
#[path = "openapi/live_default.rs"]
mod live_default;

use client::{assert_valid, validator};
use code::*;
use serde_json::{json, Value};
use stagecal::daemon::sessions::SourceSpec;
use std::collections::BTreeSet;

/// The files of `src/daemon/api/`, each by name (`API_FILES`, held against the
/// directory by `every_file_of_the_api_is_read`), and all of them as one text
/// (`API_RS`): the router's routes, its handlers and the SSE event names are looked
/// for in the whole API, whichever room holds them.
macro_rules! api_files {
    ($($file:literal),+ $(,)?) => {
        const API_FILES: &[&str] = &[$($file),+];
        const API_RS: &str = concat!($(include_str!(concat!("../../src/daemon/api/", $file)), "\n"),+);
    };
}
api_files!(
    "mod.rs",
    "certificates.rs",
    "error.rs",
    "fleet.rs",
    "middleware.rs",
    "recordings.rs",
    "reports.rs",
    "service.rs",
    "sessions.rs",
    "users.rs",
);
const VIEWS_RS: &str = include_str!("../../src/daemon/sessions/views.rs");
const REQUEST_RS: &str = include_str!("../../src/daemon/sessions/request.rs");
const LIVE_RS: &str = include_str!("../../src/pipeline/live.rs");
const MODEL_RS: &str = include_str!("../../src/model/mod.rs");
const CERTIFICATES_RS: &str = include_str!("../../src/daemon/api/certificates.rs");
const USERS_RS: &str = include_str!("../../src/daemon/api/users.rs");
const STATE_RS: &str = include_str!("../../src/model/state.rs");
const SPEC: &str = include_str!("../../deploy/openapi.json");

const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];

fn spec() -> Value {
    serde_json::from_str(SPEC).unwrap_or_else(|e| panic!("deploy/openapi.json: {e}"))
}

// ---------------------------------------------------------------------------------
// The document against the code
// ---------------------------------------------------------------------------------

/// `API_RS` is the whole API: every `.rs` file of `src/daemon/api/` is in `API_FILES`
/// (a room added there and not here would hide its routes and handlers from these
/// tests), and every name there is a file.
#[test]
fn every_file_of_the_api_is_read() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/daemon/api");
    let on_disk: BTreeSet<String> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "rs"))
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let read: BTreeSet<String> = API_FILES.iter().map(|f| f.to_string()).collect();
    assert_eq!(
        on_disk, read,
        "the files of src/daemon/api/ against API_FILES in tests/contracts/openapi.rs"
    );
    for dir in std::fs::read_dir(&dir).unwrap() {
        let p = dir.unwrap().path();
        assert!(
            !p.is_dir(),
            "{}: a directory under src/daemon/api/; teach API_FILES to read it",
            p.display()
        );
    }
}

#[test]
fn every_route_is_documented_and_every_documented_route_exists() {
    let spec = spec();
    let router: BTreeSet<(String, String)> = router_routes()
        .into_iter()
        .flat_map(|(p, ms)| ms.into_iter().map(move |(m, _)| (p.clone(), m)))
        .collect();
    let paths = spec["paths"].as_object().expect("paths");
    let documented: BTreeSet<(String, String)> = paths
        .iter()
        .flat_map(|(p, item)| {
            METHODS
                .iter()
                .filter(|m| item.get(**m).is_some())
                .map(move |m| (p.clone(), m.to_string()))
        })
        .collect();
    let missing: Vec<_> = router.difference(&documented).collect();
    let extra: Vec<_> = documented.difference(&router).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "routes of src/daemon/api/ not in deploy/openapi.json: {missing:?}; documented routes src/daemon/api/ does not have: {extra:?}"
    );
}

#[test]
fn operations_match_their_handlers() {
    let spec = spec();
    assert!(
        spec["openapi"]
            .as_str()
            .is_some_and(|v| v.starts_with("3.2.")),
        "openapi must be 3.2.x (itemSchema describes the SSE events)"
    );
    assert!(
        spec.get("security").is_none(),
        "no global security: reads are open"
    );
    let bearer = &spec["components"]["securitySchemes"]["bearerAuth"];
    assert_eq!(bearer["type"], "http");
    assert_eq!(bearer["scheme"], "bearer");
    let mut ids = BTreeSet::new();
    for (path, handlers) in router_routes() {
        let item = &spec["paths"][&path];
        for (method, handler) in handlers {
            let op = &item[&method];
            let at = format!("{method} {path}");
            assert!(
                ids.insert(op["operationId"].as_str().expect("operationId").to_string()),
                "{at}: duplicate operationId"
            );
            let params = handler_params(&handler);
            // Path parameters: declared (on the path item or the operation), required,
            // exactly the template's, and the handler extracts a Path.
            let declared: BTreeSet<String> = item["parameters"]
                .as_array()
                .into_iter()
                .chain(op["parameters"].as_array())
                .flatten()
                .filter(|p| p["in"] == "path")
                .inspect(|p| assert_eq!(p["required"], true, "{at}: path parameter not required"))
                .map(|p| p["name"].as_str().unwrap().to_string())
                .collect();
            let template = template_params(&path);
            assert_eq!(declared, template, "{at}: path parameters");
            assert_eq!(
                params.contains("Path("),
                !template.is_empty(),
                "{at}: handler {handler} and the template disagree on path parameters"
            );
            // A request body exactly when the handler reads one.
            // A producer's stream (`daemon::stream`) reads its body piece by piece: an
            // MCAP body, exempt from the body limit and the request timeout.
            let streams = params.contains("body::Body");
            let reads_body = params.contains(": Bytes") || params.contains("Json<") || streams;
            let body = &op["requestBody"];
            assert_eq!(
                body.is_object(),
                reads_body,
                "{at}: requestBody against {handler}({params})"
            );
            let responses = op["responses"].as_object().expect("responses");
            let codes: BTreeSet<&str> = responses.keys().map(String::as_str).collect();
            if reads_body {
                // Required, except makeReport's (no body asks for the last 24 hours)
                // and signCertificate's (no body signs as `Approver`).
                let optional =
                    op["operationId"] == "makeReport" || op["operationId"] == "signCertificate";
                assert_eq!(
                    body["required"], !optional,
                    "{at}: the body is required (makeReport's and signCertificate's are optional)"
                );
                let media = if streams {
                    "application/octet-stream"
                } else {
                    "application/json"
                };
                assert!(
                    body["content"][media]["schema"].is_object(),
                    "{at}: {media}"
                );
                let codes_of_a_body: &[&str] = if streams {
                    &["422"]
                } else {
                    &["400", "413", "422"]
                };
                for c in codes_of_a_body {
                    assert!(
                        codes.contains(c),
                        "{at}: a body-reading route can answer {c}"
                    );
                }
            }
            // Mutating methods: the bearer scheme or nothing (the token is optional:
            // enforced only with `auth_token` configured), and 401.
            let mutating = !matches!(method.as_str(), "get" | "head" | "options");
            if mutating {
                assert_eq!(
                    op["security"],
                    json!([{"bearerAuth": []}, {}]),
                    "{at}: security"
                );
                assert!(
                    op["responses"]["401"]["description"].as_str().is_some_and(|d| d
                        .starts_with("Only when the daemon has users (`stagecal users add`) or `daemon.auth_token` is configured")),
                    "{at}: 401 says it needs users or a configured token"
                );
                // The role it needs, which `tests/daemon/users.rs` holds the daemon to.
                let role = op["x-stagecal-role"].as_str().unwrap_or_default();
                assert!(
                    stagecal::users::Role::parse(role).is_some(),
                    "{at}: x-stagecal-role {role:?} is a role"
                );
                assert!(
                    op["responses"]["403"]["description"]
                        .as_str()
                        .is_some_and(|d| d.contains("names the role needed")),
                    "{at}: 403 says a role too low is refused"
                );
                assert!(codes.contains("401"), "{at}: can answer 401");
                // `daemon::guard`: a foreign Origin, a body of another media type.
                for c in ["403", "415"] {
                    assert!(codes.contains(c), "{at}: a mutating route can answer {c}");
                }
            } else {
                assert!(op.get("security").is_none(), "{at}: reads need no token");
                assert!(!codes.contains("401"), "{at}: reads never answer 401");
            }
            if !template.is_empty() {
                assert!(codes.contains("404"), "{at}: unknown resource answers 404");
            }
            // `daemon::guard`, on every route: a Host the daemon does not serve.
            assert!(codes.contains("421"), "{at}: a Host not served answers 421");
            // Every route but a stream is under the request timeout
            // (`daemon.request_timeout_s`).
            assert_eq!(
                codes.contains("503"),
                !streams,
                "{at}: a timed-out request answers 503 (a stream is never timed out)"
            );
            for (code, r) in responses {
                assert!(
                    code.len() == 3 && code.parse::<u16>().is_ok(),
                    "{at}: response key {code}"
                );
                assert!(r["description"].is_string(), "{at} {code}: description");
                let error = json!({"$ref": "#/components/schemas/Error"});
                if at == "get /healthz" && code == "503" {
                    // A degraded store has its own body; a timeout is the Error object.
                    assert_eq!(
                        r["content"]["application/json"]["schema"],
                        json!({"oneOf": [{"$ref": "#/components/schemas/HealthDegraded"}, error]}),
                        "{at} {code}"
                    );
                } else if code.starts_with('4') || code.starts_with('5') {
                    assert_eq!(
                        r["content"]["application/json"]["schema"], error,
                        "{at} {code}: errors are the Error object"
                    );
                } else {
                    // 308: the page's address without its slash, redirected.
                    assert!(
                        code.starts_with('2')
                            || (at == "get /api/v1/reports/{date}" && code == "308"),
                        "{at}: unexpected {code}"
                    );
                }
            }
        }
    }
    // The statuses the API module documents are all used somewhere.
    let all: BTreeSet<String> = spec["paths"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|item| METHODS.iter().filter_map(|m| item.get(*m)))
        .flat_map(|op| keys(&op["responses"]))
        .collect();
    for c in [
        "200", "201", "202", "400", "401", "403", "404", "409", "413", "415", "421", "422", "500",
    ] {
        assert!(all.contains(c), "no route documents {c}");
    }
}

/// Every `$ref` in `v`.
fn refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x) {
                    ("$ref", Value::String(s)) => out.push(s.clone()),
                    _ => refs(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
        _ => {}
    }
}

#[test]
fn every_ref_resolves_and_every_schema_is_used() {
    let spec = spec();
    let mut all = Vec::new();
    refs(&spec, &mut all);
    for r in &all {
        let pointer = r
            .strip_prefix('#')
            .unwrap_or_else(|| panic!("{r}: only local references"));
        assert!(spec.pointer(pointer).is_some(), "{r} does not resolve");
    }
    for name in keys(&spec["components"]["schemas"]) {
        let target = format!("#/components/schemas/{name}");
        assert!(
            all.contains(&target),
            "components.schemas.{name} is never referenced"
        );
    }
}

#[test]
fn schemas_have_the_fields_of_the_rust_types() {
    let spec = spec();
    check_struct(
        &spec,
        REQUEST_RS,
        "CreateSession",
        "CreateSession",
        Role::Request,
    );
    // The source by its kind (`the_source_schema_is_the_parser`); the view's source is
    // `SourceSpec::shown`: a sim source's fields as serialized, and a stream source as
    // its kind alone, so only `kind` is always there.
    let sim_fields: BTreeSet<String> = SourceSpec::FIELDS[0]
        .1
        .iter()
        .map(|f| f.to_string())
        .collect();
    let view = schema(&spec, "SourceView");
    assert_eq!(
        keys(&view["properties"]),
        sim_fields,
        "SourceView.properties against SourceSpec::FIELDS of sim"
    );
    assert_eq!(
        strings(&view["required"]),
        BTreeSet::from(["kind".to_string()])
    );
    assert!(REQUEST_RS.contains("pub fn shown(&self) -> serde_json::Value"));
    check_struct(
        &spec,
        REQUEST_RS,
        "PostCommand",
        "PostCommand",
        Role::Request,
    );
    check_struct(
        &spec,
        VIEWS_RS,
        "SessionView",
        "SessionView",
        Role::Response,
    );
    check_struct(&spec, LIVE_RS, "Progress", "Progress", Role::Response);
    check_struct(&spec, MODEL_RS, "Point", "Point", Role::Response);
    check_struct(&spec, MODEL_RS, "RoleSd", "RoleSd", Role::Response);
    check_struct(
        &spec,
        MODEL_RS,
        "ScrewCommand",
        "ScrewCommand",
        Role::Response,
    );
    check_struct(
        &spec,
        CERTIFICATES_RS,
        "CreateCertificate",
        "CertificateRequest",
        Role::Request,
    );
    check_struct(
        &spec,
        CERTIFICATES_RS,
        "SignCertificate",
        "SignRequest",
        Role::Request,
    );
    check_struct(&spec, USERS_RS, "CreateUser", "UserRequest", Role::Request);
    check_enum(&spec, REQUEST_RS, "Kind", "SessionKind");
    check_enum(&spec, STATE_RS, "SessionState", "SessionState");
    check_enum(&spec, MODEL_RS, "Axis", "Axis");
    check_enum(&spec, MODEL_RS, "Direction", "Direction");
    // The SSE events: `LiveEvent` variants (serde tag `type`), the names the handler
    // gives them, and the initial `session` event.
    let variants = enum_variants(LIVE_RS, "LiveEvent");
    let mut names: BTreeSet<String> = BTreeSet::new();
    let mut from = 0;
    while let Some(i) = API_RS[from..].find(".event(\"") {
        let s = from + i + ".event(\"".len();
        let e = s + API_RS[s..].find('"').unwrap();
        names.insert(API_RS[s..e].to_string());
        from = e;
    }
    for v in &variants {
        let arm = API_RS
            .lines()
            .find(|l| {
                l.to_lowercase()
                    .contains(&format!("liveevent::{v} {{ .. }} =>"))
            })
            .unwrap_or_else(|| panic!("no SSE name for LiveEvent::{v} in src/daemon/api/"));
        let name = arm.split('"').nth(1).unwrap();
        assert_eq!(name, v, "the SSE name of LiveEvent::{v} is its serde tag");
        names.insert(name.to_string());
    }
    let events = sse_data_schemas(&spec);
    assert_eq!(
        keys(&events),
        names,
        "the SSE itemSchema against src/daemon/api/"
    );
    assert_eq!(
        events["session"],
        json!({"$ref": "#/components/schemas/SessionView"}),
        "the first event is the session's view"
    );
    for v in &variants {
        let schema_ref = events[v]["$ref"].as_str().unwrap();
        let s = spec.pointer(schema_ref.trim_start_matches('#')).unwrap();
        assert_eq!(
            s["properties"]["type"]["const"],
            json!(v),
            "{schema_ref}: type"
        );
    }
    // A response that is all-or-nothing `Option`s in Rust is nullable in the schema.
    let (_, view) = struct_fields(VIEWS_RS, "SessionView");
    let sv = schema(&spec, "SessionView");
    for f in view.iter().filter(|f| f.ty.starts_with("Option<")) {
        let p = &sv["properties"][&f.name];
        let nullable = strings(&p["type"]).contains("null")
            || p["oneOf"]
                .as_array()
                .is_some_and(|a| a.contains(&json!({"type": "null"})));
        assert!(nullable, "SessionView.{} is an Option: nullable", f.name);
    }
}

/// `ReportRequest` is what `daemon::reports` parses: its fields, no others, the
/// periods; every example is accepted by the parser, and bodies the schema refuses
/// are refused by it.
#[test]
fn the_report_request_schema_is_the_parser() {
    use stagecal::daemon::reports::{ReportRequest, FIELDS};
    let spec = spec();
    let s = schema(&spec, "ReportRequest");
    assert_eq!(
        keys(&s["properties"]),
        FIELDS
            .iter()
            .map(|f| f.to_string())
            .collect::<BTreeSet<_>>(),
        "ReportRequest.properties against daemon::reports::FIELDS"
    );
    assert_eq!(s["additionalProperties"], false);
    assert!(s.get("required").is_none(), "every field is optional");
    assert_eq!(s["properties"]["period"]["enum"], json!(["day", "night"]));
    let examples = s["examples"].as_array().expect("examples");
    assert!(!examples.is_empty());
    for ex in examples {
        let body = serde_json::to_vec(ex).unwrap();
        ReportRequest::parse(&body).unwrap_or_else(|e| panic!("example {ex}: {e}"));
    }
    let v = validator(&spec, "#/components/schemas/ReportRequest");
    for bad in [
        json!({"date": "2026-12-15", "since": "7d"}),
        json!({"period": "week"}),
        json!({"date": 20261215}),
        json!({"date": "15.12.2026"}),
        json!({"date": null}),
        json!({"period": null}),
    ] {
        assert!(!v.is_valid(&bad), "the schema accepts {bad}");
        let body = serde_json::to_vec(&bad).unwrap();
        assert!(
            ReportRequest::parse(&body).is_err(),
            "the parser accepts {bad}"
        );
    }
}

/// `SourceSpec` is a `oneOf` by `kind`, one branch per variant of the Rust enum, each
/// with exactly the fields its parser reads (`SourceSpec::FIELDS`), `kind` a single
/// value and nothing else allowed; and the schema and the parser agree on what they
/// accept: a stream source with a twin's field is invalid by the schema, not only by
/// the daemon.
#[test]
fn the_source_schema_is_the_parser() {
    let spec = spec();
    let s = schema(&spec, "SourceSpec");
    let kinds: BTreeSet<String> = SourceSpec::FIELDS
        .iter()
        .map(|(k, _)| k.to_string())
        .collect();
    assert_eq!(
        enum_variants(REQUEST_RS, "SourceSpec"),
        kinds,
        "SourceSpec's variants against SourceSpec::FIELDS"
    );
    let (_, sim) = struct_fields(REQUEST_RS, "SimSource");
    assert_eq!(
        sim.iter()
            .map(|f| f.name.as_str())
            .chain(["kind"])
            .collect::<BTreeSet<_>>(),
        SourceSpec::FIELDS[0].1.iter().copied().collect(),
        "SimSource's fields and kind against SourceSpec::FIELDS of sim"
    );
    let sim_branch = schema(&spec, "SimSource");
    for f in &sim {
        assert_eq!(
            admits_null(&sim_branch["properties"][&f.name]),
            f.ty.starts_with("Option<"),
            "SimSource.{}: admits null exactly when it is an Option ({})",
            f.name,
            f.ty
        );
    }
    let disc = &s["discriminator"];
    assert_eq!(disc["propertyName"], "kind");
    assert_eq!(keys(&disc["mapping"]), kinds, "discriminator.mapping");
    let branches: Vec<&Value> = s["oneOf"]
        .as_array()
        .expect("SourceSpec.oneOf")
        .iter()
        .collect();
    assert_eq!(branches.len(), kinds.len(), "one oneOf branch per kind");
    for (kind, fields) in SourceSpec::FIELDS {
        let target = disc["mapping"][kind].as_str().unwrap();
        assert!(
            branches.contains(&&json!({"$ref": target})),
            "{kind}: {target} is a branch of oneOf"
        );
        let b = spec.pointer(target.trim_start_matches('#')).unwrap();
        let at = format!("SourceSpec, kind {kind} ({target})");
        assert_eq!(b["type"], "object", "{at}");
        assert_eq!(b["additionalProperties"], false, "{at}");
        assert_eq!(b["required"], json!(["kind"]), "{at}");
        assert_eq!(b["properties"]["kind"]["enum"], json!([kind]), "{at}");
        assert_eq!(
            keys(&b["properties"]),
            fields.iter().map(|f| f.to_string()).collect(),
            "{at}: properties against SourceSpec::FIELDS"
        );
    }
    let v = validator(&spec, "#/components/schemas/SourceSpec");
    let parses = |x: &Value| serde_json::from_value::<SourceSpec>(x.clone());
    for good in [
        json!({"kind": "stream"}),
        json!({"kind": "sim"}),
        json!({"kind": "sim", "preset": "paper-y", "seed": 3, "speed": 10, "axis": "y"}),
        json!({"kind": "sim", "seed": null, "targets_um": [0, 100], "hold_s": 1}),
    ] {
        assert!(v.is_valid(&good), "the schema refuses {good}");
        parses(&good).unwrap_or_else(|e| panic!("the parser refuses {good}: {e}"));
    }
    for bad in [
        json!({"kind": "stream", "seed": 1}),
        json!({"kind": "stream", "speed": 1}),
        json!({"kind": "stream", "preset": "paper-x"}),
        json!({"kind": "stream", "colour": "red"}),
        json!({"kind": "sim", "colour": "red"}),
        json!({"kind": "sim", "seed": "3"}),
        json!({"kind": "daq"}),
        json!({"seed": 1}),
        json!({}),
    ] {
        assert!(!v.is_valid(&bad), "the schema accepts {bad}");
        assert!(parses(&bad).is_err(), "the parser accepts {bad}");
    }
}

#[test]
fn examples_validate_and_counterexamples_do_not() {
    let spec = spec();
    for (name, s) in spec["components"]["schemas"].as_object().unwrap() {
        for ex in s["examples"].as_array().into_iter().flatten() {
            assert_valid(
                &spec,
                &json!({"$ref": format!("#/components/schemas/{name}")}),
                ex,
                name,
            );
        }
    }
    for (path, item) in spec["paths"].as_object().unwrap() {
        for m in METHODS {
            for (code, r) in item[m]["responses"].as_object().into_iter().flatten() {
                let media = &r["content"]["application/json"];
                if let Some(ex) = media.get("example") {
                    assert_valid(&spec, &media["schema"], ex, &format!("{m} {path} {code}"));
                }
            }
        }
    }
    let bad = |name: &str, instance: Value| {
        let v = validator(&spec, &format!("#/components/schemas/{name}"));
        assert!(!v.is_valid(&instance), "{name} accepts {instance}");
    };
    bad(
        "CreateSession",
        json!({"source": {"kind": "sim"}, "extra": 1}),
    );
    bad("CreateSession", json!({"kind": "program"}));
    bad(
        "CreateSession",
        json!({"source": {"kind": "stream", "seed": 1}}),
    );
    bad("PostCommand", json!({"axis": "z", "target_deg": 1}));
    bad("Error", json!({"error": {"status": 404}}));
}

/// The SSE route's events, name -> the schema of its JSON data, read from the
/// response's `itemSchema` (one `oneOf` branch per event: `event` a const, `data` a
/// string of `application/json` with its `contentSchema`).
fn sse_data_schemas(spec: &Value) -> Value {
    let ok = &spec["paths"]["/api/v1/sessions/{id}/events"]["get"]["responses"]["200"];
    let media = ok["content"].as_object().expect("content");
    assert_eq!(
        media.keys().collect::<Vec<_>>(),
        ["text/event-stream"],
        "the event stream is text/event-stream only"
    );
    let item = &media["text/event-stream"]["itemSchema"];
    let mut out = serde_json::Map::new();
    for branch in item["oneOf"].as_array().expect("itemSchema.oneOf") {
        assert_eq!(branch["required"], json!(["event", "data"]), "{branch}");
        assert_eq!(branch["additionalProperties"], false, "{branch}");
        let name = branch["properties"]["event"]["const"]
            .as_str()
            .unwrap_or_else(|| panic!("{branch}: event is a const"));
        let data = &branch["properties"]["data"];
        assert_eq!(data["type"], "string", "{name}: data is a string");
        assert_eq!(data["contentMediaType"], "application/json", "{name}");
        let prev = out.insert(name.to_string(), data["contentSchema"].clone());
        assert!(prev.is_none(), "event {name} documented twice");
    }
    Value::Object(out)
}

/// A schema whose `type` (a string or a list) admits numbers.
fn is_numeric(s: &Value) -> bool {
    let types: Vec<&str> = match &s["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
        _ => Vec::new(),
    };
    types.iter().any(|t| matches!(*t, "number" | "integer"))
}

/// The numeric fields of a request schema: (path, schema), through `$ref`s, nullable
/// unions and array items.
fn numeric_fields(spec: &Value, s: &Value, at: &str, out: &mut Vec<(String, Value)>) {
    if let Some(r) = s["$ref"].as_str() {
        let target = spec.pointer(r.trim_start_matches('#')).unwrap();
        return numeric_fields(spec, target, at, out);
    }
    for sub in s["allOf"]
        .as_array()
        .into_iter()
        .chain(s["oneOf"].as_array())
        .flatten()
    {
        numeric_fields(spec, sub, at, out);
    }
    if is_numeric(s) {
        out.push((at.to_string(), s.clone()));
    }
    if let Some(items) = s.get("items") {
        numeric_fields(spec, items, &format!("{at}[]"), out);
    }
    for (k, p) in s["properties"].as_object().into_iter().flatten() {
        numeric_fields(spec, p, &format!("{at}.{k}"), out);
    }
}

#[test]
fn every_numeric_request_field_has_a_range() {
    let spec = spec();
    let mut fields = Vec::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for m in METHODS {
            let body = &item[m]["requestBody"]["content"]["application/json"]["schema"];
            if body.is_object() {
                numeric_fields(&spec, body, &format!("{m} {path}"), &mut fields);
            }
        }
    }
    let names: BTreeSet<&str> = fields
        .iter()
        .map(|(at, _)| at.rsplit(' ').next().unwrap())
        .collect();
    // The numeric fields of the request types (a new one must be added here, with its
    // range documented).
    let expected = BTreeSet::from([
        "/api/v1/sessions.source.seed",
        "/api/v1/sessions.source.speed",
        "/api/v1/sessions.source.sample_rate_hz",
        "/api/v1/sessions.source.hold_s",
        "/api/v1/sessions.source.targets_um[]",
        "/api/v1/sessions/{id}/commands.target_deg",
    ]);
    assert_eq!(names, expected);
    for (at, s) in &fields {
        let lo = s.get("minimum").or(s.get("exclusiveMinimum"));
        let hi = s.get("maximum").or(s.get("exclusiveMaximum"));
        assert!(
            lo.is_some_and(Value::is_number) && hi.is_some_and(Value::is_number),
            "{at}: a documented range (minimum and maximum): {s}"
        );
        assert!(lo.unwrap().as_f64() < hi.unwrap().as_f64(), "{at}: {s}");
        let d = s["description"].as_str().unwrap_or_default();
        let lo_text = lo.unwrap().to_string();
        assert!(
            d.contains(&format!("{} ..= ", lo_text.trim_end_matches(".0"))),
            "{at}: the description states the range from {lo_text}: {d:?}"
        );
    }
    // The ranges are the code's (its constants, where it has them).
    let src = &schema(&spec, "SimSource")["properties"];
    let range = |s: &Value| {
        (
            s["minimum"].as_f64().unwrap(),
            s["maximum"].as_f64().unwrap(),
        )
    };
    assert_eq!(
        range(&src["sample_rate_hz"]),
        stagecal::daemon::sessions::SAMPLE_RATE_HZ,
        "sample_rate_hz"
    );
    assert_eq!(
        range(&src["hold_s"]),
        stagecal::source::sim::bounds::HOLD_S,
        "hold_s"
    );
    assert_eq!(
        src["targets_um"]["maxItems"].as_u64(),
        Some(stagecal::source::sim::bounds::MAX_TARGETS as u64)
    );
    // The array of targets is bounded too.
    let t = &schema(&spec, "SimSource")["properties"]["targets_um"];
    assert_eq!(
        (t["minItems"].as_u64(), t["maxItems"].as_u64()),
        (Some(1), Some(1000))
    );
}

/// The twin's presets as the schema lists them are the twin's own, all of them: a
/// client built from the schema can start every session the daemon can.
#[test]
fn the_preset_enum_is_the_twins_preset_list() {
    let spec = spec();
    let listed: Vec<&str> = spec["components"]["schemas"]["SimSource"]["properties"]["preset"]
        ["enum"]
        .as_array()
        .expect("SimSource.preset has an enum")
        .iter()
        .map(|v| v.as_str().expect("a preset name"))
        .collect();
    assert_eq!(listed, stagecal::source::sim::PRESETS.to_vec());
}

/// A certificate number: the schema's pattern says what `certificate::build` takes
/// (its unit test holds the same lists).
#[test]
fn the_certificate_number_pattern_is_the_builders() {
    let spec = spec();
    let v = validator(
        &spec,
        "#/components/schemas/CertificateRequest/properties/number",
    );
    for good in ["CAL-1", "C/1", "CAL-2026-0042", "a.b_c-d/E9", "1"] {
        assert!(v.is_valid(&json!(good)), "{good:?}");
    }
    for bad in [
        "",
        "/",
        ".",
        "..",
        "CAL-1/",
        "/CAL-1",
        "CAL//1",
        "a/../CAL-1",
        "a/./b",
        "-1",
        "1-",
        "a b",
        "CAL_1.",
        "é",
    ] {
        assert!(!v.is_valid(&json!(bad)), "{bad:?}");
    }
}
