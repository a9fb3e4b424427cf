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

/// The page's address without its slash (as a link or a person types it) redirects to
/// the page, and every relative link of the page, resolved as a browser resolves it
/// from where it ends up, is one of the night's files (served, 200): from the
/// slashless address they named `/api/v1/reports/report.json`, a 400.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_nightly_page_links_resolve_from_its_route_with_or_without_the_slash() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.out_dir = dir.path().join("reports");
    cfg.nightly.enabled = false;
    std::fs::create_dir_all(&cfg.daemon.recordings_dir).unwrap();
    for n in ["paper-x.mcap", "paper-y.mcap"] {
        std::fs::copy(format!("recordings/{n}"), cfg.daemon.recordings_dir.join(n)).unwrap();
    }
    let server = start(&cfg).await;
    let addr = server.addr;
    let r = post_empty(addr, "/api/v1/reports").await;
    assert_eq!(r.status, 201, "{}", r.text());
    let date = r.json()["date"].as_str().unwrap().to_string();
    let bare = format!("/api/v1/reports/{date}");
    let r = get(addr, &bare).await;
    assert_eq!(r.status, 308, "{}", r.text());
    let page_url = format!("{bare}/");
    assert_eq!(r.header("location"), Some(page_url.as_str()));
    let r = get(addr, &page_url).await;
    assert_eq!(r.status, 200, "{}", r.text());
    assert!(r.header("content-type").unwrap().starts_with("text/html"));
    let page = r.text();
    let mut files = Vec::new();
    for part in page.split("href=\"").skip(1) {
        let href = &part[..part.find('"').unwrap()];
        if href.starts_with('#') || href.contains("://") {
            continue;
        }
        // A relative link resolves against the page's directory, `page_url`.
        assert!(!href.starts_with('/'), "an absolute link {href}");
        files.push(href.to_string());
    }
    files.sort();
    files.dedup();
    for want in ["report.json", "report.md", "points.csv", "compensation.csv"] {
        assert!(
            files.iter().any(|f| f == want),
            "no link to {want}: {files:?}"
        );
    }
    for f in &files {
        let r = get(addr, &format!("{page_url}{f}")).await;
        assert_eq!(r.status, 200, "{page_url}{f}: {}", r.text());
        assert!(!r.body.is_empty(), "{f}");
    }
    // A date without a report is still a 404 there, and a malformed one a 400.
    assert_eq!(get(addr, "/api/v1/reports/2000-01-01").await.status, 404);
    assert_eq!(get(addr, "/api/v1/reports/2000-01-01/").await.status, 404);
    assert_eq!(get(addr, "/api/v1/reports/20000101/").await.status, 400);
}
