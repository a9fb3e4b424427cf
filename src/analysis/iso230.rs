//! ISO 230-2 bidirectional positioning statistics (accuracy, repeatability, reversal),
//! with the formulas of `src/analysis/metrology.md`.
//!
//! The input is the deviations `x_ij = reached − target` grouped by target `P_i` and
//! approach direction, each group a [`Moments`] accumulator (so approaches can be pushed
//! as they are captured and cycles merged). Which quantity is "reached" and which
//! "target" (the output against `ratio · commanded input`, say) is the caller's choice.
//!
//! Symbols: `x̄_i↑`, `x̄_i↓` the mean deviations of target `i` in each direction (over
//! that group's own `n`, not over the number of targets `m`); `s_i↑`, `s_i↓` their
//! sample SDs (n − 1).

use super::moments::Moments;
use crate::model::Direction;
use serde::{Deserialize, Serialize};

/// The deviations measured at one target, by approach direction, µm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// The target position `P_i`, µm (carried through to the result).
    pub target_um: f64,
    /// Deviations of the ↑ approaches.
    pub up: Moments,
    /// Deviations of the ↓ approaches.
    pub down: Moments,
}

impl Target {
    /// A target from its deviations in each direction.
    pub fn from_deviations(target_um: f64, up: &[f64], down: &[f64]) -> Target {
        Target {
            target_um,
            up: up.iter().copied().collect(),
            down: down.iter().copied().collect(),
        }
    }
}

/// Why the statistics cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Iso230Error {
    /// No target was given.
    #[error("no targets")]
    NoTargets,
    /// A direction of a target has fewer than 2 approaches, so no SD.
    #[error("target {target_um} um, direction {direction}: {n} approaches, need at least 2")]
    TooFewApproaches {
        /// The target, µm.
        target_um: f64,
        /// The direction.
        direction: Direction,
        /// Approaches in that direction.
        n: u64,
    },
    /// A deviation or the target is not finite.
    #[error("target {target_um} um: a value is not finite")]
    NotFinite {
        /// The target, µm.
        target_um: f64,
    },
}

/// The statistics of one target `P_i`, µm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetStats {
    /// `P_i`.
    pub target_um: f64,
    /// Approaches ↑.
    pub n_up: u64,
    /// Approaches ↓.
    pub n_down: u64,
    /// `x̄_i↑`.
    pub mean_up_um: f64,
    /// `x̄_i↓`.
    pub mean_down_um: f64,
    /// `x̄_i = (x̄_i↑ + x̄_i↓) / 2`.
    pub mean_um: f64,
    /// Reversal value `B_i = x̄_i↑ − x̄_i↓`.
    pub reversal_um: f64,
    /// `s_i↑`.
    pub sd_up_um: f64,
    /// `s_i↓`.
    pub sd_down_um: f64,
    /// `R_i↑ = 4 s_i↑`.
    pub repeatability_up_um: f64,
    /// `R_i↓ = 4 s_i↓`.
    pub repeatability_down_um: f64,
    /// `R_i = max(2 s_i↑ + 2 s_i↓ + |B_i|, R_i↑, R_i↓)`.
    pub repeatability_um: f64,
}

/// ISO 230-2 statistics of a bidirectional run, µm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iso230 {
    /// Per target, in input order.
    pub targets: Vec<TargetStats>,
    /// `B = max_i |B_i|`.
    pub reversal_um: f64,
    /// `B̄ = (1/m) Σ_i B_i` (signed).
    pub mean_reversal_um: f64,
    /// `R↑ = max_i R_i↑`.
    pub repeatability_up_um: f64,
    /// `R↓ = max_i R_i↓`.
    pub repeatability_down_um: f64,
    /// `R = max_i R_i` (not `R↑`).
    pub repeatability_um: f64,
    /// `E↑ = max_i x̄_i↑ − min_i x̄_i↑`.
    pub systematic_up_um: f64,
    /// `E↓ = max_i x̄_i↓ − min_i x̄_i↓`.
    pub systematic_down_um: f64,
    /// `E = max(x̄_i↑, x̄_i↓) − min(x̄_i↑, x̄_i↓)` over all targets and both directions.
    pub systematic_um: f64,
    /// `M = max_i x̄_i − min_i x̄_i`.
    pub mean_bidirectional_um: f64,
    /// `A↑ = max_i (x̄_i↑ + 2 s_i↑) − min_i (x̄_i↑ − 2 s_i↑)`.
    pub accuracy_up_um: f64,
    /// `A↓ = max_i (x̄_i↓ + 2 s_i↓) − min_i (x̄_i↓ − 2 s_i↓)`.
    pub accuracy_down_um: f64,
    /// `A = max(x̄_i↑ + 2 s_i↑, x̄_i↓ + 2 s_i↓) − min(x̄_i↑ − 2 s_i↑, x̄_i↓ − 2 s_i↓)`
    /// over all targets and both directions.
    pub accuracy_um: f64,
}

