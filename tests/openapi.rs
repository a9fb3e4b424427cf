//! `deploy/openapi.json` describes the daemon's HTTP API as implemented:
//!
//! - the routes of `src/daemon/api.rs` (its `.route("...", ...)` calls, read at compile
//!   time) are exactly the documented paths and methods, request bodies and path
//!   parameters match the handlers' extractors, POSTs carry the bearer scheme, error
//!   statuses answer the `Error` object, and every `$ref` resolves;
//! - the documented schemas have the fields of the Rust types they describe (request
//!   bodies, `SessionView`, `Progress`, `Point`, ...), the enums their variants, and the
//!   SSE event names those of the handler;
//! - a live daemon (port 0, temp dirs, a token) answers every documented route with a
//!   documented status and a body that validates against the documented schema, SSE
//!   events included.

use serde_json::{json, Value};
use stagecal::config::Config;
use stagecal::daemon::Server;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant};

const API_RS: &str = include_str!("../src/daemon/api.rs");
const SESSIONS_RS: &str = include_str!("../src/daemon/sessions.rs");
const LIVE_RS: &str = include_str!("../src/pipeline/live.rs");
const MODEL_RS: &str = include_str!("../src/model/mod.rs");
const SPEC: &str = include_str!("../deploy/openapi.json");

const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];

fn spec() -> Value {
    serde_json::from_str(SPEC).unwrap_or_else(|e| panic!("deploy/openapi.json: {e}"))
}

// ---------------------------------------------------------------------------------
// Reading the router out of api.rs
// ---------------------------------------------------------------------------------

/// The text between the parenthesis at `open` and its match.
fn balanced(text: &str, open: usize) -> &str {
    assert_eq!(&text[open..open + 1], "(");
    let mut depth = 0;
    for (i, c) in text[open..].char_indices() {
        match c {
            '(' => depth += 1,
            ')' => {
                depth -= 1;
                if depth == 0 {
                    return &text[open + 1..open + i];
                }
            }
            _ => {}
        }
    }
    panic!("unbalanced parentheses at byte {open}");
}

/// `(method, handler)` pairs of a method-router expression like
/// `get(list_sessions).post(create_session)`.
fn method_handlers(expr: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let bytes = expr.as_bytes();
    for m in METHODS {
        let pat = format!("{m}(");
        let mut from = 0;
        while let Some(i) = expr[from..].find(&pat) {
            let at = from + i;
            from = at + pat.len();
            let before = if at == 0 { b' ' } else { bytes[at - 1] };
            if before.is_ascii_alphanumeric() || before == b'_' {
                continue; // part of a longer name
            }
            let handler = balanced(expr, at + m.len()).trim().to_string();
            out.push((m.to_string(), handler));
        }
    }
    for unsupported in ["any(", "on(", "_service("] {
        assert!(
            !expr.contains(unsupported),
            "route expression {expr:?} uses {unsupported}: teach tests/openapi.rs to read it"
        );
    }
    assert!(!out.is_empty(), "no method in route expression {expr:?}");
    out
}

/// The router's routes: path -> [(method, handler)].
fn router_routes() -> BTreeMap<String, Vec<(String, String)>> {
    for unsupported in [".nest(", ".merge(", ".route_service(", ".nest_service("] {
        assert!(
            !API_RS.contains(unsupported),
            "api.rs uses {unsupported}: teach tests/openapi.rs to read it"
        );
    }
    let mut routes = BTreeMap::new();
    let mut from = 0;
    while let Some(i) = API_RS[from..].find(".route(") {
        let open = from + i + ".route".len();
        let args = balanced(API_RS, open);
        from = open + args.len();
        let args = args.trim();
        let rest = args
            .strip_prefix('"')
            .unwrap_or_else(|| panic!(".route( without a literal path: {args:?}"));
        let end = rest.find('"').unwrap();
        let path = rest[..end].to_string();
        let expr = rest[end + 1..].trim_start().trim_start_matches(',');
        let prev = routes.insert(path.clone(), method_handlers(expr));
        assert!(prev.is_none(), "route {path} registered twice");
    }
    assert!(
        routes.len() >= 9,
        "only {} routes found in api.rs",
        routes.len()
    );
    routes
}

