//! The statistics of one calibration run: reduction ratio, strokes, positioning errors
//! (the paper's Tables 1–2) and cross-coupling, with the keys of report JSON v1
//! (`recording-format.md` section 3).
//!
//! A role's displacement is analyzed only when every point of the run has a finite
//! value for it; otherwise everything that depends on it is `null` and the reason is in
//! `warnings` (so `n` is the same number of points for every statistic of a run).

use super::moments::{Moments, Regression};
use super::undefined::{finite_or, Nulls, Undefined};
use crate::model::{Axis, Point, Role};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The statistics of one run: the part of a report's `runs[]` entry that analysis
/// computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStats {
    /// The reduction ratio: least squares of the axis-under-test output on `input_um`.
    pub ratio: Ratio,
    /// Input and output strokes, µm.
    pub stroke_um: Strokes,
    /// Residuals of each platform axis against its own least-squares line on `input_um`.
    pub errors: Errors,
    /// For each off axis (y and z for an x run, x and z for a y run):
    /// `100 · |slope of j on input_um| / |ratio.slope|`.
    pub cross_coupling_percent: BTreeMap<Role, Option<f64>>,
    /// One sentence per reason for the `null`s above, naming the keys it concerns.
    pub warnings: Vec<String>,
}

/// `ratio` of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ratio {
    /// OLS slope of the output on `input_um` (the reduction ratio).
    pub slope: Option<f64>,
    /// `slope ± t(0.975, n−2) · s_e / sqrt(Sxx)`, as `[lo, hi]`.
    pub slope_ci95: Option<[f64; 2]>,
    /// OLS intercept, µm.
    pub intercept_um: Option<f64>,
    /// `1 − SSE/SST`.
    pub r_squared: Option<f64>,
    /// `stroke_um.output / stroke_um.input`.
    pub endpoint: Option<f64>,
}

/// `stroke_um` of a run: max − min over the points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Strokes {
    /// Of `input_um`.
    pub input: Option<f64>,
    /// Of the axis-under-test output.
    pub output: Option<f64>,
}

/// `errors` of a run: one entry per platform role, `null` when it cannot be computed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Errors {
    /// Residuals of `x_um`.
    pub x: Option<ErrorStats>,
    /// Residuals of `y_um`.
    pub y: Option<ErrorStats>,
    /// Residuals of `z_um`.
    pub z: Option<ErrorStats>,
}

impl Errors {
    /// The entry of a platform role (`None` for `Input` and `Aux`).
    pub fn get(&self, role: Role) -> Option<&ErrorStats> {
        match role {
            Role::X => self.x.as_ref(),
            Role::Y => self.y.as_ref(),
            Role::Z => self.z.as_ref(),
            Role::Input | Role::Aux => None,
        }
    }
}

/// Summary of a set of residuals, µm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Number of residuals (points).
    pub n: u64,
    /// Mean (about 0 for least-squares residuals).
    pub mean_um: f64,
    /// Sample standard deviation (n − 1).
    pub sd_um: f64,
    /// `sd_um / sqrt(n)`.
    pub se_um: f64,
    /// Smallest residual.
    pub min_um: f64,
    /// Largest residual.
    pub max_um: f64,
    /// `max_um − min_um`.
    pub range_um: f64,
}

impl ErrorStats {
    /// The summary of an accumulator; `None` unless every field is defined (n ≥ 2).
    pub fn from_moments(m: &Moments) -> Option<ErrorStats> {
        Some(ErrorStats {
            n: m.n(),
            mean_um: m.mean()?,
            sd_um: m.sd()?,
            se_um: m.se()?,
            min_um: m.min()?,
            max_um: m.max()?,
            range_um: m.range()?,
        })
    }
}

/// The role's finite value at a point.
fn value(p: &Point, role: Role) -> Option<f64> {
    p.get(role).filter(|v| v.is_finite())
}

/// The points' values of `role`, accumulated; `Missing` unless every point has one.
fn column(points: &[Point], role: Role) -> Result<Moments, Undefined> {
    let mut m = Moments::new();
    let mut missing = 0;
    for p in points {
        match value(p, role) {
            Some(v) => m.push(v),
            None => missing += 1,
        }
    }
    if missing > 0 {
        return Err(Undefined::Missing {
            role,
            missing,
            n: points.len(),
        });
    }
    Ok(m)
}

