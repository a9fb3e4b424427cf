//! Reading the code the description is checked against: the router's routes and the
//! handlers' parameters out of `src/daemon/api/`, and the fields and variants of the
//! Rust types the schemas describe.

use super::{API_RS, METHODS};
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};

/// The text between the parenthesis at `open` and its match.
pub fn balanced(text: &str, open: usize) -> &str {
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
pub fn method_handlers(expr: &str) -> Vec<(String, String)> {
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
            "route expression {expr:?} uses {unsupported}: teach tests/contracts/openapi.rs to read it"
        );
    }
    assert!(!out.is_empty(), "no method in route expression {expr:?}");
    out
}

/// The router's routes: path -> [(method, handler)].
pub fn router_routes() -> BTreeMap<String, Vec<(String, String)>> {
    for unsupported in [".nest(", ".merge(", ".route_service(", ".nest_service("] {
        assert!(
            !API_RS.contains(unsupported),
            "src/daemon/api/ uses {unsupported}: teach tests/contracts/openapi.rs to read it"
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
        "only {} routes found in src/daemon/api/",
        routes.len()
    );
    routes
}

/// The parameter list of `async fn name(...)` in src/daemon/api/.
pub fn handler_params(name: &str) -> &'static str {
    let pat = format!("async fn {name}(");
    let at = API_RS
        .find(&pat)
        .unwrap_or_else(|| panic!("handler {name} not found in src/daemon/api/"));
    balanced(API_RS, at + pat.len() - 1)
}

/// `{x}` segments of a path template.
pub fn template_params(path: &str) -> BTreeSet<String> {
    path.split('/')
        .filter_map(|s| s.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
        .map(str::to_string)
        .collect()
}

// ---------------------------------------------------------------------------------
// Reading Rust types
// ---------------------------------------------------------------------------------

#[derive(Debug)]
pub struct Field {
    pub name: String,
    pub ty: String,
    pub attrs: String,
}

/// The fields of `struct name { ... }` in `src` (of any visibility), and the
/// struct's attributes.
pub fn struct_fields(src: &str, name: &str) -> (String, Vec<Field>) {
    let pat = format!("struct {name} {{");
    let at = src
        .find(&pat)
        .unwrap_or_else(|| panic!("struct {name} not found"));
    let at = src[..at].rfind('\n').map_or(0, |n| n + 1);
    let pat = &src[at..at + src[at..].find('{').unwrap() + 1];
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
        } else if let Some((n, ty)) = field_declaration(l) {
            assert!(
                !attrs.contains("rename") && !attrs.contains("flatten"),
                "{name}.{n}: renamed/flattened field, teach tests/contracts/openapi.rs"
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

/// `name: Type,` with any visibility in front, or `None` for a comment or a blank.
fn field_declaration(line: &str) -> Option<(&str, &str)> {
    if line.is_empty() || line.starts_with("//") {
        return None;
    }
    let decl = match line.strip_prefix("pub") {
        Some(rest) if rest.starts_with('(') => rest.split_once(") ")?.1,
        Some(rest) => rest.strip_prefix(' ')?,
        None => line,
    };
    Some(decl.split_once(':').expect("field declaration"))
}

/// A schema that admits `null`: `type` lists it, or a `oneOf`/`anyOf` branch is it.
pub fn admits_null(s: &Value) -> bool {
    s["type"] == "null"
        || strings(&s["type"]).contains("null")
        || ["oneOf", "anyOf"]
            .iter()
            .any(|k| s[k].as_array().is_some_and(|a| a.iter().any(admits_null)))
}

/// The variants of `pub enum name { ... }` in `src`, lower-cased (all the enums here
/// are `rename_all = "lowercase"`).
pub fn enum_variants(src: &str, name: &str) -> BTreeSet<String> {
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

pub fn schema<'a>(spec: &'a Value, name: &str) -> &'a Value {
    let s = &spec["components"]["schemas"][name];
    assert!(s.is_object(), "components.schemas.{name} missing");
    s
}

pub fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default()
}

pub fn strings(v: &Value) -> BTreeSet<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

#[derive(Clone, Copy, PartialEq)]
pub enum Role {
    /// A body the daemon deserializes: required = no default and not an Option.
    Request,
    /// A body the daemon serializes: required = not skipped when empty.
    Response,
}

pub fn check_struct(spec: &Value, src: &str, rust: &str, schema_name: &str, role: Role) {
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
        // serde reads `null` as `None` for an `Option` and refuses it for anything
        // else, `#[serde(default)]` or not: the schema says the same of each field.
        for f in &fields {
            assert_eq!(
                admits_null(&s["properties"][&f.name]),
                f.ty.starts_with("Option<"),
                "{schema_name}.{}: admits null exactly when {rust}.{} is an Option ({})",
                f.name,
                f.name,
                f.ty
            );
        }
        assert_eq!(
            s["additionalProperties"] == json!(false),
            attrs.contains("deny_unknown_fields"),
            "{schema_name}.additionalProperties against {rust}'s deny_unknown_fields"
        );
    }
}

pub fn check_enum(spec: &Value, src: &str, rust: &str, schema_name: &str) {
    assert_eq!(
        strings(&schema(spec, schema_name)["enum"]),
        enum_variants(src, rust),
        "{schema_name}.enum against the variants of {rust}"
    );
}
