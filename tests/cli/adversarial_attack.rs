//! What an hour of attack with the binary and the README only found, after the outputs,
//! inputs, stdout and signal tables were in place: each finding, with what is like it.
//!
//! - an output that is the process's own stdout gets only its own bytes, never the
//!   command's `wrote …` line; two outputs into it are a clash; its reader going away
//!   ends the command as a closed stdout does (SIGPIPE);
//! - a dangling symbolic link as an output is the file it names (the link stays), and
//!   two outputs through it are one file;
//! - the nightly report checks its files as one plan: no planted link turns it into an
//!   overwrite of a recording, and a FIFO nobody reads refuses it before a file is
//!   written;
//! - `info` and `recover` take a recording given as a stream (`<(…)`);
//! - bytes zeroed from some point are refused at the first zero record, not read as
//!   gigabytes of empty records;
//! - `--help` through a failing stdout; a report date after today; `replay`'s warnings
//!   on stderr; a daemon stopped under `acquire --to`; the recordings list and `info`
//!   agreeing on an empty recording; a report date out of range named so.

use crate::adversarial;

use adversarial::{bin, http, is_root, sample, serve, signal, text, wait_exit, wait_for};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// Runs the binary in `dir` with stdout into the file `stdout` (as `> FILE` does).
fn to_file(dir: &Path, args: &[&str], stdout: &Path) -> Output {
    bin()
        .args(args)
        .current_dir(dir)
        .stdout(std::fs::File::create(stdout).unwrap())
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn run(dir: &Path, args: &[&str]) -> Output {
    bin().args(args).current_dir(dir).output().unwrap()
}

fn info_json(path: &Path) -> serde_json::Value {
    let o = bin()
        .args(["info", "--format", "json"])
        .arg(path)
        .output()
        .unwrap();
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("info of {}: {e}: {}", path.display(), text(&o.stderr)))
}

/// A truncated copy of a small recording, in `dir`.
fn cut(dir: &Path) -> std::path::PathBuf {
    let bytes = std::fs::read(sample("paper-resolution-x.mcap")).unwrap();
    let p = dir.join("cut.mcap");
    std::fs::write(&p, &bytes[..bytes.len() * 2 / 3]).unwrap();
    p
}

/// Every writer whose output is a recording or a report, with `--out /dev/stdout` and
/// stdout a file: the file holds the output and nothing else; the command's own line
/// went to stderr.
#[test]
fn an_output_to_stdout_holds_its_own_bytes_only() {
    let d = tempfile::tempdir().unwrap();
    let cut = cut(d.path());
    let cut = cut.to_str().unwrap();
    let x = sample("paper-resolution-x.mcap");
    let x = x.to_str().unwrap();
    let recordings: &[(&str, &[&str])] = &[
        (
            "simulate",
            &[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--sample-rate",
                "2048",
                "--out",
                "/dev/stdout",
            ],
        ),
        ("recover", &["recover", cut, "/dev/stdout"]),
        (
            "acquire",
            &[
                "acquire",
                "--preset",
                "paper-resolution-x",
                "--sample-rate",
                "2048",
                "--speed",
                "1000",
                "--out",
                "/dev/stdout",
            ],
        ),
    ];
    for (name, args) in recordings {
        let f = d.path().join(format!("{name}.mcap"));
        let o = to_file(d.path(), args, &f);
        assert!(
            matches!(o.status.code(), Some(0) | Some(3)),
            "{name}: {}",
            text(&o.stderr)
        );
        let v = info_json(&f);
        assert_eq!(v[0]["complete"], true, "{name}: {v}");
        assert!(
            text(&o.stderr).contains("/dev/stdout"),
            "{name}: its line is on stderr: {}",
            text(&o.stderr)
        );
    }
    let f = d.path().join("report.json");
    let o = to_file(
        d.path(),
        &["replay", "--format", "json", "--out", "/dev/stdout", x],
        &f,
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&f).unwrap()).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 1);
}

