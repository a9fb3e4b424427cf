//! A session's end: its result persisted to the store (and its recording analyzed
//! into it), what of it is still unfinished at shutdown, and ended sessions let go
//! of once there are more than [`KEEP_ENDED`], their figures kept.

use super::{App, Entry};
use crate::daemon::pending::Write;
use crate::pipeline::live;
use crate::run::stored::FileStamp;
use crate::store::SessionUpdate;
use std::sync::atomic::Ordering;

/// The run the live pipeline made of a session's frames, when it is its recording's:
/// a session that finished wrote every frame it analysed, and only those, through the
/// recorder, which finished the file before the session did; the aligner and the
/// analysis are replay's, with the same capture settings, so replaying the file gives
/// this run (the daemon's tests compare the two, whole). A stopped, failed or
/// interrupted session's recording is analysed from the file.
fn live_run(res: &live::LiveResult) -> Option<&crate::report::RunReport> {
    if res.state != live::SessionState::Finished || res.recording.is_none() {
        return None;
    }
    match res.report.as_ref().map(|r| r.runs.as_slice()) {
        Some([run]) => Some(run),
        _ => None,
    }
}

impl App {
    /// The finisher's work once the session's thread ended with `res`: the recorder's
    /// bytes counted, the result stored (or kept until the store takes it:
    /// `daemon::pending`) and the recording analyzed into the store.
    pub(super) fn persist(&self, e: &Entry, res: &live::LiveResult) {
        // Samples, points and drops are not added here: `live_figures` sums every
        // session of this run (ended ones keep their final figures), so the counters
        // never dip between the session's end and this call.
        let snap = e.shared.snapshot();
        let m = &self.metrics;
        m.recorder_bytes
            .fetch_add(snap.recorder_bytes, Ordering::Relaxed);
        let mut report = res.report.clone();
        if let (Some(r), Some(register)) = (report.as_mut(), &self.assets) {
            crate::run::budget::with_register(r, register);
        }
        let report_json = report.as_ref().and_then(|r| serde_json::to_string(r).ok());
        let now = crate::clock::now_ns();
        self.write_or_wait(Write::session(&SessionUpdate {
            id: e.id.clone(),
            state: res.state.as_str().into(),
            updated_ns: now,
            recording: None,
            report_json,
            error: res.error.clone(),
        }));
        if let Some(name) = &e.recording {
            let path = self.config.daemon.recordings_dir.join(name);
            let analyze = Write::Analyze {
                recording: name.clone(),
                at_ns: now,
            };
            if self.pending.waiting() > 0 {
                // Behind writes that wait: its analysis waits with them, in order.
                self.write_or_wait(analyze);
            } else {
                let stored = match (live_run(res), FileStamp::read(&path)) {
                    // The recording's run is the one the live pipeline made: no replay.
                    (Some(run), Ok(stamp)) => crate::daemon::recover::store_run(
                        &self.store,
                        &self.config.capture,
                        stamp,
                        name,
                        now,
                        run,
                    )
                    .map(Some),
                    _ => crate::daemon::recover::analyze_into_store(
                        &self.store,
                        &self.config.capture,
                        &path,
                        name,
                        now,
                        false,
                    ),
                };
                match stored {
                    Ok(_) => {}
                    // Analysed again from the file once the store takes it.
                    Err(crate::daemon::DaemonError::Store(e)) => self.pending.keep(analyze, &e),
                    Err(err) => {
                        tracing::error!(session = %e.id, error = %err, "cannot analyze the session's recording")
                    }
                }
            }
            // Analysed or not, the recording is final: the archive gets it.
            if self.archive.get().is_some() {
                self.write_or_wait(Write::Upload {
                    recording: name.clone(),
                    at_ns: now,
                });
            }
        }
    }

    /// Sessions of this run whose result is not yet persisted (still running or
    /// finalizing), by id. Never blocks: a busy lock gives an empty list.
    pub fn unfinished(&self) -> Vec<String> {
        match crate::sync::try_lock(&self.sessions.by_id, "sessions") {
            Some(m) => m
                .values()
                .filter(|e| !*e.done.borrow())
                .map(|e| e.id.clone())
                .collect(),
            None => Vec::new(),
        }
    }

    /// Keeps at most [`KEEP_ENDED`] ended sessions in memory: older ones (by start) are
    /// dropped from the table's `by_id`, their final figures added to its `retired`. A
    /// daemon left running for months would otherwise keep every session's event
    /// buffer. Their results stay in the store (`GET /api/v1/sessions/{id}` serves them
    /// from there).
    pub(super) fn retire_ended(&self) {
        let mut m = crate::sync::lock(&self.sessions.by_id, "sessions");
        let mut ended: Vec<(u64, String)> = m
            .values()
            .filter(|e| *e.done.borrow())
            .map(|e| (e.created_ns, e.id.clone()))
            .collect();
        if ended.len() <= KEEP_ENDED {
            return;
        }
        ended.sort();
        let mut r = crate::sync::lock(&self.sessions.retired, "retired");
        for (_, id) in &ended[..ended.len() - KEEP_ENDED] {
            if let Some(e) = m.remove(id) {
                e.add_figures(&mut r);
            }
        }
    }
}

/// Ended sessions kept in memory (live view, events replay of their end); older ones
/// are served from the store.
pub const KEEP_ENDED: usize = 64;
