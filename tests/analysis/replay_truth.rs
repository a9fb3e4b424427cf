//! Replay end to end against the twin's truth: the twin writes a recording, replay reads
//! it back, and every point and every table must be what really happened, within a
//! bound derived from the twin's noise and drift, across presets, seeds, sample rates,
//! block sizes, clock errors and arrival jitter.
//!
//! # The bound on a point
//!
//! A point's displacement of role r is the mean of the r sensor over the capture window
//! minus the same mean at the run's first point. The twin's reading is
//! `standoff + displacement + drift_r · t + noise`, so once the stage has settled (the
//! window starts after the settle detection's dwell, when the 501/709 Hz ring with
//! ζ = 0.03 has decayed by more than e^-10) the error of point i against the truth's
//! `relative` value is
//!
//! - drift: `drift_r · (t_i − t_0)`, at most `|drift_r| · T` with `T` the run's
//!   duration and `drift_r` the rate the twin drew for that sensor (truth parameters);
//! - noise: the difference of two window means, SD
//!   `sqrt(σ² + q²/12) · sqrt(1/n_i + 1/n_0)` with σ = `sensors.noise_um` per sample,
//!   q = one ADC code in µm (80 V / 2^24 · 25 µm/V ≈ 1.2e-4 µm) and n the samples
//!   averaged; we allow 5 SD (a miss is a 6e-7 event per comparison);
//! - [`SLACK_UM`] for what is left of the ring and for rounding.
//!
//! With `sensors.drift_sd_um_per_s = 0` and at least ~10 kS/s this is below 0.005 µm,
//! which the tight tests assert outright.
//!
//! # The bound on a table
//!
//! The tables are computed from the same points by `analyze_run`, so the replayed
//! tables differ from the truth's tables (analyze_run on points built from the truth)
//! only through the point errors. With every input error at most ε_in and every error
//! of role j at most ε_j (the largest point bound of that role), first-order
//! perturbation of least squares gives the tolerances of [`TableTolerance`]; they are
//! multiplied by [`SECOND_ORDER`] for the neglected ε² terms.

use stagecal::align::CaptureConfig;
use stagecal::analysis::{self, t_975, ErrorStats, RunStats};
use stagecal::model::{Axis, Point, Role};
use stagecal::pipeline::replay::replay_file;
use stagecal::report::{InputSource, RunReport};
use stagecal::source::sim::{SimConfig, Truth, VOLTS_PER_COUNT};
use std::path::Path;

/// Residual ring and rounding, µm (the ring after the dwell is below 1e-6 µm; this
/// mostly absorbs the summation rounding of a mean of ~10^4 readings of ~200 µm).
const SLACK_UM: f64 = 1e-4;
/// Noise multiple allowed on a point.
const NOISE_SDS: f64 = 5.0;
/// Safety factor over the first-order table tolerances.
const SECOND_ORDER: f64 = 1.5;

struct Replayed {
    run: RunReport,
    truth: Truth,
}

fn replay_config(c: SimConfig) -> Replayed {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let (_, sim) = stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    let truth = sim.truth().clone();
    let run = replay_file(&path, &CaptureConfig::default(), &|_| {}).unwrap();
    Replayed { run, truth }
}

/// The truth's points as a report's points (relative to the first command's).
fn truth_points(t: &Truth) -> Vec<Point> {
    t.points
        .iter()
        .map(|p| Point {
            command_id: p.command_id,
            direction: p.direction,
            cycle: p.cycle,
            commanded_input_um: p.relative.commanded_input_um,
            input_um: p.relative.input_um,
            x_um: Some(p.relative.x_um),
            y_um: Some(p.relative.y_um),
            z_um: Some(p.relative.z_um),
            samples: 1,
            settle_s: 0.0,
            noise_sd_um: None,
        })
        .collect()
}

fn get(p: &Point, role: Role) -> f64 {
    p.get(role)
        .unwrap_or_else(|| panic!("point {} has no {role}", p.command_id))
}

/// Bound on each role (input, x, y, z) of point `i` (see the module docs).
fn point_bounds(truth: &Truth, run: &RunReport, i: usize) -> [f64; 4] {
    let s = &truth.config.sensors;
    let duration_s = truth.samples_per_channel as f64 / truth.parameters.true_sample_rate_hz;
    let q = VOLTS_PER_COUNT * s.um_per_volt;
    let sd = (s.noise_um * s.noise_um + q * q / 12.0).sqrt();
    let n0 = run.points[0].samples as f64;
    let ni = run.points[i].samples as f64;
    let noise = NOISE_SDS * sd * (1.0 / ni + 1.0 / n0).sqrt();
    Role::MEASURED.map(|role| {
        let ch = truth
            .config
            .daq
            .channels
            .iter()
            .position(|r| *r == role)
            .unwrap_or_else(|| panic!("no {role} channel"));
        let drift = truth.parameters.drift_um_per_s[&(ch as u32)].abs();
        drift * duration_s + noise + SLACK_UM
    })
}

