//! What the daemon writes, serves and lists stays in its own directories: a symbolic
//! link planted in the recordings directory or the nightly output directory (to a
//! file or a directory outside) is never rewritten through, served, listed or written
//! into; and a recording a writer still holds is never read as a finished one, by any
//! of its names (a hard link shares the writer's lock).

use super::*;
use std::os::unix::fs::symlink;

fn digest(p: &std::path::Path) -> (Vec<u8>, std::time::SystemTime) {
    (
        std::fs::read(p).unwrap(),
        std::fs::metadata(p).unwrap().modified().unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn links_in_the_daemons_directories_lead_nowhere() {
    let dir = tempfile::tempdir().unwrap();
    let outside = dir.path().join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.out_dir = dir.path().join("reports");
    cfg.nightly.enabled = false;
    let rec = &cfg.daemon.recordings_dir;
    std::fs::create_dir_all(rec).unwrap();
    std::fs::create_dir_all(&cfg.nightly.out_dir).unwrap();

    // A truncated recording outside, linked into the recordings directory; and one
    // truncated in the directory itself, which recovery does rewrite.
    let whole = std::fs::read("recordings/paper-x.mcap").unwrap();
    let cut = &whole[..whole.len() / 2];
    let out_rec = outside.join("trunc.mcap");
    std::fs::write(&out_rec, cut).unwrap();
    symlink(&out_rec, rec.join("linked.mcap")).unwrap();
    std::fs::write(rec.join("own.mcap"), cut).unwrap();
    let secret = outside.join("secret.txt");
    std::fs::write(&secret, "not a report").unwrap();
    symlink(&secret, rec.join("secret.mcap")).unwrap();
    // The nightly directory: a night whose page is a link, and a night that is one.
    let night = cfg.nightly.out_dir.join("2026-12-21");
    std::fs::create_dir_all(&night).unwrap();
    let other = outside.join("other.txt");
    std::fs::write(&other, "another file").unwrap();
    symlink(&other, night.join("report.md")).unwrap();
    let out_night = outside.join("night");
    std::fs::create_dir_all(&out_night).unwrap();
    std::fs::write(out_night.join("index.html"), "outside page").unwrap();
    symlink(&out_night, cfg.nightly.out_dir.join("2026-12-22")).unwrap();
    let before = (
        digest(&out_rec),
        digest(&secret),
        digest(&out_night.join("index.html")),
        digest(&other),
    );

    let server = start(&cfg).await;
    let addr = server.addr;

    // Recovery rewrote its own file, and not the one behind the link.
    assert!(
        info(&rec.join("own.mcap")).unwrap().complete,
        "own.mcap recovered"
    );
    assert_eq!(
        digest(&out_rec),
        before.0,
        "the linked recording was rewritten"
    );

    // Neither listed nor served.
    let list = get(addr, "/api/v1/recordings").await.json();
    let names: Vec<&str> = list["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|r| r["name"].as_str())
        .collect();
    assert_eq!(names, ["own.mcap"], "{list}");
    for path in [
        "/api/v1/recordings/linked.mcap",
        "/api/v1/recordings/secret.mcap",
        "/api/v1/recordings/linked.mcap/report",
        "/api/v1/reports/2026-12-21/report.md",
        "/api/v1/reports/2026-12-22/",
        "/api/v1/reports/2026-12-22/index.html",
        "/api/v1/reports/2026-12-22",
    ] {
        let r = get(addr, path).await;
        assert_eq!(r.status, 404, "{path}: {} {}", r.status, r.text());
        assert!(
            !r.text().contains("not a report") && !r.text().contains("outside page"),
            "{path}"
        );
    }
    let reports = get(addr, "/api/v1/reports").await.json();
    assert!(
        !reports.to_string().contains("2026-12-22") && !reports.to_string().contains("2026-12-21"),
        "{reports}"
    );

    // A report of the linked night is refused, naming the link, and writes nothing
    // outside; one of the night with a linked file likewise.
    for date in ["2026-12-22", "2026-12-21"] {
        let r = post(addr, "/api/v1/reports", &json!({ "date": date })).await;
        assert!(r.status >= 400, "{date}: {} {}", r.status, r.text());
        assert!(r.text().contains("symbolic link"), "{date}: {}", r.text());
    }
    assert_eq!(
        (
            digest(&secret),
            digest(&out_night.join("index.html")),
            digest(&other)
        ),
        (before.1, before.2, before.3),
        "a report wrote through a link"
    );
    assert_eq!(
        std::fs::read_dir(&out_night).unwrap().count(),
        1,
        "files written outside"
    );
    assert_eq!(server.shutdown().await.unwrap(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_being_written_is_nobodys_finished_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.nightly.out_dir = dir.path().join("reports");
    cfg.nightly.enabled = false;
    let server = start(&cfg).await;
    let addr = server.addr;
    let created = post(
        addr,
        "/api/v1/sessions",
        &json!({"source": {"kind": "sim", "preset": "paper-x", "speed": 1.0, "seed": 4,
                            "sample_rate_hz": 2048}, "record": true}),
    )
    .await;
    assert_eq!(created.status, 201, "{}", created.text());
    let v = created.json();
    let id = v["id"].as_str().unwrap().to_string();
    let name = v["recording"].as_str().unwrap().to_string();
    let path = cfg.daemon.recordings_dir.join(&name);
    wait_for("a few points", LONG, || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["progress"]["points"].as_u64().unwrap_or(0) >= 2).then_some(())
    })
    .await;
    // Another name of the same file: the writer's lock is the file's.
    std::fs::hard_link(&path, cfg.daemon.recordings_dir.join("alias.mcap")).unwrap();
    for route in [
        format!("/api/v1/recordings/{name}"),
        "/api/v1/recordings/alias.mcap".to_string(),
        "/api/v1/recordings/alias.mcap/report".to_string(),
    ] {
        let r = get(addr, &route).await;
        assert_eq!(r.status, 409, "{route}: {}", r.text());
    }
    // A report made meanwhile leaves it out as still being recorded, not truncated.
    let r = post(addr, "/api/v1/reports", &json!({})).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let date = r.json()["date"].as_str().unwrap().to_string();
    let md = std::fs::read_to_string(cfg.nightly.out_dir.join(&date).join("report.md")).unwrap();
    assert!(md.contains("still being recorded"), "{md}");
    assert!(!md.contains("truncated"), "{md}");
    let r = post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(get(addr, "/api/v1/recordings/alias.mcap").await.status, 200);
    assert_eq!(server.shutdown().await.unwrap(), 0);
}
