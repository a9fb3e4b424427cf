//! Reading the command line and the docs for tests/contracts/docs.rs: the `--help` texts of
//! every command ([`cli`]), the code of a Markdown file ([`fragments`]) and the
//! command lines it shows ([`shown`]), and the flags `[capture flags]` stands for
//! ([`capture_flags`]).

use super::{CLAP_FLAGS, README};
use std::collections::{BTreeMap, BTreeSet};

// ---------------------------------------------------------------------------------
// The command line, from --help
// ---------------------------------------------------------------------------------

pub fn help(path: &str) -> String {
    let mut args: Vec<&str> = path.split_whitespace().collect();
    args.push("--help");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(&args)
        .output()
        .expect("run stagecal");
    assert!(
        out.status.success(),
        "stagecal {}: {:?}",
        args.join(" "),
        out
    );
    String::from_utf8(out.stdout).expect("UTF-8 help")
}

/// The names listed under `Commands:` (without `help`).
pub fn commands_of(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| l.trim() != "Commands:")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

/// The long flags listed under `Options:` (an option line is indented 2 or 6 spaces;
/// descriptions are indented deeper).
pub fn flags_of(help: &str) -> BTreeSet<String> {
    help.lines()
        .filter(|l| {
            let indent = l.len() - l.trim_start().len();
            (indent == 2 || indent == 6) && l.trim_start().starts_with('-')
        })
        .flat_map(|l| l.split([' ', ',', '=']))
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(str::to_string)
        .collect()
}

/// The command line: every command path ("replay", "model hinge") with its flags,
/// the global flags, and every help text.
pub struct Cli {
    pub commands: BTreeMap<String, BTreeSet<String>>,
    pub global: BTreeSet<String>,
    pub texts: Vec<(String, String)>,
}

pub fn cli() -> Cli {
    let top = help("");
    let global = flags_of(&top);
    let mut commands = BTreeMap::new();
    let mut texts = vec![("stagecal".to_string(), top.clone())];
    let mut queue: Vec<String> = commands_of(&top);
    while let Some(path) = queue.pop() {
        let text = help(&path);
        for sub in commands_of(&text) {
            queue.push(format!("{path} {sub}"));
        }
        let own: BTreeSet<String> = flags_of(&text)
            .into_iter()
            .filter(|f| !global.contains(f) && !CLAP_FLAGS.contains(&f.as_str()))
            .collect();
        commands.insert(path.clone(), own);
        texts.push((format!("stagecal {path}"), text));
    }
    assert!(commands.contains_key("replay") && commands.contains_key("model hinge"));
    Cli {
        commands,
        global,
        texts,
    }
}

// ---------------------------------------------------------------------------------
// The docs' command lines
// ---------------------------------------------------------------------------------

/// A piece of code in a Markdown file: its line and text; `fenced` for a line of a
/// fenced block, else an inline span (which may cross lines).
pub struct Fragment {
    pub line: usize,
    pub text: String,
    pub fenced: bool,
}

pub fn fragments(md: &str) -> Vec<Fragment> {
    let mut out = Vec::new();
    let mut fence = false;
    let mut prose = String::new(); // outside fences, with its line numbers
    let mut lines_of: Vec<usize> = Vec::new(); // byte offset in `prose` -> line
    for (i, l) in md.lines().enumerate() {
        if l.trim_start().starts_with("```") {
            fence = !fence;
            prose.push('\n');
            lines_of.resize(prose.len(), i + 1);
            continue;
        }
        if fence {
            out.push(Fragment {
                line: i + 1,
                text: l.to_string(),
                fenced: true,
            });
            prose.push('\n');
        } else {
            prose.push_str(l);
            prose.push('\n');
        }
        lines_of.resize(prose.len(), i + 1);
    }
    let mut parts = prose.split('`');
    let mut at = parts.next().map_or(0, |p| p.len() + 1);
    let mut inside = true;
    for p in parts {
        if inside {
            out.push(Fragment {
                line: lines_of.get(at).copied().unwrap_or(0),
                text: p.replace('\n', " "),
                fenced: false,
            });
        }
        at += p.len() + 1;
        inside = !inside;
    }
    out
}

/// A command line the docs show: the command path it runs and the flags it names.
#[derive(Debug)]
pub struct Shown {
    pub line: usize,
    pub path: String,
    pub flags: BTreeSet<String>,
    /// The text after the command (for `[capture flags]`).
    pub text: String,
}

