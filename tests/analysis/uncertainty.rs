//! The GUM budget end to end: `replay` of the shipped recordings carries an
//! `uncertainty` object whose type-A row is the regression's standard error, the JSON
//! validates against the report schema, the text and Markdown show it; the twin's
//! instrument errors move the measured ratio by exactly the drawn scale errors (and
//! nothing when off); `stagecal bench coverage` runs and prints its lines (a smoke
//! test: no probabilistic assertion).

use serde_json::Value;
use stagecal::align::{Aligner, CaptureConfig, Captured, Output};
use stagecal::analysis::t_975;
use stagecal::analysis::uncertainty::Kind;
use stagecal::model::Axis;
use stagecal::pipeline::replay::replay;
use stagecal::report::Report;
use stagecal::run::analyse;
use stagecal::source::sim::instruments::InstrumentErrors;
use stagecal::source::sim::{SimConfig, Simulation};
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn replay_files(names: &[&str]) -> Report {
    let paths: Vec<PathBuf> = names
        .iter()
        .map(|n| root().join("recordings").join(n))
        .collect();
    replay(&paths, &CaptureConfig::default(), 0, &|_| {}).unwrap()
}

fn schema_errors(v: &Value) -> Vec<String> {
    let text = std::fs::read_to_string(root().join("schemas/report.schema.json")).unwrap();
    let schema: Value = serde_json::from_str(&text).unwrap();
    let validator = jsonschema::draft202012::new(&schema).unwrap();
    validator
        .iter_errors(v)
        .map(|e| format!("at {}: {e}", e.instance_path))
        .collect()
}

#[test]
fn replay_of_paper_x_carries_a_budget_whose_type_a_row_is_the_regression_se() {
    let report = replay_files(&["paper-x.mcap"]);
    let run = &report.runs[0];
    let n = run.points.len() as u64;
    let ci = run.stats.ratio.slope_ci95.unwrap();
    let se = (ci[1] - ci[0]) / 2.0 / t_975(n - 2).unwrap();
    let u = run.uncertainty.as_ref().expect("an uncertainty object");
    let b = u.ratio.as_ref().expect("a ratio budget");
    assert_eq!(b.value, run.stats.ratio.slope.unwrap());
    let a = &b.rows[0];
    assert_eq!(a.kind, Kind::A);
    assert!(
        (a.standard_uncertainty - se).abs() <= 1e-12 * se,
        "type A {} vs SE {se}",
        a.standard_uncertainty
    );
    assert_eq!(a.dof, Some((n - 2) as f64));
    // Exactly one type A row; every other is type B with infinite dof.
    assert!(b.rows[1..]
        .iter()
        .all(|r| r.kind == Kind::B && r.dof.is_none()));
    // U covers at least the type A part, at the same coverage factor.
    assert!(b.combined >= a.contribution);
    assert!(b.expanded >= b.coverage_factor * a.contribution);
    assert!(b.expanded > (ci[1] - ci[0]) / 2.0 * 0.9);
    assert_eq!(b.interval, [b.value - b.expanded, b.value + b.expanded]);
    // u_c is the root-sum-square of the rows.
    let rss = b
        .rows
        .iter()
        .map(|r| r.contribution.powi(2))
        .sum::<f64>()
        .sqrt();
    assert!((b.combined - rss).abs() <= 1e-15);
    let so = u.stroke_um.output.as_ref().unwrap();
    assert_eq!(Some(so.value), run.stats.stroke_um.output);
    assert!(u.stroke_um.input.is_some());

    // The JSON validates, and has the object where the schema says.
    let v: Value = serde_json::to_value(&report).unwrap();
    let errs = schema_errors(&v);
    assert!(errs.is_empty(), "{}", errs.join("\n"));
    assert!(v["runs"][0]["uncertainty"]["ratio"]["rows"].is_array());
    let text = stagecal::report::text::render_with(&report, stagecal::report::budget::Detail::Full);
    assert!(text.contains("Uncertainty budget (GUM"), "{text}");
    assert!(text.contains("regression: SE of the slope"), "{text}");
    // The default text shows each budget's result line, not its rows.
    let text = stagecal::report::text::render(&report);
    assert!(text.contains("  reduction ratio 0.3"), "{text}");
    assert!(!text.contains("regression: SE of the slope"), "{text}");
    let md = stagecal::report::markdown::render(&report);
    assert!(md.contains("**Uncertainty budget**"), "{md}");
    assert!(md.contains("| Quantity | Type | Distribution |"), "{md}");
}

