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
//! - Routes: the router of `src/daemon/api/` against deploy/README.md's API summary
//!   (and the statuses each row lists against deploy/openapi.json); README.md names no
//!   route the router lacks.
//! - Configuration: every `[section] key` of `Config` against deploy/README.md's
//!   configuration tables and deploy/stagecal.toml (which holds every key with its
//!   default).
//! - Pointers: every "README: X" of a `--help` text or deploy/stagecal.toml names a
//!   README heading; every mention of the recording-format contract points at
//!   `schemas/README.md`, the copy in the repository.

#[path = "docs/parse.rs"]
mod parse;

use crate::openapi::code;
use parse::{capture_flags, cli, fragments, shown};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];
const README: &str = include_str!("../../README.md");
const DEPLOY: &str = include_str!("../../deploy/README.md");
const ARCHITECTURE: &str = include_str!("../../ARCHITECTURE.md");
const SPEC: &str = include_str!("../../deploy/openapi.json");
const EXAMPLE_TOML: &str = include_str!("../../deploy/stagecal.toml");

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
            "`{} {}` (src/daemon/api/) is not in deploy/README.md's API summary",
            r.0, r.1
        ));
    }
    for (r, codes) in &summary {
        if !router.contains(r) {
            errors.push(format!(
                "deploy/README.md's API summary has `{} {}`, which src/daemon/api/ does not route",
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
            "deploy/openapi.json has `{} {}`, which src/daemon/api/ does not route",
            r.0, r.1
        ));
    }
    for (file, md) in [("README.md", README), ("deploy/README.md", DEPLOY)] {
        for (line, m, p) in routes_named(md) {
            if !router.contains(&(m.clone(), p.clone())) {
                errors.push(format!(
                    "{file}:{line}: `{m} {p}`: no such route in src/daemon/api/"
                ));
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
    let contract = include_str!("../../schemas/README.md");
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

/// The README's daemon example (issue 28, item 20), run as a user runs it: its `curl`
/// lines in order against a real `stagecal serve` in a scratch directory, `ID` and
/// `NAME.mcap` replaced by what the first answer names, the port by the daemon's. Every
/// answer is a success (the stop included: the session is still running when it
/// comes), and the first is the 201 the example shows.
#[test]
fn the_readmes_daemon_example_runs_as_shown() {
    let start = README
        .find("A session with `curl`:")
        .expect("the README's daemon example");
    let block = &README[start..];
    let block = &block[block.find("```sh\n").unwrap() + 6..];
    let block = &block[..block.find("```").unwrap()];
    // Lines joined at their `\`, comments dropped (none of the commands holds a `#`).
    let mut lines = Vec::new();
    let mut cur = String::new();
    for l in block.lines() {
        let l = l.split(" #").next().unwrap().trim_end();
        if let Some(head) = l.strip_suffix('\\') {
            cur.push_str(head);
            continue;
        }
        cur.push_str(l);
        if cur.trim_start().starts_with("curl ") {
            lines.push(cur.trim().to_string());
        }
        cur.clear();
    }
    assert!(lines.len() >= 6, "{lines:?}");
    assert!(lines[0].contains("-XPOST") && lines[0].contains("/api/v1/sessions"));

    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut daemon = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["serve", "--bind", &format!("127.0.0.1:{port}")])
        .args(["--foxglove", "127.0.0.1:0"])
        .current_dir(dir.path())
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(dir.path().join("stderr")).unwrap())
        .spawn()
        .unwrap();
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            std::time::Instant::now() < deadline,
            "the daemon did not listen"
        );
        assert!(daemon.try_wait().unwrap().is_none(), "the daemon exited");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let pid = daemon.id();
    let daemon = Kill(daemon);
    let mut id = String::new();
    let mut recording = String::new();
    for (i, line) in lines.iter().enumerate() {
        let line = line
            .replace("localhost:8750", &format!("localhost:{port}"))
            .replace("/ID/", &format!("/{id}/"))
            .replace("/ID ", &format!("/{id} "))
            .replace("NAME.mcap", &recording);
        let line = if line.ends_with("/ID") {
            format!("{}{id}", &line[..line.len() - 2])
        } else {
            line
        };
        let o = std::process::Command::new("sh")
            .arg("-c")
            .arg(format!("{line} -w '\\n%{{http_code}}'"))
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout).into_owned();
        let (body, status) = out.rsplit_once('\n').unwrap_or(("", &out));
        let status: u16 = status.trim().parse().unwrap_or(0);
        // `--max-time` ends the event stream of a running session: curl's 28.
        let timed_out = line.contains("--max-time") && o.status.code() == Some(28);
        assert!(
            (200..300).contains(&status) && (o.status.success() || timed_out),
            "README example line {i}: {line}\n  exit {:?}, HTTP {status}: {body}",
            o.status.code()
        );
        if i == 0 {
            assert_eq!(status, 201, "{body}");
            let v: Value = serde_json::from_str(body).unwrap();
            assert_eq!(v["state"], "running", "{v}");
            id = v["id"].as_str().unwrap().to_string();
            recording = v["recording"].as_str().unwrap().to_string();
        }
        if line.ends_with("/stop") {
            let v: Value = serde_json::from_str(body).unwrap();
            assert_eq!(v["state"], "stopped", "{v}");
        }
        if line.contains("/events") {
            assert!(body.contains("event: session"), "{body}");
        }
    }
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    drop(daemon);
}