/// Least squares of `role` on `input_um`, checked to define a line: every point has
/// both values, `n ≥ 2`, and the input has a non-zero spread.
fn fit(points: &[Point], role: Role) -> Result<Regression, Undefined> {
    let n = points.len();
    let mut reg = Regression::new();
    let (mut missing_in, mut missing_out) = (0, 0);
    for p in points {
        match (value(p, Role::Input), value(p, role)) {
            (Some(x), Some(y)) => reg.push(x, y),
            (x, y) => {
                missing_in += usize::from(x.is_none());
                missing_out += usize::from(y.is_none());
            }
        }
    }
    if missing_out > 0 {
        return Err(Undefined::Missing {
            role,
            missing: missing_out,
            n,
        });
    }
    if missing_in > 0 {
        return Err(Undefined::Missing {
            role: Role::Input,
            missing: missing_in,
            n,
        });
    }
    if n < 2 {
        return Err(Undefined::TooFewPoints { n, need: 2 });
    }
    match reg.sxx() {
        Some(s) if s > 0.0 => Ok(reg),
        Some(_) => Err(Undefined::ZeroInputRange),
        None => Err(Undefined::NotFinite),
    }
}

/// The residual of each point against `reg` (`None` items only if the values are not
/// finite, which [`fit`] has excluded).
fn residual_iter<'a>(
    points: &'a [Point],
    role: Role,
    reg: &'a Regression,
) -> impl Iterator<Item = Option<f64>> + 'a {
    points
        .iter()
        .map(move |p| reg.residual(p.input_um, value(p, role)?))
}

/// The residuals `e_i = d_i − (a + b·input_i)` of `role`'s displacement against its own
/// least-squares line on `input_um`, in point order: the data of the report's error
/// plots. `None` when the line is undefined (a point lacks the role, fewer than 2
/// points, zero input range) or `role` is `Aux`.
pub fn residuals(points: &[Point], role: Role) -> Option<Vec<f64>> {
    if role == Role::Aux {
        return None;
    }
    let reg = fit(points, role).ok()?;
    residual_iter(points, role, &reg).collect()
}

/// The summary of `role`'s residuals against `reg` (second pass over the points).
fn error_stats(points: &[Point], role: Role, reg: &Regression) -> Result<ErrorStats, Undefined> {
    let m: Moments = residual_iter(points, role, reg)
        .collect::<Option<Moments>>()
        .ok_or(Undefined::NotFinite)?;
    ErrorStats::from_moments(&m).ok_or(Undefined::NotFinite)
}

/// `max − min` of `role` over the points.
fn stroke(points: &[Point], role: Role) -> Result<f64, Undefined> {
    let m = column(points, role)?;
    if m.n() == 0 {
        return Err(Undefined::TooFewPoints { n: 0, need: 1 });
    }
    m.range().ok_or(Undefined::NotFinite)
}

