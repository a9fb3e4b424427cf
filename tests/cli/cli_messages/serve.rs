//! `stagecal serve` as a user meets it: a start that cannot happen names its subject
//! (exit 2), logs in a file carry no colour, JSON logs are JSON only, the daemon's own
//! lines are on stdout, and the shutdown report is the time the user waited.

use super::{expect, stagecal, text, BIN};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `serve`'s default Foxglove live view binds 127.0.0.1:8765, one port for the whole
/// machine: another daemon there (a test running beside this one, another checkout's)
/// would add its warning to the exact stderr these tests compare.
const NO_FOXGLOVE: &str = "[foxglove]\nenabled = false\n";

/// A `serve` that cannot start: the subject named, exit 2.
#[test]
fn serve_names_a_directory_it_cannot_create_and_an_address_in_use() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("s.toml");
    std::fs::write(
        &config,
        format!(
            "[daemon]\nrecordings_dir = \"/proc/nope\"\ndata_dir = \"{}\"\n{NO_FOXGLOVE}",
            dir.path().join("var").display()
        ),
    )
    .unwrap();
    let (_, err) = expect(&["serve", "--config", config.to_str().unwrap()], 2);
    assert_eq!(
        err,
        "stagecal: error: cannot create the directory /proc/nope: No such file or directory (os error 2)\n"
    );

    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let config = write_serve_config(dir.path());
    let (_, err) = expect(
        &[
            "serve",
            "--config",
            config.to_str().unwrap(),
            "--bind",
            &addr,
        ],
        2,
    );
    assert_eq!(
        err,
        format!("stagecal: error: cannot listen on {addr}: Address already in use (os error 98)\n")
    );
}

fn write_serve_config(dir: &Path) -> PathBuf {
    let config = dir.join("serve.toml");
    std::fs::write(
        &config,
        format!(
            "[daemon]\nrecordings_dir = \"{}\"\ndata_dir = \"{}\"\nshutdown_timeout_s = 5\n{NO_FOXGLOVE}",
            dir.join("recordings").display(),
            dir.join("data").display()
        ),
    )
    .unwrap();
    config
}

/// A daemon child with stdout and stderr in files.
struct Served {
    child: std::process::Child,
    addr: String,
    stdout: PathBuf,
    stderr: PathBuf,
}

