//! The results store on real SQLite files in temporary directories: migrations,
//! reopening, WAL, a database newer than the code, sessions, runs, damaged rows,
//! concurrent use, and the row of a real replayed run.

use rusqlite::Connection;
use stagecal::store::{
    migrations::SUPPORTED_VERSION, RunRow, SessionRow, SessionUpdate, Store, StoreError, DB_FILE,
};
use std::path::Path;
use std::sync::Arc;

fn session(id: &str, created_ns: u64, state: &str) -> SessionRow {
    SessionRow {
        id: id.into(),
        kind: "program".into(),
        state: state.into(),
        source_json: r#"{"sim":{"program":"paper-x"}}"#.into(),
        record: true,
        recording: None,
        created_ns,
        updated_ns: created_ns,
        report_json: None,
        error: None,
        operator: None,
        notes: None,
    }
}

fn run(recording: &str, started_ns: u64, ratio: f64) -> RunRow {
    RunRow {
        recording: recording.into(),
        session_id: Some(format!("session-of-{recording}")),
        axis: "x".into(),
        started_ns,
        file_size: 1234,
        file_mtime_ns: started_ns + 10,
        analyzed_ns: started_ns + 20,
        report_json: format!(r#"{{"recording":"{recording}","ratio":{ratio}}}"#),
        ratio: Some(ratio),
        ratio_ci_lo: Some(ratio - 0.001),
        ratio_ci_hi: Some(ratio + 0.001),
        stroke_input_um: Some(350.0),
        stroke_output_um: Some(109.4),
        sd_x_um: Some(0.35),
        sd_y_um: None,
        sd_z_um: Some(0.12),
        natural_frequency_hz: None,
        warnings: 2,
    }
}

/// A second, raw connection to the store's file, as a person with `sqlite3` would have.
fn raw(dir: &Path) -> Connection {
    Connection::open(dir.join(DB_FILE)).unwrap()
}

fn columns(conn: &Connection, table: &str) -> Vec<String> {
    let mut stmt = conn
        .prepare(&format!(
            "SELECT name FROM pragma_table_info('{table}') ORDER BY cid"
        ))
        .unwrap();
    let names = stmt.query_map([], |r| r.get(0)).unwrap();
    names.collect::<Result<_, _>>().unwrap()
}

#[test]
fn empty_directory_migrates_to_the_current_schema() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("data/nested");
    let store = Store::open(&dir).unwrap();
    assert_eq!(store.path(), Some(dir.join(DB_FILE).as_path()));
    assert!(dir.join(DB_FILE).is_file());
    assert_eq!(store.schema_version().unwrap(), SUPPORTED_VERSION);
    assert_eq!(SUPPORTED_VERSION, 7);

    let conn = raw(&dir);
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    assert_eq!(version, SUPPORTED_VERSION);
    assert_eq!(
        columns(&conn, "sessions"),
        [
            "id",
            "kind",
            "state",
            "source_json",
            "record",
            "recording",
            "created_ns",
            "updated_ns",
            "report_json",
            "error",
            "operator",
            "notes",
            "station",
            "revision"
        ]
    );
    assert_eq!(
        columns(&conn, "outbox"),
        ["seq", "kind", "key", "enqueued_ns"]
    );
    assert_eq!(
        columns(&conn, "uploads"),
        [
            "recording",
            "queued_ns",
            "attempts",
            "last_error",
            "size",
            "sha256",
            "mtime_ns",
            "object",
            "verified_ns",
            "removed_ns",
            "gone_ns",
            "started"
        ]
    );
    assert_eq!(
        columns(&conn, "users"),
        ["name", "role", "token_id", "salt", "digest", "created_ns"]
    );
    assert_eq!(
        columns(&conn, "certificates"),
        [
            "number",
            "state",
            "request",
            "recordings",
            "replaces",
            "drafted_by",
            "drafted_ns",
            "signed_by",
            "signer_role",
            "signed_ns",
            "pdf",
            "pdf_sha256"
        ]
    );
    assert_eq!(
        columns(&conn, "runs"),
        [
            "recording",
            "session_id",
            "axis",
            "started_ns",
            "file_size",
            "file_mtime_ns",
            "analyzed_ns",
            "report_json",
            "ratio",
            "ratio_ci_lo",
            "ratio_ci_hi",
            "stroke_input_um",
            "stroke_output_um",
            "sd_x_um",
            "sd_y_um",
            "sd_z_um",
            "natural_frequency_hz",
            "warnings",
            "station"
        ]
    );
    assert_eq!(
        columns(&conn, "run_revisions"),
        [
            "recording",
            "revision",
            "analyzed_ns",
            "report_json",
            "capture_json",
            "software"
        ]
    );
}

