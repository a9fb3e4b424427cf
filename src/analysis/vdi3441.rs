//! VDI/VDE 3441 positioning figures (positional scatter, reversal span, positional
//! deviation, positional uncertainty) from the per-target statistics of ISO 230-2
//! ([`TargetStats`]): the same deviations, grouped the same way, summarised the way the
//! German guideline does.
//!
//! # Definitions (per target `j`, with the ISO 230-2 symbols of [`super::iso230`])
//!
//! | symbol | formula | what |
//! |---|---|---|
//! | `x̄_j` | `(x̄_j↑ + x̄_j↓) / 2` | mean position deviation (ISO `x̄_i`) |
//! | `U_j` | `x̄_j↑ − x̄_j↓` | reversal span at `j` (ISO `B_i`) |
//! | `s̄_j` | `(s_j↑ + s_j↓) / 2` | mean of the two directions' SDs (each n − 1) |
//! | `Ps_j` | `6 · s̄_j` | positional scatter at `j` |
//! | `Ps` | `max_j Ps_j` | positional scatter of the axis |
//! | `U` | `max_j abs(U_j)` | (largest) reversal span of the axis (ISO `B`) |
//! | `Ū` | `(1/m) Σ_j abs(U_j)` | mean reversal span |
//! | `Pa` | `max_j x̄_j − min_j x̄_j` | positional deviation (ISO `M`) |
//! | `P` | `max_j (x̄_j + (abs(U_j) + Ps_j)/2) − min_j (x̄_j − (abs(U_j) + Ps_j)/2)` | positional uncertainty |
//!
//! # Where VDI/VDE 3441 differs from ISO 230-2
//!
//! - **Spread.** ISO 230-2 uses ±2 s per direction (about 95 %); VDI/VDE 3441 uses
//!   ±3 s (the span `6 s`, about 99.7 %) and one SD per target, the mean `s̄_j` of the
//!   two directions, where ISO keeps `s_i↑` and `s_i↓` apart.
//! - **Accuracy.** ISO's `A` puts the ±2 s band around each direction's mean;
//!   VDI's `P` puts the band `±(abs(U_j) + Ps_j)/2` around the bidirectional mean
//!   `x̄_j`. Since `x̄_j ± abs(U_j)/2` are exactly the two directional means, `P` is
//!   `max_j (max(x̄_j↑, x̄_j↓) + 3 s̄_j) − min_j (min(x̄_j↑, x̄_j↓) − 3 s̄_j)`, and so
//!   `P ≥ A` whenever the two SDs of a target are alike.
//! - **Reversal.** `U` is ISO's `B`; the mean `Ū` is taken over `abs(U_j)` (a span
//!   is not signed), where ISO's `B̄` keeps the sign.
//! - `Pa` is ISO's `M`; there is no VDI counterpart of `E` or of `R`.
//!
//! # How sure these definitions are
//!
//! VDI/VDE 3441 (1977) is withdrawn and its text was not available while this was
//! written; the formulas above are those given by secondary sources (machine-tool
//! textbooks and calibration-software manuals), which agree on `Ps_j = 6 s̄_j`,
//! `U_j = x̄_j↑ − x̄_j↓`, `Pa = max x̄_j − min x̄_j` and the form of `P`. Not confirmed
//! against the guideline itself: that `s̄_j` is the arithmetic mean of the two SDs
//! (not a pooled SD) and that `Ū` averages `abs(U_j)` (not the signed `U_j`). The
//! brief that asked for these figures called the reversal span `Pu`; the guideline's
//! symbol is `U`. No worked example from the guideline is reproduced here; the tests
//! check the formulas above by hand.

use super::iso230::TargetStats;
use serde::{Deserialize, Serialize};

/// The VDI/VDE 3441 figures of one target, µm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VdiTarget {
    /// The target (as in [`TargetStats::target_um`]).
    pub target_um: f64,
    /// `s̄_j = (s_j↑ + s_j↓) / 2`.
    pub mean_sd_um: f64,
    /// `Ps_j = 6 s̄_j`.
    pub scatter_um: f64,
}

