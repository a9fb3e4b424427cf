//! Renderers of an analysis, and the report v1 data they render (section 3 of the
//! format page): [`Report`] with one [`RunReport`] per recording. `text` follows the
//! paper's layout (Table 1 for an x run, Table 2 for a y run), `markdown` the same as
//! tables, `json` is report v1 (`schemas/report.schema.json`), `csv` the points and
//! the tables.
//!
//! This module holds the report's data and turns it into text; it computes nothing (a
//! run's analysis and the assembly of runs into a report, the workspace and Table 3,
//! are `run`'s). Its forms are listed once, in `render` ([`crate::render::Render`] for
//! [`Report`]). It is a little over 600 lines because report v1's types are one
//! contract (`schemas/report.schema.json`) and read best in one place.

pub mod budget;
pub mod compensation;
pub mod csv;
pub mod iso;
pub mod markdown;
mod render;
pub mod tables;
pub mod text;

use crate::analysis::coverage::Coverage;
use crate::analysis::{self, Dynamics, Resolution, RunStats, Workspace};
use crate::model::{Axis, Point, Role, Session};
use crate::stage::table3::Table3;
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
    /// Natural frequency and damping from the ring-downs after the settled steps.
    pub dynamics: Dynamics,
    /// How much of its planned program the run holds (`None` only in a run analyzed
    /// before coverage existed, e.g. an old row of the results store).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage: Option<Coverage>,
    /// The GUM budgets of the ratio and the strokes (`None` in a run analyzed before
    /// budgets existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<analysis::uncertainty::RunUncertainty>,
    /// ISO 230-2 and VDI/VDE 3441 figures: present for a run with both approach
    /// directions and at least 2 cycles (`analysis::positioning`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iso230_2: Option<analysis::Positioning>,
    /// The first point, which the points' relative positions count from (`None` with
    /// no point, or in a run analyzed before it was reported).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<Origin>,
    /// Who ran the session, from the recording's header.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operator: Option<String>,
    /// The session's notes, from the recording's header.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
    /// What was measured and with what, from the session header (`None` in a run
    /// analyzed before it was reported).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity: Option<Identity>,
}

impl RunReport {
    /// What the run's identity names by serial: its stage, its DAQ, its sensors.
    pub fn used(&self) -> crate::assets::Used {
        self.identity
            .as_ref()
            .map(Identity::used)
            .unwrap_or_default()
    }

    /// The UTC day of the run's start (its session header's `started_ns`).
    pub fn day(&self) -> Option<chrono::NaiveDate> {
        let ns = self.identity.as_ref()?.started_ns;
        chrono::DateTime::from_timestamp((ns / 1_000_000_000) as i64, 0).map(|t| t.date_naive())
    }

    /// The UTC day of the run's end: its start plus the duration its coverage states
    /// (the start's day when it states none).
    pub fn end_day(&self) -> Option<chrono::NaiveDate> {
        let ns = self.identity.as_ref()?.started_ns;
        let s = self
            .coverage
            .as_ref()
            .and_then(|c| c.duration_s)
            .filter(|d| d.is_finite() && *d >= 0.0)
            .unwrap_or(0.0);
        let end = (ns / 1_000_000_000) as i64 + s.ceil() as i64;
        chrono::DateTime::from_timestamp(end, 0).map(|t| t.date_naive())
    }
}

/// What a run measured and with what, as its session header states it: the stage,
/// the start, the DAQ and the sensors, and whether the samples came from the twin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// `session.stage.id` (`None`: the header names no stage).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage_id: Option<String>,
    /// `session.started_ns`: host time of sample 0, ns since the Unix epoch.
    pub started_ns: u64,
    /// `session.daq.model`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub daq_model: Option<String>,
    /// `session.daq.serial`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub daq_serial: Option<String>,
    /// `session.daq.simulated` (`None`: the header does not say).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulated: Option<bool>,
    /// The sensor channels, in channel order.
    pub sensors: Vec<IdentitySensor>,
}

/// One sensor channel of an [`Identity`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentitySensor {
    /// Analog input index (`/daq/aiN`).
    pub channel: u32,
    /// What it measures.
    pub role: Role,
    /// The sensor model (`None`: the header does not name it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<String>,
    /// The sensor's serial (`None`: the header does not name it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_serial: Option<String>,
}

/// What a twin run's title says, so that no reader takes it for a measurement.
pub const SIMULATED_TITLE: &str = "SIMULATED (physics twin), not a measurement";

