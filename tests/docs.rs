//! The docs against the program, both ways: what README.md and deploy/README.md name
//! exists, and what exists is documented. Each failure names the missing item and
//! where it was looked for.
//!
//! - Commands and flags: the `--help` of every subcommand (the built binary, nested
//!   ones like `model hinge` and `bench soak` included) against every command line the
//!   docs show (`stagecal SUB ...` or `cargo run -- SUB ...` in code, and inline code
//!   that starts with a subcommand, like `report --date`): every command and flag they
//!   name exists, and every subcommand and flag is in README.md (a command's flags on
//!   the lines that show that command; `[capture flags]` stands for a `--` flag per
//!   row of the README's capture table).
//! - Routes: the router of `src/daemon/api.rs` against deploy/README.md's API summary
//!   (and the statuses each row lists against deploy/openapi.json); README.md names no
//!   route the router lacks.
//! - Configuration: every `[section] key` of `Config` against deploy/README.md's
//!   configuration tables and deploy/stagecal.toml (which holds every key with its
//!   default).
//! - Pointers: every "README: X" of a `--help` text or deploy/stagecal.toml names a
//!   README heading; every mention of the recording-format contract points at
//!   `schemas/README.md`, the copy in the repository.

#[allow(dead_code)]
#[path = "openapi/code.rs"]
mod code;
#[path = "docs/parse.rs"]
mod parse;

use parse::{capture_flags, cli, fragments, shown};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

/// Read by `code` (the router's routes).
const API_RS: &str = include_str!("../src/daemon/api.rs");
const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];
const README: &str = include_str!("../README.md");
const DEPLOY: &str = include_str!("../deploy/README.md");
const ARCHITECTURE: &str = include_str!("../ARCHITECTURE.md");
const SPEC: &str = include_str!("../deploy/openapi.json");
const EXAMPLE_TOML: &str = include_str!("../deploy/stagecal.toml");

/// Flags of other programs that the docs name in inline code on their own (the docs'
/// command lines of other tools, `cargo test --release`, `podman run -p`, are told
/// apart by their first word and need no entry here).
const FOREIGN_FLAGS: [&str; 3] = [
    // schemathesis' options, in README "API fuzzing".
    "--checks",
    "--workers",
    "--generation-database",
];

/// Flags `--help` lists that the docs need not name: clap's own.
const CLAP_FLAGS: [&str; 2] = ["--help", "--version"];

/// Flags the README documents that the binary does not have yet, each with why.
/// An entry that is no longer missing fails the test (remove it then).
const KNOWN_MISSING: [(&str, &str, &str); 0] = [
    // Empty: `--transient-s` (issue 14, Text output) now exists on `replay` and
    // `acquire`, as every `[capture]` key's flag (src/cli/capture.rs tests that).
];

