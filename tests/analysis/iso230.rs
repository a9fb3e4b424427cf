//! ISO 230-2 and VDI/VDE 3441 in the run report (issue 15, parts 1 and 2), end to end:
//!
//! - an `iso230-x` and an `iso230-y` twin run, replayed: the report's `iso230_2` is
//!   (1) the textbook formulas of its own points to rounding, and (2) the same
//!   formulas on the twin's truth points (what really happened) within a bound
//!   propagated from the largest point deviation error actually seen (see
//!   [`Tolerance`]);
//! - `paper-x` (one direction) has no `iso230_2` and no warning about it;
//! - a bidirectional run that lacks approaches gets a warning naming the target;
//! - the JSON validates against `schemas/report.schema.json` (and a broken object
//!   does not); text, Markdown and CSV carry the tables and the axis figures.
//!
//! The hand-computed cases are in `src/analysis/{iso230,vdi3441,positioning}.rs`.
//! No published worked example is reproduced: the ISO 230-2 annex example and the
//! VDI/VDE 3441 text were not available, and numbers not derived here are not cited.

use serde_json::Value;
use stagecal::align::CaptureConfig;
use stagecal::model::{Axis, Direction, Role};
use stagecal::pipeline::replay::replay_file;
use stagecal::report::{Report, RunReport};
use stagecal::source::sim::{SimConfig, Truth};
use std::path::Path;

/// The reference: textbook ISO 230-2 / VDI 3441 on plain (target, direction,
/// deviation) triples, nothing from the crate's statistics.
mod reference {
    use std::collections::BTreeMap;

    pub fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    /// Sample SD, n − 1.
    pub fn sd(v: &[f64]) -> f64 {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    }

    /// OLS slope of y on x.
    pub fn slope(x: &[f64], y: &[f64]) -> f64 {
        let (mx, my) = (mean(x), mean(y));
        let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
        sxy / sxx
    }

    /// Per target (in increasing order): (target, up deviations, down deviations).
    pub fn group(points: &[(f64, bool, f64)]) -> Vec<(f64, Vec<f64>, Vec<f64>)> {
        // Targets are exact repeats of the same commanded angle: key on nanometres.
        let mut m: BTreeMap<i64, (f64, Vec<f64>, Vec<f64>)> = BTreeMap::new();
        for &(t, up, d) in points {
            let e = m
                .entry((t * 1000.0).round() as i64)
                .or_insert((t, vec![], vec![]));
            if up {
                e.1.push(d)
            } else {
                e.2.push(d)
            }
        }
        m.into_values().collect()
    }

