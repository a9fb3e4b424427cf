//! Plain data shared by every layer: axes, roles, the session header, screw commands,
//! sample blocks and the decoded [`Frame`]s that sources yield.
//!
//! This module owns the *shape* of the recording format's messages (section 2 of
//! `schemas/README.md`). It does no I/O. Validation of a session header happens once,
//! in [`Session::validate`], so later layers can rely on its invariants. The file is a
//! little over 600 lines: the session header and its validation are one contract
//! with section 2.1 and read best together.

use serde::{Deserialize, Serialize};
use std::fmt;

pub use crate::proto::SampleBlock;
pub use program::{PlannedProgram, ProgramInfo};

mod event;
mod program;
mod shown;
mod state;
pub use event::EventCode;
pub use shown::Shown;
pub use state::SessionState;

/// The format string of a recording's `/session` message.
pub const SESSION_FORMAT: &str = "stagecal/1";

/// A stage axis driven by one adjustment screw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// The x axis (screw 1).
    X,
    /// The y axis (screw 2).
    Y,
}

impl Axis {
    /// The sensor role that measures this axis's output.
    pub fn role(self) -> Role {
        match self {
            Axis::X => Role::X,
            Axis::Y => Role::Y,
        }
    }
    /// Lower-case name, as in the JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

impl std::str::FromStr for Axis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "x" => Ok(Axis::X),
            "y" => Ok(Axis::Y),
            other => Err(format!("unknown axis {other:?} (expected \"x\" or \"y\")")),
        }
    }
}

/// What a sensor channel measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The screw-side sensor: the input displacement.
    Input,
    /// Platform x.
    X,
    /// Platform y.
    Y,
    /// Platform z (out of plane).
    Z,
    /// Anything else (recorded, not analyzed).
    Aux,
}

impl Role {
    /// The roles that are analyzed, in report order.
    pub const MEASURED: [Role; 4] = [Role::Input, Role::X, Role::Y, Role::Z];
    /// The platform roles, in report order.
    pub const PLATFORM: [Role; 3] = [Role::X, Role::Y, Role::Z];

    /// Lower-case name, as in the JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Input => "input",
            Role::X => "x",
            Role::Y => "y",
            Role::Z => "z",
            Role::Aux => "aux",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

/// Approach direction of a screw command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Approached from below (increasing angle).
    Up,
    /// Approached from above (decreasing angle).
    Down,
}

impl Direction {
    /// Lower-case name, as in the JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Down => "down",
        }
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

/// `session.stage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageInfo {
    /// Identifier of the physical stage.
    pub id: String,
}

/// `session.screw`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScrewInfo {
    /// Screw pitch: input travel per revolution, µm.
    pub pitch_um: f64,
}

/// `session.daq`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaqInfo {
    /// Device model, e.g. "NI USB-4432".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Device serial number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serial: Option<String>,
    /// True when the device is the simulated twin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulated: Option<bool>,
    /// Nominal sample rate per channel, Hz.
    pub sample_rate_hz: f64,
    /// Volts per raw ADC code.
    pub volts_per_count: f64,
}

/// One entry of `session.channels`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelInfo {
    /// Analog input index (`/daq/aiN`).
    pub channel: u32,
    /// What the sensor measures.
    pub role: Role,
    /// Sensor model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<String>,
    /// The sensor's serial number, by which the lab's asset register knows its
    /// calibration certificate (format v1, optional: absent in older recordings).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_serial: Option<String>,
    /// Sensor sensitivity, µm per volt.
    pub um_per_volt: f64,
    /// Reading at 0 V, µm.
    pub offset_um: f64,
    /// Measuring range, µm, centred on `offset_um`.
    pub range_um: f64,
}

impl ChannelInfo {
    /// Lowest reading inside the range, µm.
    pub fn min_um(&self) -> f64 {
        self.offset_um - self.range_um / 2.0
    }
    /// Highest reading inside the range, µm.
    pub fn max_um(&self) -> f64 {
        self.offset_um + self.range_um / 2.0
    }
}

/// The `/session` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// Always [`SESSION_FORMAT`].
    pub format: String,
    /// Unique id of the session.
    pub session_id: String,
    /// Host time of the acquisition start (sample 0), ns since the Unix epoch.
    pub started_ns: u64,
    /// The stage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage: Option<StageInfo>,
    /// The axis whose screw this run actuates.
    pub axis: Axis,
    /// The target program.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub program: Option<ProgramInfo>,
    /// The adjustment screw.
    pub screw: ScrewInfo,
    /// The acquisition device.
    pub daq: DaqInfo,
    /// The sensor channels.
    pub channels: Vec<ChannelInfo>,
    /// Who ran the session (free text; absent in files that do not say).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operator: Option<String>,
    /// Notes about the session (free text, may hold line breaks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

