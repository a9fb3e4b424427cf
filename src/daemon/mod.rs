//! The daemon (`stagecal serve`): the HTTP API under `/api/v1`, the session manager,
//! metrics, crash recovery at start and graceful shutdown.
//!
//! It owns the network and the process lifecycle; numbers come from the same pipeline
//! as `replay` and `acquire` (`pipeline::live`, `pipeline::replay`), results go to the
//! store.

pub mod api;
pub mod app;
pub mod body;
pub mod console;
pub mod error;
pub mod foxglove;
pub mod guard;
pub mod http;
pub mod metrics;
pub mod pending;
pub mod recordings;
pub mod recover;
pub mod reports;
pub mod sessions;
pub mod stream;
pub mod tls;

use crate::config::Config;
use crate::store::Store;
pub use error::DaemonError;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

/// Resolves on SIGINT, SIGTERM or SIGHUP: the three ways a daemon is told to stop
/// (Ctrl-C, a service manager, the terminal it ran in closing), each the same graceful
/// stop.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let unix = |kind: tokio::signal::unix::SignalKind| async move {
        match tokio::signal::unix::signal(kind) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(unix)]
    let (term, hup) = (
        unix(tokio::signal::unix::SignalKind::terminate()),
        unix(tokio::signal::unix::SignalKind::hangup()),
    );
    #[cfg(not(unix))]
    let (term, hup) = (std::future::pending::<()>(), std::future::pending::<()>());
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
        _ = hup => {}
    }
}

/// A running server: its address and a way to stop it (for tests and `serve`).
pub struct Server {
    /// The bound address (port 0 resolved).
    pub addr: SocketAddr,
    /// The Foxglove live view's address (port 0 resolved), when it is on.
    pub foxglove: Option<SocketAddr>,
    /// The application state.
    pub app: Arc<app::App>,
    shutdown: tokio::sync::watch::Sender<bool>,
    http: http::Http,
    /// The holds on the data and recordings directories, for the server's lifetime.
    _owner: crate::datadir::DirLocks,
}

impl Server {
    /// Binds its listen addresses, takes its directories ([`crate::datadir::DirLocks`]:
    /// refused while another process owns either), opens the store, recovers
    /// interrupted recordings and starts serving: a start refused changes no file. The Foxglove live view only with `[foxglove] enabled = true`
    /// (see [`foxglove::Start::explicit`]; `serve` also starts its loopback default).
    pub async fn start(config: Config, bind: SocketAddr) -> Result<Server, DaemonError> {
        let fox = foxglove::Start::explicit(&config.foxglove)?;
        Server::start_with(config, bind, fox).await
    }

