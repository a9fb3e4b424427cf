//! The rows of the results store and their conversion to and from SQLite values.
//!
//! Owns: [`SessionRow`], [`SessionUpdate`], [`RunRow`], [`RunList`], the checks made
//! before a value is written (timestamps fit an SQLite INTEGER, floats are finite,
//! JSON parses, names are known), and the decoding of a stored row that checks every
//! value's type instead of trusting the schema, so a row damaged by hand becomes a
//! message naming the row and the column.
//!
//! Must not touch: the connection or any SQL beyond the column lists (that is
//! [`super::Store`]'s), and the numbers of a run beyond copying them
//! ([`RunRow::from_run`] computes nothing).

use super::StoreError;
use crate::model::SessionState;
use crate::report::RunReport;
use rusqlite::types::ValueRef;
use rusqlite::Row;

/// The kinds of a daemon session.
pub const SESSION_KINDS: &[&str] = &["program", "interactive"];

/// The states of a daemon session.
pub const SESSION_STATES: &[&str] = &[
    SessionState::Running.as_str(),
    SessionState::Finished.as_str(),
    SessionState::Stopped.as_str(),
    SessionState::Interrupted.as_str(),
    SessionState::Failed.as_str(),
];

/// The axes a run can have (`Axis::as_str` of the model).
const AXES: &[&str] = &["x", "y"];

/// One live acquisition session of the daemon.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionRow {
    /// Unique id.
    pub id: String,
    /// One of [`SESSION_KINDS`]: `program` or `interactive`.
    pub kind: String,
    /// One of [`SESSION_STATES`]: `running`, `finished`, `stopped`, `interrupted`,
    /// `failed`.
    pub state: String,
    /// What the session acquires from, as JSON (the daemon's source description).
    pub source_json: String,
    /// Whether the session records its raw frames.
    pub record: bool,
    /// The recording's file name, once there is one.
    pub recording: Option<String>,
    /// Creation time, ns since the Unix epoch.
    pub created_ns: u64,
    /// Time of the last change, ns since the Unix epoch.
    pub updated_ns: u64,
    /// The session's report (report v1 JSON), once finished.
    pub report_json: Option<String>,
    /// Why the session failed or was interrupted.
    pub error: Option<String>,
    /// Who ran the session (schema version 2 on).
    pub operator: Option<String>,
    /// Notes about the session (schema version 2 on).
    pub notes: Option<String>,
}

/// A change of a session's state. The `Option` fields are `None` to leave the column
/// as it is (a column once set cannot be cleared through an update).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionUpdate {
    /// The session to change.
    pub id: String,
    /// The new state, one of [`SESSION_STATES`].
    pub state: String,
    /// Time of this change, ns since the Unix epoch.
    pub updated_ns: u64,
    /// The recording's file name, or `None` to keep the stored one.
    pub recording: Option<String>,
    /// The report JSON, or `None` to keep the stored one.
    pub report_json: Option<String>,
    /// The error, or `None` to keep the stored one.
    pub error: Option<String>,
}

/// One analyzed recording: the report JSON and its key figures as columns.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The recording's file name (the key).
    pub recording: String,
    /// The session id of the recording's header (also the daemon session's id when
    /// the daemon made the recording), when known.
    pub session_id: Option<String>,
    /// The axis under test, `x` or `y`.
    pub axis: String,
    /// Start of the recording, ns since the Unix epoch.
    pub started_ns: u64,
    /// Size of the file when analyzed, bytes.
    pub file_size: u64,
    /// Modification time of the file when analyzed, ns since the Unix epoch.
    pub file_mtime_ns: u64,
    /// When the analysis ran, ns since the Unix epoch.
    pub analyzed_ns: u64,
    /// The run report ([`RunReport`]) as JSON.
    pub report_json: String,
    /// Reduction ratio (least-squares slope).
    pub ratio: Option<f64>,
    /// Lower end of the ratio's 95 % confidence interval.
    pub ratio_ci_lo: Option<f64>,
    /// Upper end of the ratio's 95 % confidence interval.
    pub ratio_ci_hi: Option<f64>,
    /// Input stroke, µm.
    pub stroke_input_um: Option<f64>,
    /// Output stroke of the axis under test, µm.
    pub stroke_output_um: Option<f64>,
    /// Standard deviation of the x residuals, µm.
    pub sd_x_um: Option<f64>,
    /// Standard deviation of the y residuals, µm.
    pub sd_y_um: Option<f64>,
    /// Standard deviation of the z residuals, µm.
    pub sd_z_um: Option<f64>,
    /// Natural frequency from the ring-downs, Hz.
    pub natural_frequency_hz: Option<f64>,
    /// Number of warnings of the run.
    pub warnings: u32,
}

