//! The command line as a user meets it (issue 14, part A): the built binary run on bad
//! input and on good, its exact messages, its exit status (0 done, 3 done with warnings,
//! 2 an input cannot be used, 1 internal), its logs with stderr in a file, and the text
//! of its reports.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");

/// A recording shipped with the repository.
fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
}

fn stagecal(args: &[&str]) -> Output {
    stagecal_in(Path::new(env!("CARGO_MANIFEST_DIR")), args)
}

fn stagecal_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .env_remove("STAGECAL_LOG")
        .env_remove("NO_COLOR")
        .stdin(Stdio::null())
        .output()
        .expect("stagecal runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs `args`, asserts the exit status, returns (stdout, stderr).
fn expect(args: &[&str], code: i32) -> (String, String) {
    let o = stagecal(args);
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    assert_eq!(
        o.status.code(),
        Some(code),
        "stagecal {args:?}\nstdout:\n{out}\nstderr:\n{err}"
    );
    (out, err)
}

// ---- Messages ------------------------------------------------------------------------

/// `serve`'s messages, logs and shutdown report.
#[path = "cli_messages/serve.rs"]
mod serve;

#[test]
fn model_hinge_speaks_in_the_units_typed_and_takes_negative_numbers_to_validation() {
    let (_, err) = expect(&["model", "hinge", "--r-mm", "0"], 2);
    assert_eq!(
        err,
        "stagecal: error: --r-mm 0: the notch radius must be a positive number of millimetres\n"
    );
    // A negative value reaches the check (it was "unexpected argument '-2'").
    let (_, err) = expect(&["model", "hinge", "--r-mm", "-2"], 2);
    assert_eq!(
        err,
        "stagecal: error: --r-mm -2: the notch radius must be a positive number of millimetres\n"
    );
    let (_, err) = expect(&["model", "hinge", "--e-gpa", "-72"], 2);
    assert_eq!(
        err,
        "stagecal: error: --e-gpa -72: the Young's modulus must be a positive number of GPa\n"
    );
    // Omitted flags default to the stage's values, and `--help` says which.
    let (help, _) = expect(&["model", "hinge", "--help"], 0);
    for want in [
        "1 mm in the embedded",
        "0.5 mm in the embedded",
        "10 mm in the embedded",
        "72 GPa in the embedded",
    ] {
        assert!(help.contains(want), "{want:?} not in:\n{help}");
    }
}

#[test]
fn the_default_stages_stress_fail_explains_itself_and_exits_3_a_pass_exits_0() {
    let (out, err) = expect(&["model"], 3);
    assert!(out.contains("limit 90 % = 452.7 MPa  FAIL"), "{out}");
    for want in [
        "  FAIL means: at the maximum input (350 µm) the most-bent hinge (phi1) is stressed to 454.5 MPa, above the design limit of 90 % of yield (452.7 MPa)",
        "its hinge and lever dimensions are ASSUMED (the paper gives none)",
        "  To pass: keep the input at or below 348.6 µm (input.max_input_um)",
        "--stage FILE",
    ] {
        assert!(out.contains(want), "{want:?} not in:\n{out}");
    }
    assert_eq!(
        err,
        "warning: stress check FAIL: 454.5 MPa at 350 µm input is 90.4 % of yield, above the 90 % limit (452.7 MPa); the model is printed in full, exit status 3\n"
    );
    // JSON on stdout stays JSON; the warning is on stderr.
    let (json, err) = expect(&["model", "--format", "json"], 3);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["stress"]["pass"], false);
    assert!(err.starts_with("warning: stress check FAIL"), "{err}");
    // The same stage with a 100 % limit passes: exit 0, nothing on stderr, no FAIL text.
    let dir = tempfile::tempdir().unwrap();
    let stage = dir.path().join("stage.toml");
    let toml =
        stagecal::stage::DEFAULT_STAGE_TOML.replace("stress_limit = 0.9", "stress_limit = 1.0");
    assert_ne!(toml, stagecal::stage::DEFAULT_STAGE_TOML);
    std::fs::write(&stage, toml).unwrap();
    let (out, err) = expect(&["model", "--stage", stage.to_str().unwrap()], 0);
    assert!(out.contains("PASS") && !out.contains("FAIL"), "{out}");
    assert_eq!(err, "");
}