    /// [`Server::start`], with the Foxglove live view as `fox` says.
    pub async fn start_with(
        config: Config,
        bind: SocketAddr,
        fox: foxglove::Start,
    ) -> Result<Server, DaemonError> {
        // Everything that can refuse the start comes before anything that changes a
        // file: the listen addresses first (a busy port creates no lock file and
        // rewrites no recording), then the directories' locks, and only then the
        // store and the recovery of interrupted recordings.
        let listener = tokio::net::TcpListener::bind(bind)
            .await
            .map_err(|e| crate::outcome::Unusable::new(format!("cannot listen on {bind}"), e))?;
        let addr = listener.local_addr()?;
        let fox = match fox {
            foxglove::Start::Off => None,
            foxglove::Start::Required(at) => Some(foxglove::Foxglove::start(at).await?),
            foxglove::Start::BestEffort(at) => match foxglove::Foxglove::start(at).await {
                Ok(f) => Some(f),
                Err(e) => {
                    tracing::warn!(error = %crate::outcome::sentence(&e), "the Foxglove live view is off (set [foxglove] bind to a free port, or enabled = false)");
                    None
                }
            },
        };
        let started = async {
            let owner = crate::datadir::DirLocks::for_daemon(
                &config.daemon.data_dir,
                &config.daemon.recordings_dir,
            )?;
            match Server::prepare(&config).await {
                Ok(prepared) => Ok((owner, prepared)),
                Err(e) => {
                    // The directories and lock files this start made go with it.
                    owner.undo();
                    Err(e)
                }
            }
        };
        let (owner, (store, pending)) = match started.await {
            Ok(v) => v,
            Err(e) => {
                // The live view's port is let go with the start refused.
                if let Some(f) = &fox {
                    f.stop(Duration::from_secs(1)).await;
                }
                return Err(e);
            }
        };
        let (shutdown, shutdown_rx) = tokio::sync::watch::channel(false);
        let assets = match &config.assets.file {
            Some(p) => Some(crate::run::inputs::assets(p).map_err(|e| {
                crate::outcome::Unusable::new(format!("[assets] file {}", p.display()), e)
            })?),
            None => None,
        };
        let tls = match (&config.daemon.tls_cert, &config.daemon.tls_key) {
            (Some(cert), Some(key)) => Some(tls::acceptor(cert, key)?),
            _ => None,
        };
        let app = Arc::new(app::App::new(
            config,
            store,
            shutdown_rx.clone(),
            assets,
            pending,
        ));
        tokio::spawn(write_what_waits(app.clone(), shutdown_rx.clone()));
        if let crate::store::StoreTarget::Postgres(url) = app.config.store.target()? {
            if let Some(station) = app.store.station().cloned() {
                let f = crate::store::forward::Forwarder::start(
                    app.store.clone(),
                    url,
                    station.clone(),
                )
                .map_err(DaemonError::Forward)?;
                tracing::info!(target = %f.status().target, %station, "forwarding results to the central store");
                let _ = app.forward.set(f);
            }
        }
        if let Some(url) = app.config.archive.target()? {
            if let Some(station) = app.store.station().cloned() {
                let plan = crate::archive::upload::Plan {
                    url,
                    station,
                    recordings_dir: app.config.daemon.recordings_dir.clone(),
                    keep_local: app.config.archive.keep_local(),
                };
                let store = app.store.clone();
                // A recording without a run (there before the archive was set, or its
                // session failed) is analysed as its recordings route would, so that
                // its report goes beside it.
                let (for_reports, capture, dir) = (
                    app.store.clone(),
                    app.config.capture.clone(),
                    app.config.daemon.recordings_dir.clone(),
                );
                let report_of: crate::archive::upload::ReportOf = Box::new(move |name| {
                    recover::analyze_into_store(
                        &for_reports,
                        &capture,
                        &dir.join(name),
                        name,
                        crate::clock::now_ns(),
                        false,
                    )
                    .ok()
                    .flatten()
                    .map(|row| row.report_json)
                });
                let u = tokio::task::spawn_blocking(move || {
                    crate::archive::upload::Uploader::start(store, plan, report_of)
                })
                .await??;
                tracing::info!(archive = %u.status().target, "uploading finished recordings to the archive");
                let _ = app.archive.set(u);
            }
        }
        // Nightly reports: the schedule and `POST /api/v1/reports` share one lock, so two
        // never run at once.
        let maker = app.clone();
        let reports = crate::nightly::Reports::new(
            app.config.nightly.clone(),
            chrono::Local::now,
            move |job: crate::nightly::scheduler::Job| {
                let app = maker.clone();
                async move {
                    let o = nightly_options(job.period, &app.config);
                    tokio::task::spawn_blocking(move || {
                        crate::nightly::generate(&o, Some(&*app.store), &chrono::Local::now())
                    })
                    .await?
                    .map_err(Into::into)
                }
            },
        );
        let _ = app.reports.set(reports.clone());
        let mut nightly_stop = shutdown_rx.clone();
        tokio::spawn(crate::nightly::run_scheduler(reports, async move {
            let _ = nightly_stop.wait_for(|v| *v).await;
        }));
        let guard =
            guard::Guard::new(&app.config.daemon.allowed_hosts, addr).with_tls(tls.is_some());
        let router = api::router(app.clone(), guard);
        let d = &app.config.daemon;
        let limits = http::Limits {
            max_connections: d.max_connections,
            header_timeout: Duration::from_secs_f64(d.request_timeout_s),
        };
        let http = http::Http::start(listener, router, limits, shutdown_rx, tls);
        tracing::info!(%addr, "stagecal serve listening");
        let fox_addr = fox.map(|f| {
            let at = f.addr();
            let _ = app.foxglove.set(f);
            tracing::info!(addr = %at, "foxglove live view listening");
            at
        });
        Ok(Server {
            addr,
            foxglove: fox_addr,
            app,
            shutdown,
            http,
            _owner: owner,
        })
    }