#[test]
fn a_report_with_x_and_y_runs_has_a_workspace_budget() {
    let report = replay_files(&["paper-x.mcap", "paper-y.mcap"]);
    let w = report.workspace_um.unwrap();
    let b = report
        .workspace_uncertainty
        .as_ref()
        .expect("workspace budget");
    assert!((b.value - w.area_um2).abs() <= 1e-9 * w.area_um2);
    let sx = report.runs[0].uncertainty.as_ref().unwrap();
    let sx = sx.stroke_um.output.as_ref().unwrap();
    // Row 0: the x stroke's u_c times ∂A/∂S_x = S_y.
    assert_eq!(b.rows[0].standard_uncertainty, sx.combined);
    assert!((b.rows[0].contribution - w.y * sx.combined).abs() <= 1e-9);
    let errs = schema_errors(&serde_json::to_value(&report).unwrap());
    assert!(errs.is_empty(), "{}", errs.join("\n"));
    assert!(stagecal::report::text::render(&report).contains("workspace area"));
}

/// The twin run through the aligner: the run report and the drawn errors (by channel).
fn measure(c: SimConfig) -> (stagecal::report::RunReport, Value) {
    let sim = Simulation::new(c).unwrap();
    let truth = serde_json::to_value(sim.truth()).unwrap();
    let session = sim.session().clone();
    let mut aligner = Aligner::new(session.clone(), CaptureConfig::default());
    let mut points: Vec<Captured> = Vec::new();
    let mut take = |o: Vec<Output>| {
        points.extend(o.into_iter().filter_map(|x| match x {
            Output::Point(p) => Some(p),
            Output::Event(_) => None,
        }))
    };
    for frame in sim {
        take(aligner.push_frame(frame));
    }
    take(aligner.finish());
    let run = analyse("twin", &session, &points, Vec::new(), &Default::default());
    (run, truth["parameters"]["instrument_errors"].clone())
}

#[test]
fn the_twins_instrument_errors_scale_the_ratio_by_the_drawn_errors() {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.daq.sample_rate_hz = 2048.0;
    c.program.sweep.count = 10;
    c.seed = 11;
    let (off, drawn_off) = measure(c.clone());
    assert!(drawn_off.is_null(), "no draw when off: {drawn_off}");
    // Linearity left out so that each sensor's reading is a pure scale of the
    // displacement: b_on / b_off = k_x / k_in, k = (1 + ε)(1 + g) cos θ (the offset
    // cancels in relative readings). Same seed: every other draw is the same.
    c.instruments = InstrumentErrors {
        enabled: true,
        sensitivity_tolerance: 0.01,
        linearity_fs: 0.0,
        gain_accuracy: 0.002,
        offset_accuracy_v: 0.001,
        max_angle_deg: 3.0,
    };
    let (on, drawn) = measure(c);
    let k = |ch: &str| {
        let d = &drawn[ch];
        let f = |key: &str| d[key].as_f64().unwrap();
        (1.0 + f("sensitivity")) * (1.0 + f("gain")) * f("angle_deg").to_radians().cos()
    };
    // Channels: ai0 input, ai1 x.
    let want = k("1") / k("0");
    let got = on.stats.ratio.slope.unwrap() / off.stats.ratio.slope.unwrap();
    assert!((want - 1.0).abs() > 1e-4, "the draw moved nothing: {want}");
    assert!(
        (got - want).abs() < 2e-5,
        "ratio moved by {got}, the drawn errors say {want}"
    );
    assert_eq!(on.axis, Axis::X);
}

#[test]
fn bench_coverage_runs_and_prints_its_lines() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["bench", "coverage", "--runs", "3", "--preset", "paper-y"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.starts_with("bench coverage: preset paper-y, 2048 S/s, 3 runs"));
    assert_eq!(
        stdout
            .matches("regression 95 % CI contains the true ratio: ")
            .count(),
        2,
        "{stdout}"
    );
    assert_eq!(
        stdout.matches("GUM expanded interval").count(),
        2,
        "{stdout}"
    );
    assert_eq!(stdout.matches("/3 = ").count(), 4, "{stdout}");
    assert!(stdout.contains("instrument errors on"), "{stdout}");
}

#[test]
fn rebudget_with_other_figures_changes_only_the_type_b_rows() {
    let mut report = replay_files(&["paper-x.mcap", "paper-y.mcap"]);
    let before = report.clone();
    // The embedded figures again: the same budgets, to the bit.
    let embedded = stagecal::analysis::instruments::default_instruments();
    stagecal::run::budget::rebudget(&mut report, &embedded, stagecal::run::budget::EMBEDDED);
    assert_eq!(report, before);
    // No sensitivity tolerance: those rows contribute 0, u_c drops, type A stays.
    let fig =
        stagecal::analysis::instruments::from_toml_str("[ecl202]\nsensitivity_tolerance = 0.0\n")
            .unwrap();
    stagecal::run::budget::rebudget(&mut report, &fig, "other.toml");
    let (a, b) = (
        before.runs[0].uncertainty.as_ref().unwrap(),
        report.runs[0].uncertainty.as_ref().unwrap(),
    );
    let (ra, rb) = (a.ratio.as_ref().unwrap(), b.ratio.as_ref().unwrap());
    assert_eq!(ra.rows[0], rb.rows[0]);
    assert!(rb.combined < ra.combined);
    assert!(rb
        .rows
        .iter()
        .filter(|r| r.quantity.contains("sensitivity_tolerance"))
        .all(|r| r.contribution == 0.0));
    assert_eq!(b.inputs.instruments, "other.toml");
    let (wa, wb) = (
        before.workspace_uncertainty.as_ref().unwrap(),
        report.workspace_uncertainty.as_ref().unwrap(),
    );
    assert!(wb.combined < wa.combined);
}

