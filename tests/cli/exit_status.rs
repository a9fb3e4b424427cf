//! Issue 28, items 14 to 21 on the command line: the exit status of every user's
//! input that cannot be used is 2, whatever the command (a URL, a refused connection, a
//! token, a flag value, a listen address, a directory, a date), with a message naming
//! the input; the capture flags are refused with `acquire --to`; the twin's sample rate
//! has one documented range; the twin's clock starts now unless `--start` fixes it;
//! `recover` keeps its input's modification time; `bench`'s run lasts what it is asked.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_stagecal");

fn run_in(dir: &Path, args: &[String]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .env_remove("STAGECAL_TOKEN")
        .env_remove("STAGECAL_LOG")
        .stdin(Stdio::null())
        .output()
        .expect("stagecal runs")
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A daemon child process, killed when dropped.
struct Daemon {
    child: Child,
    url: String,
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let until = Instant::now() + Duration::from_secs(10);
        while self.child.try_wait().ok().flatten().is_none() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `stagecal serve` in `dir` with `extra` in its `[daemon]` section, once it listens.
fn daemon(dir: &Path, extra: &str) -> Daemon {
    let config = dir.join("stagecal.toml");
    std::fs::write(
        &config,
        format!(
            "[daemon]\nrecordings_dir = '{}'\ndata_dir = '{}'\n{extra}\n[foxglove]\nenabled = false\n",
            dir.join("recordings").display(),
            dir.join("var").display()
        ),
    )
    .unwrap();
    let stdout = dir.join("daemon.stdout");
    let mut child = Command::new(BIN)
        .arg("serve")
        .arg("--config")
        .arg(&config)
        .args(["--bind", "127.0.0.1:0"])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout).unwrap())
        .stderr(std::fs::File::create(dir.join("daemon.stderr")).unwrap())
        .spawn()
        .unwrap();
    let addr = crate::common::process::listening_addr(&mut child, &stdout)
        .expect("the daemon exited before listening");
    Daemon {
        child,
        url: format!("http://{addr}"),
    }
}

/// The `[capture]` keys as `acquire`'s flags (`band_um` is `--band-um`), from the
/// configuration's own type: a new key is in the table by itself.
fn capture_flags() -> Vec<String> {
    let t = toml::Table::try_from(stagecal::align::CaptureConfig::default()).unwrap();
    t.keys()
        .map(|k| format!("--{}", k.replace('_', "-")))
        .collect()
}

