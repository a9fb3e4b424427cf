//! What a client asks of the session manager: the request bodies of
//! `POST /api/v1/sessions` ([`CreateSession`], its [`SourceSpec`] by kind) and of a session's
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

fn default_true() -> bool {
    true
}

/// `source` of a session request, by its `kind`: the simulated NI USB-4432 (`sim`) or
/// an external producer (`stream`), each with only its own fields. A new source is a
/// new variant here, a [`crate::source::live::LiveSource`] under `source/` and a
/// branch of `SourceSpec`'s `oneOf` in `deploy/openapi.json`.
///
/// Its `Deserialize` is written by hand: serde's derive of an internally tagged enum
/// reports a field of the wrong type or one the variant does not have at `source`,
/// not at `source.seed`. See [`SourceSpec::FIELDS`].
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum SourceSpec {
    /// The twin.
    Sim(SimSource),
    /// Frames an external acquisition process streams in: the producer's `/session`
    /// header sets everything the twin's fields would.
    Stream(StreamSource),
}

/// `source` of kind `stream`: what the producer's header cannot say.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StreamSource {
    /// Run even though an instrument the producer's header names is past its
    /// calibration due date in the asset register (every output then says so).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub allow_overdue: bool,
}

/// `source` of kind `sim`: the simulated NI USB-4432.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSource {
    /// Twin preset.
    pub preset: String,
    /// Seed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Pace: 1 is real time.
    pub speed: f64,
    /// Nominal sample rate, Hz.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample_rate_hz: Option<f64>,
    /// Program sessions: input targets, µm (instead of the preset's sweep).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub targets_um: Option<Vec<f64>>,
    /// The axis (default: the preset's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axis: Option<Axis>,
    /// The operator's hold between the end of a move and the next command, s (default:
    /// the preset's 0.9 s); longer holds make longer sessions.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold_s: Option<f64>,
    /// The stage under test, by the id the asset register knows it by (written to
    /// `session.stage.id`; default the twin's `FPS-01`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// The sensors mounted, by role, by serial (written to
    /// `session.channels[].sensor_serial`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instruments: Option<std::collections::BTreeMap<crate::model::Role, String>>,
    /// Run even though an instrument is past its calibration due date (every output of
    /// the run then says so); without it such a session is refused.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub allow_overdue: bool,
}

impl Default for SimSource {
    fn default() -> SimSource {
        SimSource {
            preset: "paper-x".into(),
            seed: None,
            speed: 1.0,
            sample_rate_hz: None,
            targets_um: None,
            axis: None,
            hold_s: None,
            stage: None,
            instruments: None,
            allow_overdue: false,
        }
    }
}

impl SourceSpec {
    /// The fields of each kind, `kind` first (`deploy/openapi.json`'s branches of
    /// `SourceSpec` have exactly these properties).
    pub const FIELDS: [(&'static str, &'static [&'static str]); 2] = [
        (
            "sim",
            &[
                "kind",
                "preset",
                "seed",
                "speed",
                "sample_rate_hz",
                "targets_um",
                "axis",
                "hold_s",
                "stage",
                "instruments",
                "allow_overdue",
            ],
        ),
        ("stream", &["kind", "allow_overdue"]),
    ];

    /// The source as the session's view shows it and the store keeps it: what was
    /// asked for, a sim source with its defaults filled in (`preset`, `speed`), a
    /// stream source its kind alone.
    pub fn shown(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }
}

/// The two kinds, as [`SourceSpec`]'s parser tells them apart before it has a variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SourceKind {
    Sim,
    Stream,
}

impl SourceKind {
    fn fields(self) -> &'static [&'static str] {
        let i = match self {
            SourceKind::Sim => 0,
            SourceKind::Stream => 1,
        };
        SourceSpec::FIELDS[i].1
    }
}

/// `kind`'s value: a string, and one of the two.
struct KindSeed;

impl<'de> serde::de::DeserializeSeed<'de> for KindSeed {
    type Value = SourceKind;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<SourceKind, D::Error> {
        let kind = String::deserialize(d)?;
        match kind.as_str() {
            "sim" => Ok(SourceKind::Sim),
            "stream" => Ok(SourceKind::Stream),
            _ => Err(serde::de::Error::custom(format!(
                "{kind:?} is not available: this daemon has the simulated NI USB-4432 (\"sim\") and external producers (\"stream\")"
            ))),
        }
    }
}

/// One pass over the object, in whatever order its keys come: every value is read as
/// its key arrives (a wrong type is an error at `source.seed`, through
/// `serde_path_to_error`), and what depends on the kind (a key the kind does not have)
/// is decided at the end, as serde's own `unknown field` error, which the API places
/// at `source.<key>` (`daemon::api`'s `field_of`).
struct SourceVisitor;