#[test]
fn reopen_keeps_data_and_version() {
    let tmp = tempfile::tempdir().unwrap();
    {
        let store = Store::open(tmp.path()).unwrap();
        store
            .insert_session(&session("s1", 100, "finished"))
            .unwrap();
        store
            .put_run(
                &run("a.mcap", 1_000, 0.3125),
                &stagecal::align::CaptureConfig::default(),
            )
            .unwrap();
    }
    let store = Store::open(tmp.path()).unwrap();
    assert_eq!(store.schema_version().unwrap(), SUPPORTED_VERSION);
    assert_eq!(
        store.get_session("s1").unwrap(),
        Some(session("s1", 100, "finished"))
    );
    assert_eq!(
        store.get_run("a.mcap").unwrap(),
        Some(run("a.mcap", 1_000, 0.3125))
    );
}

#[test]
fn journal_mode_is_wal() {
    let tmp = tempfile::tempdir().unwrap();
    let _store = Store::open(tmp.path()).unwrap();
    // WAL is a property of the file: a fresh connection that sets nothing sees it.
    let mode: String = raw(tmp.path())
        .query_row("PRAGMA journal_mode", [], |r| r.get(0))
        .unwrap();
    assert_eq!(mode, "wal");
}

#[test]
fn database_newer_than_the_code_is_too_new_and_left_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let future = SUPPORTED_VERSION + 1;
    raw(tmp.path())
        .pragma_update(None, "user_version", future)
        .unwrap();
    let err = Store::open(tmp.path()).unwrap_err();
    assert!(
        matches!(err, StoreError::TooNew { found, supported } if found == future && supported == SUPPORTED_VERSION),
        "{err:?}"
    );
    let conn = raw(tmp.path());
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    let tables: i64 = conn
        .query_row("SELECT count(*) FROM sqlite_schema", [], |r| r.get(0))
        .unwrap();
    let mode: String = conn
        .query_row("PRAGMA journal_mode", [], |r| r.get(0))
        .unwrap();
    assert_eq!(
        (version, tables),
        (future, 0),
        "not downgraded, nothing created"
    );
    assert_eq!(mode, "delete", "journal mode not changed either");
}

#[test]
fn a_file_that_is_not_a_database_is_an_open_error() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join(DB_FILE),
        b"this is a text file, not SQLite, long enough to have a header",
    )
    .unwrap();
    let err = Store::open(tmp.path()).unwrap_err();
    assert!(
        matches!(&err, StoreError::Open { path, .. } if path.ends_with(DB_FILE)),
        "{err:?}"
    );
}

#[test]
fn a_data_dir_that_is_a_file_is_a_create_dir_error() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let err = Store::open(&file).unwrap_err();
    assert!(
        matches!(&err, StoreError::CreateDir { path, .. } if path == &file),
        "{err:?}"
    );
}

