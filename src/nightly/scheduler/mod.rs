//! The daemon's nightly report: its configuration ([`NightlyConfig`], the `[nightly]`
//! table), when the next report is due ([`next_run`], pure), the one-at-a-time guard
//! shared by the schedule and `POST /api/v1/reports` ([`Reports`]), the task that runs
//! the schedule ([`run_scheduler`]) and the listing of written reports
//! ([`list_reports`], [`report_file`]).
//!
//! The files: this one holds [`Reports`] and [`run_scheduler`]; `clock` the time
//! ([`next_run`], [`Clock`]), `job` what is made ([`Job`], [`Running`], [`LastRun`]),
//! `config` the `[nightly]` table, `listing` the written reports, `tests` the tests.
//!
//! # The schedule
//!
//! The report of date D is due at `at` (local time) on D and covers the night from
//! `at` on D−1 to `at` on D ([`Period::scheduled`]). At start, the date of the last
//! report is the newest `YYYY-MM-DD` directory of the reports directory; if the most
//! recent due report is newer than that, it is made at once (**one** catch-up, however
//! many nights were missed; with no report at all there is nothing to catch up and the
//! schedule starts with the next slot). Waiting re-reads the wall clock at least every
//! [`MAX_NAP`], so a suspended machine or a clock change is noticed within a minute.
//!
//! # One at a time
//!
//! [`Reports`] holds a mutex for the duration of a report. The schedule waits for a
//! report made on demand; [`Reports::run_now`] answers [`RunNowError::Busy`] while one
//! runs. The report itself runs in a task of its own that holds the mutex to its end,
//! so a caller that goes away (an HTTP client disconnecting) cannot release the guard
//! while files are still being written.
//!
//! # Time
//!
//! Time is injected: a [`Clock`] gives the local time now and sleeps. Any
//! `Fn() -> DateTime<Local>` is a clock that sleeps with `tokio::time::sleep` (so
//! `tokio::time::pause()`/`advance()` drive it where tokio's `test-util` feature is on);
//! the tests here use a virtual clock whose sleep advances its time.

use super::command::NightlySummary;
use super::period::Period;
use chrono::{DateTime, Local};
use futures_util::future::BoxFuture;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;

mod clock;
mod config;
mod job;
mod listing;
#[cfg(test)]
mod tests;

pub use clock::{next_run, Clock, MAX_NAP};
pub use config::{NightlyConfig, TimeOfDay};
pub use job::{Job, LastRun, RunNowError, Running, Trigger};
pub use listing::{last_report_date, list_reports, report_file, ReportEntry, ReportFileError};

/// Why the maker of [`Reports`] made no report: its own error, whatever its type (the
/// daemon's is a [`super::NightlyError`] or the end of its blocking task), with its
/// causes; or [`ReportTaskEnded`].
pub type ReportFailure = Box<dyn std::error::Error + Send + Sync>;

/// Makes the report of a job (the daemon: `spawn_blocking` of
/// [`super::command::generate`]).
type MakeReport =
    dyn Fn(Job) -> BoxFuture<'static, Result<NightlySummary, ReportFailure>> + Send + Sync;

/// The task that made a report ended without its result (it panicked, or the runtime
/// shut down under it).
#[derive(Debug, thiserror::Error)]
#[error("the report task ended abnormally: {0}")]
pub struct ReportTaskEnded(#[source] tokio::task::JoinError);

struct Inner {
    config: NightlyConfig,
    clock: Box<dyn Clock>,
    make: Arc<MakeReport>,
    busy: Arc<tokio::sync::Mutex<()>>,
    running: Mutex<Option<Running>>,
    last: Mutex<Option<LastRun>>,
}

/// The nightly reports of the daemon: the schedule's and the on-demand ones, one at a
/// time. Cheap to clone (shared).
#[derive(Clone)]
pub struct Reports {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Reports {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reports")
            .field("config", &self.inner.config)
            .field("running", &self.running())
            .finish_non_exhaustive()
    }
}

/// Locks the reports' state (`crate::sync::lock`).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    crate::sync::lock(m, "nightly reports")
}