/// (a) one point per command, in order, and no warnings; (b) every point within its
/// bound of the truth. Returns the largest bound of each role (ε of the tables).
fn check_points(r: &Replayed, name: &str) -> [f64; 4] {
    let (run, truth) = (&r.run, &r.truth);
    assert!(
        run.stats.warnings.is_empty(),
        "{name}: {:#?}",
        run.stats.warnings
    );
    assert_eq!(run.input_source, InputSource::Sensor);
    assert_eq!(
        run.points.len(),
        truth.points.len(),
        "{name}: one point per command"
    );
    let mut eps = [0.0f64; 4];
    let mut worst = 0.0f64;
    for (i, (p, t)) in run.points.iter().zip(&truth.points).enumerate() {
        assert_eq!(p.command_id, t.command_id, "{name}: point {i}");
        assert_eq!((p.direction, p.cycle), (t.direction, t.cycle), "{name}");
        assert!(
            (p.commanded_input_um - t.relative.commanded_input_um).abs() < 1e-9,
            "{name}: command {}",
            t.command_id
        );
        let bounds = point_bounds(truth, run, i);
        let truth_rel = [
            t.relative.input_um,
            t.relative.x_um,
            t.relative.y_um,
            t.relative.z_um,
        ];
        for (k, role) in Role::MEASURED.into_iter().enumerate() {
            let err = get(p, role) - truth_rel[k];
            worst = worst.max(err.abs() / bounds[k]);
            assert!(
                err.abs() <= bounds[k],
                "{name}: command {} {role}: replayed {} truth {} error {err:+.5} µm > bound {:.5} µm",
                t.command_id,
                get(p, role),
                truth_rel[k],
                bounds[k]
            );
            eps[k] = eps[k].max(bounds[k]);
        }
    }
    eprintln!(
        "{name}: {} points, worst error {:.2} of its bound, bounds (input, x, y, z) {:.4?} µm",
        run.points.len(),
        worst,
        eps
    );
    eps
}

/// First-order tolerances of the tables for point errors ε (see the module docs).
struct TableTolerance {
    slope: [f64; 3],
    intercept: f64,
    ci_half: f64,
    r_squared: f64,
    stroke_in: f64,
    stroke_out: f64,
    endpoint: f64,
    /// Largest change of one residual of each platform role.
    residual: [f64; 3],
}