#[test]
fn sessions_insert_update_get_list_and_filter_by_state() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    store
        .insert_session(&session("old", 100, "finished"))
        .unwrap();
    store
        .insert_session(&session("mid", 200, "running"))
        .unwrap();
    let mut newest = session("new", 300, "running");
    newest.kind = "interactive".into();
    newest.record = false;
    store.insert_session(&newest).unwrap();

    let ids = |rows: Vec<SessionRow>| rows.into_iter().map(|s| s.id).collect::<Vec<_>>();
    assert_eq!(ids(store.list_sessions().unwrap()), ["new", "mid", "old"]);
    assert_eq!(
        ids(store.sessions_in_state("running").unwrap()),
        ["new", "mid"]
    );
    assert!(store.sessions_in_state("failed").unwrap().is_empty());
    assert_eq!(store.get_session("new").unwrap(), Some(newest.clone()));
    assert_eq!(store.get_session("nope").unwrap(), None);

    store
        .update_session(&SessionUpdate {
            id: "mid".into(),
            state: "finished".into(),
            updated_ns: 250,
            recording: Some("mid.mcap".into()),
            report_json: Some(r#"{"format":"stagecal-report/1","runs":[]}"#.into()),
            error: None,
        })
        .unwrap();
    let mid = store.get_session("mid").unwrap().unwrap();
    assert_eq!(mid.state, "finished");
    assert_eq!(mid.updated_ns, 250);
    assert_eq!(mid.created_ns, 200, "creation time unchanged");
    assert_eq!(mid.recording.as_deref(), Some("mid.mcap"));
    assert_eq!(
        mid.report_json.as_deref(),
        Some(r#"{"format":"stagecal-report/1","runs":[]}"#)
    );
    assert_eq!(mid.error, None);
    assert_eq!(ids(store.sessions_in_state("running").unwrap()), ["new"]);
    assert_eq!(
        ids(store.sessions_in_state("finished").unwrap()),
        ["mid", "old"]
    );

    // A duplicate id changes nothing.
    let err = store
        .insert_session(&session("new", 999, "failed"))
        .unwrap_err();
    assert!(
        matches!(&err, StoreError::Duplicate { id } if id == "new"),
        "{err:?}"
    );
    assert_eq!(store.get_session("new").unwrap(), Some(newest));

    let err = store
        .update_session(&SessionUpdate {
            id: "ghost".into(),
            state: "stopped".into(),
            updated_ns: 1,
            recording: None,
            report_json: None,
            error: None,
        })
        .unwrap_err();
    assert!(
        matches!(&err, StoreError::NotFound { id } if id == "ghost"),
        "{err:?}"
    );
}

#[test]
fn put_run_replaces_the_run_of_the_same_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    store
        .put_run(
            &run("a.mcap", 1_000, 0.3125),
            &stagecal::align::CaptureConfig::default(),
        )
        .unwrap();
    let mut again = run("a.mcap", 1_000, 0.3130);
    again.file_size = 4321;
    again.session_id = None;
    again.sd_z_um = None;
    again.warnings = 0;
    assert_eq!(
        store
            .put_run(&again, &stagecal::align::CaptureConfig::default())
            .unwrap(),
        2
    );
    assert_eq!(store.get_run("a.mcap").unwrap(), Some(again.clone()));
    assert_eq!(store.list_runs(None, None).unwrap().rows, [again.clone()]);
    assert_eq!(store.get_run("b.mcap").unwrap(), None);
    // The run replaced is kept as the recording's first revision.
    let revs = store.run_revisions("a.mcap").unwrap();
    assert_eq!(revs.len(), 2);
    assert_eq!(
        revs[0].report_json,
        run("a.mcap", 1_000, 0.3125).report_json
    );
    assert_eq!(revs[1].report_json, again.report_json);
}

