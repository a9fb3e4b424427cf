//! The writes the daemon makes after it has answered (an audit entry, a session's
//! result, a finished session's analysis, a recording queued for the archive) that
//! the store could not take yet: kept in order, in memory and in a journal file of the
//! data directory, and written again until the store takes them.
//!
//! Such a write has no client left to tell: a store held by another process past the
//! busy timeout (a backup, the `sqlite3` shell) would lose it for good, and the audit
//! log, whose point is to hold every change, would have a hole no chain shows. A write
//! that fails waits here; every later write of these kinds queues behind it, so the
//! log's order is the requests' order; [`Pending::flush`] (every second, a second's
//! worth at a time, and at start and at shutdown) writes them in that order, and not
//! while another process holds the lock. While any waits `/healthz` is 503 `degraded`
//! and says how many and since when, and it is `ok` again once they are written. The
//! journal (`unwritten-writes.jsonl`, 0600, replaced whole when writes are kept, and
//! at the end of each flush) keeps them across a stop or a crash; the next start drops
//! the ones a stop interrupted after they were made ([`Pending::drop_written`]),
//! writes a second of the rest before the recovery of interrupted sessions, and the
//! retries the remainder.
//!
//! A write the store refuses as invalid (not a lock, not the disk: the row itself)
//! would fail for ever: it is not kept, but logged, and said on `/healthz` for the
//! rest of the run.

use crate::store::{SessionUpdate, Store, StoreError};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// The journal's file name in the data directory.
pub const JOURNAL: &str = "unwritten-writes.jsonl";

/// The largest journal read at start (thousands of waiting session results).
pub const JOURNAL_LIMIT: u64 = 1 << 30;

/// How often the daemon writes what waits.
pub const RETRY_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

/// A write that must reach the store.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "write", rename_all = "snake_case", deny_unknown_fields)]
pub enum Write {
    /// An entry of the audit log, with the time of its request.
    Audit {
        /// When, ns since the Unix epoch.
        at_ns: u64,
        /// Who.
        who: String,
        /// What.
        action: String,
        /// The outcome.
        outcome: String,
    },
    /// A session's change of state (its end, its failure to start).
    Session {
        /// The session.
        id: String,
        /// Its new state.
        state: String,
        /// When, ns since the Unix epoch.
        updated_ns: u64,
        /// Its recording's name, when this change sets it.
        recording: Option<String>,
        /// Its report JSON, when this change sets it.
        report_json: Option<String>,
        /// Its error, when this change sets it.
        error: Option<String>,
    },
    /// A finished session's recording, to be analysed into the store (its run, as the
    /// recordings route serves it, and the revision it makes).
    Analyze {
        /// The recording's name in the recordings directory.
        recording: String,
        /// When, ns since the Unix epoch.
        at_ns: u64,
    },
    /// A finished recording queued for the archive.
    Upload {
        /// The recording's name.
        recording: String,
        /// When it was queued, ns since the Unix epoch.
        at_ns: u64,
    },
}

impl Write {
    /// The write of a session update.
    pub fn session(u: &SessionUpdate) -> Write {
        Write::Session {
            id: u.id.clone(),
            state: u.state.clone(),
            updated_ns: u.updated_ns,
            recording: u.recording.clone(),
            report_json: u.report_json.clone(),
            error: u.error.clone(),
        }
    }

    /// What it is, for the log: `audit entry POST /api/v1/...`, `session ID`, ….
    pub fn what(&self) -> String {
        match self {
            Write::Audit { action, .. } => format!("the audit entry of {action}"),
            Write::Session { id, .. } => format!("the result of session {id}"),
            Write::Analyze { recording, .. } => format!("the analysis of {recording}"),
            Write::Upload { recording, .. } => format!("the archive's upload of {recording}"),
        }
    }