    /// Opens the store and recovers the interrupted recordings, once the directories
    /// are held.
    async fn prepare(config: &Config) -> Result<(Arc<Store>, pending::Pending), DaemonError> {
        let station = config.station.resolve()?;
        let forward = config.store.target()? != crate::store::StoreTarget::Local;
        let store = Arc::new(Store::open_for(&config.daemon.data_dir, station, forward)?);
        // What the last run could not write goes first: its session results before
        // the recovery reads which sessions still say `running`.
        let analyses = pending::Analyses {
            capture: config.capture.clone(),
            recordings_dir: config.daemon.recordings_dir.clone(),
        };
        let pending = pending::Pending::load(&config.daemon.data_dir, analyses)?;
        let pending = {
            let store = store.clone();
            tokio::task::spawn_blocking(move || {
                // What the last run wrote before it stopped and before its journal
                // said so; then a second of the rest before the recovery; the rest
                // are written by the retries while the daemon serves (`/healthz` says
                // how many wait).
                match pending.drop_written(&store) {
                    Ok(0) => {}
                    Ok(n) => tracing::info!(written = n, "the journal's first writes were made before the last stop"),
                    Err(e) => tracing::warn!(error = %crate::outcome::sentence(&e), "cannot read the audit log to drop the journal's writes already made"),
                }
                let left = pending.flush(&store);
                if left > 0 {
                    tracing::warn!(
                        waiting = left,
                        "writes the last run could not make are still being written"
                    );
                }
                pending
            })
            .await?
        };
        let recovered = {
            let (store, config) = (store.clone(), config.clone());
            tokio::task::spawn_blocking(move || recover::at_start(&config, &store)).await??
        };
        for r in &recovered {
            tracing::warn!(recording = %r, "recovered an interrupted recording");
        }
        Ok((store, pending))
    }

    /// Stops every session (finalizing recordings), then the server, within the
    /// configured timeout. Returns how many sessions were stopped.
    ///
    /// What cannot finish by the deadline is abandoned: a session still finalizing
    /// keeps its recording recoverable to its last flush (the next start recovers it),
    /// and connections still open are closed. The log names each.
    pub async fn shutdown(self) -> Result<usize, DaemonError> {
        let timeout = Duration::from_secs_f64(self.app.config.daemon.shutdown_timeout_s);
        self.shutdown_within(timeout).await
    }