#[test]
fn a_version_5_database_keeps_its_runs_as_their_first_revisions() {
    use stagecal::store::migrations::MIGRATIONS;
    let tmp = tempfile::tempdir().unwrap();
    let old = run("old.mcap", 1_000, 0.3125);
    {
        let conn = raw(tmp.path());
        for m in &MIGRATIONS[..5] {
            conn.execute_batch(m).unwrap();
        }
        conn.pragma_update(None, "user_version", 5).unwrap();
        conn.execute(
            "INSERT INTO runs (recording, axis, started_ns, file_size, file_mtime_ns, analyzed_ns, report_json, warnings)
             VALUES (?1, 'x', 1000, 10, 20, 30, ?2, 0)",
            rusqlite::params![old.recording, old.report_json],
        )
        .unwrap();
    }
    let store = Store::open(tmp.path()).unwrap();
    assert_eq!(store.schema_version().unwrap(), SUPPORTED_VERSION);
    let revs = store.run_revisions("old.mcap").unwrap();
    assert_eq!(
        revs.iter()
            .map(|r| (r.revision, r.analyzed_ns, r.report_json.as_str()))
            .collect::<Vec<_>>(),
        [(1, 30, old.report_json.as_str())]
    );
    // Recorded in the audit log once, however often the store is opened.
    drop(store);
    let store = Store::open(tmp.path()).unwrap();
    let log = store.audit().unwrap();
    let records: Vec<_> = log
        .iter()
        .filter_map(stagecal::store::Recorded::in_entry)
        .collect();
    assert_eq!(records, [stagecal::store::Recorded::of(&revs[0])]);
    // A revision of an older store kept no capture settings, and its record says none.
    assert_eq!((&revs[0].capture_json, &revs[0].software), (&None, &None));
    assert_eq!((&records[0].capture, &records[0].software), (&None, &None));
    // The same report again is that revision; another is the second, recorded.
    assert_eq!(
        store
            .put_run(&old, &stagecal::align::CaptureConfig::default())
            .unwrap(),
        1
    );
    assert_eq!(
        store
            .put_run(
                &run("old.mcap", 1_000, 0.3130),
                &stagecal::align::CaptureConfig::default()
            )
            .unwrap(),
        2
    );
    let log = store.audit().unwrap();
    stagecal::store::check_chain(&log).unwrap();
    assert_eq!(
        log.iter()
            .filter_map(stagecal::store::Recorded::in_entry)
            .map(|r| r.revision)
            .collect::<Vec<_>>(),
        [1, 2]
    );
    let second = &store.run_revisions("old.mcap").unwrap()[1];
    assert_eq!(
        second.capture_json.as_deref(),
        Some(
            serde_json::to_string(&stagecal::align::CaptureConfig::default())
                .unwrap()
                .as_str()
        )
    );
}

