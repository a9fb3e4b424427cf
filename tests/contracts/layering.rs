//! The house's floors: imports flow one way, from a room to the rooms below it.
//!
//! A *room* is a top-level module of the crate (`src/ROOM.rs` or `src/ROOM/`). This test
//! reads every `src/**/*.rs`, collects each file's references to other rooms (`crate::ROOM`
//! in `use` lines and in paths anywhere, function bodies included, `use crate::{a, b}`
//! groups, and `super::` chains that climb out of the room to the crate root), and
//! asserts that each room uses only rooms *below* it in [`ORDER`]. Comments and doc
//! comments are skipped (an intra-doc link is not an import). A failure names the file,
//! the line and the upward reference.
//!
//! The order, bottom first (also in ARCHITECTURE.md, "The floors"):
//!
//! | floor | rooms | uses |
//! |---|---|---|
//! | plain data | `proto`, `model` | the generated wire messages; `model` re-exports `SampleBlock` |
//! | utilities | `clock`, `outcome`, `render`, `datadir` | nothing of the crate |
//! | the recording format | `format` | model, datadir |
//! | sources | `source` | model; a stream is decoded by `format` |
//! | functional core | `analysis`, `stage`, `align` | model; `align` calls the ring-down fit of `analysis` |
//! | renderers, history | `report`, `store` | the core; `store` keeps `report::RunReport`s |
//! | the shell | `pipeline` | source, format, align, analysis, report |
//! | the nightly report | `nightly` | pipeline, store, report, ... |
//! | the fleet view | `fleet` | report (the runs' reports), nightly (its XmR limits, its page style) |
//! | the config file | `config` | composes the sections owned below: `align::CaptureConfig`, `nightly::NightlyConfig` |
//! | the daemon | `daemon` | everything below |
//! | the command line | `cli` | everything; nothing uses it |
//!
//! `cargo test --test contracts layering:: -- --nocapture` also prints the room graph.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The rooms, bottom first. A room may use only rooms earlier in this list.
const ORDER: &[&str] = &[
    "proto",
    "model",
    "clock",
    "sync",
    "outcome",
    "render",
    "datadir",
    "users",
    "format",
    "source",
    "analysis",
    "assets",
    "stage",
    "align",
    "report",
    "certificate",
    "store",
    "run",
    "archive",
    "pipeline",
    "nightly",
    "fleet",
    "config",
    "daemon",
    "cli",
];

/// One reference from a file of one room to another room.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Reference {
    from: String,
    to: String,
    file: PathBuf,
    line: usize,
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The file's module path below `src/`: `a/b.rs` -> [a, b], `a/mod.rs` -> [a].
fn module_path(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap_or_default();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" {
        parts.push(stem.to_string());
    }
    parts
}