pub fn clean_flag(w: &str) -> Option<String> {
    let w = w.trim_start_matches(['[', '(', '\'', '"']);
    if !w.starts_with("--") {
        return None;
    }
    let end = w[2..]
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
        .map_or(w.len(), |i| i + 2);
    let f = &w[..end];
    (f.len() > 2 && f.as_bytes()[2].is_ascii_alphabetic()).then(|| f.to_string())
}

/// The command lines of `md`, and the flags its inline code names on their own.
pub fn shown(
    file: &'static str,
    md: &str,
    cli: &Cli,
    errors: &mut Vec<String>,
) -> (Vec<Shown>, Vec<(usize, String)>) {
    let top: BTreeSet<&str> = cli
        .commands
        .keys()
        .filter(|p| !p.contains(' '))
        .map(String::as_str)
        .collect();
    let mut out = Vec::new();
    let mut lone = Vec::new();
    for f in fragments(md) {
        let text = f
            .text
            .replace("cargo run --release -- ", "stagecal ")
            .replace("cargo run -- ", "stagecal ");
        let words: Vec<&str> = text.split_whitespace().collect();
        // Where a command starts: after `stagecal` (or `.../stagecal`), or at the start
        // of inline code that begins with a subcommand.
        let mut starts: Vec<usize> = Vec::new();
        for (i, w) in words.iter().enumerate() {
            // `/usr/local/bin/stagecal serve`, not `-v stagecal-data:/var/lib/stagecal`.
            let program = *w == "stagecal" || (w.ends_with("/stagecal") && !w.contains(':'));
            if program
                && words
                    .get(i + 1)
                    .is_some_and(|n| n.starts_with(|c: char| c.is_ascii_lowercase()))
            {
                starts.push(i + 1);
            }
        }
        let first = words
            .first()
            .map(|w| w.trim_end_matches(':'))
            .unwrap_or_default();
        if !f.fenced && starts.is_empty() && top.contains(first) {
            starts.push(0);
        }
        if starts.is_empty() {
            if !f.fenced && first.starts_with("--") {
                lone.extend(
                    words
                        .iter()
                        .filter_map(|w| clean_flag(w))
                        .map(|w| (f.line, w)),
                );
            }
            continue;
        }
        for (k, &s) in starts.iter().enumerate() {
            let end = starts.get(k + 1).map_or(words.len(), |n| n - 1);
            let seg = &words[s..end.max(s)];
            let name = seg[0].trim_end_matches([':', ',', '.', ')']);
            if !top.contains(name) {
                errors.push(format!(
                    "{file}:{}: `stagecal {name}`: no such command in `stagecal --help`",
                    f.line
                ));
                continue;
            }
            // A nested command (`model hinge`, `bench simulate|replay`).
            // The line shows the command (`bench`) and these (`bench simulate`).
            let mut paths = vec![name.to_string()];
            if let Some(next) = seg.get(1) {
                let nested: Vec<String> = next
                    .split('|')
                    .map(|n| format!("{name} {}", n.trim_matches(['\\', '`'])))
                    .collect();
                if nested.iter().all(|p| cli.commands.contains_key(p)) {
                    paths.extend(nested);
                }
            }
            let flags: BTreeSet<String> = seg.iter().filter_map(|w| clean_flag(w)).collect();
            let nested = paths.len() > 1;
            for (i, path) in paths.into_iter().enumerate() {
                // The flags of `bench soak --minutes` are `bench soak`'s, not `bench`'s.
                let own = !(nested && i == 0);
                out.push(Shown {
                    line: f.line,
                    path,
                    flags: if own { flags.clone() } else { BTreeSet::new() },
                    text: if own { seg.join(" ") } else { String::new() },
                });
            }
        }
    }
    (out, lone)
}

/// The flags `[capture flags]` stands for: one per row of README's capture table.
pub fn capture_flags() -> BTreeSet<String> {
    let flags: BTreeSet<String> = README
        .lines()
        .skip_while(|l| !l.starts_with("### Capture parameters"))
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|l| l.split('|').nth(1))
        .map(|c| c.trim())
        .filter(|c| c.starts_with('`'))
        .map(|c| format!("--{}", c.trim_matches('`').replace('_', "-")))
        .collect();
    assert!(flags.len() >= 9, "README's capture table: {flags:?}");
    flags
}