#[test]
fn figures_that_are_not_finite_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    let mut bad = run("a.mcap", 1, 0.3);
    bad.sd_y_um = Some(f64::NAN);
    let err = store
        .put_run(&bad, &stagecal::align::CaptureConfig::default())
        .unwrap_err();
    assert!(
        matches!(
            err,
            StoreError::Invalid {
                column: "sd_y_um",
                ..
            }
        ),
        "{err:?}"
    );
    let mut late = run("a.mcap", 1, 0.3);
    late.analyzed_ns = u64::MAX;
    let err = store
        .put_run(&late, &stagecal::align::CaptureConfig::default())
        .unwrap_err();
    assert!(
        matches!(
            err,
            StoreError::Invalid {
                column: "analyzed_ns",
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(store.get_run("a.mcap").unwrap(), None);
}

#[test]
fn list_runs_filters_by_start_time_oldest_first() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    // Inserted out of order; listed by started_ns.
    for (name, t) in [
        ("c.mcap", 300),
        ("a.mcap", 100),
        ("d.mcap", 400),
        ("b.mcap", 200),
    ] {
        store
            .put_run(
                &run(name, t, 0.31),
                &stagecal::align::CaptureConfig::default(),
            )
            .unwrap();
    }
    let names = |since, until| {
        let list = store.list_runs(since, until).unwrap();
        assert!(list.problems.is_empty(), "{:?}", list.problems);
        list.rows
            .into_iter()
            .map(|r| r.recording)
            .collect::<Vec<_>>()
    };
    assert_eq!(names(None, None), ["a.mcap", "b.mcap", "c.mcap", "d.mcap"]);
    // [since, until): since inclusive, until exclusive.
    assert_eq!(names(Some(200), Some(400)), ["b.mcap", "c.mcap"]);
    assert_eq!(names(Some(201), None), ["c.mcap", "d.mcap"]);
    assert_eq!(names(None, Some(200)), ["a.mcap"]);
    assert!(names(Some(400), Some(400)).is_empty());
    assert!(names(Some(500), Some(100)).is_empty());
}

#[test]
fn damaged_rows_are_reported_and_the_others_still_come_back() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    for (name, t) in [
        ("good1.mcap", 100),
        ("json.mcap", 200),
        ("text.mcap", 300),
        ("good2.mcap", 400),
        ("start.mcap", 500),
    ] {
        store
            .put_run(
                &run(name, t, 0.31),
                &stagecal::align::CaptureConfig::default(),
            )
            .unwrap();
    }
    store
        .insert_session(&session("s-ok", 1, "finished"))
        .unwrap();
    store
        .insert_session(&session("s-bad", 2, "finished"))
        .unwrap();

    // Damage by hand through a second connection while the store is open.
    let conn = raw(tmp.path());
    conn.execute(
        "UPDATE runs SET report_json = 'not json' WHERE recording = 'json.mcap'",
        [],
    )
    .unwrap();
    conn.execute(
        "UPDATE runs SET ratio = 'abc' WHERE recording = 'text.mcap'",
        [],
    )
    .unwrap();
    conn.execute(
        "UPDATE runs SET started_ns = 'yesterday' WHERE recording = 'start.mcap'",
        [],
    )
    .unwrap();
    conn.execute(
        "UPDATE sessions SET created_ns = 'soon' WHERE id = 's-bad'",
        [],
    )
    .unwrap();

    let list = store.list_runs(None, None).unwrap();
    let names: Vec<_> = list.rows.iter().map(|r| r.recording.as_str()).collect();
    assert_eq!(names, ["good1.mcap", "good2.mcap"]);
    assert_eq!(list.problems.len(), 3, "{:#?}", list.problems);
    let has = |needle: &[&str]| {
        list.problems
            .iter()
            .any(|p| needle.iter().all(|n| p.contains(n)))
    };
    assert!(
        has(&["'json.mcap'", "column report_json", "not valid JSON"]),
        "{:#?}",
        list.problems
    );
    assert!(
        has(&["'text.mcap'", "column ratio", "the text 'abc'"]),
        "{:#?}",
        list.problems
    );
    assert!(
        has(&["'start.mcap'", "rowid", "column started_ns", "'yesterday'"]),
        "{:#?}",
        list.problems
    );

    // A window: the row whose start is damaged cannot be placed, so it is reported.
    let window = store.list_runs(Some(350), Some(450)).unwrap();
    assert_eq!(window.rows.len(), 1);
    assert_eq!(window.rows[0].recording, "good2.mcap");
    assert_eq!(window.problems.len(), 1);
    assert!(window.problems[0].contains("'start.mcap'"));

    // Single-row reads say Corrupt; undamaged rows read as before.
    let err = store.get_run("json.mcap").unwrap_err();
    assert!(
        matches!(&err, StoreError::Corrupt { what } if what.contains("report_json")),
        "{err:?}"
    );
    assert!(store.get_run("good1.mcap").unwrap().is_some());
    let err = store.get_session("s-bad").unwrap_err();
    assert!(
        matches!(&err, StoreError::Corrupt { what } if what.contains("'s-bad'") && what.contains("created_ns")),
        "{err:?}"
    );
    assert!(store.get_session("s-ok").unwrap().is_some());
}

