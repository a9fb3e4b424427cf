//! Compensation tables: what to command so that the stage reaches the output wanted,
//! per approach direction, from a calibration run.
//!
//! # Definitions
//!
//! The run's points give, per direction `d` and commanded input target `u_i` (µm of
//! screw travel, relative to the run's first point as a report's points are), the mean
//! output `ȳ_d(u_i)` over that target's approaches (its cycles). With a reference ratio
//! `r` (the least-squares slope of the output on the commanded input over every point
//! of the run, both directions, or a nominal ratio given by the caller):
//!
//! - the deviation `e_d(u_i) = ȳ_d(u_i) − r·u_i` (the ISO 230-2 sign: reached minus
//!   wanted, µm of output), and the correction `c_d(u_i) = −e_d(u_i)`;
//! - the wanted output of row `i` is the reference line's `w_i = r·u_i`, and the input to
//!   command for it is `u*_d(w_i)`, the measured curve inverted.
//!
//! **Interpolation rule** (the table's, for any wanted output `w`): `u*_d(w)` is the
//! linear interpolation through the measured points `(ȳ_d(u_j), u_j)` of that direction,
//! between the two whose mean outputs bracket `w`. The measured outputs must rise
//! strictly with the target (a stage that does not move forward cannot be compensated:
//! an error). Within half a target spacing beyond the first or last measured output the
//! end segment is extended; further out the table does not cover `w` (`None`, never a
//! guess).
//!
//! Pure functions of their arguments; the CSV is written by `report::compensation`.

use super::moments::Regression;
use crate::model::Direction;
use serde::Serialize;

/// Targets closer than this (µm of commanded input) are the same target: the repeated
/// cycles of a program command the same angle, so their inputs agree to rounding.
const SAME_TARGET_UM: f64 = 1e-6;

/// One row: a target and direction of the run, and what to command for its wanted
/// output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The approach direction.
    pub direction: Direction,
    /// The commanded input target `u_i`, µm (relative to the run's first point).
    pub target_input_um: f64,
    /// Approaches averaged (the target's cycles in this direction).
    pub approaches: u64,
    /// Mean output `ȳ_d(u_i)`, µm (relative to the run's first point).
    pub mean_output_um: f64,
    /// `e = ȳ − r·u_i`, µm of output.
    pub deviation_um: f64,
    /// `−e`, µm of output: what to add to the wanted output to command it blindly.
    pub correction_um: f64,
    /// `w_i = r·u_i`, µm of output.
    pub wanted_output_um: f64,
    /// `u*_d(w_i)`: the input to command for `w_i`, µm (relative to the run's first
    /// point); `None` when the measured curve does not reach it.
    pub command_input_um: Option<f64>,
}

/// Where the reference ratio comes from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// The least-squares slope of the output on the commanded input, every point.
    LeastSquares,
    /// A ratio given by the caller (e.g. the stage's nominal ratio).
    Nominal,
}

/// A run's compensation table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// The reference ratio `r`, output µm per input µm.
    pub ratio: f64,
    /// Where `r` comes from.
    pub reference: Reference,
    /// Rows by direction (up first), then target.
    pub rows: Vec<Row>,
}

/// Why a run gives no table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompensationError {
    /// Fewer than two points with an output.
    #[error("{0} points with an output: a table needs at least two targets")]
    TooFewPoints(usize),
    /// A commanded input or an output is not finite.
    #[error("point {} (counted from 1): commanded input {input} um, output {output} um: not a finite number", .index + 1)]
    NotFinite {
        /// Index of the point, from 0.
        index: usize,
        /// Its commanded input.
        input: f64,
        /// Its output.
        output: f64,
    },
    /// The reference ratio is not a positive finite number.
    #[error("reference ratio {0}: must be a positive finite number")]
    BadRatio(f64),
    /// The points define no least-squares line (every one commands the same input).
    #[error("every point commands the same input ({0} um): no least-squares ratio to refer the table to (a table needs at least two targets)")]
    NoSlope(f64),
    /// The mean output does not rise with the target in a direction.
    #[error("{direction} approaches: the mean output at target {at_um} um ({y_at} um) is not above the one at {before_um} um ({y_before} um): the table needs an output that rises with the input")]
    NotMonotonic {
        /// The direction.
        direction: &'static str,
        /// The earlier target, µm.
        before_um: f64,
        /// Its mean output.
        y_before: f64,
        /// The target where the output did not rise.
        at_um: f64,
        /// Its mean output.
        y_at: f64,
    },
}

