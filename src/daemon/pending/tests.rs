use super::*;
use crate::store::SessionRow;

/// Another process's write lock on the store of `dir` (what `sqlite3` holds inside
/// `BEGIN IMMEDIATE`), until dropped.
struct Held(rusqlite::Connection);

impl Held {
    fn on(dir: &Path) -> Held {
        let c = rusqlite::Connection::open(dir.join(crate::store::DB_FILE)).unwrap();
        c.execute_batch("BEGIN IMMEDIATE").unwrap();
        Held(c)
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        let _ = self.0.execute_batch("ROLLBACK");
    }
}

fn store(dir: &Path) -> Store {
    let s = Store::open(dir).unwrap();
    s.set_busy_timeout(std::time::Duration::from_millis(20));
    s
}

fn audit(n: u64) -> Write {
    Write::Audit {
        at_ns: 1_000 + n,
        who: "ana".into(),
        action: format!("POST /api/v1/sessions/{n}"),
        outcome: "201".into(),
    }
}

fn journal_lines(dir: &Path) -> Option<usize> {
    std::fs::read_to_string(dir.join(JOURNAL))
        .ok()
        .map(|t| t.lines().count())
}

#[test]
fn a_write_the_store_takes_leaves_nothing_waiting_and_no_journal() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    p.write(&s, audit(1));
    assert_eq!(p.waiting(), 0);
    assert_eq!(p.problem(), None);
    assert_eq!(journal_lines(d.path()), None);
    assert_eq!(s.audit().unwrap().len(), 1);
}

#[test]
fn writes_wait_in_order_behind_a_held_lock_and_are_written_once_it_goes() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    p.write(&s, audit(1));
    let held = Held::on(d.path());
    p.write(&s, audit(2));
    assert_eq!(p.waiting(), 1);
    let said = p.problem().unwrap();
    assert!(
        said.starts_with("1 write (audit entries, session results) waits for the results store"),
        "{said}"
    );
    assert!(said.contains("locked"), "{said}");
    // The journal holds it, 0600.
    assert_eq!(journal_lines(d.path()), Some(1));
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(d.path().join(JOURNAL))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o600);
    // Still held: a flush writes nothing, a later write queues behind.
    assert_eq!(p.flush(&s), 1);
    p.write(&s, audit(3));
    assert_eq!(p.waiting(), 2);
    assert!(p
        .problem()
        .unwrap()
        .starts_with("2 writes (audit entries, session results) wait for"));
    assert_eq!(journal_lines(d.path()), Some(2));
    drop(held);
    assert_eq!(p.flush(&s), 0);
    assert_eq!(p.problem(), None);
    assert_eq!(
        journal_lines(d.path()),
        None,
        "the journal goes once all is written"
    );
    let log = s.audit().unwrap();
    let actions: Vec<_> = log.iter().map(|e| (e.at_ns, e.action.as_str())).collect();
    assert_eq!(
        actions,
        [
            (1001, "POST /api/v1/sessions/1"),
            (1002, "POST /api/v1/sessions/2"),
            (1003, "POST /api/v1/sessions/3")
        ]
    );
    crate::store::check_chain(&log).unwrap();
}

#[test]
fn what_waited_when_the_daemon_stopped_is_written_at_the_next_start() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    s.insert_session(&SessionRow {
        id: "s1".into(),
        kind: "program".into(),
        state: "running".into(),
        source_json: "{}".into(),
        record: false,
        recording: None,
        created_ns: 1,
        updated_ns: 1,
        report_json: None,
        error: None,
        operator: None,
        notes: None,
    })
    .unwrap();
    {
        let p = Pending::load(d.path(), Analyses::default()).unwrap();
        let _held = Held::on(d.path());
        p.write(&s, audit(1));
        p.write(
            &s,
            Write::session(&SessionUpdate {
                id: "s1".into(),
                state: "finished".into(),
                updated_ns: 5,
                recording: None,
                report_json: Some("{}".into()),
                error: None,
            }),
        );
        p.write(
            &s,
            Write::Upload {
                recording: "a.mcap".into(),
                at_ns: 6,
            },
        );
        assert_eq!(p.waiting(), 3);
        // Dropped without a flush: a crash, or a stop while still held.
    }
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    assert_eq!(p.waiting(), 3);
    assert_eq!(p.flush(&s), 0);
    assert_eq!(s.audit().unwrap().len(), 1);
    let row = s.get_session("s1").unwrap().unwrap();
    assert_eq!((row.state.as_str(), row.updated_ns), ("finished", 5));
    assert_eq!(s.upload_backlog().unwrap().depth, 1);
    assert_eq!(journal_lines(d.path()), None);
}