impl<'de> serde::de::Visitor<'de> for SourceVisitor {
    type Value = SourceSpec;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a source object with its `kind`")
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<SourceSpec, A::Error> {
        use serde::de::{Error, IgnoredAny};
        let mut kind = None;
        let mut sim = SimSource::default();
        let mut seen: Vec<&'static str> = Vec::new();
        // The first key that is no field of any kind.
        let mut unknown: Option<String> = None;
        while let Some(key) = map.next_key::<String>()? {
            let Some(field) = SourceSpec::FIELDS[0].1.iter().find(|f| **f == key) else {
                unknown.get_or_insert(key);
                map.next_value::<IgnoredAny>()?;
                continue;
            };
            if seen.contains(field) {
                return Err(A::Error::duplicate_field(field));
            }
            seen.push(field);
            match (*field, kind) {
                ("kind", _) => kind = Some(map.next_value_seed(KindSeed)?),
                ("allow_overdue", _) => sim.allow_overdue = map.next_value()?,
                // A stream has none of the twin's other fields: its type does not
                // matter.
                (_, Some(SourceKind::Stream)) => {
                    map.next_value::<IgnoredAny>()?;
                }
                ("preset", _) => sim.preset = map.next_value()?,
                ("seed", _) => sim.seed = map.next_value()?,
                ("speed", _) => sim.speed = map.next_value()?,
                ("sample_rate_hz", _) => sim.sample_rate_hz = map.next_value()?,
                ("targets_um", _) => sim.targets_um = map.next_value()?,
                ("axis", _) => sim.axis = map.next_value()?,
                ("hold_s", _) => sim.hold_s = map.next_value()?,
                ("stage", _) => sim.stage = map.next_value()?,
                ("instruments", _) => sim.instruments = map.next_value()?,
                (other, _) => unreachable!("SourceSpec::FIELDS has {other} without its parser"),
            }
        }
        let kind = match (kind, &unknown) {
            (Some(k), _) => k,
            // An unknown key without a kind: named with every field there is (the
            // twin's list has them all).
            (None, Some(_)) => SourceKind::Sim,
            (None, None) => return Err(A::Error::missing_field("kind")),
        };
        if let Some(key) = unknown {
            return Err(A::Error::unknown_field(&key, kind.fields()));
        }
        match kind {
            SourceKind::Sim => Ok(SourceSpec::Sim(sim)),
            SourceKind::Stream => match seen.iter().find(|f| !SourceKind::Stream.fields().contains(f)) {
                Some(field) => Err(A::Error::custom(format!(
                    "unknown field `{field}`, which does not apply to a stream source: the producer's /session header and its pace set it; send {{\"kind\": \"stream\"}} (and allow_overdue) only"
                ))),
                None => Ok(SourceSpec::Stream(StreamSource {
                    allow_overdue: sim.allow_overdue,
                })),
            },
        }
    }
}