/// The table of points `(direction, commanded input µm, output µm)`, with the reference
/// ratio `nominal` when given, else the least-squares slope over every point. Directions
/// with a single target are left out (nothing to interpolate); none with two is an error.
pub fn table(
    points: &[(Direction, f64, f64)],
    nominal: Option<f64>,
) -> Result<Table, CompensationError> {
    for (index, &(_, input, output)) in points.iter().enumerate() {
        if !(input.is_finite() && output.is_finite()) {
            return Err(CompensationError::NotFinite {
                index,
                input,
                output,
            });
        }
    }
    if points.len() < 2 {
        return Err(CompensationError::TooFewPoints(points.len()));
    }
    let (ratio, reference) = match nominal {
        Some(r) => (r, Reference::Nominal),
        None => {
            let mut reg = Regression::default();
            for &(_, u, y) in points {
                reg.push(u, y);
            }
            let Some(slope) = reg.slope() else {
                return Err(CompensationError::NoSlope(points[0].1));
            };
            (slope, Reference::LeastSquares)
        }
    };
    if !(ratio.is_finite() && ratio > 0.0) {
        return Err(CompensationError::BadRatio(ratio));
    }
    let mut rows = Vec::new();
    for direction in [Direction::Up, Direction::Down] {
        let curve = mean_curve(points, direction);
        if curve.len() < 2 {
            continue;
        }
        for w in curve.windows(2) {
            if w[1].2 <= w[0].2 {
                return Err(CompensationError::NotMonotonic {
                    direction: direction.as_str(),
                    before_um: w[0].0,
                    y_before: w[0].2,
                    at_um: w[1].0,
                    y_at: w[1].2,
                });
            }
        }
        for &(u, n, y) in &curve {
            let wanted = ratio * u;
            rows.push(Row {
                direction,
                target_input_um: u,
                approaches: n,
                mean_output_um: y,
                deviation_um: y - wanted,
                correction_um: wanted - y,
                wanted_output_um: wanted,
                command_input_um: invert(&curve, wanted),
            });
        }
    }
    if rows.is_empty() {
        return Err(CompensationError::TooFewPoints(points.len()));
    }
    Ok(Table {
        ratio,
        reference,
        rows,
    })
}

impl Table {
    /// The input to command for the output `wanted_um` approached in `direction`, by
    /// the table's interpolation rule (module docs); `None` outside what it covers.
    pub fn command_for(&self, direction: Direction, wanted_um: f64) -> Option<f64> {
        let curve: Vec<(f64, u64, f64)> = self
            .rows
            .iter()
            .filter(|r| r.direction == direction)
            .map(|r| (r.target_input_um, r.approaches, r.mean_output_um))
            .collect();
        invert(&curve, wanted_um)
    }
}

/// Per target of `direction`, in rising order: (target, approaches, mean output).
fn mean_curve(points: &[(Direction, f64, f64)], direction: Direction) -> Vec<(f64, u64, f64)> {
    let mut v: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.0 == direction)
        .map(|p| (p.1, p.2))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, u64, f64)> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let u = v[i].0;
        let mut j = i;
        let mut sum = 0.0;
        while j < v.len() && v[j].0 - u <= SAME_TARGET_UM {
            sum += v[j].1;
            j += 1;
        }
        let n = j - i;
        out.push((u, n as u64, sum / n as f64));
        i = j;
    }
    out
}