impl Identity {
    /// What it names by serial: the stage, the DAQ, the sensors.
    pub fn used(&self) -> crate::assets::Used {
        crate::assets::Used {
            stage: self.stage_id.clone(),
            daq: self.daq_serial.clone(),
            sensors: self
                .sensors
                .iter()
                .filter_map(|c| c.sensor_serial.clone().map(|s| (c.role, s)))
                .collect(),
            unnamed: self
                .sensors
                .iter()
                .filter(|c| Role::MEASURED.contains(&c.role) && c.sensor_serial.is_none())
                .count(),
        }
    }

    /// The identity stated by a session header.
    pub fn from_session(session: &Session) -> Identity {
        let mut sensors: Vec<IdentitySensor> = session
            .channels
            .iter()
            .map(|c| IdentitySensor {
                channel: c.channel,
                role: c.role,
                sensor: c.sensor.clone(),
                sensor_serial: c.sensor_serial.clone(),
            })
            .collect();
        sensors.sort_by_key(|c| c.channel);
        Identity {
            stage_id: session.stage.as_ref().map(|s| s.id.clone()),
            started_ns: session.started_ns,
            daq_model: session.daq.model.clone(),
            daq_serial: session.daq.serial.clone(),
            simulated: session.daq.simulated,
            sensors,
        }
    }

    /// True when the header says the samples came from the twin.
    pub fn is_simulated(&self) -> bool {
        self.simulated == Some(true)
    }

    /// The identity as lines of `Label: value`, without markup, in the order every
    /// renderer shows them (a renderer may add further lines after them).
    pub fn lines(&self) -> Vec<String> {
        let unnamed = "not named in the session header";
        let mut daq = match (&self.daq_model, &self.daq_serial) {
            (Some(m), Some(s)) => format!("{m}, serial {s}"),
            (Some(m), None) => format!("{m}, serial not stated"),
            (None, Some(s)) => format!("model not stated, serial {s}"),
            (None, None) => unnamed.to_string(),
        };
        if self.is_simulated() {
            daq.push_str(" (simulated)");
        }
        let sensors = self
            .sensors
            .iter()
            .map(|c| {
                format!(
                    "ai{} {} {}{}",
                    c.channel,
                    c.role,
                    c.sensor.as_deref().unwrap_or("(sensor not named)"),
                    c.sensor_serial
                        .as_deref()
                        .map_or(String::new(), |s| format!(" serial {s}"))
                )
            })
            .collect::<Vec<_>>()
            .join(", ");
        vec![
            format!("Stage: {}", self.stage_id.as_deref().unwrap_or(unnamed)),
            format!(
                "Started: {}",
                crate::model::fmt_time_ns(self.started_ns)
                    .replace('T', " ")
                    .replace('Z', " UTC")
            ),
            format!("DAQ: {daq}"),
            format!("Sensors: {sensors}"),
            format!(
                "Source: {}",
                match self.simulated {
                    Some(true) => SIMULATED_TITLE,
                    Some(false) => "measurement (the session header says simulated: false)",
                    None => "not stated in the session header (no daq.simulated)",
                }
            ),
        ]
    }
}

/// The run's title suffix: `SIMULATED (physics twin), not a measurement` for a twin run,
/// `None` otherwise.
pub fn simulated_mark(run: &RunReport) -> Option<&'static str> {
    run.identity
        .as_ref()
        .is_some_and(Identity::is_simulated)
        .then_some(SIMULATED_TITLE)
}

/// Where a run's relative positions start: its first point's command, absolute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Origin {
    /// The first point's command.
    pub command_id: u64,
    /// Its screw angle, degrees from the session's zero.
    pub target_deg: f64,
    /// Its commanded input, `target_deg / 360 · pitch_um`, µm from the session's zero.
    pub commanded_input_um: f64,
    /// The screw's pitch, µm per turn (to turn an input into an angle).
    pub pitch_um: f64,
}

impl RunReport {
    /// True when the run's coverage says it is not complete.
    pub fn is_partial(&self) -> bool {
        self.coverage
            .as_ref()
            .is_some_and(|c| !(c.complete || c.in_progress && c.reasons.is_empty()))
    }

    /// Why the run is partial (`None` when it is not).
    pub fn partial_why(&self) -> Option<String> {
        let c = self.coverage.as_ref().filter(|_| self.is_partial())?;
        Some(format!("{} ({})", c.why(), c.summary()))
    }