    /// [`Server::shutdown`] within `timeout`.
    pub async fn shutdown_within(mut self, timeout: Duration) -> Result<usize, DaemonError> {
        // One deadline for both steps, so the whole shutdown stays within the timeout.
        let deadline = tokio::time::Instant::now() + timeout;
        let app = self.app.clone();
        let stopped = match tokio::time::timeout_at(deadline, app.stop_all()).await {
            Ok(n) => n,
            Err(_) => {
                let left = app.unfinished();
                tracing::error!(
                    ?timeout,
                    sessions = ?left,
                    "sessions did not finalize within the shutdown timeout; their recordings are left to be recovered at the next start"
                );
                0
            }
        };
        // The sessions' last messages are with their Foxglove publishers: its clients
        // are disconnected after them.
        if let Some(f) = app.foxglove.get() {
            let left = deadline.saturating_duration_since(tokio::time::Instant::now());
            f.stop(left.min(Duration::from_secs(1))).await;
        }
        // Then the listener closes and the connections finish (event streams end after
        // their sessions' last `state` event).
        let _ = self.shutdown.send(true);
        if !self.http.finish(deadline).await {
            tracing::warn!("connections still open at the shutdown timeout were closed");
        }
        // What waits for the store, once more: what still cannot be written stays in
        // the journal for the next start.
        let a = app.clone();
        let budget = deadline
            .saturating_duration_since(tokio::time::Instant::now())
            .min(Duration::from_secs(2));
        let left = tokio::task::spawn_blocking(move || a.pending.flush_for(&a.store, budget))
            .await
            .unwrap_or(0);
        if left > 0 {
            tracing::error!(waiting = left, journal = %app.config.daemon.data_dir.join(pending::JOURNAL).display(), "writes still wait for the results store at shutdown; the next start writes them");
        }
        // The store's rows into its database file, so that the file alone (a copy
        // made with the daemon stopped) holds them, not only the file and its WAL.
        if app.store.write_lock_held_elsewhere() {
            tracing::warn!("another process holds the store's write lock: its WAL is written into the database at the next open");
        } else if let Err(e) = app.store.checkpoint() {
            tracing::warn!(error = %crate::outcome::sentence(&e), "the store's WAL could not be written into its database at shutdown; the next open does it");
        }
        Ok(stopped)
    }
}

/// Writes what waits for the store every [`pending::RETRY_EVERY`], on the blocking
/// pool, until shutdown (which writes it once more).
async fn write_what_waits(app: Arc<app::App>, mut shutdown: tokio::sync::watch::Receiver<bool>) {
    let mut every = tokio::time::interval(pending::RETRY_EVERY);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = every.tick() => {}
            _ = shutdown.wait_for(|v| *v) => return,
        }
        if app.pending.waiting() > 0 {
            let a = app.clone();
            let _ = tokio::task::spawn_blocking(move || a.pending.flush(&a.store)).await;
        }
    }
}

/// A server dropped without [`Server::shutdown`] (a test that failed part way, a
/// program that returned early) still ends: its sessions are asked to stop and its
/// listener to close, without waiting. Otherwise a running session's thread, joined on
/// the runtime's blocking pool, kept the runtime's own drop waiting for ever.
impl Drop for Server {
    fn drop(&mut self) {
        self.app.request_stop_all();
        let _ = self.shutdown.send(true);
    }
}

/// `stagecal serve`: runs until SIGINT, SIGTERM or SIGHUP.
///
/// The signal is watched on a thread of its own, outside the runtime that serves, so
/// that it is seen even if every worker were busy. After the first signal the graceful
/// shutdown gets `shutdown_timeout_s` less a small margin; at `shutdown_timeout_s` the
/// watchdog ends the process whatever is still running (naming the sessions left to be
/// recovered), and a second signal ends it at once.
///
/// Its own two lines go to stdout, stderr being the log's: `listening on http://ADDR`,
/// and at the end how many sessions it stopped and the time from the signal to the exit
/// (what the user waited).
pub fn serve(
    config: Config,
    bind: Option<SocketAddr>,
    foxglove: Option<SocketAddr>,
) -> Result<(), DaemonError> {
    let timeout = Duration::from_secs_f64(config.daemon.shutdown_timeout_s);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let signalled = Arc::new(tokio::sync::Notify::new());
    let signal_at: Arc<std::sync::OnceLock<std::time::Instant>> = Default::default();
    let app_slot: Arc<std::sync::OnceLock<Arc<app::App>>> = Default::default();
    watchdog(
        timeout,
        signalled.clone(),
        signal_at.clone(),
        app_slot.clone(),
    )?;
    let result = rt.block_on(async move {
        let bind = match bind {
            Some(b) => b,
            None => config
                .daemon
                .bind
                .parse()
                .map_err(|source| DaemonError::Address {
                    key: "daemon.bind",
                    value: config.daemon.bind.clone(),
                    source,
                })?,
        };
        let fox = foxglove::Start::resolve(&config.foxglove, foxglove)?;
        let server = Server::start_with(config, bind, fox).await?;
        let _ = app_slot.set(server.app.clone());
        // The daemon's own output, on stdout: stderr is the log's (JSON lines only with
        // `--log-format json`). A stdout that cannot be written does not stop the
        // daemon (it serves its clients all the same): `main` reports it at the exit.
        let scheme = if server.app.config.daemon.tls_cert.is_some() {
            "https"
        } else {
            "http"
        };
        let _ = crate::outln!("stagecal serve: listening on {scheme}://{}", server.addr);
        if let Some(at) = server.foxglove {
            let _ = crate::outln!("stagecal serve: foxglove live view on ws://{at}");
        }
        signalled.notified().await;
        server.shutdown_within(graceful_part(timeout)).await
    });
    // Dropping the runtime would wait without limit for blocking tasks (the finisher
    // joining a session thread that missed the shutdown timeout): exit instead; an
    // unfinished recording is recovered at the next start.
    rt.shutdown_background();
    let n = result?;
    // What the user waited: from the signal to here, just before the process exits.
    let waited = signal_at.get().map_or(0.0, |t| t.elapsed().as_secs_f64());
    let _ = crate::outln!(
        "stagecal serve: stopped {n} running session(s) and shut down in {waited:.2} s"
    );
    Ok(())
}

