//! Renderers of an analysis, and the report v1 data they render (section 3 of the
//! format page): [`Report`] with one [`RunReport`] per recording. `text` follows the
//! paper's layout (Table 1 for an x run, Table 2 for a y run), `markdown` the same as
//! tables, `json` is report v1 (`schemas/report.schema.json`), `csv` the points and
//! the tables.
//!
//! This module turns numbers into text; it computes nothing but formatting.

pub mod csv;
pub mod markdown;
pub mod text;

use crate::align::Captured;
use crate::analysis::{self, Resolution, RunStats, Workspace};
use crate::model::{Axis, Point, Role, RoleSd, Session};
use serde::{Deserialize, Serialize};

/// The report format string.
pub const REPORT_FORMAT: &str = "stagecal-report/1";

/// Where a run's `input_um` comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputSource {
    /// The input-role sensor.
    Sensor,
    /// The commanded input (no input sensor in the session).
    Commanded,
}

/// One run: a recording's points and statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// The recording's path as given.
    pub recording: String,
    /// The session id.
    pub session_id: String,
    /// The axis whose screw was turned.
    pub axis: Axis,
    /// Where `input_um` comes from.
    pub input_source: InputSource,
    /// Captured points, relative to the first.
    pub points: Vec<Point>,
    /// Ratio, strokes, errors, cross-coupling, warnings.
    #[serde(flatten)]
    pub stats: RunStats,
    /// Present for a run of small equal steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolution: Option<Resolution>,
}

/// A whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Always [`REPORT_FORMAT`].
    pub format: String,
    /// One per recording.
    pub runs: Vec<RunReport>,
    /// Present when the report holds an x run and a y run.
    pub workspace_um: Option<Workspace>,
    /// Recordings that could not be used at all, and other report-level warnings.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl Report {
    /// Assembles a report from runs (computing the workspace).
    pub fn new(runs: Vec<RunReport>, warnings: Vec<String>) -> Report {
        let workspace_um =
            analysis::workspace(runs.iter().map(|r| (r.axis, r.stats.stroke_um.output)));
        Report {
            format: REPORT_FORMAT.into(),
            runs,
            workspace_um,
            warnings,
        }
    }

    /// True when any run or the report carries a warning.
    pub fn has_warnings(&self) -> bool {
        !self.warnings.is_empty() || self.runs.iter().any(|r| !r.stats.warnings.is_empty())
    }
}

/// Turns absolute captured points into a run report (points relative to the first),
/// and analyzes it. `warnings` are the alignment's and the reader's, in order.
pub fn build_run(
    recording: &str,
    session: &Session,
    captured: &[Captured],
    warnings: Vec<String>,
) -> RunReport {
    let has_input = session.channel_for(Role::Input).is_some();
    let pitch = session.screw.pitch_um;
    let first = captured.first();
    let rel = |p: &Captured, i: usize| -> Option<f64> {
        let f = first?;
        Some(p.mean[i]? - f.mean[i]?)
    };
    let points: Vec<Point> = captured
        .iter()
        .map(|p| {
            let commanded = first.map_or(0.0, |f| {
                p.command.commanded_input_um(pitch) - f.command.commanded_input_um(pitch)
            });
            let input = if has_input {
                rel(p, 0).unwrap_or(f64::NAN)
            } else {
                commanded
            };
            Point {
                command_id: p.command.command_id,
                direction: p.command.direction,
                cycle: p.command.cycle,
                commanded_input_um: commanded,
                input_um: input,
                x_um: rel(p, 1),
                y_um: rel(p, 2),
                z_um: rel(p, 3),
                samples: p.samples,
                settle_s: p.settle_s,
                noise_sd_um: Some(RoleSd {
                    input: p.sd[0],
                    x: p.sd[1],
                    y: p.sd[2],
                    z: p.sd[3],
                }),
            }
        })
        .collect();
    let mut stats = analysis::analyze_run(session.axis, &points);
    let resolution = if analysis::is_resolution_run(&points) {
        match analysis::analyze_resolution(session.axis, &points) {
            Ok(r) => Some(r),
            Err(e) => {
                stats.warnings.push(format!("resolution: {e}"));
                None
            }
        }
    } else {
        None
    };
    let mut all = warnings;
    all.append(&mut stats.warnings);
    stats.warnings = all;
    RunReport {
        recording: recording.to_string(),
        session_id: session.session_id.clone(),
        axis: session.axis,
        input_source: if has_input {
            InputSource::Sensor
        } else {
            InputSource::Commanded
        },
        points,
        stats,
        resolution,
    }
}

/// The platform roles of a run in the paper's table order: the axis under test first.
pub fn table_roles(axis: Axis) -> [Role; 3] {
    match axis {
        Axis::X => [Role::X, Role::Y, Role::Z],
        Axis::Y => [Role::Y, Role::X, Role::Z],
    }
}

/// The paper's table number of a run: 1 for x, 2 for y.
pub fn table_number(axis: Axis) -> u32 {
    match axis {
        Axis::X => 1,
        Axis::Y => 2,
    }
}

/// `value` with `digits` decimals, or `-` when undefined.
pub fn num(value: Option<f64>, digits: usize) -> String {
    match value {
        Some(v) if v.is_finite() => {
            let s = format!("{v:.digits$}");
            // A value that rounds to zero prints as 0, never as -0.
            if s.starts_with('-') && s[1..].bytes().all(|b| b == b'0' || b == b'.') {
                s[1..].to_string()
            } else {
                s
            }
        }
        _ => "-".into(),
    }
}
