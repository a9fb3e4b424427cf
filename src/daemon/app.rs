//! The daemon's whole state, [`App`]: its configuration, the store, the counters, the
//! Foxglove live view, the nightly reports and the session table, shared by every
//! handler and task of the server behind one `Arc`.
//!
//! What the state is for lives with its subject: the sessions' lifecycle in
//! `super::sessions` (its methods on `App`), the routes in `super::api`. This room holds
//! the state itself, its constructor and the store's health, which no one subject owns.

use super::foxglove::Foxglove;
use super::metrics::Metrics;
use crate::config::Config;
use crate::store::Store;
use std::sync::{Arc, OnceLock};

/// The daemon's state.
pub struct App {
    /// Configuration.
    pub config: Config,
    /// Results store.
    pub store: Arc<Store>,
    /// Counters.
    pub metrics: Metrics,
    /// The Foxglove live view, when on (set once at start): sessions open their taps on
    /// it, and `/metrics` shows its figures.
    pub foxglove: OnceLock<Arc<Foxglove>>,
    /// The sessions of this run, and what creating one holds (`super::sessions`).
    pub(super) sessions: super::sessions::Table,
    /// Flips to true at shutdown (SSE streams end).
    pub shutdown: tokio::sync::watch::Receiver<bool>,
    /// The nightly reports (scheduled and on demand), set once at start.
    pub reports: OnceLock<crate::nightly::Reports>,
    /// Set once `/healthz` has logged the store's problem (logged once, shown always).
    pub store_fault_logged: std::sync::atomic::AtomicBool,
    /// The recordings' session headers read so far (`super::recordings`).
    pub headers: super::recordings::Headers,
    /// The forwarder to the central store, when `[store] url` names one (set once at
    /// start).
    pub forward: OnceLock<crate::store::forward::Forwarder>,
    /// The uploader to the archive, when `[archive] url` names one (set once at start).
    pub archive: OnceLock<crate::archive::upload::Uploader>,
    /// The lab's asset register, when `[assets] file` names one (read at start).
    pub assets: Option<crate::assets::Assets>,
    /// The writes made after an answer that wait for the store (`super::pending`):
    /// every such write goes through it.
    pub pending: super::pending::Pending,
    /// The event streams open now (at most [`App::max_event_streams`]).
    pub event_streams: std::sync::atomic::AtomicUsize,
}

/// Where the station's recordings stand with the archive, as `/healthz` and `/metrics`
/// show it.
#[derive(Debug, Clone, PartialEq)]
pub struct ArchiveFigures {
    /// The uploader's own account (target, last error, counts).
    pub status: crate::archive::upload::UploadStatus,
    /// The uploads pending (`None`: the queue could not be read).
    pub backlog: Option<crate::store::Backlog>,
    /// The oldest pending upload's age, s (0 when none is pending).
    pub oldest_age_s: f64,
}

/// Where the station's results stand with the central store, as `/healthz` and
/// `/metrics` show it.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralFigures {
    /// The forwarder's own account (target, connection, last error, counts).
    pub status: crate::store::forward::ForwardStatus,
    /// What waits in the outbox (`None`: the outbox could not be read).
    pub backlog: Option<crate::store::Backlog>,
    /// The oldest waiting entry's age, s (0 when none waits).
    pub oldest_age_s: f64,
}

impl App {
    /// A manager over `store`.
    pub fn new(
        config: Config,
        store: Arc<Store>,
        shutdown: tokio::sync::watch::Receiver<bool>,
        assets: Option<crate::assets::Assets>,
        pending: super::pending::Pending,
    ) -> App {
        App {
            config,
            store,
            metrics: Metrics::default(),
            foxglove: OnceLock::new(),
            sessions: Default::default(),
            shutdown,
            reports: OnceLock::new(),
            store_fault_logged: Default::default(),
            headers: Default::default(),
            forward: OnceLock::new(),
            archive: OnceLock::new(),
            assets,
            pending,
            event_streams: Default::default(),
        }
    }

    /// The most event streams open at once: half of `daemon.max_connections`, so that
    /// viewers who never close theirs leave the other half to every other request.
    pub fn max_event_streams(&self) -> usize {
        self.config.daemon.max_connections / 2
    }

    /// How the daemon finishes a report it serves: the embedded stage description and
    /// instrument figures, and the asset register when there is one.
    pub fn finishing(&self) -> Result<crate::run::Finishing, crate::run::FinishingError> {
        Ok(crate::run::Finishing::load(None, None)?.with_assets(self.assets.clone()))
    }

    /// The central store's figures, when the station forwards to one. Reads the outbox
    /// (call it from the blocking pool) and the wall clock for the oldest entry's age.
    pub fn central_figures(&self) -> Option<CentralFigures> {
        let (status, backlog) = self
            .forward
            .get()?
            .status_with(|| self.store.backlog().ok());
        let oldest_age_s = oldest_age_s(backlog);
        Some(CentralFigures {
            status,
            backlog,
            oldest_age_s,
        })
    }

    /// The archive's figures, when the station uploads to one. Reads the upload queue
    /// (call it from the blocking pool).
    pub fn archive_figures(&self) -> Option<ArchiveFigures> {
        let (status, backlog) = self
            .archive
            .get()?
            .status_with(|| self.store.upload_backlog().ok());
        let oldest_age_s = oldest_age_s(backlog);
        Some(ArchiveFigures {
            status,
            backlog,
            oldest_age_s,
        })
    }

    /// `None` when the store is usable, else what is wrong with it: writes waiting for
    /// it or refused by it in this run (`super::pending`), or the file deleted or
    /// replaced under the daemon. Never waits for the store's lock.
    pub fn store_problem(&self) -> Option<String> {
        match self.store.health() {
            Err(e) => Some(e.to_string()),
            Ok(()) => self.pending.problem(),
        }
    }

    /// Writes `w`, or keeps it until the store takes it (`super::pending`). Blocks
    /// while the store waits for its lock: call it from the blocking pool.
    pub fn write_or_wait(&self, w: super::pending::Write) {
        self.pending.write(&self.store, w);
    }
}

/// The age of a backlog's oldest entry by the wall clock, s (0 when none waits).
fn oldest_age_s(backlog: Option<crate::store::Backlog>) -> f64 {
    backlog.and_then(|b| b.oldest_ns).map_or(0.0, |o| {
        crate::clock::now_ns().saturating_sub(o) as f64 / 1e9
    })
}