    fn it(v: &[f64]) -> std::iter::Copied<std::slice::Iter<'_, f64>> {
        v.iter().copied()
    }

    /// The figures, in the order of [`super::FIGURES`].
    pub fn figures(points: &[(f64, bool, f64)]) -> Vec<f64> {
        let g = group(points);
        let mu: Vec<f64> = g.iter().map(|t| mean(&t.1)).collect();
        let md: Vec<f64> = g.iter().map(|t| mean(&t.2)).collect();
        let su: Vec<f64> = g.iter().map(|t| sd(&t.1)).collect();
        let sdn: Vec<f64> = g.iter().map(|t| sd(&t.2)).collect();
        let m = g.len();
        let i = 0..m;
        let max = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::MIN, f64::max);
        let min = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::MAX, f64::min);
        let b: Vec<f64> = i.clone().map(|k| mu[k] - md[k]).collect();
        let xb: Vec<f64> = i.clone().map(|k| (mu[k] + md[k]) / 2.0).collect();
        let r: Vec<f64> = i
            .clone()
            .map(|k| {
                (2.0 * su[k] + 2.0 * sdn[k] + b[k].abs())
                    .max(4.0 * su[k])
                    .max(4.0 * sdn[k])
            })
            .collect();
        let ps: Vec<f64> = i.clone().map(|k| 3.0 * (su[k] + sdn[k])).collect();
        let half: Vec<f64> = i.clone().map(|k| (b[k].abs() + ps[k]) / 2.0).collect();
        let both = |a: &[f64], c: &[f64]| a.iter().chain(c).copied().collect::<Vec<f64>>();
        let hu: Vec<f64> = i.clone().map(|k| mu[k] + 2.0 * su[k]).collect();
        let lu: Vec<f64> = i.clone().map(|k| mu[k] - 2.0 * su[k]).collect();
        let hd: Vec<f64> = i.clone().map(|k| md[k] + 2.0 * sdn[k]).collect();
        let ld: Vec<f64> = i.clone().map(|k| md[k] - 2.0 * sdn[k]).collect();
        vec![
            max(&mut b.iter().map(|x| x.abs())),
            mean(&b),
            max(&mut su.iter().map(|s| 4.0 * s)),
            max(&mut sdn.iter().map(|s| 4.0 * s)),
            max(&mut it(&r)),
            max(&mut it(&mu)) - min(&mut it(&mu)),
            max(&mut it(&md)) - min(&mut it(&md)),
            max(&mut it(&both(&mu, &md))) - min(&mut it(&both(&mu, &md))),
            max(&mut it(&xb)) - min(&mut it(&xb)),
            max(&mut it(&hu)) - min(&mut it(&lu)),
            max(&mut it(&hd)) - min(&mut it(&ld)),
            max(&mut it(&both(&hu, &hd))) - min(&mut it(&both(&lu, &ld))),
            max(&mut it(&ps)),
            max(&mut b.iter().map(|x| x.abs())),
            b.iter().map(|x| x.abs()).sum::<f64>() / m as f64,
            max(&mut it(&xb)) - min(&mut it(&xb)),
            max(&mut i.clone().map(|k| xb[k] + half[k]))
                - min(&mut i.clone().map(|k| xb[k] - half[k])),
        ]
    }
}

/// Name and propagation factor of each figure, in the order of
/// `reference::figures`. If every deviation moves by at most δ, a mean moves by at
/// most δ and a sample SD by at most sqrt(n/(n−1))·δ (the SD is a seminorm:
/// |s(a) − s(b)| ≤ s(a − b) ≤ sqrt(Σδ²/(n−1))), 1.118·δ at n = 5. So B_i, E, M move
/// by ≤ 2δ; 4s by ≤ 4.47δ; R_i = 2s↑ + 2s↓ + |B_i| by ≤ 6.47δ; A = max(x̄ + 2s) −
/// min(x̄ − 2s) by ≤ 2(1 + 2.236)δ = 6.47δ; Ps = 3(s↑ + s↓) by ≤ 6.71δ; U, Ū, Pa by
/// ≤ 2δ; P = max(x̄ + (|U| + Ps)/2) − min(…) by ≤ 2(δ + (2δ + 6.71δ)/2) = 10.71δ.
const FIGURES: [(&str, f64); 17] = [
    ("B", 2.0),
    ("B̄", 2.0),
    ("R↑", 4.48),
    ("R↓", 4.48),
    ("R", 6.48),
    ("E↑", 2.0),
    ("E↓", 2.0),
    ("E", 2.0),
    ("M", 2.0),
    ("A↑", 6.48),
    ("A↓", 6.48),
    ("A", 6.48),
    ("Ps", 6.71),
    ("U", 2.0),
    ("Ū", 2.0),
    ("Pa", 2.0),
    ("P", 10.72),
];

fn report_figures(run: &RunReport) -> Vec<f64> {
    let p = run.iso230_2.as_ref().expect("an iso230_2 object");
    let (s, v) = (&p.iso, &p.vdi3441);
    vec![
        s.reversal_um,
        s.mean_reversal_um,
        s.repeatability_up_um,
        s.repeatability_down_um,
        s.repeatability_um,
        s.systematic_up_um,
        s.systematic_down_um,
        s.systematic_um,
        s.mean_bidirectional_um,
        s.accuracy_up_um,
        s.accuracy_down_um,
        s.accuracy_um,
        v.positional_scatter_um,
        v.reversal_span_um,
        v.mean_reversal_span_um,
        v.positional_deviation_um,
        v.positional_uncertainty_um,
    ]
}

