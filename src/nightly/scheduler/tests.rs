//! The scheduler's tests: the schedule on a virtual clock whose sleep advances its
//! time, the one-at-a-time guard, the listing.

use super::super::period::local_at;
use super::*;
use chrono::{FixedOffset, Utc};
use chrono::{NaiveDate, NaiveTime, TimeDelta, TimeZone};
use std::path::PathBuf;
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
        Err("disk full".into())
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
