//! `/metrics`: sessions, samples, points and requests counted, and counters that never
//! decrease when a session ends and is retired.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_sessions_samples_points_and_requests() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;

    let r = get(addr, "/healthz").await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["status"], "ok");
    assert_eq!(r.json()["version"], env!("CARGO_PKG_VERSION"));

    let scrape = || async move {
        let r = get(addr, "/metrics").await;
        assert_eq!(r.status, 200);
        assert!(
            r.header("content-type")
                .is_some_and(|v| v.starts_with("text/plain; version=0.0.4")),
            "{:?}",
            r.header("content-type")
        );
        r.text()
    };
    let m = scrape().await;
    for state in ["running", "finished", "stopped", "interrupted", "failed"] {
        assert_eq!(
            metric(&m, &format!("stagecal_sessions{{state=\"{state}\"}}")),
            Some(0.0)
        );
    }
    assert_eq!(metric(&m, "stagecal_samples_ingested_total"), Some(0.0));
    assert_eq!(metric(&m, "stagecal_points_captured_total"), Some(0.0));
    assert!(m.contains("# TYPE stagecal_samples_ingested_total counter"));

    // A program session to its end.
    let done = id_of(&create(addr, &program(QUICK, 4)).await);
    let view = wait_ended(addr, &done).await;
    assert_eq!(view["state"], "finished");
    let (name, _) = recording_path(&cfg, &view);
    wait_analyzed(&server, &name).await;
    let samples_done = view["progress"]["samples"].as_u64().unwrap() as f64;
    let points_done = view["progress"]["points"].as_u64().unwrap() as f64;
    let dropped_done = view["progress"]["dropped_samples"].as_u64().unwrap() as f64;
    assert!(samples_done > 0.0);
    assert_eq!(points_done, live_run(&view).points.len() as f64);
    // An interactive session, running, then stopped.
    let inter = id_of(&create(addr, &interactive(10.0, 4)).await);
    wait_for("samples of the interactive session", LONG, || async {
        let v = session(addr, &inter).await;
        (v["progress"]["samples"].as_u64().unwrap() > 0).then_some(())
    })
    .await;
    let m = scrape().await;
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"running\"}"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"finished\"}"),
        Some(1.0),
        "{m}"
    );
    assert!(
        metric(&m, "stagecal_samples_ingested_total").unwrap() > samples_done,
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_points_captured_total"),
        Some(points_done),
        "{m}"
    );
    let r = post_empty(addr, &format!("/api/v1/sessions/{inter}/stop")).await;
    assert_eq!(r.status, 200);
    let samples_inter = r.json()["progress"]["samples"].as_u64().unwrap() as f64;
    let dropped_inter = r.json()["progress"]["dropped_samples"].as_u64().unwrap() as f64;
    // Some errors to count.
    assert_eq!(get(addr, "/nope").await.status, 404);
    assert_eq!(get(addr, "/api/v1/sessions/nope").await.status, 404);

    let m = scrape().await;
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"running\"}"),
        Some(0.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"finished\"}"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_sessions{state=\"stopped\"}"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_samples_ingested_total"),
        Some(samples_done + samples_inter),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_points_captured_total"),
        Some(points_done),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_samples_dropped_total"),
        Some(dropped_done + dropped_inter),
        "{m}"
    );
    assert!(
        metric(&m, "stagecal_recorder_bytes_total").unwrap() > 0.0,
        "{m}"
    );
    let http = |route: &str, status: u16| {
        metric(
            &m,
            &format!("stagecal_http_requests_total{{route=\"{route}\",status=\"{status}\"}}"),
        )
    };
    assert_eq!(http("/api/v1/sessions", 201), Some(2.0), "{m}");
    assert_eq!(http("/api/v1/sessions/{id}/stop", 200), Some(1.0), "{m}");
    assert_eq!(http("/api/v1/sessions/{id}", 404), Some(1.0), "{m}");
    assert_eq!(http("(unmatched)", 404), Some(1.0), "{m}");
    assert_eq!(http("/healthz", 200), Some(1.0), "{m}");
    assert!(http("/api/v1/sessions/{id}", 200).unwrap() >= 2.0, "{m}");
    // This scrape is counted after it is rendered: two before it.
    assert_eq!(http("/metrics", 200), Some(2.0), "{m}");
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

/// The counters summed the samples of running sessions and added those of an ended
/// session only when the finisher had stored it, so between the two they dipped (a
/// Prometheus counter must never decrease). Scrapes across a session's end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_counters_never_decrease_across_a_session_end() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let server = start(&cfg).await;
    let addr = server.addr;
    let view = create(addr, &program(QUICK, 11)).await;
    let (name, _) = recording_path(&cfg, &view);
    let names = [
        "stagecal_samples_ingested_total",
        "stagecal_points_captured_total",
        "stagecal_samples_dropped_total",
        "stagecal_viewer_events_dropped_total",
        "stagecal_recorder_bytes_total",
    ];
    let mut last = [0.0; 5];
    let mut scrapes = 0;
    loop {
        let analyzed = server.app.store.get_run(&name).unwrap().is_some();
        let m = get(addr, "/metrics").await.text();
        scrapes += 1;
        for (i, n) in names.iter().enumerate() {
            let v = metric(&m, n).unwrap();
            assert!(
                v >= last[i],
                "{n} went from {} to {v} (scrape {scrapes})",
                last[i]
            );
            last[i] = v;
        }
        if analyzed {
            break;
        }
    }
    assert!(
        last[0] > 0.0 && last[4] > 0.0,
        "{last:?} after {scrapes} scrapes"
    );
    assert_eq!(server.shutdown().await.unwrap(), 0);
}