#[test]
fn a_bad_stage_file_is_named_and_exits_2() {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/stagecal.toml");
    let x = shipped("paper-x.mcap");
    let (_, err) = expect(
        &[
            "replay",
            x.to_str().unwrap(),
            "--stage",
            config.to_str().unwrap(),
        ],
        2,
    );
    let want = format!(
        "stagecal: error: stage description {}: invalid TOML or keys: TOML parse error at line ",
        config.display()
    );
    assert!(err.starts_with(&want), "{err}");
    // A daemon config's sections are no stage's keys: one of them is named.
    assert!(err.contains("unknown field `"), "{err}");
    let (_, err) = expect(&["model", "--stage", "/nonexistent/stage.toml"], 2);
    assert_eq!(
        err,
        "stagecal: error: cannot read stage description /nonexistent/stage.toml: No such file or directory (os error 2)\n"
    );
}

#[test]
fn paths_the_cli_opens_are_named_and_exit_2() {
    let x = shipped("paper-x.mcap");
    let x = x.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q.mcap");
    let out = out.to_str().unwrap();
    for (args, want) in [
        (
            vec!["simulate", "--out", out, "--config", "/nonexistent.toml"],
            "stagecal: error: --config /nonexistent.toml: No such file or directory (os error 2)\n",
        ),
        (
            vec!["simulate", "--out", out, "--truth", "/nonexistent/t.json"],
            "stagecal: error: --truth /nonexistent/t.json: No such file or directory (os error 2)\n",
        ),
        (
            vec!["replay", x, "--out", "/nonexistent/r.txt"],
            "stagecal: error: --out /nonexistent/r.txt: No such file or directory (os error 2)\n",
        ),
        (
            vec!["replay", x, "--config", "/nonexistent.toml"],
            "stagecal: error: /nonexistent.toml: No such file or directory (os error 2)\n",
        ),
    ] {
        let (_, err) = expect(&args, 2);
        assert_eq!(err, want, "{args:?}");
    }
}

// ---- Exit codes ----------------------------------------------------------------------

#[test]
fn bad_flag_values_exit_2_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.mcap");
    let (_, err) = expect(
        &["acquire", "--speed", "0", "--out", out.to_str().unwrap()],
        2,
    );
    assert_eq!(
        err,
        "stagecal: error: --speed = 0: must be from 0.1 to 1000 (times real time)\n"
    );
    let (_, err) = expect(
        &["acquire", "--speed", "-1", "--out", out.to_str().unwrap()],
        2,
    );
    assert!(err.starts_with("stagecal: error: --speed = -1: "), "{err}");
    let x = shipped("paper-x.mcap");
    let (_, err) = expect(&["replay", x.to_str().unwrap(), "--dwell-s", "-1"], 2);
    assert_eq!(
        err,
        "stagecal: error: capture.dwell_s = -1: must be a positive number\n"
    );
    let (_, err) = expect(&["replay", x.to_str().unwrap(), "--transient-s", "0"], 2);
    assert_eq!(
        err,
        "stagecal: error: capture.transient_s = 0: must be a positive number\n"
    );
    assert!(!out.exists());
}

#[test]
fn report_on_a_recordings_directory_that_cannot_be_read_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let reports = dir.path().join("reports");
    let data = dir.path().join("var");
    for bad in [
        "/nonexistent".to_string(),
        shipped("paper-x.mcap").display().to_string(),
    ] {
        let (_, err) = expect(
            &[
                "report",
                "--recordings",
                &bad,
                "--out",
                reports.to_str().unwrap(),
                "--data",
                data.to_str().unwrap(),
            ],
            2,
        );
        assert!(
            err.starts_with(&format!("stagecal: error: --recordings {bad}: ")),
            "{err}"
        );
        assert!(!reports.exists(), "{bad}: a report was written");
    }
}

