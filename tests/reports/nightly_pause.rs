//! The nightly scheduler on tokio's paused clock: it waits for `at`, runs once a
//! night, and never twice for one night. The report maker is a counter (the report
//! itself is tested in tests/reports/nightly.rs); the clock is tokio's, advanced virtually.

use chrono::{Local, TimeZone};
use stagecal::nightly::{run_scheduler, NightlyConfig, NightlySummary, Reports};
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[tokio::test(start_paused = true)]
async fn runs_at_its_time_each_night_on_the_paused_tokio_clock() {
    let dir = tempfile::tempdir().unwrap();
    let config: NightlyConfig = toml::from_str(&format!(
        "at = \"02:00\"\nout_dir = {:?}\n",
        dir.path().join("reports")
    ))
    .unwrap();
    // 01:00 local on 2026-12-13; the clock follows tokio's (paused) time.
    let base = Local
        .with_ymd_and_hms(2026, 12, 13, 1, 0, 0)
        .single()
        .unwrap();
    let t0 = tokio::time::Instant::now();
    let clock = move || base + chrono::TimeDelta::from_std(t0.elapsed()).unwrap();
    let dates: Arc<Mutex<Vec<String>>> = Arc::default();
    let seen = dates.clone();
    let reports = Reports::new(
        config,
        clock,
        move |job: stagecal::nightly::scheduler::Job| {
            seen.lock().unwrap().push(job.date.to_string());
            async { Ok(NightlySummary::default()) }
        },
    );
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(run_scheduler(reports, async {
        let _ = stopped.await;
    }));
    let count = || dates.lock().unwrap().len();
    // No earlier report: nothing to catch up; nothing before 02:00.
    tokio::time::sleep(Duration::from_secs(59 * 60)).await;
    assert_eq!(count(), 0, "nothing before 02:00");
    tokio::time::sleep(Duration::from_secs(2 * 60)).await;
    assert_eq!(
        *dates.lock().unwrap(),
        ["2026-12-13"],
        "one report at 02:00"
    );
    tokio::time::sleep(Duration::from_secs(12 * 3600)).await;
    assert_eq!(count(), 1, "never twice for one night");
    tokio::time::sleep(Duration::from_secs(12 * 3600)).await;
    assert_eq!(
        *dates.lock().unwrap(),
        ["2026-12-13", "2026-12-14"],
        "the next night at 02:00"
    );
    let _ = stop.send(());
    task.await.unwrap();
}
