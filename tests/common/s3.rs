//! An S3-compatible server for the archive tests: moto's server (`moto_server`, PyPI's
//! `moto[server]`) on 127.0.0.1 at a free port, its state in memory, stopped on drop.
//! A bucket is made with a plain `PUT /BUCKET` (the server does not check signatures
//! on its own API calls); stagecal reaches it through `object_store` with the standard
//! variables ([`S3::env`]).
//!
//! Without `moto_server` on PATH a test prints one line naming what it skipped and why,
//! and passes; with `STAGECAL_REQUIRE_FLEET=1` (what `.ci/run` sets, after installing
//! it) that is a failure instead.

use std::io::{Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running (or stopped) server.
pub struct S3 {
    /// Its log.
    dir: tempfile::TempDir,
    /// The port it listens on (the same across a restart).
    pub port: u16,
    server: Option<Child>,
}

fn program() -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("moto_server"))
        .find(|p| p.is_file())
}

impl S3 {
    /// A server, started; `None` (one line on stderr naming `test` and why) when
    /// `moto_server` is not installed and the fleet tests are not required.
    pub fn start(test: &str) -> Option<S3> {
        let s3 = S3::stopped(test)?;
        let mut s3 = s3;
        s3.resume();
        Some(s3)
    }

    /// A server not started yet: its port, where nothing listens until [`S3::resume`].
    pub fn stopped(test: &str) -> Option<S3> {
        if program().is_none() {
            let why = "moto_server is not on PATH (`python3 -m pip install 'moto[server]'` installs it; .ci/run does)";
            assert!(
                !super::postgres::required(),
                "{test}: STAGECAL_REQUIRE_FLEET=1 but {why}"
            );
            eprintln!("skipped: {test}: {why}");
            return None;
        }
        Some(S3 {
            dir: tempfile::Builder::new()
                .prefix("stagecal-s3-")
                .tempdir()
                .unwrap(),
            port: super::process::free_port(),
            server: None,
        })
    }

    /// Starts the server (empty: moto keeps its buckets in memory) and waits until it
    /// answers.
    pub fn resume(&mut self) {
        assert!(self.server.is_none(), "already running");
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.dir.path().join("server.log"))
            .unwrap();
        let child = Command::new(program().expect("moto_server"))
            .args(["-H", "127.0.0.1", "-p", &self.port.to_string()])
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("moto_server starts");
        self.server = Some(child);
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.request("GET", "/").is_err() {
            assert!(
                Instant::now() < deadline,
                "moto_server did not answer within 30 s:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Stops the server (its objects go with it).
    pub fn stop(&mut self) {
        if let Some(mut c) = self.server.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// One request without a body; the status line's code.
    fn request(&self, method: &str, path: &str) -> std::io::Result<u16> {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", self.port))?;
        s.set_read_timeout(Some(Duration::from_secs(10)))?;
        write!(
            s,
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
            self.port
        )?;
        let mut text = String::new();
        s.read_to_string(&mut text)?;
        text.split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| std::io::Error::other(format!("no status line: {text:?}")))
    }

    /// Puts `bytes` at `/BUCKET/KEY` (`path`).
    pub fn put(&self, path: &str, bytes: &[u8]) {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        write!(
            s,
            "PUT {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            self.port,
            bytes.len()
        )
        .unwrap();
        s.write_all(bytes).unwrap();
        let mut text = String::new();
        s.read_to_string(&mut text).unwrap();
        assert!(text.starts_with("HTTP/1.1 200"), "PUT {path}: {text}");
    }

    /// Makes the bucket `name`.
    pub fn bucket(&self, name: &str) {
        let code = self.request("PUT", &format!("/{name}")).unwrap();
        assert_eq!(code, 200, "PUT /{name}: {code}\n{}", self.log());
    }

    /// The variables stagecal reads the endpoint and credentials from.
    pub fn env(&self) -> Vec<(String, String)> {
        [
            (
                "AWS_ENDPOINT_URL",
                format!("http://127.0.0.1:{}", self.port),
            ),
            ("AWS_ALLOW_HTTP", "true".into()),
            ("AWS_ACCESS_KEY_ID", "stagecal-test".into()),
            ("AWS_SECRET_ACCESS_KEY", "stagecal-test-secret".into()),
            ("AWS_REGION", "us-east-1".into()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// The server's log.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("server.log")).unwrap_or_default()
    }
}

impl Drop for S3 {
    fn drop(&mut self) {
        self.stop();
    }
}
