//! The session manager: starts live sessions, keeps their shared state, persists
//! every session and its result to the store, stops them all on shutdown.
//!
//! Its methods are [`App`]'s (every handler holds the one `Arc<App>`), and its own
//! state is App's session [`Table`], whose fields only this module and its rooms see.
//! This file is that table and the [`Entry`] of one session, with the lookups every
//! room uses; the rooms, by what they do to a session:
//!
//! - `create`: a request becomes a running session (its row, its thread, its finisher);
//! - `control`: what is asked of a running session (a command, a stop, the stop of all);
//! - `finish`: a session's end (its result persisted, ended sessions let go of);
//! - `views`: what is shown of sessions, live or stored (the views, `/metrics` figures);
//! - `request`: the request bodies and their checks; `ids`: the choice of session ids;
//!   `stream`: what differs for a stream session.

mod assets;
mod control;
mod create;
mod finish;
mod ids;
mod request;
mod stream;
mod views;

use super::app::App;
use super::metrics::LiveFigures;
use crate::format::recorder::FlushHandle;
use crate::model::Axis;
use crate::pipeline::live::{SessionState, Shared};
use crate::source::live::Control;
use crate::source::sim::bounds::Bounds;
use crate::source::stream::Inlet;
pub use create::flush_cadence;
pub use finish::KEEP_ENDED;
pub use request::{
    CreateSession, Kind, PostCommand, SessionError, SimSource, SourceSpec, StreamSource,
    SAMPLE_RATE_HZ,
};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
pub use views::SessionView;

/// One session the daemon started.
pub struct Entry {
    /// Id.
    pub id: String,
    /// Kind.
    pub kind: Kind,
    /// The request's source.
    pub source: SourceSpec,
    /// Recording on?
    pub record: bool,
    /// The recording's file name.
    pub recording: Option<String>,
    /// Creation time, ns.
    pub created_ns: u64,
    /// The request's operator, trimmed.
    pub operator: Option<String>,
    /// The request's notes, trimmed.
    pub notes: Option<String>,
    /// The session's axis.
    pub axis: Axis,
    /// Where its screw may be turned (interactive commands are checked against it).
    pub bounds: Bounds,
    /// Live state.
    pub shared: Arc<Shared>,
    /// Asks the session's recorder to close its chunk (the daemon's flush cadence).
    pub flush: Option<FlushHandle>,
    control: flume::Sender<Control>,
    done: tokio::sync::watch::Receiver<bool>,
    /// A stream session's way in for its producer (`None` for the twin).
    stream: Option<Arc<Inlet>>,
}

impl Entry {
    /// Adds this session's counters so far (final once it ended) to `f`.
    fn add_figures(&self, f: &mut LiveFigures) {
        let s = self.shared.snapshot();
        f.samples += s.progress.samples;
        f.points += s.progress.points;
        f.dropped += s.progress.dropped_samples;
        f.viewer_drops += s.progress.viewer_drops;
        f.flushes += self.flush.as_ref().map_or(0, FlushHandle::flushes);
    }
}

/// The session table, the session manager's own part of [`App`]: the sessions of this
/// run and what creating one holds.
#[derive(Default)]
pub(super) struct Table {
    /// This run's sessions by id, running or ended (see [`KEEP_ENDED`]).
    by_id: Mutex<BTreeMap<String, Arc<Entry>>>,
    /// Ids chosen for sessions being created, not yet in the store (see
    /// [`App::claim_id`]).
    claimed: Mutex<BTreeSet<String>>,
    /// Held from the `max_sessions` check until the new session is in `by_id`, so
    /// concurrent requests cannot all pass the check; `true` once `stop_all` began
    /// (a session started after it would never be stopped).
    admission: Mutex<bool>,
    /// Final figures of ended sessions no longer kept in `by_id` (see
    /// [`KEEP_ENDED`]): `/metrics` counts them on.
    retired: Mutex<LiveFigures>,
}

impl App {
    fn entries(&self) -> Vec<Arc<Entry>> {
        crate::sync::lock(&self.sessions.by_id, "sessions")
            .values()
            .cloned()
            .collect()
    }

    /// A session started by this daemon run.
    pub fn entry(&self, id: &str) -> Option<Arc<Entry>> {
        crate::sync::lock(&self.sessions.by_id, "sessions")
            .get(id)
            .cloned()
    }

    fn running(&self) -> usize {
        self.entries()
            .iter()
            .filter(|e| e.shared.snapshot().state == SessionState::Running)
            .count()
    }

    /// A session of this daemon run: 404 for an unknown id, 409 for one that only the
    /// store knows (it ran in an earlier daemon run).
    fn live_entry(&self, id: &str) -> Result<Arc<Entry>, SessionError> {
        self.entry(id)
            .ok_or_else(|| match self.store.get_session(id) {
                Ok(Some(_)) => SessionError::Conflict(format!("session {id:?} is not running")),
                _ => SessionError::NotFound(format!("no session {id:?}")),
            })
    }
}