/// The runs of a time window, and the rows that could not be read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunList {
    /// The readable runs, oldest first.
    pub rows: Vec<RunRow>,
    /// One sentence per unreadable row, naming its recording (or rowid) and column.
    pub problems: Vec<String>,
}

impl RunRow {
    /// The row of an analyzed recording: the run's report as JSON and its key figures.
    ///
    /// A figure that is not finite (which the analysis never produces: undefined is
    /// `None`) is stored as `NULL`, as SQLite would store a NaN anyway; `warnings`
    /// saturates at `u32::MAX`. `session_id` is the run's, `None` when empty.
    pub fn from_run(
        recording: &str,
        started_ns: u64,
        file_size: u64,
        file_mtime_ns: u64,
        analyzed_ns: u64,
        run: &RunReport,
    ) -> RunRow {
        let fin = |v: Option<f64>| v.filter(|v| v.is_finite());
        let stats = &run.stats;
        let ci = stats.ratio.slope_ci95;
        // Serializing a RunReport only fails for non-string map keys, which it has
        // none of (roles are unit enum variants); an empty object keeps the row
        // writable if that ever changes, and the figures stay in their columns.
        let report_json = serde_json::to_string(run).unwrap_or_else(|_| "{}".to_string());
        RunRow {
            recording: recording.to_string(),
            session_id: Some(run.session_id.clone()).filter(|s| !s.is_empty()),
            axis: run.axis.as_str().to_string(),
            started_ns,
            file_size,
            file_mtime_ns,
            analyzed_ns,
            report_json,
            ratio: fin(stats.ratio.slope),
            ratio_ci_lo: fin(ci.map(|c| c[0])),
            ratio_ci_hi: fin(ci.map(|c| c[1])),
            stroke_input_um: fin(stats.stroke_um.input),
            stroke_output_um: fin(stats.stroke_um.output),
            sd_x_um: fin(stats.errors.x.map(|e| e.sd_um)),
            sd_y_um: fin(stats.errors.y.map(|e| e.sd_um)),
            sd_z_um: fin(stats.errors.z.map(|e| e.sd_um)),
            natural_frequency_hz: fin(run.dynamics.natural_frequency_hz),
            warnings: u32::try_from(stats.warnings.len()).unwrap_or(u32::MAX),
        }
    }
}

// ---------------------------------------------------------------------------------
// Checks before writing.

/// At most this many characters of a rejected value go into an error message.
const SHOWN_CHARS: usize = 60;

