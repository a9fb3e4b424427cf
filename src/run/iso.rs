//! A run's ISO 230-2 figures: evaluated when the run is analysed (with the warning
//! when a bidirectional run lacks something), and evaluated again against another
//! reference ratio (`--iso-reference nominal`). The arithmetic is
//! `analysis::positioning`'s.

use crate::analysis::{positioning, Positioning, Reference, RunStats};
use crate::model::{Axis, Point};
use crate::report::{Report, RunReport};

/// The run's figures against its least-squares slope; a warning in `stats` when the
/// run is bidirectional but cannot be evaluated.
pub fn evaluate(axis: Axis, points: &[Point], stats: &mut RunStats) -> Option<Positioning> {
    match positioning(axis, points, Reference::LsSlope, stats.ratio.slope) {
        Ok(p) => p,
        Err(e) => {
            stats.warnings.push(format!("iso230_2 not computed: {e}"));
            None
        }
    }
}

impl RunReport {
    /// Re-evaluates `iso230_2` against a nominal ratio (`--iso-reference nominal`).
    /// Does nothing to a run without the figures; a failure is a warning of the run.
    pub fn set_iso_nominal(&mut self, ratio: f64) {
        if self.iso230_2.is_none() {
            return;
        }
        match positioning(self.axis, &self.points, Reference::Nominal, Some(ratio)) {
            Ok(p) => self.iso230_2 = p,
            Err(e) => {
                self.iso230_2 = None;
                self.stats.warnings.push(format!(
                    "iso230_2 not computed against the nominal ratio: {e}"
                ));
            }
        }
    }
}

impl Report {
    /// Re-evaluates every run's `iso230_2` against the nominal ratio: the stage
    /// description's analytical ratio (Table 3's analytical row), given the sign of
    /// the run's least-squares slope (the model's ratio is a magnitude). Without Table
    /// 3 the figures stay on the least-squares slope and the report says so.
    pub fn use_nominal_iso_reference(&mut self) {
        use crate::stage::table3::Method;
        let nominal = self.table3.as_ref().and_then(|t| {
            t.table
                .rows
                .iter()
                .find(|r| r.method == Method::Analytical)
                .map(|r| r.values.ratio)
        });
        let Some(nominal) = nominal.filter(|r| r.is_finite() && *r != 0.0) else {
            if self.runs.iter().any(|r| r.iso230_2.is_some()) {
                self.warnings.push(
                    "--iso-reference nominal: no analytical ratio from the stage description; ISO 230-2 figures use the least-squares slope".into(),
                );
            }
            return;
        };
        for run in &mut self.runs {
            let sign = run.stats.ratio.slope.map_or(1.0, f64::signum);
            run.set_iso_nominal(nominal.abs() * sign);
        }
    }
}