#[test]
fn every_command_and_flag_the_docs_show_exists_and_every_one_is_documented() {
    let cli = cli();
    let mut errors = Vec::new();
    let known_missing: BTreeSet<(String, String)> = KNOWN_MISSING
        .iter()
        .map(|(c, f, _)| (c.to_string(), f.to_string()))
        .collect();
    let mut still_missing = BTreeSet::new();
    let capture = capture_flags();
    let mut readme_flags: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut all_named = BTreeSet::new();
    for (file, md) in [("README.md", README), ("deploy/README.md", DEPLOY)] {
        let (lines, lone) = shown(file, md, &cli, &mut errors);
        for s in &lines {
            let has = &cli.commands[&s.path];
            let mut named = s.flags.clone();
            if s.text.contains("[capture flags]") {
                named.extend(capture.iter().cloned());
            }
            for f in &named {
                all_named.insert(f.clone());
                let exists = has.contains(f) || cli.global.contains(f);
                if !exists && known_missing.contains(&(s.path.clone(), f.clone())) {
                    still_missing.insert((s.path.clone(), f.clone()));
                } else if !exists {
                    errors.push(format!(
                        "{file}:{}: `stagecal {} {f}`: `stagecal {} --help` has no {f}",
                        s.line, s.path, s.path
                    ));
                }
            }
            if file == "README.md" {
                readme_flags
                    .entry(s.path.clone())
                    .or_default()
                    .extend(named);
            }
        }
        let every: BTreeSet<&String> = cli.commands.values().flatten().collect();
        for (line, f) in lone {
            all_named.insert(f.clone());
            if !every.contains(&f)
                && !cli.global.contains(&f)
                && !FOREIGN_FLAGS.contains(&f.as_str())
            {
                errors.push(format!(
                    "{file}:{line}: `{f}`: no stagecal command has this flag (nor is it in FOREIGN_FLAGS)"
                ));
            }
        }
    }
    // What --help has, in README.md.
    for (path, flags) in &cli.commands {
        let Some(documented) = readme_flags.get(path) else {
            errors.push(format!(
                "`stagecal {path}` is in `--help` but README.md shows no `stagecal {path}` command line"
            ));
            continue;
        };
        for f in flags.difference(documented) {
            errors.push(format!(
                "`stagecal {path} {f}` is in `stagecal {path} --help` but not on README.md's `stagecal {path}` lines"
            ));
        }
    }
    for f in &cli.global {
        if !CLAP_FLAGS.contains(&f.as_str()) && !all_named.contains(f) {
            errors.push(format!("the global flag {f} is not in README.md"));
        }
    }
    for (c, f, why) in KNOWN_MISSING {
        if !still_missing.contains(&(c.to_string(), f.to_string())) {
            errors.push(format!(
                "KNOWN_MISSING ({c} {f}, {why}): `stagecal {c} --help` has it now, or the docs no longer name it: remove the entry"
            ));
        }
    }
    assert!(
        errors.is_empty(),
        "the docs and --help disagree:\n  {}",
        errors.join("\n  ")
    );
}