/// `s` cut to [`SHOWN_CHARS`] characters (on a character boundary).
fn shown(s: &str) -> String {
    match s.char_indices().nth(SHOWN_CHARS) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// `value` as an SQLite INTEGER: an error past `i64::MAX` (the year 2262 for a
/// nanosecond timestamp) instead of a wrap to a negative number.
pub(crate) fn int(column: &'static str, value: u64) -> Result<i64, StoreError> {
    i64::try_from(value).map_err(|_| StoreError::Invalid {
        column,
        value: value.to_string(),
        reason: "is larger than an SQLite INTEGER holds (i64::MAX)",
    })
}

/// `value` as an SQLite REAL or NULL: an error for NaN and infinities.
pub(crate) fn real(column: &'static str, value: Option<f64>) -> Result<Option<f64>, StoreError> {
    match value {
        Some(v) if !v.is_finite() => Err(StoreError::Invalid {
            column,
            value: v.to_string(),
            reason: "is not a finite number (undefined figures are None)",
        }),
        v => Ok(v),
    }
}

/// An error unless `text` is one JSON value.
pub(crate) fn json(column: &'static str, text: &str) -> Result<(), StoreError> {
    serde_json::from_str::<serde::de::IgnoredAny>(text)
        .map(|_| ())
        .map_err(|_| StoreError::Invalid {
            column,
            value: shown(text),
            reason: "is not valid JSON",
        })
}

/// An error unless `value` is one of `known`; `reason` names what was expected.
pub(crate) fn one_of(
    column: &'static str,
    value: &str,
    known: &[&str],
    reason: &'static str,
) -> Result<(), StoreError> {
    if known.contains(&value) {
        Ok(())
    } else {
        Err(StoreError::Invalid {
            column,
            value: shown(value),
            reason,
        })
    }
}

/// The reason of an unknown session kind.
const NOT_A_KIND: &str = "is not a session kind (program, interactive)";
/// The reason of an unknown session state.
const NOT_A_STATE: &str =
    "is not a session state (running, finished, stopped, interrupted, failed)";

/// An error if `value` is empty.
pub(crate) fn non_empty(column: &'static str, value: &str) -> Result<(), StoreError> {
    if value.is_empty() {
        Err(StoreError::Invalid {
            column,
            value: String::new(),
            reason: "is empty",
        })
    } else {
        Ok(())
    }
}

/// The checks of a session before it is inserted.
pub(crate) fn check_session(s: &SessionRow) -> Result<(), StoreError> {
    non_empty("id", &s.id)?;
    one_of("kind", &s.kind, SESSION_KINDS, NOT_A_KIND)?;
    one_of("state", &s.state, SESSION_STATES, NOT_A_STATE)?;
    json("source_json", &s.source_json)?;
    if let Some(r) = &s.report_json {
        json("report_json", r)?;
    }
    Ok(())
}

/// The checks of a session update.
pub(crate) fn check_update(u: &SessionUpdate) -> Result<(), StoreError> {
    one_of("state", &u.state, SESSION_STATES, NOT_A_STATE)?;
    if let Some(r) = &u.report_json {
        json("report_json", r)?;
    }
    Ok(())
}

/// The checks of a run before it is written.
pub(crate) fn check_run(r: &RunRow) -> Result<(), StoreError> {
    non_empty("recording", &r.recording)?;
    one_of("axis", &r.axis, AXES, "is not an axis (x, y)")?;
    json("report_json", &r.report_json)
}

// ---------------------------------------------------------------------------------
// Decoding of stored rows.

/// The columns of `sessions` in the order [`decode_session`] reads them.
pub(crate) const SESSION_COLUMNS: &str = "rowid, id, kind, state, source_json, record, recording, created_ns, updated_ns, report_json, error, operator, notes";

/// The columns of `runs` in the order [`decode_run`] reads them.
pub(crate) const RUN_COLUMNS: &str = "rowid, recording, session_id, axis, started_ns, file_size, file_mtime_ns, analyzed_ns, report_json, ratio, ratio_ci_lo, ratio_ci_hi, stroke_input_um, stroke_output_um, sd_x_um, sd_y_um, sd_z_um, natural_frequency_hz, warnings";

/// What is wrong with one value of a stored row.
#[derive(Debug)]
struct Bad {
    /// The column's name.
    column: &'static str,
    /// What was expected and found.
    reason: String,
}

/// A stored value for a message: its type and a short rendering.
fn describe(v: ValueRef<'_>) -> String {
    match v {
        ValueRef::Null => "NULL".into(),
        ValueRef::Integer(i) => format!("the integer {i}"),
        ValueRef::Real(f) => format!("the real {f}"),
        ValueRef::Text(t) => format!("the text '{}'", shown(&String::from_utf8_lossy(t))),
        ValueRef::Blob(b) => format!("a blob of {} bytes", b.len()),
    }
}

/// Reads the columns of one row by position, checking each value's type.
struct Reader<'a, 'r> {
    /// The row.
    row: &'a Row<'r>,
    /// The position of the next column.
    next: usize,
}

impl<'a, 'r> Reader<'a, 'r> {
    /// A reader from the first column.
    fn new(row: &'a Row<'r>) -> Self {
        Reader { row, next: 0 }
    }

    /// The next value, or a problem if the column is missing (a schema changed by
    /// hand).
    fn value(&mut self, column: &'static str) -> Result<ValueRef<'a>, Bad> {
        let i = self.next;
        self.next += 1;
        self.row.get_ref(i).map_err(|e| Bad {
            column,
            reason: format!("cannot be read: {e}"),
        })
    }

    /// A problem with the value just read.
    fn bad(column: &'static str, expected: &str, found: ValueRef<'_>) -> Bad {
        Bad {
            column,
            reason: format!("expected {expected}, found {}", describe(found)),
        }
    }

    /// A `TEXT NOT NULL` column.
    fn text(&mut self, column: &'static str) -> Result<String, Bad> {
        self.opt_text(column)?.ok_or(Bad {
            column,
            reason: "expected text, found NULL".into(),
        })
    }

    /// A nullable `TEXT` column.
    fn opt_text(&mut self, column: &'static str) -> Result<Option<String>, Bad> {
        match self.value(column)? {
            ValueRef::Null => Ok(None),
            ValueRef::Text(t) => match std::str::from_utf8(t) {
                Ok(s) => Ok(Some(s.to_string())),
                Err(e) => Err(Bad {
                    column,
                    reason: format!("expected UTF-8 text: {e}"),
                }),
            },
            v => Err(Self::bad(column, "text", v)),
        }
    }

    /// A `TEXT NOT NULL` column holding JSON.
    fn json(&mut self, column: &'static str) -> Result<String, Bad> {
        let s = self.text(column)?;
        check_json_stored(column, &s)?;
        Ok(s)
    }

    /// A nullable `TEXT` column holding JSON.
    fn opt_json(&mut self, column: &'static str) -> Result<Option<String>, Bad> {
        let s = self.opt_text(column)?;
        if let Some(s) = &s {
            check_json_stored(column, s)?;
        }
        Ok(s)
    }

    /// An `INTEGER NOT NULL` column holding a value in `0..=max`.
    fn uint(&mut self, column: &'static str, max: u64) -> Result<u64, Bad> {
        match self.value(column)? {
            ValueRef::Integer(i) => match u64::try_from(i) {
                Ok(u) if u <= max => Ok(u),
                _ => Err(Bad {
                    column,
                    reason: format!("expected an integer in 0..={max}, found {i}"),
                }),
            },
            v => Err(Self::bad(column, "an integer", v)),
        }
    }

    /// An `INTEGER NOT NULL` column holding a nanosecond timestamp or a size.
    fn u64(&mut self, column: &'static str) -> Result<u64, Bad> {
        self.uint(column, i64::MAX as u64)
    }

    /// An `INTEGER NOT NULL` column holding 0 or 1.
    fn bool(&mut self, column: &'static str) -> Result<bool, Bad> {
        Ok(self.uint(column, 1)? == 1)
    }

    /// A nullable `REAL` column holding a finite number.
    fn real(&mut self, column: &'static str) -> Result<Option<f64>, Bad> {
        match self.value(column)? {
            ValueRef::Null => Ok(None),
            ValueRef::Real(f) if f.is_finite() => Ok(Some(f)),
            // SQLite may hand back an integral REAL as INTEGER after a manual edit.
            ValueRef::Integer(i) => Ok(Some(i as f64)),
            v => Err(Self::bad(column, "a finite real or NULL", v)),
        }
    }
}

/// A problem unless a stored `text` is one JSON value.
fn check_json_stored(column: &'static str, text: &str) -> Result<(), Bad> {
    serde_json::from_str::<serde::de::IgnoredAny>(text)
        .map(|_| ())
        .map_err(|e| Bad {
            column,
            reason: format!("not valid JSON ({e}): '{}'", shown(text)),
        })
}

/// A stored row that cannot be read: the row (`run` or `session` with its key, or its
/// rowid when the key cannot be read), the column and what is wrong with its value.
#[derive(Debug)]
pub(crate) struct DamagedRow {
    /// `run` or `session`.
    what: &'static str,
    /// The row's rowid, when it could be read.
    rowid: Option<i64>,
    /// The row's key, when it could be read.
    key: Option<String>,
    /// The column and what is wrong.
    bad: Bad,
}

impl std::fmt::Display for DamagedRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = self.what;
        match (&self.key, self.rowid) {
            (Some(k), Some(r)) => write!(f, "{what} '{k}' (rowid {r})")?,
            (Some(k), None) => write!(f, "{what} '{k}'")?,
            (None, Some(r)) => write!(f, "{what} at rowid {r}")?,
            (None, None) => write!(f, "a {what} row")?,
        }
        write!(f, ": column {}: {}", self.bad.column, self.bad.reason)
    }
}