/// A twin run of `preset` without sensor drift (a replayed point is then within 5 nm
/// of the truth, tests/analysis/replay_truth.rs), replayed.
fn replay(preset: &str, seed: u64, rate: f64) -> (RunReport, Truth) {
    let mut c = SimConfig::preset(preset).unwrap();
    c.seed = seed;
    c.daq.sample_rate_hz = rate;
    c.sensors.drift_sd_um_per_s = 0.0;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let (_, sim) = stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    let truth = sim.truth().clone();
    let run = replay_file(&path, &CaptureConfig::default(), &|_| {}).unwrap();
    (run, truth)
}

fn check_against_truth(preset: &str, seed: u64, axis: Axis) -> RunReport {
    let (run, truth) = replay(preset, seed, 4096.0);
    assert!(run.stats.warnings.is_empty(), "{:?}", run.stats.warnings);
    assert_eq!(run.axis, axis);
    let p = run.iso230_2.as_ref().expect("iso230_2 present");
    let role = axis.role();
    assert_eq!(p.output, role);
    assert_eq!(p.reference, stagecal::analysis::Reference::LsSlope);
    assert_eq!(Some(p.ratio), run.stats.ratio.slope);
    assert_eq!(p.cycles, 5);
    assert_eq!(p.iso.targets.len(), 11);
    assert!(p.iso.targets.iter().all(|t| t.n_up == 5 && t.n_down == 5));

    // (1) The report's figures are the reference formulas of its own points and ratio.
    let own: Vec<(f64, bool, f64)> = run
        .points
        .iter()
        .map(|q| {
            (
                q.commanded_input_um,
                q.direction == Direction::Up,
                q.get(role).unwrap() - p.ratio * q.commanded_input_um,
            )
        })
        .collect();
    let got = report_figures(&run);
    let want = reference::figures(&own);
    for ((name, _), (g, w)) in FIGURES.iter().zip(got.iter().zip(&want)) {
        assert!(
            (g - w).abs() <= 1e-9,
            "{preset} {name}: report {g}, formula {w}"
        );
    }

    // (2) Against the truth: the twin's settled displacements, relative to the first
    // command, with the truth's own least-squares ratio.
    assert_eq!(truth.points.len(), run.points.len());
    let out = |t: &stagecal::source::sim::TruthPoint| match axis {
        Axis::X => t.relative.x_um,
        Axis::Y => t.relative.y_um,
    };
    let tin: Vec<f64> = truth.points.iter().map(|t| t.relative.input_um).collect();
    let tout: Vec<f64> = truth.points.iter().map(out).collect();
    let ratio_t = reference::slope(&tin, &tout);
    let truth_dev: Vec<(f64, bool, f64)> = truth
        .points
        .iter()
        .map(|t| {
            let c = t.relative.commanded_input_um;
            (c, t.direction == Direction::Up, out(t) - ratio_t * c)
        })
        .collect();
    // δ: the largest deviation error of a point. Bound: e_out = 5 nm of output per
    // point plus the slope's error times the largest input (310 µm), where
    // |Δb| ≤ (e_out + |b|·e_in)·Σ|x − x̄|/Sxx and, for these targets, Σ|x − x̄|/Sxx ≈
    // 80 µm / 8000 µm² = 0.01 /µm: |Δb| ≤ 6.6 nm × 0.01 /µm = 6.6e-5, i.e. 0.02 µm
    // at 310 µm; δ ≤ 0.005 + 0.02 < 0.03 µm.
    let delta = own
        .iter()
        .zip(&truth_dev)
        .map(|(a, b)| {
            assert!((a.0 - b.0).abs() < 1e-9, "same commanded input");
            (a.2 - b.2).abs()
        })
        .fold(0.0, f64::max);
    assert!(delta < 0.03, "{preset}: deviation error {delta} um");
    let want_t = reference::figures(&truth_dev);
    for ((name, k), (g, w)) in FIGURES.iter().zip(got.iter().zip(&want_t)) {
        let tol = k * delta + 1e-9;
        assert!(
            (g - w).abs() <= tol,
            "{preset} {name}: replayed {g}, truth {w}: differ by {:.3e} > {tol:.3e}",
            (g - w).abs()
        );
    }
    eprintln!(
        "{preset}: delta {delta:.2e} um; B {:.4} R {:.4} E {:.4} A {:.4} P {:.4} (truth B {:.4} R {:.4} E {:.4} A {:.4} P {:.4})",
        got[0], got[4], got[7], got[11], got[16], want_t[0], want_t[4], want_t[7], want_t[11], want_t[16]
    );
    run
}