#[test]
fn every_readme_pointer_of_the_help_and_the_example_config_names_a_heading() {
    let headings: Vec<String> = README
        .lines()
        .filter(|l| l.starts_with('#'))
        .map(|l| {
            l.trim_start_matches('#')
                .replace('`', "")
                .trim()
                .to_lowercase()
        })
        .collect();
    let cli = cli();
    let mut texts = cli.texts;
    texts.push(("deploy/stagecal.toml".into(), EXAMPLE_TOML.into()));
    let mut errors = Vec::new();
    let mut seen = 0;
    for (what, text) in &texts {
        let flat = text.split_whitespace().collect::<Vec<_>>().join(" ");
        for (i, _) in flat.match_indices("README: ") {
            let rest = &flat[i + "README: ".len()..];
            let name = rest
                .split([')', ';', '.', ','])
                .next()
                .unwrap_or_default()
                .trim()
                .to_lowercase();
            seen += 1;
            if !headings.iter().any(|h| h.starts_with(&name)) {
                errors.push(format!(
                    "{what}: \"README: {name}\" names no heading of README.md"
                ));
            }
        }
    }
    assert!(seen >= 3, "README pointers found: {seen}");
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

// ---------------------------------------------------------------------------------
// Routes
// ---------------------------------------------------------------------------------

/// `(METHOD, /path)` named in inline code of `md`, with the line.
fn routes_named(md: &str) -> Vec<(usize, String, String)> {
    fragments(md)
        .into_iter()
        .filter(|f| !f.fenced)
        .filter_map(|f| {
            let (m, p) = f.text.split_once(' ')?;
            let known = METHODS.iter().any(|x| x.eq_ignore_ascii_case(m)) && m == m.to_uppercase();
            (known && p.starts_with('/') && !p.contains(' '))
                .then(|| (f.line, m.to_string(), p.to_string()))
        })
        .collect()
}

#[test]
fn every_route_is_in_the_deploy_readme_and_the_description_and_the_docs_name_no_other() {
    let router: BTreeSet<(String, String)> = code::router_routes()
        .into_iter()
        .flat_map(|(p, ms)| {
            ms.into_iter()
                .map(move |(m, _)| (m.to_uppercase(), p.clone()))
        })
        .collect();
    let spec: Value = serde_json::from_str(SPEC).unwrap();
    let described: BTreeMap<(String, String), BTreeSet<String>> = spec["paths"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(p, item)| {
            METHODS.iter().filter_map(move |m| {
                let op = item.get(*m)?;
                let codes = op["responses"].as_object()?.keys().cloned().collect();
                Some(((m.to_uppercase(), p.clone()), codes))
            })
        })
        .collect();
    let mut errors = Vec::new();
    // deploy/README.md's API summary: one row per route, its statuses.
    let mut summary: BTreeMap<(String, String), BTreeSet<String>> = BTreeMap::new();
    for row in DEPLOY
        .lines()
        .skip_while(|l| !l.starts_with("## 5. API summary"))
        .filter(|l| l.starts_with("| `"))
    {
        let cells: Vec<&str> = row.split(" | ").collect();
        let route = cells[0].trim_start_matches("| ").trim_matches('`');
        let Some((m, p)) = route.split_once(' ') else {
            continue;
        };
        let codes = |c: &str| -> Vec<String> {
            c.split(|ch: char| !ch.is_ascii_digit())
                .filter(|n| n.len() == 3)
                .map(str::to_string)
                .collect()
        };
        let mut set: BTreeSet<String> = codes(cells[1]).into_iter().take(1).collect();
        set.extend(codes(cells.get(2).copied().unwrap_or_default()));
        // Every route: a request that timed out; but a producer's stream, which no
        // request timeout cuts.
        if p != "/api/v1/sessions/{id}/stream" {
            set.insert("503".into());
        }
        // Every route: a Host the daemon does not serve; every POST: a foreign Origin and
        // a body of another media type (the guard's answers, said once above the table).
        set.insert("421".into());
        if m == "POST" {
            set.extend(["403".to_string(), "415".to_string()]);
        }
        summary.insert((m.to_string(), p.to_string()), set);
    }
    for r in router.iter().filter(|r| !summary.contains_key(*r)) {
        errors.push(format!(
            "`{} {}` (api.rs) is not in deploy/README.md's API summary",
            r.0, r.1
        ));
    }
    for (r, codes) in &summary {
        if !router.contains(r) {
            errors.push(format!(
                "deploy/README.md's API summary has `{} {}`, which api.rs does not route",
                r.0, r.1
            ));
        }
        match described.get(r) {
            None => errors.push(format!("`{} {}` is not in deploy/openapi.json", r.0, r.1)),
            Some(doc) if doc != codes => errors.push(format!(
                "`{} {}`: deploy/README.md lists the statuses {codes:?} (with 503, 421, and for a POST 403 and 415), deploy/openapi.json {doc:?}",
                r.0, r.1
            )),
            Some(_) => {}
        }
    }
    for r in described.keys().filter(|r| !router.contains(*r)) {
        errors.push(format!(
            "deploy/openapi.json has `{} {}`, which api.rs does not route",
            r.0, r.1
        ));
    }
    for (file, md) in [("README.md", README), ("deploy/README.md", DEPLOY)] {
        for (line, m, p) in routes_named(md) {
            if !router.contains(&(m.clone(), p.clone())) {
                errors.push(format!("{file}:{line}: `{m} {p}`: no such route in api.rs"));
            }
        }
    }
    assert!(errors.is_empty(), "routes:\n  {}", errors.join("\n  "));
}

// ---------------------------------------------------------------------------------
// Configuration
// ---------------------------------------------------------------------------------

/// Every `[section] key` of the configuration (`auth_token` included: serialized as
/// null, not skipped).
fn config_keys() -> BTreeSet<(String, String)> {
    let v = serde_json::to_value(stagecal::config::Config::default()).unwrap();
    v.as_object()
        .unwrap()
        .iter()
        .flat_map(|(section, t)| {
            t.as_object()
                .unwrap_or_else(|| panic!("[{section}] is a table"))
                .keys()
                .map(move |k| (section.clone(), k.clone()))
        })
        .collect()
}

#[test]
fn every_config_key_is_in_the_deploy_readme_tables_and_the_example_config() {
    let keys = config_keys();
    assert!(keys.contains(&("daemon".into(), "auth_token".into())));
    // deploy/README.md: tables headed "| `[section]` key |".
    let mut tabled = BTreeSet::new();
    let mut section: Option<String> = None;
    for l in DEPLOY.lines() {
        if let Some(rest) = l.strip_prefix("| `[") {
            section = rest.split_once("]` key").map(|(s, _)| s.to_string());
            continue;
        }
        match (&section, l.strip_prefix("| `")) {
            (Some(s), Some(rest)) => {
                let key = rest.split('`').next().unwrap_or_default();
                tabled.insert((s.clone(), key.to_string()));
            }
            (Some(_), None) if !l.starts_with('|') => section = None,
            _ => {}
        }
    }
    // deploy/stagecal.toml: every key, set or commented out (`# auth_token = ...`).
    let mut example = BTreeSet::new();
    let mut sec = String::new();
    for l in EXAMPLE_TOML.lines() {
        let t = l.trim_start_matches(['#', ' ']);
        if l.starts_with('[') {
            sec = l.trim_matches(['[', ']']).to_string();
        } else if let Some((k, _)) = t.split_once(" = ") {
            if !sec.is_empty() && k.bytes().all(|b| b.is_ascii_lowercase() || b == b'_') {
                example.insert((sec.clone(), k.to_string()));
            }
        }
    }
    let mut errors = Vec::new();
    let show = |(s, k): &(String, String)| format!("[{s}] {k}");
    for k in keys.difference(&tabled) {
        errors.push(format!(
            "{} is not in deploy/README.md's configuration tables",
            show(k)
        ));
    }
    for k in tabled.difference(&keys) {
        errors.push(format!(
            "deploy/README.md's configuration tables have {}, which src/config.rs does not",
            show(k)
        ));
    }
    for k in keys.difference(&example) {
        errors.push(format!("{} is not in deploy/stagecal.toml", show(k)));
    }
    for k in example.difference(&keys) {
        errors.push(format!(
            "deploy/stagecal.toml has {}, which src/config.rs does not",
            show(k)
        ));
    }
    assert!(
        errors.is_empty(),
        "configuration keys:\n  {}",
        errors.join("\n  ")
    );
    // "every key, with its default": the file's values are the defaults.
    let parsed = stagecal::config::Config::from_toml("deploy/stagecal.toml", EXAMPLE_TOML).unwrap();
    assert_eq!(
        parsed,
        stagecal::config::Config::default(),
        "deploy/stagecal.toml says it holds the defaults"
    );
}

// ---------------------------------------------------------------------------------
// The recording-format contract
// ---------------------------------------------------------------------------------

#[test]
fn the_format_contract_is_the_repositorys_own_schemas_readme() {
    let contract = include_str!("../schemas/README.md");
    for section in ["## Changelog", "section 3", "program.planned", "coverage"] {
        assert!(
            contract.contains(section),
            "schemas/README.md lacks {section:?}"
        );
    }
    let mut errors = Vec::new();
    for (file, md) in [
        ("README.md", README),
        ("deploy/README.md", DEPLOY),
        ("ARCHITECTURE.md", ARCHITECTURE),
    ] {
        for bad in ["../shared", "shared/design", "recording-format.md"] {
            if md.contains(bad) {
                errors.push(format!(
                    "{file} refers to {bad:?}, which a clone does not have"
                ));
            }
        }
        for para in md.split("\n\n") {
            let flat = para
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
                .to_lowercase();
            let names_it = flat.contains("format contract")
                || flat.contains("recording-format contract")
                || flat.contains("recording format's contract");
            if names_it && !flat.contains("schemas/readme.md") {
                errors.push(format!(
                    "{file}: a paragraph names the format contract without pointing at schemas/README.md: {:.80}",
                    flat
                ));
            }
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}
