//! A request becomes a running session: the twin's configuration from the request
//! ([`App::create`]), the admission (`max_sessions`, no start once the shutdown began),
//! then one start for every source ([`App::start`]): the session's row in the store,
//! its thread, its entry in the table, its flush cadence and the finisher that
//! persists its result when the thread ends.

use super::request::check_source;
use super::{App, CreateSession, Entry, Kind, SessionError, SessionView, SimSource, SourceSpec};
use crate::format::recorder::{Cadence, FlushHandle};
use crate::model::Axis;
use crate::pipeline::live::{self, LiveOptions, SessionState, Shared};
use crate::source::live::LiveSource;
use crate::source::sim::bounds::Bounds;
use crate::source::sim::{SimConfig, Simulation};
use crate::source::stream::Inlet;
use crate::source::twin::Twin;
use crate::store::{SessionRow, SessionUpdate};
use std::sync::Arc;

impl App {
    /// Starts a session on the source its request names.
    pub fn create(self: &Arc<Self>, req: CreateSession) -> Result<SessionView, SessionError> {
        let (operator, notes) = req.people()?;
        match &req.source {
            SourceSpec::Sim(src) => {
                let src = src.clone();
                self.create_sim(req, &src, operator, notes)
            }
            SourceSpec::Stream(src) => {
                let src = src.clone();
                self.create_stream(req, src)
            }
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
        self.name_set_up(src, &mut config)?;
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
    pub(super) fn start(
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
        let fox_tap = match self.foxglove.get().map(|f| f.open(&id)) {
            Some(Ok(tap)) => {
                let _ = shared.tap.set(tap.clone());
                Some(tap)
            }
            Some(Err(err)) => {
                tracing::warn!(session = %id, error = %crate::outcome::sentence(&err), "foxglove: this session is not published");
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
            .map_err(|e| {
                if e.is_busy() {
                    SessionError::Unavailable(format!(
                        "the session cannot be started now: {} (try again once it goes)",
                        crate::outcome::sentence(&e)
                    ))
                } else {
                    SessionError::Internal(e.to_string())
                }
            })?;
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
                self.write_or_wait(crate::daemon::pending::Write::session(&SessionUpdate {
                    id: id.clone(),
                    state: SessionState::Failed.as_str().into(),
                    updated_ns: crate::clock::now_ns(),
                    recording: None,
                    report_json: None,
                    error: Some(error.clone()),
                }));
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
        crate::sync::lock(&self.sessions.by_id, "sessions").insert(id.clone(), entry.clone());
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
    pub(super) fn admit(&self) -> Result<std::sync::MutexGuard<'_, bool>, SessionError> {
        let admission = crate::sync::lock(&self.sessions.admission, "admission");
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
}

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
pub(super) struct Start<'a> {
    pub(super) admission: std::sync::MutexGuard<'a, bool>,
    pub(super) claim: super::ids::IdClaim<'a>,
    pub(super) now: u64,
    pub(super) planned: Option<u64>,
    pub(super) axis: Axis,
    pub(super) bounds: Bounds,
}