fn max(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(f64::NEG_INFINITY, f64::max)
}

fn min(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(f64::INFINITY, f64::min)
}

/// Mean and SD of one direction of a target.
fn direction_stats(
    target_um: f64,
    direction: Direction,
    m: &Moments,
) -> Result<(f64, f64), Iso230Error> {
    if m.n() < 2 {
        return Err(Iso230Error::TooFewApproaches {
            target_um,
            direction,
            n: m.n(),
        });
    }
    m.mean()
        .zip(m.sd())
        .ok_or(Iso230Error::NotFinite { target_um })
}

fn target_stats(t: &Target) -> Result<TargetStats, Iso230Error> {
    if !t.target_um.is_finite() {
        return Err(Iso230Error::NotFinite {
            target_um: t.target_um,
        });
    }
    let (mean_up_um, sd_up_um) = direction_stats(t.target_um, Direction::Up, &t.up)?;
    let (mean_down_um, sd_down_um) = direction_stats(t.target_um, Direction::Down, &t.down)?;
    let reversal_um = mean_up_um - mean_down_um;
    let repeatability_up_um = 4.0 * sd_up_um;
    let repeatability_down_um = 4.0 * sd_down_um;
    Ok(TargetStats {
        target_um: t.target_um,
        n_up: t.up.n(),
        n_down: t.down.n(),
        mean_up_um,
        mean_down_um,
        mean_um: (mean_up_um + mean_down_um) / 2.0,
        reversal_um,
        sd_up_um,
        sd_down_um,
        repeatability_up_um,
        repeatability_down_um,
        repeatability_um: (2.0 * sd_up_um + 2.0 * sd_down_um + reversal_um.abs())
            .max(repeatability_up_um)
            .max(repeatability_down_um),
    })
}