impl Served {
    fn start(dir: &Path, extra: &[&str], env: &[(&str, &str)]) -> Served {
        let config = write_serve_config(dir);
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let addr = format!("127.0.0.1:{port}");
        let (stdout, stderr) = (dir.join("stdout.txt"), dir.join("stderr.txt"));
        let mut cmd = Command::new(BIN);
        cmd.args(extra)
            .args([
                "serve",
                "--config",
                config.to_str().unwrap(),
                "--bind",
                &addr,
            ])
            .env_remove("NO_COLOR")
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).unwrap())
            .stderr(std::fs::File::create(&stderr).unwrap());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd.spawn().unwrap();
        let s = Served {
            child,
            addr,
            stdout,
            stderr,
        };
        let deadline = Instant::now() + Duration::from_secs(30);
        while !std::fs::read_to_string(&s.stdout)
            .unwrap_or_default()
            .contains("listening on")
        {
            assert!(Instant::now() < deadline, "no listening line: {}", s.err());
            std::thread::sleep(Duration::from_millis(50));
        }
        s
    }

    fn out(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    fn err(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// One HTTP/1.1 request, its whole response.
    fn request(&self, method: &str, path: &str, body: &str) -> String {
        let mut s = std::net::TcpStream::connect(&self.addr).unwrap();
        write!(
            s,
            "{method} {path} HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            self.addr,
            body.len()
        )
        .unwrap();
        let mut r = String::new();
        s.read_to_string(&mut r).unwrap();
        r
    }

    /// SIGTERM, then the wait for the exit: (exit code, seconds from the signal).
    fn terminate(mut self) -> (Option<i32>, f64, Served) {
        let t = Instant::now();
        let st = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(st.success());
        let code = self.child.wait().unwrap().code();
        (code, t.elapsed().as_secs_f64(), self)
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// With stderr in a file the text logs carry no colour codes; with `--log-format json`
/// stderr is JSON lines only (the daemon's own lines, listening and shut down, are on
/// stdout); the shutdown line reports the time from the signal to the exit.
#[test]
fn serve_logs_have_no_colour_off_a_terminal_and_json_logs_are_json_only() {
    let dir = tempfile::tempdir().unwrap();
    let served = Served::start(dir.path(), &[], &[("STAGECAL_LOG", "info")]);
    let (code, waited, served) = served.terminate();
    assert_eq!(code, Some(0), "{}", served.err());
    let err = served.err();
    assert!(err.contains("stagecal serve listening"), "{err}");
    assert!(!err.contains('\x1b'), "colour codes in a file:\n{err:?}");
    let out = served.out();
    assert!(out.starts_with(&format!(
        "stagecal serve: listening on http://{}\n",
        served.addr
    )));
    let reported = shut_down_in(&out);
    assert!(
        reported <= waited + 0.01,
        "reported {reported} s, waited {waited} s"
    );

    let dir = tempfile::tempdir().unwrap();
    let served = Served::start(
        dir.path(),
        &["--log-format", "json"],
        &[("STAGECAL_LOG", "info")],
    );
    let (code, _, served) = served.terminate();
    assert_eq!(code, Some(0), "{}", served.err());
    let err = served.err();
    assert!(err.lines().count() >= 2, "{err}");
    for line in err.lines() {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line:?}"));
        assert!(v["level"].is_string(), "{line}");
    }
    assert!(served.out().contains("listening on"), "{}", served.out());
    // An error of a command is a JSON event too.
    let o = stagecal(&["--log-format", "json", "info", "/nonexistent.mcap"]);
    assert_eq!(o.status.code(), Some(2));
    let line = text(&o.stderr);
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(v["level"], "ERROR");
    assert_eq!(
        v["fields"]["message"],
        "stagecal: error: /nonexistent.mcap: No such file or directory (os error 2)"
    );
    // So is a usage error.
    let o = stagecal(&["--log-format", "json", "model", "hinge", "--r-mm", "x"]);
    assert_eq!(o.status.code(), Some(2));
    let line = text(&o.stderr);
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(v["level"], "ERROR");
    let msg = v["fields"]["message"].as_str().unwrap();
    assert!(
        msg.starts_with("stagecal: error: invalid value 'x' for '--r-mm <R_MM>'"),
        "{msg}"
    );
}

fn shut_down_in(out: &str) -> f64 {
    let line = out
        .lines()
        .find(|l| l.contains("shut down in"))
        .unwrap_or_else(|| panic!("no shutdown line in {out:?}"));
    line.rsplit("shut down in ")
        .next()
        .and_then(|s| s.trim_end_matches(" s").parse().ok())
        .unwrap_or_else(|| panic!("{line}"))
}

/// The shutdown line reports what the user waits: from the signal to the exit, a
/// running session's finalization included.
#[test]
fn the_shutdown_report_is_the_time_from_the_signal_to_the_exit() {
    let dir = tempfile::tempdir().unwrap();
    let served = Served::start(dir.path(), &[], &[]);
    let r = served.request(
        "POST",
        "/api/v1/sessions",
        r#"{"kind":"program","source":{"kind":"sim","preset":"paper-x","speed":5},"record":true}"#,
    );
    assert!(r.starts_with("HTTP/1.1 201"), "{r}");
    std::thread::sleep(Duration::from_millis(1500));
    let (code, waited, served) = served.terminate();
    assert_eq!(code, Some(0), "{}", served.err());
    let out = served.out();
    assert!(out.contains("stopped 1 running session(s)"), "{out}");
    let reported = shut_down_in(&out);
    println!("reported {reported} s, waited {waited} s");
    // Within what the test saw (kill(1) and the reap add a little) and close to it.
    assert!(
        reported <= waited + 0.01,
        "reported {reported} s, waited {waited} s"
    );
    assert!(
        reported >= waited - 0.3,
        "reported {reported} s, waited {waited} s"
    );
}