/// Computes the statistics of a run of `axis` (section 3 of `recording-format.md`).
///
/// `points` are in capture order, relative to the run's first point. Never panics and
/// never yields NaN: whatever cannot be computed is `None`, with its reason in
/// `warnings`.
pub fn analyze_run(axis: Axis, points: &[Point]) -> RunStats {
    let n = points.len();
    let out = axis.role();
    let mut nulls = Nulls::default();

    // First pass: one line per platform role (the ratio is the axis-under-test's).
    let [fit_x, fit_y, fit_z] = Role::PLATFORM.map(|role| fit(points, role));
    let fit_of = |role: Role| match role {
        Role::X => &fit_x,
        Role::Y => &fit_y,
        _ => &fit_z,
    };
    let main = fit_of(out);

    let slope = main
        .clone()
        .and_then(|r| r.slope().ok_or(Undefined::NotFinite));
    let slope_ci95 = main.clone().and_then(|r| {
        if r.n() < 3 {
            Err(Undefined::TooFewPoints { n, need: 3 })
        } else {
            r.slope_ci95().ok_or(Undefined::NotFinite)
        }
    });
    let intercept = main
        .clone()
        .and_then(|r| r.intercept().ok_or(Undefined::NotFinite));
    let r_squared = main.clone().and_then(|r| match r.syy() {
        Some(0.0) => Err(Undefined::ConstantOutput { role: out }),
        _ => r.r_squared().ok_or(Undefined::NotFinite),
    });

    let stroke_in = stroke(points, Role::Input);
    let stroke_out = stroke(points, out);
    let endpoint = match (&stroke_in, &stroke_out) {
        (Err(e), _) | (_, Err(e)) => Err(e.clone()),
        (Ok(i), _) if *i == 0.0 => Err(Undefined::ZeroInputRange),
        (Ok(i), Ok(o)) => finite_or(o / i),
    };

    let ratio = Ratio {
        slope: nulls.take("ratio.slope", slope.clone()),
        slope_ci95: nulls.take("ratio.slope_ci95", slope_ci95),
        intercept_um: nulls.take("ratio.intercept_um", intercept),
        r_squared: nulls.take("ratio.r_squared", r_squared),
        endpoint: nulls.take("ratio.endpoint", endpoint),
    };
    let stroke_um = Strokes {
        input: nulls.take("stroke_um.input", stroke_in),
        output: nulls.take("stroke_um.output", stroke_out),
    };

    // Second pass: the residuals of each role against its own line.
    let [ex, ey, ez] = Role::PLATFORM.map(|role| {
        let stats = fit_of(role)
            .clone()
            .and_then(|reg| error_stats(points, role, &reg));
        nulls.take(format!("errors.{role}"), stats)
    });
    let errors = Errors {
        x: ex,
        y: ey,
        z: ez,
    };

    let cross_coupling_percent = Role::PLATFORM
        .into_iter()
        .filter(|&role| role != out)
        .map(|role| {
            let pct = fit_of(role)
                .clone()
                .and_then(|r| r.slope().ok_or(Undefined::NotFinite))
                .and_then(|sj| {
                    let si = slope.clone()?;
                    if si == 0.0 {
                        Err(Undefined::ZeroRatioSlope)
                    } else {
                        finite_or(100.0 * sj.abs() / si.abs())
                    }
                });
            (
                role,
                nulls.take(format!("cross_coupling_percent.{role}"), pct),
            )
        })
        .collect();

    RunStats {
        ratio,
        stroke_um,
        errors,
        cross_coupling_percent,
        warnings: nulls.into_warnings(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Direction, RoleSd};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9
    }

    pub(crate) fn point(
        i: u64,
        input: f64,
        x: Option<f64>,
        y: Option<f64>,
        z: Option<f64>,
    ) -> Point {
        Point {
            command_id: i,
            direction: Direction::Up,
            cycle: 0,
            commanded_input_um: input,
            input_um: input,
            x_um: x,
            y_um: y,
            z_um: z,
            samples: 5120,
            settle_s: 0.1,
            noise_sd_um: Some(RoleSd::default()),
        }
    }

    /// input = [0, 1, 2, 3], x = [0.1, 0.9, 2.1, 2.9] (the hand-worked line of
    /// `moments.rs`), y = 0.01·input, z = −0.02·input.
    fn small_x_run() -> Vec<Point> {
        let xs = [0.1, 0.9, 2.1, 2.9];
        (0..4)
            .map(|i| {
                let u = i as f64;
                point(i, u, Some(xs[i as usize]), Some(0.01 * u), Some(-0.02 * u))
            })
            .collect()
    }

    #[test]
    fn small_x_run_by_hand() {
        let s = analyze_run(Axis::X, &small_x_run());
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        // Ratio: b = 0.96, a = 0.06, R² = 1 − 0.032/4.64 = 0.993103448…,
        // CI = 0.96 ± 4.302652730·0.056568542 = [0.716605206, 1.203394794].
        assert!(close(s.ratio.slope.unwrap(), 0.96));
        assert!(close(s.ratio.intercept_um.unwrap(), 0.06));
        assert!(close(s.ratio.r_squared.unwrap(), 0.993_103_448_275_862));
        let [lo, hi] = s.ratio.slope_ci95.unwrap();
        assert!((lo - 0.716_605_206).abs() < 1e-8 && (hi - 1.203_394_794).abs() < 1e-8);
        // Strokes: input 3 − 0 = 3; output 2.9 − 0.1 = 2.8; endpoint 2.8/3 = 0.933333…
        assert!(close(s.stroke_um.input.unwrap(), 3.0));
        assert!(close(s.stroke_um.output.unwrap(), 2.8));
        assert!(close(s.ratio.endpoint.unwrap(), 2.8 / 3.0));
        // errors.x: residuals [0.04, −0.12, 0.12, −0.04]: mean 0,
        // sd = sqrt((0.0016+0.0144+0.0144+0.0016)/3) = sqrt(0.032/3) = 0.103279556…,
        // se = 0.103279556/sqrt(4) = 0.051639778…, min −0.12, max 0.12, range 0.24.
        let ex = s.errors.x.unwrap();
        assert_eq!(ex.n, 4);
        assert!(close(ex.mean_um, 0.0));
        assert!(close(ex.sd_um, 0.103_279_555_898_864_4));
        assert!(close(ex.se_um, 0.051_639_777_949_432_2));
        assert!(close(ex.min_um, -0.12));
        assert!(close(ex.max_um, 0.12));
        assert!(close(ex.range_um, 0.24));
        // y and z are exact lines: residuals 0 (to rounding).
        assert!(s.errors.y.unwrap().range_um.abs() < 1e-12);
        assert!(s.errors.z.unwrap().sd_um.abs() < 1e-12);
        // Cross-coupling: y: 100·0.01/0.96 = 1.0416667 %; z: 100·|−0.02|/0.96 = 2.0833333 %.
        assert_eq!(
            s.cross_coupling_percent.keys().copied().collect::<Vec<_>>(),
            vec![Role::Y, Role::Z]
        );
        assert!(close(
            s.cross_coupling_percent[&Role::Y].unwrap(),
            1.0 / 0.96
        ));
        assert!(close(
            s.cross_coupling_percent[&Role::Z].unwrap(),
            2.0 / 0.96
        ));
    }

    #[test]
    fn y_run_uses_y_and_couples_x_and_z() {
        // Swap the roles: y = [0.1, 0.9, 2.1, 2.9], x = 0.01·input.
        let pts: Vec<Point> = small_x_run()
            .into_iter()
            .map(|mut p| {
                std::mem::swap(&mut p.x_um, &mut p.y_um);
                p
            })
            .collect();
        let s = analyze_run(Axis::Y, &pts);
        assert!(close(s.ratio.slope.unwrap(), 0.96));
        assert!(close(s.stroke_um.output.unwrap(), 2.8));
        assert_eq!(
            s.cross_coupling_percent.keys().copied().collect::<Vec<_>>(),
            vec![Role::X, Role::Z]
        );
        assert!(close(
            s.cross_coupling_percent[&Role::X].unwrap(),
            1.0 / 0.96
        ));
    }

    #[test]
    fn residuals_in_point_order() {
        // The hand-worked residuals 0.04, −0.12, 0.12, −0.04.
        let e = residuals(&small_x_run(), Role::X).unwrap();
        for (got, want) in e.iter().zip([0.04, -0.12, 0.12, -0.04]) {
            assert!(close(*got, want), "{got} vs {want}");
        }
        assert_eq!(residuals(&small_x_run()[..1], Role::X), None);
        assert_eq!(residuals(&small_x_run(), Role::Aux), None);
    }

    #[test]
    fn one_point_is_null_with_warnings() {
        let s = analyze_run(Axis::X, &small_x_run()[..1]);
        assert_eq!(s.ratio.slope, None);
        assert_eq!(s.ratio.slope_ci95, None);
        assert_eq!(s.ratio.intercept_um, None);
        assert_eq!(s.ratio.r_squared, None);
        assert_eq!(s.ratio.endpoint, None);
        // One point: max − min = 0 is defined.
        assert_eq!(s.stroke_um.input, Some(0.0));
        assert_eq!(s.stroke_um.output, Some(0.0));
        assert_eq!(s.errors.x, None);
        assert_eq!(s.errors.y, None);
        assert_eq!(s.errors.z, None);
        assert_eq!(s.cross_coupling_percent[&Role::Y], None);
        assert_eq!(
            s.warnings,
            vec![
                "ratio.slope, ratio.slope_ci95, ratio.intercept_um, ratio.r_squared, \
                 errors.x, errors.y, errors.z, cross_coupling_percent.y, \
                 cross_coupling_percent.z: 1 point, need at least 2"
                    .to_string(),
                "ratio.endpoint: input_um has zero range".to_string(),
            ]
        );
    }

    #[test]
    fn two_points_have_a_line_but_no_interval() {
        let s = analyze_run(Axis::X, &small_x_run()[..2]);
        // Through (0, 0.1) and (1, 0.9): b = 0.8, a = 0.1.
        assert!(close(s.ratio.slope.unwrap(), 0.8));
        assert!(close(s.ratio.intercept_um.unwrap(), 0.1));
        assert_eq!(s.ratio.slope_ci95, None);
        assert_eq!(
            s.warnings,
            vec!["ratio.slope_ci95: 2 points, need at least 3".to_string()]
        );
    }

    #[test]
    fn missing_role_is_null_with_warning() {
        let pts: Vec<Point> = small_x_run()
            .into_iter()
            .map(|mut p| {
                p.y_um = None;
                p
            })
            .collect();
        let s = analyze_run(Axis::X, &pts);
        assert!(s.ratio.slope.is_some());
        assert!(s.errors.x.is_some() && s.errors.z.is_some());
        assert_eq!(s.errors.y, None);
        assert_eq!(s.cross_coupling_percent[&Role::Y], None);
        assert!(s.cross_coupling_percent[&Role::Z].is_some());
        assert_eq!(
            s.warnings,
            vec![
                "errors.y, cross_coupling_percent.y: y_um missing or not finite at 4 of 4 points"
                    .to_string()
            ]
        );
    }

    #[test]
    fn missing_output_on_one_point_nulls_the_ratio() {
        let mut pts = small_x_run();
        pts[2].x_um = None;
        let s = analyze_run(Axis::X, &pts);
        assert_eq!(s.ratio.slope, None);
        assert_eq!(s.stroke_um.output, None);
        assert_eq!(s.ratio.endpoint, None);
        assert_eq!(s.errors.x, None);
        // Cross-coupling divides by the ratio: null for the same reason.
        assert_eq!(s.cross_coupling_percent[&Role::Y], None);
        assert_eq!(s.warnings.len(), 1);
        assert!(s.warnings[0].ends_with("x_um missing or not finite at 1 of 4 points"));
        assert!(s.warnings[0].contains("cross_coupling_percent.z"));
    }

    #[test]
    fn zero_input_range() {
        let pts: Vec<Point> = (0..4)
            .map(|i| point(i, 5.0, Some(0.1 * i as f64), Some(0.0), Some(0.0)))
            .collect();
        let s = analyze_run(Axis::X, &pts);
        assert_eq!(s.ratio.slope, None);
        assert_eq!(s.ratio.endpoint, None);
        assert_eq!(s.stroke_um.input, Some(0.0));
        assert!(close(s.stroke_um.output.unwrap(), 0.3));
        assert_eq!(
            s.errors,
            Errors {
                x: None,
                y: None,
                z: None
            }
        );
        assert_eq!(s.warnings.len(), 1);
        assert!(s.warnings[0].ends_with(": input_um has zero range"));
        assert!(s.warnings[0].starts_with("ratio.slope, ratio.slope_ci95"));
    }

    #[test]
    fn constant_output_has_no_r_squared_and_zero_slope_no_coupling() {
        let pts: Vec<Point> = (0..4)
            .map(|i| point(i, i as f64, Some(1.0), Some(0.01 * i as f64), Some(0.0)))
            .collect();
        let s = analyze_run(Axis::X, &pts);
        assert_eq!(s.ratio.slope, Some(0.0));
        assert_eq!(s.ratio.r_squared, None);
        assert_eq!(s.cross_coupling_percent[&Role::Y], None);
        assert_eq!(
            s.warnings,
            vec![
                "ratio.r_squared: x_um is constant (SST = 0)".to_string(),
                "cross_coupling_percent.y, cross_coupling_percent.z: ratio.slope is 0".to_string(),
            ]
        );
    }

    #[test]
    fn non_finite_values_count_as_missing() {
        let mut pts = small_x_run();
        pts[1].input_um = f64::NAN;
        pts[3].z_um = Some(f64::INFINITY);
        let s = analyze_run(Axis::X, &pts);
        assert_eq!(s.ratio.slope, None);
        assert_eq!(s.stroke_um.input, None);
        assert!(s.stroke_um.output.is_some());
        assert!(s
            .warnings
            .iter()
            .any(|w| w.contains("input_um missing or not finite at 1 of 4 points")));
        assert!(s
            .warnings
            .iter()
            .any(|w| w.contains("errors.z") && w.contains("z_um missing or not finite at 1 of 4")));
        serde_json::to_string(&s).unwrap();
    }

    /// Every number that `s` holds.
    fn all_numbers(s: &RunStats) -> Vec<f64> {
        let r = &s.ratio;
        let mut v: Vec<f64> = [r.slope, r.intercept_um, r.r_squared, r.endpoint]
            .into_iter()
            .chain(r.slope_ci95.into_iter().flatten().map(Some))
            .chain([s.stroke_um.input, s.stroke_um.output])
            .chain(s.cross_coupling_percent.values().copied())
            .flatten()
            .collect();
        for e in [s.errors.x, s.errors.y, s.errors.z].into_iter().flatten() {
            v.extend([e.mean_um, e.sd_um, e.se_um, e.min_um, e.max_um, e.range_um]);
        }
        v
    }

    #[test]
    fn degenerate_runs_serialize_without_nan() {
        let nan_run: Vec<Point> = (0..3)
            .map(|i| point(i, f64::NAN, Some(f64::NAN), None, Some(f64::NEG_INFINITY)))
            .collect();
        let flat: Vec<Point> = (0..3)
            .map(|i| point(i, 0.0, Some(0.0), Some(0.0), Some(0.0)))
            .collect();
        let huge: Vec<Point> = (0..3)
            .map(|i| point(i, 1e300 * i as f64, Some(1e300 * i as f64), None, None))
            .collect();
        let runs: [&[Point]; 5] = [&[], &small_x_run()[..1], &nan_run, &flat, &huge];
        for pts in runs {
            for axis in [Axis::X, Axis::Y] {
                let s = analyze_run(axis, pts);
                // serde_json writes a NaN or an infinity as `null` without complaint,
                // so check the typed values: every number present is finite.
                assert!(all_numbers(&s).iter().all(|v| v.is_finite()), "{s:?}");
                let json = serde_json::to_string(&s).unwrap();
                // Every null has a reason.
                assert!(!json.contains("null") || !s.warnings.is_empty(), "{json}");
                // And the round trip is exact (a NaN would come back as None).
                let back: RunStats = serde_json::from_str(&json).unwrap();
                assert_eq!(back, s);
            }
        }
    }

    #[test]
    fn json_shape_matches_report_v1() {
        let s = analyze_run(Axis::X, &small_x_run());
        let v = serde_json::to_value(&s).unwrap();
        let keys = |v: &serde_json::Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(
            keys(&v),
            [
                "cross_coupling_percent",
                "errors",
                "ratio",
                "stroke_um",
                "warnings"
            ]
        );
        assert_eq!(
            keys(&v["ratio"]),
            [
                "endpoint",
                "intercept_um",
                "r_squared",
                "slope",
                "slope_ci95"
            ]
        );
        assert_eq!(keys(&v["stroke_um"]), ["input", "output"]);
        assert_eq!(keys(&v["errors"]), ["x", "y", "z"]);
        assert_eq!(
            keys(&v["errors"]["x"]),
            ["max_um", "mean_um", "min_um", "n", "range_um", "sd_um", "se_um"]
        );
        assert_eq!(keys(&v["cross_coupling_percent"]), ["y", "z"]);
        assert!(v["ratio"]["slope_ci95"].as_array().unwrap().len() == 2);
    }
}
