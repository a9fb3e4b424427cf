//! Why a statistic is undefined, and the collector that turns those reasons into a
//! run's `warnings`.

use crate::model::Role;

/// The reason a statistic could not be computed. Its `Display` is the sentence that
/// goes into `warnings`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Undefined {
    /// Some points lack the role's displacement (no sensor), or it is not finite.
    #[error("{role}_um missing or not finite at {missing} of {n} points")]
    Missing {
        /// The role.
        role: Role,
        /// Points without a finite value.
        missing: usize,
        /// Points of the run.
        n: usize,
    },
    /// Some points lack the role's within-window noise SD.
    #[error("noise_sd_um.{role} missing or not finite at {missing} of {n} points")]
    MissingNoise {
        /// The role.
        role: Role,
        /// Points without a finite noise SD.
        missing: usize,
        /// Points of the run.
        n: usize,
    },
    /// The run has fewer points than the statistic needs.
    #[error("{n} point{}, need at least {need}", if *n == 1 { "" } else { "s" })]
    TooFewPoints {
        /// Points of the run.
        n: usize,
        /// Points the statistic needs.
        need: usize,
    },
    /// `input_um` takes one value only (Sxx = 0, or a zero input stroke).
    #[error("input_um has zero range")]
    ZeroInputRange,
    /// Every point commands the same input: what `input_um` spans is noise, and a line
    /// through noise is no ratio.
    #[error("every point commands the same input (commanded_input_um spans 0 um over {n} points): a run without an input span has no ratio")]
    NoCommandedSpan {
        /// Points of the run.
        n: usize,
    },
    /// The role's displacement is constant, so `SST = 0`.
    #[error("{role}_um is constant (SST = 0)")]
    ConstantOutput {
        /// The role.
        role: Role,
    },
    /// The reduction ratio's slope is exactly zero (cross-coupling divides by it).
    #[error("ratio.slope is 0")]
    ZeroRatioSlope,
    /// The arithmetic overflowed.
    #[error("the result is not finite")]
    NotFinite,
}

/// Collects `(key, reason)` for every null of a result and renders them as warnings,
/// one per distinct reason, in order of first appearance:
/// `"ratio.slope, errors.x: 1 point, need at least 2"`.
#[derive(Debug, Default)]
pub(crate) struct Nulls {
    entries: Vec<(String, Undefined)>,
}

impl Nulls {
    /// `Some(v)` for `Ok(v)`; records `key` with the reason for `Err` and gives `None`.
    pub(crate) fn take<T>(&mut self, key: impl Into<String>, v: Result<T, Undefined>) -> Option<T> {
        match v {
            Ok(v) => Some(v),
            Err(reason) => {
                self.entries.push((key.into(), reason));
                None
            }
        }
    }

    /// The warnings: keys grouped by reason.
    pub(crate) fn into_warnings(self) -> Vec<String> {
        let mut groups: Vec<(Undefined, Vec<String>)> = Vec::new();
        for (key, reason) in self.entries {
            match groups.iter_mut().find(|(r, _)| *r == reason) {
                Some((_, keys)) => keys.push(key),
                None => groups.push((reason, vec![key])),
            }
        }
        groups
            .into_iter()
            .map(|(reason, keys)| format!("{}: {reason}", keys.join(", ")))
            .collect()
    }
}

/// `Ok(v)` when `v` is finite, else [`Undefined::NotFinite`].
pub(crate) fn finite_or(v: f64) -> Result<f64, Undefined> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Undefined::NotFinite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_read_as_sentences() {
        let m = Undefined::Missing {
            role: Role::Y,
            missing: 4,
            n: 4,
        };
        assert_eq!(m.to_string(), "y_um missing or not finite at 4 of 4 points");
        let t = Undefined::TooFewPoints { n: 1, need: 2 };
        assert_eq!(t.to_string(), "1 point, need at least 2");
        let t = Undefined::TooFewPoints { n: 2, need: 3 };
        assert_eq!(t.to_string(), "2 points, need at least 3");
        let c = Undefined::ConstantOutput { role: Role::X };
        assert_eq!(c.to_string(), "x_um is constant (SST = 0)");
    }

    #[test]
    fn nulls_group_keys_by_reason() {
        let mut n = Nulls::default();
        let few = || Err::<f64, _>(Undefined::TooFewPoints { n: 1, need: 2 });
        assert_eq!(n.take("a", few()), None);
        assert_eq!(n.take("b", Err::<f64, _>(Undefined::ZeroInputRange)), None);
        assert_eq!(n.take("c", few()), None);
        assert_eq!(n.take("d", Ok(1.0)), Some(1.0));
        assert_eq!(
            n.into_warnings(),
            vec![
                "a, c: 1 point, need at least 2".to_string(),
                "b: input_um has zero range".to_string(),
            ]
        );
    }
}
