//! The daemon's nightly report: its configuration ([`NightlyConfig`], the `[nightly]`
//! table), when the next report is due ([`next_run`], pure), the one-at-a-time guard
//! shared by the schedule and `POST /api/v1/reports` ([`Reports`]), the task that runs
//! the schedule ([`run_scheduler`]) and the listing of written reports
//! ([`list_reports`], [`report_file`]).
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

use super::command::{NightlySummary, OutputFormat, DEFAULT_NIGHTS, MAX_NIGHTS};
use super::period::{local_at, parse_date, parse_time, Period};
use super::NightlyError;
use chrono::{DateTime, Local, NaiveDate, NaiveTime, TimeDelta, TimeZone};
use futures_util::future::BoxFuture;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Longest single sleep of the scheduler: it re-reads the wall clock this often.
pub const MAX_NAP: Duration = Duration::from_secs(60);

/// A local time of day, written `"HH:MM"` in the config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeOfDay(pub NaiveTime);

impl TimeOfDay {
    /// The time.
    pub fn time(self) -> NaiveTime {
        self.0
    }
}

impl std::str::FromStr for TimeOfDay {
    type Err = NightlyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_time(s).map(TimeOfDay)
    }
}

impl Serialize for TimeOfDay {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&self.0.format("%H:%M"))
    }
}

impl<'de> Deserialize<'de> for TimeOfDay {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// `[nightly]`: the daemon's nightly report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NightlyConfig {
    /// Whether the daemon makes the nightly report (default true).
    pub enabled: bool,
    /// Local time of day of the report, `"HH:MM"` (default `"02:00"`); the report of a
    /// day covers the night from this time the day before.
    pub at: TimeOfDay,
    /// The reports directory (default `reports`): one `YYYY-MM-DD/` per report.
    pub out_dir: PathBuf,
    /// Nights of the trends (default 30, at most 3660).
    pub nights: u32,
}

impl Default for NightlyConfig {
    fn default() -> Self {
        NightlyConfig {
            enabled: true,
            at: TimeOfDay(NaiveTime::from_hms_opt(2, 0, 0).unwrap_or(NaiveTime::MIN)),
            out_dir: "reports".into(),
            nights: DEFAULT_NIGHTS,
        }
    }
}

impl NightlyConfig {
    /// Checks the ranges serde cannot (`nights` in 1..=3660).
    pub fn validate(&self) -> Result<(), NightlyError> {
        if !(1..=MAX_NIGHTS).contains(&self.nights) {
            return Err(NightlyError::Invalid {
                field: "nightly.nights",
                why: "must be between 1 and 3660",
            });
        }
        Ok(())
    }
}

/// When the next report is due and its date, at `now`, for reports at `at` each day,
/// the last one made for `last_run` (`None`: never).
///
/// The most recent due date is today once `at` has passed, else yesterday. If the last
/// report is older than that, it is due now (a catch-up: `when == now`); otherwise
/// the next is the day after the most recent due date, at `at`.
pub fn next_run<Tz: TimeZone>(
    now: &DateTime<Tz>,
    at: NaiveTime,
    last_run: Option<NaiveDate>,
) -> (DateTime<Tz>, NaiveDate) {
    let tz = now.timezone();
    let today = now.date_naive();
    let due = if *now >= local_at(&tz, today, at) {
        today
    } else {
        today.pred_opt().unwrap_or(today)
    };
    match last_run {
        Some(last) if last < due => (now.clone(), due),
        _ => {
            let next = due.succ_opt().unwrap_or(due);
            (local_at(&tz, next, at), next)
        }
    }
}

/// Where the time comes from: now, and sleeping.
pub trait Clock: Send + Sync + 'static {
    /// The local time now.
    fn now(&self) -> DateTime<Local>;
    /// Resolves after `d` (by this clock).
    fn sleep(&self, d: Duration) -> BoxFuture<'static, ()> {
        Box::pin(tokio::time::sleep(d))
    }
}

