//! A run's ISO 230-2 and VDI/VDE 3441 positioning figures ([`Positioning`], the
//! report's `iso230_2` object), from its captured points: which runs qualify, the
//! deviation of each point, the grouping by target and direction.
//!
//! # Definitions
//!
//! - **Qualifying run.** Points in both approach directions and at least 2 cycles
//!   (distinct `cycle` values). A run in one direction, or up and down once (a
//!   hysteresis sweep: no repeated approach, so no SD), is not an ISO 230-2 run and
//!   gets no figures and no warning; a run with both directions and several cycles
//!   that lacks something (a target approached fewer than 2 times in a direction, no
//!   output reading, no reference ratio) gets no figures and a warning saying why
//!   ([`PositioningError`]).
//! - **Target.** `P_i` is a commanded input, µm of screw travel relative to the run's
//!   first point (`commanded_input_um` of the points). Points whose commanded inputs
//!   agree within [`TARGET_TOLERANCE_UM`] are the same target.
//! - **Deviation.** `x_ij = output − ratio · commanded input`, µm of output, where the
//!   output is the axis-under-test reading (`x_um` of an x run, `y_um` of a y run),
//!   relative to the first point like every displacement of a report. So the first
//!   point's deviation is 0 by construction: the datum is the first approach of the
//!   first target. A constant datum shifts every `x̄_i` alike and leaves `B`, `E`,
//!   `M`, `R` and `A` (differences of means and spreads) unchanged.
//! - **Reference ratio** ([`Reference`]). `ls_slope`: the run's least-squares slope of
//!   the output on `input_um` (the report's `ratio.slope`); the deviations are then
//!   the positioning error left after the best straight-line scale, what a
//!   compensation table corrects. `nominal`: a ratio given by the caller (the stage
//!   description's); the deviations then include the scale error.
//! - **Statistics.** Those of [`iso230`](super::iso230) (means over each group's own
//!   n, sample SDs with n − 1) and [`vdi3441`](super::vdi3441) on the same groups.

use super::iso230::{iso230_2, Iso230, Iso230Error, Target};
use super::moments::Moments;
use super::vdi3441::{vdi3441, Vdi3441};
use crate::model::{Axis, Direction, Point, Role};
use serde::{Deserialize, Serialize};

/// Commanded inputs closer than this are the same target, µm (the commands of one
/// target are the same angle, so they agree to rounding).
pub const TARGET_TOLERANCE_UM: f64 = 1e-6;

/// Which ratio turns a commanded input into the output it should give.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// The run's least-squares slope of the output on the input.
    LsSlope,
    /// A nominal ratio given by the caller (the stage description).
    Nominal,
}

impl Reference {
    /// The JSON name.
    pub fn as_str(self) -> &'static str {
        match self {
            Reference::LsSlope => "ls_slope",
            Reference::Nominal => "nominal",
        }
    }
}

/// The ISO 230-2 and VDI/VDE 3441 figures of a run (report key `iso230_2`), µm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Positioning {
    /// Which ratio the deviations are against.
    pub reference: Reference,
    /// That ratio (output µm per input µm).
    pub ratio: f64,
    /// The output the deviations are of (the axis-under-test role).
    pub output: Role,
    /// Distinct cycles of the run.
    pub cycles: u32,
    /// Per target (`target_um` = the commanded input `P_i`, µm relative to the first
    /// point) and for the axis, as [`Iso230`] defines them.
    #[serde(flatten)]
    pub iso: Iso230,
    /// The VDI/VDE 3441 figures of the same groups.
    pub vdi3441: Vdi3441,
}

/// Why a run that looks bidirectional gets no figures.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PositioningError {
    /// A point has no reading of the output.
    #[error("the point of command {} has no {role} reading", crate::model::command_number(*.command_id))]
    NoOutput {
        /// The point's command.
        command_id: u64,
        /// The output role.
        role: Role,
    },
    /// The reference ratio is missing or not finite.
    #[error("no finite {reference} ratio")]
    NoRatio {
        /// Which one.
        reference: &'static str,
    },
    /// The grouped deviations could not be evaluated.
    #[error("{0}")]
    Stats(#[from] Iso230Error),
}