fn tolerances(axis: Axis, truth: &[Point], eps: [f64; 4]) -> TableTolerance {
    let n = truth.len() as f64;
    let x: Vec<f64> = truth.iter().map(|p| p.input_um).collect();
    let xbar = x.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - xbar).powi(2)).sum();
    let ax: f64 = x.iter().map(|v| (v - xbar).abs()).sum();
    let max_dx = x.iter().map(|v| (v - xbar).abs()).fold(0.0, f64::max);
    let e_in = eps[0];
    let main = Role::PLATFORM
        .iter()
        .position(|r| *r == axis.role())
        .unwrap();
    let mut slope = [0.0; 3];
    let mut residual = [0.0; 3];
    let mut fits = [(0.0, 0.0, 0.0, 0.0); 3]; // (b, A_y, Syy, SSE)
    for (j, role) in Role::PLATFORM.into_iter().enumerate() {
        let y: Vec<f64> = truth.iter().map(|p| get(p, role)).collect();
        let ybar = y.iter().sum::<f64>() / n;
        let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - xbar) * (b - ybar)).sum();
        let b = sxy / sxx;
        let ay: f64 = y.iter().map(|v| (v - ybar).abs()).sum();
        let syy: f64 = y.iter().map(|v| (v - ybar).powi(2)).sum();
        let sse: f64 = x
            .iter()
            .zip(&y)
            .map(|(a, v)| ((v - ybar) - b * (a - xbar)).powi(2))
            .sum();
        let e_j = eps[j + 1];
        // b = Sxy/Sxx: δSxy ≤ ε_j·Σ|x−x̄| + ε_in·Σ|y−ȳ|, δSxx ≤ 2ε_in·Σ|x−x̄|.
        slope[j] = (e_j * ax + e_in * ay + 2.0 * b.abs() * e_in * ax) / sxx;
        // e_i = (y_i−ȳ) − b(x_i−x̄): each centred value moves by at most 2ε.
        residual[j] = 2.0 * e_j + 2.0 * b.abs() * e_in + slope[j] * max_dx;
        fits[j] = (b, ay, syy, sse);
    }
    let (b, ay, syy, sse) = fits[main];
    let e_out = eps[main + 1];
    let de = residual[main];
    // s_e = sqrt(SSE/(n−2)): ‖δe‖₂ ≤ sqrt(n)·max|δe_i|.
    let se = (sse / (n - 2.0)).max(0.0).sqrt();
    let dse = de * (n / (n - 2.0)).sqrt();
    let dsxx = 2.0 * e_in * ax + n * e_in * e_in;
    let t = t_975((n as u64).saturating_sub(2)).unwrap_or(0.0);
    let ci_half = t * (dse / sxx.sqrt() + se * dsxx / (2.0 * sxx.powf(1.5)));
    // SSE moves by ≤ 2·Σ|e_i|·δe + n·δe²; SST by ≤ 2·(2ε)·Σ|y−ȳ| + n·(2ε)².
    let sum_abs_e = (sse * n).sqrt(); // Cauchy–Schwarz bound on Σ|e_i|
    let dsse = 2.0 * sum_abs_e * de + n * de * de;
    let dsst = 4.0 * e_out * ay + 4.0 * n * e_out * e_out;
    let r_squared = dsse / syy + sse * dsst / (syy * syy);
    let stroke_in =
        x.iter().cloned().fold(f64::MIN, f64::max) - x.iter().cloned().fold(f64::MAX, f64::min);
    let y_main: Vec<f64> = truth.iter().map(|p| get(p, axis.role())).collect();
    let stroke_out = y_main.iter().cloned().fold(f64::MIN, f64::max)
        - y_main.iter().cloned().fold(f64::MAX, f64::min);
    let endpoint = (2.0 * e_out + (stroke_out / stroke_in) * 2.0 * e_in) / stroke_in;
    let k = SECOND_ORDER;
    TableTolerance {
        slope: slope.map(|v| v * k),
        intercept: k * (e_out + b.abs() * e_in + slope[main] * xbar.abs()),
        ci_half: k * ci_half,
        r_squared: k * r_squared,
        stroke_in: k * 2.0 * e_in,
        stroke_out: k * 2.0 * e_out,
        endpoint: k * endpoint,
        residual: residual.map(|v| v * k),
    }
}

fn close(name: &str, what: &str, got: Option<f64>, want: Option<f64>, tol: f64) {
    let (g, w) = (
        got.unwrap_or_else(|| panic!("{name}: {what} is null")),
        want.unwrap_or_else(|| panic!("{name}: truth {what} is null")),
    );
    assert!(
        (g - w).abs() <= tol,
        "{name}: {what}: replayed {g} truth {w} differ by {:.3e} > {tol:.3e}",
        (g - w).abs()
    );
}