    /// Marks the run as recovered after the daemon stopped while it ran, with a
    /// warning saying how much was lost. For the daemon's crash recovery, which knows
    /// this when it rewrites a recording without an end (the rewritten file reads as
    /// whole). Calling it twice changes nothing.
    pub fn mark_recovered(&mut self) {
        let c = self.coverage.get_or_insert_with(|| Coverage {
            complete: true,
            planned: None,
            commands: None,
            points: self.points.len() as u64,
            input_span_um: self.stats.stroke_um.input,
            duration_s: None,
            recovered: false,
            in_progress: false,
            reasons: Vec::new(),
        });
        if c.recovered {
            return;
        }
        c.mark_recovered();
        if let Some(r) = c.reasons.first() {
            self.stats
                .warnings
                .push(format!("partial run: {}", r.message));
        }
    }
}

/// The partial runs of a report: left out of the workspace, Table 3's measured rows
/// and the trends, or (`allowed`, `--allow-partial`) used and marked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialRuns {
    /// True when the user asked for partial runs to be used (`--allow-partial`).
    pub allowed: bool,
    /// Each partial run and why it is partial.
    pub runs: Vec<PartialRun>,
}

/// One partial run of a report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialRun {
    /// The recording.
    pub recording: String,
    /// Its axis.
    pub axis: Axis,
    /// Why it is partial, with its coverage figures.
    pub why: String,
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
    /// The paper's Table 3: the analytical model (and FEM values of the stage file)
    /// against the measured runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table3: Option<ReportTable3>,
    /// Recordings that could not be used at all, and other report-level warnings.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Present when a run is partial: which, why, and whether they were used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialRuns>,
    /// The GUM budget of `workspace_um.area_um2`, from its two runs' output strokes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub workspace_uncertainty: Option<analysis::uncertainty::Budget>,
}

/// Table 3 of a report: rows, relative errors and notes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportTable3 {
    /// The model's input boundary condition for the analytical row (`held`: the static
    /// solve needs the input spring).
    pub boundary: String,
    /// Where the stage description came from.
    pub stage: String,
    /// Rows and comparisons (`|model − measured| / model`, percent).
    #[serde(flatten)]
    pub table: Table3,
    /// How the measured rows were formed, and the dynamics against the model.
    pub notes: Vec<String>,
}

impl Report {
    /// True when partial runs may feed the workspace, Table 3 and the trends.
    pub fn partial_allowed(&self) -> bool {
        self.partial.as_ref().is_some_and(|p| p.allowed)
    }

    /// The runs that feed the report-level results: the complete ones, or all of them
    /// with `--allow-partial`.
    pub fn usable_runs(&self) -> impl Iterator<Item = &RunReport> {
        let allowed = self.partial_allowed();
        self.runs.iter().filter(move |r| allowed || !r.is_partial())
    }

    /// One sentence on the partial runs: left out of (or, when allowed, used in) the
    /// workspace, Table 3's measured rows and the trends. `None` when there are none.
    pub fn partial_note(&self) -> Option<String> {
        let p = self.partial.as_ref()?;
        let list: Vec<String> = p
            .runs
            .iter()
            .map(|r| format!("{} ({}-axis): {}", r.recording, r.axis, r.why))
            .collect();
        Some(if p.allowed {
            format!(
                "partial runs USED (--allow-partial) in the workspace, Table 3 and the nightly trends: {}",
                list.join("; ")
            )
        } else {
            format!(
                "partial runs left out of the workspace, Table 3's measured rows and the nightly trends (--allow-partial uses them): {}",
                list.join("; ")
            )
        })
    }

    /// True when any run or the report carries a warning.
    pub fn has_warnings(&self) -> bool {
        !self.warnings.is_empty() || self.runs.iter().any(|r| !r.stats.warnings.is_empty())
    }
}

/// A run's `operator` and `notes` as the renderers print them, each on one line:
/// `("Operator", text)`, `("Notes", text)`, only those the run has. A header is
/// another writer's free text, so a line break becomes ` / ` (the line stays one line
/// next to the title) and any other control character its escape (`\u{1b}`), never
/// passed to a terminal.
pub fn people_lines(run: &RunReport) -> Vec<(&'static str, String)> {
    let one_line = |s: &str| {
        let mut out = String::with_capacity(s.len());
        for (i, line) in s.trim().lines().enumerate() {
            if i > 0 {
                out.push_str(" / ");
            }
            for c in line.trim_end().chars() {
                match c {
                    '\t' => out.push(' '),
                    c if c.is_control() => out.extend(c.escape_unicode()),
                    c => out.push(c),
                }
            }
        }
        out
    };
    [("Operator", &run.operator), ("Notes", &run.notes)]
        .into_iter()
        .filter_map(|(label, v)| Some((label, one_line(v.as_deref()?))))
        .filter(|(_, v)| !v.is_empty())
        .collect()
}