    fn apply(&self, store: &Store, analyses: &Analyses) -> Result<(), StoreError> {
        match self {
            Write::Audit {
                at_ns,
                who,
                action,
                outcome,
            } => store.append_audit(*at_ns, who, action, outcome).map(|_| ()),
            Write::Session {
                id,
                state,
                updated_ns,
                recording,
                report_json,
                error,
            } => store.update_session(&SessionUpdate {
                id: id.clone(),
                state: state.clone(),
                updated_ns: *updated_ns,
                recording: recording.clone(),
                report_json: report_json.clone(),
                error: error.clone(),
            }),
            Write::Analyze { recording, at_ns } => {
                let path = analyses.recordings_dir.join(recording);
                match crate::daemon::recover::analyze_into_store(
                    store,
                    &analyses.capture,
                    &path,
                    recording,
                    *at_ns,
                    false,
                ) {
                    Ok(_) => Ok(()),
                    Err(crate::daemon::DaemonError::Store(e)) => Err(e),
                    // Not the store's: a file gone or unreadable is no write that
                    // waits (its report route says why when asked).
                    Err(e) => {
                        tracing::warn!(recording = %recording, error = %crate::outcome::sentence(&e), "cannot analyze the recording");
                        Ok(())
                    }
                }
            }
            Write::Upload { recording, at_ns } => store.queue_upload(recording, *at_ns).map(|_| ()),
        }
    }
}

/// What an [`Write::Analyze`] needs: the daemon's capture settings and where its
/// recordings are.
#[derive(Debug, Clone, Default)]
pub struct Analyses {
    /// `[capture]`.
    pub capture: crate::align::CaptureConfig,
    /// `[daemon] recordings_dir`.
    pub recordings_dir: PathBuf,
}

/// Whether a failed write may succeed later: the store busy, locked, full or gone for
/// a while. A row the store refuses (a damaged value, an unknown session) never will.
fn may_succeed_later(e: &StoreError) -> bool {
    !matches!(
        e,
        StoreError::Invalid { .. }
            | StoreError::Corrupt { .. }
            | StoreError::Duplicate { .. }
            | StoreError::NotFound { .. }
    )
}

/// What waits, and where it is journalled.
#[derive(Debug)]
pub struct Pending {
    journal: Option<PathBuf>,
    analyses: Analyses,
    queue: Mutex<VecDeque<Write>>,
    /// Held by whoever writes from the front of the queue (or writes past an empty
    /// one), so that writes reach the store in their order.
    draining: Mutex<()>,
    /// How many wait (read without the queue's lock, which a write holds while the
    /// store waits for its lock).
    waiting: AtomicUsize,
    /// Since when writes have waited without the queue emptying, ns since the Unix
    /// epoch (0: none waits).
    since_ns: AtomicU64,
    /// Why the last attempt failed.
    last_error: Mutex<Option<String>>,
    /// The writes given up as invalid in this run (each said in the log).
    refused: Mutex<Option<String>>,
}

/// The journal could not be read at start.
#[derive(Debug, thiserror::Error)]
#[error("the journal of unwritten writes {}: {why}", path.display())]
pub struct JournalError {
    /// The journal.
    pub path: PathBuf,
    /// What is wrong.
    pub why: String,
}

impl Pending {
    fn with(journal: Option<PathBuf>, analyses: Analyses, queue: VecDeque<Write>) -> Pending {
        let n = queue.len();
        Pending {
            journal,
            analyses,
            queue: Mutex::new(queue),
            draining: Mutex::new(()),
            waiting: AtomicUsize::new(n),
            since_ns: AtomicU64::new(if n > 0 { crate::clock::now_ns() } else { 0 }),
            last_error: Mutex::new(None),
            refused: Mutex::new(None),
        }
    }