/// (c) the tables of the replayed run equal those of the truth's points within the
/// tolerances derived from the point bounds.
fn check_tables(r: &Replayed, name: &str, eps: [f64; 4]) {
    let axis = r.run.axis;
    let tp = truth_points(&r.truth);
    let want: RunStats = analysis::analyze_run(axis, &tp);
    assert!(want.warnings.is_empty(), "{name}: {:?}", want.warnings);
    let got = &r.run.stats;
    let tol = tolerances(axis, &tp, eps);
    let main = Role::PLATFORM
        .iter()
        .position(|x| *x == axis.role())
        .unwrap();
    close(
        name,
        "ratio.slope",
        got.ratio.slope,
        want.ratio.slope,
        tol.slope[main],
    );
    close(
        name,
        "ratio.intercept_um",
        got.ratio.intercept_um,
        want.ratio.intercept_um,
        tol.intercept,
    );
    let (g, w) = (
        got.ratio.slope_ci95.unwrap(),
        want.ratio.slope_ci95.unwrap(),
    );
    for k in 0..2 {
        close(
            name,
            "ratio.slope_ci95",
            Some(g[k]),
            Some(w[k]),
            tol.slope[main] + tol.ci_half,
        );
    }
    close(
        name,
        "ratio.r_squared",
        got.ratio.r_squared,
        want.ratio.r_squared,
        tol.r_squared,
    );
    close(
        name,
        "ratio.endpoint",
        got.ratio.endpoint,
        want.ratio.endpoint,
        tol.endpoint,
    );
    close(
        name,
        "stroke_um.input",
        got.stroke_um.input,
        want.stroke_um.input,
        tol.stroke_in,
    );
    close(
        name,
        "stroke_um.output",
        got.stroke_um.output,
        want.stroke_um.output,
        tol.stroke_out,
    );
    let n = tp.len() as f64;
    for (j, role) in Role::PLATFORM.into_iter().enumerate() {
        let g: ErrorStats = *got.errors.get(role).unwrap();
        let w: ErrorStats = *want.errors.get(role).unwrap();
        let de = tol.residual[j];
        assert_eq!(g.n, w.n);
        // ‖δe‖₂ ≤ sqrt(n)·δe, so the SD (n − 1) moves by ≤ δe·sqrt(n/(n−1)).
        let dsd = de * (n / (n - 1.0)).sqrt();
        let what = |k: &str| format!("errors.{role}.{k}");
        close(name, &what("sd_um"), Some(g.sd_um), Some(w.sd_um), dsd);
        close(
            name,
            &what("se_um"),
            Some(g.se_um),
            Some(w.se_um),
            dsd / n.sqrt(),
        );
        close(name, &what("mean_um"), Some(g.mean_um), Some(w.mean_um), de);
        close(name, &what("min_um"), Some(g.min_um), Some(w.min_um), de);
        close(name, &what("max_um"), Some(g.max_um), Some(w.max_um), de);
        close(
            name,
            &what("range_um"),
            Some(g.range_um),
            Some(w.range_um),
            2.0 * de,
        );
    }
    // Cross-coupling 100·|b_j|/|b|: δ ≤ 100·(δb_j/|b| + |b_j|·δb/b²).
    let b = want.ratio.slope.unwrap().abs();
    for (role, pct) in &want.cross_coupling_percent {
        let j = Role::PLATFORM.iter().position(|x| x == role).unwrap();
        let bj = pct.unwrap() * b / 100.0;
        let t = 100.0 * (tol.slope[j] / b + bj * tol.slope[main] / (b * b));
        close(
            name,
            &format!("cross_coupling_percent.{role}"),
            got.cross_coupling_percent[role],
            *pct,
            t,
        );
    }
    // A resolution run: the mean absolute step moves by at most 2ε of the output.
    if analysis::is_resolution_run(&tp) {
        let want = analysis::analyze_resolution(axis, &tp).unwrap();
        let got = r.run.resolution.as_ref().expect("a resolution block");
        assert!((got.input_step_um - want.input_step_um).abs() < 1e-9);
        close(
            name,
            "resolution.output_step_um",
            Some(got.output_step_um),
            Some(want.output_step_um),
            SECOND_ORDER * 2.0 * eps[main + 1],
        );
        assert_eq!(got.n_steps, want.n_steps);
    }
}

fn config(preset: &str, seed: u64, rate: f64) -> SimConfig {
    let mut c = SimConfig::preset(preset).unwrap();
    c.seed = seed;
    c.daq.sample_rate_hz = rate;
    c
}

fn check(c: SimConfig, name: &str) -> Replayed {
    let r = replay_config(c);
    let eps = check_points(&r, name);
    check_tables(&r, name, eps);
    r
}

#[test]
fn paper_x_full_sweep_two_seeds_at_10240() {
    for seed in [1, 2] {
        check(
            config("paper-x", seed, 10_240.0),
            &format!("paper-x seed {seed}"),
        );
    }
}

#[test]
fn paper_y_full_sweep_at_2048_blocks_of_37_slow_clock_heavy_jitter() {
    let mut c = config("paper-y", 7, 2048.0);
    c.daq.block_size = 37;
    c.daq.clock_ppm = -500.0;
    c.daq.jitter_ms = 20.0;
    check(c, "paper-y 2048 S/s, blocks of 37, -500 ppm, jitter 20 ms");
}

#[test]
fn resolution_x_big_blocks_fast_clock_heavy_jitter() {
    for seed in [3, 8] {
        let mut c = config("paper-resolution-x", seed, 10_240.0);
        c.daq.block_size = 4096;
        c.daq.clock_ppm = 500.0;
        c.daq.jitter_ms = 20.0;
        check(
            c,
            &format!("paper-resolution-x seed {seed}, blocks of 4096, +500 ppm"),
        );
    }
}

