//! The codes of the `/events` stagecal writes ([`EventCode`]).

use serde::{Deserialize, Serialize};

/// The codes of the `/events` stagecal writes (`schemas/README.md`): one name per
/// thing that happened, for a machine, spelled on the wire as [`EventCode::as_str`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventCode {
    /// Samples missing in a channel's stream.
    Gap,
    /// A reading at or beyond its sensor's range.
    OverRange,
    /// A command's readings never settled.
    NotSettled,
    /// A settled window shorter than the capture asks.
    WindowShort,
    /// A command turns a screw whose output has no sensor.
    NoSensor,
    /// A block of a channel the header does not name.
    UnknownChannel,
    /// A command with no samples after it.
    NoSamples,
    /// A live session stopped before its plan ended.
    SessionStopped,
}

impl EventCode {
    /// Every code, in the order of the enum.
    pub const ALL: [EventCode; 8] = [
        EventCode::Gap,
        EventCode::OverRange,
        EventCode::NotSettled,
        EventCode::WindowShort,
        EventCode::NoSensor,
        EventCode::UnknownChannel,
        EventCode::NoSamples,
        EventCode::SessionStopped,
    ];

    /// The code as the wire spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            EventCode::Gap => "gap",
            EventCode::OverRange => "over_range",
            EventCode::NotSettled => "not_settled",
            EventCode::WindowShort => "window_short",
            EventCode::NoSensor => "no_sensor",
            EventCode::UnknownChannel => "unknown_channel",
            EventCode::NoSamples => "no_samples",
            EventCode::SessionStopped => "session_stopped",
        }
    }
}

impl std::fmt::Display for EventCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<str> for EventCode {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<&str> for EventCode {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl PartialEq<EventCode> for String {
    fn eq(&self, other: &EventCode) -> bool {
        self == other.as_str()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_event_code_is_spelled_on_the_wire_as_serde_spells_it() {
        for c in super::EventCode::ALL {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.as_str()));
            let back: super::EventCode = serde_json::from_str(&json).unwrap();
            assert_eq!(back, c);
        }
    }

    #[test]
    fn the_format_contract_lists_every_event_code() {
        let contract = include_str!("../../schemas/README.md");
        let list = contract
            .lines()
            .skip_while(|l| !l.contains("The codes stagecal writes:"))
            .take(3)
            .collect::<Vec<_>>()
            .join(" ");
        for c in super::EventCode::ALL {
            assert!(
                list.contains(&format!("`{c}`")),
                "{c} missing from {list:?}"
            );
        }
    }
}