fn validate(v: &Value) -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("schemas/report.schema.json")).unwrap(),
    )
    .unwrap();
    let validator = jsonschema::draft202012::new(&schema).unwrap();
    validator
        .iter_errors(v)
        .map(|e| format!("at {}: {e}", e.instance_path))
        .collect()
}

#[test]
fn iso230_x_figures_are_the_formulas_of_the_points_and_match_the_truth() {
    let run = check_against_truth("iso230-x", 41, Axis::X);
    let report = stagecal::run::assemble(vec![run], vec![], false);

    // JSON: round-trips, validates; a broken object does not.
    let text = serde_json::to_string(&report).unwrap();
    let back: Report = serde_json::from_str(&text).unwrap();
    assert_eq!(back, report);
    let mut v: Value = serde_json::from_str(&text).unwrap();
    let errs = validate(&v);
    assert!(errs.is_empty(), "{}", errs.join("\n"));
    let iso = &v["runs"][0]["iso230_2"];
    assert_eq!(iso["reference"], "ls_slope");
    assert_eq!(iso["targets"].as_array().unwrap().len(), 11);
    assert!(iso["vdi3441"]["positional_uncertainty_um"].is_number());
    v["runs"][0]["iso230_2"]
        .as_object_mut()
        .unwrap()
        .remove("vdi3441");
    assert!(!validate(&v).is_empty(), "the schema requires vdi3441");
    v["runs"][0]["iso230_2"]["reference"] = "guess".into();
    assert!(!validate(&v).is_empty(), "the schema names the references");

    // Text: a row per target and direction, then the axis figures with the symbols.
    let t = stagecal::report::text::render(&report);
    assert!(t.contains("ISO 230-2 positioning (deviation = x - "), "{t}");
    let rows = t
        .lines()
        .filter(|l| l.contains("   5 ") && (l.contains('↑') || l.contains('↓')))
        .count();
    assert_eq!(rows, 22, "{t}");
    for sym in [
        "E↑ = ", "E = ", "M = ", "B = ", "R↓ = ", "A = ", "Ps = ", "P = ",
    ] {
        assert!(t.contains(sym), "{sym} missing in\n{t}");
    }
    // Markdown: the three tables.
    let md = stagecal::report::markdown::render(&report);
    assert!(md.contains("**ISO 230-2 positioning.**"));
    assert!(md.contains("| A | bidirectional accuracy |"));
    assert!(md.contains("| P | VDI/VDE 3441 positional uncertainty |"));
    // Every table row of the figures has exactly 3 cells (no stray `|` in a name).
    for l in md
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains("VDI/VDE 3441"))
    {
        assert_eq!(l.matches('|').count(), 4, "{l}");
    }
    // The nightly page's figure: drawn, accessible, its description with the numbers.
    let f = stagecal::nightly::plot::iso230(&report.runs[0], "fig-0-c").unwrap();
    let svg = f.svg.as_ref().unwrap();
    assert!(svg.contains("<title id=\"fig-0-c-title\">"), "{svg}");
    assert!(
        f.desc.contains("at 11 targets") && f.desc.contains("5 cycles"),
        "{}",
        f.desc
    );
    // Four dashed bands, two mean lines: at least 6 polylines beside the zero line.
    assert!(svg.matches("<polyline").count() >= 7, "{svg}");
    // The legend sits in headroom above every line of the data (the means and their
    // ±2s bands, drawn in the two directions' colours), so it covers none of them:
    // from the SVG's own coordinates (y grows downwards).
    let (boxes, points) = svg_geometry(svg, &["#0072B2", "#E69F00"]);
    let legend = boxes
        .iter()
        .rfind(|r| r.2 > 40.0 && r.3 > 20.0 && r.2 < 400.0)
        .copied()
        .expect("the legend's box");
    let top = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert!(points.len() > 20, "{} data points", points.len());
    assert!(
        legend.1 + legend.3 < top,
        "the legend {legend:?} reaches below the top of the data at y = {top}"
    );
    // CSV: 22 direction rows and 17 figure rows, 16 columns each.
    let csv = stagecal::report::csv::iso230(&report).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 22 + 17);
    assert!(lines.iter().all(|l| l.split(',').count() == 16), "{csv}");
    assert!(lines.iter().any(|l| l.contains(",VDI_P,")));
}

