//! Many stations, one central store, against a real PostgreSQL (a throwaway cluster,
//! `tests/common/postgres.rs`; skipped with one line when PostgreSQL is not installed,
//! a failure under `STAGECAL_REQUIRE_FLEET=1`):
//!
//! - two stations (two daemons, two data directories) forward their sessions and runs
//!   to one database, two stations' rows of one session id stay apart, and
//!   `stagecal fleet` shows both and compares them (E_n worked out here);
//! - the central store stopped before a session and started ten seconds after it
//!   ended: `/healthz` says `degraded` with the outbox, `/metrics` too, and the rows
//!   arrive once when it is back;
//! - the daemon killed (`kill -9`) with rows in the outbox, restarted: forwarded, once;
//! - read as fast as it can be, what was queued to forward or archive never falls;
//! - the central schema: concurrent migrations, a newer schema refused, and a copy of
//!   a row sent twice or late changes nothing;
//! - `stagecal reanalyze`: two shards share an archive, each recording once, the run
//!   equal to replay's; a shard run again (after a kill) analyses only what is missing.

use super::common::postgres::Postgres;
use super::common::process::{dirs, spawn_with};
use super::common::{config, get, metric, start, wait_for};
use super::{create, id_of, program, wait_analyzed, wait_ended, QUICK};
use serde_json::Value;
use stagecal::store::central::{Central, CentralError, CentralRun, CentralSession, Forwarded};
use stagecal::store::forward::Forwarder;
use stagecal::store::{RunRow, SessionRow, StationId, Store};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(60);

/// The central store's rows, read from a thread of the blocking pool (the client runs
/// a runtime of its own).
async fn central(url: &str) -> (Vec<CentralSession>, Vec<CentralRun>) {
    let url = url.to_string();
    tokio::task::spawn_blocking(move || {
        let mut c = Central::connect(&url).expect("the central store answers");
        (c.sessions().unwrap(), c.runs().unwrap())
    })
    .await
    .unwrap()
}

async fn health(addr: SocketAddr) -> Value {
    let r = get(addr, "/healthz").await;
    assert_eq!(r.status, 200, "{}", r.text());
    r.json()
}

/// Waits until the daemon's outbox is empty and the central store reached.
async fn drained(addr: SocketAddr) -> Value {
    wait_for("the outbox to drain", LONG, || async move {
        let h = health(addr).await;
        (h["status"] == "ok"
            && h["central"]["outbox_depth"] == 0
            && h["central"]["connected"] == true)
            .then_some(h)
    })
    .await
}

