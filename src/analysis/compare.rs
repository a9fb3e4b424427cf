//! Two independent runs side by side: each figure's difference `d = b − a` with its
//! uncertainty, and whether the two agree.
//!
//! For a figure with a GUM budget in each run (the ratio, the input and output
//! strokes: `uncertainty` of a run), the runs are taken as uncorrelated:
//! `u_c(d) = √(u_a² + u_b²)`, `ν_eff` by Welch–Satterthwaite over the two
//! (`u_c⁴ / (u_a⁴/ν_a + u_b⁴/ν_b)`, an infinite `ν` adding nothing, infinite when both
//! are), `k = t(0.975, ⌊ν_eff⌋)` ([`super::uncertainty::coverage_factor`], as each
//! budget's own) and `U = k · u_c`; `|d| ≤ U` says the difference is within its own
//! expanded uncertainty. The lab's figure is the normalised error of
//! interlaboratory comparisons (ISO/IEC 17043, ISO 13528),
//! `E_n = (x_b − x_a) / √(U_a² + U_b²)` with each run's own expanded uncertainty:
//! `|E_n| ≤ 1` the results agree. Runs sharing a reference instrument are correlated
//! and the test is then conservative. The positioning errors' SDs (Tables 1–2) have no
//! budget: their differences are plain, without U.

use super::uncertainty::{coverage_factor, Budget};
use super::RunStats;
use serde::{Deserialize, Serialize};

/// The difference of one figure with a budget in both runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    /// Run a's value.
    pub a: f64,
    /// Run b's value.
    pub b: f64,
    /// Run a's expanded uncertainty `U_a`.
    pub expanded_a: f64,
    /// Run b's expanded uncertainty `U_b`.
    pub expanded_b: f64,
    /// `d = b − a`.
    pub difference: f64,
    /// `u_c(d) = √(u_a² + u_b²)`.
    pub combined: f64,
    /// Welch–Satterthwaite `ν_eff` of `d`; `null` is infinite.
    pub effective_dof: Option<f64>,
    /// `k = t(0.975, ⌊ν_eff⌋)`.
    pub coverage_factor: f64,
    /// `U(d) = k · u_c(d)`.
    pub expanded: f64,
    /// `|d| ≤ U(d)`.
    pub within_expanded: bool,
    /// `E_n = d / √(U_a² + U_b²)`; `null` when both `U` are 0.
    pub normalised_error: Option<f64>,
}

/// A plain difference, `b − a` (a figure without a budget).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plain {
    /// Run a's value.
    pub a: f64,
    /// Run b's value.
    pub b: f64,
    /// `b − a`.
    pub difference: f64,
}

/// The SD of the positioning errors per platform axis (Tables 1–2), µm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SdDifferences {
    /// Of the x residuals.
    pub x: Option<Plain>,
    /// Of the y residuals.
    pub y: Option<Plain>,
    /// Of the z residuals.
    pub z: Option<Plain>,
}

/// Run b against run a. A figure is `None` where either run lacks it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The least-squares ratio.
    pub ratio: Option<Difference>,
    /// The input stroke, µm.
    pub stroke_input_um: Option<Difference>,
    /// The output stroke, µm.
    pub stroke_output_um: Option<Difference>,
    /// The positioning errors' SDs, µm.
    pub sd_um: SdDifferences,
}

/// One run's side of a comparison: its statistics and the budgets of its ratio and
/// strokes (`ratio`, `stroke input`, `stroke output`).
#[derive(Debug, Clone, Copy)]
pub struct Side<'a> {
    /// `run.stats`.
    pub stats: &'a RunStats,
    /// Of the ratio.
    pub ratio: Option<&'a Budget>,
    /// Of the input stroke.
    pub stroke_input: Option<&'a Budget>,
    /// Of the output stroke.
    pub stroke_output: Option<&'a Budget>,
}

/// The difference `b − a` of two budgets' values, with its uncertainty (module doc).
/// `None` when a figure is not finite or `ν_eff < 1`.
pub fn difference(a: &Budget, b: &Budget) -> Option<Difference> {
    let d = b.value - a.value;
    let uc = a.combined.hypot(b.combined);
    // u⁴/ν of one run: 0 for an infinite ν (None), which adds nothing.
    let term = |u: f64, dof: Option<f64>| dof.map_or(0.0, |v| u.powi(4) / v);
    let denom = term(a.combined, a.effective_dof) + term(b.combined, b.effective_dof);
    let dof = (denom > 0.0).then(|| uc.powi(4) / denom);
    let k = coverage_factor(dof)?;
    let expanded = k * uc;
    let en_denom = a.expanded.hypot(b.expanded);
    let en = (en_denom > 0.0).then(|| d / en_denom);
    let all = [d, uc, expanded, a.expanded, b.expanded];
    if !all.iter().all(|x| x.is_finite()) || dof.is_some_and(|v| !v.is_finite()) {
        return None;
    }
    Some(Difference {
        a: a.value,
        b: b.value,
        expanded_a: a.expanded,
        expanded_b: b.expanded,
        difference: d,
        combined: uc,
        effective_dof: dof,
        coverage_factor: k,
        expanded,
        within_expanded: d.abs() <= expanded,
        normalised_error: en,
    })
}

/// The plain difference `b − a` of two figures without a budget (the SDs of Tables
/// 1–2); `None` when either run lacks the figure.
fn plain(a: Option<f64>, b: Option<f64>) -> Option<Plain> {
    let (a, b) = (a?, b?);
    Some(Plain {
        a,
        b,
        difference: b - a,
    })
}

