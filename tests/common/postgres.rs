//! A throwaway PostgreSQL cluster for the fleet tests: Debian's `postgresql` binaries,
//! `initdb` in a temporary directory, the server on 127.0.0.1 at a free port, stopped
//! and removed on drop. Run as root (as CI is), the cluster belongs to the `postgres`
//! user (or `nobody`): PostgreSQL refuses to run as root.
//!
//! Without `initdb` (a machine without the package) a test prints one line naming what
//! it skipped and why, and passes; with `STAGECAL_REQUIRE_FLEET=1` (what `.ci/run`
//! sets, after installing the package) that is a failure instead.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running cluster.
pub struct Postgres {
    /// The cluster's data and its log.
    dir: tempfile::TempDir,
    /// The directory of `initdb`, `postgres`, `pg_isready`.
    bin: PathBuf,
    /// The port it listens on (the same across a restart).
    pub port: u16,
    /// The user the server runs as, when the tests run as root.
    owner: Option<(u32, u32)>,
    /// The server, while it runs.
    server: Option<Child>,
}

/// Whether a skipped fleet test is a failure (`STAGECAL_REQUIRE_FLEET=1`).
pub fn required() -> bool {
    std::env::var_os("STAGECAL_REQUIRE_FLEET").is_some_and(|v| v == "1")
}

/// The directory holding `initdb`: on `PATH`, else the newest of
/// `/usr/lib/postgresql/*/bin` (where Debian puts it).
fn bindir() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("PATH") {
        for d in std::env::split_paths(&path) {
            // The directory initdb really is in (a link on PATH, as some machines have
            // in /usr/local/bin, points into Debian's versioned directory), which holds
            // the server and pg_isready too.
            if let Ok(real) = std::fs::canonicalize(d.join("initdb")) {
                if let Some(dir) = real.parent() {
                    if ["postgres", "pg_isready", "createdb"]
                        .iter()
                        .all(|p| dir.join(p).is_file())
                    {
                        return Some(dir.to_path_buf());
                    }
                }
            }
        }
    }
    let mut found: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .ok()?
        .filter_map(|e| {
            let e = e.ok()?;
            let v: u32 = e.file_name().to_str()?.parse().ok()?;
            let bin = e.path().join("bin");
            bin.join("initdb").is_file().then_some((v, bin))
        })
        .collect();
    found.sort();
    found.pop().map(|(_, b)| b)
}

/// The uid and gid of `name`.
fn user(name: &str) -> Option<(u32, u32)> {
    let c = std::ffi::CString::new(name).ok()?;
    // SAFETY: getpwnam reads a NUL-terminated name; the result points into static
    // storage, read at once before any other call.
    let pw = unsafe { libc::getpwnam(c.as_ptr()) };
    if pw.is_null() {
        return None;
    }
    // SAFETY: non-null, from getpwnam just above.
    Some(unsafe { ((*pw).pw_uid, (*pw).pw_gid) })
}

impl Postgres {
    /// A new cluster, started; `None` (one line on stderr naming `test` and why) when
    /// PostgreSQL is not installed and the fleet tests are not required.
    pub fn start(test: &str) -> Option<Postgres> {
        let Some(bin) = bindir() else {
            let why = "PostgreSQL's initdb is neither on PATH nor under /usr/lib/postgresql/*/bin (Debian's `postgresql` package installs it; .ci/run does)";
            assert!(!required(), "{test}: STAGECAL_REQUIRE_FLEET=1 but {why}");
            eprintln!("skipped: {test}: {why}");
            return None;
        };
        // SAFETY: geteuid has no preconditions.
        let root = unsafe { libc::geteuid() } == 0;
        let owner = if root {
            Some(user("postgres").or_else(|| user("nobody")).expect(
                "running as root, the cluster needs a user to run as: neither `postgres` nor `nobody` exists",
            ))
        } else {
            None
        };
        let dir = tempfile::Builder::new()
            .prefix("stagecal-pg-")
            .tempdir()
            .unwrap();
        if let Some((uid, gid)) = owner {
            std::os::unix::fs::chown(dir.path(), Some(uid), Some(gid)).unwrap();
        }
        let port = super::process::free_port();
        let mut pg = Postgres {
            dir,
            bin,
            port,
            owner,
            server: None,
        };
        let out = pg
            .command("initdb")
            .args([
                "-U",
                "stagecal",
                "--auth=trust",
                "-E",
                "UTF8",
                "--no-sync",
                "-D",
            ])
            .arg(pg.data())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "initdb failed: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        pg.resume();
        Some(pg)
    }

    fn data(&self) -> PathBuf {
        self.dir.path().join("data")
    }

