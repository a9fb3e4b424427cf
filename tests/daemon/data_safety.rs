//! Issue 11, findings 1-3: one owner per directory, and recovery never destroys.
//!
//! - Two daemons on one data directory (or one recordings directory): the second
//!   refuses, naming the directory and the first's PID; the first's recording is whole
//!   and its session `finished` (it used to be replaced by the second's "recovery").
//! - `Server::start` refuses a directory this process holds, and takes it once free.
//! - A recording a live writer holds is not touched by recovery at start.
//! - `stagecal report` refuses a data directory a daemon holds.
//! - `stagecal recover F F` (and through a symlink or a hard link) is refused, the input
//!   byte-identical (it used to be truncated to 178 bytes).
//! - Empty, 6-byte, magic-only and foreign inputs: `recover` exits 2 naming the file
//!   and writes nothing; the daemon starts, leaves them byte-identical and says so in
//!   its log and the sessions' errors (it used to overwrite them with an empty MCAP).
//!
//! Real binary (`CARGO_BIN_EXE_stagecal`), real MCAP files, real SQLite.

use crate::common;

use common::process::{dirs, serve, spawn, spawn_with, start_session_at, wait_elapsed};
use common::{get, wait_for};
use stagecal::config::Config;
use stagecal::daemon::Server;
use stagecal::format::info::info;
use stagecal::format::recorder::{Cadence, RecordMsg};
use stagecal::format::{Recorder, RecorderConfig, RecordingWriter};
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation};
use stagecal::store::{SessionRow, Store};
use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

/// The first six bytes of the MCAP magic: what a kill right after `create` can leave.
const SIX: &[u8] = b"\x89MCAP0";
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn stagecal(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn recover(input: &Path, output: &Path) -> Output {
    stagecal(&["recover".as_ref(), input.as_os_str(), output.as_os_str()])
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The frames of a small twin run (paper-x, 4 sweeps at 10240 S/s: about 1 MB).
fn frames() -> Vec<Frame> {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.program.sweep.count = 4;
    c.daq.sample_rate_hz = 10_240.0;
    Simulation::new(c).unwrap().collect()
}

/// A complete recording of [`frames`] at `path`; returns its bytes.
fn write_recording(path: &Path) -> Vec<u8> {
    let file = std::fs::File::create(path).unwrap();
    let mut w = RecordingWriter::new(path.display().to_string(), file).unwrap();
    for f in frames() {
        w.write_frame(&f).unwrap();
    }
    w.finish().unwrap();
    std::fs::read(path).unwrap()
}

/// A recording cut at 70 %, as a crash leaves it; returns its bytes.
fn truncated_recording(path: &Path) -> Vec<u8> {
    let bytes = write_recording(path);
    let cut = &bytes[..bytes.len() * 7 / 10];
    std::fs::write(path, cut).unwrap();
    cut.to_vec()
}

/// Files in `dir` whose name has `part` (temporary files left behind).
fn leftovers(dir: &Path, part: &str) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(part))
        .collect()
}