#[test]
fn a_journal_line_that_is_no_write_stops_the_start_and_is_kept() {
    let d = tempfile::tempdir().unwrap();
    let good = serde_json::to_string(&audit(1)).unwrap();
    for bad in [
        "{\"write\":\"audit\"}",
        "not json",
        "{\"write\":\"drop_table\",\"at_ns\":1}",
        "{\"write\":\"upload\",\"recording\":\"a.mcap\",\"at_ns\":1,\"extra\":1}",
    ] {
        std::fs::write(d.path().join(JOURNAL), format!("{good}\n{bad}\n")).unwrap();
        let e = Pending::load(d.path(), Analyses::default()).unwrap_err();
        assert!(
            e.to_string()
                .contains("line 2 is not a write stagecal makes"),
            "{e}"
        );
        assert!(d.path().join(JOURNAL).exists());
    }
    std::fs::write(d.path().join(JOURNAL), format!("\n{good}\n\n")).unwrap();
    assert_eq!(
        Pending::load(d.path(), Analyses::default())
            .unwrap()
            .waiting(),
        1
    );
}

#[test]
fn a_write_the_store_refuses_is_not_kept_and_is_said() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    p.write(
        &s,
        Write::session(&SessionUpdate {
            id: "nobody".into(),
            state: "finished".into(),
            updated_ns: 5,
            recording: None,
            report_json: None,
            error: None,
        }),
    );
    p.write(&s, audit(2));
    assert_eq!(p.waiting(), 0);
    let said = p.problem().unwrap();
    assert!(
        said.starts_with("the result of session nobody was refused"),
        "{said}"
    );
    assert_eq!(s.audit().unwrap().len(), 1);
    assert_eq!(journal_lines(d.path()), None);
}

#[test]
fn every_write_round_trips_through_the_journal() {
    let all = [
        audit(7),
        Write::session(&SessionUpdate {
            id: "s".into(),
            state: "failed".into(),
            updated_ns: 9,
            recording: Some("r.mcap".into()),
            report_json: None,
            error: Some("why \"quoted\"\n".into()),
        }),
        Write::Analyze {
            recording: "r.mcap".into(),
            at_ns: 3,
        },
        Write::Upload {
            recording: "r.mcap".into(),
            at_ns: u64::MAX,
        },
    ];
    for w in all {
        let text = serde_json::to_string(&w).unwrap();
        assert!(!text.contains('\n'));
        assert_eq!(serde_json::from_str::<Write>(&text).unwrap(), w);
    }
}

#[test]
fn a_flush_while_another_process_holds_the_lock_leaves_the_store_free() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    let held = Held::on(d.path());
    p.write(&s, audit(1));
    assert_eq!(p.waiting(), 1);
    assert!(s.write_lock_held_elsewhere());
    // A flush that tried the write would wait this long for the lock, holding the
    // store's connection (every read of the daemon behind it).
    s.set_busy_timeout(std::time::Duration::from_secs(3600));
    let (tx, rx) = flume::bounded(1);
    std::thread::scope(|scope| {
        scope.spawn(|| tx.send(p.flush(&s)).unwrap());
        let got = rx.recv_timeout(std::time::Duration::from_secs(60));
        drop(held);
        assert_eq!(
            got.expect("a flush returns at once while the lock is held"),
            1
        );
    });
    assert!(p.problem().unwrap().contains("locked"), "{:?}", p.problem());
    assert!(!s.write_lock_held_elsewhere());
    assert_eq!(p.flush(&s), 0);
    assert!(!Store::open_in_memory().unwrap().write_lock_held_elsewhere());
}

