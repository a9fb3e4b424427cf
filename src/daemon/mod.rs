//! The daemon (`stagecal serve`): the HTTP API under `/api/v1`, the session manager,
//! metrics, crash recovery at start and graceful shutdown.
//!
//! It owns the network and the process lifecycle; numbers come from the same pipeline
//! as `replay` and `acquire` (`pipeline::live`, `pipeline::replay`), results go to the
//! store.

pub mod api;
pub mod metrics;
pub mod recover;
pub mod sessions;

use crate::config::Config;
use crate::store::Store;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
}

/// A running server: its address and a way to stop it (for tests and `serve`).
pub struct Server {
    /// The bound address (port 0 resolved).
    pub addr: SocketAddr,
    /// The application state.
    pub app: Arc<sessions::App>,
    shutdown: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
    /// The holds on the data and recordings directories, for the server's lifetime.
    _owner: crate::datadir::DirLocks,
}

impl Server {
    /// Takes its directories ([`crate::datadir::DirLocks`]: refused while another
    /// process owns either), opens the store, recovers interrupted recordings, binds
    /// and starts serving.
    pub async fn start(config: Config, bind: SocketAddr) -> anyhow::Result<Server> {
        let owner = crate::datadir::DirLocks::for_daemon(
            &config.daemon.data_dir,
            &config.daemon.recordings_dir,
        )?;
        let store = Arc::new(Store::open(&config.daemon.data_dir)?);
        let recovered = {
            let (store, config) = (store.clone(), config.clone());
            tokio::task::spawn_blocking(move || recover::at_start(&config, &store)).await??
        };
        for r in &recovered {
            tracing::warn!(recording = %r, "recovered an interrupted recording");
        }
        let (shutdown, shutdown_rx) = tokio::sync::watch::channel(false);
        let app = Arc::new(sessions::App::new(config, store, shutdown_rx.clone()));
        // Nightly reports: the schedule and `POST /api/v1/reports` share one lock, so two
        // never run at once.
        let maker = app.clone();
        let reports = crate::nightly::Reports::new(
            app.config.nightly.clone(),
            chrono::Local::now,
            move |job: crate::nightly::scheduler::Job| {
                let app = maker.clone();
                async move {
                    let o = crate::nightly::NightlyOptions::for_daemon(
                        job.period,
                        &app.config,
                        &app.config.nightly,
                    );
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
        let listener = tokio::net::TcpListener::bind(bind).await?;
        let addr = listener.local_addr()?;
        let router = api::router(app.clone());
        let mut rx = shutdown_rx;
        let task = tokio::spawn(async move {
            axum::serve(
                listener,
                router.into_make_service_with_connect_info::<SocketAddr>(),
            )
            .with_graceful_shutdown(async move {
                let _ = rx.wait_for(|v| *v).await;
            })
            .await
        });
        tracing::info!(%addr, "stagecal serve listening");
        Ok(Server {
            addr,
            app,
            shutdown,
            task,
            _owner: owner,
        })
    }

    /// Stops every session (finalizing recordings), then the server, within the
    /// configured timeout. Returns how many sessions were stopped.
    pub async fn shutdown(self) -> anyhow::Result<usize> {
        let timeout = Duration::from_secs_f64(self.app.config.daemon.shutdown_timeout_s);
        // One deadline for both steps, so the whole shutdown stays within the timeout.
        let deadline = tokio::time::Instant::now() + timeout;
        let app = self.app.clone();
        let stopped = match tokio::time::timeout_at(deadline, app.stop_all()).await {
            Ok(n) => n,
            Err(_) => {
                tracing::error!(
                    ?timeout,
                    "sessions did not finalize within the shutdown timeout"
                );
                0
            }
        };
        let _ = self.shutdown.send(true);
        match tokio::time::timeout_at(deadline, self.task).await {
            Ok(r) => r??,
            Err(_) => tracing::warn!("connections still open at the shutdown timeout; closing"),
        }
        Ok(stopped)
    }
}

/// `stagecal serve`: runs until SIGINT/SIGTERM.
pub fn serve(config: Config, bind: Option<SocketAddr>) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let result = rt.block_on(async move {
        let bind = match bind {
            Some(b) => b,
            None => config.daemon.bind.parse()?,
        };
        let server = Server::start(config, bind).await?;
        eprintln!("stagecal serve: listening on http://{}", server.addr);
        shutdown_signal().await;
        let t = std::time::Instant::now();
        let n = server.shutdown().await?;
        eprintln!(
            "stagecal serve: stopped {n} running session(s) and shut down in {:.2} s",
            t.elapsed().as_secs_f64()
        );
        Ok(())
    });
    // Dropping the runtime would wait without limit for blocking tasks (the finisher
    // joining a session thread that missed the shutdown timeout): exit instead; an
    // unfinished recording is recovered at the next start.
    rt.shutdown_background();
    result
}
