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
