//! `[nightly]`: the daemon's nightly report configuration ([`NightlyConfig`]) and the
//! `"HH:MM"` time of day it is written in ([`TimeOfDay`]), checked once.

use super::super::command::{DEFAULT_NIGHTS, MAX_NIGHTS};
use super::super::period::parse_time;
use super::super::NightlyError;
use chrono::NaiveTime;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::PathBuf;

/// A local time of day, written `"HH:MM"` in the config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeOfDay(pub NaiveTime);

impl TimeOfDay {
    /// The time.
    pub fn time(self) -> NaiveTime {
        self.0
    }
}

impl std::str::FromStr for TimeOfDay {
    type Err = NightlyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_time(s).map(TimeOfDay)
    }
}

impl Serialize for TimeOfDay {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&self.0.format("%H:%M"))
    }
}

impl<'de> Deserialize<'de> for TimeOfDay {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// `[nightly]`: the daemon's nightly report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NightlyConfig {
    /// Whether the daemon makes the nightly report (default true).
    pub enabled: bool,
    /// Local time of day of the report, `"HH:MM"` (default `"02:00"`); the report of a
    /// day covers the night from this time the day before.
    pub at: TimeOfDay,
    /// The reports directory (default `reports`): one `YYYY-MM-DD/` per report.
    pub out_dir: PathBuf,
    /// Nights of the trends (default 30, at most 3660).
    pub nights: u32,
    /// Instrument figures for the reports' uncertainty budgets, as `stagecal report
    /// --instruments` (default: none, the embedded deploy/instruments.toml). Read when
    /// the config is checked, so a bad file stops the daemon at start, not a night.
    pub instruments: Option<PathBuf>,
}

impl Default for NightlyConfig {
    fn default() -> Self {
        NightlyConfig {
            enabled: true,
            at: TimeOfDay(NaiveTime::from_hms_opt(2, 0, 0).unwrap_or(NaiveTime::MIN)),
            out_dir: "reports".into(),
            nights: DEFAULT_NIGHTS,
            instruments: None,
        }
    }
}

impl NightlyConfig {
    /// Checks the ranges serde cannot (`nights` in 1..=3660) and reads the
    /// `instruments` file.
    pub fn validate(&self) -> Result<(), NightlyError> {
        if !(1..=MAX_NIGHTS).contains(&self.nights) {
            return Err(NightlyError::Invalid {
                field: "nightly.nights",
                why: "must be between 1 and 3660",
            });
        }
        if let Some(p) = &self.instruments {
            crate::run::inputs::instruments(p)
                .map_err(|source| NightlyError::Instruments { source })?;
        }
        Ok(())
    }
}
