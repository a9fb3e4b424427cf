//! The lab's asset register (`deploy/assets.toml`, `[assets] file`): the laboratory,
//! the stages under test (by the id a recording's `session.stage.id` carries, with
//! model, serial and owner), and the measuring instruments by serial, each with its
//! own calibration certificate (number, issuing lab, date, due date) and the figures
//! that certificate states for the budget.
//!
//! Parsing, validation and the questions asked of the register are pure: the file is
//! read by the shell (`run::inputs::assets`), the date to check against is passed in.
//! A certificate is valid up to and including its due date; the day after, the
//! instrument is overdue.

use crate::analysis::instruments::Instruments;
use crate::model::Role;
use chrono::NaiveDate;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[assets]` of the daemon's configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssetsConfig {
    /// The register's file (`None`: no register; sessions and reports use the built-in
    /// instrument figures, and say so). Serialised as null when unset, so that the
    /// key is listed with the others.
    pub file: Option<PathBuf>,
}

/// The register.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Assets {
    /// The laboratory that issues certificates.
    pub lab: Lab,
    /// The stages under test.
    pub stages: Vec<StageAsset>,
    /// The measuring instruments.
    pub instruments: Vec<Instrument>,
}

/// `[lab]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lab {
    /// The laboratory's name.
    pub name: String,
    /// Its address, as printed on a certificate.
    pub address: String,
    /// Its accreditation (body and number), when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accreditation: Option<String>,
}

/// One `[[stage]]`: an item calibrated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageAsset {
    /// The id a recording names it by (`session.stage.id`).
    pub id: String,
    /// Model, as the maker names it.
    pub model: String,
    /// The maker's serial number.
    pub serial: String,
    /// The customer: who owns the stage.
    pub owner: String,
    /// The customer's contact (address, e-mail).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub owner_contact: Option<String>,
}

/// What an instrument is, which says which figures its certificate must state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InstrumentKind {
    /// A Lion Precision ECL202 eddy-current sensor (one channel).
    Ecl202,
    /// An NI USB-4432 (the DAQ).
    Usb4432,
}

impl InstrumentKind {
    /// The kind as the register spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            InstrumentKind::Ecl202 => "ecl202",
            InstrumentKind::Usb4432 => "usb4432",
        }
    }
}

/// One `[[instrument]]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Instrument {
    /// The serial number a recording names it by (`session.daq.serial`,
    /// `session.channels[].sensor_serial`).
    pub serial: String,
    /// What it is.
    pub kind: InstrumentKind,
    /// Model, as printed.
    pub model: String,
    /// Its calibration certificate.
    pub certificate: InstrumentCertificate,
}

/// An instrument's own calibration certificate and the figures it states.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InstrumentCertificate {
    /// The certificate's number.
    pub number: String,
    /// The laboratory that issued it.
    pub lab: String,
    /// The date of calibration.
    pub date: NaiveDate,
    /// The last day it is valid.
    pub due: NaiveDate,
    /// Sensitivity tolerance, fraction of reading (an ECL202).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensitivity_tolerance: Option<f64>,
    /// Nonlinearity, fraction of full scale (an ECL202).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linearity_fs: Option<f64>,
    /// Gain accuracy, fraction of reading (a USB-4432).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain_accuracy: Option<f64>,
    /// Offset accuracy, V (a USB-4432).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub offset_accuracy_v: Option<f64>,
}

/// Why a register cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum AssetsError {
    /// The file could not be read.
    #[error("cannot read asset register {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, an unknown or missing key, a value of the wrong type.
    #[error("assets: {0}")]
    Parse(String),
    /// A value that cannot be right.
    #[error("assets: {0}")]
    Invalid(String),
    /// An error of a named file.
    #[error("asset register {}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<AssetsError>,
    },
}

