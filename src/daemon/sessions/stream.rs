//! Stream sessions, `{"source": {"kind": "stream"}}`: a session whose frames an
//! external acquisition process streams in (`POST /api/v1/sessions/{id}/stream`, see
//! [`crate::daemon::stream`]). This file owns what the session manager does for them:
//! the request's checks, the session's start on a [`Stream`] source, and the
//! producer's attach (one per session).
//!
//! A stream session's kind is `program`: its program is whatever the producer's
//! `/session` header says and its commands are the producer's `/screw/command`
//! messages, validated as the reader validates a recording. `interactive` is refused
//! (nobody here can turn the lab's screw); the twin's own fields are no fields of a
//! stream source ([`super::SourceSpec`] refuses them).

use super::create::Start;
use super::{App, CreateSession, Entry, Kind, SessionError, SessionView, StreamSource};
use crate::source::sim::bounds::Bounds;
use crate::source::sim::SimConfig;
use crate::source::stream::{Producer, Stream};
use std::sync::Arc;

/// A stream session's kind is `program`: its commands are the producer's.
fn check_stream(req: &CreateSession) -> Result<(), SessionError> {
    if req.kind != Kind::Program {
        return Err(SessionError::invalid_field(
            "kind",
            "kind = \"interactive\" does not apply to a stream source: its commands are the producer's /screw/command messages; leave kind out (or \"program\")",
        ));
    }
    Ok(())
}

/// A stream's header judged against the asset register, when there is one: an
/// instrument it names past its calibration due date today ends the session `failed`
/// (its producer's request a 422 naming the instrument and the date), unless the
/// request allowed it (every output of the run then says so, from the register's
/// warnings at its finishing), as a twin session is refused at its request.
fn overdue_refused(
    register: Option<crate::assets::Assets>,
    allowed: bool,
) -> crate::source::stream::Admit {
    Box::new(move |session| {
        let Some(register) = register.as_ref().filter(|_| !allowed) else {
            return Ok(());
        };
        let today =
            chrono::DateTime::from_timestamp((crate::clock::now_ns() / 1_000_000_000) as i64, 0)
                .map(|t| t.date_naive())
                .unwrap_or_default();
        let used = crate::report::Identity::from_session(session).used();
        match register.overdue(&used, today).first() {
            Some(o) => Err(crate::source::stream::Refused(format!(
                "{o}; today is {today}: the session is refused (source.allow_overdue: true runs it, and every output of the run then says so)"
            ))),
            None => Ok(()),
        }
    })
}

impl App {
    /// Starts a stream session: running, recording, waiting for its producer.
    pub(super) fn create_stream(
        self: &Arc<Self>,
        req: CreateSession,
        src: StreamSource,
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
            let admit = overdue_refused(self.assets.clone(), src.allow_overdue);
            let (source, inlet) = Stream::spawn(format!("stream into {name}"), admit)?;
            Ok((Box::new(source) as _, Some(Arc::new(inlet))))
        })
    }

    /// The producer's attach: the session's entry and the sending side of its chunks.
    /// 404 for an unknown session, 409 for one not running, not a stream, or whose
    /// producer already attached.
    pub fn attach_stream(&self, id: &str) -> Result<(Arc<Entry>, Producer), SessionError> {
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
        let producer = inlet.attach().ok_or_else(|| {
            SessionError::Conflict(format!(
                "a producer already streams into session {id:?}: one producer per session"
            ))
        })?;
        Ok((e.clone(), producer))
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
    fn a_stream_session_is_a_program() {
        check_stream(&req(serde_json::json!({"source": {"kind": "stream"}}))).unwrap();
        let err = check_stream(&req(
            serde_json::json!({"kind": "interactive", "source": {"kind": "stream"}}),
        ))
        .unwrap_err();
        assert!(err.to_string().contains("interactive"), "{err}");
    }
}