/// A session row left `running` by a daemon that died, recording to `recording`.
fn running_session(id: &str, recording: &str) -> SessionRow {
    SessionRow {
        id: id.into(),
        kind: "program".into(),
        state: "running".into(),
        source_json: "{}".into(),
        record: true,
        recording: Some(recording.into()),
        created_ns: 1,
        updated_ns: 1,
        report_json: None,
        error: None,
        operator: None,
        notes: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_daemon_on_the_same_directories_refuses_and_the_first_recording_is_whole() {
    let d = dirs();
    let mut a = serve(&d, "a").await;
    // 25 s of data at 5x: about 5 s of wall time, recording all along.
    let view = start_session_at(a.addr, 41, 5.0).await;
    let id = view["id"].as_str().unwrap().to_string();
    let name = view["recording"].as_str().unwrap().to_string();
    let path = d.recordings.join(&name);
    wait_elapsed(a.addr, &id, 1.0).await;

    // B: the same config, so the same data and recordings directories.
    let mut b = spawn(&d, "b");
    let st = b.wait(Duration::from_secs(30)).await;
    let log = b.log();
    // Exit 2: the directory given cannot be used (issue 14's exit status rule).
    assert_eq!(st.code(), Some(2), "B must refuse: {st}\n{log}");
    assert!(log.contains(&d.data.display().to_string()), "{log}");
    assert!(log.contains(&format!("PID {}", a.pid())), "{log}");
    assert!(log.contains("stagecal serve"), "{log}");
    assert!(!log.contains("recovered"), "{log}");

    // C: its own data directory, A's recordings directory.
    let c_config = d.root.join("c.toml");
    std::fs::write(
        &c_config,
        format!(
            "[daemon]\nrecordings_dir = '{}'\ndata_dir = '{}'\n",
            d.recordings.display(),
            d.root.join("var-c").display()
        ),
    )
    .unwrap();
    let mut c = spawn_with(&c_config, d.root.join("stderr-c.txt"));
    let st = c.wait(Duration::from_secs(30)).await;
    let log = c.log();
    assert_eq!(st.code(), Some(2), "C must refuse: {st}\n{log}");
    assert!(log.contains(&d.recordings.display().to_string()), "{log}");
    assert!(log.contains(&format!("PID {}", a.pid())), "{log}");

    // Both refused while A was still recording.
    let v = get(a.addr, &format!("/api/v1/sessions/{id}")).await.json();
    assert_eq!(v["state"], "running", "{v}");

    let v = wait_for("A's session to end", Duration::from_secs(60), || async {
        let v = get(a.addr, &format!("/api/v1/sessions/{id}")).await.json();
        (v["state"] != "running").then_some(v)
    })
    .await;
    assert_eq!(v["state"], "finished", "{v}");
    let points = v["progress"]["points"].as_u64().unwrap();
    assert_eq!(Some(points), v["progress"]["planned"].as_u64(), "{v}");
    // The file on disk is A's whole recording: complete, and it replays to A's points.
    let i = info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
    assert!(i.duration_s > 20.0, "{}", i.duration_s);
    let cfg = Config::load(&d.config).unwrap();
    let run = stagecal::pipeline::replay::replay_file(&path, &cfg.capture, &|_| {}).unwrap();
    assert_eq!(run.points.len() as u64, points);
    a.signal("TERM");
    assert_eq!(a.wait(Duration::from_secs(15)).await.code(), Some(0));
    let store = Store::open(&d.data).unwrap();
    assert_eq!(store.get_session(&id).unwrap().unwrap().state, "finished");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn server_start_refuses_a_directory_this_process_holds_and_takes_it_once_free() {
    let d = dirs();
    let cfg = Config::load(&d.config).unwrap();
    let bind = "127.0.0.1:0".parse().unwrap();
    let first = Server::start(cfg.clone(), bind).await.unwrap();
    let err = match Server::start(cfg.clone(), bind).await {
        Ok(_) => panic!("a second server on the same directories started"),
        Err(e) => format!("{e:#}"),
    };
    assert!(err.contains(&d.data.display().to_string()), "{err}");
    assert!(
        err.contains(&format!("PID {}", std::process::id())),
        "{err}"
    );
    first.shutdown().await.unwrap();
    let again = Server::start(cfg, bind).await.unwrap();
    again.shutdown().await.unwrap();
}

/// A recorder writing into the recordings directory (`acquire`, or a daemon of another
/// data directory) holds its file: the daemon's recovery at start leaves it alone, and
/// the writer finishes it whole.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recovery_at_start_leaves_a_recording_its_writer_holds() {
    let d = dirs();
    std::fs::create_dir_all(&d.recordings).unwrap();
    let path = d.recordings.join("live.mcap");
    let rec = Recorder::create(
        &path,
        RecorderConfig {
            cadence: Cadence::Driven,
            ..Default::default()
        },
    )
    .unwrap();
    let flush = rec.flush_handle().unwrap();
    let mut sent = 0u64;
    let all = frames();
    let (first, rest) = all.split_at(all.len() / 2);
    // What a live session records of the twin: all but its events.
    let send = |f: &Frame| match f {
        Frame::Event { .. } => None,
        f => RecordMsg::from_frame(f.clone()),
    };
    for m in first.iter().filter_map(send) {
        rec.send(m).unwrap();
        sent += 1;
    }
    assert!(flush.request());
    wait_for("a chunk on disk", Duration::from_secs(20), || async {
        (flush.flushes() >= 1).then_some(())
    })
    .await;
    // The recorder may still be writing out what was queued before the flush (a loaded
    // machine): the file is compared once it has stopped changing.
    let mut before = std::fs::read(&path).unwrap();
    loop {
        tokio::time::sleep(Duration::from_millis(300)).await;
        let now = std::fs::read(&path).unwrap();
        if now == before {
            break;
        }
        before = now;
    }
    let inode = std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(&path).unwrap());
    assert!(!info(&path).unwrap().complete);

    let server = Server::start(
        Config::load(&d.config).unwrap(),
        "127.0.0.1:0".parse().unwrap(),
    )
    .await
    .unwrap();
    // Untouched by the recovery: the same file (a recovery writes a copy and renames it
    // over), byte for byte.
    assert_eq!(
        std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(&path).unwrap()),
        inode,
        "recovery replaced a live file"
    );
    assert!(
        std::fs::read(&path).unwrap() == before,
        "recovery touched a live file"
    );
    assert!(server.app.store.get_run("live.mcap").unwrap().is_none());
    assert!(leftovers(&d.recordings, "recovering").is_empty());

    for m in rest.iter().filter_map(send) {
        rec.send(m).unwrap();
        sent += 1;
    }
    let summary = rec.finish().unwrap();
    assert_eq!(summary.write.total_messages(), sent);
    let i = info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
    assert_eq!(i.summary_messages, Some(sent));
    server.shutdown().await.unwrap();
}

