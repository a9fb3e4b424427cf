//! Positioning resolution from a run of small, equal input steps (the paper's 0.157 µm
//! of output for 0.5 µm input steps).
//!
//! A resolution run is recognised by [`is_resolution_run`] and summarised by
//! [`analyze_resolution`]: the mean commanded step, the mean absolute output step and
//! its spread, the pooled sensor noise, and whether the output step is distinguishable
//! from zero at the 95 % level.

use super::moments::{t_975, Moments};
use super::undefined::{Nulls, Undefined};
use crate::model::{Axis, Point, Role, RoleSd};
use serde::{Deserialize, Serialize};

/// Largest commanded step of a resolution run, µm (in absolute value).
pub const RESOLUTION_MAX_STEP_UM: f64 = 2.0;
/// Fewest steps (successive point pairs) of a resolution run.
pub const RESOLUTION_MIN_STEPS: usize = 3;
/// Relative tolerance within which successive commanded steps count as equal.
pub const RESOLUTION_STEP_REL_TOL: f64 = 1e-6;

/// The resolution of one axis, from a run of small equal steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resolution {
    /// Mean commanded step: the mean of the successive differences of
    /// `commanded_input_um`, µm (signed; negative for a run that steps down).
    pub input_step_um: f64,
    /// Mean of the absolute successive differences of the axis-under-test output, µm.
    pub output_step_um: f64,
    /// Sample SD (n − 1) of those absolute steps, µm; `None` with one step.
    pub output_step_sd_um: Option<f64>,
    /// Pooled within-window noise of the axis-under-test sensor,
    /// `sqrt(mean_i noise_sd_i²)` (equal weights: every window holds about the same
    /// number of samples), µm; `None` unless every point carries it.
    pub noise_sd_um: Option<f64>,
    /// Number of steps (points − 1).
    pub n_steps: u64,
    /// Whether the mean *signed* output step differs from zero at the 95 % level
    /// (one-sample t test, `|mean| / (sd / sqrt(n)) > t(0.975, n − 1)` over the n signed
    /// steps). Signed, because a stage that only jitters has non-zero absolute steps but
    /// goes nowhere. With zero spread it is `mean != 0`; with a single step it cannot be
    /// tested and is `false`, with a warning.
    pub detectable: bool,
    /// The reason for every `None` above (and for an untestable `detectable`).
    pub warnings: Vec<String>,
}

/// Whether `points` form a resolution run: at least [`RESOLUTION_MIN_STEPS`] steps, the
/// first commanded step is non-zero with `|step| ≤` [`RESOLUTION_MAX_STEP_UM`], and every
/// successive step of `commanded_input_um` equals the first within
/// [`RESOLUTION_STEP_REL_TOL`] relative (so a run stepping down counts too; a sweep
/// that reverses does not).
pub fn is_resolution_run(points: &[Point]) -> bool {
    if points.len() < RESOLUTION_MIN_STEPS + 1 {
        return false;
    }
    let step0 = points[1].commanded_input_um - points[0].commanded_input_um;
    if !(step0.is_finite() && step0 != 0.0 && step0.abs() <= RESOLUTION_MAX_STEP_UM) {
        return false;
    }
    points.windows(2).all(|w| {
        let step = w[1].commanded_input_um - w[0].commanded_input_um;
        (step - step0).abs() <= RESOLUTION_STEP_REL_TOL * step0.abs()
    })
}

/// The noise SD of `role` in a point's window.
fn noise_of(sd: &RoleSd, role: Role) -> Option<f64> {
    match role {
        Role::Input => sd.input,
        Role::X => sd.x,
        Role::Y => sd.y,
        Role::Z => sd.z,
        Role::Aux => None,
    }
}