/// The ISO 230-2 bidirectional statistics of `targets`. Needs at least one target and
/// at least 2 approaches in each direction of each target.
pub fn iso230_2(targets: &[Target]) -> Result<Iso230, Iso230Error> {
    if targets.is_empty() {
        return Err(Iso230Error::NoTargets);
    }
    let ts = targets
        .iter()
        .map(target_stats)
        .collect::<Result<Vec<_>, _>>()?;
    let up = || ts.iter().map(|t| t.mean_up_um);
    let down = || ts.iter().map(|t| t.mean_down_um);
    let hi_up = || ts.iter().map(|t| t.mean_up_um + 2.0 * t.sd_up_um);
    let lo_up = || ts.iter().map(|t| t.mean_up_um - 2.0 * t.sd_up_um);
    let hi_down = || ts.iter().map(|t| t.mean_down_um + 2.0 * t.sd_down_um);
    let lo_down = || ts.iter().map(|t| t.mean_down_um - 2.0 * t.sd_down_um);
    let stats = Iso230 {
        reversal_um: max(ts.iter().map(|t| t.reversal_um.abs())),
        mean_reversal_um: ts.iter().map(|t| t.reversal_um).sum::<f64>() / ts.len() as f64,
        repeatability_up_um: max(ts.iter().map(|t| t.repeatability_up_um)),
        repeatability_down_um: max(ts.iter().map(|t| t.repeatability_down_um)),
        repeatability_um: max(ts.iter().map(|t| t.repeatability_um)),
        systematic_up_um: max(up()) - min(up()),
        systematic_down_um: max(down()) - min(down()),
        systematic_um: max(up().chain(down())) - min(up().chain(down())),
        mean_bidirectional_um: max(ts.iter().map(|t| t.mean_um))
            - min(ts.iter().map(|t| t.mean_um)),
        accuracy_up_um: max(hi_up()) - min(lo_up()),
        accuracy_down_um: max(hi_down()) - min(lo_down()),
        accuracy_um: max(hi_up().chain(hi_down())) - min(lo_up().chain(lo_down())),
        targets: ts,
    };
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12
    }

    /// m = 2 targets, n = 3 approaches per direction (m ≠ n, so dividing by the wrong
    /// one shows).
    ///
    /// P1 = 0:  ↑ [1, 2, 3]   → x̄↑ = 6/3 = 2,   s↑ = sqrt((1+0+1)/2) = 1
    ///          ↓ [−4, −2, 0] → x̄↓ = −6/3 = −2, s↓ = sqrt((4+0+4)/2) = 2
    ///          x̄ = 0, B = 2 − (−2) = 4, R↑ = 4, R↓ = 8,
    ///          R = max(2·1 + 2·2 + 4 = 10, 4, 8) = 10
    /// P2 = 10: ↑ [3, 5, 7]   → x̄↑ = 5, s↑ = sqrt((4+0+4)/2) = 2
    ///          ↓ [3, 4, 5]   → x̄↓ = 4, s↓ = 1
    ///          x̄ = 4.5, B = 1, R↑ = 8, R↓ = 4, R = max(4 + 2 + 1 = 7, 8, 4) = 8
    fn two_targets() -> Vec<Target> {
        vec![
            Target::from_deviations(0.0, &[1.0, 2.0, 3.0], &[-4.0, -2.0, 0.0]),
            Target::from_deviations(10.0, &[3.0, 5.0, 7.0], &[3.0, 4.0, 5.0]),
        ]
    }

    #[test]
    fn per_target_by_hand() {
        let s = iso230_2(&two_targets()).unwrap();
        let [t1, t2] = [s.targets[0], s.targets[1]];
        // Means over n = 3, not m = 2 (which would give 6/2 = 3 for P1↑).
        assert!(close(t1.mean_up_um, 2.0) && close(t1.mean_down_um, -2.0));
        assert!(close(t1.sd_up_um, 1.0) && close(t1.sd_down_um, 2.0));
        assert!(close(t1.mean_um, 0.0) && close(t1.reversal_um, 4.0));
        assert!(close(t1.repeatability_up_um, 4.0) && close(t1.repeatability_down_um, 8.0));
        assert!(close(t1.repeatability_um, 10.0));
        assert!(close(t2.mean_up_um, 5.0) && close(t2.mean_down_um, 4.0));
        assert!(close(t2.mean_um, 4.5) && close(t2.reversal_um, 1.0));
        assert!(close(t2.repeatability_um, 8.0));
        assert_eq!((t1.n_up, t1.n_down), (3, 3));
    }

    #[test]
    fn axis_values_by_hand() {
        let s = iso230_2(&two_targets()).unwrap();
        // B = max(|4|, |1|) = 4; B̄ = (4 + 1)/m = 5/2 = 2.5 (not 5/n = 5/3).
        assert!(close(s.reversal_um, 4.0));
        assert!(close(s.mean_reversal_um, 2.5));
        // R↑ = max(4, 8) = 8; R↓ = max(8, 4) = 8; R = max(10, 8) = 10 (R ≠ R↑).
        assert!(close(s.repeatability_up_um, 8.0));
        assert!(close(s.repeatability_down_um, 8.0));
        assert!(close(s.repeatability_um, 10.0));
        // E↑ = 5 − 2 = 3; E↓ = 4 − (−2) = 6;
        // E = max(2, 5, −2, 4) − min(2, 5, −2, 4) = 5 − (−2) = 7
        // (max − max would give 0; E is neither E↑ nor E↓).
        assert!(close(s.systematic_up_um, 3.0));
        assert!(close(s.systematic_down_um, 6.0));
        assert!(close(s.systematic_um, 7.0));
        // M = max(0, 4.5) − min(0, 4.5) = 4.5.
        assert!(close(s.mean_bidirectional_um, 4.5));
        // A↑ = max(2+2, 5+4) − min(2−2, 5−4) = 9 − 0 = 9;
        // A↓ = max(−2+4, 4+2) − min(−2−4, 4−2) = 6 − (−6) = 12;
        // A = max(4, 9, 2, 6) − min(0, 1, −6, 2) = 9 − (−6) = 15.
        assert!(close(s.accuracy_up_um, 9.0));
        assert!(close(s.accuracy_down_um, 12.0));
        assert!(close(s.accuracy_um, 15.0));
    }

    #[test]
    fn accuracy_is_a_span_wherever_the_bands_lie() {
        // s = 0 (two equal deviations a direction), so the ±2s bands are the means:
        // up 3 and 5, down 1 and 2 µm. A↑ = 5 − 3 = 2, A↓ = 2 − 1 = 1,
        // A = max(3, 5, 1, 2) − min(3, 5, 1, 2) = 5 − 1 = 4 (none of them is anchored
        // at 0, where a sum and a difference would agree).
        let t = [
            Target::from_deviations(0.0, &[3.0, 3.0], &[1.0, 1.0]),
            Target::from_deviations(5.0, &[5.0, 5.0], &[2.0, 2.0]),
        ];
        let s = iso230_2(&t).unwrap();
        assert!(close(s.accuracy_up_um, 2.0), "{}", s.accuracy_up_um);
        assert!(close(s.accuracy_down_um, 1.0), "{}", s.accuracy_down_um);
        assert!(close(s.accuracy_um, 4.0), "{}", s.accuracy_um);
        assert!(close(s.systematic_up_um, 2.0) && close(s.systematic_down_um, 1.0));
        assert!(close(s.systematic_um, 4.0));
    }

    #[test]
    fn reversal_takes_the_absolute_value_and_mean_keeps_the_sign() {
        // B_1 = mean[1, 1] − mean[0, 0] = 1; B_2 = mean[0, 0] − mean[3, 3] = −3.
        // B = max(1, 3) = 3 (max of signed B_i would be 1); B̄ = (1 − 3)/2 = −1.
        // s = 0 everywhere, so R_i = |B_i|: R = 3 while R↑ = R↓ = 0.
        let t = [
            Target::from_deviations(0.0, &[1.0, 1.0], &[0.0, 0.0]),
            Target::from_deviations(5.0, &[0.0, 0.0], &[3.0, 3.0]),
        ];
        let s = iso230_2(&t).unwrap();
        assert!(close(s.reversal_um, 3.0));
        assert!(close(s.mean_reversal_um, -1.0));
        assert!(close(s.repeatability_um, 3.0));
        assert!(close(s.repeatability_up_um, 0.0));
    }

    #[test]
    fn merged_cycles_equal_one_group() {
        // Two cycles pushed separately and merged give the same statistics.
        let mut a = Target::from_deviations(0.0, &[1.0, 2.0], &[-4.0, -2.0]);
        let b = Target::from_deviations(0.0, &[3.0], &[0.0]);
        a.up.merge(&b.up);
        a.down.merge(&b.down);
        let t2 = two_targets()[1];
        let merged = iso230_2(&[a, t2]).unwrap();
        let direct = iso230_2(&two_targets()).unwrap();
        assert!(close(merged.accuracy_um, direct.accuracy_um));
        assert!(close(merged.repeatability_um, direct.repeatability_um));
    }

    #[test]
    fn refuses_what_it_cannot_compute() {
        assert_eq!(iso230_2(&[]), Err(Iso230Error::NoTargets));
        let one = [Target::from_deviations(2.0, &[1.0, 2.0], &[1.0])];
        assert_eq!(
            iso230_2(&one),
            Err(Iso230Error::TooFewApproaches {
                target_um: 2.0,
                direction: Direction::Down,
                n: 1
            })
        );
        let nan = [Target::from_deviations(2.0, &[1.0, f64::NAN], &[1.0, 2.0])];
        assert_eq!(
            iso230_2(&nan),
            Err(Iso230Error::NotFinite { target_um: 2.0 })
        );
    }

    #[test]
    fn single_target_has_zero_spreads() {
        // m = 1: E↑ = E↓ = M = 0; E = |x̄↑ − x̄↓| = |2 − (−2)| = 4 = B.
        let s = iso230_2(&two_targets()[..1]).unwrap();
        assert!(close(s.systematic_up_um, 0.0));
        assert!(close(s.mean_bidirectional_um, 0.0));
        assert!(close(s.systematic_um, 4.0));
        serde_json::to_string(&s).unwrap();
    }
}
