//! The daemon as a child process (`stagecal serve --config FILE --bind 127.0.0.1:PORT`)
//! for the process tests: its directories and config in a temporary directory, start
//! and wait for `/healthz`, signals, exit, its stderr; and a real-time session.

use super::{get, post, wait_for};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// `shutdown_timeout_s` of the config [`dirs`] writes.
pub const SHUTDOWN_TIMEOUT_S: f64 = 5.0;
/// `flush_interval_s` of the config [`dirs`] writes.
pub const FLUSH_INTERVAL_S: f64 = 1.0;

/// A daemon child process; killed (by its pid) if a test fails while it runs.
pub struct Daemon {
    pub child: Option<Child>,
    pub addr: SocketAddr,
    pub stderr: PathBuf,
}

impl Daemon {
    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// Sends `signal` with `kill(1)`.
    pub fn signal(&self, signal: &str) {
        let st = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(self.pid().to_string())
            .status()
            .expect("kill runs");
        assert!(st.success(), "kill -{signal} {}", self.pid());
    }

    /// Waits for the process to exit; panics after `timeout`.
    pub async fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().expect("running");
        loop {
            if let Some(st) = child.try_wait().unwrap() {
                self.child = None;
                return st;
            }
            if Instant::now() > deadline {
                panic!(
                    "the daemon did not exit within {timeout:?}; stderr:\n{}",
                    self.log()
                );
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Its stdout (the daemon's own lines: listening, and the shutdown report), kept
    /// next to the stderr file.
    pub fn out(&self) -> String {
        std::fs::read_to_string(self.stderr.with_extension("stdout")).unwrap_or_default()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub struct Dirs {
    /// Removed when dropped.
    pub tmp: tempfile::TempDir,
    pub config: PathBuf,
    pub recordings: PathBuf,
    pub data: PathBuf,
    pub root: PathBuf,
}

pub fn dirs() -> Dirs {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().to_path_buf();
    let recordings = root.join("recordings");
    let data = root.join("var");
    let config = root.join("stagecal.toml");
    // TOML literal strings: no escapes in the paths.
    let text = format!(
        "[daemon]\nrecordings_dir = '{}'\ndata_dir = '{}'\nshutdown_timeout_s = {SHUTDOWN_TIMEOUT_S:?}\n\
         flush_interval_s = {FLUSH_INTERVAL_S:?}\n",
        recordings.display(),
        data.display()
    );
    std::fs::write(&config, text).unwrap();
    Dirs {
        tmp,
        config,
        recordings,
        data,
        root,
    }
}

/// A port free a moment ago, for a test that needs to know an address nothing listens
/// on. A daemon is never started on one: another test may take it in between (the
/// daemon then fails to bind and the test talks to the other's listener); it binds port
/// 0 and says its address ([`listening_addr`]).
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// The address a `stagecal serve --bind 127.0.0.1:0` says it listens on, from its
/// stdout (the file `stdout`): waits up to 30 s. `None` if the process exits first (a
/// start refused, which the caller checks).
pub fn listening_addr(child: &mut Child, stdout: &Path) -> Option<SocketAddr> {
    const LINE: &str = "stagecal serve: listening on http://";
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let text = std::fs::read_to_string(stdout).unwrap_or_default();
        if let Some(at) = text.lines().find_map(|l| l.strip_prefix(LINE)) {
            return Some(at.trim().parse().expect("the daemon's address"));
        }
        if child.try_wait().unwrap().is_some() {
            return None;
        }
        assert!(
            Instant::now() < deadline,
            "the daemon did not say where it listens within 30 s"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Starts `stagecal serve` on a port of its choosing and waits for `/healthz`.
pub async fn serve(d: &Dirs, run: &str) -> Daemon {
    let mut daemon = spawn(d, run);
    let addr = daemon.addr;
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if tokio::net::TcpStream::connect(addr).await.is_ok() {
            let r = get(addr, "/healthz").await;
            assert_eq!(r.status, 200);
            assert_eq!(r.json()["status"], "ok");
            return daemon;
        }
        if let Some(st) = daemon.child.as_mut().unwrap().try_wait().unwrap() {
            panic!("the daemon exited ({st}) before serving:\n{}", daemon.log());
        }
        assert!(Instant::now() < deadline, "no /healthz:\n{}", daemon.log());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Starts `stagecal serve` with `d`'s config on a free port, its stderr in
/// `d.root/stderr-{run}.txt`; does not wait for it.
pub fn spawn(d: &Dirs, run: &str) -> Daemon {
    spawn_with(&d.config, d.root.join(format!("stderr-{run}.txt")))
}

/// Starts `stagecal serve --config config` on a port of its choosing, its stderr in
/// `stderr`; waits until it says where it listens or exits (a start refused: `addr` is
/// then port 0, and the test reads the exit).
pub fn spawn_with(config: &Path, stderr: PathBuf) -> Daemon {
    spawn_env(config, stderr, &[])
}

/// [`spawn_with`], with `env` set in the daemon's environment.
pub fn spawn_env(config: &Path, stderr: PathBuf, env: &[(String, String)]) -> Daemon {
    spawn_command(
        Command::new(env!("CARGO_BIN_EXE_stagecal")),
        config,
        stderr,
        env,
    )
}

/// [`spawn_with`], the daemon's umask 000 (each file it creates gets what stagecal
/// asks for, no less).
pub fn spawn_umask_000(config: &Path, stderr: PathBuf) -> Daemon {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(env!("CARGO_BIN_EXE_stagecal"));
    // SAFETY: umask is async-signal-safe, and only the child's own is set.
    unsafe {
        c.pre_exec(|| {
            libc::umask(0);
            Ok(())
        });
    }
    spawn_command(c, config, stderr, &[])
}

fn spawn_command(
    mut command: Command,
    config: &Path,
    stderr: PathBuf,
    env: &[(String, String)],
) -> Daemon {
    let stdout = stderr.with_extension("stdout");
    let mut child = command
        .envs(env.iter().map(|(k, v)| (k, v)))
        .arg("serve")
        .arg("--config")
        .arg(config)
        .arg("--bind")
        .arg("127.0.0.1:0")
        .env("STAGECAL_LOG", "info")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout).unwrap())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .expect("the binary starts");
    let addr = listening_addr(&mut child, &stdout)
        .unwrap_or_else(|| "127.0.0.1:0".parse().expect("an address"));
    Daemon {
        child: Some(child),
        addr,
        stderr,
    }
}

/// A program session at real time (25 s of `paper-resolution-x` at 2048 S/s).
pub async fn start_session(addr: SocketAddr, seed: u64) -> Value {
    start_session_at(addr, seed, 1.0).await
}

/// A program session of `paper-resolution-x` at 2048 S/s, `speed` times real time.
pub async fn start_session_at(addr: SocketAddr, seed: u64, speed: f64) -> Value {
    let body = json!({
        "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": speed,
                   "seed": seed, "sample_rate_hz": 2048},
        "record": true
    });
    let r = post(addr, "/api/v1/sessions", &body).await;
    assert_eq!(r.status, 201, "{}", r.text());
    r.json()
}

/// Waits until the session has acquired `s` seconds of data.
pub async fn wait_elapsed(addr: SocketAddr, id: &str, s: f64) -> f64 {
    wait_for("acquired data", Duration::from_secs(30), || async {
        let v = get(addr, &format!("/api/v1/sessions/{id}")).await.json();
        assert_eq!(v["state"], "running", "{v}");
        let elapsed = v["progress"]["elapsed_s"].as_f64().unwrap();
        (elapsed >= s).then_some(elapsed)
    })
    .await
}
