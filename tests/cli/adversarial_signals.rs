//! Every long-running command × {SIGHUP, SIGINT, SIGTERM}, sent mid-run to the real
//! binary: the documented exit status (README: exit status), every recording it left
//! complete (footer and summary: `info --format json` says `complete`), no temporary
//! file left behind, and every output either absent or whole.
//!
//! - `serve` stops gracefully (exit 0), finalizing the recording of its running session;
//! - `acquire --out` and `acquire --to` finalize the run as a partial one (exit 3);
//! - `simulate`, `replay`, `report` and `bench` abandon the work, writing nothing, say
//!   so in one line on stderr and end as killed by that signal (128 + its number in a
//!   shell).
//!
//! The table is generated from one list, [`cases!`]: a long-running command is covered
//! by adding a line there.

use crate::adversarial;

use adversarial::*;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::Duration;

/// How a case ends after the signal.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Ends {
    /// `exit(code)`.
    Code(i32),
    /// As killed by the signal sent, having said what it left on stderr.
    BySignal,
}

/// A check that an output present is whole.
type Whole = fn(&Path) -> bool;

/// A running case: the child to signal, and anything to tear down after it ended.
struct Running {
    child: Child,
    /// A daemon the case talks to (stopped with SIGTERM after the case).
    daemon: Option<Child>,
    /// Outputs that must be absent or whole: (path, check of a whole one).
    outputs: Vec<(PathBuf, Whole)>,
}

fn spawn(dir: &Path, args: &[String]) -> Child {
    bin()
        .args(args)
        .stdout(std::fs::File::create(dir.join("stdout.txt")).unwrap())
        .stderr(std::fs::File::create(dir.join("stderr.txt")).unwrap())
        .spawn()
        .expect("the binary starts")
}

fn s(parts: &[&str]) -> Vec<String> {
    parts.iter().map(|p| p.to_string()).collect()
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// Waits until some file under `dir` holds more than `bytes` bytes (the run has
/// begun writing).
fn writing(dir: &Path, bytes: u64) {
    wait_for("the run to write", Duration::from_secs(60), || {
        files(dir)
            .iter()
            .any(|f| std::fs::metadata(f).is_ok_and(|m| m.len() > bytes))
            .then_some(())
    });
}

/// `n` copies of a sample recording in `dir` (`n` recordings to replay), modified now.
/// Copies, not hard links: a replay uses one file once whatever its names.
fn copies(dir: &Path, n: usize) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).unwrap();
    (0..n)
        .map(|i| {
            let c = dir.join(format!("run-{i:02}.mcap"));
            std::fs::copy(sample("paper-x.mcap"), &c).unwrap();
            c
        })
        .collect()
}

fn json_whole(path: &Path) -> bool {
    std::fs::read(path)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .is_some()
}

/// The reports directory is whole when each day's directory in it holds every file of
/// the formats asked for (all of them by default).
fn reports_whole(reports: &Path) -> bool {
    std::fs::read_dir(reports).unwrap().flatten().all(|day| {
        let d = day.path();
        [
            "index.html",
            "report.md",
            "report.json",
            "points.csv",
            "compensation.csv",
        ]
        .iter()
        .all(|f| d.join(f).is_file())
            && json_whole(&d.join("report.json"))
    })
}

fn start_session(addr: std::net::SocketAddr) {
    let (status, body) = http(
        addr,
        "POST",
        "/api/v1/sessions",
        r#"{"source":{"kind":"sim","preset":"paper-x","speed":1.0,"sample_rate_hz":5120},"record":true}"#,
    );
    assert_eq!(status, 201, "{body}");
}

fn serve_case(dir: &Path, _scale: usize) -> Running {
    let (child, addr) = serve(dir);
    start_session(addr);
    writing(&dir.join("recordings"), 0);
    std::thread::sleep(Duration::from_millis(700));
    Running {
        child,
        daemon: None,
        outputs: vec![],
    }
}

fn acquire_out(dir: &Path, _scale: usize) -> Running {
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let child = spawn(
        dir,
        &s(&[
            "acquire",
            "--preset",
            "paper-x",
            "--sample-rate",
            "5120",
            "--speed",
            "1",
            "--out",
            &p(&out.join("a.mcap")),
        ]),
    );
    writing(&out, 0);
    std::thread::sleep(Duration::from_millis(700));
    Running {
        child,
        daemon: None,
        outputs: vec![],
    }
}

fn acquire_to(dir: &Path, _scale: usize) -> Running {
    let daemon_dir = dir.join("daemon");
    std::fs::create_dir_all(&daemon_dir).unwrap();
    let (daemon, addr) = serve(&daemon_dir);
    let child = spawn(
        dir,
        &s(&[
            "acquire",
            "--preset",
            "paper-x",
            "--sample-rate",
            "5120",
            "--speed",
            "1",
            "--to",
            &format!("http://{addr}"),
        ]),
    );
    writing(&daemon_dir.join("recordings"), 0);
    std::thread::sleep(Duration::from_millis(700));
    Running {
        child,
        daemon: Some(daemon),
        outputs: vec![],
    }
}

fn simulate(dir: &Path, _scale: usize) -> Running {
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // About two minutes of data at the full rate: far longer than the test waits.
    let config = dir.join("long.toml");
    std::fs::write(&config, "[operator]\nhold_s = 4.0\n").unwrap();
    let child = spawn(
        dir,
        &s(&[
            "simulate",
            "--preset",
            "throughput",
            "--config",
            &p(&config),
            "--out",
            &p(&out.join("s.mcap")),
            "--truth",
            &p(&out.join("truth.json")),
        ]),
    );
    writing(&out, 256 << 10);
    Running {
        child,
        daemon: None,
        outputs: vec![
            (out.join("s.mcap"), complete),
            (out.join("truth.json"), json_whole),
        ],
    }
}