#[test]
fn replay_instruments_flag_uses_the_file_and_refuses_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("cert.toml");
    std::fs::write(&good, "[usb4432]\ngain_accuracy = 0.0005\n").unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[ecl202]\nsensitivity_tolerance = -0.002\n").unwrap();
    let rec = root().join("recordings/paper-x.mcap");
    let run = |file: &Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .arg("replay")
            .arg(&rec)
            .arg("--instruments")
            .arg(file)
            .args(["--budget", "full"])
            .output()
            .unwrap()
    };
    let out = run(&good);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains(&format!(
            "Uncertainty budget (GUM; instruments: {})",
            good.display()
        )),
        "{stdout}"
    );
    assert!(
        stdout.contains(" 500.0×10⁻⁶ "),
        "the file's gain figure: {stdout}"
    );
    let out = run(&bad);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bad.toml"), "{stderr}");
    assert!(stderr.contains("ecl202.sensitivity_tolerance"), "{stderr}");
}

/// `report --instruments`: the period's runs are budgeted with the file's figures, a run
/// taken from the store as well as one replayed now, and the store keeps the run as
/// analyzed (a report without the flag is the embedded budget again); a bad file is
/// refused (exit 2, naming the file and the key) before anything is replayed, stored
/// or written.
#[test]
fn report_instruments_flag_budgets_every_run_and_refuses_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let recs = dir.path().join("recordings");
    std::fs::create_dir_all(&recs).unwrap();
    // Copied now, so modified within `--since 24h`.
    std::fs::copy(
        root().join("recordings/paper-x.mcap"),
        recs.join("paper-x.mcap"),
    )
    .unwrap();
    let good = dir.path().join("cert.toml");
    std::fs::write(&good, "[usb4432]\ngain_accuracy = 0.0005\n").unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[ecl202]\nsensitivity_tolerance = -0.002\n").unwrap();
    let data = dir.path().join("var");
    let report = |out: &str, instruments: Option<&Path>| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"));
        c.arg("report")
            .args(["--since", "24h", "--format", "json"])
            .arg("--recordings")
            .arg(&recs)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(dir.path().join(out));
        if let Some(f) = instruments {
            c.arg("--instruments").arg(f);
        }
        c.output().unwrap()
    };
    // The run's budget, and the figure of its gain row, in the report written to `out`.
    let budget = |out: &str| -> (String, f64, String) {
        let day = std::fs::read_dir(dir.path().join(out))
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(day.join("report.json")).unwrap())
                .unwrap();
        let u = &v["runs"][0]["uncertainty"];
        let gain = u["ratio"]["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["quantity"] == "output channel gain (usb4432.gain_accuracy)")
            .unwrap()["value"]
            .as_f64()
            .unwrap();
        let source = v["nightly"]["recordings"][0]["source"].to_string();
        (u["inputs"]["instruments"].to_string(), gain, source)
    };
    let embedded_gain = stagecal::analysis::instruments::default_instruments()
        .usb4432
        .gain_accuracy;
    assert_ne!(embedded_gain, 0.0005);

    // A bad file first: refused before the replay, so nothing is stored or written.
    let o = report("bad", Some(&bad));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bad.toml"), "{stderr}");
    assert!(stderr.contains("ecl202.sensitivity_tolerance"), "{stderr}");
    assert!(!dir.path().join("bad").exists());
    assert!(!data.exists(), "nothing stored");

    // Replayed now, with the file.
    let o = report("a", Some(&good));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (src, gain, from) = budget("a");
    assert_eq!(src, format!("{:?}", good.display().to_string()));
    assert_eq!(gain, 0.0005);
    assert_eq!(from, "\"analyzed\"");
    // From the store, without the file: the embedded budget (the store kept the run as
    // analyzed, not as budgeted for one report).
    let o = report("b", None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (src, gain, from) = budget("b");
    assert_eq!(
        src,
        format!("{:?}", stagecal::run::budget::EMBEDDED.to_string())
    );
    assert_eq!(gain, embedded_gain);
    assert_eq!(from, "\"store\"");
    // From the store, with the file: budgeted with it too.
    let o = report("c", Some(&good));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, gain, from) = budget("c");
    assert_eq!(gain, 0.0005);
    assert_eq!(from, "\"store\"");
}