#[test]
fn one_store_from_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Arc::new(Store::open(tmp.path()).unwrap());
    let threads: Vec<_> = (0..2)
        .map(|t| {
            let store = Arc::clone(&store);
            std::thread::spawn(move || {
                for i in 0..50u64 {
                    let id = format!("t{t}-{i}");
                    store
                        .insert_session(&session(&id, i * 2 + t, "running"))
                        .unwrap();
                    store
                        .put_run(
                            &run(&format!("{id}.mcap"), i * 2 + t, 0.31),
                            &stagecal::align::CaptureConfig::default(),
                        )
                        .unwrap();
                    store
                        .update_session(&SessionUpdate {
                            id: id.clone(),
                            state: "finished".into(),
                            updated_ns: i * 2 + t + 1,
                            recording: Some(format!("{id}.mcap")),
                            report_json: None,
                            error: None,
                        })
                        .unwrap();
                    // Reads interleave with the other thread's writes.
                    assert!(store.get_session(&id).unwrap().is_some());
                    assert!(!store.list_runs(None, None).unwrap().rows.is_empty());
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    assert_eq!(store.sessions_in_state("finished").unwrap().len(), 100);
    let runs = store.list_runs(None, None).unwrap();
    assert_eq!(runs.rows.len(), 100);
    assert!(runs
        .rows
        .windows(2)
        .all(|w| w[0].started_ns <= w[1].started_ns));
}

#[test]
fn two_stores_on_one_file_from_two_threads() {
    // Two connections (as two processes would have) contend for the write lock: WAL
    // and the busy timeout make both succeed.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    Store::open(&dir).unwrap();
    let threads: Vec<_> = (0..2u64)
        .map(|t| {
            let dir = dir.clone();
            std::thread::spawn(move || {
                let store = Store::open(&dir).unwrap();
                for i in 0..50u64 {
                    store
                        .put_run(
                            &run(&format!("t{t}-{i}.mcap"), i, 0.31),
                            &stagecal::align::CaptureConfig::default(),
                        )
                        .unwrap();
                    store.list_runs(Some(i), None).unwrap();
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    assert_eq!(
        Store::open(&dir)
            .unwrap()
            .list_runs(None, None)
            .unwrap()
            .rows
            .len(),
        100
    );
}

#[test]
fn from_run_of_a_real_replay_keeps_the_runs_figures() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
    let report = stagecal::pipeline::replay::replay_file(
        &path,
        &stagecal::align::CaptureConfig::default(),
        &|_| {},
    )
    .unwrap();
    let meta = std::fs::metadata(&path).unwrap();
    let row = RunRow::from_run(
        "paper-x.mcap",
        1_765_620_900_000_000_000,
        meta.len(),
        42,
        43,
        &report,
    );

    let stats = &report.stats;
    assert_eq!(row.recording, "paper-x.mcap");
    assert_eq!(row.session_id.as_deref(), Some(report.session_id.as_str()));
    assert_eq!(row.axis, "x");
    assert_eq!(row.file_size, meta.len());
    assert_eq!(
        (row.started_ns, row.file_mtime_ns, row.analyzed_ns),
        (1_765_620_900_000_000_000, 42, 43)
    );
    assert!(stats.ratio.slope.is_some(), "the paper's x run has a ratio");
    assert_eq!(row.ratio, stats.ratio.slope);
    assert_eq!(row.ratio_ci_lo, stats.ratio.slope_ci95.map(|c| c[0]));
    assert_eq!(row.ratio_ci_hi, stats.ratio.slope_ci95.map(|c| c[1]));
    assert_eq!(row.stroke_input_um, stats.stroke_um.input);
    assert_eq!(row.stroke_output_um, stats.stroke_um.output);
    assert_eq!(row.sd_x_um, stats.errors.x.map(|e| e.sd_um));
    assert_eq!(row.sd_y_um, stats.errors.y.map(|e| e.sd_um));
    assert_eq!(row.sd_z_um, stats.errors.z.map(|e| e.sd_um));
    assert_eq!(
        row.natural_frequency_hz,
        report.dynamics.natural_frequency_hz
    );
    assert_eq!(row.warnings as usize, stats.warnings.len());
    let back: stagecal::report::RunReport = serde_json::from_str(&row.report_json).unwrap();
    assert_eq!(back, report);

    // Through the database and back, unchanged.
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    store
        .put_run(&row, &stagecal::align::CaptureConfig::default())
        .unwrap();
    drop(store);
    let store = Store::open(tmp.path()).unwrap();
    assert_eq!(store.get_run("paper-x.mcap").unwrap(), Some(row));
}

#[test]
fn operator_and_notes_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = session("s1", 100, "running");
    s.operator = Some("A. Meier".into());
    s.notes = Some("re-clamped\nroom 20.4 °C".into());
    {
        let store = Store::open(tmp.path()).unwrap();
        store.insert_session(&s).unwrap();
        store
            .update_session(&SessionUpdate {
                id: "s1".into(),
                state: "finished".into(),
                updated_ns: 200,
                recording: None,
                report_json: None,
                error: None,
            })
            .unwrap();
    }
    let store = Store::open(tmp.path()).unwrap();
    let got = store.get_session("s1").unwrap().unwrap();
    assert_eq!(got.operator, s.operator);
    assert_eq!(got.notes, s.notes);
    assert_eq!(store.list_sessions().unwrap()[0].notes, s.notes);
}

#[test]
fn a_version_1_database_opens_and_gains_operator_and_notes() {
    use stagecal::store::migrations::MIGRATIONS;
    let tmp = tempfile::tempdir().unwrap();
    {
        // A database as the previous release left it: schema 1 and a session row.
        let conn = raw(tmp.path());
        conn.execute_batch(MIGRATIONS[0]).unwrap();
        conn.pragma_update(None, "user_version", 1).unwrap();
        conn.execute(
            "INSERT INTO sessions (id, kind, state, source_json, record, recording, created_ns, updated_ns, report_json, error)
             VALUES ('old', 'program', 'finished', '{\"kind\":\"sim\"}', 1, 'old.mcap', 10, 20, NULL, NULL)",
            [],
        )
        .unwrap();
        assert!(!columns(&conn, "sessions").contains(&"operator".to_string()));
    }
    let store = Store::open(tmp.path()).unwrap();
    assert_eq!(store.schema_version().unwrap(), SUPPORTED_VERSION);
    let old = store.get_session("old").unwrap().unwrap();
    assert_eq!(
        (old.recording.as_deref(), old.created_ns),
        (Some("old.mcap"), 10)
    );
    assert_eq!((old.operator, old.notes), (None, None));
    let mut s = session("new", 30, "running");
    s.operator = Some("B. Kim".into());
    store.insert_session(&s).unwrap();
    let list = store.list_sessions().unwrap();
    assert_eq!(
        list.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(),
        ["new", "old"]
    );
    assert_eq!(list[0].operator.as_deref(), Some("B. Kim"));
    drop(store);
    let conn = raw(tmp.path());
    assert_eq!(
        columns(&conn, "sessions")[10..],
        ["operator", "notes", "station", "revision"].map(String::from)
    );
    // The old row names no station (it was written before one was named) and has had
    // no update counted.
    let (station, revision): (Option<String>, i64) = conn
        .query_row(
            "SELECT station, revision FROM sessions WHERE id = 'old'",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert_eq!((station, revision), (None, 0));
}

#[test]
fn a_new_store_is_its_owners_alone_and_an_existing_one_keeps_its_mode() {
    use std::os::unix::fs::PermissionsExt;
    let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path()).unwrap();
    store
        .put_run(
            &run("a.mcap", 1_000, 0.3125),
            &stagecal::align::CaptureConfig::default(),
        )
        .unwrap();
    // The database, and the WAL and shared-memory files SQLite made beside it.
    for f in [
        DB_FILE.to_string(),
        format!("{DB_FILE}-wal"),
        format!("{DB_FILE}-shm"),
    ] {
        assert_eq!(mode(&tmp.path().join(&f)), 0o600, "{f}");
    }
    drop(store);
    let shared = tempfile::tempdir().unwrap();
    let db = shared.path().join(DB_FILE);
    std::fs::write(&db, b"").unwrap();
    std::fs::set_permissions(&db, std::fs::Permissions::from_mode(0o640)).unwrap();
    Store::open(shared.path()).unwrap();
    assert_eq!(mode(&db), 0o640);
    // A link in the database's place, dangling or not, is refused and left as it is:
    // followed, it would make the store wherever it points.
    for points_at in ["elsewhere.sqlite", DB_FILE] {
        let linked = tempfile::tempdir().unwrap();
        let target = tmp.path().join(points_at);
        std::os::unix::fs::symlink(&target, linked.path().join(DB_FILE)).unwrap();
        let err = format!(
            "{:#}",
            anyhow::Error::from(Store::open(linked.path()).unwrap_err())
        );
        assert!(err.contains("is a symbolic link"), "{err}");
        assert!(!tmp.path().join("elsewhere.sqlite").exists());
    }
}
