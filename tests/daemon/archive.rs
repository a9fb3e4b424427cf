//! Recordings in object storage, against a real S3-compatible server (moto's,
//! `tests/common/s3.rs`; skipped with one line when it is not installed, a failure
//! under `STAGECAL_REQUIRE_FLEET=1`) and a `file://` archive:
//!
//! - the object store down when a session ends: `/healthz` and `/metrics` say the
//!   upload waits, the local copy stays (even with `keep_local_days = 0`), the queue
//!   survives `kill -9`, and once the store is up the recording and its report arrive,
//!   verified; only then is the local copy removed;
//! - `stagecal replay`, `info` and `report` read `s3://` URLs: the archived copy
//!   replays to the same report as the local file did;
//! - a `file://` archive holds byte-identical copies, and the station's record of the
//!   upload is the archive's size and SHA-256.

use super::common::process::{dirs, spawn_env, Daemon};
use super::common::s3::S3;
use super::common::{config, get, metric, start, wait_for};
use super::{create, id_of, program, wait_analyzed, wait_ended, QUICK};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::net::SocketAddr;
use std::path::Path;
use std::process::Output;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(60);

async fn health(addr: SocketAddr) -> Value {
    let r = get(addr, "/healthz").await;
    assert_eq!(r.status, 200, "{}", r.text());
    r.json()
}

fn stagecal(args: &[&str], env: &[(String, String)]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(args)
        .envs(env.iter().map(|(k, v)| (k, v)))
        .output()
        .unwrap()
}

