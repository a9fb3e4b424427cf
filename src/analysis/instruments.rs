//! The instrument figures of the uncertainty budget: `deploy/instruments.toml`
//! ([`DEFAULT_INSTRUMENTS_TOML`], embedded), or a file given in its place, layered
//! over the embedded one (a key the file leaves out keeps the embedded value).
//! Parsing and validation are pure: the file is read by the shell
//! (`run::inputs::instruments`), whose errors name it.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `deploy/instruments.toml`, embedded: the figures used when no file is given.
pub const DEFAULT_INSTRUMENTS_TOML: &str = include_str!("../../deploy/instruments.toml");

/// The instrument figures (each a half-width of a rectangular distribution; the
/// comments of `deploy/instruments.toml` give each value's source or assumption).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instruments {
    /// The ECL202 eddy-current sensors.
    pub ecl202: Ecl202,
    /// The NI USB-4432.
    pub usb4432: Usb4432,
    /// Sensor-to-target alignment.
    pub alignment: Alignment,
    /// Thermal drift over the run.
    pub drift: Drift,
}

/// `[ecl202]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ecl202 {
    /// Sensitivity tolerance, fraction of reading.
    pub sensitivity_tolerance: f64,
    /// Bow amplitude at the range ends, fraction of the full-scale range.
    pub linearity_fs: f64,
}

/// `[usb4432]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Usb4432 {
    /// Gain accuracy, fraction of reading, per channel.
    pub gain_accuracy: f64,
    /// Offset accuracy, V, per channel.
    pub offset_accuracy_v: f64,
}

/// `[alignment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Alignment {
    /// Largest sensor-to-motion angle, degrees.
    pub max_angle_deg: f64,
}

/// `[drift]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drift {
    /// Offset drift rate of each sensor, µm/s.
    pub rate_um_per_s: f64,
}

/// Why an instruments file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum InstrumentsError {
    /// The file could not be read.
    #[error("cannot read instruments file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("instruments: {0}")]
    Parse(String),
    /// A value outside its bound.
    #[error("instruments: `{key}` = {}: must be {bound}", crate::model::Shown(*.value))]
    Invalid {
        /// The key, `section.name`.
        key: &'static str,
        /// The value given.
        value: f64,
        /// The bound, in words.
        bound: &'static str,
    },
    /// An error of a named file.
    #[error("instruments file {}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<InstrumentsError>,
    },
}

/// `0 ≤ value ≤ max`, finite, or an error naming the key and the bound.
fn check(
    key: &'static str,
    value: f64,
    max: f64,
    bound: &'static str,
) -> Result<(), InstrumentsError> {
    if value.is_finite() && (0.0..=max).contains(&value) {
        Ok(())
    } else {
        Err(InstrumentsError::Invalid { key, value, bound })
    }
}

impl Instruments {
    /// Checks every value against its bound (a tolerance is a non-negative
    /// half-width, and no larger than a figure that would make the budget meaningless).
    pub fn validate(&self) -> Result<(), InstrumentsError> {
        check(
            "ecl202.sensitivity_tolerance",
            self.ecl202.sensitivity_tolerance,
            0.1,
            "between 0 and 0.1 (a fraction of reading: 10 %)",
        )?;
        check(
            "ecl202.linearity_fs",
            self.ecl202.linearity_fs,
            0.05,
            "between 0 and 0.05 (a fraction of full scale: 5 %)",
        )?;
        check(
            "usb4432.gain_accuracy",
            self.usb4432.gain_accuracy,
            0.1,
            "between 0 and 0.1 (a fraction of reading: 10 %)",
        )?;
        check(
            "usb4432.offset_accuracy_v",
            self.usb4432.offset_accuracy_v,
            1.0,
            "between 0 and 1 V",
        )?;
        check(
            "alignment.max_angle_deg",
            self.alignment.max_angle_deg,
            10.0,
            "between 0 and 10 degrees",
        )?;
        check(
            "drift.rate_um_per_s",
            self.drift.rate_um_per_s,
            1.0,
            "between 0 and 1 um/s",
        )
    }
}

/// Puts every key of `over` into `base`, recursing into tables.
fn layer(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => layer(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Parses `text` over the embedded defaults and validates the result.
pub fn from_toml_str(text: &str) -> Result<Instruments, InstrumentsError> {
    let parse = |t: &str| {
        t.parse::<toml::Table>()
            .map_err(|e| InstrumentsError::Parse(e.to_string()))
    };
    let mut base = parse(DEFAULT_INSTRUMENTS_TOML)?;
    layer(&mut base, parse(text)?);
    let i: Instruments = toml::Value::Table(base)
        .try_into()
        .map_err(|e: toml::de::Error| InstrumentsError::Parse(e.to_string()))?;
    i.validate()?;
    Ok(i)
}

/// The embedded figures ([`DEFAULT_INSTRUMENTS_TOML`]).
pub fn default_instruments() -> Instruments {
    static DEFAULT: std::sync::OnceLock<Instruments> = std::sync::OnceLock::new();
    DEFAULT
        .get_or_init(|| {
            // The embedded file is checked by a unit test; it cannot fail at run time.
            from_toml_str("").expect("deploy/instruments.toml parses and validates")
        })
        .clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_file_parses() {
        let i = from_toml_str("").unwrap();
        assert_eq!(i.ecl202.sensitivity_tolerance, 0.005);
        assert_eq!(i.usb4432.gain_accuracy, 0.001);
        assert_eq!(i, default_instruments());
    }

    #[test]
    fn a_missing_key_keeps_the_embedded_value() {
        let i = from_toml_str("[ecl202]\nsensitivity_tolerance = 0.002\n").unwrap();
        assert_eq!(i.ecl202.sensitivity_tolerance, 0.002);
        // Same section, key left out: the embedded value.
        assert_eq!(i.ecl202.linearity_fs, 0.001);
        // Sections left out: the embedded values.
        assert_eq!(i.drift.rate_um_per_s, 0.0015);
        assert_eq!(i.alignment.max_angle_deg, 1.0);
    }

    #[test]
    fn a_negative_tolerance_names_the_key_and_the_bound() {
        let e = from_toml_str("[ecl202]\nsensitivity_tolerance = -0.01\n").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("ecl202.sensitivity_tolerance") && msg.contains("-0.01"),
            "{msg}"
        );
        assert!(msg.contains("between 0 and 0.1"), "{msg}");
        let e = from_toml_str("[alignment]\nmax_angle_deg = 45.0\n").unwrap_err();
        assert!(e.to_string().contains("alignment.max_angle_deg"), "{e}");
        let e = from_toml_str("[drift]\nrate_um_per_s = nan\n").unwrap_err();
        assert!(e.to_string().contains("drift.rate_um_per_s"), "{e}");
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_errors() {
        let e = from_toml_str("[ecl202]\nsensitivity = 0.01\n").unwrap_err();
        assert!(e.to_string().contains("sensitivity"), "{e}");
        let e = from_toml_str("[usb4432]\ngain_accuracy = \"big\"\n").unwrap_err();
        assert!(e.to_string().contains("gain_accuracy"), "{e}");
    }
}