/// `session.operator` as a session request or a flag may give it, characters: a name,
/// or a name and a role.
pub const OPERATOR_MAX: usize = 100;
/// `session.notes` as a session request or a flag may give it, characters: a
/// paragraph or two about the set-up.
pub const NOTES_MAX: usize = 2000;

/// Why free text cannot go into the header's `operator` or `notes`
/// ([`check_free_text`]); the message names the field as the caller does.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FreeTextError {
    /// More characters than the field takes.
    #[error("{field} has {chars} characters: at most {max}")]
    TooLong {
        /// The field (or flag).
        field: String,
        /// Its characters once trimmed.
        chars: usize,
        /// The most it takes.
        max: usize,
    },
    /// A control character (other than the line breaks and tabs a field may allow).
    #[error(
        "{field} contains the control character {}: none is allowed{}",
        .c.escape_unicode(),
        but_breaks(*.newlines)
    )]
    Control {
        /// The field (or flag).
        field: String,
        /// The first such character.
        c: char,
        /// Whether the field allows line breaks and tabs.
        newlines: bool,
    },
    /// An invisible format character (a bidirectional override, a zero-width space).
    #[error("{field} contains the invisible format character {}: none is allowed", .c.escape_unicode())]
    Invisible {
        /// The field (or flag).
        field: String,
        /// The first such character.
        c: char,
    },
}

/// The exception of a field that allows line breaks and tabs, for its message.
fn but_breaks(newlines: bool) -> &'static str {
    if newlines {
        " but line breaks and tabs"
    } else {
        ""
    }
}

/// Checks free text for the header's `operator` or `notes` (`field` names it in the
/// message): at most `max` characters once trimmed, no control characters but, with
/// `newlines`, line breaks and tabs. Returns it trimmed, line breaks as `\n`, and a
/// blank one as `None` (an empty form field is no operator, not one called "").
/// Readers do not apply it: a header is another writer's, and they print it safely.
pub fn check_free_text(
    field: &str,
    value: &str,
    max: usize,
    newlines: bool,
) -> Result<Option<String>, FreeTextError> {
    let v = value.trim();
    let n = v.chars().count();
    if n > max {
        return Err(FreeTextError::TooLong {
            field: field.to_string(),
            chars: n,
            max,
        });
    }
    let allowed = |c: char| newlines && matches!(c, '\n' | '\r' | '\t');
    if let Some(c) = v.chars().find(|&c| c.is_control() && !allowed(c)) {
        return Err(FreeTextError::Control {
            field: field.to_string(),
            c,
            newlines,
        });
    }
    // Invisible format characters reorder or hide what a reader of the report sees (a
    // right-to-left override turns the rest of the line around); line and paragraph
    // separators break a line where none is allowed.
    let format_char = |c: char| {
        matches!(c, '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2060}'..='\u{2064}'
            | '\u{2066}'..='\u{2069}' | '\u{feff}' | '\u{2028}' | '\u{2029}' | '\u{061c}' | '\u{00ad}')
    };
    if let Some(c) = v.chars().find(|&c| format_char(c)) {
        return Err(FreeTextError::Invisible {
            field: field.to_string(),
            c,
        });
    }
    Ok((!v.is_empty()).then(|| v.replace("\r\n", "\n").replace('\r', "\n")))
}

/// Why a session header cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    /// `format` is not `stagecal/1`.
    #[error("format is {0:?}, expected \"stagecal/1\"")]
    Format(String),
    /// A number that must be positive and finite is not.
    #[error("{field} must be a positive finite number, got {}", crate::model::Shown(*.value))]
    NotPositive {
        /// The JSON path of the field.
        field: String,
        /// Its value.
        value: f64,
    },
    /// A number that must be finite is not.
    #[error("{field} must be finite, got {}", crate::model::Shown(*.value))]
    NotFinite {
        /// The JSON path of the field.
        field: String,
        /// Its value.
        value: f64,
    },
    /// Two channels share an index.
    #[error("channel {0} is listed twice")]
    DuplicateChannel(u32),
    /// A role other than aux appears twice.
    #[error("role {0} is listed twice")]
    DuplicateRole(Role),
    /// No channels at all.
    #[error("channels is empty")]
    NoChannels,
    /// A number is below the one it must not be below.
    #[error("{field} is {}, below {}", crate::model::Shown(*.value), crate::model::Shown(*.bound))]
    Order {
        /// The JSON path of the field.
        field: String,
        /// Its value.
        value: f64,
        /// The lower bound (another field's value).
        bound: f64,
    },
}