impl std::error::Error for DamagedRow {}

/// A [`DamagedRow`] of table `what`.
fn damaged(what: &'static str, rowid: Option<i64>, key: Option<&str>, bad: Bad) -> DamagedRow {
    DamagedRow {
        what,
        rowid,
        key: key.map(str::to_string),
        bad,
    }
}

/// Reads the rowid and the key (2nd column) of a row, for a message.
fn rowid_and_key(r: &mut Reader<'_, '_>, key: &'static str) -> (Option<i64>, Result<String, Bad>) {
    let rowid = match r.value("rowid") {
        Ok(ValueRef::Integer(i)) => Some(i),
        _ => None,
    };
    (rowid, r.text(key))
}

/// Decodes a row selected with [`SESSION_COLUMNS`], or says what is wrong with it.
pub(crate) fn decode_session(row: &Row<'_>) -> Result<SessionRow, DamagedRow> {
    let mut r = Reader::new(row);
    let (rowid, id) = rowid_and_key(&mut r, "id");
    let id = id.map_err(|b| damaged("session", rowid, None, b))?;
    let rest = |r: &mut Reader<'_, '_>| -> Result<SessionRow, Bad> {
        Ok(SessionRow {
            id: id.clone(),
            kind: r.text("kind")?,
            state: r.text("state")?,
            source_json: r.json("source_json")?,
            record: r.bool("record")?,
            recording: r.opt_text("recording")?,
            created_ns: r.u64("created_ns")?,
            updated_ns: r.u64("updated_ns")?,
            report_json: r.opt_json("report_json")?,
            error: r.opt_text("error")?,
            operator: r.opt_text("operator")?,
            notes: r.opt_text("notes")?,
        })
    };
    rest(&mut r).map_err(|b| damaged("session", rowid, Some(&id), b))
}

