//! Truth tests that share no code with what they test (issue 18, item 3).
//!
//! `tests/analysis/replay_truth.rs` computes the expected tables with the project's own
//! `analyze_run`, so a formula error would appear on both sides. Here the tables are
//! computed by [`reference`], a few lines of textbook formulas written for this test
//! (mean; SD with n − 1; SE = SD/√n; ordinary least squares; R² = 1 − SSE/SST; the 95 %
//! CI `b ± t(0.975, n − 2)·s_e/√Sxx` with the t quantile from statrs directly; the
//! one-sample t test of the resolution run), and compared with what replay prints:
//!
//! 1. on replay's own points, to rounding (1e-9 relative): every table entry of the
//!    report is the textbook formula of its points;
//! 2. on the twin's truth points (what really happened), within a first-order bound
//!    worked out from the largest point error actually seen (see [`table_tolerance`]),
//!    after checking the points against the truth (5 nm without drift, the bound of
//!    `tests/analysis/replay_truth.rs`).
//!
//! Checked by mutation (each applied to src/analysis/moments.rs, then reverted): the
//! SD dividing by n, the SE dividing by √(n − 1), the slope CI using t(0.975, n − 1)
//! each fail (1) on every run here, and `tests/analysis/replay_truth.rs` misses the first and
//! the third. (2) alone catches the SD mutant on the 10- and 21-point runs; on the
//! 32-point runs its effect (1.6 % of the SD) is inside the truth tolerance.

use stagecal::align::CaptureConfig;
use stagecal::model::{Axis, Point, Role};
use stagecal::pipeline::replay::replay_file;
use stagecal::report::RunReport;
use stagecal::source::sim::{SimConfig, Truth};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The reference implementation: textbook formulas on plain slices, nothing from the
/// crate.
mod reference {
    use statrs::distribution::{ContinuousCDF, StudentsT};

    pub fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    /// Sample SD, n − 1 in the denominator.
    pub fn sd(v: &[f64]) -> f64 {
        let m = mean(v);
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    }

    pub fn t975(df: usize) -> f64 {
        StudentsT::new(0.0, 1.0, df as f64)
            .unwrap()
            .inverse_cdf(0.975)
    }

    /// Least squares of y on x.
    pub struct Fit {
        pub slope: f64,
        pub intercept: f64,
        pub r_squared: f64,
        /// Half-width of the 95 % CI of the slope.
        pub ci_half: f64,
        pub residuals: Vec<f64>,
    }

    pub fn ols(x: &[f64], y: &[f64]) -> Fit {
        let n = x.len();
        let (mx, my) = (mean(x), mean(y));
        let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
        let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let slope = sxy / sxx;
        let intercept = my - slope * mx;
        let residuals: Vec<f64> = x
            .iter()
            .zip(y)
            .map(|(a, b)| b - (intercept + slope * a))
            .collect();
        let sse: f64 = residuals.iter().map(|e| e * e).sum();
        let sst: f64 = y.iter().map(|b| (b - my) * (b - my)).sum();
        let s_e = (sse / (n - 2) as f64).sqrt();
        Fit {
            slope,
            intercept,
            r_squared: 1.0 - sse / sst,
            ci_half: t975(n - 2) * s_e / sxx.sqrt(),
            residuals,
        }
    }

    pub fn range(v: &[f64]) -> (f64, f64) {
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    }

    /// One role's error table: mean, SD, SE, min, max, range of the residuals.
    pub fn errors(e: &[f64]) -> [f64; 6] {
        let (lo, hi) = range(e);
        let s = sd(e);
        [mean(e), s, s / (e.len() as f64).sqrt(), lo, hi, hi - lo]
    }
}

/// The report's tables, by the reference formulas, for points given as (input, x, y, z).
struct Tables {
    slope: f64,
    intercept: f64,
    r_squared: f64,
    ci: [f64; 2],
    endpoint: f64,
    stroke_in: f64,
    stroke_out: f64,
    /// x, y, z: mean, sd, se, min, max, range.
    errors: [[f64; 6]; 3],
    /// 100·|b_j|/|b| for x, y, z (the main axis's entry unused).
    coupling: [f64; 3],
}

const PLATFORM: [Role; 3] = [Role::X, Role::Y, Role::Z];

fn main_slot(axis: Axis) -> usize {
    match axis {
        Axis::X => 0,
        Axis::Y => 1,
    }
}