impl<'de> Deserialize<'de> for SourceSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<SourceSpec, D::Error> {
        d.deserialize_map(SourceVisitor)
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
                .map_err(|e| SessionError::invalid_field(field, e.to_string()))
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
    /// 503: the results store cannot take the session's row now (another process
    /// holds its lock); the same request may succeed later.
    #[error("{0}")]
    Unavailable(String),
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
pub(super) fn check_source(src: &SimSource, preset: &SimConfig) -> Result<(), SessionError> {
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

    /// Where `serde_path_to_error` places a refused body, and serde's message (the API
    /// names the field from both: `daemon::api`'s `field_of`). Read from the text, so
    /// the keys come in the order written (the API reads a `Value`, in key order); the
    /// text's position, which a `Value` has not, is left out.
    fn refused(body: &str) -> (String, String) {
        let mut de = serde_json::Deserializer::from_str(body);
        let e = serde_path_to_error::deserialize::<_, CreateSession>(&mut de).unwrap_err();
        let msg = e.inner().to_string();
        let msg = msg
            .rsplit_once(" at line ")
            .map_or(msg.as_str(), |(m, _)| m);
        (e.path().to_string(), msg.to_string())
    }

    #[test]
    fn a_source_is_its_kind_and_its_own_fields() {
        let sim = |v: serde_json::Value| match serde_json::from_value::<CreateSession>(v) {
            Ok(CreateSession {
                source: SourceSpec::Sim(s),
                ..
            }) => s,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            sim(serde_json::json!({"source": {"kind": "sim"}})),
            SimSource::default()
        );
        let s = sim(
            serde_json::json!({"source": {"hold_s": 2, "kind": "sim", "seed": null, "axis": "y", "speed": 5}}),
        );
        assert_eq!(
            (s.hold_s, s.seed, s.axis, s.speed),
            (Some(2.0), None, Some(Axis::Y), 5.0)
        );
        let r: CreateSession =
            serde_json::from_value(serde_json::json!({"source": {"kind": "stream"}})).unwrap();
        assert_eq!(r.source, SourceSpec::Stream(StreamSource::default()));
        // As the view shows it and the store keeps it.
        assert_eq!(r.source.shown().to_string(), r#"{"kind":"stream"}"#);
        assert_eq!(
            SourceSpec::Sim(s).shown().to_string(),
            r#"{"axis":"y","hold_s":2.0,"kind":"sim","preset":"paper-x","speed":5.0}"#
        );
    }

    #[test]
    fn an_unknown_kind_is_refused_at_kind() {
        let (path, msg) = refused(r#"{"source": {"kind": "daq", "seed": 1}}"#);
        assert_eq!(path, "source.kind");
        assert_eq!(
            msg,
            r#""daq" is not available: this daemon has the simulated NI USB-4432 ("sim") and external producers ("stream")"#
        );
        let (path, msg) = refused(r#"{"source": {"kind": 1}}"#);
        assert_eq!(path, "source.kind");
        assert!(msg.starts_with("invalid type: integer `1`"), "{msg}");
    }

    #[test]
    fn a_missing_kind_is_refused_at_its_parent_naming_it() {
        for body in [r#"{"source": {}}"#, r#"{"source": {"seed": 1}}"#] {
            assert_eq!(
                refused(body),
                ("source".to_string(), "missing field `kind`".to_string()),
                "{body}"
            );
        }
    }

    #[test]
    fn a_stream_with_a_twins_field_is_refused_naming_it_in_any_order() {
        let want = |f: &str| {
            format!("unknown field `{f}`, which does not apply to a stream source: the producer's /session header and its pace set it; send {{\"kind\": \"stream\"}} (and allow_overdue) only")
        };
        for (body, field) in [
            (r#"{"source": {"kind": "stream", "seed": 1}}"#, "seed"),
            (r#"{"source": {"seed": 1, "kind": "stream"}}"#, "seed"),
            // Of no type it could have: the kind decides first.
            (r#"{"source": {"kind": "stream", "seed": "x"}}"#, "seed"),
            (
                r#"{"source": {"kind": "stream", "preset": "paper-x"}}"#,
                "preset",
            ),
            (r#"{"source": {"kind": "stream", "speed": 1.0}}"#, "speed"),
            (
                r#"{"source": {"axis": "x", "kind": "stream", "hold_s": 1}}"#,
                "axis",
            ),
            (
                r#"{"source": {"allow_overdue": true, "kind": "stream", "seed": 1}}"#,
                "seed",
            ),
        ] {
            assert_eq!(refused(body), ("source".to_string(), want(field)), "{body}");
        }
        // Its own field, in either order, and of its type only.
        for body in [
            r#"{"source": {"kind": "stream", "allow_overdue": true}}"#,
            r#"{"source": {"allow_overdue": true, "kind": "stream"}}"#,
        ] {
            let r: CreateSession = serde_json::from_str(body).unwrap();
            assert_eq!(
                r.source,
                SourceSpec::Stream(StreamSource {
                    allow_overdue: true
                }),
                "{body}"
            );
        }
        let (at, _) = refused(r#"{"source": {"kind": "stream", "allow_overdue": "yes"}}"#);
        assert_eq!(at, "source.allow_overdue");
    }

    #[test]
    fn an_unknown_field_is_refused_with_the_fields_of_its_kind() {
        let sim = "expected one of `kind`, `preset`, `seed`, `speed`, `sample_rate_hz`, `targets_um`, `axis`, `hold_s`, `stage`, `instruments`, `allow_overdue`";
        for (body, want) in [
            (
                r#"{"source": {"kind": "sim", "colour": "red"}}"#,
                format!("unknown field `colour`, {sim}"),
            ),
            (
                r#"{"source": {"colour": "red", "kind": "sim"}}"#,
                format!("unknown field `colour`, {sim}"),
            ),
            (
                r#"{"source": {"colour": "red"}}"#,
                format!("unknown field `colour`, {sim}"),
            ),
            (
                r#"{"source": {"colour": "red", "kind": "stream"}}"#,
                "unknown field `colour`, expected `kind` or `allow_overdue`".to_string(),
            ),
            (
                r#"{"source": {"kind": "sim", "seed": 1, "seed": 2}}"#,
                "duplicate field `seed`".to_string(),
            ),
        ] {
            assert_eq!(refused(body), ("source".to_string(), want), "{body}");
        }
    }

    #[test]
    fn a_wrong_type_is_refused_at_its_field() {
        for (body, field, want) in [
            (
                r#"{"source": {"kind": "sim", "seed": "x"}}"#,
                "source.seed",
                r#"invalid type: string "x", expected u64"#,
            ),
            (
                r#"{"source": {"seed": -3, "kind": "sim"}}"#,
                "source.seed",
                "invalid value: integer `-3`, expected u64",
            ),
            (
                r#"{"source": {"kind": "sim", "targets_um": [1, "x"]}}"#,
                "source.targets_um[1]",
                r#"invalid type: string "x", expected f64"#,
            ),
        ] {
            let (path, msg) = refused(body);
            assert_eq!(path, field, "{body}");
            assert!(msg.starts_with(want), "{body}: {msg}");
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
