//! Text output for people spells the micrometre µm (and R², ν, ×10⁻³, ±) wherever a
//! terminal can show it, and ASCII only with `--ascii` or a locale that is not UTF-8
//! (`LC_ALL=C`). Every command that prints text is a row of one list; a new one is
//! covered by adding it there.

use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_stagecal")
}

/// Stdout and stderr of `args` under the locale `lc_all`, with `--ascii` when asked.
fn run(args: &[&str], lc_all: &str, ascii: bool) -> (Vec<u8>, Vec<u8>) {
    let mut c = Command::new(bin());
    if ascii {
        c.arg("--ascii");
    }
    let o = c
        .args(args)
        .env("LC_ALL", lc_all)
        .env_remove("LC_CTYPE")
        .env_remove("LANG")
        .output()
        .unwrap();
    assert!(
        matches!(o.status.code(), Some(0) | Some(3)),
        "{args:?}: {:?} {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    (o.stdout, o.stderr)
}

/// A micrometre spelled `um` as a unit: after a digit and a space, in brackets, or
/// squared.
fn ascii_unit(text: &str) -> Option<String> {
    let b = text.as_bytes();
    for i in 0..b.len().saturating_sub(2) {
        let unit = &b[i..i + 2] == b"um"
            && (i >= 1
                && (b[i - 1] == b'(' || (b[i - 1] == b' ' && i >= 2 && b[i - 2].is_ascii_digit())))
            && b.get(i + 2)
                .is_none_or(|c| !c.is_ascii_alphanumeric() && *c != b'_');
        if unit {
            let lo = i.saturating_sub(30);
            return Some(String::from_utf8_lossy(&b[lo..(i + 10).min(b.len())]).into_owned());
        }
    }
    None
}

#[test]
fn every_text_output_says_um_as_the_terminal_can() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("acq.mcap");
    let out = out.to_str().unwrap();
    let rows: Vec<(&str, Vec<&str>)> = vec![
        (
            "replay",
            vec![
                "replay",
                "recordings/paper-x.mcap",
                "recordings/paper-y.mcap",
            ],
        ),
        (
            "replay --budget full",
            vec![
                "replay",
                "--budget",
                "full",
                "recordings/paper-resolution-x.mcap",
            ],
        ),
        ("info", vec!["info", "recordings/paper-x.mcap"]),
        ("model", vec!["model"]),
        (
            "model hinge",
            vec![
                "model", "hinge", "--r-mm", "1", "--t-mm", "0.5", "--w-mm", "10", "--e-gpa", "72",
            ],
        ),
        (
            "acquire",
            vec![
                "acquire",
                "--preset",
                "paper-resolution-x",
                "--speed",
                "200",
                "--sample-rate",
                "2048",
                "--out",
                out,
                "--force",
            ],
        ),
    ];
    for (what, args) in rows {
        let (uo, ue) = run(&args, "C.UTF-8", false);
        let (uo, ue) = (
            String::from_utf8(uo).unwrap(),
            String::from_utf8(ue).unwrap(),
        );
        for (stream, text) in [("stdout", &uo), ("stderr", &ue)] {
            assert!(
                ascii_unit(text).is_none(),
                "{what} {stream}: um as a unit in UTF-8: {:?}",
                ascii_unit(text)
            );
        }
        // (`info` and `model hinge` show no micrometre.)
        if !matches!(what, "info" | "model hinge") {
            assert!(uo.contains("µm"), "{what}: no µm in\n{uo}");
        }
        let (ao, ae) = run(&args, "C.UTF-8", true);
        let (co, ce) = run(&args, "C", false);
        for (how, o, e) in [("--ascii", &ao, &ae), ("LC_ALL=C", &co, &ce)] {
            let bad = o.iter().chain(e.iter()).position(|b| *b > 127);
            assert!(
                bad.is_none(),
                "{what} {how}: a byte above 127 in\n{}",
                String::from_utf8_lossy(o)
            );
        }
        // The two ASCII ways agree, and say what the UTF-8 output says.
        if what != "acquire" {
            assert_eq!(ao, co, "{what}: --ascii and LC_ALL=C differ");
            assert_eq!(
                String::from_utf8(ao).unwrap(),
                stagecal::outcome::spelled(&uo, stagecal::outcome::Charset::Ascii),
                "{what}"
            );
        }
    }
}

#[test]
fn json_and_files_stay_utf8_whatever_the_terminal() {
    // The data formats carry the report's strings as they are: the locale does not
    // rewrite a JSON string or a Markdown file.
    let args = ["replay", "--format", "json", "recordings/paper-x.mcap"];
    let (a, _) = run(&args, "C", false);
    let (u, _) = run(&args, "C.UTF-8", false);
    assert_eq!(a, u);
    let args = ["replay", "--format", "markdown", "recordings/paper-x.mcap"];
    let (a, _) = run(&args, "C", false);
    assert!(String::from_utf8(a).unwrap().contains("µm"));
}