/// `line` without its `//` comment (a `//` inside a string literal is rare in this
/// crate's paths; a false cut only hides text after it, never invents a reference).
fn code_of(line: &str) -> &str {
    match line.find("//") {
        Some(i) => &line[..i],
        None => line,
    }
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The rooms named right after each `crate::` in `code` (`crate::a`, `crate::{a, b::c}`).
fn crate_refs(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let before_ok = rest[..i]
            .chars()
            .next_back()
            .is_none_or(|c| !is_ident(c) && c != '$');
        rest = &rest[i + "crate::".len()..];
        if !before_ok {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            // A group: the first segment of each top-level item (one level of nesting is
            // enough for a `use` line; a nested group's items start after a `::`).
            let mut depth = 0usize;
            let mut item_start = true;
            let mut ident = String::new();
            for c in group.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        item_start = false;
                    }
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if item_start && is_ident(c) => ident.push(c),
                    c if item_start && !ident.is_empty() && !is_ident(c) => {
                        out.push(std::mem::take(&mut ident));
                        item_start = false;
                    }
                    _ => {}
                }
            }
            if !ident.is_empty() {
                out.push(ident);
            }
        } else {
            let name: String = rest.chars().take_while(|c| is_ident(*c)).collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// The rooms reached by `super::` chains that climb to the crate root from a file at
/// module depth `depth` (an inline `mod tests` adds a level this cannot see, so only a
/// name that is a room counts).
fn super_refs(code: &str, depth: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("super::") {
        let before_ok = rest[..i]
            .chars()
            .next_back()
            .is_none_or(|c| !is_ident(c) && c != ':');
        let mut tail = &rest[i..];
        let mut supers = 0;
        while let Some(t) = tail.strip_prefix("super::") {
            supers += 1;
            tail = t;
        }
        rest = tail;
        if before_ok && supers >= depth {
            let name: String = tail.chars().take_while(|c| is_ident(*c)).collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// The macros `#[macro_export]` puts at the crate root (`crate::outln!`), each with the
/// room that defines it: a use of one is a use of that room.
fn exported_macros(src: &Path, files: &[PathBuf]) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for file in files {
        let rel = file.strip_prefix(src).expect("under src");
        let room = module_path(rel)[0].clone();
        let text = std::fs::read_to_string(file).unwrap_or_default();
        let mut exported = false;
        for line in text.lines().map(str::trim) {
            if line == "#[macro_export]" {
                exported = true;
            } else if let Some(rest) = line.strip_prefix("macro_rules!").filter(|_| exported) {
                let name: String = rest.trim().chars().take_while(|c| is_ident(*c)).collect();
                out.insert(name, room.clone());
                exported = false;
            } else if !line.starts_with("#[") && !line.starts_with("//") {
                exported = false;
            }
        }
    }
    out
}

/// Every reference from one room to another in the crate under `src`.
fn references(src: &Path) -> Vec<Reference> {
    let mut files = Vec::new();
    rs_files(src, &mut files);
    let macros = exported_macros(src, &files);
    let mut refs = Vec::new();
    for file in files {
        let rel = file.strip_prefix(src).expect("under src").to_path_buf();
        // The crate root and the binary are above every room.
        if rel == Path::new("lib.rs") || rel == Path::new("main.rs") {
            continue;
        }
        let module = module_path(&rel);
        let room = module[0].clone();
        let text = std::fs::read_to_string(&file)
            .unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
        let mut in_block_comment = false;
        for (n, raw) in text.lines().enumerate() {
            let mut line = raw;
            if in_block_comment {
                match line.find("*/") {
                    Some(i) => {
                        in_block_comment = false;
                        line = &line[i + 2..];
                    }
                    None => continue,
                }
            }
            if let Some(i) = line.find("/*") {
                if !line[i..].contains("*/") {
                    in_block_comment = true;
                }
                line = &line[..i];
            }
            let code = code_of(line);
            let names = crate_refs(code).into_iter().chain(
                super_refs(code, module.len())
                    .into_iter()
                    .filter(|r| ORDER.contains(&r.as_str())),
            );
            for to in names {
                let to = macros.get(&to).cloned().unwrap_or(to);
                if to != room && to != "self" {
                    refs.push(Reference {
                        from: room.clone(),
                        to,
                        file: rel.clone(),
                        line: n + 1,
                    });
                }
            }
        }
    }
    refs
}

fn floor(room: &str) -> Option<usize> {
    ORDER.iter().position(|r| *r == room)
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn every_room_is_declared() {
    let src = src_dir();
    let mut rooms = BTreeSet::new();
    for e in std::fs::read_dir(&src).expect("src/") {
        let p = e.expect("entry").path();
        let name = p
            .file_stem()
            .expect("a name")
            .to_string_lossy()
            .into_owned();
        if p.is_dir()
            || (p.extension().is_some_and(|x| x == "rs") && name != "lib" && name != "main")
        {
            rooms.insert(name);
        }
    }
    let undeclared: Vec<_> = rooms.iter().filter(|r| floor(r).is_none()).collect();
    assert!(
        undeclared.is_empty(),
        "rooms with no floor in tests/contracts/layering.rs ORDER (and ARCHITECTURE.md): {undeclared:?}"
    );
    let missing: Vec<_> = ORDER.iter().filter(|r| !rooms.contains(**r)).collect();
    assert!(
        missing.is_empty(),
        "ORDER names rooms that are not in src/: {missing:?}"
    );
}

#[test]
fn imports_flow_down() {
    let refs = references(&src_dir());
    let mut graph: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for r in &refs {
        graph.entry(&r.from).or_default().insert(&r.to);
    }
    println!("room graph (a room -> the rooms it uses):");
    for (from, to) in &graph {
        println!(
            "  {from} -> {}",
            to.iter().copied().collect::<Vec<_>>().join(", ")
        );
    }
    let upward: Vec<String> = refs
        .iter()
        .filter(|r| match (floor(&r.from), floor(&r.to)) {
            (Some(f), Some(t)) => t >= f,
            // A name after `crate::` that is no room (a macro, a re-export at the root)
            // has no floor: it is reported too, so that it gets one.
            _ => true,
        })
        .map(|r| format!("{}:{}: {} uses {}", r.file.display(), r.line, r.from, r.to))
        .collect();
    assert!(
        upward.is_empty(),
        "imports that do not flow down (order, bottom first: {ORDER:?}):\n{}",
        upward.join("\n")
    );
}

#[test]
fn the_scanner_sees_groups_bodies_and_supers() {
    // The cases the scanner must not miss, each from a shape that is in the crate.
    assert_eq!(crate_refs("use crate::format::{self, info};"), ["format"]);
    assert_eq!(
        crate_refs("use crate::{align::CaptureConfig, report::{Report, text}, model};"),
        ["align", "report", "model"]
    );
    assert_eq!(
        crate_refs("    let now = crate::clock::now_ns();"),
        ["clock"]
    );
    assert_eq!(crate_refs("f(crate::a::x(), &crate::b::Y)"), ["a", "b"]);
    assert_eq!(crate_refs("$crate::x; notcrate::y"), Vec::<String>::new());
    assert_eq!(super_refs("use super::super::cli::now_ns;", 2), ["cli"]);
    assert_eq!(super_refs("use super::x;", 2), Vec::<String>::new());
    assert_eq!(code_of("let a = 1; // crate::cli"), "let a = 1; ");
    assert_eq!(module_path(Path::new("daemon/api.rs")), ["daemon", "api"]);
    assert_eq!(module_path(Path::new("align/mod.rs")), ["align"]);
}

/// The non-test lines of every file of `rooms` (a file's lines before its first
/// `#[cfg(test)]`; a `tests.rs` file is all test), comments left out, with their places.
fn code_lines(rooms: &[&str]) -> Vec<(PathBuf, usize, String)> {
    let src = src_dir();
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    let mut out = Vec::new();
    for file in files {
        let rel = file.strip_prefix(&src).expect("under src").to_path_buf();
        if !rooms.contains(&module_path(&rel)[0].as_str())
            || rel.file_name().is_some_and(|n| n == "tests.rs")
        {
            continue;
        }
        let text = std::fs::read_to_string(&file)
            .unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
        for (n, line) in text.lines().enumerate() {
            if line.starts_with("#[cfg(test)]") {
                break;
            }
            let code = code_of(line);
            if !code.trim().is_empty() {
                out.push((rel.clone(), n + 1, code.to_string()));
            }
        }
    }
    out
}

/// The functional core and the renderers compute from what they are given: a file is
/// read by the shell (`run::inputs`, `pipeline`, the commands) and handed over as text
/// or data.
#[test]
fn the_core_and_the_renderers_read_no_file() {
    const ROOMS: &[&str] = &["model", "render", "analysis", "stage", "align", "report"];
    const IO: &[&str] = &[
        "std::fs",
        "fs::read",
        "File::open",
        "File::create",
        "OpenOptions",
        "read_config",
        "read_dir",
    ];
    let found: Vec<String> = code_lines(ROOMS)
        .into_iter()
        .filter(|(_, _, code)| IO.iter().any(|io| code.contains(io)))
        .map(|(f, n, code)| format!("{}:{n}: {}", f.display(), code.trim()))
        .collect();
    assert!(
        found.is_empty(),
        "file I/O in the core or the renderers ({ROOMS:?}):\n{}",
        found.join("\n")
    );
}

/// Command-line parsing is the command line's: every other room takes plain values,
/// so a daemon route, a test or a bench calls it without building arguments.
#[test]
fn clap_is_the_command_lines_only() {
    let rooms: Vec<&str> = ORDER.iter().copied().filter(|r| *r != "cli").collect();
    let found: Vec<String> = code_lines(&rooms)
        .into_iter()
        .filter(|(_, _, code)| code.contains("clap::") || code.contains("use clap"))
        .map(|(f, n, code)| format!("{}:{n}: {}", f.display(), code.trim()))
        .collect();
    assert!(
        found.is_empty(),
        "clap outside src/cli:\n{}",
        found.join("\n")
    );
}

/// `anyhow` is for the command line: a room below it returns errors of its own type,
/// which a daemon route, a test or a bench can match on (and the command line still
/// takes with `?`). The rooms allowed it, each with why.
const ANYHOW_ROOMS: &[&str] = &[
    // The commands: each ends in `main`, which prints the chain and picks the exit status.
    "cli",
];

#[test]
fn anyhow_is_the_command_lines_only() {
    let rooms: Vec<&str> = ORDER
        .iter()
        .copied()
        .filter(|r| !ANYHOW_ROOMS.contains(r))
        .collect();
    let found: Vec<String> = code_lines(&rooms)
        .into_iter()
        .filter(|(_, _, code)| code.contains("anyhow"))
        .map(|(f, n, code)| format!("{}:{n}: {}", f.display(), code.trim()))
        .collect();
    assert!(
        found.is_empty(),
        "anyhow outside {ANYHOW_ROOMS:?}:\n{}",
        found.join("\n")
    );
}

/// Where `code` (a file's code, lines joined) has a `Result<T, String>`: the byte
/// offset of each `Result<` whose last type argument is `String`, across lines.
fn string_results(code: &str) -> Vec<usize> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(i) = code[from..].find("Result<") {
        let start = from + i;
        from = start + "Result<".len();
        if code[..start].chars().next_back().is_some_and(is_ident) {
            continue;
        }
        let (mut depth, mut prev) = (1usize, ' ');
        let (mut args, mut arg) = (Vec::new(), String::new());
        for c in code[from..].chars() {
            match c {
                '<' | '(' | '[' => depth += 1,
                // `->` in a function type closes nothing.
                '>' if prev == '-' => {}
                '>' | ')' | ']' => depth -= 1,
                _ => {}
            }
            prev = c;
            if depth == 0 {
                break;
            }
            if c == ',' && depth == 1 {
                args.push(std::mem::take(&mut arg));
            } else {
                arg.push(c);
            }
        }
        args.push(arg);
        // A trailing comma leaves an empty argument.
        args.retain(|a| !a.trim().is_empty());
        if args.len() == 2 && args[1].trim() == "String" {
            out.push(start);
        }
    }
    out
}

/// An error is a type that says what went wrong: a `String` error is matched on by
/// its text. The command line's clap value parsers keep theirs (clap takes any
/// `Display`, and the text is all the user sees).
#[test]
fn string_errors_are_the_command_lines_only() {
    let rooms: Vec<&str> = ORDER.iter().copied().filter(|r| *r != "cli").collect();
    let mut files: BTreeMap<PathBuf, Vec<(usize, String)>> = BTreeMap::new();
    for (f, n, code) in code_lines(&rooms) {
        files.entry(f).or_default().push((n, code));
    }
    let mut found = Vec::new();
    for (file, lines) in &files {
        let mut code = String::new();
        let mut starts = Vec::new();
        for (n, line) in lines {
            starts.push((code.len(), *n));
            code.push_str(line);
            code.push('\n');
        }
        for at in string_results(&code) {
            let i = starts.partition_point(|(s, _)| *s <= at) - 1;
            let (_, n) = starts[i];
            found.push(format!("{}:{n}: {}", file.display(), lines[i].1.trim()));
        }
    }
    assert!(
        found.is_empty(),
        "Result<_, String> outside src/cli:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_string_error_scanner_sees_nested_and_split_types() {
    assert_eq!(string_results("fn f() -> Result<(), String> {"), [10]);
    assert_eq!(string_results("type F = Result<Vec<u8>, String>;").len(), 1);
    assert_eq!(
        string_results("-> Result<\n    Chart<'a, B<'b>, C<f64, f64>>,\n    String,\n> {").len(),
        1
    );
    assert_eq!(
        string_results("Result<Box<dyn Fn() -> u8>, String>").len(),
        1
    );
    assert!(string_results("Result<String, Error>").is_empty());
    assert!(string_results("Result<Option<String>, E>").is_empty());
    assert!(string_results("io::Result<String>").is_empty());
    assert!(string_results("MyResult<(), String>").is_empty());
}