fn hex_sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Starts the daemon of `d` with `env` and waits for its `/healthz` to answer.
async fn serve_env(
    d: &super::common::process::Dirs,
    run: &str,
    env: &[(String, String)],
) -> Daemon {
    let mut daemon = spawn_env(&d.config, d.root.join(format!("stderr-{run}.txt")), env);
    let deadline = std::time::Instant::now() + LONG;
    while tokio::net::TcpStream::connect(daemon.addr).await.is_err() {
        if let Some(st) = daemon.child.as_mut().unwrap().try_wait().unwrap() {
            panic!("the daemon exited ({st}):\n{}", daemon.log());
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no answer:\n{}",
            daemon.log()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    daemon
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upload_waits_out_a_store_outage_and_a_kill_and_only_then_frees_the_local_copy() {
    let test = "daemon::archive::an_upload_waits_out_a_store_outage_and_a_kill_and_only_then_frees_the_local_copy";
    let Some(mut s3) = S3::stopped(test) else {
        return;
    };
    let env = s3.env();
    let d = dirs();
    let mut text = std::fs::read_to_string(&d.config).unwrap();
    text.push_str("[station]\nid = \"bench-s3\"\n[archive]\nurl = \"s3://stagecal-archive/lab\"\nkeep_local_days = 0\n");
    std::fs::write(&d.config, text).unwrap();

    // The object store is down from the start.
    let mut daemon = serve_env(&d, "a", &env).await;
    let v = create(daemon.addr, &program(QUICK, 7)).await;
    let ended = wait_ended(daemon.addr, &id_of(&v)).await;
    assert_eq!(ended["state"], "finished", "{ended}");
    let rec = ended["recording"].as_str().unwrap().to_string();
    let local = d.recordings.join(&rec);
    let h = wait_for("the upload to fail", LONG, || async {
        let h = health(daemon.addr).await;
        (h["archive"]["pending"] == 1 && !h["archive"]["error"].is_null()).then_some(h)
    })
    .await;
    assert_eq!(h["status"], "degraded", "{h}");
    assert_eq!(h["archive"]["target"], "s3://stagecal-archive/lab", "{h}");
    let m = get(daemon.addr, "/metrics").await.text();
    assert_eq!(metric(&m, "stagecal_archive_pending"), Some(1.0), "{m}");
    assert_eq!(metric(&m, "stagecal_archive_up"), Some(0.0), "{m}");
    assert!(
        metric(&m, "stagecal_archive_failures_total").unwrap() >= 1.0,
        "{m}"
    );
    // The local replay, to compare with the archive's copy once the local one is gone.
    let local_json = stagecal(
        &["replay", "--format", "json", local.to_str().unwrap()],
        &[],
    );
    assert!(
        local_json.status.success(),
        "{}",
        String::from_utf8_lossy(&local_json.stderr)
    );
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert!(local.exists(), "removed before its upload verified");

    // Killed with the upload queued; the store comes back; the next start sends it.
    daemon.signal("KILL");
    daemon.wait(Duration::from_secs(10)).await;
    s3.resume();
    s3.bucket("stagecal-archive");
    let daemon = serve_env(&d, "b", &env).await;
    let h = wait_for(
        "the upload to verify and the local copy to go",
        LONG,
        || async {
            let h = health(daemon.addr).await;
            (h["archive"]["pending"] == 0 && h["archive"]["removed_local"] == 1).then_some(h)
        },
    )
    .await;
    assert_eq!(h["status"], "ok", "{h}");
    assert_eq!(h["archive"]["uploaded"], 1, "{h}");
    assert!(!local.exists(), "keep_local_days = 0: gone once verified");
    let m = get(daemon.addr, "/metrics").await.text();
    assert_eq!(metric(&m, "stagecal_archive_up"), Some(1.0), "{m}");
    assert_eq!(
        metric(&m, "stagecal_archive_uploaded_total"),
        Some(1.0),
        "{m}"
    );
    assert_eq!(
        metric(&m, "stagecal_archive_local_removed_total"),
        Some(1.0),
        "{m}"
    );

    // The archive's copy replays to the same report, through `s3://`.
    let url = format!("s3://stagecal-archive/lab/bench-s3/{rec}");
    let remote = stagecal(&["replay", "--format", "json", &url], &env);
    assert!(
        remote.status.success(),
        "{}",
        String::from_utf8_lossy(&remote.stderr)
    );
    // Named by its URL instead of its local path, and otherwise the same.
    assert_eq!(
        String::from_utf8_lossy(&remote.stdout),
        String::from_utf8_lossy(&local_json.stdout).replace(local.to_str().unwrap(), &url)
    );
    let info = stagecal(&["info", &url], &env);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(
        String::from_utf8_lossy(&info.stdout).contains("complete"),
        "{}",
        String::from_utf8_lossy(&info.stdout)
    );
    // An object that is not there is an unusable input, named.
    let missing = stagecal(
        &["info", "s3://stagecal-archive/lab/bench-s3/none.mcap"],
        &env,
    );
    assert_eq!(missing.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("none.mcap"),
        "{}",
        String::from_utf8_lossy(&missing.stderr)
    );
    // The period's recordings of a station's folder, for the report.
    let out = tempfile::tempdir().unwrap();
    let data = tempfile::tempdir().unwrap();
    let report = stagecal(
        &[
            "report",
            "--since",
            "1d",
            "--recordings",
            "s3://stagecal-archive/lab/bench-s3",
            "--data",
            data.path().to_str().unwrap(),
            "--out",
            out.path().to_str().unwrap(),
            "--format",
            "json",
        ],
        &env,
    );
    assert!(
        matches!(report.status.code(), Some(0) | Some(3)),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    let written = walk_json(out.path());
    let page: Value = serde_json::from_str(&std::fs::read_to_string(&written).unwrap()).unwrap();
    assert_eq!(
        page["nightly"]["recordings_dir"], "s3://stagecal-archive/lab/bench-s3",
        "{page}"
    );
    assert_eq!(page["nightly"]["analyzed"], 1, "{page}");
    drop(daemon);
}

/// The one JSON file under `dir`.
fn walk_json(dir: &Path) -> std::path::PathBuf {
    let mut found = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if p.extension().is_some_and(|x| x == "json") {
                found.push(p);
            }
        }
    }
    assert_eq!(found.len(), 1, "{found:?}");
    found.pop().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_archive_holds_identical_copies_and_the_station_keeps_their_digest() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("archive");
    let mut c = config(dir.path());
    c.station.id = Some("bench-f".into());
    c.archive.url = Some(format!("file://{}", archive.display()));
    let server = start(&c).await;
    let v = create(server.addr, &program(QUICK, 3)).await;
    let ended = wait_ended(server.addr, &id_of(&v)).await;
    let rec = ended["recording"].as_str().unwrap().to_string();
    wait_analyzed(&server, &rec).await;
    let store = server.app.store.clone();
    let name = rec.clone();
    let up = wait_for("the upload to verify", LONG, || {
        let (store, name) = (store.clone(), name.clone());
        async move { store.upload(&name).unwrap().and_then(|u| u.verified) }
    })
    .await;
    let local = std::fs::read(c.daemon.recordings_dir.join(&rec)).unwrap();
    let copy = std::fs::read(archive.join("bench-f").join(&rec)).unwrap();
    assert_eq!(copy, local, "byte for byte");
    assert_eq!(up.size, local.len() as u64);
    assert_eq!(up.sha256, hex_sha256(&copy));
    assert!(
        up.object.ends_with(&format!("/bench-f/{rec}")),
        "{}",
        up.object
    );
    let stem = rec.strip_suffix(".mcap").unwrap();
    let report =
        std::fs::read_to_string(archive.join("bench-f").join(format!("{stem}.report.json")))
            .unwrap();
    assert_eq!(report, store.get_run(&rec).unwrap().unwrap().report_json);
    // No keep_local_days: the local copy stays.
    assert!(c.daemon.recordings_dir.join(&rec).exists());
    let h = health(server.addr).await;
    assert_eq!(h["status"], "ok", "{h}");
    assert_eq!(h["archive"]["uploaded"], 1, "{h}");
    // `file://` inputs are the files themselves.
    let url = format!("file://{}", archive.join("bench-f").join(&rec).display());
    let out = stagecal(&["info", "--format", "json", &url], &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    server.shutdown().await.unwrap();
}

/// A shipped recording copied into `dir` as `name`.
fn shipped_as(dir: &Path, shipped: &str, name: &str) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let to = dir.join(name);
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("recordings")
            .join(shipped),
        &to,
    )
    .unwrap();
    to
}

fn archive_config(
    dir: &Path,
    station: &str,
    archive: &Path,
    keep_days: Option<f64>,
) -> stagecal::config::Config {
    let mut c = config(dir);
    c.station.id = Some(station.into());
    c.archive.url = Some(format!("file://{}", archive.display()));
    c.archive.keep_local_days = keep_days;
    c
}

/// Attack findings on the archive, each a case here:
/// - a recording a writer still holds (`stagecal acquire` into the recordings
///   directory) is not archived, so not removed; once final, the next start sends it;
/// - an incomplete recording (a full disk, a crash) leaves the queue unarchived, and is
///   archived once recovery made it whole;
/// - a recording that was in the directory without a run goes with its report;
/// - one that vanished before its upload is counted as gone, not as uploaded.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_final_recordings_are_archived_and_a_vanished_one_is_not_counted() {
    use stagecal::format::recorder::RecordMsg;
    use stagecal::format::{Recorder, RecorderConfig};
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("archive");
    let c = archive_config(dir.path(), "bench-h", &archive, Some(0.0));
    let rec = c.daemon.recordings_dir.clone();
    // There before the archive was set, never analysed.
    shipped_as(&rec, "paper-x.mcap", "before.mcap");
    // A live writer's file: its first message written, the lock held.
    let held = rec.join("held.mcap");
    let writer = Recorder::create(&held, RecorderConfig::default()).unwrap();
    let mut cfg = stagecal::source::sim::SimConfig::preset("paper-x").unwrap();
    cfg.program.sweep.count = 4;
    cfg.daq.sample_rate_hz = 2048.0;
    let mut frames = stagecal::source::sim::Simulation::new(cfg).unwrap();
    let first = frames.next().expect("the twin starts with /session");
    writer
        .send(RecordMsg::from_frame(first).expect("a recorded frame"))
        .unwrap();
    let server = start(&c).await;
    let store = server.app.store.clone();
    let s2 = store.clone();
    let up = wait_for("the old recording to be archived", LONG, || {
        let s = s2.clone();
        async move { s.upload("before.mcap").unwrap().and_then(|u| u.verified) }
    })
    .await;
    let copy = std::fs::read(archive.join("bench-h/before.mcap")).unwrap();
    assert_eq!(up.sha256, hex_sha256(&copy));
    let report = std::fs::read_to_string(archive.join("bench-h/before.report.json")).unwrap();
    assert!(
        report.contains("\"ratio\""),
        "its report goes beside it: {report}"
    );
    // The held file: not queued, not archived, not removed.
    assert_eq!(store.upload("held.mcap").unwrap(), None);
    assert!(held.exists() && !archive.join("bench-h/held.mcap").exists());
    // An incomplete recording queued (as a failed session's is): out of the queue.
    let cut = rec.join("cut.mcap");
    let whole = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-resolution-x.mcap"),
    )
    .unwrap();
    std::fs::write(&cut, &whole[..whole.len() * 7 / 10]).unwrap();
    assert!(store.queue_upload("cut.mcap", 1).unwrap());
    // And one that vanished before its upload.
    assert!(store.queue_upload("ghost.mcap", 2).unwrap());
    let s3 = store.clone();
    wait_for("the queue to settle", LONG, || {
        let s = s3.clone();
        async move { (s.upload_backlog().unwrap().depth == 0).then_some(()) }
    })
    .await;
    assert_eq!(store.upload("cut.mcap").unwrap(), None, "out of the queue");
    assert!(cut.exists() && !archive.join("bench-h/cut.mcap").exists());
    let h = health(server.addr).await;
    assert_eq!(h["archive"]["uploaded"], 1, "{h}");
    assert_eq!(h["archive"]["gone"], 1, "{h}");
    server.shutdown().await.unwrap();

    // The writer finishes; the next start recovers the cut file and sends both.
    for f in frames {
        if let Some(m) = RecordMsg::from_frame(f) {
            writer.send(m).unwrap();
        }
    }
    writer.finish().unwrap();
    let server = start(&c).await;
    let store = server.app.store.clone();
    for name in ["held.mcap", "cut.mcap"] {
        let s = store.clone();
        let n = name.to_string();
        let up = wait_for("the final recordings to be archived", LONG, || {
            let (s, n) = (s.clone(), n.clone());
            async move { s.upload(&n).unwrap().and_then(|u| u.verified) }
        })
        .await;
        let copy = std::fs::read(archive.join("bench-h").join(name)).unwrap();
        assert_eq!(up.sha256, hex_sha256(&copy), "{name}");
        assert!(
            stagecal::format::info::info(&archive.join("bench-h").join(name))
                .unwrap()
                .complete,
            "{name}"
        );
    }
    server.shutdown().await.unwrap();
}