/// Into a pipe: a recording written to `/dev/stdout | cat > F` is whole.
#[test]
fn a_recording_into_a_pipe_is_whole() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("piped.mcap");
    let mut sim = bin()
        .args([
            "simulate",
            "--preset",
            "paper-resolution-x",
            "--sample-rate",
            "2048",
        ])
        .args(["--out", "/dev/stdout"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut cat = Command::new("cat")
        .stdin(sim.stdout.take().unwrap())
        .stdout(std::fs::File::create(&f).unwrap())
        .spawn()
        .unwrap();
    let st = wait_exit(&mut sim, Duration::from_secs(120), "simulate");
    assert!(st.success(), "{st}");
    cat.wait().unwrap();
    assert_eq!(info_json(&f)[0]["complete"], true);
}

/// Two outputs into one stdout, or through one dangling link, are one file: refused
/// before anything is written.
#[test]
fn two_outputs_into_one_stream_or_one_link_are_a_clash() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("both");
    let o = to_file(
        d.path(),
        &[
            "simulate",
            "--preset",
            "paper-resolution-x",
            "--out",
            "/dev/stdout",
            "--truth",
            "/dev/stdout",
        ],
        &f,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("is also --out"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(std::fs::metadata(&f).unwrap().len(), 0);

    std::os::unix::fs::symlink("G", d.path().join("Gsym")).unwrap();
    let x = sample("paper-resolution-x.mcap");
    let o = run(
        d.path(),
        &[
            "replay",
            x.to_str().unwrap(),
            "--out",
            "G",
            "--compensation",
            "Gsym",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(!d.path().join("G").exists());
    assert!(std::fs::symlink_metadata(d.path().join("Gsym"))
        .unwrap()
        .file_type()
        .is_symlink());
}

/// A dangling link as an output: the file it names is made, the link stays a link.
#[test]
fn a_dangling_link_as_an_output_makes_its_file() {
    let d = tempfile::tempdir().unwrap();
    std::os::unix::fs::symlink("made.json", d.path().join("link.json")).unwrap();
    let x = sample("paper-resolution-x.mcap");
    let o = run(
        d.path(),
        &[
            "replay",
            "--format",
            "json",
            x.to_str().unwrap(),
            "--out",
            "link.json",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert!(std::fs::symlink_metadata(d.path().join("link.json"))
        .unwrap()
        .file_type()
        .is_symlink());
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("made.json")).unwrap()).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 1);
}

/// `--out /dev/stdout` whose reader has gone: the end of a pipe's writer, quietly.
#[test]
fn an_output_to_a_closed_stdout_pipe_ends_as_sigpipe() {
    let d = tempfile::tempdir().unwrap();
    let cut = cut(d.path());
    let x = sample("paper-x.mcap");
    for args in [
        vec![
            "replay",
            "--format",
            "json",
            "--out",
            "/dev/stdout",
            x.to_str().unwrap(),
        ],
        vec!["recover", cut.to_str().unwrap(), "/dev/stdout"],
    ] {
        let mut child = bin()
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The reading end closed before the command writes.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        assert_eq!(
            o.status.signal(),
            Some(libc::SIGPIPE),
            "{args:?}: {} {}",
            o.status,
            text(&o.stderr)
        );
        assert!(!text(&o.stderr).contains("error"), "{}", text(&o.stderr));
    }
}

fn report_args(date: &str) -> Vec<&str> {
    vec![
        "report",
        "--date",
        date,
        "--recordings",
        "recs",
        "--data",
        "var",
        "--out",
        "out",
    ]
}

/// A recordings directory with one recording modified on `date` (noon, local time).
fn report_dir(date: &str) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    std::fs::create_dir(d.path().join("recs")).unwrap();
    let rec = d.path().join("recs/x.mcap");
    std::fs::copy(sample("paper-resolution-x.mcap"), &rec).unwrap();
    let st = Command::new("touch")
        .args(["-d", &format!("{date} 12:00")])
        .arg(&rec)
        .status()
        .unwrap();
    assert!(st.success());
    d
}

/// A link planted in the report's directory, to a recording: refused, the recording
/// untouched; and no file of the report is written when one of them is refused.
#[test]
fn the_nightly_report_plans_its_files_before_writing_one() {
    let date = "2026-12-20";
    let d = report_dir(date);
    let day = d.path().join("out").join(date);
    std::fs::create_dir_all(&day).unwrap();
    let before = std::fs::read(d.path().join("recs/x.mcap")).unwrap();
    std::os::unix::fs::symlink("../../recs/x.mcap", day.join("points.csv")).unwrap();
    let o = run(d.path(), &report_args(date));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("refusing to overwrite what the command reads"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(std::fs::read(d.path().join("recs/x.mcap")).unwrap(), before);
    assert!(
        !day.join("index.html").exists(),
        "nothing written before the refusal"
    );
    std::fs::remove_file(day.join("points.csv")).unwrap();

    // A FIFO nobody reads among the files: refused before any file is written.
    std::fs::write(day.join("index.html"), "MARK").unwrap();
    assert!(Command::new("mkfifo")
        .arg(day.join("report.md"))
        .status()
        .unwrap()
        .success());
    let o = run(d.path(), &report_args(date));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("no process reads"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(day.join("index.html")).unwrap(),
        "MARK"
    );
}

/// A day after today has nothing to report: refused, as the daemon refuses it.
#[test]
fn a_report_of_a_day_after_today_is_refused() {
    let d = report_dir("2026-12-20");
    let tomorrow = (chrono::Local::now().date_naive() + chrono::Days::new(1)).to_string();
    let o = run(d.path(), &report_args(&tomorrow));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("after today"),
        "{}",
        text(&o.stderr)
    );
    assert!(!d.path().join("out").exists());
}

/// A recording given as a stream: `info` reads it to its footer and calls it complete,
/// `recover` copies it.
#[test]
fn info_and_recover_take_a_recording_given_as_a_stream() {
    let d = tempfile::tempdir().unwrap();
    let x = sample("paper-resolution-x.mcap");
    let fifo = d.path().join("in.fifo");
    // The writer is on the FIFO before the reader starts (a FIFO nobody writes yet
    // reads as empty: the inputs policy never waits on one). Opened read-write, which
    // never blocks on Linux, so the open needs no reader; the bytes wait in the pipe.
    let feed = |fifo: &Path| {
        let (fifo, x) = (fifo.to_path_buf(), x.clone());
        let (ready, opened) = std::sync::mpsc::sync_channel(1);
        let t = std::thread::spawn(move || {
            let bytes = std::fs::read(&x).unwrap();
            let mut f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .open(&fifo)
                .unwrap();
            ready.send(()).unwrap();
            std::io::Write::write_all(&mut f, &bytes).unwrap();
        });
        opened.recv().unwrap();
        t
    };
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let t = feed(&fifo);
    let v = info_json(&fifo);
    t.join().unwrap();
    assert_eq!(v[0]["complete"], true, "{v}");
    assert_eq!(v[0]["bytes"], std::fs::metadata(&x).unwrap().len(), "{v}");

    let t = feed(&fifo);
    let out = d.path().join("copy.mcap");
    let o = run(
        d.path(),
        &["recover", fifo.to_str().unwrap(), out.to_str().unwrap()],
    );
    t.join().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(info_json(&out)[0]["complete"], true);
}

/// The MCAP magic and then a gigabyte of zeros (sparse): refused at the first zero
/// record, which no MCAP record has, by every reader.
#[test]
fn zeroed_bytes_are_refused_at_the_first_zero_record() {
    let d = tempfile::tempdir().unwrap();
    let z = d.path().join("zeros.mcap");
    let f = std::fs::File::create(&z).unwrap();
    use std::io::Write;
    (&f).write_all(b"\x89MCAP0\r\n").unwrap();
    f.set_len(1 << 30).unwrap();
    for args in [
        vec!["info", "zeros.mcap"],
        vec!["replay", "zeros.mcap"],
        vec!["recover", "zeros.mcap", "out.mcap"],
    ] {
        let o = run(d.path(), &args);
        let all = text(&o.stdout) + &text(&o.stderr);
        assert!(
            matches!(o.status.code(), Some(2) | Some(3)),
            "{args:?}: {}: {all}",
            o.status
        );
        assert!(all.contains("opcode 0x00"), "{args:?}: {all}");
    }
    assert!(!d.path().join("out.mcap").exists());
}

/// `--help` and `--version` through a stdout that fails: exit 1 and the sentence.
#[test]
fn help_through_a_failing_stdout_is_exit_1() {
    if !is_root() {
        eprintln!("skipped: needs root to make a full device of its own (mknod c 1 7)");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let full = d.path().join("full");
    assert!(Command::new("mknod")
        .arg(&full)
        .args(["c", "1", "7"])
        .status()
        .unwrap()
        .success());
    for args in [vec!["--help"], vec!["replay", "--help"], vec!["--version"]] {
        let o = bin()
            .args(&args)
            .stdout(std::fs::OpenOptions::new().write(true).open(&full).unwrap())
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(
            text(&o.stderr).contains("No space left on device"),
            "{args:?}: {}",
            text(&o.stderr)
        );
    }
}

/// `replay`'s warnings (a cut recording) are on stderr, whatever the format, when its
/// report is not shown on a terminal.
#[test]
fn replay_warnings_are_on_stderr_in_every_format() {
    let d = tempfile::tempdir().unwrap();
    let cut = cut(d.path());
    for format in ["text", "json", "markdown", "csv"] {
        let o = run(
            d.path(),
            &["replay", "--format", format, cut.to_str().unwrap()],
        );
        assert_eq!(o.status.code(), Some(3), "{format}");
        let err = text(&o.stderr);
        assert!(
            err.contains("warning: ") && err.contains("cut.mcap"),
            "{format}: {err}"
        );
    }
}

/// A daemon stopped under `acquire --to`: what it received is recorded, a partial run
/// (exit 3 and the daemon's words), not an internal error.
#[test]
fn a_daemon_stopped_under_acquire_to_is_a_partial_run() {
    let d = tempfile::tempdir().unwrap();
    let daemon_dir = d.path().join("daemon");
    std::fs::create_dir_all(&daemon_dir).unwrap();
    let (mut daemon, addr) = serve(&daemon_dir);
    let mut acq = bin()
        .args([
            "acquire",
            "--preset",
            "paper-x",
            "--sample-rate",
            "5120",
            "--speed",
            "1",
        ])
        .args(["--to", &format!("http://{addr}")])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(d.path().join("acq.txt")).unwrap())
        .spawn()
        .unwrap();
    wait_for("a recording", Duration::from_secs(60), || {
        if let Some(st) = acq.try_wait().unwrap() {
            panic!(
                "acquire ended before the daemon was stopped ({st}): {}",
                std::fs::read_to_string(d.path().join("acq.txt")).unwrap_or_default()
            );
        }
        std::fs::read_dir(daemon_dir.join("recordings"))
            .ok()?
            .flatten()
            .any(|e| e.path().extension().is_some_and(|x| x == "mcap"))
            .then_some(())
    });
    std::thread::sleep(Duration::from_secs(2));
    signal(daemon.id(), "TERM");
    let st = wait_exit(&mut daemon, Duration::from_secs(60), "the daemon");
    assert_eq!(st.code(), Some(0));
    let st = wait_exit(&mut acq, Duration::from_secs(60), "acquire");
    let err = std::fs::read_to_string(d.path().join("acq.txt")).unwrap();
    assert_eq!(st.code(), Some(3), "{err}");
    assert!(err.contains("the run is partial"), "{err}");
}

/// An empty but whole recording (a session that ended before any data) is not
/// "complete" in the list, as `info` says; an out-of-range report date is named so.
#[test]
fn the_daemon_agrees_with_info_and_names_a_date_out_of_range() {
    let d = tempfile::tempdir().unwrap();
    let (mut daemon, addr) = serve(d.path());
    let w = stagecal::format::RecordingWriter::new(
        "empty",
        std::io::BufWriter::new(
            std::fs::File::create(d.path().join("recordings/empty.mcap")).unwrap(),
        ),
    )
    .unwrap();
    w.finish().unwrap();
    assert_eq!(
        info_json(&d.path().join("recordings/empty.mcap"))[0]["complete"],
        false
    );
    let (status, body) = http(addr, "GET", "/api/v1/recordings", "");
    assert_eq!(status, 200, "{body}");
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    let empty = v["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == "empty.mcap")
        .unwrap_or_else(|| panic!("{v}"));
    assert_eq!(empty["complete"], false, "{v}");
    let (status, body) = http(addr, "GET", "/api/v1/reports/1970-01-01", "");
    assert_eq!(status, 404, "{body}");
    assert!(body.contains("out of range"), "{body}");
    signal(daemon.id(), "TERM");
    wait_exit(&mut daemon, Duration::from_secs(60), "the daemon");
}

/// With `--log-format json` stderr holds JSON lines only, also when the command's own
/// line moved there because stdout is an output's.
#[test]
fn a_taken_stdout_keeps_stderr_json_with_json_logs() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("sim.mcap");
    let o = bin()
        .args([
            "simulate",
            "--preset",
            "paper-resolution-x",
            "--sample-rate",
            "2048",
        ])
        .args(["--out", "/dev/stdout", "--log-format", "json"])
        .env("STAGECAL_LOG", "info")
        .stdout(std::fs::File::create(&f).unwrap())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let err = text(&o.stderr);
    assert!(
        err.contains("/dev/stdout"),
        "the line is there, as an event: {err}"
    );
    for line in err.lines() {
        assert!(
            serde_json::from_str::<serde_json::Value>(line).is_ok(),
            "not JSON: {line}"
        );
    }
    assert_eq!(info_json(&f)[0]["complete"], true);
}