impl Session {
    /// Checks the invariants every later layer relies on.
    pub fn validate(&self) -> Result<(), SessionError> {
        if self.format != SESSION_FORMAT {
            return Err(SessionError::Format(self.format.clone()));
        }
        positive("screw.pitch_um", self.screw.pitch_um)?;
        positive("daq.sample_rate_hz", self.daq.sample_rate_hz)?;
        positive("daq.volts_per_count", self.daq.volts_per_count)?;
        if self.channels.is_empty() {
            return Err(SessionError::NoChannels);
        }
        for (i, c) in self.channels.iter().enumerate() {
            if self.channels[..i].iter().any(|o| o.channel == c.channel) {
                return Err(SessionError::DuplicateChannel(c.channel));
            }
            if c.role != Role::Aux && self.channels[..i].iter().any(|o| o.role == c.role) {
                return Err(SessionError::DuplicateRole(c.role));
            }
            let p = |f: &str| format!("channels[{i}].{f}");
            if !c.um_per_volt.is_finite() || c.um_per_volt == 0.0 {
                return Err(SessionError::NotFinite {
                    field: p("um_per_volt"),
                    value: c.um_per_volt,
                });
            }
            if !c.offset_um.is_finite() {
                return Err(SessionError::NotFinite {
                    field: p("offset_um"),
                    value: c.offset_um,
                });
            }
            positive(&p("range_um"), c.range_um)?;
        }
        if let Some(planned) = self.program.as_ref().and_then(|p| p.planned.as_ref()) {
            planned.validate()?;
        }
        Ok(())
    }

    /// The channel that carries `role`, if any.
    pub fn channel_for(&self, role: Role) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.role == role)
    }

    /// The channel with analog input index `channel`, if any.
    pub fn channel(&self, channel: u32) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.channel == channel)
    }

    /// Scales a raw count of `channel` into µm (section 2.1).
    #[inline]
    pub fn scale(&self, channel: &ChannelInfo, count: i32) -> f64 {
        count as f64 * self.daq.volts_per_count * channel.um_per_volt + channel.offset_um
    }

    /// Nominal device time of sample `k`, ns (the `publish_time` rule of section 2.2).
    pub fn nominal_time_ns(&self, k: u64) -> u64 {
        self.started_ns + (k as f64 * 1e9 / self.daq.sample_rate_hz).round() as u64
    }
}

fn positive(field: &str, value: f64) -> Result<(), SessionError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SessionError::NotPositive {
            field: field.to_string(),
            value,
        })
    }
}

/// The number people read for the command of wire id `command_id` (see
/// [`ScrewCommand::number`]).
pub fn command_number(command_id: u64) -> u64 {
    command_id.saturating_add(1)
}

/// The `/screw/command` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScrewCommand {
    /// Increases by one per command, from 0.
    pub command_id: u64,
    /// The axis whose screw turns.
    pub axis: Axis,
    /// Absolute target angle, degrees from the screw's zero at session start.
    pub target_deg: f64,
    /// Approach direction.
    pub direction: Direction,
    /// Pass over the same targets (0 for a single sweep).
    #[serde(default)]
    pub cycle: u32,
}

impl ScrewCommand {
    /// The command's number as people read it (messages, the console, the CLI): the
    /// first command is 1, as the console's steps and the points table count. The
    /// wire's `command_id` counts from 0 and is kept as it is in every file and API.
    pub fn number(&self) -> u64 {
        command_number(self.command_id)
    }

    /// The commanded input displacement, µm (`target_deg / 360 * pitch_um`).
    pub fn commanded_input_um(&self, pitch_um: f64) -> f64 {
        self.target_deg / 360.0 * pitch_um
    }

    /// The screw angle, degrees, that commands an input of `input_um`:
    /// `input_um · 360 / pitch_um`, multiplied first so that round inputs give round
    /// angles (440 µm at 200 µm a turn is 792° exactly; `440 / 200 · 360` is
    /// 792.0000000000001, past the API's documented bound).
    pub fn deg_for_input_um(input_um: f64, pitch_um: f64) -> f64 {
        input_um * 360.0 / pitch_um
    }
}

/// Severity of an [`Event`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// Informational.
    Info,
    /// Something the report should mention.
    Warn,
    /// Data was lost.
    Error,
}

/// The `/events` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Severity.
    pub level: Level,
    /// Machine-readable code: stagecal writes an [`EventCode`]'s; another producer
    /// may write others, so the wire keeps the string.
    pub code: String,
    /// Human-readable sentence.
    pub message: String,
    /// The channel concerned, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<u32>,
}