fn replay(dir: &Path, scale: usize) -> Running {
    let inputs = copies(&dir.join("in"), 24 * scale);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let mut a = s(&["replay", "--threads", "1", "--format", "json", "--out"]);
    a.push(p(&out.join("report.json")));
    a.extend(inputs.iter().map(|i| p(i)));
    let child = spawn(dir, &a);
    std::thread::sleep(Duration::from_millis(800));
    Running {
        child,
        daemon: None,
        outputs: vec![(out.join("report.json"), json_whole)],
    }
}

fn report(dir: &Path, scale: usize) -> Running {
    copies(&dir.join("recs"), 24 * scale);
    let reports = dir.join("reports");
    let child = spawn(
        dir,
        &s(&[
            "report",
            "--recordings",
            &p(&dir.join("recs")),
            "--data",
            &p(&dir.join("var")),
            "--out",
            &p(&reports),
        ]),
    );
    wait_for(
        "the report to take its data directory",
        Duration::from_secs(30),
        || dir.join("var").exists().then_some(()),
    );
    std::thread::sleep(Duration::from_millis(800));
    Running {
        child,
        daemon: None,
        outputs: vec![(reports, reports_whole)],
    }
}

fn bench(dir: &Path, _scale: usize) -> Running {
    let out = dir.join("out");
    let child = spawn(
        dir,
        &s(&["bench", "simulate", "--seconds", "600", "--dir", &p(&out)]),
    );
    writing(&out, 256 << 10);
    Running {
        child,
        daemon: None,
        outputs: vec![],
    }
}

fn check(name: &str, make: fn(&Path, usize) -> Running, ends: Ends, sig: &str, signo: i32) {
    // A run that ended before its signal, or that had done all its work when the signal
    // came (exit 0, every output whole: right, but not what is tested), is made again
    // with `scale` times its work (more recordings) until the signal finds it at work:
    // how long a given amount takes depends on the machine and on what else it runs.
    let mut attempt = 0;
    let (tmp, mut run, status) = loop {
        let tmp = tempfile::tempdir().unwrap();
        let mut run = make(tmp.path(), 1 << attempt);
        let stderr = || std::fs::read_to_string(tmp.path().join("stderr.txt")).unwrap_or_default();
        if let Some(st) = run.child.try_wait().unwrap() {
            assert!(
                attempt < 3,
                "{name}: ended before the signal ({st}) at 8 times its work: {}",
                stderr()
            );
            attempt += 1;
            continue;
        }
        signal(run.child.id(), sig);
        let status = wait_exit(&mut run.child, Duration::from_secs(60), name);
        let done = ends == Ends::BySignal
            && status.success()
            && run.outputs.iter().all(|(out, whole)| whole(out));
        if done && attempt < 3 {
            if let Some(mut d) = run.daemon.take() {
                signal(d.id(), "TERM");
                wait_exit(&mut d, Duration::from_secs(60), "the daemon");
            }
            attempt += 1;
            continue;
        }
        break (tmp, run, status);
    };
    let dir = tmp.path();
    if let Some(mut d) = run.daemon.take() {
        signal(d.id(), "TERM");
        let st = wait_exit(&mut d, Duration::from_secs(60), "the daemon");
        assert_eq!(st.code(), Some(0), "the daemon: {st}");
    }
    let err = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
    assert!(!err.contains("panicked"), "{name}: {err}");
    match ends {
        Ends::Code(c) => assert_eq!(
            status.code(),
            Some(c),
            "{name} on SIG{sig}: {status}; {err}"
        ),
        Ends::BySignal => {
            assert_eq!(
                status.signal(),
                Some(signo),
                "{name} on SIG{sig}: ends as killed by it ({status}); {err}"
            );
        }
    }
    // Every recording it left has its footer; no temporary file is left.
    assert_recordings_complete(dir);
    for (out, whole) in &run.outputs {
        if out.exists() {
            assert!(whole(out), "{name}: {} is half written", out.display());
        }
    }
    if ends == Ends::BySignal {
        assert!(
            err.contains(&format!("interrupted by SIG{sig}")),
            "{name} on SIG{sig}: says so on stderr: {err:?}"
        );
    }
}

/// The table: every long-running command × {HUP, INT, TERM}.
macro_rules! cases {
    ($($name:ident => ($make:expr, $ends:expr),)*) => {$(
        mod $name {
            use super::*;
            #[test]
            fn hup() {
                check(stringify!($name), $make, $ends, "HUP", libc::SIGHUP)
            }
            #[test]
            fn int() {
                check(stringify!($name), $make, $ends, "INT", libc::SIGINT)
            }
            #[test]
            fn term() {
                check(stringify!($name), $make, $ends, "TERM", libc::SIGTERM)
            }
        }
    )*};
}

cases! {
    serve => (serve_case, Ends::Code(0)),
    acquire_out => (acquire_out, Ends::Code(3)),
    acquire_to => (acquire_to, Ends::Code(3)),
    simulate => (simulate, Ends::BySignal),
    replay => (replay, Ends::BySignal),
    report => (report, Ends::BySignal),
    bench => (bench, Ends::BySignal),
}