/// A date as TOML writes one (`2027-03-02`) or as a string of that form.
fn date<'de, D: serde::Deserializer<'de>>(d: D) -> Result<NaiveDate, D::Error> {
    use serde::de::Error;
    let text = match toml::Value::deserialize(d)? {
        toml::Value::Datetime(dt) => match (dt.date, dt.time) {
            (Some(date), None) => date.to_string(),
            _ => {
                return Err(D::Error::custom(format!(
                    "{dt}: a date (YYYY-MM-DD) without a time"
                )))
            }
        },
        toml::Value::String(s) => s,
        other => return Err(D::Error::custom(format!("{other}: a date (YYYY-MM-DD)"))),
    };
    NaiveDate::parse_from_str(&text, "%Y-%m-%d")
        .ok()
        .filter(|d| d.format("%Y-%m-%d").to_string() == text)
        .ok_or_else(|| D::Error::custom(format!("{text:?}: a date (YYYY-MM-DD)")))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCertificate {
    number: String,
    lab: String,
    #[serde(deserialize_with = "date")]
    date: NaiveDate,
    #[serde(deserialize_with = "date")]
    due: NaiveDate,
    sensitivity_tolerance: Option<f64>,
    linearity_fs: Option<f64>,
    gain_accuracy: Option<f64>,
    offset_accuracy_v: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInstrument {
    serial: String,
    kind: InstrumentKind,
    model: String,
    certificate: RawCertificate,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAssets {
    lab: Lab,
    #[serde(default)]
    stage: Vec<StageAsset>,
    #[serde(default)]
    instrument: Vec<RawInstrument>,
}

/// A text field: not empty, no control characters, at most 200 characters.
fn text(what: &str, v: &str) -> Result<(), AssetsError> {
    if v.trim().is_empty() || v.chars().count() > 200 || v.chars().any(char::is_control) {
        return Err(AssetsError::Invalid(format!(
            "{what} = {v:?}: must be 1 to 200 characters, none of them a control character"
        )));
    }
    Ok(())
}

/// A figure of a certificate: required for its kind, refused for the other kind, and
/// within the bound `deploy/instruments.toml`'s figure has.
fn figure(
    serial: &str,
    key: &str,
    value: Option<f64>,
    wanted: bool,
    max: f64,
) -> Result<Option<f64>, AssetsError> {
    match (value, wanted) {
        (None, true) => Err(AssetsError::Invalid(format!(
            "instrument {serial:?}: its certificate must state `{key}`"
        ))),
        (Some(_), false) => Err(AssetsError::Invalid(format!(
            "instrument {serial:?}: `{key}` is not a figure of this kind of instrument"
        ))),
        (Some(v), true) if !(v.is_finite() && (0.0..=max).contains(&v)) => {
            Err(AssetsError::Invalid(format!(
                "instrument {serial:?}: `certificate.{key}` = {}: must be between 0 and {max}",
                crate::model::Shown(v)
            )))
        }
        (v, _) => Ok(v),
    }
}

fn instrument(raw: RawInstrument) -> Result<Instrument, AssetsError> {
    let s = raw.serial.clone();
    text("instrument.serial", &raw.serial)?;
    text(&format!("instrument {s:?} model"), &raw.model)?;
    let c = raw.certificate;
    text(&format!("instrument {s:?} certificate.number"), &c.number)?;
    text(&format!("instrument {s:?} certificate.lab"), &c.lab)?;
    if c.due < c.date {
        return Err(AssetsError::Invalid(format!(
            "instrument {s:?}: its certificate is due ({}) before it was issued ({})",
            c.due, c.date
        )));
    }
    let sensor = raw.kind == InstrumentKind::Ecl202;
    Ok(Instrument {
        certificate: InstrumentCertificate {
            sensitivity_tolerance: figure(
                &s,
                "sensitivity_tolerance",
                c.sensitivity_tolerance,
                sensor,
                0.1,
            )?,
            linearity_fs: figure(&s, "linearity_fs", c.linearity_fs, sensor, 0.05)?,
            gain_accuracy: figure(&s, "gain_accuracy", c.gain_accuracy, !sensor, 0.1)?,
            offset_accuracy_v: figure(&s, "offset_accuracy_v", c.offset_accuracy_v, !sensor, 1.0)?,
            number: c.number,
            lab: c.lab,
            date: c.date,
            due: c.due,
        },
        serial: raw.serial,
        kind: raw.kind,
        model: raw.model,
    })
}

/// Parses and checks a register: every text field set, every serial and stage id
/// once, every certificate with the figures of its kind and a due date not before its
/// date.
pub fn from_toml_str(toml_text: &str) -> Result<Assets, AssetsError> {
    let raw: RawAssets =
        toml::from_str(toml_text).map_err(|e| AssetsError::Parse(e.to_string()))?;
    text("lab.name", &raw.lab.name)?;
    text("lab.address", &raw.lab.address)?;
    if let Some(a) = &raw.lab.accreditation {
        text("lab.accreditation", a)?;
    }
    for st in &raw.stage {
        text("stage.id", &st.id)?;
        text(&format!("stage {:?} model", st.id), &st.model)?;
        text(&format!("stage {:?} serial", st.id), &st.serial)?;
        text(&format!("stage {:?} owner", st.id), &st.owner)?;
        if let Some(c) = &st.owner_contact {
            text(&format!("stage {:?} owner_contact", st.id), c)?;
        }
    }
    let instruments = raw
        .instrument
        .into_iter()
        .map(instrument)
        .collect::<Result<Vec<_>, _>>()?;
    let twice = |names: Vec<&str>, what: &str| {
        let mut sorted = names.clone();
        sorted.sort_unstable();
        match sorted.windows(2).find(|w| w[0] == w[1]) {
            Some(w) => Err(AssetsError::Invalid(format!(
                "{what} {:?} is listed twice",
                w[0]
            ))),
            None => Ok(()),
        }
    };
    twice(raw.stage.iter().map(|s| s.id.as_str()).collect(), "stage")?;
    twice(
        instruments.iter().map(|i| i.serial.as_str()).collect(),
        "instrument",
    )?;
    Ok(Assets {
        lab: raw.lab,
        stages: raw.stage,
        instruments,
    })
}

/// The instruments a run names by serial: the DAQ and a sensor per channel role.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Used {
    /// `session.stage.id`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// `session.daq.serial`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub daq: Option<String>,
    /// `session.channels[].sensor_serial`, by role, in channel order.
    #[serde(default)]
    pub sensors: Vec<(Role, String)>,
    /// The measured channels (input, x, y, z) that name no serial: their sensors'
    /// figures are not any certificate's.
    #[serde(default)]
    pub unnamed: usize,
}

impl Used {
    /// Every serial named, the DAQ first.
    pub fn serials(&self) -> impl Iterator<Item = &str> {
        self.daq
            .as_deref()
            .into_iter()
            .chain(self.sensors.iter().map(|(_, s)| s.as_str()))
    }
}

/// An instrument whose certificate was past its due date on the day asked about.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Overdue {
    /// Its serial.
    pub serial: String,
    /// Its certificate's number.
    pub certificate: String,
    /// The last day the certificate was valid.
    pub due: NaiveDate,
}

impl std::fmt::Display for Overdue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "instrument {} is overdue for calibration: its certificate {} was due on {}",
            self.serial, self.certificate, self.due
        )
    }
}

