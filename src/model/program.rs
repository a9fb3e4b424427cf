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

#[cfg(test)]
mod tests {
    use crate::model::Session;

    fn session(program: &str) -> Session {
        let mut v: serde_json::Value =
            serde_json::from_str(include_str!("../../tests/data/session_example.json")).unwrap();
        v["program"] = serde_json::from_str(program).unwrap();
        serde_json::from_value(v).unwrap()
    }

    #[test]
    fn planned_is_optional_and_round_trips() {
        // Without it (older recordings, third-party writers): valid, planned unknown.
        let s = session(r#"{ "name": "lab-own" }"#);
        s.validate().unwrap();
        assert_eq!(s.program.as_ref().unwrap().planned, None);
        assert!(!serde_json::to_string(&s).unwrap().contains("planned"));
        let s = session(
            r#"{ "name": "paper-x", "planned": { "commands": 32, "input_from_um": 0.0,
                 "input_to_um": 350.0, "duration_s": 43.0 } }"#,
        );
        s.validate().unwrap();
        let p = s.program.as_ref().unwrap().planned.unwrap();
        assert_eq!(p.input_span_um(), 350.0);
        let back: Session = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn bad_planned_numbers_name_the_field() {
        let bad = |planned: &str| {
            session(&format!(r#"{{ "name": "p", "planned": {planned} }}"#))
                .validate()
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            bad(r#"{ "commands": 3, "input_from_um": 10, "input_to_um": 5, "duration_s": 1 }"#),
            "program.planned.input_to_um is 5, below 10"
        );
        assert_eq!(
            bad(r#"{ "commands": 3, "input_from_um": 0, "input_to_um": 5, "duration_s": 0 }"#),
            "program.planned.duration_s must be a positive finite number, got 0"
        );
    }
}