/// The VDI/VDE 3441 figures of an axis, µm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vdi3441 {
    /// Per target, in the order of the ISO 230-2 targets.
    pub targets: Vec<VdiTarget>,
    /// `Ps = max_j Ps_j`.
    pub positional_scatter_um: f64,
    /// `U = max_j |U_j|`, `U_j = x̄_j↑ − x̄_j↓`.
    pub reversal_span_um: f64,
    /// `Ū = (1/m) Σ_j |U_j|`.
    pub mean_reversal_span_um: f64,
    /// `Pa = max_j x̄_j − min_j x̄_j`.
    pub positional_deviation_um: f64,
    /// `P = max_j (x̄_j + (|U_j| + Ps_j)/2) − min_j (x̄_j − (|U_j| + Ps_j)/2)`.
    pub positional_uncertainty_um: f64,
}

/// The VDI/VDE 3441 figures of the targets of an ISO 230-2 evaluation, or `None` when
/// there is no target.
pub fn vdi3441(targets: &[TargetStats]) -> Option<Vdi3441> {
    if targets.is_empty() {
        return None;
    }
    let per: Vec<VdiTarget> = targets
        .iter()
        .map(|t| {
            let mean_sd_um = (t.sd_up_um + t.sd_down_um) / 2.0;
            VdiTarget {
                target_um: t.target_um,
                mean_sd_um,
                scatter_um: 6.0 * mean_sd_um,
            }
        })
        .collect();
    let m = targets.len() as f64;
    let half = |t: &TargetStats, v: &VdiTarget| (t.reversal_um.abs() + v.scatter_um) / 2.0;
    let pairs = || targets.iter().zip(&per);
    let means = || targets.iter().map(|t| t.mean_um);
    let spans = || targets.iter().map(|t| t.reversal_um.abs());
    Some(Vdi3441 {
        positional_scatter_um: max(per.iter().map(|v| v.scatter_um)),
        reversal_span_um: max(spans()),
        mean_reversal_span_um: spans().sum::<f64>() / m,
        positional_deviation_um: max(means()) - min(means()),
        positional_uncertainty_um: max(pairs().map(|(t, v)| t.mean_um + half(t, v)))
            - min(pairs().map(|(t, v)| t.mean_um - half(t, v))),
        targets: per,
    })
}

fn max(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(f64::NEG_INFINITY, f64::max)
}

