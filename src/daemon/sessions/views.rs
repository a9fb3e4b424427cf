//! What is shown of sessions: the JSON view of one ([`SessionView`]), from its live
//! entry or from the store, the list of all, and the sessions' figures `/metrics`
//! renders.

use super::{App, Entry, SessionError};
use crate::daemon::metrics::LiveFigures;
use crate::pipeline::live::{self, SessionState};
use crate::store::SessionRow;
use serde::Serialize;
use std::sync::Arc;

/// The JSON view of a session.
#[derive(Debug, Clone, Serialize)]
pub struct SessionView {
    /// Id.
    pub id: String,
    /// Kind.
    pub kind: String,
    /// State.
    pub state: String,
    /// Source as requested.
    pub source: serde_json::Value,
    /// Recording on?
    pub record: bool,
    /// Recording file name.
    pub recording: Option<String>,
    /// Creation time, ns.
    pub created_ns: u64,
    /// Who ran the session, as the request gave it.
    pub operator: Option<String>,
    /// The request's notes.
    pub notes: Option<String>,
    /// Progress (live sessions of this daemon run).
    pub progress: Option<live::Progress>,
    /// Report v1 so far (or final).
    pub report: Option<serde_json::Value>,
    /// Error of a failed or interrupted session.
    pub error: Option<String>,
    /// The program of the session's `/session` header (name, and its plan when the
    /// writer gave one): the twin's preset or target list, or a stream producer's
    /// own; `None` until a header arrived, or for a stored session without its
    /// recording.
    pub program: Option<crate::model::ProgramInfo>,
}

impl App {
    /// The JSON view of a live entry.
    pub fn view_entry(&self, e: &Entry) -> SessionView {
        let mut snap = e.shared.snapshot();
        // Live and final alike: budgeted with the register's certificates, and warned
        // of an overdue instrument, as the stored report is.
        if let (Some(r), Some(register)) = (snap.report.as_mut(), &self.assets) {
            crate::run::budget::with_register(r, register);
        }
        SessionView {
            id: e.id.clone(),
            kind: e.kind.as_str().into(),
            state: snap.state.as_str().into(),
            source: e.source.shown(),
            record: e.record,
            recording: e.recording.clone(),
            created_ns: e.created_ns,
            operator: e.operator.clone(),
            notes: e.notes.clone(),
            progress: Some(snap.progress),
            report: snap.report.and_then(|r| serde_json::to_value(r).ok()),
            error: snap.error,
            program: snap.header.and_then(|h| h.program.clone()),
        }
    }

    /// The `/session` header of the recording `name` in the recordings directory, if
    /// it is a regular file with one (read once per file version: `App::headers`).
    fn recorded_header(&self, name: Option<&str>) -> Option<Arc<crate::model::Session>> {
        let name = name?;
        let path = self.config.daemon.recordings_dir.join(name);
        let meta = std::fs::symlink_metadata(&path).ok()?;
        if !meta.file_type().is_file() {
            return None;
        }
        let mtime = crate::datadir::inputs::mtime_ns(&meta);
        self.headers.get(&path, name, meta.len(), mtime)
    }

    fn view_row(&self, row: SessionRow) -> SessionView {
        let program = self
            .recorded_header(row.recording.as_deref())
            .and_then(|h| h.program.clone());
        SessionView {
            program,
            id: row.id,
            kind: row.kind,
            state: row.state,
            source: serde_json::from_str(&row.source_json).unwrap_or_default(),
            record: row.record,
            recording: row.recording,
            created_ns: row.created_ns,
            operator: row.operator,
            notes: row.notes,
            progress: None,
            report: row.report_json.and_then(|r| serde_json::from_str(&r).ok()),
            error: row.error,
        }
    }

    /// One session, live or from the store.
    pub fn get(&self, id: &str) -> Result<SessionView, SessionError> {
        if let Some(e) = self.entry(id) {
            return Ok(self.view_entry(&e));
        }
        match self.store.get_session(id) {
            Ok(Some(row)) => Ok(self.view_row(row)),
            Ok(None) => Err(SessionError::NotFound(format!("no session {id:?}"))),
            Err(e) => Err(SessionError::Internal(e.to_string())),
        }
    }

    /// Every session: this run's live ones and the stored ones, newest first.
    pub fn list(&self) -> Result<Vec<SessionView>, SessionError> {
        let rows = self
            .store
            .list_sessions()
            .map_err(|e| SessionError::Internal(e.to_string()))?;
        Ok(rows
            .into_iter()
            .map(|row| match self.entry(&row.id) {
                Some(e) => self.view_entry(&e),
                None => self.view_row(row),
            })
            .collect())
    }

    /// Live figures for `/metrics`.
    pub fn live_figures(&self) -> LiveFigures {
        let mut f = LiveFigures::default();
        if let Ok(rows) = self.store.list_sessions() {
            for r in rows {
                let state = match self.entry(&r.id) {
                    Some(e) => e.shared.snapshot().state.as_str(),
                    // A stored state no version wrote counts as failed.
                    None => SessionState::parse(&r.state)
                        .unwrap_or(SessionState::Failed)
                        .as_str(),
                };
                *f.by_state.entry(state).or_insert(0) += 1;
            }
        }
        // Every session of this run, ended or not: an ended session's figures are
        // final, and those of retired ones are kept in `retired`, so the sums only grow.
        // Both are read under the sessions lock, which retiring holds too: no session
        // is counted twice or not at all.
        let entries: Vec<Arc<Entry>> = {
            let m = crate::sync::lock(&self.sessions.by_id, "sessions");
            let r = crate::sync::lock(&self.sessions.retired, "retired");
            f.samples += r.samples;
            f.points += r.points;
            f.dropped += r.dropped;
            f.viewer_drops += r.viewer_drops;
            f.flushes += r.flushes;
            m.values().cloned().collect()
        };
        for e in entries {
            e.add_figures(&mut f);
        }
        f
    }
}
