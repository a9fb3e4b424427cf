//! The TOML configuration file: it describes the pipeline (capture parameters now;
//! sources, schedules and the daemon later). Unknown keys are errors; every field has
//! a default, so an empty file is a valid configuration.

use crate::align::CaptureConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole configuration file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Settle detection and point capture (see `align`).
    pub capture: CaptureConfig,
    /// The daemon (`stagecal serve`).
    pub daemon: DaemonConfig,
    /// The daemon's nightly report (`at`, output directory, nights of trend).
    pub nightly: crate::nightly::NightlyConfig,
}

/// `[daemon]`: where the daemon listens and keeps its files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// Listen address. The default is loopback only; expose it on purpose.
    pub bind: String,
    /// Directory of recordings (sessions write here; `/recordings` lists it).
    pub recordings_dir: std::path::PathBuf,
    /// Data directory (the SQLite results store).
    pub data_dir: std::path::PathBuf,
    /// When set, every mutating request needs `Authorization: Bearer <token>`.
    pub auth_token: Option<String>,
    /// Longest time SIGINT/SIGTERM waits for sessions to finalize, s.
    pub shutdown_timeout_s: f64,
    /// Largest request body, bytes (bigger: 413).
    pub max_body_bytes: usize,
    /// Most sessions running at once (more: 409).
    pub max_sessions: usize,
    /// Longest wall time between chunk flushes of a recording, s.
    pub flush_interval_s: f64,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        DaemonConfig {
            bind: "127.0.0.1:8750".into(),
            recordings_dir: "recordings".into(),
            data_dir: "var".into(),
            auth_token: None,
            shutdown_timeout_s: 10.0,
            max_body_bytes: 64 * 1024,
            max_sessions: 8,
            flush_interval_s: 1.0,
        }
    }
}

/// Why a configuration file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// It could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// It is not valid TOML for this schema.
    #[error("{path}: {source}")]
    Toml {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: toml::de::Error,
    },
    /// A `[nightly]` setting is out of range.
    #[error("{path}: nightly: {detail}")]
    Nightly {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// A daemon setting is out of range.
    #[error("{path}: {field} {why}")]
    Daemon {
        /// The file.
        path: String,
        /// The field.
        field: &'static str,
        /// The rule.
        why: &'static str,
    },
    /// A value is out of range.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: crate::align::CaptureConfigError,
    },
}

impl Config {
    /// Parses and validates a configuration file's text.
    pub fn from_toml(path: &str, text: &str) -> Result<Config, ConfigFileError> {
        let c: Config = toml::from_str(text).map_err(|source| ConfigFileError::Toml {
            path: path.to_string(),
            source,
        })?;
        c.capture
            .validate()
            .map_err(|source| ConfigFileError::Invalid {
                path: path.to_string(),
                source,
            })?;
        Ok(c)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigFileError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigFileError::Io {
            path: name.clone(),
            source,
        })?;
        Config::from_toml(&name, &text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_defaults_and_unknown_keys_are_errors() {
        assert_eq!(Config::from_toml("a", "").unwrap(), Config::default());
        let c = Config::from_toml("a", "[capture]\nband_um = 0.1\n").unwrap();
        assert_eq!(c.capture.band_um, 0.1);
        let e = Config::from_toml("a", "[capture]\nbandwidth = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bandwidth"), "{e}");
        let e = Config::from_toml("a", "[capture]\ndwell_s = -1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("capture.dwell_s"), "{e}");
    }
}