/// Attack findings: an archived object rewritten with other bytes of the same length
/// keeps the local copy until the archive holds the right bytes again (the read-back
/// before removal sees it, and the station writes its own object again); a second data
/// directory under the same station id never uploads over the first's object; an
/// object this data directory left unfinished is written again, not taken for another's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_archive_copy_that_changed_or_belongs_to_another_keeps_the_local_one() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("archive");
    // keep_local_days of 8 s: removal comes after the copy has been tampered with,
    // also on a loaded machine, where the upload and its verification can take
    // seconds (at 2 s, the removal sometimes came first).
    let keep = 8.0 / 86_400.0;
    let a = dir.path().join("a");
    let ca = archive_config(&a, "dup", &archive, Some(keep));
    let mine = shipped_as(&ca.daemon.recordings_dir, "paper-x.mcap", "same.mcap");
    let original = std::fs::read(&mine).unwrap();
    // An upload of `left.mcap` this data directory began and never finished: its
    // object holds other bytes.
    shipped_as(
        &ca.daemon.recordings_dir,
        "paper-resolution-x.mcap",
        "left.mcap",
    );
    {
        let s = stagecal::store::Store::open(&ca.daemon.data_dir).unwrap();
        s.queue_upload("left.mcap", 1).unwrap();
        s.upload_started("left.mcap").unwrap();
    }
    std::fs::create_dir_all(archive.join("dup")).unwrap();
    std::fs::write(archive.join("dup/left.mcap"), b"half an upload").unwrap();
    let server = start(&ca).await;
    let store = server.app.store.clone();
    let s = store.clone();
    let up = wait_for("the upload", LONG, || {
        let s = s.clone();
        async move { s.upload("same.mcap").unwrap().and_then(|u| u.verified) }
    })
    .await;
    let object = archive.join("dup/same.mcap");
    let mut bytes = std::fs::read(&object).unwrap();
    assert_eq!(bytes.len() as u64, up.size);
    bytes
        .iter_mut()
        .skip(1000)
        .take(64)
        .for_each(|b| *b ^= 0x5a);
    std::fs::write(&object, &bytes).unwrap();
    // Past keep_local_days: removed only once the archive returns the original again.
    let h = wait_for("the local copies to go", LONG, || async {
        let h = health(server.addr).await;
        (h["archive"]["removed_local"] == 2).then_some(h)
    })
    .await;
    assert_eq!(h["status"], "ok", "{h}");
    assert!(!mine.exists());
    assert_eq!(
        std::fs::read(&object).unwrap(),
        original,
        "written again before removal"
    );
    let left = std::fs::read(archive.join("dup/left.mcap")).unwrap();
    assert_eq!(
        left,
        std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-resolution-x.mcap")
        )
        .unwrap(),
        "its own unfinished object written again"
    );
    server.shutdown().await.unwrap();
    let bytes = original;

    // Another data directory under the same id, with another recording of that name.
    let b = dir.path().join("b");
    let cb = archive_config(&b, "dup", &archive, Some(0.0));
    let theirs = shipped_as(&cb.daemon.recordings_dir, "paper-y.mcap", "same.mcap");
    let other = start(&cb).await;
    let h = wait_for("the second station to be refused", LONG, || async {
        let h = health(other.addr).await;
        h["archive"]["error"]
            .as_str()
            .is_some_and(|e| e.contains("different object"))
            .then_some(h)
    })
    .await;
    assert_eq!(h["archive"]["pending"], 1, "{h}");
    assert!(theirs.exists(), "kept, not uploaded over the other");
    assert_eq!(
        std::fs::read(&object).unwrap(),
        bytes,
        "the object is untouched"
    );
    other.shutdown().await.unwrap();
}