/// Interrupted part-way, `acquire` finalizes the file and exits 3 with a warning that
/// says how many points of how many.
#[test]
fn an_interrupted_acquire_exits_3_saying_how_many_points_of_how_many() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.mcap");
    let child = Command::new(BIN)
        .args(["acquire", "--speed", "10", "--out", out.to_str().unwrap()])
        .env_remove("STAGECAL_LOG")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    let (stdout, err) = (text(&o.stdout), text(&o.stderr));
    assert_eq!(o.status.code(), Some(3), "{stdout}\n{err}");
    let first = err.lines().next().unwrap_or_default();
    let n: u32 = first
        .strip_prefix("warning: interrupted: ")
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    assert!(n < 32, "{err}");
    assert_eq!(
        first,
        format!(
            "warning: interrupted: {n} of 32 points captured; {} is finalized and holds a partial run",
            out.display()
        )
    );
    let (info, _) = expect(&["info", out.to_str().unwrap()], 0);
    assert!(info.contains("complete:    yes"), "{info}");
}

/// `info` and `replay` share one rule for several files: every file is read, a bad one
/// is named, the others go on; 3 when some were usable, 2 when none was.
#[test]
fn info_and_replay_go_through_every_file_and_name_each_bad_one() {
    let x = shipped("paper-x.mcap");
    let x = x.to_str().unwrap();
    for cmd in ["info", "replay"] {
        let (out, err) = expect(&[cmd, "/nonexistent/a.mcap", x, "/nonexistent/b.mcap"], 3);
        assert!(out.contains("paper-x"), "{cmd}: {out}");
        for bad in ["a", "b"] {
            let want = format!(
                "warning: not used: /nonexistent/{bad}.mcap: No such file or directory (os error 2)"
            );
            assert!(
                err.contains(&want) || out.contains(&want),
                "{cmd}: {want:?} in neither\n{out}\n{err}"
            );
        }
        let (out, err) = expect(&[cmd, "/nonexistent/a.mcap", "/nonexistent/b.mcap"], 2);
        assert_eq!(out, "", "{cmd}");
        assert_eq!(
            err,
            "stagecal: error: /nonexistent/a.mcap: No such file or directory (os error 2)\n\
             stagecal: error: /nonexistent/b.mcap: No such file or directory (os error 2)\n",
            "{cmd}"
        );
        let (help, _) = expect(&[cmd, "--help"], 0);
        assert!(
            help.contains("Several files: every file is read"),
            "{cmd}: {help}"
        );
    }
}

#[test]
fn a_file_given_twice_is_used_once_with_a_warning_naming_it() {
    let x = shipped("paper-x.mcap");
    let x = x.to_str().unwrap();
    let (json, err) = expect(&["replay", x, x, "--format", "json"], 3);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 1);
    let want = format!("{x} is given twice; it is used once");
    assert_eq!(err, format!("warning: {want}\n"));
    assert_eq!(v["warnings"][0], want);
    // The same file by another name: named with both.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = stagecal_in(
        dir,
        &[
            "info",
            "recordings/paper-x.mcap",
            "./recordings/paper-x.mcap",
        ],
    );
    assert_eq!(o.status.code(), Some(3));
    let err = text(&o.stderr);
    assert!(
        err.contains("is given twice (as recordings/paper-x.mcap and as ./recordings/paper-x.mcap); it is used once"),
        "{err}"
    );
    assert_eq!(text(&o.stdout).matches("file:").count(), 1);
}

// ---- Text output ---------------------------------------------------------------------

#[test]
fn the_text_report_titles_missing_values_and_warnings_read_right() {
    let x = shipped("paper-x.mcap");
    let y = shipped("paper-y.mcap");
    let r = shipped("paper-resolution-x.mcap");
    let (out, _) = expect(
        &[
            "replay",
            "/nonexistent/c.mcap",
            x.to_str().unwrap(),
            y.to_str().unwrap(),
            r.to_str().unwrap(),
        ],
        3,
    );
    // The warning about what is left out comes first.
    assert!(
        out.starts_with(
            "warning: not used: /nonexistent/c.mcap: No such file or directory (os error 2)\n"
        ),
        "{out}"
    );
    // One Table 1 (the x sweep); the resolution run has its own title.
    assert_eq!(out.matches("\nTable 1  ").count(), 1, "{out}");
    assert_eq!(out.matches("\nTable 2  ").count(), 1, "{out}");
    assert!(
        out.contains("\nResolution run  Measured results in direction of x-axis (residuals from each axis's least-squares line on the input; their mean is zero by construction)\n"),
        "{out}"
    );
    // No value is printed as a broken phrase.
    assert!(!out.contains("- %") && !out.contains("- um"), "{out}");
    assert!(out.contains("at min n/a, ratio"), "{out}");
    assert!(
        !out.contains(" 1 ring-downs") && !out.contains(" 1 steps"),
        "{out}"
    );
}

