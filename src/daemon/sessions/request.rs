//! What a client asks of the session manager: the request bodies of
//! `POST /api/v1/sessions` ([`CreateSession`], its [`SourceSpec`]) and of a session's
//! commands ([`PostCommand`]), the ranges they are checked against before anything is
//! planned (`check_source`, [`SAMPLE_RATE_HZ`]) and the errors the manager answers
//! with ([`SessionError`], each with its HTTP status).

use crate::model::{Axis, Direction};
use crate::pipeline::live;
use crate::source::sim::bounds::{self, Bounds};
use crate::source::sim::SimConfig;
use serde::{Deserialize, Serialize};

/// The kind of a live session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// The twin's operator follows a preset or a target list.
    #[default]
    Program,
    /// Nothing moves until a command is posted.
    Interactive,
}

impl Kind {
    pub(super) fn as_str(self) -> &'static str {
        match self {
            Kind::Program => "program",
            Kind::Interactive => "interactive",
        }
    }
}

fn default_preset() -> String {
    "paper-x".into()
}
fn default_speed() -> f64 {
    1.0
}
fn default_true() -> bool {
    true
}

/// `source` of a session request: the simulated NI USB-4432 (a real DAQ driver would
/// be another `kind`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceSpec {
    /// Must be `sim`.
    pub kind: String,
    /// Twin preset.
    #[serde(default = "default_preset")]
    pub preset: String,
    /// Seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Pace: 1 is real time.
    #[serde(default = "default_speed")]
    pub speed: f64,
    /// Nominal sample rate, Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_rate_hz: Option<f64>,
    /// Program sessions: input targets, µm (instead of the preset's sweep).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub targets_um: Option<Vec<f64>>,
    /// The axis (default: the preset's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<Axis>,
    /// The operator's hold between the end of a move and the next command, s (default:
    /// the preset's 0.9 s); longer holds make longer sessions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_s: Option<f64>,
}

impl SourceSpec {
    /// A stream source (`kind = "stream"`): an external producer sends the frames.
    pub fn is_stream(&self) -> bool {
        self.kind == "stream"
    }

    /// The source as the session's view shows it and the store keeps it: what was
    /// asked for. A stream source is its kind alone (the producer's `/session` header
    /// sets the rest), so the defaults it never used (`preset`, `speed`) are not shown
    /// as if they were its stage and pace.
    pub fn shown(&self) -> serde_json::Value {
        if self.is_stream() {
            serde_json::json!({ "kind": "stream" })
        } else {
            serde_json::to_value(self).unwrap_or_default()
        }
    }
}

/// `POST /api/v1/sessions` body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// `program` (default) or `interactive`.
    #[serde(default)]
    pub kind: Kind,
    /// The source.
    pub source: SourceSpec,
    /// Record to the recordings directory (default true).
    #[serde(default = "default_true")]
    pub record: bool,
    /// Who runs the session (at most [`crate::model::OPERATOR_MAX`] characters, no
    /// control characters).
    #[serde(default)]
    pub operator: Option<String>,
    /// Free text about the session (at most [`crate::model::NOTES_MAX`] characters;
    /// line breaks and tabs allowed, no other control characters).
    #[serde(default)]
    pub notes: Option<String>,
}

impl CreateSession {
    /// Checks `operator` and `notes` (422 naming the field) and returns them as the
    /// header keeps them ([`crate::model::check_free_text`]).
    pub(super) fn people(&self) -> Result<(Option<String>, Option<String>), SessionError> {
        use crate::model::{check_free_text, NOTES_MAX, OPERATOR_MAX};
        let check = |field: &str, v: &Option<String>, max, newlines| {
            v.as_deref()
                .map_or(Ok(None), |v| check_free_text(field, v, max, newlines))
                .map_err(|e| SessionError::invalid_field(field, e))
        };
        Ok((
            check("operator", &self.operator, OPERATOR_MAX, false)?,
            check("notes", &self.notes, NOTES_MAX, true)?,
        ))
    }
}

/// `POST /api/v1/sessions/{id}/commands` body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostCommand {
    /// Axis of the screw.
    pub axis: Axis,
    /// Absolute target angle, degrees.
    pub target_deg: f64,
    /// Approach direction (default up).
    #[serde(default = "default_up")]
    pub direction: Direction,
}

fn default_up() -> Direction {
    Direction::Up
}

/// An error the API turns into a status.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// 404.
    #[error("{0}")]
    NotFound(String),
    /// 409.
    #[error("{0}")]
    Conflict(String),
    /// 422; `field` names the request field at fault (`source.speed`), when one is.
    #[error("{message}")]
    Invalid {
        /// The field, as a dotted path in the request body.
        field: Option<String>,
        /// What is wrong, for people.
        message: String,
    },
    /// 500.
    #[error("{0}")]
    Internal(String),
}

impl SessionError {
    /// A 422 about no one field.
    pub fn invalid(message: impl Into<String>) -> Self {
        SessionError::Invalid {
            field: None,
            message: message.into(),
        }
    }

    /// A 422 about the request field `field` (a dotted path: `source.speed`).
    pub fn invalid_field(field: impl Into<String>, message: impl Into<String>) -> Self {
        SessionError::Invalid {
            field: Some(field.into()),
            message: message.into(),
        }
    }
}