#[test]
fn iso230_y_is_evaluated_on_the_y_output() {
    let run = check_against_truth("iso230-y", 42, Axis::Y);
    assert_eq!(run.iso230_2.unwrap().output, Role::Y);
}

#[test]
fn a_one_direction_run_has_no_iso230_2_and_no_warning_about_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = replay_file(
        &root.join("recordings/paper-x.mcap"),
        &CaptureConfig::default(),
        &|_| {},
    )
    .unwrap();
    assert!(run.iso230_2.is_none());
    assert!(!run.stats.warnings.iter().any(|w| w.contains("iso230")));
    let report = stagecal::run::assemble(vec![run], vec![], false);
    let v = serde_json::to_value(&report).unwrap();
    assert!(v["runs"][0].get("iso230_2").is_none(), "omitted, not null");
    assert!(stagecal::report::csv::iso230(&report).is_none());
    assert!(stagecal::nightly::plot::iso230(&report.runs[0], "f").is_none());
    assert!(!stagecal::report::text::render(&report).contains("ISO 230-2"));
}

#[test]
fn a_bidirectional_run_short_of_approaches_is_warned_by_target() {
    // A bidirectional-x run of 3 targets × 2 cycles, then the 2nd cycle's down
    // approach of the top target removed: that target has 1 down approach.
    let mut c = SimConfig::preset("bidirectional-x").unwrap();
    c.program.sweep.count = 3;
    c.program.cycles = 2;
    c.daq.sample_rate_hz = 2048.0;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    let run = replay_file(&path, &CaptureConfig::default(), &|_| {}).unwrap();
    assert!(run.iso230_2.is_some(), "{:?}", run.stats.warnings);
    let top = run
        .points
        .iter()
        .map(|p| p.commanded_input_um)
        .fold(f64::MIN, f64::max);
    let points: Vec<_> = run
        .points
        .iter()
        .filter(|p| {
            !(p.cycle == 1 && p.direction == Direction::Down && p.commanded_input_um == top)
        })
        .cloned()
        .collect();
    let mut stats = run.stats.clone();
    let got = stagecal::run::iso::evaluate(run.axis, &points, &mut stats);
    assert!(got.is_none());
    let w = stats.warnings.last().unwrap();
    assert_eq!(
        w,
        &format!(
            "iso230_2 not computed: target {top} um, direction down: 1 approaches, need at least 2"
        )
    );
}

