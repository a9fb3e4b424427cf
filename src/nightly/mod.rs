//! The nightly report (`stagecal report`, and the daemon's scheduler): every recording
//! of a period, analyzed (or taken from the results store), rendered as one
//! self-contained HTML page with inline SVG figures, as Markdown, as report v1 JSON
//! with a `nightly` object, and as the points' CSV; with trends of the last nights as
//! individuals (XmR) control charts.
//!
//! # Which recordings, which night
//!
//! A recording belongs to a period by its **file modification time**: when it was last
//! written, which for a live session is its end. (A fresh clone's shipped recordings
//! were written at clone time, so they fall in `--since 24h`.) The *night* of a run,
//! for the trends, is the local calendar date of the same modification time, as stored
//! in the run's row (`file_mtime_ns`); the session's start time is not used, so the
//! period and the trends never disagree about where a run belongs.
//!
//! # What this module owns
//!
//! - [`period`]: the period of a report (`--date`, `--since`, a scheduled night) and
//!   local-time arithmetic (pure).
//! - [`control`]: FUNCTIONAL CORE, the XmR chart limits (pure).
//! - [`trend`]: FUNCTIONAL CORE, runs grouped by night into the trend series (pure).
//! - [`data`]: the `nightly` object of `report.json`.
//! - [`collect`]: the shell: listing recordings, the store cache, replay.
//! - [`markdown`], [`page`], [`plot`], [`mdhtml`]: renderers (pure functions of the data).
//! - [`command`]: `stagecal report` and [`command::generate`], the one entry point the
//!   CLI and the daemon share.
//! - [`scheduler`]: the daemon's nightly task, [`scheduler::Reports`] (one report at a
//!   time) and the listing of written reports.
//!
//! # What it must not touch
//!
//! The analysis (it renders [`crate::report::Report`]s and computes only the control
//! limits and the nightly groupings), the recordings (read only), the store's SQL (it
//! uses [`crate::store::Store`]'s methods).
#![deny(missing_docs)]

pub mod collect;
pub mod command;
pub mod control;
pub mod data;
pub mod markdown;
pub mod mdhtml;
pub mod page;
pub mod period;
pub mod plot;
pub mod scheduler;
pub mod trend;

pub use command::{generate, NightlyFile, NightlyOptions, NightlySummary};
pub use period::Period;
pub use scheduler::{list_reports, next_run, run_scheduler, NightlyConfig, Reports};

use std::path::PathBuf;

/// An error of the nightly report.
#[derive(Debug, thiserror::Error)]
pub enum NightlyError {
    /// `--since` is not a number of hours or days.
    #[error(
        "--since {value:?}: {why} (expected a whole number of hours or days, e.g. 24h, 12h, 7d)"
    )]
    BadSpan {
        /// The value given.
        value: String,
        /// What is wrong.
        why: &'static str,
    },
    /// A date is not `YYYY-MM-DD`.
    #[error("{value:?} is not a date YYYY-MM-DD")]
    BadDate {
        /// The value given.
        value: String,
    },
    /// A date outside [`period::date_range`].
    #[error("{value:?} is out of range: a report's date is from {first} to {last} (every instant of its local day must be a time stagecal records, nanoseconds since 1970-01-01 in 64 bits, which end in April 2262)")]
    DateOutOfRange {
        /// The value given.
        value: String,
        /// The first date accepted.
        first: chrono::NaiveDate,
        /// The last date accepted.
        last: chrono::NaiveDate,
    },
    /// A time of day is not `HH:MM`.
    #[error("{value:?} is not a time of day HH:MM (00:00 to 23:59)")]
    BadTime {
        /// The value given.
        value: String,
    },
    /// A setting is out of range.
    #[error("{field} {why}")]
    Invalid {
        /// The setting.
        field: &'static str,
        /// The rule.
        why: &'static str,
    },
    /// The output directory or a file in it could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The instrument figures (a bad `--instruments` file, or `[nightly] instruments`).
    #[error("the instrument figures for the uncertainty budget")]
    Instruments {
        /// Why (the file, the key).
        #[source]
        source: crate::analysis::instruments::InstrumentsError,
    },
    /// The asset register (a bad `--assets` file, or `[assets] file`).
    #[error("the asset register")]
    Assets {
        /// Why (the file, the key).
        #[source]
        source: crate::assets::AssetsError,
    },
    /// Stopped by a signal `stagecal report` watches, before any file of the report
    /// was written (the runs already stored stay: each is whole).
    #[error("the report was not written")]
    Interrupted {
        /// The signal.
        #[source]
        source: crate::outcome::Interrupted,
    },
    /// The stage model for Table 3 could not be built (a bad `--stage` file).
    #[error("the stage model for Table 3")]
    Model {
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// `ns` since the Unix epoch as a local time (clamped to the representable range).
pub(crate) fn local_ns(ns: u64) -> chrono::DateTime<chrono::Local> {
    use chrono::TimeZone;
    chrono::Local.timestamp_nanos(i64::try_from(ns).unwrap_or(i64::MAX))
}

/// A local time as ns since the Unix epoch (0 before 1970).
pub(crate) fn ns_of<Tz: chrono::TimeZone>(t: &chrono::DateTime<Tz>) -> u64 {
    t.timestamp_nanos_opt()
        .and_then(|n| u64::try_from(n).ok())
        .unwrap_or(0)
}