/// The platform roles of a run in the paper's table order: the axis under test first.
pub fn table_roles(axis: Axis) -> [Role; 3] {
    match axis {
        Axis::X => [Role::X, Role::Y, Role::Z],
        Axis::Y => [Role::Y, Role::X, Role::Z],
    }
}

/// One of the two sub-tables of the paper's Tables 1–2: column names (the unit, µm,
/// is the renderer's) and, per platform role in table order, the formatted values.
pub struct ErrorSubtable {
    /// The three value columns.
    pub headers: [&'static str; 3],
    /// Role and its three values (`-` where undefined).
    pub rows: Vec<(Role, [String; 3])>,
}

/// The sub-tables Mean/SD/SE (5 decimals) and Min/Max/Range (2 decimals) of a run,
/// as the paper prints them.
pub fn error_subtables(run: &RunReport) -> [ErrorSubtable; 2] {
    let table = |headers, digits: usize, f: fn(&analysis::ErrorStats) -> [f64; 3]| ErrorSubtable {
        headers,
        rows: table_roles(run.axis)
            .into_iter()
            .map(|role| {
                let v = run.stats.errors.get(role).map(f);
                (role, [0, 1, 2].map(|i| num(v.map(|v| v[i]), digits)))
            })
            .collect(),
    };
    [
        table(["Mean", "Standard deviation", "SE of mean"], 5, |e| {
            let (sd, se) = spread(e).unwrap_or((f64::NAN, f64::NAN));
            [e.mean_um, sd, se]
        }),
        table(["Min", "Max", "Range"], 2, |e| {
            [e.min_um, e.max_um, e.range_um]
        }),
    ]
}

/// The paper's table number of a run: 1 for x, 2 for y.
pub fn table_number(axis: Axis) -> u32 {
    match axis {
        Axis::X => 1,
        Axis::Y => 2,
    }
}

/// The title of a run's error tables without its markup, as (label, what): `Table 1` /
/// `Table 2` for a sweep (the paper's tables), `Resolution run` for a resolution run
/// (the paper has one Table 1, and a resolution run is not it).
pub fn run_title(run: &RunReport) -> (String, String) {
    let label = if run.resolution.is_some() {
        "Resolution run".to_string()
    } else {
        format!("Table {}", table_number(run.axis))
    };
    (
        label,
        format!("Measured results in direction of {}-axis", run.axis),
    )
}

/// What the error tables hold, after the title: the residuals, and that their mean is
/// zero by construction (so the Mean column is a check, not a finding), and, where it
/// applies, why the spread is undefined.
pub fn residuals_caption(run: &RunReport) -> String {
    let few = table_roles(run.axis)
        .iter()
        .filter_map(|r| run.stats.errors.get(*r))
        .any(|e| e.n <= 2);
    format!(
        "residuals from each axis's least-squares line on the input; their mean is zero by construction{}",
        if few {
            "; with 2 points the line passes through both, so SD and SE are undefined (-)"
        } else {
            ""
        }
    )
}

/// `n` and the noun, singular for one: `1 ring-down`, `27 ring-downs`.
pub fn count(n: u64, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// A formatted value with its unit, or `n/a` for an undefined one (`-`): so a missing
/// value never reads as `- %` or `- um` inside a sentence.
pub fn with_unit(cell: &str, unit: &str) -> String {
    if cell == "-" {
        "n/a".to_string()
    } else if unit.is_empty() {
        cell.to_string()
    } else {
        format!("{cell} {unit}")
    }
}

/// The standard deviation and standard error of residuals, or `None` where they are
/// undefined: a least-squares line through 2 points leaves no degree of freedom.
pub fn spread(e: &analysis::ErrorStats) -> Option<(f64, f64)> {
    (e.n > 2).then_some((e.sd_um, e.se_um))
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

#[cfg(test)]
mod tests {
    use super::{count, with_unit};

    #[test]
    fn counts_and_missing_values_read_as_words() {
        assert_eq!(count(1, "ring-down"), "1 ring-down");
        assert_eq!(count(0, "ring-down"), "0 ring-downs");
        assert_eq!(count(27, "point"), "27 points");
        assert_eq!(with_unit("-", "%"), "n/a");
        assert_eq!(with_unit("4.97", "%"), "4.97 %");
        assert_eq!(with_unit("0.31308", ""), "0.31308");
    }
}