fn tables(axis: Axis, pts: &[[f64; 4]]) -> Tables {
    let input: Vec<f64> = pts.iter().map(|p| p[0]).collect();
    let role = |j: usize| pts.iter().map(|p| p[j + 1]).collect::<Vec<f64>>();
    let fits: Vec<reference::Fit> = (0..3).map(|j| reference::ols(&input, &role(j))).collect();
    let m = main_slot(axis);
    let main = &fits[m];
    let (ilo, ihi) = reference::range(&input);
    let (olo, ohi) = reference::range(&role(m));
    Tables {
        slope: main.slope,
        intercept: main.intercept,
        r_squared: main.r_squared,
        ci: [main.slope - main.ci_half, main.slope + main.ci_half],
        endpoint: (ohi - olo) / (ihi - ilo),
        stroke_in: ihi - ilo,
        stroke_out: ohi - olo,
        errors: [0, 1, 2].map(|j| reference::errors(&fits[j].residuals)),
        coupling: [0, 1, 2].map(|j| 100.0 * fits[j].slope.abs() / main.slope.abs()),
    }
}

fn of_points(p: &[Point]) -> Vec<[f64; 4]> {
    p.iter()
        .map(|p| {
            [
                p.input_um,
                p.x_um.unwrap(),
                p.y_um.unwrap(),
                p.z_um.unwrap(),
            ]
        })
        .collect()
}

fn of_truth(t: &Truth) -> Vec<[f64; 4]> {
    t.points
        .iter()
        .map(|p| {
            let r = &p.relative;
            [r.input_um, r.x_um, r.y_um, r.z_um]
        })
        .collect()
}

/// The report's figures in the order of [`Tables::flat`], with their names.
fn report_figures(r: &RunReport) -> Vec<(String, f64)> {
    let s = &r.stats;
    let ci = s.ratio.slope_ci95.unwrap();
    let mut v = vec![
        ("ratio.slope".to_string(), s.ratio.slope.unwrap()),
        ("ratio.intercept_um".into(), s.ratio.intercept_um.unwrap()),
        ("ratio.r_squared".into(), s.ratio.r_squared.unwrap()),
        ("ratio.slope_ci95[0]".into(), ci[0]),
        ("ratio.slope_ci95[1]".into(), ci[1]),
        ("ratio.endpoint".into(), s.ratio.endpoint.unwrap()),
        ("stroke_um.input".into(), s.stroke_um.input.unwrap()),
        ("stroke_um.output".into(), s.stroke_um.output.unwrap()),
    ];
    for role in PLATFORM {
        let e = s.errors.get(role).unwrap();
        assert_eq!(e.n as usize, r.points.len(), "errors.{role}.n is points");
        for (k, x) in [
            ("mean_um", e.mean_um),
            ("sd_um", e.sd_um),
            ("se_um", e.se_um),
            ("min_um", e.min_um),
            ("max_um", e.max_um),
            ("range_um", e.range_um),
        ] {
            v.push((format!("errors.{role}.{k}"), x));
        }
    }
    let m = main_slot(r.axis);
    for (j, role) in PLATFORM.into_iter().enumerate() {
        if j != m {
            v.push((
                format!("cross_coupling_percent.{role}"),
                s.cross_coupling_percent[&role].unwrap(),
            ));
        }
    }
    v
}

impl Tables {
    fn flat(&self, axis: Axis) -> Vec<f64> {
        let mut v = vec![
            self.slope,
            self.intercept,
            self.r_squared,
            self.ci[0],
            self.ci[1],
            self.endpoint,
            self.stroke_in,
            self.stroke_out,
        ];
        for e in &self.errors {
            v.extend_from_slice(e);
        }
        let m = main_slot(axis);
        for (j, c) in self.coupling.iter().enumerate() {
            if j != m {
                v.push(*c);
            }
        }
        v
    }
}

