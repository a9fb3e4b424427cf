//! FUNCTIONAL CORE: individuals (XmR) control charts.
//!
//! For a series of nightly values `x_1 … x_n` (oldest first) the limits come from a
//! *baseline*, the first `min(n, BASELINE_NIGHTS)` values:
//!
//! - centre line `CL = mean of the baseline`;
//! - moving ranges `MR_i = |x_i − x_{i−1}|` over consecutive baseline values, and their
//!   mean `MR̄`;
//! - `σ̂ = MR̄ / d2` with `d2 = 1.128` (the mean range of two normal values in units of
//!   σ, the n = 2 constant of Shewhart charts);
//! - `UCL = CL + 3σ̂`, `LCL = CL − 3σ̂`.
//!
//! Every value of the series (baseline included) outside `[LCL, UCL]` is out of
//! control. The limits need at least two baseline values (one moving range); fewer is
//! [`NoLimits::TooFewNights`], never NaN.

use crate::analysis::Moments;
use serde::Serialize;

/// `d2` for subgroups of two: the expected range of two normal values over σ.
pub const D2: f64 = 1.128;

/// The largest number of nights in a chart's baseline: the first nights of the window.
pub const BASELINE_NIGHTS: usize = 20;

/// The limits of an XmR chart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    /// Centre line: the mean of the baseline.
    pub centre: f64,
    /// Mean moving range of the baseline.
    pub mr_bar: f64,
    /// `mr_bar / d2`.
    pub sigma: f64,
    /// Upper control limit, `centre + 3 sigma`.
    pub ucl: f64,
    /// Lower control limit, `centre − 3 sigma`.
    pub lcl: f64,
    /// Number of values in the baseline.
    pub baseline_points: usize,
}

/// Why a chart has no limits.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NoLimits {
    /// Fewer than two baseline values: no moving range.
    #[error("no control limits: {n} night(s) with a value, the limits need at least 2")]
    TooFewNights {
        /// The number of values.
        n: usize,
    },
    /// A value is not finite.
    #[error("no control limits: a value is not a finite number")]
    NotFinite,
}

/// Which side of the limits a value is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Signal {
    /// Above the upper control limit.
    AboveUcl,
    /// Below the lower control limit.
    BelowLcl,
}

impl Signal {
    /// For people: "above the UCL".
    pub fn describe(self) -> &'static str {
        match self {
            Signal::AboveUcl => "above the upper control limit",
            Signal::BelowLcl => "below the lower control limit",
        }
    }
}

/// The XmR limits of `values` (oldest first) from the first `baseline` of them.
pub fn xmr_limits(values: &[f64], baseline: usize) -> Result<Limits, NoLimits> {
    let base = &values[..values.len().min(baseline)];
    if base.iter().any(|v| !v.is_finite()) {
        return Err(NoLimits::NotFinite);
    }
    if base.len() < 2 {
        return Err(NoLimits::TooFewNights { n: base.len() });
    }
    let mut level = Moments::new();
    base.iter().for_each(|&v| level.push(v));
    let mut ranges = Moments::new();
    base.windows(2)
        .for_each(|w| ranges.push((w[1] - w[0]).abs()));
    let (Some(centre), Some(mr_bar)) = (level.mean(), ranges.mean()) else {
        return Err(NoLimits::NotFinite);
    };
    let sigma = mr_bar / D2;
    let limits = Limits {
        centre,
        mr_bar,
        sigma,
        ucl: centre + 3.0 * sigma,
        lcl: centre - 3.0 * sigma,
        baseline_points: base.len(),
    };
    if [limits.ucl, limits.lcl, sigma]
        .iter()
        .all(|v| v.is_finite())
    {
        Ok(limits)
    } else {
        Err(NoLimits::NotFinite)
    }
}

/// Whether `value` is out of control against `limits` (strictly outside).
pub fn classify(value: f64, limits: &Limits) -> Option<Signal> {
    if value > limits.ucl {
        Some(Signal::AboveUcl)
    } else if value < limits.lcl {
        Some(Signal::BelowLcl)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn limits_of_a_small_series_by_hand() {
        // 1, 2, 3, 2, 1: mean 9/5 = 1.8; moving ranges 1, 1, 1, 1 so MR̄ = 1;
        // σ̂ = 1 / 1.128 = 0.886525; UCL = 1.8 + 3 · 0.886525 = 4.459574;
        // LCL = 1.8 − 2.659574 = −0.859574.
        let l = xmr_limits(&[1.0, 2.0, 3.0, 2.0, 1.0], BASELINE_NIGHTS).unwrap();
        assert!(close(l.centre, 1.8), "{l:?}");
        assert!(close(l.mr_bar, 1.0), "{l:?}");
        assert!(close(l.sigma, 0.886525), "{l:?}");
        assert!(close(l.ucl, 4.459574), "{l:?}");
        assert!(close(l.lcl, -0.859574), "{l:?}");
        assert_eq!(l.baseline_points, 5);
        assert_eq!(classify(4.46, &l), Some(Signal::AboveUcl));
        assert_eq!(classify(4.45, &l), None);
        assert_eq!(classify(-0.86, &l), Some(Signal::BelowLcl));
    }

    #[test]
    fn only_the_baseline_sets_the_limits() {
        // Baseline 10, 12 (first two): mean 11, MR̄ 2, σ̂ = 2/1.128 = 1.773050,
        // UCL = 11 + 5.319149 = 16.319149; the later 100 does not move them.
        let l = xmr_limits(&[10.0, 12.0, 100.0], 2).unwrap();
        assert!(close(l.centre, 11.0));
        assert!(close(l.ucl, 16.319149), "{l:?}");
        assert_eq!(classify(100.0, &l), Some(Signal::AboveUcl));
    }

    #[test]
    fn too_few_or_non_finite_values_have_no_limits() {
        assert_eq!(xmr_limits(&[], 20), Err(NoLimits::TooFewNights { n: 0 }));
        assert_eq!(xmr_limits(&[0.3], 20), Err(NoLimits::TooFewNights { n: 1 }));
        assert_eq!(xmr_limits(&[0.3, f64::NAN], 20), Err(NoLimits::NotFinite));
        // Equal values: σ̂ = 0, the limits are the centre and nothing is flagged.
        let l = xmr_limits(&[2.0, 2.0, 2.0], 20).unwrap();
        assert_eq!((l.lcl, l.ucl), (2.0, 2.0));
        assert_eq!(classify(2.0, &l), None);
    }
}
