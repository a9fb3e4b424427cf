//! `POST /api/v1/reports` with a body: the day (or the night) asked for is the one
//! reported and filed; a malformed body is a 400 naming its field, a date after today
//! a 422; no body is the 24 hours ending now, under today.

use super::*;
use chrono::{Days, Local, TimeZone};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_report_request_makes_the_report_of_the_date_it_names() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.out_dir = dir.path().join("reports");
    cfg.nightly.enabled = false;
    // One recording, last written yesterday at noon (local time).
    let today = Local::now().date_naive();
    let yesterday = today.checked_sub_days(Days::new(1)).unwrap();
    let noon = Local
        .from_local_datetime(&yesterday.and_hms_opt(12, 0, 0).unwrap())
        .earliest()
        .unwrap();
    std::fs::create_dir_all(&cfg.daemon.recordings_dir).unwrap();
    let rec = cfg.daemon.recordings_dir.join("old.mcap");
    std::fs::copy("recordings/paper-resolution-x.mcap", &rec).unwrap();
    std::fs::File::options()
        .write(true)
        .open(&rec)
        .unwrap()
        .set_modified(noon.into())
        .unwrap();
    let server = start(&cfg).await;
    let addr = server.addr;
    let make = |body: Value| async move { post(addr, "/api/v1/reports", &body).await };

    // Yesterday: the recording is in it, and the report is filed under yesterday.
    let r = make(json!({ "date": yesterday.to_string() })).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let s = r.json();
    assert_eq!(s["date"], yesterday.to_string(), "{s}");
    assert_eq!(s["recordings"], 1, "{s}");
    assert!(
        cfg.nightly
            .out_dir
            .join(yesterday.to_string())
            .join("index.html")
            .is_file(),
        "{s}"
    );
    // Today's calendar day: not in it.
    let r = make(json!({ "date": today.to_string(), "period": "day" })).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let s = r.json();
    assert_eq!(
        (s["date"].as_str(), s["recordings"].as_u64()),
        (Some(today.to_string().as_str()), Some(0)),
        "{s}"
    );
    // The night of yesterday (02:00 the day before to 02:00 yesterday): not in it.
    let r = make(json!({ "date": yesterday.to_string(), "period": "night" })).await;
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["recordings"], 0, "{}", r.text());
    // The night of today (02:00 yesterday to 02:00 today): in it.
    let r = make(json!({ "period": "night" })).await;
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["recordings"], 1, "{}", r.text());
    // No body: the 24 hours ending now, filed under today.
    let r = post_empty(addr, "/api/v1/reports").await;
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["date"], today.to_string(), "{}", r.text());
    assert!(
        r.json()["period"].as_str().unwrap().contains("24h"),
        "{}",
        r.text()
    );

    // Refused, naming the field: nothing is written.
    let before = std::fs::read_dir(&cfg.nightly.out_dir).unwrap().count();
    let date = Some("date");
    for (body, status, names, field) in [
        (
            json!({"date": "2026-12-32"}),
            400,
            "date = \"2026-12-32\"",
            date,
        ),
        (
            json!({"date": "15.12.2026"}),
            400,
            "date = \"15.12.2026\"",
            date,
        ),
        (json!({"date": 20261215}), 400, "date = 20261215", date),
        (
            json!({"period": "week"}),
            400,
            "period = \"week\"",
            Some("period"),
        ),
        (
            json!({"day": "2026-12-15"}),
            400,
            "unknown field \"day\"",
            Some("day"),
        ),
        (json!(["2026-12-15"]), 400, "must be a JSON object", None),
        (json!({"date": "2200-01-01"}), 422, "after today", date),
        (
            json!({"date": "2999-01-01"}),
            422,
            "from 1970-01-02 to 2262-04-10",
            date,
        ),
        (
            json!({"date": "1600-01-01"}),
            422,
            "from 1970-01-02 to 2262-04-10",
            date,
        ),
    ] {
        let r = make(body.clone()).await;
        let msg = assert_error_field(&r, status, field, &body.to_string());
        assert!(msg.contains(names), "{body}: {msg}");
    }
    let r = request(addr, "POST", "/api/v1/reports", &[], Some(b"{\"date\":")).await;
    assert_error_field(&r, 400, None, "truncated JSON");
    assert_eq!(
        std::fs::read_dir(&cfg.nightly.out_dir).unwrap().count(),
        before,
        "a refused request wrote a report"
    );
    server.shutdown().await.unwrap();
}