    /// A command of the cluster's binaries, as its owner.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(self.bin.join(program));
        if let Some((uid, gid)) = self.owner {
            c.uid(uid).gid(gid);
        }
        c.env_remove("PGPASSWORD").env("LC_ALL", "C");
        c
    }

    /// The URL of its `postgres` database, user `stagecal` (trusted: no password).
    pub fn url(&self) -> String {
        format!("postgres://stagecal@127.0.0.1:{}/postgres", self.port)
    }

    /// The URL of database `db`, created when missing.
    pub fn database(&self, db: &str) -> String {
        let out = self
            .command("createdb")
            .args([
                "-h",
                "127.0.0.1",
                "-p",
                &self.port.to_string(),
                "-U",
                "stagecal",
                db,
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "createdb {db}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        format!("postgres://stagecal@127.0.0.1:{}/{db}", self.port)
    }

    /// Starts the server (again, after [`Postgres::stop`]) and waits until it accepts
    /// connections.
    pub fn resume(&mut self) {
        assert!(self.server.is_none(), "the server runs already");
        let log = std::fs::File::create(self.dir.path().join("server.log")).unwrap();
        if let Some((uid, gid)) = self.owner {
            std::os::unix::fs::chown(self.dir.path().join("server.log"), Some(uid), Some(gid))
                .unwrap();
        }
        let child = self
            .command("postgres")
            .arg("-D")
            .arg(self.data())
            .args(["-p", &self.port.to_string()])
            .args(["-c", "listen_addresses=127.0.0.1"])
            .arg("-c")
            .arg(format!(
                "unix_socket_directories={}",
                self.dir.path().display()
            ))
            .args(["-c", "fsync=off"])
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap();
        self.server = Some(child);
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let ready = self
                .command("pg_isready")
                .args(["-q", "-h", "127.0.0.1", "-p", &self.port.to_string()])
                .status()
                .unwrap();
            if ready.success() {
                return;
            }
            if let Some(st) = self.server.as_mut().unwrap().try_wait().unwrap() {
                panic!("postgres exited ({st}):\n{}", self.log());
            }
            assert!(
                Instant::now() < deadline,
                "postgres did not accept connections within 60 s:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Turns TLS on (a certificate for 127.0.0.1 signed by a CA made here, with
    /// `openssl`), restarts the server, and returns the CA's certificate (PEM).
    pub fn enable_tls(&mut self) -> PathBuf {
        let dir = self.dir.path().to_path_buf();
        let d = dir.as_path();
        let ssl = |args: &[&str]| {
            let out = Command::new("openssl")
                .args(args)
                .current_dir(d)
                .output()
                .expect("openssl runs (Debian's postgresql depends on it)");
            assert!(
                out.status.success(),
                "openssl {args:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        };
        std::fs::write(
            d.join("server.ext"),
            "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n",
        )
        .unwrap();
        ssl(&[
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            "ca.key",
            "-out",
            "ca.crt",
            "-days",
            "2",
            "-subj",
            "/CN=stagecal test CA",
        ]);
        ssl(&[
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            "server.key",
            "-out",
            "server.csr",
            "-subj",
            "/CN=127.0.0.1",
        ]);
        ssl(&[
            "x509",
            "-req",
            "-in",
            "server.csr",
            "-CA",
            "ca.crt",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            "server.crt",
            "-days",
            "2",
            "-extfile",
            "server.ext",
        ]);
        for f in ["server.key", "server.crt"] {
            if let Some((uid, gid)) = self.owner {
                std::os::unix::fs::chown(d.join(f), Some(uid), Some(gid)).unwrap();
            }
        }
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(d.join("server.key"), std::fs::Permissions::from_mode(0o600))
            .unwrap();
        let conf = self.data().join("postgresql.conf");
        let mut text = std::fs::read_to_string(&conf).unwrap();
        text.push_str(&format!(
            "\nssl = on\nssl_cert_file = '{}'\nssl_key_file = '{}'\n",
            d.join("server.crt").display(),
            d.join("server.key").display()
        ));
        std::fs::write(&conf, text).unwrap();
        self.stop();
        self.resume();
        d.join("ca.crt")
    }

    /// Stops the server (fast shutdown: open connections are cut, as a crash or a
    /// network cut would to a client) and waits for it to exit.
    pub fn stop(&mut self) {
        if let Some(mut child) = self.server.take() {
            // SAFETY: kill on a child this harness started and has not reaped.
            unsafe {
                libc::kill(child.id() as i32, libc::SIGINT);
            }
            let _ = child.wait();
        }
    }

    /// The server's log.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("server.log")).unwrap_or_default()
    }

    /// Its directory (the cluster and the log).
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Postgres {
    fn drop(&mut self) {
        self.stop();
    }
}