fn station_config(dir: &std::path::Path, station: &str, url: &str) -> stagecal::config::Config {
    let mut c = config(dir);
    c.station.id = Some(station.into());
    c.store.url = Some(url.into());
    c
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_stations_forward_to_one_store_and_stay_apart() {
    let Some(pg) =
        Postgres::start("daemon::central::two_stations_forward_to_one_store_and_stay_apart")
    else {
        return;
    };
    let url = pg.database("two_stations");
    let (da, db) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    // One archive for both, as one bucket would be.
    let shared = tempfile::tempdir().unwrap();
    let with_archive = |mut c: stagecal::config::Config| {
        c.archive.url = Some(format!("file://{}", shared.path().display()));
        c
    };
    let a = start(&with_archive(station_config(da.path(), "bench-a", &url))).await;
    let b = start(&with_archive(station_config(db.path(), "bench-b", &url))).await;
    let (pa, pb) = (program(QUICK, 1), program(QUICK, 2));
    let (va, vb) = tokio::join!(create(a.addr, &pa), create(b.addr, &pb));
    let (ida, idb) = (id_of(&va), id_of(&vb));
    let (ea, eb) = tokio::join!(wait_ended(a.addr, &ida), wait_ended(b.addr, &idb));
    assert_eq!(ea["state"], "finished");
    assert_eq!(eb["state"], "finished");
    let rec_a = ea["recording"].as_str().unwrap().to_string();
    let rec_b = eb["recording"].as_str().unwrap().to_string();
    wait_analyzed(&a, &rec_a).await;
    wait_analyzed(&b, &rec_b).await;
    let (ha, hb) = tokio::join!(drained(a.addr), drained(b.addr));
    // Each station's recording in its own folder of the one archive.
    for (server, st, rec) in [(&a, "bench-a", &rec_a), (&b, "bench-b", &rec_b)] {
        let store = server.app.store.clone();
        let name = rec.clone();
        wait_for("the recording in the archive", LONG, || {
            let (store, name) = (store.clone(), name.clone());
            async move { store.upload(&name).unwrap().and_then(|u| u.verified) }
        })
        .await;
        let local = std::fs::read(server.app.config.daemon.recordings_dir.join(rec)).unwrap();
        assert_eq!(
            std::fs::read(shared.path().join(st).join(rec)).unwrap(),
            local
        );
    }
    assert!(ha["central"]["forwarded"].as_u64().unwrap() >= 3, "{ha}");
    assert!(
        !ha["central"]["target"].as_str().unwrap().is_empty(),
        "{ha}"
    );
    assert!(hb["central"]["error"].is_null(), "{hb}");

    let (sessions, runs) = central(&url).await;
    let mine = |st: &str| {
        sessions
            .iter()
            .filter(|s| s.station == st)
            .collect::<Vec<_>>()
    };
    assert_eq!(mine("bench-a").len(), 1, "{sessions:?}");
    assert_eq!(mine("bench-b").len(), 1, "{sessions:?}");
    assert_eq!(mine("bench-a")[0].id, ida);
    assert_eq!(mine("bench-a")[0].state, "finished");
    assert_eq!(
        mine("bench-a")[0].recording.as_deref(),
        Some(rec_a.as_str())
    );
    assert_eq!(mine("bench-b")[0].id, idb);
    let run_of = |st: &str| runs.iter().filter(|r| r.station == st).collect::<Vec<_>>();
    assert_eq!(run_of("bench-a").len(), 1, "{runs:?}");
    assert_eq!(run_of("bench-b").len(), 1, "{runs:?}");
    // The central run is the station's stored run, figure for figure.
    let local = a.app.store.get_run(&rec_a).unwrap().unwrap();
    assert_eq!(run_of("bench-a")[0].ratio, local.ratio);
    assert_eq!(run_of("bench-a")[0].revision as u64, local.analyzed_ns);

    // The fleet view of the two: both stations, each one's run, and their ratios
    // compared by the normalised error worked out here from the stored reports.
    let out = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["fleet", "--store", &url, "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fleet: Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("fleet.json")).unwrap())
            .unwrap();
    assert_eq!(fleet["stations"], serde_json::json!(["bench-a", "bench-b"]));
    assert_eq!(fleet["latest"].as_array().unwrap().len(), 2, "{fleet}");
    assert!(fleet["overdue"].as_array().unwrap().is_empty(), "{fleet}");
    let report = |store: &stagecal::store::Store, rec: &str| -> stagecal::report::RunReport {
        serde_json::from_str(&store.get_run(rec).unwrap().unwrap().report_json).unwrap()
    };
    let (ra, rb) = (report(&a.app.store, &rec_a), report(&b.app.store, &rec_b));
    let ua = ra
        .uncertainty
        .as_ref()
        .unwrap()
        .ratio
        .as_ref()
        .unwrap()
        .expanded;
    let ub = rb
        .uncertainty
        .as_ref()
        .unwrap()
        .ratio
        .as_ref()
        .unwrap()
        .expanded;
    let en = (ra.stats.ratio.slope.unwrap() - rb.stats.ratio.slope.unwrap())
        / (ua * ua + ub * ub).sqrt();
    let c = &fleet["comparisons"][0];
    assert_eq!(
        (c["a"].as_str(), c["b"].as_str()),
        (Some("bench-a"), Some("bench-b")),
        "{fleet}"
    );
    assert!(
        (c["en"].as_f64().unwrap() - en).abs() < 1e-12,
        "{c} against {en}"
    );
    assert_eq!(c["agree"], en.abs() <= 1.0);
    let csv = std::fs::read_to_string(out.path().join("fleet.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let page = std::fs::read_to_string(out.path().join("index.html")).unwrap();
    assert!(
        page.contains("<th>bench-a</th>") && page.contains("<svg"),
        "{page}"
    );
    // The Grafana dashboard's queries of the central store run on it: runs per day,
    // the latest ratio per station and axis (the stored runs'), the ratios over time.
    let dashboard: Value = serde_json::from_str(
        &std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("deploy/grafana/stagecal-fleet.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let sqls: Vec<(String, String)> = dashboard["panels"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|p| {
            let title = p["title"].as_str().unwrap().to_string();
            p["targets"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|t| t["rawSql"].as_str().map(String::from))
                .map(move |q| (title.clone(), q))
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(sqls.len(), 3, "{sqls:?}");
    let dash_url = url.clone();
    let answers = tokio::task::spawn_blocking(move || {
        let mut c = postgres::Client::connect(&dash_url, postgres::NoTls).unwrap();
        sqls.iter()
            .map(|(title, q)| {
                // Grafana's macros, as it expands them for a window around now.
                let q = q
                    .replace("$__unixEpochFrom()", "0")
                    .replace("$__unixEpochTo()", "4102444800");
                let rows = c
                    .query(q.as_str(), &[])
                    .unwrap_or_else(|e| panic!("{title}: {e}"));
                (title.clone(), rows)
            })
            .collect::<Vec<_>>()
    })
    .await
    .unwrap();
    for (title, rows) in &answers {
        assert_eq!(rows.len(), 2, "{title}: one row per station");
        if title.starts_with("Latest ratio") {
            let mut got: Vec<(String, f64)> = rows
                .iter()
                .map(|r| (r.get("station"), r.get("ratio")))
                .collect();
            got.sort_by(|a, b| a.0.cmp(&b.0));
            assert_eq!(
                got,
                [
                    ("bench-a".to_string(), ra.stats.ratio.slope.unwrap()),
                    ("bench-b".to_string(), rb.stats.ratio.slope.unwrap())
                ]
            );
        }
    }
    // The daemon serves the same view: GET /api/v1/fleet is fleet.json (but for when
    // it was made), /fleet the page, under a policy that allows no script.
    let r = get(a.addr, "/api/v1/fleet").await;
    assert_eq!(r.status, 200, "{}", r.text());
    let mut served = r.json();
    let mut written = fleet.clone();
    served["generated_ns"] = Value::Null;
    written["generated_ns"] = Value::Null;
    assert_eq!(served, written);
    let r = get(a.addr, "/api/v1/fleet?since_days=1&overdue_days=0.5").await;
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["overdue_days"], 0.5);
    let r = get(a.addr, "/api/v1/fleet?since_days=0").await;
    assert_eq!(r.status, 400, "{}", r.text());
    assert_eq!(r.json()["error"]["field"], "since_days");
    let r = get(a.addr, "/fleet").await;
    assert_eq!(r.status, 200);
    assert!(r.header("content-type").unwrap().starts_with("text/html"));
    assert!(r
        .header("content-security-policy")
        .unwrap()
        .starts_with("default-src 'none'"));
    assert!(r.text().contains("<th>bench-b</th>"), "{}", r.text());
    a.shutdown().await.unwrap();
    b.shutdown().await.unwrap();
    // A station without a central store has no fleet to show.
    let dir = tempfile::tempdir().unwrap();
    let lone = start(&config(dir.path())).await;
    for path in ["/api/v1/fleet", "/fleet"] {
        let r = get(lone.addr, path).await;
        assert_eq!(r.status, 404, "{path}: {}", r.text());
        assert!(r.text().contains("not central"), "{}", r.text());
    }
    lone.shutdown().await.unwrap();
}

/// `/healthz` reads a queue's depth and then the count of what left it. Watched as
/// fast as it can be read while a session's rows are forwarded and its recording
/// archived, what was queued (waiting + sent, and for the archive + gone) never falls:
/// a reading between an entry's removal and its count would show it lost.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn what_was_queued_never_falls_between_a_removal_and_its_count() {
    let Some(pg) = Postgres::start(
        "daemon::central::what_was_queued_never_falls_between_a_removal_and_its_count",
    ) else {
        return;
    };
    let url = pg.database("never_falls");
    let dir = tempfile::tempdir().unwrap();
    let archive = tempfile::tempdir().unwrap();
    let mut c = station_config(dir.path(), "bench-w", &url);
    c.archive.url = Some(format!("file://{}", archive.path().display()));
    let server = start(&c).await;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let (app, stop) = (server.app.clone(), stop.clone());
        std::thread::spawn(move || {
            let (mut central, mut archived) = (Vec::new(), Vec::new());
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                if let Some(f) = app.central_figures() {
                    central.push(f.status.forwarded + f.backlog.expect("the outbox reads").depth);
                }
                if let Some(f) = app.archive_figures() {
                    archived.push(
                        f.status.uploaded
                            + f.status.gone
                            + f.backlog.expect("the queue reads").depth,
                    );
                }
            }
            (central, archived)
        })
    };
    let v = create(server.addr, &program(QUICK, 5)).await;
    let ended = wait_ended(server.addr, &id_of(&v)).await;
    let rec = ended["recording"].as_str().unwrap().to_string();
    wait_analyzed(&server, &rec).await;
    let h = drained(server.addr).await;
    let store = server.app.store.clone();
    wait_for("the recording in the archive", LONG, || {
        let (store, rec) = (store.clone(), rec.clone());
        async move { store.upload(&rec).unwrap().and_then(|u| u.verified) }
    })
    .await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (central, archived) = watcher.join().unwrap();
    for (what, seen) in [
        ("forwarded + outbox", &central),
        ("archived + queued", &archived),
    ] {
        assert!(seen.len() > 100, "{what}: only {} readings", seen.len());
        if let Some(w) = seen.windows(2).find(|w| w[1] < w[0]) {
            panic!("{what} fell from {} to {} between two readings", w[0], w[1]);
        }
    }
    assert!(h["central"]["forwarded"].as_u64().unwrap() >= 3, "{h}");
    assert_eq!(*archived.last().unwrap(), 1);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_down_during_a_session_gets_its_rows_once_when_back() {
    let Some(mut pg) = Postgres::start(
        "daemon::central::a_store_down_during_a_session_gets_its_rows_once_when_back",
    ) else {
        return;
    };
    let url = pg.database("outage");
    pg.stop();
    let dir = tempfile::tempdir().unwrap();
    let server = start(&station_config(dir.path(), "bench-1", &url)).await;
    let addr = server.addr;
    wait_for(
        "healthz to say the central store is unreachable",
        LONG,
        || async move {
            let h = health(addr).await;
            (h["status"] == "degraded").then_some(())
        },
    )
    .await;
    let v = create(addr, &program(QUICK, 3)).await;
    let id = id_of(&v);
    let ended = wait_ended(addr, &id).await;
    assert_eq!(
        ended["state"], "finished",
        "sessions run with the store down"
    );
    let rec = ended["recording"].as_str().unwrap().to_string();
    wait_analyzed(&server, &rec).await;
    let h = health(addr).await;
    assert_eq!(h["status"], "degraded", "{h}");
    assert!(h["central"]["outbox_depth"].as_u64().unwrap() >= 3, "{h}");
    assert!(
        h["central"]["outbox_oldest_age_s"].as_f64().unwrap() >= 0.0,
        "{h}"
    );
    assert_eq!(h["central"]["connected"], false, "{h}");
    let err = h["central"]["error"].as_str().unwrap();
    assert!(err.contains("cannot connect to the central store"), "{err}");
    assert!(!err.contains("password"), "{err}");
    let m = get(addr, "/metrics").await.text();
    assert_eq!(metric(&m, "stagecal_central_up"), Some(0.0), "{m}");
    assert!(metric(&m, "stagecal_outbox_depth").unwrap() >= 3.0, "{m}");
    assert!(
        metric(&m, "stagecal_central_failures_total").unwrap() >= 1.0,
        "{m}"
    );

    // Ten seconds after the session ended, the store comes back.
    tokio::time::sleep(Duration::from_secs(10)).await;
    pg.resume();
    let h = drained(addr).await;
    assert!(h["central"]["error"].is_null(), "{h}");
    let m = get(addr, "/metrics").await.text();
    assert_eq!(metric(&m, "stagecal_central_up"), Some(1.0), "{m}");
    assert_eq!(metric(&m, "stagecal_outbox_depth"), Some(0.0), "{m}");

    let (sessions, runs) = central(&url).await;
    assert_eq!(sessions.len(), 1, "once: {sessions:?}");
    assert_eq!(
        (sessions[0].station.as_str(), sessions[0].id.as_str()),
        ("bench-1", id.as_str())
    );
    assert_eq!(sessions[0].state, "finished");
    assert_eq!(runs.len(), 1, "once: {runs:?}");
    assert_eq!(runs[0].recording, rec);
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_killed_with_a_full_outbox_forwards_it_once_after_restart() {
    let Some(mut pg) = Postgres::start(
        "daemon::central::a_daemon_killed_with_a_full_outbox_forwards_it_once_after_restart",
    ) else {
        return;
    };
    let url = pg.database("killed");
    pg.stop();
    let d = dirs();
    let mut text = std::fs::read_to_string(&d.config).unwrap();
    text.push_str(&format!(
        "[station]\nid = 'bench-k'\n[store]\nurl = '{url}'\n"
    ));
    std::fs::write(&d.config, text).unwrap();
    let daemon = spawn_with(&d.config, d.root.join("stderr-1.txt"));
    let addr = daemon.addr;
    wait_for("the daemon to answer", LONG, || async move {
        tokio::net::TcpStream::connect(addr).await.ok().map(|_| ())
    })
    .await;
    let v = create(addr, &program(QUICK, 4)).await;
    let id = id_of(&v);
    let ended = wait_ended(addr, &id).await;
    let rec = ended["recording"].as_str().unwrap().to_string();
    wait_for("the run and the outbox", LONG, || async move {
        let h = health(addr).await;
        (h["central"]["outbox_depth"].as_u64().unwrap_or(0) >= 3).then_some(())
    })
    .await;
    daemon.signal("KILL");
    let mut daemon = daemon;
    daemon.wait(Duration::from_secs(10)).await;

    pg.resume();
    let again = spawn_with(&d.config, d.root.join("stderr-2.txt"));
    let addr = again.addr;
    wait_for("the daemon to answer again", LONG, || async move {
        tokio::net::TcpStream::connect(addr).await.ok().map(|_| ())
    })
    .await;
    drained(addr).await;
    let (sessions, runs) = central(&url).await;
    assert_eq!(sessions.len(), 1, "once: {sessions:?}");
    assert_eq!(sessions[0].id, id);
    assert_eq!(sessions[0].station, "bench-k");
    assert_eq!(sessions[0].state, "finished");
    assert_eq!(runs.len(), 1, "once: {runs:?}");
    assert_eq!(runs[0].recording, rec);
}

fn session_row(id: &str, state: &str, updated_ns: u64) -> SessionRow {
    SessionRow {
        id: id.into(),
        kind: "program".into(),
        state: state.into(),
        source_json: "{}".into(),
        record: false,
        recording: None,
        created_ns: 1,
        updated_ns,
        report_json: None,
        error: None,
        operator: None,
        notes: None,
    }
}

#[test]
fn two_stations_with_one_session_id_keep_both_rows() {
    let Some(pg) =
        Postgres::start("daemon::central::two_stations_with_one_session_id_keep_both_rows")
    else {
        return;
    };
    let url = pg.database("collide");
    let dir = tempfile::tempdir().unwrap();
    let mut forwarders = Vec::new();
    let mut stores = Vec::new();
    for st in ["bench-a", "bench-b"] {
        let station = StationId::new(st).unwrap();
        let store = Arc::new(Store::open_for(&dir.path().join(st), station.clone(), true).unwrap());
        store
            .insert_session(&session_row("20261224T120000-paper-x", "running", 5))
            .unwrap();
        forwarders.push(Forwarder::start(store.clone(), url.clone(), station).unwrap());
        stores.push(store);
    }
    let deadline = std::time::Instant::now() + LONG;
    while stores.iter().any(|s| s.backlog().unwrap().depth > 0) {
        assert!(
            std::time::Instant::now() < deadline,
            "{:?}",
            forwarders[0].status()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut c = Central::connect(&url).unwrap();
    let rows = c.sessions().unwrap();
    let keys: Vec<_> = rows
        .iter()
        .map(|s| (s.station.as_str(), s.id.as_str()))
        .collect();
    assert_eq!(
        keys,
        [
            ("bench-a", "20261224T120000-paper-x"),
            ("bench-b", "20261224T120000-paper-x")
        ]
    );
}

#[test]
fn concurrent_migrations_agree_and_a_newer_schema_is_refused() {
    let Some(pg) = Postgres::start(
        "daemon::central::concurrent_migrations_agree_and_a_newer_schema_is_refused",
    ) else {
        return;
    };
    let url = pg.database("migrate");
    // The fleet view reads: on a database without the central store it says so (exit
    // 2) and creates nothing.
    let out = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["fleet", "--store", &url, "--out"])
        .arg(out.path().join("f"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("holds no stagecal central store"), "{err}");
    let mut probe = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    let tables: i64 = probe
        .query_one(
            "SELECT count(*) FROM pg_tables WHERE tablename LIKE 'stagecal_%'",
            &[],
        )
        .unwrap()
        .get(0);
    assert_eq!(tables, 0, "the reader created tables");
    let threads: Vec<_> = (0..4)
        .map(|_| {
            let url = url.clone();
            std::thread::spawn(move || {
                Central::connect(&url).map(|mut c| c.schema_version().unwrap())
            })
        })
        .collect();
    for t in threads {
        assert_eq!(
            t.join().unwrap().unwrap(),
            stagecal::store::central::SUPPORTED_VERSION
        );
    }
    let mut held = Central::connect(&url).unwrap();
    let mut raw = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    raw.execute("UPDATE stagecal_schema SET version = 99", &[])
        .unwrap();
    // A connection made before the newer stagecal migrated writes nothing either.
    assert!(matches!(
        held.apply(&[]),
        Err(CentralError::TooNew { found: 99, .. })
    ));
    match Central::connect(&url) {
        Err(CentralError::TooNew {
            found: 99,
            supported,
        }) => {
            assert_eq!(supported, stagecal::store::central::SUPPORTED_VERSION)
        }
        Err(e) => panic!("{e:?}"),
        Ok(_) => panic!("a newer schema was accepted"),
    }
    // Untouched: still 99.
    let v: i32 = raw
        .query_one("SELECT version FROM stagecal_schema", &[])
        .unwrap()
        .get(0);
    assert_eq!(v, 99);
}

#[test]
fn a_copy_sent_twice_or_late_changes_nothing() {
    let Some(pg) = Postgres::start("daemon::central::a_copy_sent_twice_or_late_changes_nothing")
    else {
        return;
    };
    let url = pg.database("idempotent");
    let mut c = Central::connect(&url).unwrap();
    let copy = |state: &str, revision: i64| Forwarded::Session {
        station: "s".into(),
        session: stagecal::store::ForwardedSession {
            row: session_row("x", state, 10 + revision as u64),
            revision,
        },
    };
    c.apply(&[copy("running", 0), copy("finished", 2)]).unwrap();
    c.apply(&[copy("finished", 2)]).unwrap();
    c.apply(&[copy("stopped", 1)]).unwrap();
    let rows = c.sessions().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!((rows[0].revision, rows[0].state.as_str()), (2, "finished"));

    let run = RunRow {
        recording: "r.mcap".into(),
        session_id: Some("x".into()),
        axis: "x".into(),
        started_ns: 1,
        file_size: 2,
        file_mtime_ns: 3,
        analyzed_ns: 40,
        report_json: "{}".into(),
        ratio: Some(0.31),
        ratio_ci_lo: None,
        ratio_ci_hi: None,
        stroke_input_um: None,
        stroke_output_um: None,
        sd_x_um: None,
        sd_y_um: None,
        sd_z_um: None,
        natural_frequency_hz: None,
        warnings: 0,
    };
    let reanalysed = RunRow {
        analyzed_ns: 50,
        ratio: Some(0.32),
        ..run.clone()
    };
    let f = |r: &RunRow| Forwarded::Run {
        station: "s".into(),
        run: r.clone(),
    };
    c.apply(&[f(&run), f(&run), f(&reanalysed)]).unwrap();
    c.apply(&[f(&run)]).unwrap();
    let runs = c.runs().unwrap();
    let got: Vec<_> = runs.iter().map(|r| (r.revision, r.ratio)).collect();
    assert_eq!(
        got,
        [(40, Some(0.31)), (50, Some(0.32))],
        "each analysis once, the older kept"
    );
}

fn reanalyze(
    url: &str,
    archive: &std::path::Path,
    shard: &str,
    job: Option<&str>,
) -> (i32, String, String) {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"));
    c.args(["reanalyze", "--store", url, "--shard", shard, "--archive"])
        .arg(archive)
        .env_remove("JOB_COMPLETION_INDEX");
    if let Some(j) = job {
        c.env("JOB_COMPLETION_INDEX", j);
    }
    let o = c.output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The same re-analysis from an S3-compatible store (moto's server): each recording
/// copied, analysed as replay does, named as the archive names it.
#[test]
fn reanalyze_reads_an_object_store_archive_as_it_reads_a_directory() {
    let test = "daemon::central::reanalyze_reads_an_object_store_archive_as_it_reads_a_directory";
    let Some(pg) = Postgres::start(test) else {
        return;
    };
    let Some(s3) = super::common::s3::S3::start(test) else {
        return;
    };
    s3.bucket("lab-archive");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let layout = [
        ("bench-a", "paper-x.mcap"),
        ("bench-b", "paper-resolution-x.mcap"),
    ];
    for (st, name) in layout {
        s3.put(
            &format!("/lab-archive/site/{st}/{name}"),
            &std::fs::read(root.join(name)).unwrap(),
        );
    }
    // Not a station's recording: a loose file and a folder that is not a station id.
    s3.put("/lab-archive/site/loose.mcap", b"x");
    s3.put("/lab-archive/site/bad%20id/a.mcap", b"x");
    let url = pg.database("objects");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args([
            "reanalyze",
            "--store",
            &url,
            "--archive",
            "s3://lab-archive/site",
        ])
        .envs(s3.env())
        .output()
        .unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(3), "{out}{err}");
    assert!(
        out.contains("2 recording(s) of 2 in the archive, 2 analysed"),
        "{out}"
    );
    assert!(
        err.contains("bad id") && err.contains("not a station id"),
        "{err}"
    );
    let runs = Central::connect(&url).unwrap().runs().unwrap();
    let keys: Vec<_> = runs
        .iter()
        .map(|r| (r.station.as_str(), r.recording.as_str()))
        .collect();
    assert_eq!(keys, layout);
    let replayed = stagecal::pipeline::replay::replay_file(
        &root.join("paper-x.mcap"),
        &stagecal::align::CaptureConfig::default(),
        &|_| {},
    )
    .unwrap();
    assert_eq!(runs[0].ratio, replayed.stats.ratio.slope);
}

/// `GET /api/v1/recordings/{name}/report?revision=K`: the station's latest, and the
/// older (or re-analysed) revisions the central store holds; one not held is a 404
/// listing those that are.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recordings_older_revisions_are_served_from_the_central_store() {
    let Some(pg) = Postgres::start(
        "daemon::central::a_recordings_older_revisions_are_served_from_the_central_store",
    ) else {
        return;
    };
    let url = pg.database("revisions");
    let dir = tempfile::tempdir().unwrap();
    let server = start(&station_config(dir.path(), "bench-r", &url)).await;
    let v = create(server.addr, &program(QUICK, 4)).await;
    let ended = wait_ended(server.addr, &id_of(&v)).await;
    let rec = ended["recording"].as_str().unwrap().to_string();
    let latest = wait_analyzed(&server, &rec).await;
    drained(server.addr).await;
    // A re-analysis at another version: an older revision than the station's.
    let mut row = server.app.store.get_run(&rec).unwrap().unwrap();
    let mut report: Value = serde_json::from_str(&row.report_json).unwrap();
    report["ratio"]["slope"] = serde_json::json!(0.25);
    row.report_json = report.to_string();
    row.analyzed_ns = latest - 1_000;
    let u = url.clone();
    let r2 = row.clone();
    tokio::task::spawn_blocking(move || {
        assert!(Central::connect(&u)
            .unwrap()
            .put_analysis("bench-r", &r2, "0.0.0+test")
            .unwrap())
    })
    .await
    .unwrap();
    let at = |k: String| format!("/api/v1/recordings/{rec}/report{k}");
    let ratio = |r: &super::common::Resp| r.json()["runs"][0]["ratio"]["slope"].clone();
    let now = get(server.addr, &at(String::new())).await;
    assert_eq!(now.status, 200, "{}", now.text());
    let mine = get(server.addr, &at(format!("?revision={latest}"))).await;
    assert_eq!(mine.status, 200, "{}", mine.text());
    assert_eq!(ratio(&mine), ratio(&now));
    let older = get(server.addr, &at(format!("?revision={}", latest - 1_000))).await;
    assert_eq!(older.status, 200, "{}", older.text());
    assert_eq!(ratio(&older), serde_json::json!(0.25));
    let none = get(server.addr, &at("?revision=7".into())).await;
    assert_eq!(none.status, 404, "{}", none.text());
    let msg = none.json()["error"]["message"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        msg.contains(&latest.to_string()) && msg.contains(&(latest - 1_000).to_string()),
        "{msg}"
    );
    for (q, field) in [
        ("?revision=-1", "revision"),
        ("?revision=x", "revision"),
        ("?revision=+1", "revision"),
        ("?revision=", "revision"),
        ("?revision=1&revision=2", "revision"),
        ("?rev=1", "rev"),
    ] {
        let r = get(server.addr, &at(q.into())).await;
        assert_eq!(r.status, 400, "{q}: {}", r.text());
        assert_eq!(r.json()["error"]["field"], field, "{q}");
    }
    server.shutdown().await.unwrap();
    // A station without a central store serves the analyses it kept, and names them.
    let dir = tempfile::tempdir().unwrap();
    let lone = start(&config(dir.path())).await;
    let v = create(lone.addr, &program(QUICK, 5)).await;
    let rec = wait_ended(lone.addr, &id_of(&v)).await["recording"]
        .as_str()
        .unwrap()
        .to_string();
    let latest = wait_analyzed(&lone, &rec).await;
    let at = |k: String| format!("/api/v1/recordings/{rec}/report{k}");
    assert_eq!(
        get(lone.addr, &at(format!("?revision={latest}")))
            .await
            .status,
        200
    );
    let r = get(lone.addr, &at("?revision=1".into())).await;
    assert_eq!(r.status, 404);
    assert!(
        r.text().contains(&format!(
            "its analyses kept (analyzed_ns): {latest} (revision 1)"
        )),
        "{}",
        r.text()
    );
    lone.shutdown().await.unwrap();
}

/// TLS to the central store, as libpq users set it: `sslmode`, `sslrootcert`. The
/// server's certificate is always checked; a connection the server sees as encrypted.
#[test]
fn tls_to_the_central_store_is_encrypted_and_its_certificate_checked() {
    let Some(mut pg) = Postgres::start(
        "daemon::central::tls_to_the_central_store_is_encrypted_and_its_certificate_checked",
    ) else {
        return;
    };
    let ca = pg.enable_tls();
    let url = pg.url();
    let with = |q: &str| format!("{url}?{q}");
    for q in [
        format!("sslmode=verify-full&sslrootcert={}", ca.display()),
        format!("sslmode=require&sslrootcert={}", ca.display()),
        // The default (prefer) takes TLS when the server offers it.
        format!("sslrootcert={}", ca.display()),
    ] {
        let mut c = Central::connect(&with(&q)).unwrap_or_else(|e| panic!("{q}: {e:?}"));
        assert!(c.encrypted().unwrap(), "{q}");
    }
    let mut plain = Central::connect(&with("sslmode=disable")).unwrap();
    assert!(!plain.encrypted().unwrap());
    // A certificate no root vouches for is no connection, whatever the mode.
    for q in ["sslmode=require", "sslmode=verify-ca", ""] {
        match Central::connect(&with(q)) {
            Err(e @ CentralError::Connect { .. }) => {
                let s = stagecal::outcome::sentence(&e);
                assert!(s.to_lowercase().contains("certificate"), "{q}: {s}");
            }
            other => panic!("{q}: {:?}", other.map(|_| "connected")),
        }
    }
    match Central::connect(&with("sslmode=require&sslrootcert=/nonexistent/ca.pem")) {
        Err(e @ CentralError::Tls { .. }) => {
            assert!(e.to_string().contains("/nonexistent/ca.pem"), "{e}")
        }
        other => panic!("{:?}", other.map(|_| "connected")),
    }
    // The same URL in a daemon's configuration is accepted at load.
    let c = stagecal::store::StoreConfig {
        url: Some(with(&format!(
            "sslmode=verify-full&sslrootcert={}",
            ca.display()
        ))),
    };
    assert!(matches!(
        c.target().unwrap(),
        stagecal::store::StoreTarget::Postgres(_)
    ));
}

#[test]
fn two_shards_reanalyse_an_archive_once_and_a_rerun_finishes_the_rest() {
    let Some(pg) = Postgres::start(
        "daemon::central::two_shards_reanalyse_an_archive_once_and_a_rerun_finishes_the_rest",
    ) else {
        return;
    };
    let url = pg.database("archive");
    let archive = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let layout = [
        ("bench-a", "paper-x.mcap"),
        ("bench-a", "paper-y.mcap"),
        ("bench-b", "paper-resolution-x.mcap"),
        ("bench-b", "paper-x.mcap"),
    ];
    for (st, name) in layout {
        std::fs::create_dir_all(archive.path().join(st)).unwrap();
        std::fs::copy(root.join(name), archive.path().join(st).join(name)).unwrap();
    }
    let (c0, out0, err0) = reanalyze(&url, archive.path(), "0/2", None);
    assert_eq!(c0, 0, "{out0}{err0}");
    // The second shard by its index from the Indexed Job's variable.
    let (c1, out1, err1) = reanalyze(&url, archive.path(), "2", Some("1"));
    assert_eq!(c1, 0, "{out1}{err1}");
    assert!(
        out0.contains("shard 0/2") && out1.contains("shard 1/2"),
        "{out0}{out1}"
    );
    let mut c = Central::connect(&url).unwrap();
    let runs = c.runs().unwrap();
    let keys: Vec<_> = runs
        .iter()
        .map(|r| (r.station.as_str(), r.recording.as_str()))
        .collect();
    assert_eq!(keys, layout, "each recording once, by exactly one shard");
    // A run is replay's of the same file.
    let capture = stagecal::align::CaptureConfig::default();
    let replayed = stagecal::pipeline::replay::replay_file(
        &archive.path().join("bench-a/paper-x.mcap"),
        &capture,
        &|_| {},
    )
    .unwrap();
    assert_eq!(runs[0].ratio, replayed.stats.ratio.slope);

    // Run again: nothing left to do.
    let (code, out, err) = reanalyze(&url, archive.path(), "0/1", None);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("4 recording(s) of 4 in the archive, 0 analysed"),
        "{out}"
    );
    assert!(out.contains("and 4 already done"), "{out}");
    // A shard killed after writing some of its runs: the missing one is analysed on the
    // rerun, the others are not analysed twice.
    let mut raw = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    raw.execute(
        "DELETE FROM stagecal_runs WHERE station = 'bench-b' AND recording = 'paper-x.mcap'",
        &[],
    )
    .unwrap();
    let (code, out, err) = reanalyze(&url, archive.path(), "0/1", None);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains(", 1 analysed") && out.contains("and 3 already done"),
        "{out}"
    );
    assert_eq!(c.runs().unwrap().len(), 4);

    // Bad shards are refused before anything is read.
    for bad in ["2/2", "x", "0/0"] {
        let (code, _, err) = reanalyze(&url, archive.path(), bad, None);
        assert_eq!(code, 2, "{bad}: {err}");
        assert!(err.contains("--shard"), "{err}");
    }
}

/// A server that accepts connections and never answers (a hung proxy, a stopped
/// backend): the daemon says so on `/healthz` within its connect limit and keeps one
/// attempt open, and `fleet` gives up with exit 2 instead of waiting for ever.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_that_never_answers_is_reported_not_waited_for() {
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = silent.local_addr().unwrap().port();
    let held = Arc::new(std::sync::Mutex::new(Vec::new()));
    let keep = held.clone();
    std::thread::spawn(move || {
        for c in silent.incoming().flatten() {
            keep.lock().unwrap().push(c);
        }
    });
    let url = format!("postgres://stagecal:hush@127.0.0.1:{port}/x");
    let dir = tempfile::tempdir().unwrap();
    let server = start(&station_config(dir.path(), "bench-s", &url)).await;
    let addr = server.addr;
    let h = wait_for(
        "healthz to give up on the silent store",
        LONG,
        || async move {
            let h = health(addr).await;
            (h["status"] == "degraded").then_some(h)
        },
    )
    .await;
    let err = h["central"]["error"].as_str().unwrap();
    assert!(err.contains("no answer within 10 s"), "{err}");
    assert!(!h.to_string().contains("hush"), "{h}");
    assert_eq!(held.lock().unwrap().len(), 1, "one attempt at a time");

    let out = tempfile::tempdir().unwrap();
    let f = out.path().join("f");
    let (u, target) = (url.clone(), f.clone());
    let run = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .args(["fleet", "--store", &u, "--out"])
            .arg(&target)
            .output()
            .unwrap()
    });
    let o = tokio::time::timeout(Duration::from_secs(120), run)
        .await
        .expect("fleet gives up on a store that never answers")
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no answer within"), "{err}");
    assert!(!err.contains("hush"), "{err}");
    assert!(!f.exists(), "nothing written");
    server.shutdown().await.unwrap();
}

/// Two data directories under one station id: the first to reach the central store
/// forwards; the second is refused, says why, and keeps its rows in its outbox, so
/// neither overwrites the other's rows of a colliding session id. A restart of the
/// first (its own data directory again) forwards as before.
#[test]
fn a_station_id_forwards_from_one_data_directory_only() {
    let Some(pg) =
        Postgres::start("daemon::central::a_station_id_forwards_from_one_data_directory_only")
    else {
        return;
    };
    let url = pg.database("one_id");
    let dir = tempfile::tempdir().unwrap();
    let st = StationId::new("st-3").unwrap();
    let open =
        |sub: &str| Arc::new(Store::open_for(&dir.path().join(sub), st.clone(), true).unwrap());
    let (first, second) = (open("a"), open("b"));
    assert_ne!(first.instance().unwrap(), second.instance().unwrap());
    first
        .insert_session(&session_row("2026-12-24T120000Z-paper-x", "running", 5))
        .unwrap();
    let f = Forwarder::start(first.clone(), url.clone(), st.clone()).unwrap();
    let deadline = std::time::Instant::now() + LONG;
    while first.backlog().unwrap().depth > 0 {
        assert!(std::time::Instant::now() < deadline, "{:?}", f.status());
        std::thread::sleep(Duration::from_millis(50));
    }
    second
        .insert_session(&session_row("2026-12-24T120000Z-paper-x", "finished", 9))
        .unwrap();
    let g = Forwarder::start(second.clone(), url.clone(), st.clone()).unwrap();
    let refused = loop {
        if let Some(e) = g.status().problem() {
            break e;
        }
        assert!(std::time::Instant::now() < deadline, "{:?}", g.status());
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(
        refused.contains("claimed in the central store by another data directory"),
        "{refused}"
    );
    assert_eq!(
        second.backlog().unwrap().depth,
        1,
        "its row waits, not lost"
    );
    let mut c = Central::connect(&url).unwrap();
    let rows = c.sessions().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].state, "running", "the first's row, not overwritten");
    drop(f);
    // The first again, after a restart: the same data directory, the same claim.
    first
        .insert_session(&session_row("2026-12-24T130000Z-paper-x", "running", 6))
        .unwrap();
    let f = Forwarder::start(first.clone(), url.clone(), st).unwrap();
    while first.backlog().unwrap().depth > 0 {
        assert!(std::time::Instant::now() < deadline, "{:?}", f.status());
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(c.sessions().unwrap().len(), 2);
}