/// First-order bounds of each figure of [`Tables::flat`] when every input moves by at
/// most `e_in` and every platform reading by at most `e_out` (the largest point errors
/// seen), for the truth tables `t` of points `pts`:
///
/// - slope b = Sxy/Sxx: δb ≤ (e_out·Σ|x−x̄| + e_in·Σ|y−ȳ| + 2|b|·e_in·Σ|x−x̄|)/Sxx;
/// - intercept ȳ − b·x̄: ≤ e_out + |b|·e_in + δb·|x̄|;
/// - a residual (y−ȳ) − b(x−x̄): ≤ δe = 2e_out + 2|b|e_in + δb·max|x−x̄|; so the
///   residual mean, min and max move by ≤ δe, the range by ≤ 2δe, the SD by
///   ≤ δe·√(n/(n−1)) (‖δe‖₂ ≤ √n·δe), the SE by that over √n;
/// - s_e = √(SSE/(n−2)) by ≤ δe·√(n/(n−2)); the CI half-width t·s_e/√Sxx by
///   ≤ t·(δs_e/√Sxx + s_e·δSxx/(2·Sxx^1.5)) with δSxx ≤ 2e_in·Σ|x−x̄| + n·e_in²;
/// - R² = 1 − SSE/SST: by ≤ δSSE/SST + SSE·δSST/SST² with δSSE ≤ 2√(n·SSE)·δe + n·δe²,
///   δSST ≤ 4e_out·Σ|y−ȳ| + 4n·e_out²;
/// - strokes by ≤ 2e, the endpoint by ≤ (2e_out + endpoint·2e_in)/stroke_in;
/// - coupling 100|b_j|/|b| by ≤ 100(δb_j/|b| + |b_j|δb/b²).
///
/// Each is doubled for the neglected second-order terms and rounding.
fn table_tolerance(axis: Axis, pts: &[[f64; 4]], t: &Tables, e_in: f64, e_out: f64) -> Vec<f64> {
    let n = pts.len() as f64;
    let x: Vec<f64> = pts.iter().map(|p| p[0]).collect();
    let mx = reference::mean(&x);
    let ax: f64 = x.iter().map(|v| (v - mx).abs()).sum();
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let max_dx = x.iter().map(|v| (v - mx).abs()).fold(0.0, f64::max);
    let slope_and_de = |j: usize| {
        let y: Vec<f64> = pts.iter().map(|p| p[j + 1]).collect();
        let my = reference::mean(&y);
        let ay: f64 = y.iter().map(|v| (v - my).abs()).sum();
        let b = reference::ols(&x, &y).slope;
        let db = (e_out * ax + e_in * ay + 2.0 * b.abs() * e_in * ax) / sxx;
        let de = 2.0 * e_out + 2.0 * b.abs() * e_in + db * max_dx;
        (
            b,
            db,
            de,
            ay,
            y.iter().map(|v| (v - my).powi(2)).sum::<f64>(),
        )
    };
    let m = main_slot(axis);
    let (b, db, de, ay, sst) = slope_and_de(m);
    let sse: f64 = reference::ols(&x, &pts.iter().map(|p| p[m + 1]).collect::<Vec<_>>())
        .residuals
        .iter()
        .map(|e| e * e)
        .sum();
    let s_e = (sse / (n - 2.0)).sqrt();
    let dse = de * (n / (n - 2.0)).sqrt();
    let dsxx = 2.0 * e_in * ax + n * e_in * e_in;
    let dci =
        reference::t975(pts.len() - 2) * (dse / sxx.sqrt() + s_e * dsxx / (2.0 * sxx.powf(1.5)));
    let dsse = 2.0 * (n * sse).sqrt() * de + n * de * de;
    let dsst = 4.0 * e_out * ay + 4.0 * n * e_out * e_out;
    let mut v = vec![
        db,
        e_out + b.abs() * e_in + db * mx.abs(),
        dsse / sst + sse * dsst / (sst * sst),
        db + dci,
        db + dci,
        (2.0 * e_out + t.endpoint * 2.0 * e_in) / t.stroke_in,
        2.0 * e_in,
        2.0 * e_out,
    ];
    let slopes = [0, 1, 2].map(|j| {
        let (bj, dbj, dej, _, _) = slope_and_de(j);
        let dsd = dej * (n / (n - 1.0)).sqrt();
        v.extend_from_slice(&[dej, dsd, dsd / n.sqrt(), dej, dej, 2.0 * dej]);
        (bj, dbj)
    });
    for (j, (bj, dbj)) in slopes.iter().enumerate() {
        if j != m {
            v.push(100.0 * (dbj / b.abs() + bj.abs() * db / (b * b)));
        }
    }
    v.iter().map(|x| 2.0 * x).collect()
}

fn replay(c: SimConfig) -> (RunReport, Truth) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let (_, sim) = stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    let truth = sim.truth().clone();
    let run = replay_file(&path, &CaptureConfig::default(), &|_| {}).unwrap();
    (run, truth)
}

/// A twin run without sensor drift (so a point is within 5 nm of the truth).
fn config(preset: &str, seed: u64, rate: f64, targets: Option<u32>) -> SimConfig {
    let mut c = SimConfig::preset(preset).unwrap();
    c.seed = seed;
    c.daq.sample_rate_hz = rate;
    c.sensors.drift_sd_um_per_s = 0.0;
    if let Some(n) = targets {
        c.program.sweep.count = n;
        c.program.cycles = 1;
    }
    c
}