/// The figures a budget is made with, and where each came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Figures {
    /// The figures.
    pub instruments: Instruments,
    /// The budget's `instruments` source: the certificates, or the built-in figures.
    pub source: String,
    /// Whether every instrument figure came from a certificate.
    pub from_certificates: bool,
}

impl Assets {
    /// The instrument of serial `serial`.
    pub fn instrument(&self, serial: &str) -> Option<&Instrument> {
        self.instruments.iter().find(|i| i.serial == serial)
    }

    /// The stage of id `id`.
    pub fn stage(&self, id: &str) -> Option<&StageAsset> {
        self.stages.iter().find(|s| s.id == id)
    }

    /// Checks that every serial `used` names is in the register as the right kind.
    pub fn check_known(&self, used: &Used) -> Result<(), AssetsError> {
        let want = |serial: &str, kind: InstrumentKind, what: &str| match self.instrument(serial) {
            None => Err(AssetsError::Invalid(format!(
                "{what} {serial:?} is not in the asset register"
            ))),
            Some(i) if i.kind != kind => Err(AssetsError::Invalid(format!(
                "{what} {serial:?} is a {} in the asset register, not a {}",
                i.kind.as_str(),
                kind.as_str()
            ))),
            Some(_) => Ok(()),
        };
        if let Some(d) = &used.daq {
            want(d, InstrumentKind::Usb4432, "the DAQ")?;
        }
        for (role, s) in &used.sensors {
            want(s, InstrumentKind::Ecl202, &format!("the {role} sensor"))?;
        }
        Ok(())
    }