/// Also the regression test of "capture window across the stick-slip release": in this
/// run (seed 5) command 1's 155 µm move creeps so slowly at its end that the dwell passed
/// 0.07 s before the knob was released, and the release's jump of the x output was
/// nearly cancelled by x's repeatability draw, so x stayed in its band while the input
/// jumped 1.5 µm inside the window: the point's input was 0.36 µm short. The aligner now
/// checks every channel's steadiness over the window and settles again.
#[test]
fn bidirectional_x_short_at_51200() {
    let mut c = config("bidirectional-x", 5, 51_200.0);
    c.program.sweep.count = 3;
    c.program.cycles = 2;
    c.daq.block_size = 4000;
    c.daq.clock_ppm = -500.0;
    let r = check(c, "bidirectional-x 3 targets x 2 cycles, 51200 S/s");
    assert_eq!(r.run.points.len(), 12);
}

#[test]
fn blocks_of_one_sample_short_program() {
    for (preset, seed) in [("paper-x", 11), ("bidirectional-x", 12)] {
        let mut c = config(preset, seed, 2048.0);
        c.program.sweep.count = 3;
        c.program.cycles = 1;
        c.daq.block_size = 1;
        c.daq.clock_ppm = 500.0;
        c.daq.jitter_ms = 20.0;
        check(c, &format!("{preset} blocks of 1"));
    }
}

/// Without drift the point bound is noise only: assert 0.005 µm outright.
#[test]
fn without_drift_points_are_within_5_nm() {
    let cases: [(&str, u64, f64, u32, f64); 4] = [
        ("paper-x", 21, 51_200.0, 4096, -500.0),
        ("paper-y", 22, 10_240.0, 37, 500.0),
        ("paper-resolution-x", 23, 10_240.0, 1024, 500.0),
        ("bidirectional-x", 24, 10_240.0, 1000, -500.0),
    ];
    for (preset, seed, rate, block, ppm) in cases {
        let mut c = config(preset, seed, rate);
        c.program.sweep.count = 5;
        c.program.cycles = 1;
        c.sensors.drift_sd_um_per_s = 0.0;
        c.daq.block_size = block;
        c.daq.clock_ppm = ppm;
        c.daq.jitter_ms = 20.0;
        let name = format!("{preset} without drift, {rate} S/s, blocks of {block}, {ppm} ppm");
        let r = check(c, &name);
        for (p, t) in r.run.points.iter().zip(&r.truth.points) {
            let d = [
                p.input_um - t.relative.input_um,
                p.x_um.unwrap() - t.relative.x_um,
                p.y_um.unwrap() - t.relative.y_um,
                p.z_um.unwrap() - t.relative.z_um,
            ];
            assert!(
                d.iter().all(|e| e.abs() < 0.005),
                "{name}: command {}: errors {d:?} µm",
                p.command_id
            );
        }
    }
}

/// (d) the shipped recordings come out at the paper's magnitudes.
#[test]
fn shipped_recordings_have_the_papers_magnitudes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = |name: &str| {
        replay_file(
            &root.join(format!("recordings/{name}.mcap")),
            &CaptureConfig::default(),
            &|_| {},
        )
        .unwrap()
    };
    // The paper: ratio 0.3126 (x) and 0.3206 (y), strokes 109.4 and 112.2 µm, and
    // positioning-error SDs of a few tenths of a micrometre (Tables 1-2).
    for (name, ratio, stroke) in [("paper-x", 0.3126, 109.4), ("paper-y", 0.3206, 112.2)] {
        let r = run(name);
        assert!(
            r.stats.warnings.is_empty(),
            "{name}: {:?}",
            r.stats.warnings
        );
        assert_eq!(r.points.len(), 32);
        let slope = r.stats.ratio.slope.unwrap();
        assert!((slope - ratio).abs() <= 0.002, "{name}: ratio {slope}");
        let out = r.stats.stroke_um.output.unwrap();
        assert!((out - stroke).abs() <= 1.0, "{name}: stroke {out}");
        for role in Role::PLATFORM {
            let sd = r.stats.errors.get(role).unwrap().sd_um;
            assert!(
                (0.1..=0.5).contains(&sd),
                "{name}: errors.{role}.sd_um {sd}"
            );
        }
    }
    // The resolution test: 0.5 µm input steps give ratio × 0.5 µm of output, detectable.
    let r = run("paper-resolution-x");
    let res = r.resolution.as_ref().expect("a resolution block");
    let slope = r.stats.ratio.slope.unwrap();
    assert!((res.input_step_um - 0.5).abs() < 1e-9);
    assert!(
        (res.output_step_um - slope * 0.5).abs() <= 0.03,
        "output step {} vs {}",
        res.output_step_um,
        slope * 0.5
    );
    assert!(res.detectable, "{res:?}");
}
