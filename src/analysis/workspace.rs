//! The stage's workspace: the paper's maximum inscribed rectangle, `x · y`, from the
//! output strokes of the report's runs (`workspace_um` of report JSON v1).

use crate::model::Axis;
use serde::{Deserialize, Serialize};

/// `workspace_um` of a report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Workspace {
    /// The largest `stroke_um.output` among the x runs, µm.
    pub x: f64,
    /// The largest `stroke_um.output` among the y runs, µm.
    pub y: f64,
    /// `x · y`, µm².
    pub area_um2: f64,
}

/// The workspace of a report whose runs have these `(axis, stroke_um.output)`.
///
/// `None` unless at least one x run and one y run have a finite output stroke: a run
/// whose stroke is `None` (or not finite) is skipped, as it has no stroke to offer. The
/// caller knows which axes it holds and words the warning.
pub fn workspace<I>(runs: I) -> Option<Workspace>
where
    I: IntoIterator<Item = (Axis, Option<f64>)>,
{
    let (mut x, mut y): (Option<f64>, Option<f64>) = (None, None);
    for (axis, stroke) in runs {
        let Some(s) = stroke.filter(|s| s.is_finite()) else {
            continue;
        };
        let best = match axis {
            Axis::X => &mut x,
            Axis::Y => &mut y,
        };
        *best = Some(best.map_or(s, |b| b.max(s)));
    }
    let (x, y) = (x?, y?);
    let area_um2 = x * y;
    area_um2.is_finite().then_some(Workspace { x, y, area_um2 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_workspace() {
        // The paper: 109.4 × 112.2 µm² = 12 274.68 µm².
        let w = workspace([
            (Axis::X, Some(109.4)),
            (Axis::Y, Some(112.2)),
            (Axis::X, Some(108.0)),
            (Axis::Y, None),
        ])
        .unwrap();
        assert_eq!(w.x, 109.4);
        assert_eq!(w.y, 112.2);
        assert!((w.area_um2 - 12_274.68).abs() < 1e-9);
    }

    #[test]
    fn largest_stroke_per_axis() {
        // x: max(10, 30, 20) = 30; y: max(5, 7) = 7; area 30·7 = 210.
        let w = workspace([
            (Axis::X, Some(10.0)),
            (Axis::Y, Some(5.0)),
            (Axis::X, Some(30.0)),
            (Axis::Y, Some(7.0)),
            (Axis::X, Some(20.0)),
        ])
        .unwrap();
        assert_eq!((w.x, w.y, w.area_um2), (30.0, 7.0, 210.0));
    }

    #[test]
    fn needs_both_axes() {
        assert_eq!(workspace([(Axis::X, Some(109.4))]), None);
        assert_eq!(workspace([(Axis::X, Some(109.4)), (Axis::Y, None)]), None);
        assert_eq!(
            workspace([(Axis::Y, Some(1.0)), (Axis::X, Some(f64::NAN))]),
            None
        );
        assert_eq!(workspace(std::iter::empty()), None);
    }
}