/// The positive path of start-up recovery: a truncated recording no one holds is
/// rewritten in place, complete, with the original's permissions, and its session
/// `interrupted` with the analysis.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recovery_at_start_rewrites_a_dead_writers_file_in_place_keeping_its_mode() {
    use std::os::unix::fs::PermissionsExt;
    let d = dirs();
    std::fs::create_dir_all(&d.recordings).unwrap();
    let path = d.recordings.join("dead.mcap");
    truncated_recording(&path);
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o604)).unwrap();
    Store::open(&d.data)
        .unwrap()
        .insert_session(&running_session("killed", "dead.mcap"))
        .unwrap();
    let server = Server::start(
        Config::load(&d.config).unwrap(),
        "127.0.0.1:0".parse().unwrap(),
    )
    .await
    .unwrap();
    let i = info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
    let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
    assert_eq!(format!("{mode:o}"), "604");
    assert!(leftovers(&d.recordings, "recovering").is_empty());
    let s = server.app.store.get_session("killed").unwrap().unwrap();
    assert_eq!(s.state, "interrupted");
    assert!(s.error.unwrap().contains("was recovered"));
    assert!(server.app.store.get_run("dead.mcap").unwrap().is_some());
    server.shutdown().await.unwrap();
}

/// A complete recording whose session is still `running` (the session's last write
/// failed, on a full disk, or the daemon stopped between the recording's end and the
/// result's write): the next start gives the session its run, not only `interrupted`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_complete_recording_of_a_session_left_running_gets_its_run_at_start() {
    let d = dirs();
    std::fs::create_dir_all(&d.recordings).unwrap();
    let path = d.recordings.join("whole.mcap");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-resolution-x.mcap");
    std::fs::copy(&shipped, &path).unwrap();
    let before = std::fs::read(&path).unwrap();
    Store::open(&d.data)
        .unwrap()
        .insert_session(&running_session("last-write-lost", "whole.mcap"))
        .unwrap();
    let server = Server::start(
        Config::load(&d.config).unwrap(),
        "127.0.0.1:0".parse().unwrap(),
    )
    .await
    .unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "a whole file is not rewritten"
    );
    let s = server
        .app
        .store
        .get_session("last-write-lost")
        .unwrap()
        .unwrap();
    assert_eq!(s.state, "interrupted");
    assert!(s.error.unwrap().contains("recording is complete"));
    let report: serde_json::Value =
        serde_json::from_str(&s.report_json.expect("a report")).unwrap();
    let run = server
        .app
        .store
        .get_run("whole.mcap")
        .unwrap()
        .expect("its run");
    let stored: serde_json::Value = serde_json::from_str(&run.report_json).unwrap();
    assert_eq!(report["runs"][0], stored, "the session's report is its run");
    assert!(
        stored["points"].as_array().is_some_and(|p| !p.is_empty()),
        "{stored}"
    );
    server.shutdown().await.unwrap();
}