/// The part of the shutdown timeout the graceful shutdown may use: the rest is the
/// watchdog's margin to exit within the timeout.
fn graceful_part(timeout: Duration) -> Duration {
    timeout.saturating_sub((timeout / 10).min(Duration::from_millis(500)))
}

/// Starts the signal thread: the first SIGINT, SIGTERM or SIGHUP wakes `signalled` and arms the
/// deadline; a second signal, or the deadline, ends the process.
fn watchdog(
    timeout: Duration,
    signalled: Arc<tokio::sync::Notify>,
    signal_at: Arc<std::sync::OnceLock<std::time::Instant>>,
    app: Arc<std::sync::OnceLock<Arc<app::App>>>,
) -> Result<(), DaemonError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    std::thread::Builder::new()
        .name("stagecal-signals".into())
        .spawn(move || {
            rt.block_on(async move {
                shutdown_signal().await;
                let _ = signal_at.set(std::time::Instant::now());
                signalled.notify_one();
                let deadline = tokio::time::Instant::now() + timeout;
                tokio::select! {
                    _ = tokio::time::sleep_until(deadline) => {
                        let left = app.get().map(|a| a.unfinished()).unwrap_or_default();
                        crate::outcome::say(
                            tracing::Level::ERROR,
                            &format!(
                                "stagecal serve: not shut down within shutdown_timeout_s ({:.1} s); exiting (sessions left to recover at the next start: {})",
                                timeout.as_secs_f64(),
                                if left.is_empty() { "none".to_string() } else { left.join(", ") }
                            ),
                        );
                        std::process::exit(1);
                    }
                    _ = shutdown_signal() => {
                        crate::outcome::say(
                            tracing::Level::ERROR,
                            "stagecal serve: second signal; exiting now (unfinished recordings are recovered at the next start)",
                        );
                        std::process::exit(1);
                    }
                }
            })
        })?;
    Ok(())
}

/// The options of the daemon's nightly report of `period`: the daemon's recordings and
/// data directories and capture parameters, the `[nightly]` reports directory and
/// nights.
fn nightly_options(
    period: crate::nightly::period::Period,
    config: &crate::config::Config,
) -> crate::nightly::NightlyOptions {
    crate::nightly::NightlyOptions {
        nights: config
            .nightly
            .nights
            .clamp(1, crate::nightly::command::MAX_NIGHTS),
        capture: config.capture.clone(),
        instruments: config.nightly.instruments.clone(),
        assets: config.assets.file.clone(),
        ..crate::nightly::NightlyOptions::new(
            period,
            config.daemon.recordings_dir.clone(),
            config.daemon.data_dir.clone(),
            config.nightly.out_dir.clone(),
        )
    }
}
