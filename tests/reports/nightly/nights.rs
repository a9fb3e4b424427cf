//! Nights that are not the usual one: no recording, only an x run, a damaged store
//! row, an unusable recording; each is reported and the rest goes on.

use super::*;

#[test]
fn a_night_without_recordings_says_so() {
    let fx = fixture(&["paper-x.mcap"]);
    // The only recording was modified the day before: not in the period.
    set_mtime(
        &fx.recordings.join("paper-x.mcap"),
        local(night().pred_opt().unwrap(), 23, 0),
    );
    let s = make(&fx);
    assert!(s.nothing_to_report);
    assert_eq!(s.recordings, 0);
    assert!(
        s.to_text().starts_with("nothing to report"),
        "{}",
        s.to_text()
    );
    keep(&fx, "nothing");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(page.contains("Nothing to report: no recording in"), "page");
    assert!(read(&fx, "report.md").contains("Nothing to report"));
    let js = json(&fx);
    assert_eq!(js["runs"].as_array().unwrap().len(), 0);
    assert_eq!(js["nightly"]["recordings"].as_array().unwrap().len(), 0);
    assert_eq!(js["workspace_um"], Value::Null);
    // A missing recordings directory is a problem, not a failure.
    let mut o = options(&fx);
    o.recordings_dir = fx.recordings.join("missing");
    let s = generate(&o, None, &local(night(), 9, 0)).unwrap();
    assert!(s.nothing_to_report && s.problems == 1);
}

#[test]
fn a_night_with_only_an_x_run_has_no_workspace_and_says_why() {
    let fx = fixture(&["paper-x.mcap"]);
    make(&fx);
    let js = json(&fx);
    assert_eq!(js["workspace_um"], Value::Null);
    assert_eq!(js["nightly"]["workspace_note"], "only an x run, no y run");
    keep(&fx, "only-x");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(
        page.contains("<strong>Not computed:</strong> only an x run, no y run."),
        "page"
    );
    assert!(read(&fx, "report.md").contains("Workspace not computed: only an x run, no y run."));
    // One x run: the workspace chart has no night and says so.
    let ws = &js["nightly"]["trends"]["series"][4];
    assert_eq!(ws["metric"], "workspace");
    assert_eq!(ws["points"].as_array().unwrap().len(), 0);
    assert!(page.contains("No figure: no night between"));
}

#[test]
fn a_damaged_store_row_is_reported_and_the_rest_goes_on() {
    let fx = fixture(&SHIPPED);
    make(&fx);
    // A row of an older recording, outside the period but in the trend window.
    let store = Store::open(&fx.data).unwrap();
    let mut old = store.get_run("paper-x.mcap").unwrap().unwrap();
    old.recording = "old.mcap".into();
    old.file_mtime_ns = ns(local(night().pred_opt().unwrap(), 1, 0));
    store
        .put_run(&old, &stagecal::align::CaptureConfig::default())
        .unwrap();
    drop(store);
    let conn = rusqlite::Connection::open(fx.data.join("stagecal.sqlite")).unwrap();
    let n = conn
        .execute(
            "UPDATE runs SET report_json = 'not json' WHERE recording IN ('paper-y.mcap', 'old.mcap')",
            [],
        )
        .unwrap();
    assert_eq!(n, 2);
    drop(conn);
    let s = make(&fx);
    // paper-y is analyzed again (and its row repaired); the others come from the store.
    assert_eq!((s.from_store, s.analyzed, s.failed), (2, 1, 0));
    assert_eq!(s.problems, 2, "{s:?}");
    let js = json(&fx);
    let problems: Vec<&str> = js["nightly"]["problems"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    assert!(
        problems.iter().any(
            |p| p.starts_with("paper-y.mcap: the stored run cannot be read")
                && p.contains("report_json")
        ),
        "{problems:?}"
    );
    assert!(
        problems
            .iter()
            .any(|p| p.contains("'old.mcap'") && p.contains("left out of the trends")),
        "{problems:?}"
    );
    assert_eq!(js["runs"].as_array().unwrap().len(), 3);
    assert!(js["workspace_um"]["area_um2"].as_f64().unwrap() > 12000.0);
    keep(&fx, "damaged-row");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(page.contains("<h3>Results store (2)</h3>"), "page");
    assert!(page.contains("paper-y.mcap: the stored run cannot be read"));
    assert_eq!(s.outcome(), stagecal::cli::Outcome::Warnings);
    // The repaired row serves the next report; the old row is still damaged.
    let s = make(&fx);
    assert_eq!((s.from_store, s.problems), (3, 1));
}

#[test]
fn an_unusable_recording_is_listed_and_the_rest_goes_on() {
    let fx = fixture(&["paper-y.mcap"]);
    let junk = fx.recordings.join("junk.mcap");
    std::fs::write(&junk, b"this is not an MCAP file <&>").unwrap();
    set_mtime(&junk, local(night(), 3, 0));
    // Not a recording by name: ignored.
    std::fs::write(fx.recordings.join("notes.txt"), "x").unwrap();
    let s = make(&fx);
    assert_eq!((s.recordings, s.analyzed, s.failed), (2, 1, 1));
    assert_eq!(s.outcome(), stagecal::cli::Outcome::Warnings);
    let js = json(&fx);
    let recs = js["nightly"]["recordings"].as_array().unwrap();
    assert_eq!(recs[0]["name"], "junk.mcap");
    assert_eq!(recs[0]["source"], "failed");
    assert!(recs[0]["error"].as_str().unwrap().len() > 10);
    assert_eq!(js["runs"].as_array().unwrap().len(), 1);
    assert_eq!(js["nightly"]["workspace_note"], "only a y run, no x run");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(page.contains("<h3>Recordings not usable (1)</h3>"));
    assert!(page.contains("<code>junk.mcap</code>: "));
}