/// Run b against run a (module doc).
pub fn compare(a: Side<'_>, b: Side<'_>) -> Comparison {
    let both = |x: Option<&Budget>, y: Option<&Budget>| difference(x?, y?);
    let (ea, eb) = (&a.stats.errors, &b.stats.errors);
    let sd = |x: Option<super::ErrorStats>, y: Option<super::ErrorStats>| {
        plain(x.map(|e| e.sd_um), y.map(|e| e.sd_um))
    };
    Comparison {
        ratio: both(a.ratio, b.ratio),
        stroke_input_um: both(a.stroke_input, b.stroke_input),
        stroke_output_um: both(a.stroke_output, b.stroke_output),
        sd_um: SdDifferences {
            x: sd(ea.x, eb.x),
            y: sd(ea.y, eb.y),
            z: sd(ea.z, eb.z),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn budget(value: f64, combined: f64, dof: Option<f64>) -> Budget {
        let k = coverage_factor(dof).unwrap();
        Budget {
            value,
            unit: "1".into(),
            rows: Vec::new(),
            combined,
            effective_dof: dof,
            coverage_factor: k,
            expanded: k * combined,
            interval: [value - k * combined, value + k * combined],
        }
    }

    #[test]
    fn a_plain_difference_is_b_minus_a_and_needs_both() {
        // SD of run a 0.25 µm, of run b 0.75 µm: b − a = 0.5 µm.
        let p = plain(Some(0.25), Some(0.75)).unwrap();
        assert_eq!((p.a, p.b, p.difference), (0.25, 0.75, 0.5));
        assert_eq!(plain(Some(0.75), Some(0.25)).unwrap().difference, -0.5);
        assert!(plain(None, Some(0.75)).is_none());
        assert!(plain(Some(0.25), None).is_none());
    }

    #[test]
    fn a_figure_that_is_not_finite_gives_no_difference_whatever_the_dof() {
        // Both ν finite (10), so ν_eff is finite too: only the figures' own check can
        // refuse an infinite value or uncertainty.
        let a = budget(f64::INFINITY, 0.003, Some(10.0));
        let b = budget(0.320, 0.004, Some(10.0));
        assert!(difference(&a, &b).is_none());
        let a = budget(0.312, 0.003, Some(10.0));
        let mut b = budget(0.320, 0.004, Some(10.0));
        b.expanded = f64::NAN;
        assert!(difference(&a, &b).is_none());
        assert!(difference(&a, &budget(0.320, 0.004, Some(10.0))).is_some());
    }

    #[test]
    fn difference_by_hand() {
        // a: 0.312, u 0.003, ν 10 (k = t(0.975, 10) = 2.2281, U_a = 0.0066843);
        // b: 0.320, u 0.004, ν infinite (k = 1.959964, U_b = 0.0078399).
        // d = 0.008; u_c = √(9 + 16)·1e-3 = 0.005;
        // ν = 0.005⁴ / (0.003⁴/10) = 6.25e-10 / 8.1e-12 = 77.160 → t(0.975, 77) = 1.99125;
        // U = 1.99125 · 0.005 = 0.0099563 ≥ |d|: within.
        // E_n = 0.008 / √(0.0066843² + 0.0078399²) = 0.008 / 0.0103026 = 0.77651.
        let a = budget(0.312, 0.003, Some(10.0));
        let b = budget(0.320, 0.004, None);
        assert!((a.expanded - 0.0066843).abs() < 1e-6, "{}", a.expanded);
        let d = difference(&a, &b).unwrap();
        assert!((d.difference - 0.008).abs() < 1e-15);
        assert!((d.combined - 0.005).abs() < 1e-15);
        assert!((d.effective_dof.unwrap() - 77.160_49).abs() < 1e-4);
        assert!(
            (d.coverage_factor - 1.99125).abs() < 2e-4,
            "{}",
            d.coverage_factor
        );
        assert!((d.expanded - 0.0099563).abs() < 1e-6, "{}", d.expanded);
        assert!(d.within_expanded);
        assert!(
            (d.normalised_error.unwrap() - 0.77651).abs() < 1e-4,
            "{:?}",
            d.normalised_error
        );
        // b − a: the other way round, the sign flips and nothing else.
        let r = difference(&b, &a).unwrap();
        assert_eq!(r.difference, -d.difference);
        assert_eq!(r.expanded, d.expanded);
        assert_eq!(r.normalised_error.map(f64::abs), d.normalised_error);
    }

    #[test]
    fn two_infinite_dofs_are_infinite_and_a_large_difference_disagrees() {
        // u_c = √(3² + 4²) = 5, ν infinite, k = 1.959964, U = 9.79982; d = 12 > U.
        // U_a = U_b·3/4: E_n = 12 / (1.959964 · 5) = 1.22451 > 1.
        let a = budget(100.0, 3.0, None);
        let b = budget(112.0, 4.0, None);
        let d = difference(&a, &b).unwrap();
        assert_eq!(d.effective_dof, None);
        assert!((d.expanded - 9.79982).abs() < 1e-5, "{}", d.expanded);
        assert!(!d.within_expanded);
        assert!((d.normalised_error.unwrap() - 1.22451).abs() < 1e-5);
    }

    #[test]
    fn zero_uncertainty_has_no_normalised_error() {
        let a = budget(1.0, 0.0, None);
        let d = difference(&a, &a).unwrap();
        assert_eq!(
            (d.difference, d.expanded, d.normalised_error),
            (0.0, 0.0, None)
        );
        assert!(d.within_expanded);
    }
}