/// Every Markdown file the repository's texts name (the stage description, the
/// configuration examples, the sources' docs, the READMEs) is in the repository: a
/// pointer to a document nobody has (issue 28, item 21: `flexure-model.md`) tells the
/// reader nothing. A name counts when it is a path from the root or from the naming
/// file's directory, or a bare file name some file of the repository has.
#[test]
fn every_markdown_file_the_texts_name_is_in_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') || name == "target" {
                continue;
            }
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(root, &mut files);
    // By name, in any case (`architecture.md` is ARCHITECTURE.md).
    let names: BTreeSet<String> = files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().to_lowercase()))
        .collect();
    // Files the program writes, not documents of the repository.
    const WRITTEN: [&str; 1] = ["report.md"];
    let mut missing = Vec::new();
    for f in &files {
        let ext = f.extension().and_then(|e| e.to_str()).unwrap_or("");
        // This file names the contract's former name on purpose (the test above).
        if !matches!(ext, "rs" | "md" | "toml" | "sh" | "py" | "json")
            || f.ends_with("tests/contracts/docs.rs")
        {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        let is_name = |c: char| c.is_ascii_alphanumeric() || "_./-".contains(c);
        for (i, _) in text.match_indices(".md") {
            let after = text[i + 3..].chars().next();
            if after.is_some_and(|c| c.is_ascii_alphanumeric()) {
                continue;
            }
            let start = text[..i]
                .char_indices()
                .rev()
                .find(|(_, c)| !is_name(*c))
                .map_or(0, |(j, c)| j + c.len_utf8());
            let named = &text[start..i + 3];
            let bare = named.rsplit('/').next().unwrap_or(named);
            if bare == ".md"
                || named.contains("://")
                || named.starts_with('.') && !named.starts_with("./")
            {
                continue;
            }
            let here = f.parent().unwrap().join(named);
            let known = !named.contains('/') && names.contains(&bare.to_lowercase());
            if WRITTEN.contains(&bare) || root.join(named).exists() || here.exists() || known {
                continue;
            }
            missing.push(format!(
                "{}: names {named}",
                f.strip_prefix(root).unwrap().display()
            ));
        }
    }
    missing.sort();
    missing.dedup();
    assert!(
        missing.is_empty(),
        "named but not in the repository:\n{}",
        missing.join("\n")
    );
}

