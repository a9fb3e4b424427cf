//! The headline interval of every report output: a ratio, a stroke and the workspace
//! read `value ± U (GUM U, k = …, 95 %)`, U the GUM expanded uncertainty of the run's
//! budget, and the regression's interval appears only as the named secondary figure
//! "regression 95 % CI of the slope" (`bench coverage`: with the twin's instrument
//! errors on, the regression CI covers the true ratio about half the time, U 98 %).
//!
//! Every output of `replay` (text, Markdown, CSV) and of `report` (the page, its
//! Markdown) is made by the binary from the shipped recordings and checked against
//! the numbers of `replay --format json`, from one list of outputs.

use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::SystemTime;

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

const RUNS: [&str; 3] = ["paper-x.mcap", "paper-y.mcap", "paper-resolution-x.mcap"];

fn run(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 3),
        "{args:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `value ± U` as a renderer prints it: the value's decimals for both.
fn pm(value: f64, u: f64, decimals: usize) -> String {
    format!("{value:.decimals$} ± {u:.decimals$}")
}

/// The headlines every output must hold (`value ± U`, `k = …`), from the JSON report.
fn headlines(report: &Value) -> Vec<(String, String)> {
    let mut all = Vec::new();
    let mut push = |b: &Value, value: f64, decimals: usize| {
        all.push((
            pm(value, b["expanded"].as_f64().unwrap(), decimals),
            format!("k = {:.3}", b["coverage_factor"].as_f64().unwrap()),
        ));
    };
    for r in report["runs"].as_array().unwrap() {
        let u = &r["uncertainty"];
        push(&u["ratio"], r["ratio"]["slope"].as_f64().unwrap(), 5);
        for end in ["input", "output"] {
            push(
                &u["stroke_um"][end],
                r["stroke_um"][end].as_f64().unwrap(),
                2,
            );
        }
    }
    push(
        &report["workspace_uncertainty"],
        report["workspace_um"]["area_um2"].as_f64().unwrap(),
        1,
    );
    all
}

