//! `stagecal bench fleet`: what one PostgreSQL central store takes from many stations.
//!
//! - **Writes.** K simulated stations at once (K = 1, 4, 16 by default), each a thread
//!   with its own connection sending what a station's forwarder sends at a session's
//!   end: one transaction of the session's row and its run's (the run's report JSON is
//!   a real one, about 24 kB, from a twin recording analysed here), as fast as the store
//!   takes them, for `--seconds`. Printed: transactions and rows a second, and the run
//!   JSON's bytes a second, in all and per station.
//! - **Drain.** One station's outbox after an outage of `--outage-minutes` (a station
//!   running sessions back to back, one every `SESSION_S` of wall time, each leaving
//!   its outbox entries: the session's insert, updates and its run), filled in a real
//!   station database, then drained by the real forwarder: entries a second, and how
//!   long the outage's backlog takes.
//!
//! The rows are written under stations named `stagecal-bench-…` and removed at the end;
//! a database holding any other station's rows is refused (give a scratch database).

use crate::store::central::{Central, Forwarded};
use crate::store::forward::Forwarder;
use crate::store::{ForwardedSession, RunRow, SessionRow, SessionUpdate, StationId, Store};
use anyhow::Context;
use std::time::{Duration, Instant};

/// The bench's station names start so.
const PREFIX: &str = "stagecal-bench-";

/// One session of a station running back to back, s of wall time (the twin's
/// `paper-resolution-x` program at real time lasts about 25 s).
const SESSION_S: f64 = 25.0;

/// A session's row as the daemon keeps it at its end, and its run.
fn rows(template: &RunRow, station: &str, n: u64, now: u64) -> (SessionRow, RunRow) {
    let id = format!("{station}-{n:08}");
    let recording = format!("{id}.mcap");
    let session = SessionRow {
        id: id.clone(),
        kind: "program".into(),
        state: "finished".into(),
        source_json: r#"{"kind":"sim","preset":"paper-resolution-x"}"#.into(),
        record: true,
        recording: Some(recording.clone()),
        created_ns: now,
        updated_ns: now,
        report_json: None,
        error: None,
        operator: None,
        notes: None,
    };
    let mut run = template.clone();
    run.recording = recording;
    run.session_id = Some(id);
    run.analyzed_ns = now;
    run.started_ns = now;
    (session, run)
}

/// A real run row: a twin recording of `paper-resolution-x`, analysed as replay does.
fn template(dir: &std::path::Path) -> anyhow::Result<RunRow> {
    let path = dir.join("bench-fleet.mcap");
    let mut c = crate::source::sim::SimConfig::preset("paper-resolution-x")?;
    c.seed = 1;
    c.daq.sample_rate_hz = 2048.0;
    c.validate()?;
    crate::pipeline::simulate::simulate_to(c, &path, false)?;
    let run = crate::pipeline::replay::replay_file(&path, &Default::default(), &|_| {})?;
    let stamp = crate::run::stored::FileStamp::read(&path)?;
    Ok(crate::run::stored::row(
        "bench-fleet.mcap",
        stamp,
        crate::clock::now_ns(),
        &run,
    ))
}

/// Runs the bench against the PostgreSQL store at `url`.
pub fn fleet(
    url: &str,
    stations: &[usize],
    seconds: f64,
    outage_minutes: f64,
) -> anyhow::Result<()> {
    let mut check = Central::connect(url).context("the central store (--store)")?;
    let others: Vec<String> = check
        .stations_with_rows()?
        .into_iter()
        .filter(|s| !s.starts_with(PREFIX))
        .collect();
    anyhow::ensure!(
        others.is_empty(),
        "the database holds other stations' rows ({}): give bench fleet a scratch database",
        others.join(", ")
    );
    let dir = tempfile::Builder::new()
        .prefix("stagecal-bench-fleet-")
        .tempdir()?;
    let run = template(dir.path())?;
    crate::outln!(
        "bench fleet: {} (a run's report JSON {} bytes)",
        crate::store::station::redact(url),
        run.report_json.len()
    )?;
    let mut names = Vec::new();
    for &k in stations {
        let started = Instant::now();
        let deadline = started + Duration::from_secs_f64(seconds);
        let threads: Vec<_> = (0..k)
            .map(|i| {
                let station = format!("{PREFIX}w{k}-{i}");
                names.push(station.clone());
                let (url, run) = (url.to_string(), run.clone());
                std::thread::spawn(move || -> anyhow::Result<u64> {
                    let mut c = Central::connect(&url)?;
                    let mut n = 0u64;
                    while Instant::now() < deadline {
                        let now = crate::clock::now_ns();
                        let (session, run) = rows(&run, &station, n, now);
                        c.apply(&[
                            Forwarded::Session {
                                station: station.clone(),
                                session: ForwardedSession {
                                    row: session,
                                    revision: 3,
                                },
                            },
                            Forwarded::Run {
                                station: station.clone(),
                                run,
                            },
                        ])?;
                        n += 1;
                    }
                    Ok(n)
                })
            })
            .collect();
        let mut tx = 0u64;
        for t in threads {
            tx += t
                .join()
                .map_err(|_| anyhow::anyhow!("a station's thread panicked"))??;
        }
        let secs = started.elapsed().as_secs_f64();
        crate::outln!(
            "  writes, {k:>2} station(s): {:.0} transactions/s ({:.0} rows/s, {:.1} MB/s of run JSON); {:.1} transactions/s per station",
            tx as f64 / secs,
            2.0 * tx as f64 / secs,
            tx as f64 * run.report_json.len() as f64 / secs / 1e6,
            tx as f64 / secs / k as f64
        )?;
    }

    // One station's outbox after the outage, drained by the real forwarder.
    let sessions = (outage_minutes * 60.0 / SESSION_S).ceil().max(1.0) as u64;
    let station = format!("{PREFIX}drain");
    names.push(station.clone());
    let data = dir.path().join("station");
    let store = std::sync::Arc::new(Store::open_for(&data, StationId::new(&station)?, true)?);
    let now = crate::clock::now_ns();
    for n in 0..sessions {
        let (mut session, run) = rows(&run, &station, n, now + n);
        session.state = "running".into();
        store.insert_session(&session)?;
        for state in ["running", "finished"] {
            store.update_session(&SessionUpdate {
                id: session.id.clone(),
                state: state.into(),
                updated_ns: now + n + 1,
                recording: None,
                report_json: None,
                error: None,
            })?;
        }
        store.put_run(&run, &crate::align::CaptureConfig::default())?;
    }
    let entries = store.backlog()?.depth;
    let started = Instant::now();
    let f = Forwarder::start(store.clone(), url.to_string(), StationId::new(&station)?)?;
    while store.backlog()?.depth > 0 {
        anyhow::ensure!(
            started.elapsed() < Duration::from_secs(600),
            "the outbox did not drain within 10 minutes: {:?}",
            f.status()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let secs = started.elapsed().as_secs_f64();
    f.stop();
    crate::outln!(
        "  drain: a {outage_minutes:.0}-minute outage of one station ({sessions} sessions back to back, {entries} outbox entries) drained in {secs:.2} s: {:.0} entries/s, {:.0} sessions/s",
        entries as f64 / secs,
        sessions as f64 / secs
    )?;
    let removed = check.remove_stations(&names)?;
    crate::outln!("  removed the bench's {removed} rows")?;
    Ok(())
}