/// Attack finding: an object store that accepts connections and never answers. The
/// upload under way is reported past its stall limit (30 s), before its requests' own
/// two-minute limit ends it: `/healthz` degraded, `stagecal_archive_up` 0.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_archive_that_never_answers_is_reported_within_the_stall_limit() {
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = silent.local_addr().unwrap().port();
    // Accepted and held open, never answered.
    let held = std::thread::spawn(move || {
        let mut open = Vec::new();
        for s in silent.incoming().take(16) {
            open.push(s);
        }
        open
    });
    let d = dirs();
    shipped_as(&d.recordings, "paper-resolution-x.mcap", "waiting.mcap");
    let mut text = std::fs::read_to_string(&d.config).unwrap();
    text.push_str("[station]\nid = \"bench-silent\"\n[archive]\nurl = \"s3://silent-bucket/lab\"\nkeep_local_days = 0\n");
    std::fs::write(&d.config, text).unwrap();
    let env: Vec<(String, String)> = [
        ("AWS_ENDPOINT_URL", format!("http://127.0.0.1:{port}")),
        ("AWS_ALLOW_HTTP", "true".into()),
        ("AWS_ACCESS_KEY_ID", "x".into()),
        ("AWS_SECRET_ACCESS_KEY", "y".into()),
        ("AWS_REGION", "us-east-1".into()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let daemon = serve_env(&d, "silent", &env).await;
    let started = std::time::Instant::now();
    let h = wait_for("the stall to be reported", LONG, || async {
        let h = health(daemon.addr).await;
        h["archive"]["error"]
            .as_str()
            .is_some_and(|e| e.contains("has gone on for"))
            .then_some(h)
    })
    .await;
    let waited = started.elapsed().as_secs_f64();
    assert!(waited < 60.0, "reported after {waited:.0} s");
    assert_eq!(h["status"], "degraded", "{h}");
    assert_eq!(h["archive"]["pending"], 1, "{h}");
    assert_eq!(
        h["archive"]["connected"], false,
        "a stall is not a connection: {h}"
    );
    let m = get(daemon.addr, "/metrics").await.text();
    assert_eq!(metric(&m, "stagecal_archive_up"), Some(0.0), "{m}");
    assert!(d.recordings.join("waiting.mcap").exists());
    drop(daemon);
    drop(held);
}