    /// The writes of `data_dir`'s journal, waiting (none when there is no journal). A
    /// line that is not a write stops the start: the journal is the only copy of what
    /// it holds, so it is never thrown away, and the error names it.
    pub fn load(data_dir: &Path, analyses: Analyses) -> Result<Pending, JournalError> {
        let path = data_dir.join(JOURNAL);
        let refused = |why: String| JournalError {
            path: path.clone(),
            why,
        };
        // The daemon's own file only: a link is followed nowhere, and a FIFO or a
        // device is never opened (reading one would wait, or never end).
        let text = match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(refused(e.to_string())),
            Ok(m) if !m.file_type().is_file() => {
                return Err(refused(
                    "is not a regular file of the data directory (a link, a FIFO, a device, a directory): the daemon writes it as one; move it aside to start without it".into(),
                ))
            }
            Ok(_) => crate::datadir::inputs::read_config_limited(&path, JOURNAL_LIMIT)
                .map_err(|e| refused(e.to_string()))?,
        };
        let mut queue = VecDeque::new();
        for (i, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let w = serde_json::from_str::<Write>(line).map_err(|e| JournalError {
                path: path.clone(),
                why: format!(
                    "line {} is not a write stagecal makes ({e}); move the file aside to start without it",
                    i + 1
                ),
            })?;
            queue.push_back(w);
        }
        Ok(Pending::with(Some(path), analyses, queue))
    }

    /// Drops the journal's first writes that the store already holds: those a flush
    /// made before the daemon stopped and before the journal was replaced. They are
    /// its first lines, in order: each audit entry from the front is looked for in the
    /// log's newest entries, up to the first that is not there. (A session result, an
    /// analysis or an upload is the same whether written once or twice.)
    pub fn drop_written(&self, store: &Store) -> Result<usize, StoreError> {
        let _draining = crate::sync::lock(&self.draining, "pending drain");
        let mut q = crate::sync::lock(&self.queue, "pending writes");
        let mut held = 0;
        for w in q.iter() {
            match w {
                Write::Audit {
                    at_ns,
                    who,
                    action,
                    outcome,
                } => {
                    if store.audit_holds_recent(*at_ns, who, action, outcome)? {
                        held += 1;
                    } else {
                        break;
                    }
                }
                _ => held += 1,
            }
        }
        // Up to the last audit entry found: the writes after it were never made.
        let last_found = q
            .iter()
            .take(held)
            .rposition(|w| matches!(w, Write::Audit { .. }))
            .map_or(0, |i| i + 1);
        if last_found > 0 {
            q.drain(..last_found);
            self.changed(&q);
        }
        Ok(last_found)
    }

    /// Writes `w` to `store` now when nothing waits, else keeps it behind what does
    /// (so the order stays the callers'), to be written by [`Pending::flush`]. A write
    /// tried now blocks while the store waits for its lock (call it from the blocking
    /// pool); one kept returns at once, so that while the store is held only the first
    /// caller waits the busy timeout.
    pub fn write(&self, store: &Store, w: Write) {
        if self.keep_if_others_wait(&w) {
            return;
        }
        // Behind a write being made now (milliseconds, or the busy timeout when it is
        // the first to meet a held lock: then this one is kept behind it).
        let _draining = crate::sync::lock(&self.draining, "pending drain");
        if self.keep_if_others_wait(&w) {
            return;
        }
        if let Err(e) = w.apply(store, &self.analyses) {
            self.failed(w, &e, false);
        }
    }

    /// Keeps `w`, which the store just refused with `e`, to be written later (or says
    /// why it never will be).
    pub fn keep(&self, w: Write, e: &StoreError) {
        let _draining = crate::sync::lock(&self.draining, "pending drain");
        if !self.keep_if_others_wait(&w) {
            self.failed(w, e, false);
        }
    }

    /// Keeps `w` behind what waits, if anything does.
    fn keep_if_others_wait(&self, w: &Write) -> bool {
        let mut q = crate::sync::lock(&self.queue, "pending writes");
        if q.is_empty() {
            return false;
        }
        q.push_back(w.clone());
        self.changed(&q);
        true
    }

    /// Writes what waits, in order, until one fails, for at most `budget` (a long
    /// journal is written over several calls, so that a stop is never held by it).
    /// Returns how many still wait. The journal is replaced once at the end: a write
    /// made and then found in it again after a crash is dropped at the next start
    /// ([`Pending::drop_written`]).
    ///
    /// Not while another process holds the store's write lock: each attempt would
    /// hold the store's one connection for the busy timeout; asked without waiting,
    /// it costs nothing until the lock goes.
    pub fn flush_for(&self, store: &Store, budget: std::time::Duration) -> usize {
        let started = std::time::Instant::now();
        let _draining = crate::sync::lock(&self.draining, "pending drain");
        if self.waiting() > 0 && store.write_lock_held_elsewhere() {
            let mut last = crate::sync::lock(&self.last_error, "pending error");
            if last.is_none() {
                *last = Some("another process holds the database's write lock".into());
            }
            return self.waiting();
        }
        let mut written = 0usize;
        while started.elapsed() < budget {
            // Only the holder of `draining` takes from the front: what it read there
            // stays there until it pops it.
            let Some(w) = crate::sync::lock(&self.queue, "pending writes")
                .front()
                .cloned()
            else {
                break;
            };
            let done = w.apply(store, &self.analyses);
            let mut q = crate::sync::lock(&self.queue, "pending writes");
            match done {
                Ok(()) => {
                    written += 1;
                    q.pop_front();
                    self.counted(&q);
                }
                Err(e) if may_succeed_later(&e) => {
                    drop(q);
                    self.failed(w, &e, true);
                    break;
                }
                Err(e) => {
                    q.pop_front();
                    self.counted(&q);
                    drop(q);
                    self.failed(w, &e, true);
                }
            }
        }
        if written > 0 {
            self.journal(&crate::sync::lock(&self.queue, "pending writes"));
        }
        let left = self.waiting();
        if written > 0 {
            tracing::info!(
                written,
                waiting = left,
                "wrote writes that waited for the results store"
            );
        }
        left
    }

    /// Says why `w` failed; keeps it (at the back when it was not yet kept) when a
    /// later attempt may succeed.
    fn failed(&self, w: Write, e: &StoreError, kept: bool) {
        let why = crate::outcome::sentence(e);
        if !may_succeed_later(e) {
            let why = format!("{} was refused: {why}", w.what());
            tracing::error!(error = %why, "a write the results store refuses is not kept");
            *crate::sync::lock(&self.refused, "refused writes") = Some(why);
            return;
        }
        let mut last = crate::sync::lock(&self.last_error, "pending error");
        if last.as_deref() != Some(why.as_str()) {
            tracing::error!(write = %w.what(), error = %why, "the results store cannot take a write now; it waits and is written again");
        }
        *last = Some(why);
        drop(last);
        if !kept {
            let mut q = crate::sync::lock(&self.queue, "pending writes");
            q.push_back(w);
            self.changed(&q);
        }
    }

    /// [`Pending::flush_for`] with the budget of one retry.
    pub fn flush(&self, store: &Store) -> usize {
        self.flush_for(store, RETRY_EVERY)
    }

    /// After the queue changed (under its lock): the figures and the journal.
    fn changed(&self, q: &VecDeque<Write>) {
        self.counted(q);
        self.journal(q);
    }

    /// After the queue changed (under its lock): the figures.
    fn counted(&self, q: &VecDeque<Write>) {
        let was = self.waiting.swap(q.len(), Ordering::Relaxed);
        if q.is_empty() {
            self.since_ns.store(0, Ordering::Relaxed);
            *crate::sync::lock(&self.last_error, "pending error") = None;
        } else if was == 0 {
            self.since_ns
                .store(crate::clock::now_ns(), Ordering::Relaxed);
        }
    }

    /// Replaces the journal with what waits (removes it when nothing does).
    fn journal(&self, q: &VecDeque<Write>) {
        let Some(path) = &self.journal else { return };
        let done = if q.is_empty() {
            match std::fs::remove_file(path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            }
        } else {
            let mut text = String::new();
            for w in q {
                // A write of strings and integers always serialises.
                text.push_str(&serde_json::to_string(w).unwrap_or_default());
                text.push('\n');
            }
            write_private(path, text.as_bytes())
        };
        if let Err(e) = done {
            tracing::error!(journal = %path.display(), error = %e, waiting = q.len(), "cannot write the journal of unwritten writes; they wait in memory only");
            *crate::sync::lock(&self.last_error, "pending error") = Some(format!(
                "and the journal {} cannot be written: {e}",
                path.display()
            ));
        }
    }

    /// How many writes wait.
    pub fn waiting(&self) -> usize {
        self.waiting.load(Ordering::Relaxed)
    }

    /// What `/healthz` says of the writes: how many wait, since when and why, or the
    /// write refused in this run. Never waits for the store.
    pub fn problem(&self) -> Option<String> {
        let n = self.waiting();
        if n > 0 {
            let since = self.since_ns.load(Ordering::Relaxed);
            let age = crate::clock::now_ns().saturating_sub(since) as f64 / 1e9;
            let why = crate::sync::lock(&self.last_error, "pending error")
                .clone()
                .unwrap_or_else(|| "not yet tried".into());
            return Some(format!(
                "{n} write{} (audit entries, session results) wait{} for the results store, written again every second, for {age:.0} s now: {why}",
                if n == 1 { "" } else { "s" },
                if n == 1 { "s" } else { "" },
            ));
        }
        crate::sync::lock(&self.refused, "refused writes").clone()
    }
}

/// `bytes` into `path` whole: a file of the owner's only (0600), beside it first and
/// renamed over it, so that a crash leaves the old journal or the new, never half.
fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt;
    let tmp = path.with_extension("jsonl.tmp");
    let _ = std::fs::remove_file(&tmp);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests;
