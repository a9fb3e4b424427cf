//! The statistics of one calibration run: reduction ratio, strokes, positioning errors
//! (the paper's Tables 1–2) and cross-coupling, with the keys of report JSON v1
//! (`schemas/README.md` section 3).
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

/// True when the points command more than one input: five points at one target differ
/// in `input_um` by the sensor's noise only, and their least-squares slope is noise.
fn commanded_span(points: &[Point]) -> bool {
    let first = points.first().map(|p| p.commanded_input_um);
    points.iter().any(|p| Some(p.commanded_input_um) != first)
}

/// Least squares of `role` on `input_um`, checked to define a line: every point has
/// both values, `n ≥ 2`, the points command more than one input, and the input has a
/// non-zero spread.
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
        Some(s) if s > 0.0 && commanded_span(points) => Ok(reg),
        Some(s) if s > 0.0 => Err(Undefined::NoCommandedSpan { n }),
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

/// Computes the statistics of a run of `axis` (section 3 of `schemas/README.md`).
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
        (Ok(_), _) if n >= 2 && !commanded_span(points) => Err(Undefined::NoCommandedSpan { n }),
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
mod tests;
