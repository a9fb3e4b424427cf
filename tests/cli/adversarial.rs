//! What the adversarial tables share: the built binary as a child process (with a
//! deadline: a command that hangs is killed and reported), a command line with a path
//! put in its placeholder, a daemon child on a free port, a blocking HTTP/1.1 client,
//! and the checks of what a run left on disk (a recording with its footer, an output
//! whole or absent).
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// The binary under test: this build's, or the one `STAGECAL_BIN` names (to run the
/// tables against another build, such as one before a fix).
pub fn bin() -> Command {
    let exe =
        std::env::var_os("STAGECAL_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_stagecal").into());
    let mut c = Command::new(exe);
    c.env_remove("STAGECAL_LOG")
        .env("NO_COLOR", "1")
        .stdin(Stdio::null());
    c
}

/// Runs the binary in `dir` with `args`, stdout and stderr captured (read while it runs,
/// so a talkative command never blocks on a full pipe); one still running after
/// `limit` is killed, and the error says so with its stderr.
pub fn run_within(dir: &Path, args: &[String], limit: Duration) -> Result<Output, String> {
    let mut child = bin()
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = r.read_to_end(&mut v);
            v
        })
    };
    let out = drain(Box::new(child.stdout.take().expect("piped")));
    let err = drain(Box::new(child.stderr.take().expect("piped")));
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            break Some(status);
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (stdout, stderr) = (
        out.join().unwrap_or_default(),
        err.join().unwrap_or_default(),
    );
    match status {
        Some(status) => Ok(Output {
            status,
            stdout,
            stderr,
        }),
        None => Err(format!(
            "still running after {limit:?} (killed); stderr: {}",
            text(&stderr)
        )),
    }
}

/// `args` with every `placeholder` (`OUT`, `CFG`, `REC`) replaced by `path`.
pub fn with_path(args: &[String], placeholder: &str, path: &Path) -> Vec<String> {
    args.iter()
        .map(|a| {
            if a == placeholder {
                path.display().to_string()
            } else {
                a.clone()
            }
        })
        .collect()
}

/// The arguments as owned strings.
pub fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// Bytes a command wrote, as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Makes a FIFO at `p`.
pub fn mkfifo(p: &Path) {
    assert!(Command::new("mkfifo").arg(p).status().unwrap().success());
}

/// True when the tests run as root (who may make device nodes of their own).
pub fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// A shipped sample recording.
pub fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
}

/// Polls `f` every 20 ms until it gives a value; panics naming `what` after `timeout`.
pub fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for `child` to exit; kills it and panics after `timeout`.
pub fn wait_exit(child: &mut Child, timeout: Duration, what: &str) -> ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            return st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not exit within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends `signal` (a name such as `HUP`) to `pid` with `kill(1)`.
pub fn signal(pid: u32, signal: &str) {
    let st = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .expect("kill runs");
    assert!(st.success(), "kill -{signal} {pid}");
}

/// A port nobody listens on now.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// Writes a daemon config with its directories under `dir`: `(config, recordings)`.
pub fn daemon_config(dir: &Path) -> (PathBuf, PathBuf) {
    let recordings = dir.join("recordings");
    let config = dir.join("stagecal.toml");
    std::fs::write(
        &config,
        format!(
            "[daemon]\nrecordings_dir = '{}'\ndata_dir = '{}'\nshutdown_timeout_s = 10.0\nflush_interval_s = 0.5\n\n[foxglove]\nenabled = false\n",
            recordings.display(),
            dir.join("var").display()
        ),
    )
    .unwrap();
    (config, recordings)
}

/// `stagecal serve` on a port of its choosing with the config of [`daemon_config`] in
/// `dir`, its stdout into `dir/serve-stdout.txt` and its stderr into
/// `dir/serve-stderr.txt`; waits until it says where it listens.
pub fn serve(dir: &Path) -> (Child, SocketAddr) {
    let (config, _) = daemon_config(dir);
    let stdout = dir.join("serve-stdout.txt");
    let mut child = bin()
        .arg("serve")
        .arg("--config")
        .arg(&config)
        .arg("--bind")
        .arg("127.0.0.1:0")
        .stdout(std::fs::File::create(&stdout).unwrap())
        .stderr(std::fs::File::create(dir.join("serve-stderr.txt")).unwrap())
        .spawn()
        .expect("the binary starts");
    let Some(addr) = crate::common::process::listening_addr(&mut child, &stdout) else {
        panic!(
            "the daemon exited before listening: {}",
            std::fs::read_to_string(dir.join("serve-stderr.txt")).unwrap_or_default()
        );
    };
    (child, addr)
}

/// One HTTP/1.1 request (`Connection: close`): the status and the body.
pub fn http(addr: SocketAddr, method: &str, path: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).expect("the answer");
    let text = String::from_utf8_lossy(&raw).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

/// `stagecal info --format json FILE`'s `complete`: the file has its footer and summary.
pub fn complete(path: &Path) -> bool {
    let out = bin()
        .args(["info", "--format", "json"])
        .arg(path)
        .output()
        .expect("info runs");
    let v: serde_json::Value = match serde_json::from_slice(&out.stdout) {
        Ok(v) => v,
        Err(_) => return false,
    };
    v[0]["complete"] == serde_json::Value::Bool(true)
}

/// Every file under `dir`, recursively.
pub fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// Checks that every MCAP recording under `dir` is complete and that no recording was
/// left as a temporary file; returns the recordings.
pub fn assert_recordings_complete(dir: &Path) -> Vec<PathBuf> {
    let mut recordings = Vec::new();
    for f in files(dir) {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let mut head = [0u8; 8];
        let is_mcap = std::fs::File::open(&f)
            .and_then(|mut h| h.read_exact(&mut head))
            .is_ok()
            && &head[1..5] == b"MCAP";
        if name.ends_with(".tmp") {
            panic!("a temporary file was left: {}", f.display());
        }
        if name.ends_with(".mcap") || is_mcap {
            assert!(complete(&f), "{} has no footer (incomplete)", f.display());
            recordings.push(f);
        }
    }
    recordings
}