/// The parameter list of `async fn name(...)` in api.rs.
fn handler_params(name: &str) -> &'static str {
    let pat = format!("async fn {name}(");
    let at = API_RS
        .find(&pat)
        .unwrap_or_else(|| panic!("handler {name} not found in api.rs"));
    balanced(API_RS, at + pat.len() - 1)
}

/// `{x}` segments of a path template.
fn template_params(path: &str) -> BTreeSet<String> {
    path.split('/')
        .filter_map(|s| s.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
        .map(str::to_string)
        .collect()
}

// ---------------------------------------------------------------------------------
// Reading Rust types
// ---------------------------------------------------------------------------------

#[derive(Debug)]
struct Field {
    name: String,
    ty: String,
    attrs: String,
}

/// The fields of `pub struct name { ... }` in `src`, and the struct's attributes.
fn struct_fields(src: &str, name: &str) -> (String, Vec<Field>) {
    let pat = format!("pub struct {name} {{");
    let at = src
        .find(&pat)
        .unwrap_or_else(|| panic!("pub struct {name} not found"));
    // The struct's own attributes: the `#[...]` lines right above it.
    let head: Vec<&str> = src[..at].lines().rev().collect();
    let struct_attrs = head
        .iter()
        .take_while(|l| l.trim_start().starts_with("#[") || l.trim_start().starts_with("///"))
        .map(|l| l.trim())
        .collect::<Vec<_>>()
        .join(" ");
    let body_start = at + pat.len();
    let body_end = body_start + src[body_start..].find("\n}").expect("end of struct");
    let mut fields = Vec::new();
    let mut attrs = String::new();
    for line in src[body_start..body_end].lines() {
        let l = line.trim();
        if l.starts_with("#[") {
            attrs.push_str(l);
        } else if let Some(decl) = l.strip_prefix("pub ") {
            let (n, ty) = decl.split_once(':').expect("field declaration");
            assert!(
                !attrs.contains("rename") && !attrs.contains("flatten"),
                "{name}.{n}: renamed/flattened field, teach tests/openapi.rs"
            );
            fields.push(Field {
                name: n.trim().to_string(),
                ty: ty.trim().trim_end_matches(',').to_string(),
                attrs: std::mem::take(&mut attrs),
            });
        }
    }
    assert!(!fields.is_empty(), "no fields in {name}");
    (struct_attrs, fields)
}

/// The variants of `pub enum name { ... }` in `src`, lower-cased (all the enums here
/// are `rename_all = "lowercase"`).
fn enum_variants(src: &str, name: &str) -> BTreeSet<String> {
    let pat = format!("pub enum {name} {{");
    let at = src
        .find(&pat)
        .unwrap_or_else(|| panic!("pub enum {name} not found"));
    let above = &src[..at];
    let attrs_start = above.rfind("\n\n").unwrap_or(0);
    assert!(
        above[attrs_start..].contains("rename_all = \"lowercase\""),
        "{name} is not rename_all = lowercase"
    );
    let body_start = at + pat.len();
    let body_end = body_start + src[body_start..].find("\n}").unwrap();
    let mut out = BTreeSet::new();
    let mut depth = 0;
    for line in src[body_start..body_end].lines() {
        let l = line.trim();
        if depth == 0 && !l.starts_with("//") && !l.starts_with("#[") && !l.is_empty() {
            let ident: String = l
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !ident.is_empty() {
                out.insert(ident.to_lowercase());
            }
        }
        depth += l.matches('{').count() as i32 - l.matches('}').count() as i32;
    }
    out
}

fn schema<'a>(spec: &'a Value, name: &str) -> &'a Value {
    let s = &spec["components"]["schemas"][name];
    assert!(s.is_object(), "components.schemas.{name} missing");
    s
}

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default()
}

fn strings(v: &Value) -> BTreeSet<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

#[derive(Clone, Copy, PartialEq)]
enum Role {
    /// A body the daemon deserializes: required = no default and not an Option.
    Request,
    /// A body the daemon serializes: required = not skipped when empty.
    Response,
}