impl Reports {
    /// The reports of `config`, timed by `clock`, made by `make_report`.
    pub fn new<C, M, Fut>(config: NightlyConfig, clock: C, make_report: M) -> Reports
    where
        C: Clock,
        M: Fn(Job) -> Fut + Send + Sync + 'static,
        Fut: Future<Output = Result<NightlySummary, ReportFailure>> + Send + 'static,
    {
        let make: Arc<MakeReport> = Arc::new(move |job| Box::pin(make_report(job)));
        Reports {
            inner: Arc::new(Inner {
                config,
                clock: Box::new(clock),
                make,
                busy: Arc::new(tokio::sync::Mutex::new(())),
                running: Mutex::new(None),
                last: Mutex::new(None),
            }),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &NightlyConfig {
        &self.inner.config
    }

    /// The clock's time now.
    pub fn now(&self) -> DateTime<Local> {
        self.inner.clock.now()
    }

    /// The report being made, if any.
    pub fn running(&self) -> Option<Running> {
        lock(&self.inner.running).clone()
    }

    /// The last report made (since the daemon started).
    pub fn last(&self) -> Option<LastRun> {
        lock(&self.inner.last).clone()
    }

    /// Whether a report is being made.
    pub fn is_running(&self) -> bool {
        // A tokio mutex, which no panic poisons (not a std mutex).
        self.inner.busy.try_lock().is_err() // (not a std mutex)
    }

    /// The reports written, newest first ([`list_reports`] of the reports directory).
    pub fn list(&self) -> Vec<ReportEntry> {
        list_reports(&self.inner.config.out_dir)
    }

    /// Makes the on-demand report now (the 24 hours ending now), or answers
    /// [`RunNowError::Busy`] at once while another report runs.
    pub async fn run_now(&self) -> Result<NightlySummary, RunNowError> {
        self.run_job_now(Job::manual(&self.now())).await
    }

    /// Makes `job`'s report now (`POST /api/v1/reports` with a date), or answers
    /// [`RunNowError::Busy`] at once while another report runs.
    pub async fn run_job_now(&self, job: Job) -> Result<NightlySummary, RunNowError> {
        let guard = match self.inner.busy.clone().try_lock_owned() {
            Ok(g) => g,
            Err(_) => {
                let r = self.running();
                return Err(RunNowError::Busy {
                    date: r.as_ref().map(|r| r.date.to_string()).unwrap_or_default(),
                    trigger: r.as_ref().map_or(Trigger::Scheduled, |r| r.trigger),
                    started: r.map(|r| r.started).unwrap_or_default(),
                });
            }
        };
        self.execute(job, guard)
            .await
            .map_err(|e| RunNowError::Failed(crate::outcome::sentence(&*e)))
    }

    /// Makes `job`'s report, waiting for a report in progress to end first.
    pub async fn run_waiting(&self, job: Job) -> Result<NightlySummary, ReportFailure> {
        let guard = self.inner.busy.clone().lock_owned().await;
        self.execute(job, guard).await
    }

    /// Runs `job` in a task of its own that holds `guard` until the report is done.
    async fn execute(
        &self,
        job: Job,
        guard: tokio::sync::OwnedMutexGuard<()>,
    ) -> Result<NightlySummary, ReportFailure> {
        let fmt = |t: DateTime<Local>| t.to_rfc3339_opts(chrono::SecondsFormat::Secs, false);
        let running = Running {
            date: job.date,
            trigger: job.trigger,
            started: fmt(self.now()),
        };
        *lock(&self.inner.running) = Some(running.clone());
        let fut = (self.inner.make)(job);
        let this = self.clone();
        let task = tokio::spawn(async move {
            let result = fut.await;
            let (summary, error) = match &result {
                Ok(s) => (Some(s.clone()), None),
                Err(e) => (None, Some(crate::outcome::sentence(&**e))),
            };
            *lock(&this.inner.last) = Some(LastRun {
                run: running,
                finished: fmt(this.now()),
                summary,
                error,
            });
            *lock(&this.inner.running) = None;
            drop(guard);
            result
        });
        task.await.map_err(ReportTaskEnded)?
    }
}

/// Runs the schedule of `reports` until `shutdown` resolves (or forever); returns at
/// once when the nightly report is disabled. A failed report is logged and the
/// schedule goes on with the next night (no retry loop).
#[tracing::instrument(skip_all, name = "nightly")]
pub async fn run_scheduler(reports: Reports, shutdown: impl Future<Output = ()> + Send) {
    let config = reports.config().clone();
    if !config.enabled {
        tracing::info!("the nightly report is disabled");
        return;
    }
    let at = config.at.time();
    let mut last = last_report_date(&config.out_dir);
    tokio::pin!(shutdown);
    loop {
        let now = reports.now();
        let (when, date) = next_run(&now, at, last);
        let trigger = if when <= now {
            Trigger::CatchUp
        } else {
            Trigger::Scheduled
        };
        tracing::info!(%date, when = %when.to_rfc3339(), ?trigger, "next nightly report");
        loop {
            let now = reports.now();
            if now >= when {
                break;
            }
            let nap = (when - now).to_std().unwrap_or(Duration::ZERO).min(MAX_NAP);
            // Shutdown wins over a sleep that ends at the same time.
            tokio::select! {
                biased;
                _ = &mut shutdown => return,
                _ = reports.inner.clock.sleep(nap) => {}
            }
        }
        let job = Job {
            date,
            period: Period::scheduled(&Local, date, at),
            trigger,
        };
        let run = reports.run_waiting(job);
        tokio::pin!(run);
        tokio::select! {
            biased;
            _ = &mut shutdown => return,
            r = &mut run => match r {
                Ok(s) => tracing::info!(
                    %date, recordings = s.recordings, analyzed = s.analyzed,
                    out_of_control = s.out_of_control, problems = s.problems,
                    elapsed_s = s.elapsed_s, "nightly report written"
                ),
                Err(e) => tracing::error!(%date, error = %crate::outcome::sentence(&*e), "the nightly report failed"),
            },
        }
        last = Some(date);
    }
}
