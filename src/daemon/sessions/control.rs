//! What is asked of a running session of this run: a command for an interactive one
//! (checked against its axis and bounds, then queued to its thread), a stop that waits
//! until its recording is final, and the stop of all at shutdown, after which no
//! session starts.

use super::{App, Entry, Kind, PostCommand, SessionError, SessionView};
use crate::model::ScrewCommand;
use crate::pipeline::live::SessionState;
use crate::source::live::Control;
use std::sync::Arc;

impl App {
    /// Posts a command to an interactive session.
    pub async fn command(&self, id: &str, cmd: PostCommand) -> Result<ScrewCommand, SessionError> {
        let e = self.live_entry(id)?;
        if e.stream.is_some() {
            return Err(SessionError::Conflict(format!(
                "session {id:?} is a stream session: its commands are the producer's /screw/command messages"
            )));
        }
        if e.kind != Kind::Interactive {
            return Err(SessionError::Conflict(format!(
                "session {id:?} is a program session: its operator follows the program; post commands to an interactive session"
            )));
        }
        if e.shared.snapshot().state != SessionState::Running {
            return Err(SessionError::Conflict(format!(
                "session {id:?} is not running"
            )));
        }
        if cmd.axis != e.axis {
            return Err(SessionError::invalid_field(
                "axis",
                format!(
                "axis {} is not this session's axis ({}); the twin drives one screw per session",
                cmd.axis, e.axis
            ),
            ));
        }
        e.bounds
            .check_deg("target_deg", cmd.target_deg)
            .map_err(|err| SessionError::invalid_field("target_deg", err.to_string()))?;
        let (tx, rx) = tokio::sync::oneshot::channel();
        e.control
            .try_send(Control::Command {
                target_deg: cmd.target_deg,
                direction: cmd.direction,
                reply: tx,
            })
            .map_err(|_| {
                SessionError::Conflict(format!("session {id:?} is busy or ending; try again"))
            })?;
        match tokio::time::timeout(std::time::Duration::from_secs(5), rx).await {
            Ok(Ok(c)) => Ok(c),
            _ => Err(SessionError::Conflict(format!(
                "session {id:?} ended before taking the command"
            ))),
        }
    }

    /// Stops a running session and waits until its recording is final.
    pub async fn stop(&self, id: &str) -> Result<SessionView, SessionError> {
        let e = self.live_entry(id)?;
        if e.shared.snapshot().state != SessionState::Running {
            return Err(SessionError::Conflict(format!(
                "session {id:?} is not running"
            )));
        }
        let _ = e.control.send_async(Control::Stop).await;
        let mut done = e.done.clone();
        let _ = done.wait_for(|d| *d).await;
        Ok(self.view_entry(&e))
    }

    /// Stops every running session; returns how many. No session starts after it.
    pub async fn stop_all(&self) -> usize {
        let running = self.close_admission();
        for e in &running {
            let _ = e.control.send_async(Control::Stop).await;
        }
        for e in self.entries() {
            let mut done = e.done.clone();
            let _ = done.wait_for(|d| *d).await;
        }
        running.len()
    }

    /// No new session from now on; the sessions running now.
    fn close_admission(&self) -> Vec<Arc<Entry>> {
        *crate::sync::lock(&self.sessions.admission, "admission") = true;
        self.entries()
            .into_iter()
            .filter(|e| e.shared.snapshot().state == SessionState::Running)
            .collect()
    }

    /// [`App::stop_all`] without waiting, for a server dropped without its shutdown:
    /// every running session is asked to stop. (One whose control queue is full at that
    /// moment misses the request; a twin session also stops once the app, and with it
    /// the queue's sender, is dropped: it reads a closed queue as a stop.)
    pub fn request_stop_all(&self) {
        for e in self.close_admission() {
            let _ = e.control.try_send(Control::Stop);
        }
    }
}