impl<F> Clock for F
where
    F: Fn() -> DateTime<Local> + Send + Sync + 'static,
{
    fn now(&self) -> DateTime<Local> {
        self()
    }
}

/// Why a report was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// At its time.
    Scheduled,
    /// At start, for a missed night.
    CatchUp,
    /// On demand (`POST /api/v1/reports`).
    Manual,
}

/// A report to make: its date and period.
#[derive(Debug, Clone)]
pub struct Job {
    /// The report's date.
    pub date: NaiveDate,
    /// The period it covers.
    pub period: Period,
    /// Why it is made.
    pub trigger: Trigger,
}

impl Job {
    /// The on-demand report at `now`: the 24 hours ending now.
    pub fn manual(now: &DateTime<Local>) -> Job {
        let span = super::period::Span {
            text: "24h".into(),
            delta: TimeDelta::hours(24),
        };
        let period = Period::since(now, &span);
        Job {
            date: period.date,
            period,
            trigger: Trigger::Manual,
        }
    }
}

/// The report being made.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Running {
    /// Its date.
    #[serde(serialize_with = "super::trend::ser_date")]
    pub date: NaiveDate,
    /// Why.
    pub trigger: Trigger,
    /// When it started, RFC 3339 local time.
    pub started: String,
}

/// The last report made.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LastRun {
    /// What ran.
    #[serde(flatten)]
    pub run: Running,
    /// When it ended, RFC 3339 local time.
    pub finished: String,
    /// What it did, when it worked.
    pub summary: Option<NightlySummary>,
    /// Why it failed, when it did.
    pub error: Option<String>,
}

/// Why [`Reports::run_now`] made no report.
#[derive(Debug, thiserror::Error)]
pub enum RunNowError {
    /// A report is being made (answer 409 and let the client retry).
    #[error(
        "a report ({trigger:?}, {date}) is being made since {started}; try again when it is done"
    )]
    Busy {
        /// Its date.
        date: String,
        /// Why it runs.
        trigger: Trigger,
        /// Since when.
        started: String,
    },
    /// The report failed.
    #[error("the report failed: {0}")]
    Failed(String),
}

/// Makes the report of a job (the daemon: `spawn_blocking` of
/// [`super::command::generate`]).
type MakeReport = dyn Fn(Job) -> BoxFuture<'static, anyhow::Result<NightlySummary>> + Send + Sync;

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

/// Locks a std mutex, taking over a poisoned one (its data is a plain status).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Reports {
    /// The reports of `config`, timed by `clock`, made by `make_report`.
    pub fn new<C, M, Fut>(config: NightlyConfig, clock: C, make_report: M) -> Reports
    where
        C: Clock,
        M: Fn(Job) -> Fut + Send + Sync + 'static,
        Fut: Future<Output = anyhow::Result<NightlySummary>> + Send + 'static,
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
        self.inner.busy.try_lock().is_err()
    }

    /// The reports written, newest first ([`list_reports`] of the reports directory).
    pub fn list(&self) -> Vec<ReportEntry> {
        list_reports(&self.inner.config.out_dir)
    }

    /// Makes the on-demand report now (the 24 hours ending now), or answers
    /// [`RunNowError::Busy`] at once while another report runs.
    pub async fn run_now(&self) -> Result<NightlySummary, RunNowError> {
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
        let job = Job::manual(&self.now());
        self.execute(job, guard)
            .await
            .map_err(|e| RunNowError::Failed(format!("{e:#}")))
    }

    /// Makes `job`'s report, waiting for a report in progress to end first.
    pub async fn run_waiting(&self, job: Job) -> anyhow::Result<NightlySummary> {
        let guard = self.inner.busy.clone().lock_owned().await;
        self.execute(job, guard).await
    }

    /// Runs `job` in a task of its own that holds `guard` until the report is done.
    async fn execute(
        &self,
        job: Job,
        guard: tokio::sync::OwnedMutexGuard<()>,
    ) -> anyhow::Result<NightlySummary> {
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
                Err(e) => (None, Some(format!("{e:#}"))),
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
        task.await
            .map_err(|e| anyhow::anyhow!("the report task ended abnormally: {e}"))?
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
                Err(e) => tracing::error!(%date, error = %format!("{e:#}"), "the nightly report failed"),
            },
        }
        last = Some(date);
    }
}

