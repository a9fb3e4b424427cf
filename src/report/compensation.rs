//! The compensation table file (`replay --compensation FILE`, the nightly page's link):
//! per axis and approach direction, what to command for the output wanted, as CSV with
//! a commented header naming the units, the reference ratio, the recording and the
//! dates. The numbers are [`crate::analysis::compensation`]'s; the layout is described
//! in `schemas/README.md` (section 4) and its first line names its version.

use crate::analysis::compensation::{table, CompensationError, Reference, Table};
use crate::report::{Report, RunReport};
use std::fmt::Write as _;

/// The first line of every table file.
pub const HEADER: &str = "# stagecal compensation table v1";

/// The column names, in order.
pub const COLUMNS: &str = "axis,direction,target_input_um,approaches,mean_output_um,deviation_um,correction_um,wanted_output_um,command_input_um,command_screw_deg";

/// Why no table could be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// No run of the report gives a table; each run's reason.
    #[error("no compensation table: {}", .0.join("; "))]
    NoTable(Vec<String>),
    /// Two runs of one axis (which should the table follow?).
    #[error(
        "two runs of axis {axis} ({first}, {second}): a compensation table takes one run per axis"
    )]
    SameAxis {
        /// The axis.
        axis: String,
        /// The first run's recording.
        first: String,
        /// The second's.
        second: String,
    },
    /// One run gives no table.
    #[error("{recording}: {source}")]
    Run {
        /// The run's recording.
        recording: String,
        /// Why.
        #[source]
        source: CompensationError,
    },
}

/// One run's table: the run's axis output against its commanded input.
pub fn run_table(run: &RunReport) -> Result<Table, TableError> {
    let role = run.axis.role();
    let pts: Vec<_> = run
        .points
        .iter()
        .filter_map(|p| Some((p.direction, p.commanded_input_um, p.get(role)?)))
        .collect();
    table(&pts, None).map_err(|source| TableError::Run {
        recording: run.recording.clone(),
        source,
    })
}

/// The table file for every run of `report` that gives one (runs that do not are
/// named in `#` lines); `written` is the time it is written, RFC 3339.
pub fn csv(report: &Report, written: &str) -> Result<String, TableError> {
    let mut tables: Vec<(&RunReport, Table)> = Vec::new();
    let mut notes = Vec::new();
    for run in &report.runs {
        match run_table(run) {
            Ok(t) => {
                if let Some((other, _)) = tables.iter().find(|(r, _)| r.axis == run.axis) {
                    return Err(TableError::SameAxis {
                        axis: run.axis.to_string(),
                        first: other.recording.clone(),
                        second: run.recording.clone(),
                    });
                }
                tables.push((run, t));
            }
            Err(e) => notes.push(e.to_string()),
        }
    }
    if tables.is_empty() {
        return Err(TableError::NoTable(notes));
    }
    let notes: Vec<String> = notes.iter().map(|e| format!("no table: {e}")).collect();
    Ok(render(&tables, &notes, written))
}

/// The nightly report's table: per axis, from the latest complete run (by session id,
/// which starts with its start time) that gives one. With none, the file says why in
/// `#` lines and has no rows.
pub fn nightly_csv(report: &Report, written: &str) -> String {
    let mut tables: Vec<(&RunReport, Table)> = Vec::new();
    let mut reasons = Vec::new();
    let mut runs: Vec<&RunReport> = report.runs.iter().collect();
    runs.sort_by(|a, b| b.session_id.cmp(&a.session_id));
    for run in runs {
        if tables.iter().any(|(r, _)| r.axis == run.axis) {
            continue;
        }
        if run.is_partial() {
            reasons.push(format!("{}: partial run", run.recording));
            continue;
        }
        match run_table(run) {
            Ok(t) => tables.push((run, t)),
            Err(e) => reasons.push(e.to_string()),
        }
    }
    tables.sort_by_key(|(r, _)| r.axis.to_string());
    let notes: Vec<String> = if tables.is_empty() && reasons.is_empty() {
        vec!["no table: no run in the period".into()]
    } else {
        let what = if tables.is_empty() {
            "no table"
        } else {
            "passed over"
        };
        reasons.iter().map(|e| format!("{what}: {e}")).collect()
    };
    render(&tables, &notes, written)
}

/// The file: the header, each table's run, the `notes` (`#` lines), the rows. With no
/// table, only the first two header lines, the notes and the column line.
fn render(tables: &[(&RunReport, Table)], notes: &[String], written: &str) -> String {
    if tables.is_empty() {
        let mut s = format!("{HEADER}\n# written: {written}\n");
        for n in notes {
            let _ = writeln!(s, "# {n}");
        }
        let _ = writeln!(s, "{COLUMNS}");
        return s;
    }
    let mut s = String::new();
    let _ = writeln!(s, "{HEADER}");
    let _ = writeln!(s, "# written: {written}");
    let _ = writeln!(
        s,
        "# units: um = micrometres (inputs: screw travel; outputs: platform), deg = degrees of the screw knob"
    );
    let _ = writeln!(
        s,
        "# positions are relative to each run's first point, as in its report; command_screw_deg is absolute (from the session's zero)"
    );
    let _ = writeln!(
        s,
        "# deviation = mean output - ratio * target input; correction = -deviation; wanted output = ratio * target input"
    );
    let _ = writeln!(
        s,
        "# command_input_um: the input that reaches the wanted output in that direction; between rows, interpolate linearly in mean_output_um -> target_input_um of the same axis and direction; beyond half a target spacing past the first or last row the table does not apply (empty cell)"
    );
    for (run, t) in tables {
        let reference = match t.reference {
            Reference::LeastSquares => {
                "least-squares slope of the output on the commanded input, every point"
            }
            Reference::Nominal => "nominal",
        };
        let _ = writeln!(
            s,
            "# axis {}: recording {}, session {}, reference ratio {:.9} ({reference}, {} points)",
            run.axis,
            run.recording,
            run.session_id,
            t.ratio,
            run.points.len()
        );
        match &run.origin {
            Some(o) => {
                let _ = writeln!(
                    s,
                    "# axis {}: first point = command {} (command_id {}) at {:.4} deg = {:.4} um of input, pitch {} um",
                    run.axis, crate::model::command_number(o.command_id), o.command_id, o.target_deg, o.commanded_input_um, o.pitch_um
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "# axis {}: first point unknown: command_screw_deg left empty",
                    run.axis
                );
            }
        }
        if run.is_partial() {
            let _ = writeln!(
                s,
                "# axis {}: partial run (see its report's coverage)",
                run.axis
            );
        }
    }
    for n in notes {
        let _ = writeln!(s, "# {n}");
    }
    let _ = writeln!(s, "{COLUMNS}");
    for (run, t) in tables {
        for r in &t.rows {
            let command = r
                .command_input_um
                .map(|u| format!("{u:.4}"))
                .unwrap_or_default();
            let deg = match (&run.origin, r.command_input_um) {
                (Some(o), Some(u)) => {
                    format!("{:.4}", (o.commanded_input_um + u) / o.pitch_um * 360.0)
                }
                _ => String::new(),
            };
            let _ = writeln!(
                s,
                "{},{},{:.4},{},{:.4},{:.4},{:.4},{:.4},{command},{deg}",
                run.axis,
                r.direction.as_str(),
                r.target_input_um,
                r.approaches,
                r.mean_output_um,
                r.deviation_um,
                r.correction_um,
                r.wanted_output_um
            );
        }
    }
    s
}