#[test]
fn the_cli_states_the_reference_and_writes_the_csv_file() {
    let mut c = SimConfig::preset("bidirectional-x").unwrap();
    c.program.sweep.count = 3;
    c.program.cycles = 2;
    c.daq.sample_rate_hz = 2048.0;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bi.mcap");
    stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    let run = |extra: &[&str]| -> Value {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .arg("replay")
            .arg(&path)
            .args(["--format", "json"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let ls = run(&[]);
    let iso = &ls["runs"][0]["iso230_2"];
    assert_eq!(iso["reference"], "ls_slope");
    assert_eq!(iso["ratio"], ls["runs"][0]["ratio"]["slope"]);
    let nominal = run(&["--iso-reference", "nominal"]);
    let iso_n = &nominal["runs"][0]["iso230_2"];
    assert_eq!(iso_n["reference"], "nominal");
    // The nominal ratio is Table 3's analytical row (the stage description).
    let analytical = nominal["table3"]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == "analytical")
        .unwrap()["ratio"]
        .as_f64()
        .unwrap();
    assert_eq!(iso_n["ratio"].as_f64().unwrap(), analytical);
    // A different ratio gives different deviations: the scale error shows in E.
    assert_ne!(iso_n["systematic_um"], iso["systematic_um"]);
    assert!(validate(&nominal).is_empty());

    let csv = dir.path().join("out.csv");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .arg("replay")
        .arg(&path)
        .args(["--format", "csv", "--out"])
        .arg(&csv)
        .status()
        .unwrap();
    assert!(st.success());
    let iso_csv = std::fs::read_to_string(dir.path().join("out-iso230.csv")).unwrap();
    // 3 targets × 2 directions + 17 figures, after the header.
    assert_eq!(iso_csv.lines().count(), 1 + 6 + 17);
    assert!(iso_csv.starts_with("recording,axis,output,reference,ratio,target_input_um,"));
}

#[test]
fn the_nightly_page_shows_the_iso_tables_and_figure() {
    use chrono::{Local, NaiveDate, NaiveTime};
    use stagecal::nightly::period::local_at;
    use stagecal::nightly::{generate, NightlyOptions, Period};
    let night = NaiveDate::from_ymd_opt(2026, 12, 13).unwrap();
    let at = |h| local_at(&Local, night, NaiveTime::from_hms_opt(h, 10, 0).unwrap());
    let dir = tempfile::tempdir().unwrap();
    let recs = dir.path().join("recordings");
    std::fs::create_dir_all(&recs).unwrap();
    let mut c = SimConfig::preset("bidirectional-x").unwrap();
    c.program.sweep.count = 3;
    c.program.cycles = 2;
    c.daq.sample_rate_hz = 2048.0;
    let path = recs.join("bi.mcap");
    stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    let f = std::fs::File::options().write(true).open(&path).unwrap();
    f.set_modified(std::time::SystemTime::from(at(1))).unwrap();
    let o = NightlyOptions::new(
        Period::day(&Local, night),
        &recs,
        dir.path().join("var"),
        dir.path().join("out"),
    );
    generate(&o, None, &at(9)).unwrap();
    let page = std::fs::read_to_string(dir.path().join("out/2026-12-13/index.html")).unwrap();
    assert!(page.contains("ISO 230-2 positioning."), "the tables");
    assert!(page.contains("VDI/VDE 3441 positional uncertainty"));
    assert!(
        page.contains("<strong>Figure 1c.</strong>"),
        "the figure's caption"
    );
    assert!(page.contains("id=\"fig-1-c\""), "the figure");
}

/// The `<rect>` boxes (x, y, width, height) of a plotters SVG, and the vertices of its
/// `<polyline>`s and `<line>`s drawn in one of the `strokes` colours.
type Boxes = Vec<(f64, f64, f64, f64)>;

fn svg_geometry(svg: &str, strokes: &[&str]) -> (Boxes, Vec<(f64, f64)>) {
    let attr = |tag: &str, name: &str| -> Option<f64> {
        let k = format!(" {name}=\"");
        let i = tag.find(&k)? + k.len();
        tag[i..].split('"').next()?.parse().ok()
    };
    let mut boxes = Vec::new();
    let mut points = Vec::new();
    for tag in svg.split('<').map(|t| t.split('>').next().unwrap_or("")) {
        if tag.starts_with("rect ") {
            if let (Some(x), Some(y), Some(w), Some(h)) = (
                attr(tag, "x"),
                attr(tag, "y"),
                attr(tag, "width"),
                attr(tag, "height"),
            ) {
                boxes.push((x, y, w, h));
            }
        } else if !strokes
            .iter()
            .any(|c| tag.contains(&format!("stroke=\"{c}\"")))
        {
            continue;
        } else if tag.starts_with("polyline ") {
            if let Some(i) = tag.find(" points=\"") {
                let list = tag[i + 9..].split('"').next().unwrap_or("");
                for p in list.split_whitespace() {
                    if let Some((x, y)) = p.split_once(',') {
                        if let (Ok(x), Ok(y)) = (x.parse(), y.parse()) {
                            points.push((x, y));
                        }
                    }
                }
            }
        } else if tag.starts_with("line ") {
            for (a, b) in [("x1", "y1"), ("x2", "y2")] {
                if let (Some(x), Some(y)) = (attr(tag, a), attr(tag, b)) {
                    points.push((x, y));
                }
            }
        }
    }
    (boxes, points)
}