/// A report directory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ReportEntry {
    /// Its date, `YYYY-MM-DD`.
    pub date: String,
    /// The report files in it (`index.html`, `report.md`, `report.json`,
    /// `points.csv`), in that order.
    pub files: Vec<String>,
}

/// The reports of `out_dir`: every `YYYY-MM-DD` directory holding at least one report
/// file, newest first. A missing or unreadable directory has none.
pub fn list_reports(out_dir: &Path) -> Vec<ReportEntry> {
    let Ok(entries) = std::fs::read_dir(out_dir) else {
        return Vec::new();
    };
    let mut out: Vec<ReportEntry> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_string();
            parse_date(&name).ok()?;
            let dir = e.path();
            let files: Vec<String> = OutputFormat::ALL
                .iter()
                .map(|f| f.file_name())
                .filter(|f| dir.join(f).is_file())
                .map(str::to_string)
                .collect();
            (!files.is_empty()).then_some(ReportEntry { date: name, files })
        })
        .collect();
    out.sort_by(|a, b| b.date.cmp(&a.date));
    out
}

/// The date of the newest report of `out_dir`.
pub fn last_report_date(out_dir: &Path) -> Option<NaiveDate> {
    list_reports(out_dir)
        .first()
        .and_then(|e| parse_date(&e.date).ok())
}

/// Why [`report_file`] has no file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReportFileError {
    /// The date is not `YYYY-MM-DD` (400).
    #[error("{0:?} is not a date YYYY-MM-DD")]
    BadDate(String),
    /// Not a report file name (404).
    #[error("{0:?} is not a report file (index.html, report.md, report.json, points.csv)")]
    BadFile(String),
    /// No such report (404).
    #[error("no {file} for {date}")]
    NotFound {
        /// The date.
        date: String,
        /// The file.
        file: String,
    },
}