/// Every user's input that cannot be used, by command: exit 2 (never 1, the internal
/// error's), nothing on stdout, and stderr naming the input.
#[test]
fn every_unusable_input_exits_2_naming_it() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let token_dir = tempfile::tempdir().unwrap();
    let with_token = daemon(token_dir.path(), "auth_token = 'sesame'");
    // A port nothing listens on (bound, then let go).
    let refused = format!("http://127.0.0.1:{}", free_port());
    let held = tempfile::tempdir().unwrap();
    let first = daemon(held.path(), "");
    let second_config = held.path().join("second.toml");
    std::fs::write(
        &second_config,
        format!(
            "[daemon]\nrecordings_dir = '{}'\ndata_dir = '{}'\n[foxglove]\nenabled = false\n",
            held.path().join("recordings").display(),
            held.path().join("var").display()
        ),
    )
    .unwrap();
    let future = (chrono::Local::now().date_naive() + chrono::Days::new(2)).to_string();
    std::fs::write(dir.join("plain-file"), "not a directory").unwrap();
    let acquire = |extra: &[&str]| {
        let mut a = s(&[
            "acquire",
            "--preset",
            "paper-resolution-x",
            "--speed",
            "1000",
        ]);
        a.extend(s(extra));
        a
    };
    let mut cases: Vec<(String, Vec<String>, Vec<String>)> = vec![
        (
            "acquire --to a refused connection".into(),
            acquire(&["--to", &refused]),
            s(&["--to", "cannot connect"]),
        ),
        (
            "acquire --to not a URL".into(),
            acquire(&["--to", "localhost:8750"]),
            s(&["--to localhost:8750", "http://HOST:PORT"]),
        ),
        (
            "acquire --to https".into(),
            acquire(&["--to", "https://127.0.0.1:8750"]),
            s(&["--to https://127.0.0.1:8750"]),
        ),
        (
            "acquire --to without the daemon's token".into(),
            acquire(&["--to", &with_token.url]),
            s(&["--to", "401", "--token"]),
        ),
        (
            "acquire --to with a wrong token".into(),
            acquire(&["--to", &with_token.url, "--token", "open"]),
            s(&["--to", "401"]),
        ),
        (
            "acquire --to with a token that is no header value (a line break)".into(),
            acquire(&["--to", &with_token.url, "--token", "sesame\r\nX-A: 1"]),
            s(&["--token", "header value"]),
        ),
        (
            "acquire --to with a token that is no header value (not ASCII)".into(),
            acquire(&["--to", &with_token.url, "--token", "sesamé"]),
            s(&["--token", "header value"]),
        ),
        (
            "a second daemon on the same directories".into(),
            s(&[
                "serve",
                "--config",
                &second_config.display().to_string(),
                "--bind",
                "127.0.0.1:0",
            ]),
            s(&["stagecal.lock", &first.child.id().to_string()]),
        ),
        (
            "report --date in the future".into(),
            s(&[
                "report",
                "--date",
                &future,
                "--recordings",
                ".",
                "--out",
                "r",
            ]),
            s(&["--date", "after today"]),
        ),
        (
            "report --data a regular file".into(),
            s(&[
                "report",
                "--data",
                "plain-file",
                "--recordings",
                ".",
                "--out",
                "r",
            ]),
            s(&["--data plain-file", "not a directory"]),
        ),
        (
            "bench simulate --dir that cannot be made".into(),
            s(&[
                "bench",
                "simulate",
                "--seconds",
                "3",
                "--dir",
                "/proc/none/x",
            ]),
            s(&["--dir /proc/none/x"]),
        ),
        (
            "bench simulate --dir under a parent that does not exist".into(),
            s(&[
                "bench",
                "simulate",
                "--seconds",
                "3",
                "--dir",
                "no-such-parent/x",
            ]),
            s(&["--dir no-such-parent/x"]),
        ),
        (
            "bench simulate --dir a regular file".into(),
            s(&["bench", "simulate", "--seconds", "3", "--dir", "plain-file"]),
            s(&["--dir plain-file", "not a directory"]),
        ),
        (
            "bench simulate --seconds too short for the program".into(),
            s(&["bench", "simulate", "--seconds", "1"]),
            s(&["--seconds = 1", "at least"]),
        ),
        (
            "simulate --out in a directory that does not exist".into(),
            s(&[
                "simulate",
                "--preset",
                "paper-resolution-x",
                "--out",
                "/nonexistent/x.mcap",
            ]),
            s(&["/nonexistent/x.mcap"]),
        ),
        (
            "acquire --out in a directory that does not exist".into(),
            acquire(&["--sample-rate", "2048", "--out", "/nonexistent/x.mcap"]),
            s(&["/nonexistent/x.mcap"]),
        ),
        (
            "simulate --start that is no time".into(),
            s(&["simulate", "--start", "yesterday", "--out", "x.mcap"]),
            s(&["--start", "yesterday"]),
        ),
    ];
    // Every command that needs the results store, on a data directory whose database
    // cannot be one: a directory, a file that is no database, a symbolic link. (`report`
    // is not among them: it reports without its store, exit 3, and says so.)
    for (what, make) in [
        ("a directory", 0),
        ("a file that is no database", 1),
        ("a symbolic link", 2),
    ] {
        let data = dir.join(format!("bad-store-{make}"));
        std::fs::create_dir_all(&data).unwrap();
        let db = data.join("stagecal.sqlite");
        match make {
            0 => std::fs::create_dir_all(&db).unwrap(),
            1 => std::fs::write(&db, vec![b'x'; 4096]).unwrap(),
            _ => std::os::unix::fs::symlink(dir.join("elsewhere.sqlite"), &db).unwrap(),
        }
        let config = data.join("stagecal.toml");
        std::fs::write(
            &config,
            format!(
                "[daemon]\nrecordings_dir = '{}'\ndata_dir = '{}'\n[foxglove]\nenabled = false\n",
                data.join("recordings").display(),
                data.display()
            ),
        )
        .unwrap();
        let config = config.display().to_string();
        let data = data.display().to_string();
        for args in [
            s(&["serve", "--config", &config, "--bind", "127.0.0.1:0"]),
            s(&[
                "users", "add", "ada", "--role", "admin", "--config", &config,
            ]),
            s(&["users", "list", "--config", &config]),
            s(&["verify", "--store", &data]),
        ] {
            cases.push((
                format!("{} with its database {what}", args[..2].join(" ")),
                args,
                s(&["stagecal.sqlite"]),
            ));
        }
    }
    // Item 17: each capture flag, and --config, with --to: refused, naming the flag and
    // why (the daemon's capture parameters apply), before any connection.
    for flag in capture_flags() {
        cases.push((
            format!("acquire --to {flag}"),
            acquire(&["--to", &with_token.url, &flag, "0.2"]),
            s(&[&flag, "not used with --to", "[capture]"]),
        ));
    }
    let cfg = dir.join("capture.toml");
    std::fs::write(&cfg, "[capture]\nband_um = 0.2\n").unwrap();
    cases.push((
        "acquire --to --config".into(),
        acquire(&[
            "--to",
            &with_token.url,
            "--config",
            &cfg.display().to_string(),
        ]),
        s(&["--config", "not used with --to"]),
    ));
    // Item 18: the one range of the twin's rate, named as the flag or key it came from.
    for rate in ["1000", "2000", "2047.9", "102401"] {
        for cmd in ["simulate", "acquire"] {
            let mut a = s(&[cmd, "--preset", "paper-resolution-x", "--sample-rate", rate]);
            a.extend(s(&["--out", "r.mcap"]));
            cases.push((
                format!("{cmd} --sample-rate {rate}"),
                a,
                s(&["--sample-rate", "2048", "102400"]),
            ));
        }
    }
    let daq = dir.join("daq.toml");
    std::fs::write(&daq, "[daq]\nsample_rate_hz = 1000.0\n").unwrap();
    cases.push((
        "simulate --config with [daq] sample_rate_hz = 1000".into(),
        s(&[
            "simulate",
            "--config",
            &daq.display().to_string(),
            "--out",
            "r.mcap",
        ]),
        s(&["daq.sample_rate_hz", "2048"]),
    ));

    // The fleet view's store: not a central one, not a URL, nothing listening, and the
    // password of a URL never shown. The output directory is not made for a refused
    // store (`r`, checked below).
    let closed = format!("postgres://lab:s3cret@127.0.0.1:{}/x", free_port());
    for (what, store, want) in [
        ("sqlite:", "sqlite:", "central store"),
        ("a mysql URL", "mysql://db/x", "store.url"),
        (
            "nothing listening",
            closed.as_str(),
            "cannot connect to the central store",
        ),
    ] {
        cases.push((
            format!("fleet --store {what}"),
            s(&["fleet", "--store", store, "--out", "r"]),
            s(&["--store", want]),
        ));
    }
    // An --out that is not a directory, or holds a fleet file that is not a regular
    // file: refused before the store is asked, nothing written.
    std::fs::write(dir.join("plainfile"), b"x").unwrap();
    std::fs::create_dir_all(dir.join("o13/index.html")).unwrap();
    for (out, want) in [
        ("plainfile", "not a directory"),
        ("o13", "index.html there is not a regular file"),
    ] {
        cases.push((
            format!("fleet --out {out}"),
            s(&["fleet", "--store", "postgres://db/x", "--out", out]),
            s(&["--out", want]),
        ));
    }
    for bad in ["0", "-3", "inf", "3w"] {
        cases.push((
            format!("fleet --since {bad}"),
            s(&[
                "fleet",
                "--store",
                "postgres://db/x",
                &format!("--since={bad}"),
                "--out",
                "r",
            ]),
            s(&["--since", bad]),
        ));
    }

    let mut failures = Vec::new();
    for (name, args, want) in &cases {
        let o = run_in(dir, args);
        let (out, err) = (text(&o.stdout), text(&o.stderr));
        if o.status.code() != Some(2) {
            failures.push(format!(
                "{name}: exit {:?}, expected 2\n  stderr: {err}",
                o.status.code()
            ));
        }
        for w in want {
            if !err.contains(w.as_str()) {
                failures.push(format!(
                    "{name}: stderr does not name {w:?}\n  stderr: {err}"
                ));
            }
        }
        if !out.is_empty() {
            failures.push(format!("{name}: wrote on stdout: {out}"));
        }
        if err.contains("panicked") {
            failures.push(format!("{name}: panicked"));
        }
        if err.contains("s3cret") {
            failures.push(format!("{name}: showed a password: {err}"));
        }
    }
    if dir.join("o13/fleet.json").exists() {
        failures.push("fleet wrote fleet.json beside an index.html it could not write".into());
    }
    // Nothing was written by any of them.
    for f in ["r.mcap", "x.mcap", "r", "no-such-parent"] {
        if dir.join(f).exists() {
            failures.push(format!("{f} was written by a refused command"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    drop(first);
    drop(with_token);
}

/// Item 18: the range is the one documented: the help of `simulate` and `acquire`, the
/// daemon's request range and the README say 2048 to 102400, and the lowest is taken.
#[test]
fn the_twins_sample_rate_has_one_documented_range_and_its_ends_are_taken() {
    assert_eq!(
        stagecal::daemon::sessions::SAMPLE_RATE_HZ,
        stagecal::source::sim::bounds::SAMPLE_RATE_HZ
    );
    assert_eq!(
        stagecal::source::sim::bounds::SAMPLE_RATE_HZ,
        (2048.0, 102_400.0)
    );
    let d = tempfile::tempdir().unwrap();
    for cmd in ["simulate", "acquire"] {
        let o = run_in(d.path(), &s(&[cmd, "--help"]));
        let help = text(&o.stdout);
        assert!(help.contains("(2048 to 102400)"), "{cmd} --help:\n{help}");
    }
    let readme = include_str!("../../README.md");
    assert!(
        !readme.contains("1 k to 102.4"),
        "the README still says 1 kS/s"
    );
    assert!(readme.contains("2048 S/s to 102.4 kS/s"));
    for (cmd, extra) in [("simulate", vec![]), ("acquire", vec!["--speed", "1000"])] {
        let out = d.path().join(format!("{cmd}-2048.mcap"));
        let mut a = s(&[
            cmd,
            "--preset",
            "paper-resolution-x",
            "--sample-rate",
            "2048",
        ]);
        a.extend(s(&extra));
        a.extend(s(&["--out", &out.display().to_string()]));
        let o = run_in(d.path(), &a);
        assert!(
            matches!(o.status.code(), Some(0) | Some(3)),
            "{cmd} at 2048 S/s: {}",
            text(&o.stderr)
        );
    }
}

fn header(path: &Path) -> Value {
    let mut r = stagecal::format::FrameReader::open(path).unwrap();
    match r.next().unwrap().unwrap() {
        stagecal::model::Frame::Session { session, .. } => serde_json::to_value(&session).unwrap(),
        f => panic!("the first frame is not the session: {f:?}"),
    }
}

/// Item 19: a recording made without `--start` carries the time it was made (its id
/// is its UTC start, as the README says); with `--start` its id and bytes are the
/// same on every run, and a config's `[session] started_ns` fixes it too.
#[test]
fn the_twins_clock_starts_now_unless_start_fixes_it() {
    let d = tempfile::tempdir().unwrap();
    let sim = |name: &str, extra: &[&str]| -> PathBuf {
        let out = d.path().join(name);
        let mut a = s(&[
            "simulate",
            "--preset",
            "paper-resolution-x",
            "--sample-rate",
            "2048",
            "--seed",
            "5",
        ]);
        a.extend(s(extra));
        a.extend(s(&["--out", &out.display().to_string()]));
        let o = run_in(d.path(), &a);
        assert!(o.status.success(), "{a:?}: {}", text(&o.stderr));
        out
    };
    let before = chrono::Utc::now();
    let now = sim("now.mcap", &[]);
    let after = chrono::Utc::now();
    let h = header(&now);
    let started = h["started_ns"].as_u64().unwrap() as i64;
    let (lo, hi) = (
        before.timestamp_nanos_opt().unwrap() - 1_000_000_000,
        after.timestamp_nanos_opt().unwrap(),
    );
    assert!(
        (lo..=hi).contains(&started),
        "started_ns {started} not within the run {lo}..{hi}"
    );
    let id = h["session_id"].as_str().unwrap();
    let want = before.format("%Y-%m-%dT").to_string();
    assert!(
        id.starts_with(&want) && id.ends_with("Z-paper-resolution-x"),
        "{id}"
    );

    let a = sim("a.mcap", &["--start", "2026-12-13T01:00:00Z"]);
    let b = sim("b.mcap", &["--start", "2026-12-13T02:00:00+01:00"]);
    assert_eq!(
        header(&a)["session_id"],
        "2026-12-13T010000Z-paper-resolution-x"
    );
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "--start is not reproducible"
    );
    let cfg = d.path().join("start.toml");
    std::fs::write(&cfg, "[session]\nstarted_ns = 1797123600000000000\n").unwrap();
    let c = sim("c.mcap", &["--config", &cfg.display().to_string()]);
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&c).unwrap(),
        "[session] started_ns is not kept"
    );
}

