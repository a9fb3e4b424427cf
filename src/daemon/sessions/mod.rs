//! The session manager: starts live sessions, keeps their shared state, persists
//! every session and its result to the store, stops them all on shutdown.
//!
//! The request bodies and their checks are in `request`, the choice of session ids in
//! `ids`. This file stays a little over
//! 600 lines: it is [`App`] and its methods, which share its private state (the entries
//! map, the store, the counters); split further, each half would need the other's
//! internals.

mod ids;
mod request;
mod stream;

use super::metrics::{LiveFigures, Metrics};
use crate::config::Config;
use crate::format::recorder::{Cadence, FlushHandle};
use crate::model::{Axis, ScrewCommand};
use crate::pipeline::live::{self, LiveOptions, SessionState, Shared};
use crate::source::live::{Control, LiveSource};
use crate::source::sim::bounds::Bounds;
use crate::source::sim::{SimConfig, Simulation};
use crate::source::stream::Inlet;
use crate::source::twin::Twin;
use crate::store::{SessionRow, SessionUpdate, Store};
use request::check_source;
pub use request::{
    CreateSession, Kind, PostCommand, SessionError, SimSource, SourceSpec, SAMPLE_RATE_HZ,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};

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

/// The daemon's state.
pub struct App {
    /// Configuration.
    pub config: Config,
    /// Results store.
    pub store: Arc<Store>,
    /// Counters.
    pub metrics: Metrics,
    sessions: Mutex<BTreeMap<String, Arc<Entry>>>,
    /// Flips to true at shutdown (SSE streams end).
    pub shutdown: tokio::sync::watch::Receiver<bool>,
    /// Ids chosen for sessions being created, not yet in the store (see
    /// [`App::claim_id`]).
    claimed: Mutex<BTreeSet<String>>,
    /// Held from the `max_sessions` check until the new session is in `sessions`, so
    /// concurrent requests cannot all pass the check; `true` once `stop_all` began
    /// (a session started after it would never be stopped).
    admission: Mutex<bool>,
    /// The nightly reports (scheduled and on demand), set once at start.
    pub reports: std::sync::OnceLock<crate::nightly::Reports>,
    /// The last error writing to the store (shown on `/healthz`).
    store_fault: Mutex<Option<String>>,
    /// Final figures of ended sessions no longer kept in `sessions` (see
    /// [`KEEP_ENDED`]): `/metrics` counts them on.
    retired: Mutex<LiveFigures>,
    /// Set once `/healthz` has logged the store's problem (logged once, shown always).
    pub store_fault_logged: std::sync::atomic::AtomicBool,
    /// The recordings' session headers read so far (`super::recordings`).
    pub headers: super::recordings::Headers,
}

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
    /// A manager over `store`.
    pub fn new(
        config: Config,
        store: Arc<Store>,
        shutdown: tokio::sync::watch::Receiver<bool>,
    ) -> App {
        App {
            config,
            store,
            metrics: Metrics::default(),
            sessions: Mutex::new(BTreeMap::new()),
            shutdown,
            claimed: Mutex::new(BTreeSet::new()),
            admission: Mutex::new(false),
            reports: std::sync::OnceLock::new(),
            store_fault: Mutex::new(None),
            store_fault_logged: Default::default(),
            retired: Mutex::new(LiveFigures::default()),
            headers: Default::default(),
        }
    }

    fn entries(&self) -> Vec<Arc<Entry>> {
        crate::sync::lock(&self.sessions, "sessions")
            .values()
            .cloned()
            .collect()
    }

    /// A session started by this daemon run.
    pub fn entry(&self, id: &str) -> Option<Arc<Entry>> {
        crate::sync::lock(&self.sessions, "sessions")
            .get(id)
            .cloned()
    }

    fn running(&self) -> usize {
        self.entries()
            .iter()
            .filter(|e| e.shared.snapshot().state == SessionState::Running)
            .count()
    }

    /// Starts a session on the source its request names.
    pub fn create(self: &Arc<Self>, req: CreateSession) -> Result<SessionView, SessionError> {
        let (operator, notes) = req.people()?;
        match &req.source {
            SourceSpec::Sim(src) => {
                let src = src.clone();
                self.create_sim(req, &src, operator, notes)
            }
            SourceSpec::Stream => self.create_stream(req),
        }
    }

    /// Starts a session of the twin.
    fn create_sim(
        self: &Arc<Self>,
        req: CreateSession,
        src: &SimSource,
        operator: Option<String>,
        notes: Option<String>,
    ) -> Result<SessionView, SessionError> {
        let mut config = SimConfig::preset(&src.preset).map_err(|e| {
            SessionError::invalid_field("source.preset", format!("source.preset: {e}"))
        })?;
        check_source(src, &config)?;
        if let Some(s) = src.seed {
            config.seed = s;
        }
        if let Some(r) = src.sample_rate_hz {
            config.daq.sample_rate_hz = r;
        }
        if let Some(a) = src.axis {
            config.program.axis = a;
            config.program.name = format!("{}-{}", config.program.name, a);
        }
        if let Some(h) = src.hold_s {
            config.operator.hold_s = h;
        }
        config.session.operator = operator;
        config.session.notes = notes;
        if let Some(t) = &src.targets_um {
            config.program.targets_um = t.clone();
            config.program.name = "targets".into();
        }
        let admission = self.admit()?;
        let now = crate::clock::now_ns();
        config.session.started_ns = now;
        // Held until the session's row is in the store (or the request is refused).
        let claim = self.claim_id(now, &config.program.name)?;
        let id = claim.id.clone();
        config.session.session_id = id.clone();
        config
            .validate()
            .map_err(|e| SessionError::invalid(format!("source: {e}")))?;
        let axis = config.program.axis;
        let bounds = Bounds::of(&config);
        let sim = match req.kind {
            Kind::Program => Simulation::new(config),
            Kind::Interactive => Simulation::interactive(config),
        }
        .map_err(|e| SessionError::invalid(format!("source: {e}")))?;
        let planned = match req.kind {
            Kind::Program => Some(sim.commands().count() as u64),
            Kind::Interactive => sim
                .session()
                .program
                .as_ref()
                .and_then(|p| p.planned)
                .map(|p| p.commands),
        };
        let start = Start {
            admission,
            claim,
            now,
            planned,
            axis,
            bounds,
        };
        let speed = src.speed;
        self.start(req, start, |_| Ok((Box::new(Twin::new(sim, speed)), None)))
    }

    /// Starts a session whose id is claimed: its row, its thread (on the source
    /// `source` makes from the recording's name), its entry and its finisher.
    fn start(
        self: &Arc<Self>,
        req: CreateSession,
        start: Start<'_>,
        source: impl FnOnce(&str) -> std::io::Result<(Box<dyn LiveSource>, Option<Arc<Inlet>>)>,
    ) -> Result<SessionView, SessionError> {
        let Start {
            admission,
            claim,
            now,
            planned,
            axis,
            bounds,
        } = start;
        let mut inlet = None;
        let id = claim.id.clone();
        let recording = req.record.then(|| format!("{id}.mcap"));
        let record_path = recording
            .as_ref()
            .map(|r| self.config.daemon.recordings_dir.join(r));
        let shared = Shared::new(planned);
        // The Foxglove live view taps every message the session records.
        let fox_tap = match self.metrics.foxglove.get().map(|f| f.open(&id)) {
            Some(Ok(tap)) => {
                let _ = shared.tap.set(tap.clone());
                Some(tap)
            }
            Some(Err(err)) => {
                tracing::warn!(session = %id, error = %crate::outcome::sentence(&*err), "foxglove: this session is not published");
                None
            }
            None => None,
        };
        shared.set_preview_hz(self.config.console.preview_hz);
        let source_json = req.source.shown().to_string();
        // Checked in `create` already; this only takes the trimmed values.
        let (operator, notes) = req.people()?;
        self.store
            .insert_session(&SessionRow {
                id: id.clone(),
                kind: req.kind.as_str().into(),
                state: SessionState::Running.as_str().into(),
                source_json,
                record: req.record,
                recording: recording.clone(),
                created_ns: now,
                updated_ns: now,
                report_json: None,
                error: None,
                operator: operator.clone(),
                notes: notes.clone(),
            })
            .map_err(|e| SessionError::Internal(e.to_string()))?;
        drop(claim); // the store holds the id now
        let name = record_path
            .as_ref()
            .map_or_else(|| id.clone(), |p| p.display().to_string());
        let flush_interval =
            std::time::Duration::from_secs_f64(self.config.daemon.flush_interval_s);
        let handle = match source(&name).and_then(|(source, i)| {
            inlet = i;
            live::spawn(
                name,
                source,
                LiveOptions {
                    record: record_path,
                    capture: self.config.capture.clone(),
                    recorder: crate::format::RecorderConfig {
                        // The daemon keeps the cadence, on tokio's clock (`flush_cadence`).
                        cadence: Cadence::Driven,
                        ..Default::default()
                    },
                },
                shared.clone(),
            )
            .map_err(std::io::Error::other)
        }) {
            Ok(h) => h,
            Err(err) => {
                // The row says running: say why it is not.
                let error = crate::outcome::sentence(&err);
                let _ = self.store.update_session(&SessionUpdate {
                    id: id.clone(),
                    state: SessionState::Failed.as_str().into(),
                    updated_ns: crate::clock::now_ns(),
                    recording: None,
                    report_json: None,
                    error: Some(error.clone()),
                });
                return Err(SessionError::Internal(error));
            }
        };
        let (done_tx, done_rx) = tokio::sync::watch::channel(false);
        let entry = Arc::new(Entry {
            id: id.clone(),
            kind: req.kind,
            source: req.source,
            record: req.record,
            recording,
            created_ns: now,
            operator,
            notes,
            axis,
            bounds,
            shared,
            flush: handle.flush.clone(),
            control: handle.control.clone(),
            done: done_rx.clone(),
            stream: inlet,
        });
        crate::sync::lock(&self.sessions, "sessions").insert(id.clone(), entry.clone());
        drop(admission);
        if let Some(flush) = handle.flush {
            tokio::spawn(flush_cadence(flush, flush_interval, done_rx));
        }
        // The finisher: when the session's thread ends, persist its result.
        let app = self.clone();
        let thread = handle.thread;
        tokio::spawn(async move {
            let res = tokio::task::spawn_blocking(move || thread.join()).await;
            if let Some(tap) = fox_tap {
                tap.end();
            }
            let res = match res {
                Ok(Ok(r)) => r,
                _ => live::LiveResult {
                    state: SessionState::Failed,
                    report: None,
                    recording: None,
                    error: Some("the session thread panicked".into()),
                },
            };
            let e2 = entry.clone();
            let app2 = app.clone();
            let _ = tokio::task::spawn_blocking(move || app2.persist(&e2, &res)).await;
            let _ = done_tx.send(true);
            app.retire_ended();
        });
        let entry = self
            .entry(&id)
            .ok_or_else(|| SessionError::Internal("the session vanished".into()))?;
        Ok(self.view_entry(&entry))
    }

    /// The admission guard, once the daemon may start one more session: 409 when it is
    /// shutting down or `max_sessions` run.
    fn admit(&self) -> Result<std::sync::MutexGuard<'_, bool>, SessionError> {
        let admission = crate::sync::lock(&self.admission, "admission");
        if *admission {
            return Err(SessionError::Conflict(
                "the daemon is shutting down; it starts no more sessions".into(),
            ));
        }
        if self.running() >= self.config.daemon.max_sessions {
            return Err(SessionError::Conflict(format!(
                "{} sessions are running (daemon.max_sessions); stop one first",
                self.config.daemon.max_sessions
            )));
        }
        Ok(admission)
    }

    fn persist(&self, e: &Entry, res: &live::LiveResult) {
        // Samples, points and drops are not added here: `live_figures` sums every
        // session of this run (ended ones keep their final figures), so the counters
        // never dip between the session's end and this call.
        let snap = e.shared.snapshot();
        let m = &self.metrics;
        m.recorder_bytes
            .fetch_add(snap.recorder_bytes, Ordering::Relaxed);
        let report_json = res
            .report
            .as_ref()
            .and_then(|r| serde_json::to_string(r).ok());
        let now = crate::clock::now_ns();
        if let Err(err) = self.store.update_session(&SessionUpdate {
            id: e.id.clone(),
            state: res.state.as_str().into(),
            updated_ns: now,
            recording: None,
            report_json,
            error: res.error.clone(),
        }) {
            tracing::error!(session = %e.id, error = %err, "cannot store the session's result; its recording is kept");
            self.store_failed(format!("storing session {}: {err}", e.id));
        }
        if let Some(name) = &e.recording {
            let path = self.config.daemon.recordings_dir.join(name);
            if let Err(err) = super::recover::analyze_into_store(
                &self.store,
                &self.config.capture,
                &path,
                name,
                now,
                false,
            ) {
                tracing::error!(session = %e.id, error = %err, "cannot analyze the session's recording");
            }
        }
    }

    /// The JSON view of a live entry.
    pub fn view_entry(&self, e: &Entry) -> SessionView {
        let snap = e.shared.snapshot();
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

    /// A session of this daemon run: 404 for an unknown id, 409 for one that only the
    /// store knows (it ran in an earlier daemon run).
    fn live_entry(&self, id: &str) -> Result<Arc<Entry>, SessionError> {
        self.entry(id)
            .ok_or_else(|| match self.store.get_session(id) {
                Ok(Some(_)) => SessionError::Conflict(format!("session {id:?} is not running")),
                _ => SessionError::NotFound(format!("no session {id:?}")),
            })
    }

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
        *crate::sync::lock(&self.admission, "admission") = true;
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

    fn store_failed(&self, what: String) {
        *crate::sync::lock(&self.store_fault, "store fault") = Some(what);
    }

    /// `None` when the store is usable, else what is wrong with it (a failed write of
    /// this run, or the file deleted or replaced under the daemon).
    pub fn store_problem(&self) -> Option<String> {
        let fault = crate::sync::lock(&self.store_fault, "store fault").clone();
        match (self.store.health(), fault) {
            (Ok(()), None) => None,
            (Err(e), _) => Some(e.to_string()),
            (Ok(()), Some(f)) => Some(format!("a write to the results database failed: {f}")),
        }
    }

    /// Sessions of this run whose result is not yet persisted (still running or
    /// finalizing), by id. Never blocks: a busy lock gives an empty list.
    pub fn unfinished(&self) -> Vec<String> {
        match crate::sync::try_lock(&self.sessions, "sessions") {
            Some(m) => m
                .values()
                .filter(|e| !*e.done.borrow())
                .map(|e| e.id.clone())
                .collect(),
            None => Vec::new(),
        }
    }

    /// Keeps at most [`KEEP_ENDED`] ended sessions in memory: older ones (by start) are
    /// dropped from `sessions`, their final figures added to `retired`. A daemon left
    /// running for months would otherwise keep every session's event buffer. Their
    /// results stay in the store (`GET /api/v1/sessions/{id}` serves them from there).
    fn retire_ended(&self) {
        let mut m = crate::sync::lock(&self.sessions, "sessions");
        let mut ended: Vec<(u64, String)> = m
            .values()
            .filter(|e| *e.done.borrow())
            .map(|e| (e.created_ns, e.id.clone()))
            .collect();
        if ended.len() <= KEEP_ENDED {
            return;
        }
        ended.sort();
        let mut r = crate::sync::lock(&self.retired, "retired");
        for (_, id) in &ended[..ended.len() - KEEP_ENDED] {
            if let Some(e) = m.remove(id) {
                e.add_figures(&mut r);
            }
        }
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
            let m = crate::sync::lock(&self.sessions, "sessions");
            let r = crate::sync::lock(&self.retired, "retired");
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

/// Ended sessions kept in memory (live view, events replay of their end); older ones
/// are served from the store.
pub const KEEP_ENDED: usize = 64;

/// The flush cadence of one session's recording, on tokio's clock: a chunk close is
/// asked for every `interval` from the session's start until it ends (the recorder
/// skips a close with nothing new). A tick that comes late (a busy runtime) is not
/// made up in a burst: the next is one interval after it.
pub async fn flush_cadence(
    flush: FlushHandle,
    interval: std::time::Duration,
    mut done: tokio::sync::watch::Receiver<bool>,
) {
    let start = tokio::time::Instant::now() + interval;
    let mut tick = tokio::time::interval_at(start, interval);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = tick.tick() => {
                if !flush.request() {
                    return;
                }
            }
            _ = done.wait_for(|d| *d) => return,
        }
    }
}

/// What [`App::start`] needs of a session being created: the admission guard and the
/// claimed id (both held until the session is in the map and the store), its start
/// time, planned points, axis and bounds.
struct Start<'a> {
    admission: std::sync::MutexGuard<'a, bool>,
    claim: ids::IdClaim<'a>,
    now: u64,
    planned: Option<u64>,
    axis: Axis,
    bounds: Bounds,
}
