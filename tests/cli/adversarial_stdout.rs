//! Every command that prints, with its stdout a closed pipe (`| head -c1` once head has
//! gone) and `/dev/full`: never a panic (status 101, "panicked" on stderr); a closed
//! pipe ends quietly, as killed by SIGPIPE (nothing on stderr, status 141 in a shell);
//! any other write error is exit 1 with one sentence on stderr naming stdout and the
//! cause (README: exit status).
//!
//! The table is generated from one list, [`cases!`]: a command that prints is covered
//! by adding a line there.

use crate::adversarial;

use adversarial::*;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

/// Where the child's stdout goes.
#[derive(Clone, Copy, Debug)]
enum Sink {
    /// A pipe whose reading end is closed: every write fails with EPIPE.
    ClosedPipe,
    /// `/dev/full`: every write fails with ENOSPC.
    DevFull,
}

impl Sink {
    fn stdio(self) -> Stdio {
        match self {
            Sink::ClosedPipe => {
                let (reader, writer) = std::io::pipe().expect("a pipe");
                drop(reader);
                writer.into()
            }
            Sink::DevFull => std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .expect("/dev/full")
                .into(),
        }
    }
}

/// How a case runs.
enum Run {
    /// The command line, run to its end.
    Once(Vec<String>),
    /// `stagecal serve`: started, then stopped with SIGTERM once it listens.
    Serve,
    /// `acquire --to` a daemon started for it (its URL appended to the arguments).
    ToDaemon(Vec<String>),
    /// A command of a central store started for it, its schema made (`--store URL`
    /// appended; skipped, saying so, without PostgreSQL: `common::postgres`).
    Central(Vec<String>),
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// A truncated copy of a sample recording (for `recover`).
fn truncated(dir: &Path) -> String {
    let bytes = std::fs::read(sample("paper-x.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    p(&cut)
}

/// A recordings directory with one sample recording, modified now (for `report`).
fn recordings(dir: &Path) -> String {
    let rec = dir.join("recs");
    std::fs::create_dir_all(&rec).unwrap();
    std::fs::copy(sample("paper-x.mcap"), rec.join("paper-x.mcap")).unwrap();
    p(&rec)
}

/// An archive of one station with one sample recording (for `reanalyze`).
fn archive(dir: &Path) -> String {
    let at = dir.join("archive");
    std::fs::create_dir_all(at.join("bench-1")).unwrap();
    std::fs::copy(sample("paper-x.mcap"), at.join("bench-1/paper-x.mcap")).unwrap();
    p(&at)
}

/// A daemon configuration whose store (in `dir`) has the users `names`, added by
/// `stagecal users add` (for `users`).
fn users_config(dir: &Path, names: &[&str]) -> String {
    let config = dir.join("daemon.toml");
    std::fs::write(
        &config,
        format!("[daemon]\ndata_dir = {:?}\n", p(&dir.join("var"))),
    )
    .unwrap();
    for n in names {
        let o = bin()
            .args([
                "users",
                "add",
                n,
                "--role",
                "viewer",
                "--config",
                &p(&config),
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "users add {n}: {o:?}");
    }
    p(&config)
}

/// A twin recording that names its sensors by the shipped register's serials (for
/// `certificate`).
fn named(dir: &Path) -> String {
    let config = dir.join("twin.toml");
    std::fs::write(
        &config,
        "[session.sensor_serials]\ninput = \"ECL202-EX-0001\"\nx = \"ECL202-EX-0002\"\ny = \"ECL202-EX-0003\"\nz = \"ECL202-EX-0004\"\n",
    )
    .unwrap();
    let out = dir.join("named.mcap");
    let o = bin()
        .args([
            "simulate",
            "--preset",
            "paper-resolution-x",
            "--sample-rate",
            "2048",
        ])
        .args([
            "--start",
            "2026-12-13T01:00:00Z",
            "--config",
            &p(&config),
            "--out",
            &p(&out),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    p(&out)
}

/// The JSON report of a sample recording (for `verify`).
fn report_json(dir: &Path) -> String {
    let out = dir.join("report.json");
    let o = bin()
        .args(["replay", "--format", "json", "--out", &p(&out)])
        .arg(sample("paper-resolution-x.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    p(&out)
}

fn check(name: &str, make: fn(&Path) -> Run, sink: Sink) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let stderr_path = dir.join("stderr.txt");
    let stderr = || std::fs::File::create(&stderr_path).unwrap();
    let mut helper = None;
    let mut _central = None;
    let status = match make(dir) {
        Run::Once(a) => {
            let mut child = bin()
                .args(&a)
                .stdout(sink.stdio())
                .stderr(stderr())
                .spawn()
                .expect("starts");
            wait_exit(&mut child, Duration::from_secs(120), name)
        }
        Run::ToDaemon(mut a) => {
            let daemon_dir = dir.join("daemon");
            std::fs::create_dir_all(&daemon_dir).unwrap();
            let (d, addr) = serve(&daemon_dir);
            helper = Some(d);
            a.push(format!("http://{addr}"));
            let mut child = bin()
                .args(&a)
                .stdout(sink.stdio())
                .stderr(stderr())
                .spawn()
                .expect("starts");
            wait_exit(&mut child, Duration::from_secs(120), name)
        }
        Run::Central(mut a) => {
            let Some(pg) = crate::common::postgres::Postgres::start(&format!(
                "cli::adversarial_stdout::{name}"
            )) else {
                return;
            };
            // A central store as a station's daemon leaves it (the fleet view only
            // reads one).
            stagecal::store::central::Central::connect(&pg.url()).expect("the central schema");
            a.extend(["--store".to_string(), pg.url()]);
            _central = Some(pg);
            let mut child = bin()
                .args(&a)
                .stdout(sink.stdio())
                .stderr(stderr())
                .spawn()
                .expect("starts");
            wait_exit(&mut child, Duration::from_secs(120), name)
        }
        Run::Serve => {
            let (config, _) = daemon_config(dir);
            let addr = format!("127.0.0.1:{}", free_port());
            let mut child = bin()
                .args(["serve", "--config", &p(&config), "--bind", &addr])
                .stdout(sink.stdio())
                .stderr(stderr())
                .spawn()
                .expect("starts");
            wait_for(
                "the daemon to listen (or exit)",
                Duration::from_secs(30),
                || {
                    (std::net::TcpStream::connect(&addr).is_ok()
                        || child.try_wait().unwrap().is_some())
                    .then_some(())
                },
            );
            if child.try_wait().unwrap().is_none() {
                signal(child.id(), "TERM");
            }
            wait_exit(&mut child, Duration::from_secs(60), name)
        }
    };
    if let Some(mut d) = helper {
        signal(d.id(), "TERM");
        wait_exit(&mut d, Duration::from_secs(60), "the helper daemon");
    }
    let err = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    assert_ne!(
        status.code(),
        Some(101),
        "{name} with {sink:?}: a panic: {err}"
    );
    assert!(!err.contains("panicked"), "{name} with {sink:?}: {err}");
    // What the command said besides: a twin that could not keep its pace on a busy
    // machine says so, which is true and beside the point here.
    let said: Vec<&str> = err
        .lines()
        .filter(|l| !l.contains("the machine could not keep up"))
        .collect();
    match sink {
        Sink::ClosedPipe => {
            assert_eq!(
                status.signal(),
                Some(libc::SIGPIPE),
                "{name} with a closed pipe: ends as killed by SIGPIPE ({status}); stderr: {err}"
            );
            assert!(said.is_empty(), "{name} with a closed pipe: quiet: {err}");
        }
        Sink::DevFull => {
            assert_eq!(
                status.code(),
                Some(1),
                "{name} > /dev/full: {status}; {err}"
            );
            assert_eq!(
                said.join("\n"),
                "stagecal: error: writing to stdout: No space left on device (os error 28)",
                "{name} > /dev/full: one sentence: {err}"
            );
        }
    }
}

/// The table: every command that prints, each × {closed pipe, /dev/full}.
macro_rules! cases {
    ($($name:ident => $make:expr,)*) => {$(
        mod $name {
            use super::*;
            #[test]
            fn closed_pipe() {
                check(stringify!($name), $make, Sink::ClosedPipe)
            }
            #[test]
            fn dev_full() {
                check(stringify!($name), $make, Sink::DevFull)
            }
        }
    )*};
}

cases! {
    info_text => |_| Run::Once(args(&["info", &p(&sample("paper-x.mcap")), &p(&sample("paper-y.mcap"))])),
    info_json => |_| Run::Once(args(&["info", "--format", "json", &p(&sample("paper-x.mcap"))])),
    model => |_| Run::Once(args(&["model"])),
    model_json => |_| Run::Once(args(&["model", "--format", "json"])),
    model_hinge => |_| Run::Once(args(&["model", "hinge", "--r-mm", "1", "--t-mm", "0.5", "--w-mm", "10", "--e-gpa", "70"])),
    recover => |d| Run::Once(args(&["recover", &truncated(d), &p(&d.join("fixed.mcap"))])),
    replay_text => |_| Run::Once(args(&["replay", &p(&sample("paper-resolution-x.mcap"))])),
    replay_csv => |_| Run::Once(args(&["replay", "--format", "csv", &p(&sample("paper-resolution-x.mcap"))])),
    certificate => |d| Run::Once(args(&["certificate", &named(d), "--assets", concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/assets.toml"), "--out", &p(&d.join("c.pdf")), "--number", "T-1"])),
    verify => |d| Run::Once(args(&["verify", &report_json(d), &p(&sample("paper-resolution-x.mcap"))])),
    simulate => |d| Run::Once(args(&["simulate", "--preset", "paper-resolution-x", "--sample-rate", "2048", "--out", &p(&d.join("s.mcap"))])),
    acquire_out => |d| Run::Once(args(&["acquire", "--preset", "paper-resolution-x", "--sample-rate", "2048", "--speed", "200", "--out", &p(&d.join("a.mcap"))])),
    acquire_to => |_| Run::ToDaemon(args(&["acquire", "--preset", "paper-resolution-x", "--sample-rate", "2048", "--speed", "200", "--to"])),
    report => |d| Run::Once(args(&["report", "--recordings", &recordings(d), "--data", &p(&d.join("var")), "--out", &p(&d.join("reports"))])),
    serve => |_| Run::Serve,
    fleet => |d| Run::Central(args(&["fleet", "--out", &p(&d.join("fleet"))])),
    reanalyze => |d| Run::Central(args(&["reanalyze", "--archive", &archive(d)])),
    users_add => |d| Run::Once(args(&["users", "add", "ada", "--role", "approver", "--config", &users_config(d, &[])])),
    users_list => |d| Run::Once(args(&["users", "list", "--config", &users_config(d, &["ada", "bo"])])),
    users_remove => |d| Run::Once(args(&["users", "remove", "ada", "--config", &users_config(d, &["ada", "bo"])])),
    bench_coverage => |_| Run::Once(args(&["bench", "coverage", "--runs", "1", "--preset", "paper-x", "--sample-rate", "2048"])),
    bench_fleet => |_| Run::Central(args(&["bench", "fleet", "--stations", "1", "--seconds", "0.2", "--outage-minutes", "1"])),
}

#[test]
fn the_table_holds_every_command_that_prints() {
    // A new subcommand must be given a row above: the `--help` list against the rows.
    let out = bin().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    let this = include_str!("adversarial_stdout.rs");
    let commands: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 9, "{help}");
    for c in commands {
        assert!(
            this.contains(&format!("    {c} =>")) || this.contains(&format!("    {c}_")),
            "the command {c} has no row in the stdout table"
        );
    }
}