fn min(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::iso230::{iso230_2, Target};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12
    }

    /// Three targets, n = 3 approaches per direction, SDs that differ between the
    /// directions and between the targets (so max of the mean SD ≠ mean of the max SD,
    /// and P ≠ A).
    ///
    /// P1 = 0:  ↑ [1, 2, 3]    x̄↑ = 2,  s↑ = 1;  ↓ [−4, −2, 0] x̄↓ = −2, s↓ = 2
    ///          x̄ = 0, U = 4, s̄ = 1.5, Ps = 9, band (4 + 9)/2 = 6.5: [−6.5, 6.5]
    /// P2 = 10: ↑ [3, 5, 7]    x̄↑ = 5,  s↑ = 2;  ↓ [3, 4, 5]    x̄↓ = 4,  s↓ = 1
    ///          x̄ = 4.5, U = 1, s̄ = 1.5, Ps = 9, band (1 + 9)/2 = 5: [−0.5, 9.5]
    /// P3 = 25: ↑ [1, 1, 1]    x̄↑ = 1,  s↑ = 0;  ↓ [0, 3, 6]    x̄↓ = 3,  s↓ = 3
    ///          x̄ = 2, U = 1 − 3 = −2, s̄ = (0 + 3)/2 = 1.5, Ps = 9,
    ///          band (2 + 9)/2 = 5.5: [−3.5, 7.5]
    ///
    /// Ps = max(9, 9, 9) = 9; U = max(4, 1, 2) = 4; Ū = (4 + 1 + 2)/3 = 7/3
    /// (the signed mean would be (4 + 1 − 2)/3 = 1); Pa = max(0, 4.5, 2) − min = 4.5;
    /// P = max(6.5, 9.5, 7.5) − min(−6.5, −0.5, −3.5) = 9.5 + 6.5 = 16.
    /// ISO's A for comparison: ↑ bands [0, 4], [1, 9], [1, 1]; ↓ bands [−6, 2],
    /// [2, 6], [−3, 9]: A = 9 − (−6) = 15.
    fn three() -> Vec<TargetStats> {
        let t = [
            Target::from_deviations(0.0, &[1.0, 2.0, 3.0], &[-4.0, -2.0, 0.0]),
            Target::from_deviations(10.0, &[3.0, 5.0, 7.0], &[3.0, 4.0, 5.0]),
            Target::from_deviations(25.0, &[1.0, 1.0, 1.0], &[0.0, 3.0, 6.0]),
        ];
        iso230_2(&t).unwrap().targets
    }

    #[test]
    fn figures_by_hand() {
        let ts = three();
        let v = vdi3441(&ts).unwrap();
        for (t, want) in v.targets.iter().zip([0.0, 10.0, 25.0]) {
            assert!(close(t.target_um, want));
            assert!(close(t.mean_sd_um, 1.5) && close(t.scatter_um, 9.0));
        }
        assert!(close(v.positional_scatter_um, 9.0));
        assert!(close(v.reversal_span_um, 4.0));
        assert!(close(v.mean_reversal_span_um, 7.0 / 3.0));
        assert!(close(v.positional_deviation_um, 4.5));
        assert!(close(v.positional_uncertainty_um, 16.0));
        // ISO 230-2's A of the same data is 15: P is not A.
        let t = [
            Target::from_deviations(0.0, &[1.0, 2.0, 3.0], &[-4.0, -2.0, 0.0]),
            Target::from_deviations(10.0, &[3.0, 5.0, 7.0], &[3.0, 4.0, 5.0]),
            Target::from_deviations(25.0, &[1.0, 1.0, 1.0], &[0.0, 3.0, 6.0]),
        ];
        assert!(close(iso230_2(&t).unwrap().accuracy_um, 15.0));
    }

    #[test]
    fn scatter_is_the_max_of_six_mean_sds() {
        // P1: s↑ = 1, s↓ = 3 → s̄ = 2, Ps = 12; P2: s↑ = s↓ = 2.5 → Ps = 15.
        // Ps = 15 (6 × the largest single SD, 3, would be 18).
        let t = [
            Target::from_deviations(0.0, &[1.0, 2.0, 3.0], &[0.0, 3.0, 6.0]),
            Target::from_deviations(5.0, &[0.0, 2.5, 5.0], &[0.0, 2.5, 5.0]),
        ];
        let v = vdi3441(&iso230_2(&t).unwrap().targets).unwrap();
        assert!(close(v.targets[0].scatter_um, 12.0));
        assert!(close(v.positional_scatter_um, 15.0));
        // x̄ = (2 + 3)/2 = 2.5 and 2.5; U_1 = −1, U_2 = 0: Pa = 0, U = 1, Ū = 0.5;
        // P = max(2.5 + (1 + 12)/2, 2.5 + 7.5) − min(2.5 − 6.5, 2.5 − 7.5) = 10 + 5 = 15.
        assert!(close(v.positional_deviation_um, 0.0));
        assert!(close(v.reversal_span_um, 1.0));
        assert!(close(v.mean_reversal_span_um, 0.5));
        assert!(close(v.positional_uncertainty_um, 15.0));
    }

    #[test]
    fn no_targets_no_figures() {
        assert_eq!(vdi3441(&[]), None);
    }
}