/// The ranges of a session request's numeric fields (`deploy/openapi.json` documents
/// the same), checked before anything is planned: 422 naming the field, the value and
/// the range. The physical bounds come from [`bounds`], the one place that has them.
pub(super) fn check_source(src: &SourceSpec, preset: &SimConfig) -> Result<(), SessionError> {
    let range = |field: &str, v: f64, (lo, hi): (f64, f64), unit: &str| {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(SessionError::invalid_field(
                field,
                format!(
                    "{field} = {}: must be from {lo} to {hi}{unit}",
                    crate::model::Shown(v)
                ),
            ))
        }
    };
    range("source.speed", src.speed, live::SPEED, " (times real time)")?;
    if let Some(r) = src.sample_rate_hz {
        range(
            "source.sample_rate_hz",
            r,
            SAMPLE_RATE_HZ,
            &format!(" Hz ({})", bounds::SAMPLE_RATE_WHY),
        )?;
    }
    if let Some(h) = src.hold_s {
        range("source.hold_s", h, bounds::HOLD_S, " s")?;
    }
    if let Some(t) = &src.targets_um {
        if t.is_empty() {
            return Err(SessionError::invalid_field(
                "source.targets_um",
                "source.targets_um is empty: give 1 to 1000 input targets, µm",
            ));
        }
        let axis = src.axis.unwrap_or(preset.program.axis);
        let bounds = Bounds::for_axis(preset, axis);
        // The field is the element out of range when one is (`source.targets_um[2]`),
        // as a shape error names it; the list as a whole when it is too long.
        let field = match t.iter().position(|v| !bounds.contains_um(*v)) {
            Some(i) => format!("source.targets_um[{i}]"),
            None => "source.targets_um".to_string(),
        };
        bounds
            .check_targets("source.targets_um", t)
            .map_err(|e| SessionError::invalid_field(field, e.to_string()))?;
    }
    Ok(())
}

/// `source.sample_rate_hz`, Hz: the twin's one range ([`bounds::SAMPLE_RATE_HZ`]).
pub const SAMPLE_RATE_HZ: (f64, f64) = bounds::SAMPLE_RATE_HZ;

#[cfg(test)]
mod tests {
    use super::*;

    fn people(extra: serde_json::Value) -> Result<(Option<String>, Option<String>), SessionError> {
        let mut body = serde_json::json!({"source": {"kind": "sim"}});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        serde_json::from_value::<CreateSession>(body)
            .unwrap()
            .people()
    }

    #[test]
    fn operator_and_notes_are_checked_field_by_field() {
        use serde_json::json;
        let long = |n: usize| "é".repeat(n);
        // (body, Ok((operator, notes)) or Err(field))
        type Want = Result<(Option<&'static str>, Option<&'static str>), &'static str>;
        let rows: Vec<(serde_json::Value, Want)> = vec![
            (json!({}), Ok((None, None))),
            (
                json!({"operator": "A. Meier"}),
                Ok((Some("A. Meier"), None)),
            ),
            (
                json!({"operator": "  A. Meier \n"}),
                Ok((Some("A. Meier"), None)),
            ),
            (json!({"operator": "   "}), Ok((None, None))),
            (json!({"operator": long(100)}), Ok((Some(""), None))),
            (json!({"operator": long(101)}), Err("operator")),
            (json!({"operator": "A.\nMeier"}), Err("operator")),
            (json!({"operator": "A.\tMeier"}), Err("operator")),
            (json!({"operator": "A.\u{1b}[2J"}), Err("operator")),
            (
                json!({"notes": "line 1\r\nline 2\rline 3\tend"}),
                Ok((None, Some("line 1\nline 2\nline 3\tend"))),
            ),
            (json!({"notes": long(2000)}), Ok((None, Some("")))),
            (json!({"notes": long(2001)}), Err("notes")),
            (json!({"notes": "bell\u{7}"}), Err("notes")),
            (json!({"notes": "nul\u{0}"}), Err("notes")),
            (json!({"notes": "c1\u{9b}"}), Err("notes")),
            (json!({"operator": "ok", "notes": "x\u{1b}"}), Err("notes")),
            // Invisible format characters: a right-to-left override, a line separator.
            (
                json!({"operator": "\u{202e}evil\u{202c} op"}),
                Err("operator"),
            ),
            (json!({"notes": "fine \u{202e}reversed"}), Err("notes")),
            (json!({"operator": "a\u{2028}b"}), Err("operator")),
            (json!({"notes": "zero\u{200b}width"}), Err("notes")),
            (json!({"notes": "\u{feff}bom"}), Err("notes")),
        ];
        for (body, want) in rows {
            let got = people(body.clone());
            match (want, got) {
                (Ok((op, no)), Ok((gop, gno))) => {
                    // "" stands for "the long value, kept whole".
                    let keep = |w: Option<&str>, key: &str| {
                        w.map(|w| {
                            if w.is_empty() {
                                body[key].as_str().unwrap().to_string()
                            } else {
                                w.to_string()
                            }
                        })
                    };
                    assert_eq!(gop, keep(op, "operator"), "{body}");
                    assert_eq!(gno, keep(no, "notes"), "{body}");
                }
                (
                    Err(field),
                    Err(SessionError::Invalid {
                        field: Some(f),
                        message,
                    }),
                ) => {
                    assert_eq!(f, field, "{body}: {message}");
                    assert!(message.starts_with(field), "{message}");
                }
                (want, got) => panic!("{body}: want {want:?}, got {got:?}"),
            }
        }
    }

    #[test]
    fn an_unknown_field_beside_them_is_still_refused() {
        let r = serde_json::from_value::<CreateSession>(
            serde_json::json!({"source": {"kind": "sim"}, "operator": "a", "operater": "b"}),
        );
        assert!(r.is_err());
    }
}