#[test]
fn writes_made_at_once_by_many_threads_all_reach_the_store_with_none_kept() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    s.set_busy_timeout(std::time::Duration::from_secs(5));
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    std::thread::scope(|scope| {
        for t in 0..8u64 {
            let (p, s) = (&p, &s);
            scope.spawn(move || {
                for i in 0..25 {
                    p.write(s, audit(t * 100 + i));
                    // Nothing failed, so nothing is said to wait.
                    assert_eq!(p.problem(), None);
                }
            });
        }
    });
    assert_eq!(p.waiting(), 0);
    let log = s.audit().unwrap();
    assert_eq!(log.len(), 200);
    crate::store::check_chain(&log).unwrap();
}

#[test]
fn a_journal_that_is_no_regular_file_is_refused_without_being_read() {
    let d = tempfile::tempdir().unwrap();
    let journal = d.path().join(JOURNAL);
    let good = d.path().join("good.jsonl");
    std::fs::write(&good, serde_json::to_string(&audit(1)).unwrap() + "\n").unwrap();
    std::os::unix::fs::symlink(&good, &journal).unwrap();
    let e = Pending::load(d.path(), Analyses::default()).unwrap_err();
    assert!(e.to_string().contains("is not a regular file"), "{e}");
    std::fs::remove_file(&journal).unwrap();
    // A FIFO would block a reader for ever; /dev/zero would never end.
    let fifo = std::ffi::CString::new(journal.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o600) }, 0);
    let e = Pending::load(d.path(), Analyses::default()).unwrap_err();
    assert!(e.to_string().contains("is not a regular file"), "{e}");
    std::fs::remove_file(&journal).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &journal).unwrap();
    assert!(Pending::load(d.path(), Analyses::default()).is_err());
    std::fs::remove_file(&journal).unwrap();
    std::fs::create_dir(&journal).unwrap();
    assert!(Pending::load(d.path(), Analyses::default()).is_err());
}

#[test]
fn a_long_journal_is_written_a_budget_at_a_time_and_once() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    let lines: String = (0..20_000u64)
        .map(|i| serde_json::to_string(&audit(i)).unwrap() + "\n")
        .collect();
    std::fs::write(d.path().join(JOURNAL), &lines).unwrap();
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    // A stop is never held by it: each call writes for its budget only.
    let left = p.flush_for(&s, std::time::Duration::from_millis(5));
    assert!(left > 0 && left < 20_000, "{left}");
    // The journal is replaced once, at the end of the call.
    let journal_then = std::fs::read_to_string(d.path().join(JOURNAL)).unwrap();
    assert_eq!(journal_then.lines().count(), left);
    // Had the daemon stopped before that (the journal still whole), the next start
    // drops what the store holds, and writes the rest once.
    std::fs::write(d.path().join(JOURNAL), &lines).unwrap();
    let again = Pending::load(d.path(), Analyses::default()).unwrap();
    assert_eq!(again.drop_written(&s).unwrap(), 20_000 - left);
    assert_eq!(again.waiting(), left);
    while again.flush(&s) > 0 {}
    let log = s.audit().unwrap();
    assert_eq!(log.len(), 20_000);
    crate::store::check_chain(&log).unwrap();
    let at: Vec<u64> = log.iter().map(|e| e.at_ns).collect();
    assert_eq!(at, (0..20_000).map(|i| 1_000 + i).collect::<Vec<_>>());
}

#[test]
fn only_the_writes_the_store_holds_are_dropped_at_start() {
    let d = tempfile::tempdir().unwrap();
    let s = store(d.path());
    // Not the front: nothing is dropped, though an entry like it is further on.
    let (a, b) = (audit(1), audit(2));
    let Write::Audit {
        at_ns,
        who,
        action,
        outcome,
    } = &b
    else {
        unreachable!()
    };
    s.append_audit(*at_ns, who, action, outcome).unwrap();
    let text = [&a, &b]
        .iter()
        .map(|w| serde_json::to_string(w).unwrap() + "\n")
        .collect::<String>();
    std::fs::write(d.path().join(JOURNAL), &text).unwrap();
    let p = Pending::load(d.path(), Analyses::default()).unwrap();
    assert_eq!(p.drop_written(&s).unwrap(), 0);
    assert_eq!(p.waiting(), 2);
}