fn check(name: &str, c: SimConfig) -> (RunReport, Truth) {
    let (run, truth) = replay(c);
    assert!(
        run.stats.warnings.is_empty(),
        "{name}: {:?}",
        run.stats.warnings
    );
    let got = report_figures(&run);
    // (1) The report's tables are the textbook formulas of its own points.
    let own = tables(run.axis, &of_points(&run.points)).flat(run.axis);
    assert_eq!(own.len(), got.len());
    for ((what, g), w) in got.iter().zip(&own) {
        let tol = 1e-9 * w.abs().max(1e-3);
        assert!(
            (g - w).abs() <= tol,
            "{name}: {what}: report {g}, reference formula {w} (differ by {:.3e})",
            (g - w).abs()
        );
    }
    // (2) Against the truth. The points first: the twin's noise only (no drift), within
    // 5 nm as derived in tests/analysis/replay_truth.rs.
    let truth_pts = of_truth(&truth);
    let pts = of_points(&run.points);
    assert_eq!(pts.len(), truth_pts.len(), "{name}: one point per command");
    let (mut e_in, mut e_out) = (0.0f64, 0.0f64);
    for (i, (p, t)) in pts.iter().zip(&truth_pts).enumerate() {
        for k in 0..4 {
            let e = (p[k] - t[k]).abs();
            assert!(
                e < 0.005,
                "{name}: point {i} slot {k}: {} vs truth {}",
                p[k],
                t[k]
            );
            if k == 0 {
                e_in = e_in.max(e);
            } else {
                e_out = e_out.max(e);
            }
        }
    }
    let want_t = tables(run.axis, &truth_pts);
    let want = want_t.flat(run.axis);
    let tol = table_tolerance(run.axis, &truth_pts, &want_t, e_in, e_out);
    for (((what, g), w), tol) in got.iter().zip(&want).zip(&tol) {
        assert!(
            (g - w).abs() <= *tol,
            "{name}: {what}: replayed {g}, truth {w}: differ by {:.3e} > {tol:.3e}",
            (g - w).abs()
        );
    }
    eprintln!(
        "{name}: {} points, largest point errors input {e_in:.2e} µm, platform {e_out:.2e} µm",
        pts.len()
    );
    (run, truth)
}

#[test]
fn paper_x_tables_match_the_reference_formulas_and_the_truth() {
    check("paper-x seed 1", config("paper-x", 1, 10_240.0, None));
}

#[test]
fn paper_y_tables_match_the_reference_formulas_and_the_truth() {
    check("paper-y seed 7", config("paper-y", 7, 10_240.0, None));
}

#[test]
fn bidirectional_tables_match_the_reference_formulas_and_the_truth() {
    check(
        "bidirectional-x seed 24",
        config("bidirectional-x", 24, 10_240.0, Some(5)),
    );
}

#[test]
fn the_resolution_block_is_the_textbook_t_test_of_its_points() {
    let (run, truth) = check(
        "paper-resolution-x seed 3",
        config("paper-resolution-x", 3, 10_240.0, None),
    );
    let res = run.resolution.as_ref().expect("a resolution block");
    // Reference: the n steps of the x output, signed and absolute; the mean commanded
    // step; t = |mean signed| / (SD/√n) against t(0.975, n − 1) from statrs.
    let x: Vec<f64> = run.points.iter().map(|p| p.x_um.unwrap()).collect();
    let signed: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let abs: Vec<f64> = signed.iter().map(|s| s.abs()).collect();
    let n = signed.len();
    let cmd: Vec<f64> = run
        .points
        .windows(2)
        .map(|w| w[1].commanded_input_um - w[0].commanded_input_um)
        .collect();
    assert_eq!(res.n_steps as usize, n);
    assert!((res.input_step_um - reference::mean(&cmd)).abs() < 1e-12);
    assert!((res.output_step_um - reference::mean(&abs)).abs() < 1e-12);
    assert!((res.output_step_sd_um.unwrap() - reference::sd(&abs)).abs() < 1e-12);
    let t = reference::mean(&signed).abs() / (reference::sd(&signed) / (n as f64).sqrt());
    let crit = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .unwrap()
        .inverse_cdf(0.975);
    assert_eq!(res.detectable, t > crit, "t = {t}, critical {crit}");
    // And against the truth: the truth's mean absolute step, within 2 × the largest
    // output error of a point (each step is a difference of two points).
    let tx: Vec<f64> = truth.points.iter().map(|p| p.relative.x_um).collect();
    let tabs: Vec<f64> = tx.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    assert!((res.output_step_um - reference::mean(&tabs)).abs() <= 2.0 * 0.005);
}
