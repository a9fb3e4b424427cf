//! The job: a report to make ([`Job`], why: [`Trigger`]), the one being made
//! ([`Running`]), the last one ([`LastRun`]) and why an on-demand one was refused
//! ([`RunNowError`]).

use super::super::command::NightlySummary;
use super::super::period::Period;
use chrono::{DateTime, Local, NaiveDate};
use serde::Serialize;

/// Why a report was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// At its time.
    Scheduled,
    /// At start, for a missed night.
    CatchUp,
    /// On demand (`POST /api/v1/reports`).
    Manual,
}

/// A report to make: its date and period.
#[derive(Debug, Clone)]
pub struct Job {
    /// The report's date.
    pub date: NaiveDate,
    /// The period it covers.
    pub period: Period,
    /// Why it is made.
    pub trigger: Trigger,
}

impl Job {
    /// The on-demand report at `now`: the 24 hours ending now.
    pub fn manual(now: &DateTime<Local>) -> Job {
        let period = Period::since(now, &super::super::period::Span::day());
        Job {
            date: period.date,
            period,
            trigger: Trigger::Manual,
        }
    }
}

/// The report being made.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Running {
    /// Its date.
    #[serde(serialize_with = "super::super::trend::ser_date")]
    pub date: NaiveDate,
    /// Why.
    pub trigger: Trigger,
    /// When it started, RFC 3339 local time.
    pub started: String,
}

/// The last report made.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LastRun {
    /// What ran.
    #[serde(flatten)]
    pub run: Running,
    /// When it ended, RFC 3339 local time.
    pub finished: String,
    /// What it did, when it worked.
    pub summary: Option<NightlySummary>,
    /// Why it failed, when it did.
    pub error: Option<String>,
}

/// Why [`Reports::run_now`] made no report.
#[derive(Debug, thiserror::Error)]
pub enum RunNowError {
    /// A report is being made (answer 409 and let the client retry).
    #[error(
        "a report ({trigger:?}, {date}) is being made since {started}; try again when it is done"
    )]
    Busy {
        /// Its date.
        date: String,
        /// Why it runs.
        trigger: Trigger,
        /// Since when.
        started: String,
    },
    /// The report failed.
    #[error("the report failed: {0}")]
    Failed(String),
}