/// Summarises a resolution run of `axis` (points in capture order). It does not check
/// [`is_resolution_run`]: the caller decides which runs to treat so.
///
/// Errors when there is no step at all: fewer than 2 points, a point without a finite
/// axis-under-test output, or a non-finite commanded input.
pub fn analyze_resolution(axis: Axis, points: &[Point]) -> Result<Resolution, Undefined> {
    let n = points.len();
    let role = axis.role();
    if n < 2 {
        return Err(Undefined::TooFewPoints { n, need: 2 });
    }
    let outputs: Vec<f64> = points
        .iter()
        .filter_map(|p| p.get(role).filter(|v| v.is_finite()))
        .collect();
    if outputs.len() < n {
        let missing = n - outputs.len();
        return Err(Undefined::Missing { role, missing, n });
    }
    let (mut input, mut signed, mut abs) = (Moments::new(), Moments::new(), Moments::new());
    for (p, o) in points.windows(2).zip(outputs.windows(2)) {
        input.push(p[1].commanded_input_um - p[0].commanded_input_um);
        let step = o[1] - o[0];
        signed.push(step);
        abs.push(step.abs());
    }
    let input_step_um = input.mean().ok_or(Undefined::NotFinite)?;
    let output_step_um = abs.mean().ok_or(Undefined::NotFinite)?;

    let mut nulls = Nulls::default();
    let one_step = || Undefined::TooFewPoints { n, need: 3 };
    let sd = abs.sd().ok_or_else(one_step);
    let output_step_sd_um = nulls.take("output_step_sd_um", sd);

    let noise: Moments = points
        .iter()
        .filter_map(|p| p.noise_sd_um.as_ref().and_then(|sd| noise_of(sd, role)))
        .filter(|s| s.is_finite())
        .map(|s| s * s)
        .collect();
    let noise = if noise.n() as usize == n {
        noise.mean().map(f64::sqrt).ok_or(Undefined::NotFinite)
    } else {
        Err(Undefined::MissingNoise {
            role,
            missing: n - noise.n() as usize,
            n,
        })
    };
    let noise_sd_um = nulls.take("noise_sd_um", noise);

    let test = match (signed.mean(), signed.sd()) {
        (Some(mean), Some(0.0)) => Ok(mean != 0.0),
        (Some(mean), Some(_)) => signed
            .se()
            .zip(t_975(signed.n() - 1))
            .map(|(se, t)| mean.abs() / se > t)
            .ok_or(Undefined::NotFinite),
        (Some(_), None) => Err(one_step()),
        (None, _) => Err(Undefined::NotFinite),
    };
    let detectable = nulls.take("detectable", test).unwrap_or(false);

    Ok(Resolution {
        input_step_um,
        output_step_um,
        output_step_sd_um,
        noise_sd_um,
        n_steps: signed.n(),
        detectable,
        warnings: nulls.into_warnings(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Direction;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9
    }

    /// Points at `commanded` with x outputs `x` and x noise `noise`.
    fn run(commanded: &[f64], x: &[f64], noise: &[Option<f64>]) -> Vec<Point> {
        commanded
            .iter()
            .zip(x)
            .zip(noise)
            .enumerate()
            .map(|(i, ((&c, &x), &nx))| Point {
                command_id: i as u64,
                direction: Direction::Up,
                cycle: 0,
                commanded_input_um: c,
                input_um: c,
                x_um: Some(x),
                y_um: Some(0.0),
                z_um: None,
                samples: 5120,
                settle_s: 0.2,
                noise_sd_um: Some(RoleSd {
                    x: nx,
                    ..RoleSd::default()
                }),
            })
            .collect()
    }

    const HALF: [f64; 5] = [0.0, 0.5, 1.0, 1.5, 2.0];

    #[test]
    fn paper_like_half_micron_steps() {
        // Output steps 0.16, 0.15, 0.165, 0.153: mean = 0.628/4 = 0.157 (the paper's).
        // Deviations 0.003, −0.007, 0.008, −0.004 → SS = (9+49+64+16)e-6 = 138e-6,
        // sd = sqrt(138e-6/3) = sqrt(4.6e-5) = 0.006782330…, se = sd/2 = 0.003391165…,
        // t = 0.157/0.003391165 = 46.30 > t(0.975, 3) = 3.182 → detectable.
        // Noise: sqrt((4·0.03² + 0.04²)/5) = sqrt(0.0052/5) = sqrt(0.00104) = 0.032249031…
        let x = [0.0, 0.16, 0.31, 0.475, 0.628];
        let noise = [Some(0.03), Some(0.03), Some(0.04), Some(0.03), Some(0.03)];
        let pts = run(&HALF, &x, &noise);
        assert!(is_resolution_run(&pts));
        let r = analyze_resolution(Axis::X, &pts).unwrap();
        assert!(close(r.input_step_um, 0.5));
        assert!(close(r.output_step_um, 0.157));
        assert!(close(
            r.output_step_sd_um.unwrap(),
            0.006_782_329_983_125_268
        ));
        assert!(close(r.noise_sd_um.unwrap(), 0.032_249_030_993_194_2));
        assert_eq!(r.n_steps, 4);
        assert!(r.detectable);
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    }

    #[test]
    fn jitter_is_not_detectable() {
        // Signed steps 0.1, −0.1, 0.1, −0.1: mean 0 → t = 0, not detectable, although
        // the mean absolute step is 0.1 (with sd 0).
        let x = [0.0, 0.1, 0.0, 0.1, 0.0];
        let r = analyze_resolution(Axis::X, &run(&HALF, &x, &[None; 5])).unwrap();
        assert!(close(r.output_step_um, 0.1));
        assert!(close(r.output_step_sd_um.unwrap(), 0.0));
        assert!(!r.detectable);
        assert_eq!(r.noise_sd_um, None);
        assert_eq!(
            r.warnings,
            vec!["noise_sd_um: noise_sd_um.x missing or not finite at 5 of 5 points".to_string()]
        );
    }

    #[test]
    fn small_mean_step_in_noise_is_not_detectable() {
        // Signed steps 0.01, 0.03, −0.01, 0.01: mean 0.01; deviations 0, 0.02, −0.02, 0
        // → SS = 0.0008, sd = sqrt(0.0008/3) = 0.016329932, se = 0.008164966,
        // t = 0.01/0.008164966 = 1.2247 < 3.182 → not detectable.
        // Absolute steps 0.01, 0.03, 0.01, 0.01: mean 0.015.
        let x = [0.0, 0.01, 0.04, 0.03, 0.04];
        let r = analyze_resolution(Axis::X, &run(&HALF, &x, &[Some(0.0); 5])).unwrap();
        assert!(close(r.output_step_um, 0.015));
        assert!(!r.detectable);
        assert_eq!(r.noise_sd_um, Some(0.0));
    }

    #[test]
    fn equal_steps_without_spread_are_detectable() {
        // Steps exactly 0.25 each (binary fractions): sd 0, mean 0.25 ≠ 0.
        let x = [0.0, 0.25, 0.5, 0.75, 1.0];
        let r = analyze_resolution(Axis::X, &run(&HALF, &x, &[Some(0.01); 5])).unwrap();
        assert_eq!(r.output_step_sd_um, Some(0.0));
        assert!(r.detectable);
    }

    #[test]
    fn one_step_and_no_step() {
        let r =
            analyze_resolution(Axis::X, &run(&HALF[..2], &[0.0, 0.2], &[Some(0.01); 2])).unwrap();
        assert!(close(r.output_step_um, 0.2));
        assert_eq!(r.output_step_sd_um, None);
        assert!(!r.detectable);
        assert_eq!(
            r.warnings,
            vec!["output_step_sd_um, detectable: 2 points, need at least 3".to_string()]
        );
        assert_eq!(
            analyze_resolution(Axis::X, &run(&HALF[..1], &[0.0], &[None])),
            Err(Undefined::TooFewPoints { n: 1, need: 2 })
        );
        // A y run without y output on one point.
        let mut pts = run(&HALF, &[0.0; 5], &[None; 5]);
        pts[3].y_um = None;
        assert_eq!(
            analyze_resolution(Axis::Y, &pts),
            Err(Undefined::Missing {
                role: Role::Y,
                missing: 1,
                n: 5
            })
        );
    }

    #[test]
    fn detector() {
        let x = [0.0; 5];
        let none = [None; 5];
        assert!(is_resolution_run(&run(&HALF, &x, &none)));
        // Down steps of 0.5.
        let down = [2.0, 1.5, 1.0, 0.5, 0.0];
        assert!(is_resolution_run(&run(&down, &x, &none)));
        // Steps of exactly 2 µm are allowed; 2.5 µm are not.
        assert!(is_resolution_run(&run(&[0.0, 2.0, 4.0, 6.0], &x, &none)));
        assert!(!is_resolution_run(&run(&[0.0, 2.5, 5.0, 7.5], &x, &none)));
        // Only 2 steps.
        assert!(!is_resolution_run(&run(&HALF[..3], &x, &none)));
        // Unequal steps (0.5, 0.5, 0.6, 0.5), and a reversal.
        assert!(!is_resolution_run(&run(
            &[0.0, 0.5, 1.0, 1.6, 2.1],
            &x,
            &none
        )));
        assert!(!is_resolution_run(&run(
            &[0.0, 0.5, 1.0, 0.5, 0.0],
            &x,
            &none
        )));
        // Zero steps.
        assert!(!is_resolution_run(&run(&[1.0; 5], &x, &none)));
        // Equal within 1e-6 relative: 0.5 ± 1e-8 passes.
        assert!(is_resolution_run(&run(
            &[0.0, 0.5, 1.0 + 1e-8, 1.5, 2.0],
            &x,
            &none
        )));
        // The tolerance is relative to the first step: 1e-6 · 0.5 = 5e-7 µm. A step off
        // by 4e-7 passes, one off by 1e-6 does not (1e-6 / 0.5 = 2e-6 would let it).
        let off = |d: f64| run(&[0.0, 0.5, 1.0, 1.5 + d, 2.0 + d], &x, &none);
        assert!(is_resolution_run(&off(4e-7)));
        assert!(!is_resolution_run(&off(1e-6)));
        // With 0.25 µm steps the tolerance is 2.5e-7: 2e-7 passes, 3e-7 does not.
        let quarter = |d: f64| run(&[0.0, 0.25, 0.5, 0.75 + d, 1.0 + d], &x, &none);
        assert!(is_resolution_run(&quarter(2e-7)));
        assert!(!is_resolution_run(&quarter(3e-7)));
    }

    #[test]
    fn missing_noise_is_counted() {
        // Noise on 3 of 5 points: 5 − 3 = 2 missing (not 5 + 3, nor the 5 of 5 of a run
        // without any).
        let noise = [Some(0.03), None, Some(0.03), Some(f64::NAN), Some(0.03)];
        let r =
            analyze_resolution(Axis::X, &run(&HALF, &[0.0, 0.2, 0.4, 0.6, 0.8], &noise)).unwrap();
        assert_eq!(r.noise_sd_um, None);
        assert_eq!(
            r.warnings,
            vec!["noise_sd_um: noise_sd_um.x missing or not finite at 2 of 5 points".to_string()]
        );
    }

    #[test]
    fn missing_outputs_are_counted() {
        // Two of five points without x: 5 − 3 = 2 missing (not 5 / 3).
        let mut pts = run(&HALF, &[0.0; 5], &[None; 5]);
        pts[1].x_um = None;
        pts[4].x_um = Some(f64::NAN);
        assert_eq!(
            analyze_resolution(Axis::X, &pts),
            Err(Undefined::Missing {
                role: Role::X,
                missing: 2,
                n: 5
            })
        );
    }

    #[test]
    fn serializes_without_nan() {
        let r = analyze_resolution(Axis::X, &run(&HALF[..2], &[0.0, 0.2], &[None; 2])).unwrap();
        let json = serde_json::to_string(&r).unwrap();
        let back: Resolution = serde_json::from_str(&json).unwrap();
        assert_eq!(back, r);
    }
}
