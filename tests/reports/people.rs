//! Who ran a session and their notes, from the flag to every output: `simulate
//! --operator --notes` writes them into the recording's `/session` header, and each
//! renderer of a run (`replay` text, Markdown, JSON; the nightly page and its
//! Markdown) prints them, one line each under the run's title, as typed: Markdown
//! and HTML in the notes are text, a line break is ` / `.

use serde_json::Value;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");
const OPERATOR: &str = "A. Meier (shift 2)";
const NOTES: &str = "Re-clamped *FPS-01* [after](x) #3\n<b>room</b> 20.4 °C & dry";
/// `NOTES` on one line, as text and the page show it.
const NOTES_LINE: &str = "Re-clamped *FPS-01* [after](x) #3 / <b>room</b> 20.4 °C & dry";

fn run(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 3),
        "{args:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn simulate(dir: &Path) -> String {
    let rec = dir.join("recordings");
    std::fs::create_dir_all(&rec).unwrap();
    let path = rec.join("people.mcap");
    let p = path.to_str().unwrap();
    ok(&[
        "simulate",
        "--preset",
        "paper-resolution-x",
        "--seed",
        "3",
        "--sample-rate",
        "2048",
        "--operator",
        OPERATOR,
        "--notes",
        NOTES,
        "--out",
        p,
    ]);
    p.to_string()
}

/// The line after the one containing `title`.
fn line_after<'a>(text: &'a str, title: &str, nth: usize) -> &'a str {
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let i = lines
        .iter()
        .position(|l| l.contains(title))
        .unwrap_or_else(|| panic!("no {title:?} in\n{text}"));
    lines[i + nth]
}

#[test]
fn every_renderer_prints_operator_and_notes_under_the_title() {
    let dir = tempfile::tempdir().unwrap();
    let rec = simulate(dir.path());

    let json: Value = serde_json::from_str(&ok(&["replay", "--format", "json", &rec])).unwrap();
    let r = &json["runs"][0];
    assert_eq!(r["operator"], OPERATOR);
    assert_eq!(r["notes"], NOTES);

    let text = ok(&["replay", &rec]);
    // Under the title, after the lines of what was measured (the last is Source:).
    assert_eq!(
        line_after(&text, "Source: ", 1),
        format!("Operator: {OPERATOR}")
    );
    assert_eq!(
        line_after(&text, "Source: ", 2),
        format!("Notes: {NOTES_LINE}")
    );

    // Markdown: every ASCII punctuation character escaped, so it reads as typed.
    let md_esc = |s: &str| {
        s.chars()
            .flat_map(|c| {
                let e = c.is_ascii_punctuation().then_some('\\');
                e.into_iter().chain(std::iter::once(c))
            })
            .collect::<String>()
    };
    let md = ok(&["replay", "--format", "markdown", &rec]);
    // The same list as the identity's, after its last item.
    let source = "- **Source:**";
    assert_eq!(
        line_after(&md, source, 1),
        format!("- **Operator:** {}", md_esc(OPERATOR))
    );
    assert_eq!(
        line_after(&md, source, 2),
        format!("- **Notes:** {}", md_esc(NOTES_LINE))
    );

    // The nightly page and its Markdown, of the night the twin's fixed start time
    // (2026-12-13T01:00Z) and the file's time fall in.
    let t = chrono::NaiveDate::from_ymd_opt(2026, 12, 13)
        .unwrap()
        .and_hms_opt(12, 0, 0)
        .unwrap()
        .and_local_timezone(chrono::Local)
        .earliest()
        .unwrap();
    std::fs::File::options()
        .write(true)
        .open(&rec)
        .unwrap()
        .set_modified(std::time::SystemTime::from(t))
        .unwrap();
    let out = dir.path().join("out");
    ok(&[
        "report",
        "--date",
        "2026-12-13",
        "--recordings",
        dir.path().join("recordings").to_str().unwrap(),
        "--data",
        dir.path().join("var").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--format",
        "html,md",
    ]);
    let night = std::fs::read_dir(&out)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let page = std::fs::read_to_string(night.join("index.html")).unwrap();
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    for (label, v) in [("Operator", OPERATOR), ("Notes", NOTES_LINE)] {
        let want = format!("<li><strong>{label}:</strong> {}</li>", esc(v));
        assert!(page.contains(&want), "the page has no {want:?}");
    }
    assert!(
        !page.contains("<b>room"),
        "raw HTML of the notes reached the page"
    );
    let report_md = std::fs::read_to_string(night.join("report.md")).unwrap();
    assert!(report_md.contains(&format!("**Operator:** {}", md_esc(OPERATOR))));
    assert!(report_md.contains(&format!("**Notes:** {}", md_esc(NOTES_LINE))));
}

#[test]
fn a_recording_without_them_prints_neither() {
    let rec = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
    let rec = rec.to_str().unwrap();
    for fmt in ["text", "markdown", "json"] {
        let out = ok(&["replay", "--format", fmt, rec]);
        assert!(
            !out.contains("Operator") && !out.contains("operator"),
            "{fmt}"
        );
        assert!(
            !out.contains("Notes:") && !out.contains("\"notes\": \""),
            "{fmt}"
        );
    }
}

#[test]
fn bad_flags_are_refused_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    let long = "a".repeat(101);
    for (flag, v) in [
        ("--operator", "A.\nMeier"),
        ("--operator", long.as_str()),
        ("--notes", "bell\u{7}"),
    ] {
        let o = run(&[
            "simulate",
            "--preset",
            "paper-resolution-x",
            flag,
            v,
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag}: {err}");
        assert!(err.contains(flag), "{err}");
        assert!(!out.exists());
    }
}