fn check_struct(spec: &Value, src: &str, rust: &str, schema_name: &str, role: Role) {
    let (attrs, fields) = struct_fields(src, rust);
    let s = schema(spec, schema_name);
    let names: BTreeSet<String> = fields.iter().map(|f| f.name.clone()).collect();
    assert_eq!(
        keys(&s["properties"]),
        names,
        "{schema_name}.properties against the fields of {rust}"
    );
    let required: BTreeSet<String> = fields
        .iter()
        .filter(|f| match role {
            Role::Request => !f.attrs.contains("default") && !f.ty.starts_with("Option<"),
            Role::Response => !f.attrs.contains("skip_serializing_if"),
        })
        .map(|f| f.name.clone())
        .collect();
    assert_eq!(
        strings(&s["required"]),
        required,
        "{schema_name}.required against {rust}"
    );
    if role == Role::Request {
        assert_eq!(
            s["additionalProperties"] == json!(false),
            attrs.contains("deny_unknown_fields"),
            "{schema_name}.additionalProperties against {rust}'s deny_unknown_fields"
        );
    }
}

fn check_enum(spec: &Value, src: &str, rust: &str, schema_name: &str) {
    assert_eq!(
        strings(&schema(spec, schema_name)["enum"]),
        enum_variants(src, rust),
        "{schema_name}.enum against the variants of {rust}"
    );
}

// ---------------------------------------------------------------------------------
// The document against the code
// ---------------------------------------------------------------------------------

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
        "routes of api.rs not in deploy/openapi.json: {missing:?}; documented routes api.rs does not have: {extra:?}"
    );
}

#[test]
fn operations_match_their_handlers() {
    let spec = spec();
    assert!(
        spec["openapi"]
            .as_str()
            .is_some_and(|v| v.starts_with("3.1.")),
        "openapi must be 3.1.x"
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
            let reads_body = params.contains(": Bytes") || params.contains("Json<");
            let body = &op["requestBody"];
            assert_eq!(
                body.is_object(),
                reads_body,
                "{at}: requestBody against {handler}({params})"
            );
            let responses = op["responses"].as_object().expect("responses");
            let codes: BTreeSet<&str> = responses.keys().map(String::as_str).collect();
            if reads_body {
                assert_eq!(body["required"], true, "{at}: the body is required");
                assert!(body["content"]["application/json"]["schema"].is_object());
                for c in ["400", "413", "422"] {
                    assert!(
                        codes.contains(c),
                        "{at}: a body-reading route can answer {c}"
                    );
                }
            }
            // Mutating methods: the bearer scheme and 401.
            let mutating = !matches!(method.as_str(), "get" | "head" | "options");
            if mutating {
                assert_eq!(
                    op["security"],
                    json!([{"bearerAuth": []}]),
                    "{at}: security"
                );
                assert!(codes.contains("401"), "{at}: can answer 401");
            } else {
                assert!(op.get("security").is_none(), "{at}: reads need no token");
                assert!(!codes.contains("401"), "{at}: reads never answer 401");
            }
            if !template.is_empty() {
                assert!(codes.contains("404"), "{at}: unknown resource answers 404");
            }
            for (code, r) in responses {
                assert!(
                    code.len() == 3 && code.parse::<u16>().is_ok(),
                    "{at}: response key {code}"
                );
                assert!(r["description"].is_string(), "{at} {code}: description");
                if code.starts_with('4') || code.starts_with('5') {
                    assert_eq!(
                        r["content"]["application/json"]["schema"],
                        json!({"$ref": "#/components/schemas/Error"}),
                        "{at} {code}: errors are the Error object"
                    );
                } else {
                    assert!(code.starts_with('2'), "{at}: unexpected {code}");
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
        "200", "201", "202", "400", "401", "404", "409", "413", "422", "500",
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
        SESSIONS_RS,
        "CreateSession",
        "CreateSession",
        Role::Request,
    );
    check_struct(
        &spec,
        SESSIONS_RS,
        "SourceSpec",
        "SourceSpec",
        Role::Request,
    );
    check_struct(
        &spec,
        SESSIONS_RS,
        "SourceSpec",
        "SourceView",
        Role::Response,
    );
    check_struct(
        &spec,
        SESSIONS_RS,
        "PostCommand",
        "PostCommand",
        Role::Request,
    );
    check_struct(
        &spec,
        SESSIONS_RS,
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
    check_enum(&spec, SESSIONS_RS, "Kind", "SessionKind");
    check_enum(&spec, LIVE_RS, "SessionState", "SessionState");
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
            .unwrap_or_else(|| panic!("no SSE name for LiveEvent::{v} in api.rs"));
        let name = arm.split('"').nth(1).unwrap();
        assert_eq!(name, v, "the SSE name of LiveEvent::{v} is its serde tag");
        names.insert(name.to_string());
    }
    let events = spec["paths"]["/api/v1/sessions/{id}/events"]["get"]["x-sse-events"].clone();
    assert_eq!(keys(&events), names, "x-sse-events against api.rs");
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
    let (_, view) = struct_fields(SESSIONS_RS, "SessionView");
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

// ---------------------------------------------------------------------------------
// Schema validation
// ---------------------------------------------------------------------------------

/// A validator of `#/components/schemas/name` (refs resolve inside the document).
fn validator(spec: &Value, pointer: &str) -> jsonschema::Validator {
    let root = json!({
        "$ref": pointer,
        "components": { "schemas": spec["components"]["schemas"].clone() },
    });
    jsonschema::draft202012::new(&root).unwrap_or_else(|e| panic!("{pointer}: {e}"))
}

fn assert_valid(spec: &Value, schema: &Value, instance: &Value, what: &str) {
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
    bad("PostCommand", json!({"axis": "z", "target_deg": 1}));
    bad("Error", json!({"error": {"status": 404}}));
}

// ---------------------------------------------------------------------------------
// A live daemon against the document
// ---------------------------------------------------------------------------------

const TOKEN: &str = "openapi-test-token";

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!("{e}: {}", String::from_utf8_lossy(&self.body));
        })
    }
}