/// `u*(w)` on a rising curve of (target, n, mean output): linear between the bracketing
/// points, the end segments extended by half their target spacing, else `None`.
fn invert(curve: &[(f64, u64, f64)], w: f64) -> Option<f64> {
    if curve.len() < 2 || !w.is_finite() {
        return None;
    }
    let seg = curve
        .windows(2)
        .position(|s| w <= s[1].2)
        .unwrap_or(curve.len() - 2);
    let (a, b) = (curve[seg], curve[seg + 1]);
    let u = a.0 + (w - a.2) * (b.0 - a.0) / (b.2 - a.2);
    let (first, last) = (curve[0], curve[curve.len() - 1]);
    let lo = first.0 - 0.5 * (curve[1].0 - first.0);
    let hi = last.0 + 0.5 * (last.0 - curve[curve.len() - 2].0);
    (lo..=hi).contains(&u).then_some(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Direction::{Down, Up};

    /// Up: targets 0, 10, 20 µm reached at 0, 3.1, 6.3 (two cycles at 10: 3.0 and 3.2);
    /// down: 10 → 2.9, 20 → 6.1. Nominal ratio 0.31.
    fn run() -> Vec<(Direction, f64, f64)> {
        vec![
            (Up, 0.0, 0.0),
            (Up, 10.0, 3.0),
            (Up, 10.0, 3.2),
            (Up, 20.0, 6.3),
            (Down, 20.0, 6.1),
            (Down, 10.0, 2.9),
        ]
    }

    /// Three points at one target: no line, so no least-squares reference, and the
    /// error says why instead of "reference ratio NaN".
    #[test]
    fn one_target_has_no_least_squares_reference() {
        let pts = [(Up, 10.0, 3.0), (Up, 10.0, 3.1), (Up, 10.0, 3.2)];
        let e = table(&pts, None).unwrap_err();
        assert_eq!(e, CompensationError::NoSlope(10.0));
        let text = e.to_string();
        assert!(!text.contains("NaN"), "{text}");
        assert!(
            text.contains("every point commands the same input (10 um)"),
            "{text}"
        );
    }

    #[test]
    fn rows_by_hand_with_the_nominal_ratio() {
        let t = table(&run(), Some(0.31)).unwrap();
        assert_eq!(t.reference, Reference::Nominal);
        assert_eq!(t.rows.len(), 5);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        // Up, 10 µm: mean (3.0 + 3.2)/2 = 3.1, wanted 0.31·10 = 3.1: deviation 0.
        let r = &t.rows[1];
        assert_eq!(
            (r.direction, r.target_input_um, r.approaches),
            (Up, 10.0, 2)
        );
        assert!(close(r.mean_output_um, 3.1) && close(r.deviation_um, 0.0));
        // Up, 20 µm: 6.3 − 6.2 = +0.1 deviation, −0.1 correction. Wanted 6.2 lies on
        // the segment (10, 3.1)–(20, 6.3): u* = 10 + (6.2 − 3.1)·10/3.2 = 19.6875.
        let r = &t.rows[2];
        assert!(close(r.deviation_um, 0.1) && close(r.correction_um, -0.1));
        assert!(close(r.command_input_um.unwrap(), 19.6875));
        // Down, 10 µm: 2.9 − 3.1 = −0.2. Wanted 3.1 on the down curve (10, 2.9)–(20, 6.1):
        // u* = 10 + (3.1 − 2.9)·10/3.2 = 10.625.
        let r = &t.rows[3];
        assert_eq!(r.direction, Down);
        assert!(close(r.deviation_um, -0.2) && close(r.correction_um, 0.2));
        assert!(close(r.command_input_um.unwrap(), 10.625));
        // Up, 0 µm: wanted 0 = the first mean output exactly: u* = 0.
        assert!(close(t.rows[0].command_input_um.unwrap(), 0.0));
    }

    #[test]
    fn least_squares_reference_and_the_interpolation_bounds() {
        // y = 0.3·u + 0.01·u² on 0, 10, 20, 30 (up only): 0, 4, 10, 18.
        let pts: Vec<_> = [0.0, 10.0, 20.0, 30.0]
            .iter()
            .map(|&u| (Up, u, 0.3 * u + 0.01 * u * u))
            .collect();
        let t = table(&pts, None).unwrap();
        // LS slope: mean u 15, mean y 8; Sxy = (−15)(−8) + (−5)(−4) + 5·2 + 15·10 = 300,
        // Sxx = 225 + 25 + 25 + 225 = 500: r = 0.6.
        assert!((t.ratio - 0.6).abs() < 1e-12);
        assert_eq!(t.reference, Reference::LeastSquares);
        // Wanted 0.6·30 = 18 = the last output: u* = 30.
        assert!((t.rows[3].command_input_um.unwrap() - 30.0).abs() < 1e-12);
        // Wanted 0.6·10 = 6 between (10, 4) and (20, 10): 10 + 2·10/6 = 13.333…
        assert!((t.rows[1].command_input_um.unwrap() - (10.0 + 20.0 / 6.0)).abs() < 1e-12);
        // Beyond the last output the end segment (20, 10)–(30, 18) extends by half a
        // spacing (to u = 35, y = 22), no further: 21.6 → 34.5, 22.5 → none; below the
        // first, (0, 0)–(10, 4) to u = −5 (y = −2): −2 → −5, −2.4 → none.
        assert!((t.command_for(Up, 21.6).unwrap() - 34.5).abs() < 1e-12);
        assert_eq!(t.command_for(Up, 22.5), None);
        assert!((t.command_for(Up, -2.0).unwrap() + 5.0).abs() < 1e-12);
        assert_eq!(t.command_for(Up, -2.4), None);
        assert_eq!(t.command_for(Down, 5.0), None, "no down approaches");
    }

    #[test]
    fn the_end_segments_extend_by_half_a_spacing_on_a_curve_away_from_zero() {
        // Up only, targets 10 and 20 µm reaching 3 and 6 µm (two points: the curve is
        // one segment, of 10/3 µm of input per µm of output). It extends half a
        // spacing (5 µm) past each end: u from 5 to 25, outputs 1.5 to 7.5.
        let t = table(&[(Up, 10.0, 3.0), (Up, 20.0, 6.0)], Some(0.3)).unwrap();
        let close = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-12);
        // 7.2 → 20 + 1.2·10/3 = 24, inside; 7.8 → 26, past 25.
        assert!(
            close(t.command_for(Up, 7.2), 24.0),
            "{:?}",
            t.command_for(Up, 7.2)
        );
        assert_eq!(t.command_for(Up, 7.8), None);
        // 1.8 → 10 − 1.2·10/3 = 6, inside; 1.2 → 4, below 5.
        assert!(
            close(t.command_for(Up, 1.8), 6.0),
            "{:?}",
            t.command_for(Up, 1.8)
        );
        assert_eq!(t.command_for(Up, 1.2), None);
    }

    #[test]
    fn bad_runs_are_errors_naming_what_is_wrong() {
        let e = table(&[(Up, 0.0, 0.0)], None).unwrap_err();
        assert_eq!(e, CompensationError::TooFewPoints(1));
        let e = table(&[(Up, 0.0, 0.0), (Up, 10.0, f64::NAN)], None).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("point 2 (counted from 1): commanded input 10 um"),
            "{e}"
        );
        let e = table(&run(), Some(-0.31)).unwrap_err();
        assert_eq!(e, CompensationError::BadRatio(-0.31));
        // A ratio of exactly 0 wants no motion at all: refused too.
        let e = table(&run(), Some(0.0)).unwrap_err();
        assert_eq!(e, CompensationError::BadRatio(0.0));
        // The smallest table: two points at two targets (0.31·10 = 3.1 wanted, 3.0 got).
        let t = table(&[(Up, 0.0, 0.0), (Up, 10.0, 3.0)], Some(0.31)).unwrap();
        assert_eq!(t.rows.len(), 2);
        assert!((t.rows[1].deviation_um + 0.1).abs() < 1e-12);
        // The output falls from 10 to 20 µm on the up approaches.
        let e = table(
            &[(Up, 0.0, 0.0), (Up, 10.0, 3.0), (Up, 20.0, 2.0)],
            Some(0.3),
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("up approaches: the mean output at target 20 um (2 um)"),
            "{e}"
        );
        // Every point at one target: no direction has two.
        let e = table(&[(Up, 5.0, 1.0), (Up, 5.0, 1.1)], Some(0.3)).unwrap_err();
        assert_eq!(e, CompensationError::TooFewPoints(2));
    }
}