/// Decodes a row selected with [`RUN_COLUMNS`], or says what is wrong with it.
pub(crate) fn decode_run(row: &Row<'_>) -> Result<RunRow, DamagedRow> {
    let mut r = Reader::new(row);
    let (rowid, recording) = rowid_and_key(&mut r, "recording");
    let recording = recording.map_err(|b| damaged("run", rowid, None, b))?;
    let rest = |r: &mut Reader<'_, '_>| -> Result<RunRow, Bad> {
        Ok(RunRow {
            recording: recording.clone(),
            session_id: r.opt_text("session_id")?,
            axis: r.text("axis")?,
            started_ns: r.u64("started_ns")?,
            file_size: r.u64("file_size")?,
            file_mtime_ns: r.u64("file_mtime_ns")?,
            analyzed_ns: r.u64("analyzed_ns")?,
            report_json: r.json("report_json")?,
            ratio: r.real("ratio")?,
            ratio_ci_lo: r.real("ratio_ci_lo")?,
            ratio_ci_hi: r.real("ratio_ci_hi")?,
            stroke_input_um: r.real("stroke_input_um")?,
            stroke_output_um: r.real("stroke_output_um")?,
            sd_x_um: r.real("sd_x_um")?,
            sd_y_um: r.real("sd_y_um")?,
            sd_z_um: r.real("sd_z_um")?,
            natural_frequency_hz: r.real("natural_frequency_hz")?,
            warnings: u32::try_from(r.uint("warnings", u64::from(u32::MAX))?).unwrap_or(u32::MAX),
        })
    };
    rest(&mut r).map_err(|b| damaged("run", rowid, Some(&recording), b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_past_i64_are_an_error_not_a_wrap() {
        assert_eq!(int("started_ns", i64::MAX as u64).unwrap(), i64::MAX);
        let err = int("started_ns", i64::MAX as u64 + 1).unwrap_err();
        assert!(
            matches!(&err, StoreError::Invalid { column: "started_ns", value, .. } if value == "9223372036854775808"),
            "{err:?}"
        );
    }

    #[test]
    fn nan_and_infinity_are_rejected_none_is_null() {
        assert_eq!(real("ratio", None).unwrap(), None);
        assert_eq!(real("ratio", Some(0.3125)).unwrap(), Some(0.3125));
        assert!(real("ratio", Some(f64::NAN)).is_err());
        assert!(real("ratio", Some(f64::INFINITY)).is_err());
    }

    #[test]
    fn json_and_names_are_checked() {
        assert!(json("report_json", r#"{"a": [1, 2]}"#).is_ok());
        assert!(json("report_json", "not json").is_err());
        assert!(json("report_json", "{} {}").is_err(), "one value only");
        assert!(one_of("state", "running", SESSION_STATES, NOT_A_STATE).is_ok());
        assert!(one_of("state", "paused", SESSION_STATES, NOT_A_STATE).is_err());
        assert!(one_of("kind", "program", SESSION_KINDS, NOT_A_KIND).is_ok());
        assert!(one_of("axis", "z", AXES, "").is_err());
    }

    #[test]
    fn shown_cuts_on_a_character_boundary() {
        let long = "µ".repeat(100);
        let s = shown(&long);
        assert_eq!(s.chars().count(), SHOWN_CHARS + 1);
        assert!(s.ends_with('…'));
        assert_eq!(shown("short"), "short");
    }

    #[test]
    fn decoding_names_the_column_and_the_found_value() {
        let conn = rusqlite::Connection::open_in_memory().unwrap();
        let mut stmt = conn
            .prepare("SELECT 7 AS rowid, 'r.mcap', NULL, 'x', 'yesterday'")
            .unwrap();
        let msg = stmt
            .query_row([], |row| Ok(decode_run(row)))
            .unwrap()
            .unwrap_err()
            .to_string();
        assert_eq!(
            msg,
            "run 'r.mcap' (rowid 7): column started_ns: expected an integer, found the text 'yesterday'"
        );
        let mut stmt = conn.prepare("SELECT 3, NULL").unwrap();
        let msg = stmt
            .query_row([], |row| Ok(decode_session(row)))
            .unwrap()
            .unwrap_err()
            .to_string();
        assert_eq!(
            msg,
            "session at rowid 3: column id: expected text, found NULL"
        );
    }
}
