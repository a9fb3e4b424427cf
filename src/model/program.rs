//! `session.program` of the recording format: the program's name and, optionally,
//! what it is planned to do (`program.planned`), from which replay tells a whole run
//! from a partial one (see `schemas/README.md`, section 2.1).

use super::SessionError;
use serde::{Deserialize, Serialize};

/// `session.program`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProgramInfo {
    /// Name of the target program (a preset name, or a lab's own).
    pub name: String,
    /// What the program is meant to do, when the writer knows it (optional: older
    /// recordings, interactive sessions and third-party writers have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned: Option<PlannedProgram>,
}

/// `session.program.planned`: the program a run is meant to carry out, from which a
/// replay tells a whole run from a partial one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlannedProgram {
    /// Screw commands the program issues (one point each).
    pub commands: u64,
    /// Lowest commanded input, µm.
    pub input_from_um: f64,
    /// Highest commanded input, µm.
    pub input_to_um: f64,
    /// Planned length of the acquisition, s from sample 0.
    pub duration_s: f64,
}

impl PlannedProgram {
    /// The planned input span, µm (`input_to_um − input_from_um`).
    pub fn input_span_um(&self) -> f64 {
        self.input_to_um - self.input_from_um
    }
}

impl PlannedProgram {
    /// Checks the planned numbers: finite, `input_to_um ≥ input_from_um`, a positive
    /// duration. Errors name the field.
    pub fn validate(&self) -> Result<(), SessionError> {
        for (field, value) in [
            ("program.planned.input_from_um", self.input_from_um),
            ("program.planned.input_to_um", self.input_to_um),
        ] {
            if !value.is_finite() {
                return Err(SessionError::NotFinite {
                    field: field.into(),
                    value,
                });
            }
        }
        if self.input_to_um < self.input_from_um {
            return Err(SessionError::Order {
                field: "program.planned.input_to_um".into(),
                value: self.input_to_um,
                bound: self.input_from_um,
            });
        }
        super::positive("program.planned.duration_s", self.duration_s)
    }
}
