//! Stream sessions, `{"source": {"kind": "stream"}}`: a session whose frames an
//! external acquisition process streams in (`POST /api/v1/sessions/{id}/stream`, see
//! [`crate::daemon::stream`]). This file owns what the session manager does for them:
//! the request's checks, the session's start on a [`Stream`] source, and the
//! producer's attach (one per session).
//!
//! A stream session's kind is `program`: its program is whatever the producer's
//! `/session` header says and its commands are the producer's `/screw/command`
//! messages, validated as the reader validates a recording. `interactive` is refused
//! (nobody here can turn the lab's screw), and so are the twin's own fields.

use super::{App, CreateSession, Entry, Kind, SessionError, SessionView, Start};
use crate::pipeline::source::{Chunk, Stream};
use crate::source::sim::bounds::Bounds;
use crate::source::sim::SimConfig;
use std::sync::Arc;

/// The twin's fields a stream request must leave out: the producer's `/session`
/// header sets all of them.
fn check_stream(req: &CreateSession) -> Result<(), SessionError> {
    if req.kind != Kind::Program {
        return Err(SessionError::invalid_field(
            "kind",
            "kind = \"interactive\" does not apply to a stream source: its commands are the producer's /screw/command messages; leave kind out (or \"program\")",
        ));
    }
    let src = &req.source;
    let given = [
        ("seed", src.seed.is_some()),
        ("sample_rate_hz", src.sample_rate_hz.is_some()),
        ("targets_um", src.targets_um.is_some()),
        ("axis", src.axis.is_some()),
        ("hold_s", src.hold_s.is_some()),
        ("preset", src.preset != "paper-x"),
        ("speed", src.speed != 1.0),
    ];
    if let Some((field, _)) = given.iter().find(|(_, g)| *g) {
        return Err(SessionError::invalid_field(format!("source.{field}"), format!(
            "source.{field} does not apply to a stream source: the producer's /session header and its pace set it; send {{\"kind\": \"stream\"}} only"
        )));
    }
    Ok(())
}

impl App {
    /// Starts a stream session: running, recording, waiting for its producer.
    pub(super) fn create_stream(
        self: &Arc<Self>,
        req: CreateSession,
    ) -> Result<SessionView, SessionError> {
        check_stream(&req)?;
        let admission = self.admit()?;
        let now = crate::clock::now_ns();
        let claim = self.claim_id(now, "stream")?;
        // Commands are refused for a stream session, so its axis and bounds are never
        // used; they are the default stage's (the twin's FPS-01) to fill the entry.
        let stage = SimConfig::preset("paper-x")
            .map_err(|e| SessionError::Internal(format!("the default preset: {e}")))?;
        let start = Start {
            admission,
            claim,
            now,
            planned: None,
            axis: stage.program.axis,
            bounds: Bounds::of(&stage),
        };
        self.start(req, start, |name| {
            let (source, inlet) = Stream::spawn(format!("stream into {name}"))?;
            Ok((source.into(), Some(Arc::new(inlet))))
        })
    }

    /// The producer's attach: the session's entry and the sending side of its chunks.
    /// 404 for an unknown session, 409 for one not running, not a stream, or whose
    /// producer already attached.
    pub fn attach_stream(
        &self,
        id: &str,
    ) -> Result<(Arc<Entry>, flume::Sender<Chunk>), SessionError> {
        let e = self.live_entry(id)?;
        let Some(inlet) = &e.stream else {
            return Err(SessionError::Conflict(format!(
                "session {id:?} is not a stream session: create one with {{\"source\": {{\"kind\": \"stream\"}}}}"
            )));
        };
        if e.shared.snapshot().state != crate::pipeline::live::SessionState::Running {
            return Err(SessionError::Conflict(format!(
                "session {id:?} is not running"
            )));
        }
        let tx = inlet.attach().ok_or_else(|| {
            SessionError::Conflict(format!(
                "a producer already streams into session {id:?}: one producer per session"
            ))
        })?;
        Ok((e.clone(), tx))
    }

    /// Waits until the session ended and its result is persisted.
    pub async fn wait_done(&self, e: &Entry) {
        let mut done = e.done.clone();
        let _ = done.wait_for(|d| *d).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(json: serde_json::Value) -> CreateSession {
        serde_json::from_value(json).unwrap()
    }

    #[test]
    fn a_stream_request_is_the_kind_alone() {
        check_stream(&req(serde_json::json!({"source": {"kind": "stream"}}))).unwrap();
        let err = check_stream(&req(
            serde_json::json!({"kind": "interactive", "source": {"kind": "stream"}}),
        ))
        .unwrap_err();
        assert!(err.to_string().contains("interactive"), "{err}");
        for (field, v) in [
            ("seed", serde_json::json!(3)),
            ("speed", serde_json::json!(10.0)),
            ("preset", serde_json::json!("paper-y")),
            ("axis", serde_json::json!("y")),
        ] {
            let mut src = serde_json::json!({"kind": "stream"});
            src[field] = v;
            let err = check_stream(&req(serde_json::json!({ "source": src }))).unwrap_err();
            assert!(
                err.to_string().starts_with(&format!("source.{field} ")),
                "{field}: {err}"
            );
        }
    }
}