/// The `/stage/preview` message: means over 10 ms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Preview {
    /// Input displacement, µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_um: Option<f64>,
    /// Platform x, µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_um: Option<f64>,
    /// Platform y, µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_um: Option<f64>,
    /// Platform z, µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_um: Option<f64>,
}

/// One decoded message of a recording, in log-time order.
// The header variant is the large one (a `Session` by value): one a recording, and
// the channels that carry frames hold at most 64 of them, so a box would save about
// 10 KiB and cost every reader of the header a deref.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// The `/session` header.
    Session {
        /// Host time, ns.
        log_time: u64,
        /// The header.
        session: Session,
    },
    /// One `/daq/aiN` block.
    Block {
        /// Host arrival time, ns.
        log_time: u64,
        /// Nominal device time of `counts[0]`, ns.
        publish_time: u64,
        /// The samples.
        block: SampleBlock,
    },
    /// A `/screw/command`.
    Command {
        /// Host time at which the move starts, ns.
        log_time: u64,
        /// The command.
        command: ScrewCommand,
    },
    /// An `/events` message (derived; informational).
    Event {
        /// Host time, ns.
        log_time: u64,
        /// The event.
        event: Event,
    },
    /// A derived topic that replay does not use (`/stage/preview`, `/calibration/point`).
    Derived {
        /// Host time, ns.
        log_time: u64,
        /// The topic.
        topic: String,
    },
}

impl Frame {
    /// The frame's log time, ns.
    pub fn log_time(&self) -> u64 {
        match self {
            Frame::Session { log_time, .. }
            | Frame::Block { log_time, .. }
            | Frame::Command { log_time, .. }
            | Frame::Event { log_time, .. }
            | Frame::Derived { log_time, .. } => *log_time,
        }
    }
}

/// Formats a host timestamp (ns since the epoch) as RFC 3339 UTC with milliseconds,
/// for messages that a person reads.
pub fn fmt_time_ns(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    let ms = (ns / 1_000_000) % 1000;
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{ms:03}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// The session id of a session started at `started_ns` (ns since the epoch) running
/// `program`: `YYYY-MM-DDTHHMMSSZ-<program>`, the UTC start to the second, as in
/// `2026-12-16T124332Z-paper-x`. The one id scheme of `simulate`, `acquire` and the
/// daemon; the daemon appends `-2`, `-3`, ... to a second session of the same program
/// started in the same second (its ids are unique across its restarts: it checks its
/// store and its recordings directory).
pub fn session_id(started_ns: u64, program: &str) -> String {
    let t = fmt_time_ns(started_ns);
    // 2026-12-13T01:00:00.000Z -> 2026-12-13T010000Z
    let (date_hour, rest) = t.split_at(t.find(':').unwrap_or(t.len()));
    let minute = rest.get(1..3).unwrap_or("00");
    let second = rest.get(4..6).unwrap_or("00");
    format!("{date_hour}{minute}{second}Z-{program}")
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
pub fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// Within-window standard deviation of each role over a point's capture window, µm
/// (the noise; never used as the uncertainty of a table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct RoleSd {
    /// Input sensor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<f64>,
    /// Platform x.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    /// Platform y.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    /// Platform z.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<f64>,
}

/// One captured calibration point: an entry of the report's `points` array and the
/// `/calibration/point` message. Displacements are µm relative to the run's first
/// captured point (the first point is all zeros).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// The command this point answers.
    pub command_id: u64,
    /// Approach direction.
    pub direction: Direction,
    /// Pass over the targets.
    pub cycle: u32,
    /// `target_deg / 360 * pitch_um`, relative to the first point's.
    pub commanded_input_um: f64,
    /// Input displacement: the input sensor's reading, or the commanded input when the
    /// session has no input sensor.
    pub input_um: f64,
    /// Platform x, when the session has an x sensor.
    pub x_um: Option<f64>,
    /// Platform y, when the session has a y sensor.
    pub y_um: Option<f64>,
    /// Platform z, when the session has a z sensor.
    pub z_um: Option<f64>,
    /// DAQ samples averaged.
    pub samples: u64,
    /// Time from the command to the start of the capture window, s.
    pub settle_s: f64,
    /// Within-window SD of each role (noise), µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_sd_um: Option<RoleSd>,
}

impl Point {
    /// The displacement of `role` (`Input` gives `input_um`).
    pub fn get(&self, role: Role) -> Option<f64> {
        match role {
            Role::Input => Some(self.input_um),
            Role::X => self.x_um,
            Role::Y => self.y_um,
            Role::Z => self.z_um,
            Role::Aux => None,
        }
    }
}

#[cfg(test)]
mod tests;