/// Item 21: `bench simulate --seconds S` (and the recordings `bench replay` makes)
/// simulates about S seconds, never more: 5 s was 30.2 s. The duration is the twin's
/// own, from the configuration the bench runs.
#[test]
fn the_benchs_throughput_run_lasts_the_seconds_asked() {
    for want in [3.0, 5.0, 15.0, 60.0] {
        let c = stagecal::cli::bench::throughput_config(want, 1).unwrap();
        let sim = stagecal::source::sim::Simulation::new(c.clone()).unwrap();
        let got = sim.total_samples() as f64 / c.daq.sample_rate_hz;
        assert!(
            // One block of samples over is the rounding of the last block.
            got <= want + 0.1 && got >= 0.9 * want,
            "--seconds {want}: {got:.2} s simulated"
        );
    }
    let e = stagecal::cli::bench::throughput_config(1.0, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--seconds = 1") && e.contains("at least"), "{e}");
}

/// Item 14, for `recover IN OUT`: the recovered file keeps the modification time of IN
/// (when its data was written), which the nightly report files a recording by.
#[test]
fn recover_keeps_the_written_time_of_its_input() {
    let d = tempfile::tempdir().unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-resolution-x.mcap");
    let bytes = std::fs::read(shipped).unwrap();
    let cut = d.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let written = std::time::SystemTime::now() - Duration::from_secs(5 * 86_400);
    std::fs::File::options()
        .write(true)
        .open(&cut)
        .unwrap()
        .set_modified(written)
        .unwrap();
    let out = d.path().join("whole.mcap");
    let o = run_in(d.path(), &s(&["recover", "cut.mcap", "whole.mcap"]));
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(
        std::fs::metadata(&out).unwrap().modified().unwrap(),
        written
    );
}

/// Every numeric flag of every `bench` subcommand, read from the command's own
/// definition (a new flag is covered by being there): a value outside every range
/// (0, -1, nan, inf, 1e300) is a bad flag value, exit 2 naming the flag, before
/// anything runs (no panic, no child daemon left behind).
#[test]
fn every_numeric_bench_flag_refuses_values_out_of_range() {
    use clap::CommandFactory;
    let d = tempfile::tempdir().unwrap();
    let cli = stagecal::cli::Cli::command();
    let bench = cli.find_subcommand("bench").expect("bench");
    let mut failures = Vec::new();
    let mut flags = 0;
    for sub in bench.get_subcommands() {
        for arg in sub.get_arguments() {
            let numeric = arg
                .get_default_values()
                .first()
                .and_then(|v| v.to_str())
                .is_some_and(|v| v.parse::<f64>().is_ok());
            let Some(long) = arg.get_long().filter(|_| numeric) else {
                continue;
            };
            flags += 1;
            for bad in ["0", "-1", "nan", "inf", "1e300"] {
                let a = vec![
                    "bench".to_string(),
                    sub.get_name().to_string(),
                    format!("--{long}={bad}"),
                ];
                let o = run_in(d.path(), &a);
                let err = String::from_utf8_lossy(&o.stderr);
                if o.status.code() != Some(2) || !err.contains(&format!("--{long}")) {
                    failures.push(format!("{a:?}: exit {:?}: {err}", o.status.code()));
                }
            }
        }
    }
    assert!(flags >= 12, "only {flags} numeric bench flags found");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Every command that ends with exit 3 (done, with warnings) says each warning on
/// stderr, naming what it concerns, as the README promises: the night's report as
/// well as replay and info (whose files and pages say it their own way besides).
#[test]
fn every_exit_3_says_why_on_stderr() {
    let d = tempfile::tempdir().unwrap();
    let rec = d.path().join("recs");
    std::fs::create_dir(&rec).unwrap();
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/paper-x.mcap"
    ))
    .unwrap();
    let cut = rec.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    // Noon of a past day, so the night's report finds it.
    let noon = chrono::NaiveDate::from_ymd_opt(2026, 1, 15)
        .unwrap()
        .and_hms_opt(12, 0, 0)
        .unwrap()
        .and_local_timezone(chrono::Local)
        .unwrap();
    let t = std::time::UNIX_EPOCH + Duration::from_secs(noon.timestamp() as u64);
    std::fs::File::options()
        .write(true)
        .open(&cut)
        .unwrap()
        .set_modified(t)
        .unwrap();
    let cut_s = cut.display().to_string();
    let rec_s = rec.display().to_string();
    let cases: Vec<(&str, Vec<String>)> = vec![
        ("replay", s(&["replay", &cut_s])),
        ("info", s(&["info", &cut_s])),
        (
            "report",
            s(&[
                "report",
                "--date",
                "2026-01-15",
                "--recordings",
                &rec_s,
                "--data",
                "var",
                "--out",
                "out",
            ]),
        ),
    ];
    let mut failures = Vec::new();
    for (name, args) in cases {
        let o = run_in(d.path(), &args);
        let err = text(&o.stderr);
        if o.status.code() != Some(3) || !err.contains("warning") || !err.contains("cut.mcap") {
            failures.push(format!(
                "{name}: exit {:?}, stderr: {err:?}",
                o.status.code()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