/// The positioning figures of a run's points, against `ratio` (`reference` says which
/// ratio it is). `Ok(None)`: the run is not an ISO 230-2 run (one direction, or a
/// single cycle).
pub fn positioning(
    axis: Axis,
    points: &[Point],
    reference: Reference,
    ratio: Option<f64>,
) -> Result<Option<Positioning>, PositioningError> {
    let has = |d: Direction| points.iter().any(|p| p.direction == d);
    if !(has(Direction::Up) && has(Direction::Down)) {
        return Ok(None);
    }
    let mut cycles: Vec<u32> = points.iter().map(|p| p.cycle).collect();
    cycles.sort_unstable();
    cycles.dedup();
    let n_cycles = cycles.len() as u32;
    if n_cycles < 2 {
        return Ok(None);
    }
    let ratio = ratio
        .filter(|r| r.is_finite())
        .ok_or(PositioningError::NoRatio {
            reference: reference.as_str(),
        })?;
    let role = axis.role();
    // Targets in increasing commanded input; each point joins the first target within
    // the tolerance.
    let mut targets: Vec<Target> = Vec::new();
    let mut order: Vec<&Point> = points.iter().collect();
    order.sort_by(|a, b| a.commanded_input_um.total_cmp(&b.commanded_input_um));
    for p in order {
        let out = p.get(role).ok_or(PositioningError::NoOutput {
            command_id: p.command_id,
            role,
        })?;
        let deviation = out - ratio * p.commanded_input_um;
        let t = match targets.last_mut() {
            Some(t) if (p.commanded_input_um - t.target_um).abs() <= TARGET_TOLERANCE_UM => t,
            _ => {
                targets.push(Target {
                    target_um: p.commanded_input_um,
                    up: Moments::default(),
                    down: Moments::default(),
                });
                targets.last_mut().expect("just pushed")
            }
        };
        match p.direction {
            Direction::Up => t.up.push(deviation),
            Direction::Down => t.down.push(deviation),
        }
    }
    let iso = iso230_2(&targets)?;
    let vdi = vdi3441(&iso.targets).ok_or(Iso230Error::NoTargets)?;
    Ok(Some(Positioning {
        reference,
        ratio,
        output: role,
        cycles: n_cycles,
        iso,
        vdi3441: vdi,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12
    }

    fn point(id: u64, dir: Direction, cycle: u32, cmd: f64, x: f64) -> Point {
        Point {
            command_id: id,
            direction: dir,
            cycle,
            commanded_input_um: cmd,
            input_um: cmd,
            x_um: Some(x),
            y_um: Some(0.0),
            z_um: None,
            samples: 1,
            settle_s: 0.0,
            noise_sd_um: None,
        }
    }

    /// 2 targets (0 and 100 µm of input) × 2 directions × 3 cycles, ratio 0.5, in the
    /// twin's order (up 0, 100; down 100, 0). Outputs and deviations x − 0.5·input:
    ///
    /// | target | dir | outputs (cycles 0, 1, 2) | deviations |
    /// |---|---|---|---|
    /// | 0   | ↑ | 0, 0.2, 0.4    | 0, 0.2, 0.4    → x̄ 0.2, s 0.2 |
    /// | 100 | ↑ | 51, 51, 51     | 1, 1, 1        → x̄ 1,   s 0   |
    /// | 100 | ↓ | 50, 50.5, 51   | 0, 0.5, 1      → x̄ 0.5, s 0.5 |
    /// | 0   | ↓ | −1, −1, −1     | −1, −1, −1     → x̄ −1,  s 0   |
    ///
    /// B_0 = 0.2 − (−1) = 1.2, B_100 = 1 − 0.5 = 0.5: B = 1.2, B̄ = 0.85.
    /// x̄_0 = −0.4, x̄_100 = 0.75: M = 1.15. E = max(0.2, 1, 0.5, −1) − min = 2.
    /// R_0 = max(2·0.2 + 0 + 1.2 = 1.6, 0.8, 0) = 1.6, R_100 = max(0 + 1 + 0.5, 0, 2) = 2.
    /// A = max(0.6, 1, 1.5, −1) − min(−0.2, 1, −0.5, −1) = 1.5 + 1 = 2.5.
    fn run() -> Vec<Point> {
        let mut v = Vec::new();
        let up0 = [0.0, 0.2, 0.4];
        let dn100 = [50.0, 50.5, 51.0];
        for c in 0..3u32 {
            let id = 4 * c as u64;
            v.push(point(id, Direction::Up, c, 0.0, up0[c as usize]));
            v.push(point(id + 1, Direction::Up, c, 100.0, 51.0));
            v.push(point(id + 2, Direction::Down, c, 100.0, dn100[c as usize]));
            v.push(point(id + 3, Direction::Down, c, 0.0, -1.0));
        }
        v
    }

    #[test]
    fn deviations_grouping_and_figures_by_hand() {
        let p = positioning(Axis::X, &run(), Reference::LsSlope, Some(0.5))
            .unwrap()
            .unwrap();
        assert_eq!(
            (p.output, p.cycles, p.reference),
            (Role::X, 3, Reference::LsSlope)
        );
        let [t0, t1] = [p.iso.targets[0], p.iso.targets[1]];
        assert!(close(t0.target_um, 0.0) && close(t1.target_um, 100.0));
        assert_eq!((t0.n_up, t0.n_down, t1.n_up, t1.n_down), (3, 3, 3, 3));
        assert!(close(t0.mean_up_um, 0.2) && close(t0.sd_up_um, 0.2));
        assert!(close(t0.mean_down_um, -1.0) && close(t0.sd_down_um, 0.0));
        assert!(close(t1.mean_up_um, 1.0) && close(t1.mean_down_um, 0.5));
        assert!(close(t1.sd_down_um, 0.5));
        let s = &p.iso;
        assert!(close(s.reversal_um, 1.2) && close(s.mean_reversal_um, 0.85));
        assert!(close(s.mean_bidirectional_um, 1.15) && close(s.systematic_um, 2.0));
        assert!(close(s.repeatability_um, 2.0) && close(s.accuracy_um, 2.5));
        // VDI: s̄_0 = 0.1, Ps_0 = 0.6; s̄_100 = 0.25, Ps_100 = 1.5: Ps = 1.5.
        // P = max(−0.4 + (1.2 + 0.6)/2, 0.75 + (0.5 + 1.5)/2)
        //   − min(−0.4 − 0.9, 0.75 − 1) = 1.75 − (−1.3) = 3.05.
        assert!(close(p.vdi3441.positional_scatter_um, 1.5));
        assert!(close(p.vdi3441.positional_uncertainty_um, 3.05));
    }

    #[test]
    fn the_ratio_is_the_one_given() {
        // Ratio 0.49: every deviation grows by 0.01 × input, i.e. +1 at 100 µm, 0 at 0.
        let p = positioning(Axis::X, &run(), Reference::Nominal, Some(0.49))
            .unwrap()
            .unwrap();
        assert_eq!(p.reference, Reference::Nominal);
        assert!(close(p.iso.targets[1].mean_up_um, 2.0));
        assert!(close(p.iso.targets[0].mean_up_um, 0.2));
    }

    #[test]
    fn one_direction_or_one_cycle_is_not_an_iso_run() {
        let up: Vec<Point> = run()
            .into_iter()
            .filter(|p| p.direction == Direction::Up)
            .collect();
        assert_eq!(
            positioning(Axis::X, &up, Reference::LsSlope, Some(0.5)),
            Ok(None)
        );
    }

    #[test]
    fn two_cycles_are_an_iso_run() {
        // Cycles 0 and 1 of the run: the fewest that give repeatability (n = 2 a
        // direction and target).
        let two: Vec<Point> = run().into_iter().filter(|p| p.cycle < 2).collect();
        let p = positioning(Axis::X, &two, Reference::LsSlope, Some(0.5))
            .unwrap()
            .expect("two cycles in both directions are an ISO 230-2 run");
        assert_eq!(p.cycles, 2);
    }

    #[test]
    fn what_a_bidirectional_run_lacks_is_named() {
        let one: Vec<Point> = run().into_iter().filter(|p| p.cycle == 0).collect();
        // Up and down once: a hysteresis sweep, not an ISO run (no figures, no error).
        assert_eq!(
            positioning(Axis::X, &one, Reference::LsSlope, Some(0.5)),
            Ok(None)
        );
        // The 0 µm target approached downwards only in cycle 2.
        let short: Vec<Point> = run()
            .into_iter()
            .filter(|p| {
                !(p.commanded_input_um == 0.0 && p.direction == Direction::Down && p.cycle < 2)
            })
            .collect();
        let e = positioning(Axis::X, &short, Reference::LsSlope, Some(0.5)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "target 0 um, direction down: 1 approaches, need at least 2"
        );
        assert_eq!(
            positioning(Axis::X, &run(), Reference::LsSlope, None),
            Err(PositioningError::NoRatio {
                reference: "ls_slope"
            })
        );
        let mut no_y = run();
        no_y[3].y_um = None;
        assert_eq!(
            positioning(Axis::Y, &no_y, Reference::LsSlope, Some(0.5)),
            Err(PositioningError::NoOutput {
                command_id: 3,
                role: Role::Y
            })
        );
    }
}