/// A second recorder on a file being written (two sessions given one name) is refused,
/// and does not empty the file first.
#[test]
fn a_second_recorder_on_a_file_being_written_is_refused_and_the_file_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("busy.mcap");
    let rec = Recorder::create(&path, RecorderConfig::default()).unwrap();
    let f = frames();
    let Frame::Session { log_time, session } = f[0].clone() else {
        panic!("the twin starts with /session")
    };
    rec.send(RecordMsg::Session {
        log_time,
        session: Box::new(session),
    })
    .unwrap();
    let err = match Recorder::create(&path, RecorderConfig::default()) {
        Ok(_) => panic!("a second writer was allowed"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains(&path.display().to_string()), "{err}");
    assert!(err.contains("another writer holds"), "{err}");
    let summary = rec.finish().unwrap();
    assert_eq!(summary.write.total_messages(), 1);
    let i = info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
    assert_eq!(i.summary_messages, Some(1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn report_refuses_a_data_directory_a_daemon_holds() {
    let d = dirs();
    let out = d.root.join("reports");
    let server = Server::start(
        Config::load(&d.config).unwrap(),
        "127.0.0.1:0".parse().unwrap(),
    )
    .await
    .unwrap();
    let args: Vec<&std::ffi::OsStr> = vec![
        "report".as_ref(),
        "--recordings".as_ref(),
        d.recordings.as_os_str(),
        "--data".as_ref(),
        d.data.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    let o = stagecal(&args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&d.data.display().to_string()), "{err}");
    assert!(
        err.contains(&format!("PID {}", std::process::id())),
        "{err}"
    );
    assert!(!out.exists(), "a refused report wrote {}", out.display());
    server.shutdown().await.unwrap();
    // Once the daemon is gone, the same report runs.
    let o = stagecal(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(out.exists());
}

#[test]
fn recover_refuses_its_own_input_by_any_path_and_leaves_it_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let f = dir.join("cut.mcap");
    let bytes = truncated_recording(&f);
    assert!(bytes.len() > 500_000, "{}", bytes.len());
    let link = dir.join("link.mcap");
    std::os::unix::fs::symlink(&f, &link).unwrap();
    let hard = dir.join("hard.mcap");
    std::fs::hard_link(&f, &hard).unwrap();
    std::fs::create_dir(dir.join("sub")).unwrap();
    let spelled = dir.join("sub/../cut.mcap");
    for (input, output) in [
        (&f, &f),
        (&f, &link),
        (&link, &f),
        (&link, &link),
        (&f, &hard),
        (&f, &spelled),
    ] {
        let o = recover(input, output);
        let err = stderr(&o);
        let what = format!("recover {} {}", input.display(), output.display());
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(&output.display().to_string()), "{what}: {err}");
        assert!(
            err.contains("refusing to overwrite what the command reads"),
            "{what}: {err}"
        );
        let now = std::fs::read(&f).unwrap();
        assert!(
            now == bytes,
            "{what}: the input is now {} bytes, was {}",
            now.len(),
            bytes.len()
        );
        assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
    }
    assert!(leftovers(dir, "recovering").is_empty());

    // To another file, it works; an existing output is replaced whole with --force
    // only (issue 28, item 15), and left as it was without.
    let out = dir.join("out.mcap");
    std::fs::write(&out, b"an older file").unwrap();
    let o = recover(&link, &out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), b"an older file");
    let o = stagecal(&[
        "recover".as_ref(),
        link.as_os_str(),
        out.as_os_str(),
        "--force".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("kept"));
    let i = info(&out).unwrap();
    assert!(i.complete, "{:?}", i.problem);
    assert!(i.summary_messages.unwrap() > 0);
    assert_eq!(std::fs::read(&f).unwrap(), bytes);
    assert!(leftovers(dir, "recovering").is_empty());
    // Created as stagecal creates files (0644 less the umask), not owner-only as a
    // temp file.
    use std::os::unix::fs::PermissionsExt;
    let fresh = dir.join("fresh.mcap");
    std::fs::write(&fresh, b"").unwrap();
    let want = std::fs::metadata(&fresh).unwrap().permissions().mode() & 0o644;
    let got = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
    assert_eq!(format!("{got:o}"), format!("{want:o}"));
}

#[test]
fn recover_refuses_empty_tiny_messageless_and_foreign_inputs_with_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    for (name, content, says) in [
        ("empty.mcap", &b""[..], "empty (0 bytes)"),
        ("six.mcap", SIX, "6 bytes long"),
        ("magic.mcap", MAGIC, "empty (no messages)"),
        ("text.mcap", &b"not an mcap file"[..], "MCAP magic"),
    ] {
        let input = dir.join(name);
        std::fs::write(&input, content).unwrap();
        let out = dir.join(format!("out-{name}"));
        let o = recover(&input, &out);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(&input.display().to_string()), "{name}: {err}");
        assert!(err.contains(says), "{name}: {err}");
        assert!(!String::from_utf8_lossy(&o.stdout).contains("recovered"));
        assert!(!out.exists(), "{name}: wrote {}", out.display());
        assert_eq!(std::fs::read(&input).unwrap(), content, "{name}");
    }
    assert!(leftovers(dir, "recovering").is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_daemon_starts_and_leaves_empty_and_tiny_recordings_untouched_and_says_so() {
    let d = dirs();
    std::fs::create_dir_all(&d.recordings).unwrap();
    let files: [(&str, &str, &[u8], &str); 3] = [
        ("at-once", "empty.mcap", b"", "empty (0 bytes)"),
        ("early", "six.mcap", SIX, "6 bytes long"),
        ("header", "magic.mcap", MAGIC, "no messages"),
    ];
    {
        let store = Store::open(&d.data).unwrap();
        for (id, name, content, _) in files {
            std::fs::write(d.recordings.join(name), content).unwrap();
            store.insert_session(&running_session(id, name)).unwrap();
        }
    }
    let mut daemon = serve(&d, "start").await;
    let log = daemon.log();
    for (id, name, content, says) in files {
        let path = d.recordings.join(name);
        let now = std::fs::read(&path).unwrap();
        assert!(
            now == content,
            "{name}: now {} bytes, was {}",
            now.len(),
            content.len()
        );
        let line = log
            .lines()
            .find(|l| l.contains(name) && l.contains("left untouched"))
            .unwrap_or_else(|| panic!("no log line for {name}:\n{log}"));
        assert!(line.contains(says), "{line}");
        let v = get(daemon.addr, &format!("/api/v1/sessions/{id}"))
            .await
            .json();
        assert_eq!(v["state"], "interrupted", "{v}");
        let error = v["error"].as_str().unwrap();
        assert!(error.contains("left untouched"), "{error}");
        assert!(error.contains(says), "{error}");
    }
    assert!(!log.contains("recovered an interrupted recording"), "{log}");
    assert!(leftovers(&d.recordings, "recovering").is_empty());
    daemon.signal("TERM");
    assert_eq!(daemon.wait(Duration::from_secs(15)).await.code(), Some(0));
}