/// The path and media type of a report file: `file` of the report of `date`
/// (`None`: `report.json`). Only the four report files of a `YYYY-MM-DD` directory
/// can be named, so no path leaves `out_dir`.
pub fn report_file(
    out_dir: &Path,
    date: &str,
    file: Option<&str>,
) -> Result<(PathBuf, &'static str), ReportFileError> {
    let d = parse_date(date).map_err(|_| ReportFileError::BadDate(date.to_string()))?;
    let name = file.unwrap_or("report.json");
    let format = OutputFormat::from_file_name(name)
        .ok_or_else(|| ReportFileError::BadFile(name.to_string()))?;
    let path = out_dir
        .join(d.format("%Y-%m-%d").to_string())
        .join(format.file_name());
    if !path.is_file() {
        return Err(ReportFileError::NotFound {
            date: date.to_string(),
            file: name.to_string(),
        });
    }
    Ok((path, format.content_type()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use chrono::{FixedOffset, Utc};
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn at2() -> NaiveTime {
        NaiveTime::from_hms_opt(2, 0, 0).unwrap()
    }

    fn d(day: u32) -> NaiveDate {
        NaiveDate::from_ymd_opt(2026, 12, day).unwrap()
    }

    fn utc(day: u32, h: u32, m: u32) -> DateTime<Utc> {
        Utc.with_ymd_and_hms(2026, 12, day, h, m, 0).unwrap()
    }

    #[test]
    fn config_defaults_and_unknown_keys() {
        let c: NightlyConfig = toml::from_str("").unwrap();
        assert_eq!(c, NightlyConfig::default());
        assert!(c.enabled);
        assert_eq!(c.at.time(), at2());
        assert_eq!(c.out_dir, PathBuf::from("reports"));
        assert_eq!(c.nights, 30);
        let c: NightlyConfig = toml::from_str("at = \"23:30\"\nnights = 7").unwrap();
        assert_eq!(c.at.time(), NaiveTime::from_hms_opt(23, 30, 0).unwrap());
        assert!(toml::from_str::<NightlyConfig>("when = \"02:00\"").is_err());
        let e = toml::from_str::<NightlyConfig>("at = \"2am\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("HH:MM"), "{e}");
        assert!(NightlyConfig {
            nights: 0,
            ..Default::default()
        }
        .validate()
        .is_err());
        // Round trip through TOML keeps "HH:MM".
        let text = toml::to_string(&NightlyConfig::default()).unwrap();
        assert!(text.contains("at = \"02:00\""), "{text}");
    }

    #[test]
    fn next_run_waits_for_todays_slot() {
        // 01:00, last report yesterday: today's 02:00 is next.
        assert_eq!(
            next_run(&utc(13, 1, 0), at2(), Some(d(12))),
            (utc(13, 2, 0), d(13))
        );
        // 03:00, today's made: tomorrow's 02:00.
        assert_eq!(
            next_run(&utc(13, 3, 0), at2(), Some(d(13))),
            (utc(14, 2, 0), d(14))
        );
        // Never made: no catch-up, the next slot.
        assert_eq!(
            next_run(&utc(13, 3, 0), at2(), None),
            (utc(14, 2, 0), d(14))
        );
        assert_eq!(
            next_run(&utc(13, 1, 0), at2(), None),
            (utc(13, 2, 0), d(13))
        );
    }

    #[test]
    fn next_run_catches_up_once() {
        // 03:00, last report yesterday: today's 02:00 was missed, due now.
        let now = utc(13, 3, 0);
        assert_eq!(next_run(&now, at2(), Some(d(12))), (now, d(13)));
        // Exactly at the slot it is due (now).
        let now = utc(13, 2, 0);
        assert_eq!(next_run(&now, at2(), Some(d(12))), (now, d(13)));
        // 01:00, last report three nights ago: only yesterday's (the latest) is made.
        let now = utc(13, 1, 0);
        assert_eq!(next_run(&now, at2(), Some(d(10))), (now, d(12)));
        // A report newer than the due date (made on demand) does not move the slot.
        assert_eq!(next_run(&now, at2(), Some(d(13))), (utc(13, 2, 0), d(13)));
    }

    #[test]
    fn next_run_is_in_the_local_zone() {
        // UTC−5: 2026-12-13 06:30 UTC is 01:30 local, before the local 02:00 slot,
        // which is 07:00 UTC.
        let tz = FixedOffset::west_opt(5 * 3600).unwrap();
        let now = utc(13, 6, 30).with_timezone(&tz);
        let (when, date) = next_run(&now, at2(), Some(d(12)));
        assert_eq!(date, d(13));
        assert_eq!(when.with_timezone(&Utc), utc(13, 7, 0));
    }

    #[test]
    fn reports_are_listed_newest_first_and_files_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        for (name, files) in [
            ("2026-12-11", &["index.html", "report.json"][..]),
            ("2026-12-13", &["report.md"][..]),
            ("2026-12-12", &[][..]),
            ("not-a-date", &["index.html"][..]),
        ] {
            std::fs::create_dir_all(out.join(name)).unwrap();
            for f in files {
                std::fs::write(out.join(name).join(f), "x").unwrap();
            }
        }
        std::fs::write(out.join("2026-12-11").join("index.tmp"), "x").unwrap();
        let list = list_reports(out);
        assert_eq!(
            list,
            vec![
                ReportEntry {
                    date: "2026-12-13".into(),
                    files: vec!["report.md".into()]
                },
                ReportEntry {
                    date: "2026-12-11".into(),
                    files: vec!["index.html".into(), "report.json".into()]
                },
            ]
        );
        assert_eq!(last_report_date(out), Some(d(13)));
        assert!(list_reports(&out.join("missing")).is_empty());
        let (p, ct) = report_file(out, "2026-12-11", None).unwrap();
        assert_eq!(p, out.join("2026-12-11/report.json"));
        assert_eq!(ct, "application/json");
        assert_eq!(
            report_file(out, "2026-12-11", Some("index.html"))
                .unwrap()
                .1,
            "text/html; charset=utf-8"
        );
        assert!(matches!(
            report_file(out, "../etc", None),
            Err(ReportFileError::BadDate(_))
        ));
        assert!(matches!(
            report_file(out, "2026-12-11", Some("../../x")),
            Err(ReportFileError::BadFile(_))
        ));
        assert!(matches!(
            report_file(out, "2026-12-13", None),
            Err(ReportFileError::NotFound { .. })
        ));
    }

    /// A virtual clock: sleeping advances its time (and yields), so a day of the
    /// scheduler passes in microseconds, deterministically.
    #[derive(Clone)]
    struct TestClock(Arc<Mutex<DateTime<Local>>>);

    impl TestClock {
        fn at(t: DateTime<Local>) -> TestClock {
            TestClock(Arc::new(Mutex::new(t)))
        }
    }

    impl Clock for TestClock {
        fn now(&self) -> DateTime<Local> {
            *self.0.lock().unwrap()
        }
        fn sleep(&self, d: Duration) -> BoxFuture<'static, ()> {
            let t = self.0.clone();
            Box::pin(async move {
                {
                    let mut g = t.lock().unwrap();
                    *g += TimeDelta::from_std(d).unwrap();
                }
                tokio::task::yield_now().await;
            })
        }
    }

    fn local(day: u32, h: u32, m: u32) -> DateTime<Local> {
        local_at(&Local, d(day), NaiveTime::from_hms_opt(h, m, 0).unwrap())
    }

    #[tokio::test]
    async fn the_schedule_catches_up_once_then_runs_each_night() {
        let dir = tempfile::tempdir().unwrap();
        // The last report is of the 11th; the daemon starts on the 13th at 10:00.
        std::fs::create_dir_all(dir.path().join("2026-12-11")).unwrap();
        std::fs::write(dir.path().join("2026-12-11/report.json"), "{}").unwrap();
        let clock = TestClock::at(local(13, 10, 0));
        let (tx, mut rx) = tokio::sync::mpsc::channel(8);
        let c2 = clock.clone();
        let config = NightlyConfig {
            out_dir: dir.path().to_path_buf(),
            ..Default::default()
        };
        let reports = Reports::new(config, clock.clone(), move |job: Job| {
            let (tx, now) = (tx.clone(), c2.now());
            async move {
                let _ = tx.send((job, now)).await;
                Ok(NightlySummary::default())
            }
        });
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(run_scheduler(reports, async move {
            let _ = stop_rx.await;
        }));
        let mut jobs = Vec::new();
        for _ in 0..3 {
            let j = tokio::time::timeout(Duration::from_secs(10), rx.recv())
                .await
                .expect("the scheduler made no report")
                .unwrap();
            jobs.push(j);
        }
        let _ = stop_tx.send(());
        tokio::time::timeout(Duration::from_secs(10), task)
            .await
            .unwrap()
            .unwrap();
        // 1: the missed report of the 13th, at once (10:00), covering 12th 02:00 to
        // 13th 02:00. The 12th's is not made: one catch-up only.
        let (job, t) = &jobs[0];
        assert_eq!(
            (job.date, job.trigger, *t),
            (d(13), Trigger::CatchUp, local(13, 10, 0))
        );
        assert_eq!(job.period.start, local(12, 2, 0));
        assert_eq!(job.period.end, local(13, 2, 0));
        // 2, 3: the 14th and the 15th at 02:00.
        assert_eq!(
            (jobs[1].0.date, jobs[1].0.trigger, jobs[1].1),
            (d(14), Trigger::Scheduled, local(14, 2, 0))
        );
        assert_eq!((jobs[2].0.date, jobs[2].1), (d(15), local(15, 2, 0)));
    }

    #[tokio::test]
    async fn run_now_is_busy_while_a_report_runs_and_the_schedule_waits() {
        let dir = tempfile::tempdir().unwrap();
        let clock = TestClock::at(local(13, 1, 59));
        let active = Arc::new(AtomicUsize::new(0));
        let most = Arc::new(AtomicUsize::new(0));
        let made = Arc::new(AtomicUsize::new(0));
        let gate = Arc::new(tokio::sync::Semaphore::new(0));
        let (a, m, n, g) = (active.clone(), most.clone(), made.clone(), gate.clone());
        let config = NightlyConfig {
            out_dir: dir.path().to_path_buf(),
            ..Default::default()
        };
        let reports = Reports::new(config, clock.clone(), move |job: Job| {
            let (a, m, n, g) = (a.clone(), m.clone(), n.clone(), g.clone());
            async move {
                let now = a.fetch_add(1, Ordering::SeqCst) + 1;
                m.fetch_max(now, Ordering::SeqCst);
                // Each report waits for a permit from the test.
                g.acquire().await.unwrap().forget();
                a.fetch_sub(1, Ordering::SeqCst);
                n.fetch_add(1, Ordering::SeqCst);
                Ok(NightlySummary {
                    date: job.date.to_string(),
                    ..Default::default()
                })
            }
        });
        // A report on demand starts and blocks.
        let r1 = reports.clone();
        let first = tokio::spawn(async move { r1.run_now().await });
        while !reports.is_running() {
            tokio::task::yield_now().await;
        }
        assert_eq!(reports.running().unwrap().trigger, Trigger::Manual);
        // A second one is refused at once.
        match reports.run_now().await {
            Err(RunNowError::Busy { trigger, .. }) => assert_eq!(trigger, Trigger::Manual),
            other => panic!("expected busy, got {other:?}"),
        }
        // The schedule's 02:00 report comes due while the manual one runs: it waits.
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let sched = tokio::spawn(run_scheduler(reports.clone(), async move {
            let _ = stop_rx.await;
        }));
        for _ in 0..200 {
            tokio::task::yield_now().await;
        }
        assert!(
            clock.now() >= local(13, 2, 0),
            "the scheduler did not reach its slot"
        );
        assert_eq!(made.load(Ordering::SeqCst), 0);
        gate.add_permits(1);
        let s = first.await.unwrap().unwrap();
        assert_eq!(s.date, "2026-12-13");
        // Now the scheduled one runs; let it finish.
        while made.load(Ordering::SeqCst) < 1 || !reports.is_running() {
            tokio::task::yield_now().await;
        }
        assert_eq!(reports.running().unwrap().trigger, Trigger::Scheduled);
        gate.add_permits(1);
        while made.load(Ordering::SeqCst) < 2 {
            tokio::task::yield_now().await;
        }
        let _ = stop_tx.send(());
        sched.await.unwrap();
        assert_eq!(most.load(Ordering::SeqCst), 1, "two reports ran at once");
        let last = reports.last().unwrap();
        assert_eq!(last.run.trigger, Trigger::Scheduled);
        assert!(last.error.is_none());
    }

    #[tokio::test]
    async fn a_disabled_schedule_returns_and_a_failure_is_kept() {
        let config = NightlyConfig {
            enabled: false,
            ..Default::default()
        };
        let reports = Reports::new(config, Local::now, |_job: Job| async {
            anyhow::bail!("disk full")
        });
        tokio::time::timeout(
            Duration::from_secs(5),
            run_scheduler(reports.clone(), std::future::pending()),
        )
        .await
        .expect("a disabled scheduler must return");
        match reports.run_now().await {
            Err(RunNowError::Failed(e)) => assert!(e.contains("disk full"), "{e}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(reports.last().unwrap().error.as_deref(), Some("disk full"));
        assert!(!reports.is_running());
    }
}