/// The outputs named, each as (name, text).
fn outputs(dir: &Path) -> (Value, Vec<(&'static str, String)>) {
    let files: Vec<String> = RUNS
        .iter()
        .map(|n| root().join("recordings").join(n).display().to_string())
        .collect();
    let with = |fmt: &str| {
        let mut a: Vec<&str> = vec!["replay", "--format", fmt];
        a.extend(files.iter().map(String::as_str));
        run(&a)
    };
    let json: Value = serde_json::from_str(&with("json")).unwrap();
    // The nightly report of the same recordings, at a fixed night.
    let rec = dir.join("recordings");
    std::fs::create_dir_all(&rec).unwrap();
    let t = chrono::NaiveDate::from_ymd_opt(2026, 12, 13)
        .unwrap()
        .and_hms_opt(12, 0, 0)
        .unwrap()
        .and_local_timezone(chrono::Local)
        .earliest()
        .unwrap();
    for n in RUNS {
        let dst = rec.join(n);
        std::fs::copy(root().join("recordings").join(n), &dst).unwrap();
        std::fs::File::options()
            .write(true)
            .open(&dst)
            .unwrap()
            .set_modified(SystemTime::from(t))
            .unwrap();
    }
    let out = dir.join("out");
    run(&[
        "report",
        "--date",
        "2026-12-13",
        "--recordings",
        rec.to_str().unwrap(),
        "--data",
        dir.join("var").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let night = |f: &str| std::fs::read_to_string(out.join("2026-12-13").join(f)).unwrap();
    let csv_out = dir.join("replay.csv");
    let mut a: Vec<&str> = vec!["replay", "--format", "csv", "--out"];
    a.push(csv_out.to_str().unwrap());
    a.extend(files.iter().map(String::as_str));
    run(&a);
    let tables = std::fs::read_to_string(dir.join("replay-tables.csv")).unwrap();
    (
        json,
        vec![
            ("replay text", with("text")),
            ("replay markdown", with("markdown")),
            ("replay csv tables", tables),
            ("nightly index.html", night("index.html")),
            ("nightly report.md", night("report.md")),
        ],
    )
}

#[test]
fn every_output_headlines_the_expanded_uncertainty_and_names_each_interval() {
    let dir = tempfile::tempdir().unwrap();
    let (json, outs) = outputs(dir.path());
    let expected = headlines(&json);
    assert_eq!(expected.len(), 3 * 3 + 1);
    for (name, text) in &outs {
        if name.contains("csv") {
            continue;
        }
        for (h, k) in &expected {
            let line = text.lines().find(|l| l.contains(h.as_str()));
            let line = line.unwrap_or_else(|| panic!("{name}: no headline {h:?}"));
            assert!(
                line.contains(k.as_str()) && line.contains("95 %"),
                "{name}: {h:?} without its {k} and coverage: {line}"
            );
        }
        // Every "95 % CI" is the regression's, named so; no bare "CI of the ratio".
        let lower = text.to_lowercase();
        assert_eq!(
            lower.matches("95 % ci").count(),
            lower.matches("regression 95 % ci of the slope").count(),
            "{name}: an unnamed 95 % CI"
        );
        assert!(!lower.contains("ci of the ratio"), "{name}");
        // The regression interval is still there, as the secondary figure.
        for r in json["runs"].as_array().unwrap() {
            let lo = r["ratio"]["slope_ci95"][0].as_f64().unwrap();
            assert!(text.contains(&format!("{lo:.5} to")), "{name}: no CI");
        }
    }
    // The CSV's columns hold the budget's figures, full precision.
    let (_, csv) = outs.iter().find(|(n, _)| n.contains("csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let runs = json["runs"].as_array().unwrap();
    let mut seen = 0;
    for line in lines {
        // The coverage column is quoted and holds commas: split the part before it.
        let (before, after) = line.split_once(",\"").unwrap();
        let cells: Vec<&str> = before.split(',').collect();
        let tail: Vec<&str> = after.split_once("\",").unwrap().1.split(',').collect();
        let r = runs
            .iter()
            .find(|r| r["recording"].as_str() == Some(cells[0]))
            .unwrap();
        let u = &r["uncertainty"];
        let base = col("coverage") + 1;
        for (name, want) in [
            ("ratio_expanded_u", &u["ratio"]["expanded"]),
            ("ratio_coverage_k", &u["ratio"]["coverage_factor"]),
            (
                "stroke_input_expanded_u_um",
                &u["stroke_um"]["input"]["expanded"],
            ),
            (
                "stroke_output_expanded_u_um",
                &u["stroke_um"]["output"]["expanded"],
            ),
        ] {
            let got: f64 = tail[col(name) - base].parse().unwrap();
            assert_eq!(got, want.as_f64().unwrap(), "{name} of {}", cells[0]);
        }
        seen += 1;
    }
    assert_eq!(seen, 3 * 3);
}

/// The first number in e-notation in `text` (`3.910e-4`, `1e6`), with what precedes
/// it: digits, `e` or `E`, an optional sign, digits, not inside a word.
fn e_notation(text: &str) -> Option<String> {
    let b: Vec<char> = text.chars().collect();
    for i in 1..b.len().saturating_sub(1) {
        if !(b[i] == 'e' || b[i] == 'E') || !b[i - 1].is_ascii_digit() {
            continue;
        }
        // Not a word such as `2e` in an id: the digits before reach a non-letter.
        let mut j = i - 1;
        while j > 0 && (b[j - 1].is_ascii_digit() || b[j - 1] == '.') {
            j -= 1;
        }
        if j > 0 && (b[j - 1].is_alphanumeric() || b[j - 1] == '#') {
            continue;
        }
        let mut k = i + 1;
        if k < b.len() && (b[k] == '-' || b[k] == '+') {
            k += 1;
        }
        let digits = k;
        while k < b.len() && b[k].is_ascii_digit() {
            k += 1;
        }
        // Digits, then the end of the token (not a hex id such as `9e1f`).
        if k > digits && !(k < b.len() && b[k].is_alphanumeric()) {
            let from = i.saturating_sub(12);
            return Some(b[from..k].iter().collect());
        }
    }
    None
}

/// The budget's numbers read in engineering notation in every output a person reads
/// (none in e-notation, whose hyphen a page breaks a line at), and the text report
/// shows each budget's result line, its rows with `--budget full`.
#[test]
fn budgets_read_in_engineering_notation_and_the_text_shows_their_rows_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let (json, outs) = outputs(dir.path());
    assert_eq!(e_notation("U 3.910e-4"), Some("U 3.910e-4".into()));
    assert!(e_notation("run 1e6 x").is_some());
    assert!(e_notation("(3.910e-\n4)").is_none());
    assert_eq!(e_notation("sha 9e1f, #009E73 and 2026-12-13T010000Z"), None);
    for (name, text) in &outs {
        if name.contains("csv") {
            continue;
        }
        // `>1e6` is the degrees of freedom beyond a million, a word, not a figure.
        let t = text.replace(">1e6", "");
        assert_eq!(e_notation(&t), None, "{name}: e-notation");
    }
    let files: Vec<String> = ["paper-x.mcap", "paper-y.mcap"]
        .iter()
        .map(|n| root().join("recordings").join(n).display().to_string())
        .collect();
    let text = |extra: &[&str]| {
        let mut a = vec!["replay"];
        a.extend(extra);
        a.extend(files.iter().map(String::as_str));
        run(&a)
    };
    let summary = text(&[]);
    let full = text(&["--budget", "full"]);
    assert_eq!(summary, text(&["--budget", "summary"]));
    let rows = |t: &str| t.lines().filter(|l| l.starts_with("    B ")).count();
    let budget_rows: usize = json["runs"].as_array().unwrap()[..2]
        .iter()
        .map(|r| {
            let u = &r["uncertainty"];
            [
                &u["ratio"],
                &u["stroke_um"]["input"],
                &u["stroke_um"]["output"],
            ]
            .iter()
            .map(|b| {
                b["rows"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .filter(|r| r["kind"] == "B")
                    .count()
            })
            .sum::<usize>()
        })
        .sum();
    assert_eq!(rows(&summary), 0);
    assert_eq!(rows(&full), budget_rows);
    for t in [&summary, &full] {
        assert_eq!(t.matches("  reduction ratio ").count(), 2);
        assert!(
            t.contains("u_c 1.530×10⁻³, ν_eff 2656.6, k 1.961, U 2.999×10⁻³"),
            "{t}"
        );
    }
    // The budget no longer buries Tables 1–2: the summary report of two runs (each with
    // its 5 identity lines) and Table 3 is about half of the full one.
    let (ls, lf) = (summary.lines().count(), full.lines().count());
    assert!(ls <= 80 && lf > ls + 50, "{ls} and {lf} lines");
}
