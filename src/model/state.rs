//! The state of a live session ([`SessionState`]), as the API, the store and the
//! metrics name it.

use serde::{Deserialize, Serialize};

/// The state of a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SessionState {
    /// Acquiring.
    Running,
    /// The program ran to its end.
    Finished,
    /// Stopped on request (or by shutdown).
    Stopped,
    /// The daemon died while it ran; its recording was recovered at the next start.
    Interrupted,
    /// An error ended it.
    Failed,
}

impl SessionState {
    /// Lower-case name.
    pub const fn as_str(self) -> &'static str {
        match self {
            SessionState::Running => "running",
            SessionState::Finished => "finished",
            SessionState::Stopped => "stopped",
            SessionState::Interrupted => "interrupted",
            SessionState::Failed => "failed",
        }
    }
}

impl SessionState {
    /// Every state, in the order of the enum.
    pub const ALL: [SessionState; 5] = [
        SessionState::Running,
        SessionState::Finished,
        SessionState::Stopped,
        SessionState::Interrupted,
        SessionState::Failed,
    ];

    /// The state a name stands for (`None`: no state's name).
    pub fn parse(name: &str) -> Option<SessionState> {
        SessionState::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

#[cfg(test)]
mod tests {
    use super::SessionState;

    #[test]
    fn every_state_reads_back_from_its_name_and_serde_spells_it_so() {
        for s in SessionState::ALL {
            assert_eq!(SessionState::parse(s.as_str()), Some(s));
            assert_eq!(
                serde_json::to_string(&s).unwrap(),
                format!("\"{}\"", s.as_str())
            );
        }
        assert_eq!(SessionState::parse("Running"), None);
    }
}