#[test]
fn a_two_point_run_has_no_spread_and_the_csv_mean_is_the_texts() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("two.toml"),
        "[program]\ntargets_um = [0.0, 100.0]\n",
    )
    .unwrap();
    let o = stagecal_in(
        dir.path(),
        &["simulate", "--config", "two.toml", "--out", "two.mcap"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let o = stagecal_in(dir.path(), &["replay", "two.mcap"]);
    let out = text(&o.stdout);
    assert!(out.contains(", 2 points, "), "{out}");
    assert!(
        out.contains("with 2 points the line passes through both, so SD and SE are undefined (-)"),
        "{out}"
    );
    let row = out
        .lines()
        .find(|l| l.starts_with("x  ") && l.contains("0.00000"))
        .unwrap_or_else(|| panic!("{out}"));
    assert_eq!(
        row.split_whitespace().collect::<Vec<_>>(),
        ["x", "0.00000", "-", "-"]
    );
    let o = stagecal_in(dir.path(), &["replay", "two.mcap", "--format", "csv"]);
    let csv = text(&o.stdout);
    let tables = csv.split("\n\n").nth(1).unwrap_or_else(|| panic!("{csv}"));
    for line in tables.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(&f[3..7], ["2", "0", "", ""], "{line}");
    }
    // The nightly report does not chart the undefined SD as 0.
    std::fs::create_dir(dir.path().join("rec")).unwrap();
    std::fs::rename(dir.path().join("two.mcap"), dir.path().join("rec/two.mcap")).unwrap();
    let o = stagecal_in(
        dir.path(),
        &[
            "report",
            "--recordings",
            "rec",
            "--out",
            "out",
            "--data",
            "var",
        ],
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    let day = std::fs::read_dir(dir.path().join("out"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let md = std::fs::read_to_string(day.join("report.md")).unwrap();
    assert!(
        md.contains("Positioning-error SD, x runs (x residuals): no control limits: 0 night(s) with a value"),
        "{md}"
    );
    // A long run: the CSV's mean is the text's 0, not floating-point noise.
    let x = shipped("paper-x.mcap");
    let (csv, _) = expect(&["replay", x.to_str().unwrap(), "--format", "csv"], 0);
    let tables = csv.split("\n\n").nth(1).unwrap();
    for line in tables.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f[4], "0", "{line}");
        assert!(f[5].parse::<f64>().unwrap() > 0.0, "{line}");
    }
}

/// Issue 28, item 21: every warning is on stderr, also when stdout is a terminal (the
/// text report shown there starts with them too): a file given twice by one name or by
/// two, and a truncated recording whose warning makes the exit status 3. The terminal
/// is a real pseudo-terminal (`script`), stderr a file.
#[test]
fn every_warning_is_on_stderr_with_stdout_a_terminal() {
    let d = tempfile::tempdir().unwrap();
    let rec = d.path().join("p.mcap");
    std::fs::copy(shipped("paper-resolution-x.mcap"), &rec).unwrap();
    let bytes = std::fs::read(&rec).unwrap();
    std::fs::write(d.path().join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    for (files, want) in [
        ("p.mcap p.mcap", "p.mcap is given twice"),
        (
            "p.mcap ./p.mcap",
            "is given twice (as p.mcap and as ./p.mcap)",
        ),
        ("cut.mcap", "truncated recording"),
    ] {
        let err = d.path().join("stderr");
        let o = Command::new("script")
            .args([
                "-qec",
                &format!("{BIN} replay {files} 2>{}", err.display()),
                "/dev/null",
            ])
            .current_dir(d.path())
            .env_remove("STAGECAL_LOG")
            .stdin(Stdio::null())
            .output()
            .expect("script runs");
        let stderr = std::fs::read_to_string(&err).unwrap_or_default();
        assert_eq!(o.status.code(), Some(3), "replay {files}: {stderr}");
        assert!(
            stderr.contains(want),
            "replay {files} on a terminal: {want:?} not on stderr:\n{stderr}"
        );
    }
}