    /// The instruments `used` names whose certificate was past due on `day`.
    pub fn overdue(&self, used: &Used, day: NaiveDate) -> Vec<Overdue> {
        used.serials()
            .filter_map(|s| self.instrument(s))
            .filter(|i| day > i.certificate.due)
            .map(|i| Overdue {
                serial: i.serial.clone(),
                certificate: i.certificate.number.clone(),
                due: i.certificate.due,
            })
            .collect()
    }

    /// The budget's figures for a run that used `used`: each sensor figure the largest
    /// any of its sensors states (one figure stands for every sensor in the budget, so
    /// the worst is the conservative one): a sensor in the register by its
    /// certificate, a sensor named by no serial or not in the register by `base`'s
    /// figure; the DAQ's from its certificate; the alignment and drift (no instrument
    /// certificate states them) from `base`.
    pub fn figures(&self, used: &Used, base: &Instruments, base_source: &str) -> Figures {
        let mut f = base.clone();
        let mut numbers = Vec::new();
        let sensors: Vec<&Instrument> = used
            .sensors
            .iter()
            .filter_map(|(_, s)| self.instrument(s))
            .filter(|i| i.kind == InstrumentKind::Ecl202)
            .collect();
        let all_sensors =
            !used.sensors.is_empty() && sensors.len() == used.sensors.len() && used.unnamed == 0;
        if !sensors.is_empty() {
            // A sensor without a certificate here stands at the base figure.
            let floor = |v: f64| if all_sensors { 0.0 } else { v };
            let worst = |pick: fn(&InstrumentCertificate) -> Option<f64>, base: f64| {
                sensors
                    .iter()
                    .filter_map(|i| pick(&i.certificate))
                    .fold(floor(base), f64::max)
            };
            f.ecl202.sensitivity_tolerance = worst(
                |c| c.sensitivity_tolerance,
                base.ecl202.sensitivity_tolerance,
            );
            f.ecl202.linearity_fs = worst(|c| c.linearity_fs, base.ecl202.linearity_fs);
            numbers.extend(
                sensors
                    .iter()
                    .map(|i| format!("{} ({})", i.certificate.number, i.serial)),
            );
        }
        let daq = used
            .daq
            .as_deref()
            .and_then(|s| self.instrument(s))
            .filter(|i| i.kind == InstrumentKind::Usb4432);
        if let Some(d) = daq {
            f.usb4432.gain_accuracy = d
                .certificate
                .gain_accuracy
                .unwrap_or(f.usb4432.gain_accuracy);
            f.usb4432.offset_accuracy_v = d
                .certificate
                .offset_accuracy_v
                .unwrap_or(f.usb4432.offset_accuracy_v);
            numbers.insert(0, format!("{} ({})", d.certificate.number, d.serial));
        }
        let from_certificates = all_sensors && daq.is_some();
        let source = if numbers.is_empty() {
            base_source.to_string()
        } else {
            format!(
                "certificates {}; {} from {base_source}",
                numbers.join(", "),
                if from_certificates {
                    "alignment and drift".to_string()
                } else {
                    "the instruments the run names by no serial or not in the register, alignment and drift".to_string()
                }
            )
        };
        Figures {
            instruments: f,
            source,
            from_certificates,
        }
    }
}

#[cfg(test)]
mod tests;