/// `deploy/prometheus/alerts.yml` alerts on metrics the daemon exports, and the Grafana
/// dashboard (`deploy/grafana/stagecal-fleet.json`) charts them: each `stagecal_*`
/// name in their expressions is a metric `/metrics` declares (`# TYPE`), with
/// every optional block on (the central store's and the archive's figures).
#[test]
fn every_metric_the_alert_rules_use_is_one_the_daemon_exports() {
    use stagecal::daemon::app::{ArchiveFigures, CentralFigures};
    use stagecal::daemon::metrics::{LiveFigures, Metrics};
    let central = CentralFigures {
        status: Default::default(),
        backlog: Some(Default::default()),
        oldest_age_s: 0.0,
    };
    let archive = ArchiveFigures {
        status: Default::default(),
        backlog: Some(Default::default()),
        oldest_age_s: 0.0,
    };
    let text = Metrics::default().render(
        &LiveFigures::default(),
        None,
        Some(&central),
        Some(&archive),
    );
    let declared: BTreeSet<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("# TYPE "))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    let rules = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/prometheus/alerts.yml"),
    )
    .unwrap();
    // And the Grafana dashboard's Prometheus queries.
    let dashboard: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/grafana/stagecal-fleet.json"),
        )
        .unwrap(),
    )
    .unwrap();
    fn exprs(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    match (k.as_str(), x) {
                        ("expr", serde_json::Value::String(e)) => out.push(format!("expr: {e}")),
                        _ => exprs(x, out),
                    }
                }
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| exprs(x, out)),
            _ => {}
        }
    }
    let mut panel_exprs = Vec::new();
    exprs(&dashboard, &mut panel_exprs);
    assert!(panel_exprs.len() >= 5, "{panel_exprs:?}");
    let rules = format!("{rules}\n{}", panel_exprs.join("\n"));
    let mut used = BTreeSet::new();
    for expr in rules.lines().filter_map(|l| l.trim().strip_prefix("expr:")) {
        let mut rest = expr;
        while let Some(i) = rest.find("stagecal_") {
            let name: String = rest[i..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            rest = &rest[i + name.len()..];
            used.insert(name);
        }
    }
    assert!(used.len() >= 4, "{used:?}");
    let unknown: Vec<_> = used
        .iter()
        .filter(|n| !declared.contains(n.as_str()))
        .collect();
    assert!(
        unknown.is_empty(),
        "alert rules or dashboard panels use metrics the daemon does not export: {unknown:?}\n{text}"
    );
}

/// `deploy/k8s/`: the station's configuration in its ConfigMap is one the daemon takes,
/// and the re-analysis Job's command line is one the binary parses (the pod's index
/// from JOB_COMPLETION_INDEX, the shard count its `completions`).
#[test]
fn the_kubernetes_manifests_hold_a_config_and_a_command_line_the_binary_takes() {
    use clap::Parser;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/k8s");
    let station = std::fs::read_to_string(dir.join("station.yaml")).unwrap();
    let toml: String = station
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("stagecal.toml: |"))
        .skip(1)
        .take_while(|l| l.starts_with("    ") || l.trim().is_empty())
        .map(|l| format!("{}\n", l.strip_prefix("    ").unwrap_or("")))
        .collect();
    let c = stagecal::config::Config::from_toml("deploy/k8s/station.yaml", &toml).unwrap();
    assert_eq!(c.station.id.as_deref(), Some("bench-3"));
    assert!(matches!(
        c.store.target().unwrap(),
        stagecal::store::StoreTarget::Postgres(_)
    ));

    let job = std::fs::read_to_string(dir.join("reanalyze-job.yaml")).unwrap();
    let line = job
        .lines()
        .find_map(|l| l.trim().strip_prefix("command: "))
        .expect("the Job's command");
    let args: Vec<String> = serde_json::from_str::<Vec<String>>(line)
        .unwrap()
        .into_iter()
        .map(|a| a.replace("$(STAGECAL_STORE)", "postgres://stagecal@db/stagecal"))
        .collect();
    let cli = stagecal::cli::Cli::try_parse_from(&args).unwrap_or_else(|e| panic!("{args:?}: {e}"));
    assert!(matches!(cli.command, stagecal::cli::Command::Reanalyze(_)));
    let shards = args.last().unwrap();
    let completions = job
        .lines()
        .find_map(|l| l.trim().strip_prefix("completions: "))
        .unwrap();
    assert_eq!(shards, completions, "--shard N is the Job's completions");
    let parallelism = job
        .lines()
        .find_map(|l| l.trim().strip_prefix("parallelism: "))
        .unwrap();
    assert_eq!(parallelism, completions);
}