fn dechunk(mut raw: &[u8]) -> Vec<u8> {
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
fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    token: Option<&str>,
    body: Option<&[u8]>,
) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    if let Some(t) = token {
        req.push_str(&format!("Authorization: Bearer {t}\r\n"));
    }
    if let Some(b) = body {
        req.push_str(&format!(
            "Content-Type: application/json\r\nContent-Length: {}\r\n",
            b.len()
        ));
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
fn conforms(spec: &Value, template: &str, method: &str, r: &Reply) -> Value {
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

/// The events of an SSE body: (name, data).
fn sse_events(body: &str) -> Vec<(String, Value)> {
    let mut out = Vec::new();
    for block in body.split("\n\n") {
        let mut name = None;
        let mut data = String::new();
        for line in block.lines() {
            if let Some(n) = line.strip_prefix("event:") {
                name = Some(n.trim().to_string());
            } else if let Some(d) = line.strip_prefix("data:") {
                data.push_str(d.strip_prefix(' ').unwrap_or(d));
            }
        }
        if let Some(n) = name {
            out.push((n, serde_json::from_str(&data).unwrap()));
        }
    }
    out
}

fn config(dir: &Path) -> Config {
    let mut c = Config::default();
    c.daemon.recordings_dir = dir.join("recordings");
    c.daemon.data_dir = dir.join("var");
    c.daemon.auth_token = Some(TOKEN.into());
    c.daemon.max_body_bytes = 4096;
    c.daemon.max_sessions = 1;
    c
}

fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_live_daemon_answers_as_documented() {
    let spec = spec();
    let dir = tempfile::tempdir().unwrap();
    let rt = tokio::runtime::Runtime::new().unwrap();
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
    let text = conforms(&spec, events, "get", &r);
    let sse = sse_events(text.as_str().unwrap());
    let schemas = &spec["paths"][events]["get"]["x-sse-events"];
    for (name, data) in &sse {
        assert!(schemas[name].is_object(), "undocumented event {name}");
        assert_valid(&spec, &schemas[name], data, &format!("event {name}"));
    }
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
    let report = "/api/v1/recordings/{name}/report";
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
