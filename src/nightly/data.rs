//! The data of a nightly report: the report v1 [`Report`] of the period's runs, and the
//! `nightly` object that `report.json` carries beside it (period, generation time,
//! recordings considered, where each run came from, store problems, trends and their
//! control limits, out-of-control points).
//!
//! `report.json` is a report v1 object with one more top-level key, `nightly`
//! ([`NightlyReport`] flattens the report and adds it).

use super::trend::{OutOfControl, Series};
use crate::report::Report;
use serde::Serialize;

/// The `format` of the `nightly` object.
pub const NIGHTLY_FORMAT: &str = "stagecal-nightly/1";

/// `report.json`: report v1 plus `nightly`.
#[derive(Debug, Clone, Serialize)]
pub struct NightlyReport {
    /// The runs of the period, Table 3 attached.
    #[serde(flatten)]
    pub report: Report,
    /// Everything about the night beyond the runs.
    pub nightly: Nightly,
}

/// The `nightly` object.
#[derive(Debug, Clone, Serialize)]
pub struct Nightly {
    /// Always [`NIGHTLY_FORMAT`].
    pub format: &'static str,
    /// The period reported.
    pub period: PeriodInfo,
    /// When the report was made, RFC 3339 local time.
    pub generated_at: String,
    /// The recordings directory, as given.
    pub recordings_dir: String,
    /// The data directory (results store), as given.
    pub data_dir: String,
    /// Every recording of the period, by name.
    pub recordings: Vec<Considered>,
    /// How many runs came from the store's cache.
    pub from_store: usize,
    /// How many recordings were replayed now.
    pub analyzed: usize,
    /// How many recordings could not be used.
    pub failed: usize,
    /// Problems of the results store (a damaged row, a store that cannot be opened, a
    /// failed write) and of the recordings directory, one sentence each; the report
    /// went on without what they concern.
    pub problems: Vec<String>,
    /// Why the report has no workspace (`None` when it has one).
    pub workspace_note: Option<String>,
    /// The trends of the last nights.
    pub trends: Trends,
    /// Every out-of-control value of the trends.
    pub out_of_control: Vec<OutOfControl>,
}

/// The period of the report.
#[derive(Debug, Clone, Serialize)]
pub struct PeriodInfo {
    /// `day`, `since` or `scheduled`.
    pub kind: &'static str,
    /// `2026-12-13`, `24h` or the scheduled time `02:00`.
    pub spec: String,
    /// First instant, RFC 3339 local time.
    pub start: String,
    /// First instant after the period, RFC 3339 local time.
    pub end: String,
    /// The report's date (its directory).
    pub date: String,
    /// How a recording is placed in the period.
    pub selected_by: &'static str,
}

/// Where a run came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunSource {
    /// The store had the analysis of a file of this size and modification time.
    Store,
    /// Replayed now (and stored).
    Analyzed,
    /// The recording could not be used.
    Failed,
}

impl RunSource {
    /// For people.
    pub fn as_str(self) -> &'static str {
        match self {
            RunSource::Store => "store",
            RunSource::Analyzed => "analyzed",
            RunSource::Failed => "not usable",
        }
    }
}

/// A recording of the period.
#[derive(Debug, Clone, Serialize)]
pub struct Considered {
    /// File name in the recordings directory (the store's key).
    pub name: String,
    /// Size, bytes.
    pub bytes: u64,
    /// Modification time, RFC 3339 local time.
    pub modified: String,
    /// Where its run came from.
    pub source: RunSource,
    /// Why it could not be used.
    pub error: Option<String>,
}

/// The trends of the report.
#[derive(Debug, Clone, Serialize)]
pub struct Trends {
    /// The number of nights of the window.
    pub nights: u32,
    /// First night of the window.
    pub first_night: String,
    /// Last night of the window (the report's date).
    pub last_night: String,
    /// How a run is placed in a night.
    pub grouped_by: &'static str,
    /// How the limits are set.
    pub limits: &'static str,
    /// One chart per metric.
    pub series: Vec<Series>,
    /// Partial runs of the window left out of the trends, each with why (empty with
    /// `--allow-partial`, or when every run was complete).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub left_out: Vec<String>,
}

/// How a run is placed in a night (the text of [`Trends::grouped_by`]).
pub const GROUPED_BY: &str =
    "the local calendar date of the recording's file modification time (file_mtime_ns of the store)";

/// How the limits are set (the text of [`Trends::limits`]).
pub const LIMITS_RULE: &str = "individuals (XmR) chart: centre = mean of the baseline (the first up to 20 nights of the window with a value), sigma = mean moving range / 1.128, limits = centre +/- 3 sigma";

/// How a recording is placed in the period (the text of [`PeriodInfo::selected_by`]).
pub const SELECTED_BY: &str =
    "file modification time (when the recording was last written: for a live session, its end)";
