//! `bench daemon`: the daemon under load, a child `stagecal serve` driven over HTTP
//! (live sessions at full rate with recording, concurrent GETs, SIGTERM, kill -9 and
//! recovery).

use super::http::{create, session_json};
use super::*;

/// A child `stagecal serve` and the address it listens on.
pub(super) struct Child {
    pub(super) child: std::process::Child,
    pub(super) addr: std::net::SocketAddr,
}

/// A bench that ends early (an error, a signal) stops its daemon as an operator would,
/// with SIGTERM, so that the daemon finalizes its sessions' recordings, instead of
/// leaving it running; kill -9 after 30 s.
impl Drop for Child {
    fn drop(&mut self) {
        if !matches!(self.child.try_wait(), Ok(None)) {
            return;
        }
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let t = Instant::now();
        while t.elapsed().as_secs() < 30 {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub(super) fn start_daemon(config: &Path) -> anyhow::Result<Child> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let addr: std::net::SocketAddr = format!("127.0.0.1:{port}").parse()?;
    let child = std::process::Command::new(std::env::current_exe()?)
        .arg("serve")
        .arg("--config")
        .arg(config)
        .arg("--bind")
        .arg(addr.to_string())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()?;
    let t = Instant::now();
    while t.elapsed().as_secs() < 20 {
        if std::net::TcpStream::connect(addr).is_ok() {
            return Ok(Child { child, addr });
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    anyhow::bail!("the daemon did not start listening on {addr}")
}

/// A scratch directory for a child daemon: `(dir, recordings dir, config file)`, the
/// config's `[daemon]` pointing into it, plus `extra` lines of that section.
pub(super) fn scratch(
    name: &str,
    extra: &str,
) -> anyhow::Result<(tempfile::TempDir, PathBuf, PathBuf)> {
    let dir = tempfile::Builder::new()
        .prefix(&format!("stagecal-bench-{name}-"))
        .tempdir()?;
    let rec = dir.path().join("recordings");
    let cfg = dir.path().join("stagecal.toml");
    std::fs::write(
        &cfg,
        format!(
            "[daemon]\nrecordings_dir = {:?}\ndata_dir = {:?}\n{extra}",
            rec,
            dir.path().join("var"),
        ),
    )?;
    Ok((dir, rec, cfg))
}

/// `stagecal bench daemon`: live sessions and HTTP load on a child daemon.
pub fn daemon(n: usize, hold_s: f64, connections: usize, http_seconds: f64) -> anyhow::Result<()> {
    super::stop_cleanly_on_signals();
    let (_dir, rec, cfg) = scratch("daemon", &format!("max_sessions = {}\n", n + 2))?;
    let mut d = start_daemon(&cfg)?;
    let pid = d.child.id();
    crate::outln!("bench daemon: {n} live sessions at 102.4 kS/s x 5 channels, recording, speed 1 (child pid {pid})")?;
    let body = format!(
        r#"{{"source":{{"kind":"sim","preset":"throughput","speed":1.0,"hold_s":{hold_s}}},"record":true}}"#
    );
    // The sessions start at once while `/healthz` is polled: planning a session must
    // not hold the runtime.
    let addr = d.addr;
    let starting = Arc::new(AtomicBool::new(true));
    let poller = {
        let starting = starting.clone();
        std::thread::spawn(move || {
            let mut lat = Vec::new();
            while starting.load(Ordering::Relaxed) || lat.is_empty() {
                let t = Instant::now();
                if let Ok((200, _)) = http(addr, "GET", "/healthz", "") {
                    lat.push(t.elapsed().as_secs_f64() * 1e3);
                }
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
            lat
        })
    };
    let creators: Vec<_> = (0..n)
        .map(|_| {
            let body = body.clone();
            std::thread::spawn(move || create(addr, &body))
        })
        .collect();
    let mut ids = Vec::new();
    for c in creators {
        let v = c
            .join()
            .map_err(|_| anyhow::anyhow!("a creating thread panicked"))??;
        ids.push(v["id"].as_str().unwrap_or_default().to_string());
    }
    starting.store(false, Ordering::Relaxed);
    let mut lat = poller
        .join()
        .map_err(|_| anyhow::anyhow!("the polling thread panicked"))?;
    lat.sort_by(|a, b| a.total_cmp(b));
    crate::outln!(
        "  GET /healthz while {n} sessions start at once: {} answers, median {:.2} ms, max {:.2} ms",
        lat.len(),
        lat[lat.len() / 2],
        lat[lat.len() - 1]
    )?;
    let cpu0 = cpu_seconds(pid).unwrap_or(0.0);
    let t0 = Instant::now();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let path = format!("/api/v1/sessions/{}", ids[0]);
    let load = rt.block_on(http_load(d.addr, &path, connections, http_seconds));
    crate::outln!(
        "  HTTP: {connections} concurrent connections, GET {path} for {:.1} s: {} requests, {:.0} req/s, p50 {:.2} ms, p99 {:.2} ms, {} errors",
        load.seconds,
        load.requests,
        load.requests as f64 / load.seconds,
        load.p50_ms,
        load.p99_ms,
        load.errors
    )?;
    // Wait for the sessions to finish.
    let mut done = Vec::new();
    loop {
        crate::outcome::interrupted()?;
        done.clear();
        for id in &ids {
            done.push(session_json(d.addr, id)?);
        }
        if done.iter().all(|v| v["state"] != "running") || t0.elapsed().as_secs() > 600 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds(pid).unwrap_or(0.0) - cpu0;
    for v in &done {
        let p = &v["progress"];
        crate::outln!(
            "  session {}: {}, {} points, {} samples, {:.1} s of data, dropped samples {}",
            v["id"].as_str().unwrap_or(""),
            v["state"].as_str().unwrap_or(""),
            p["points"],
            p["samples"],
            p["elapsed_s"].as_f64().unwrap_or(0.0),
            p["dropped_samples"]
        )?;
    }
    crate::outln!(
        "  daemon CPU: {cpu:.1} s over {wall:.1} s (with the HTTP load for the first {http_seconds:.0} s) = {:.1} % of one core per session",
        cpu / wall * 100.0 / n as f64
    )?;
    // SIGTERM during a session.
    let v = create(
        d.addr,
        r#"{"source":{"kind":"sim","preset":"paper-x","speed":1.0},"record":true}"#,
    )?;
    std::thread::sleep(std::time::Duration::from_secs(3));
    let t = Instant::now();
    std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()?;
    let status = d.child.wait()?;
    let exit_s = t.elapsed().as_secs_f64();
    let name = v["recording"].as_str().unwrap_or_default().to_string();
    let info = crate::format::info::info(&rec.join(&name))?;
    crate::outln!(
        "  SIGTERM during a session: exited ({status}) in {exit_s:.2} s; recording complete: {}, {:.2} s of data",
        info.complete, info.duration_s
    )?;
    // kill -9 during a session, then recovery at restart.
    let mut d = start_daemon(&cfg)?;
    let v = create(
        d.addr,
        r#"{"source":{"kind":"sim","preset":"paper-x","speed":1.0},"record":true}"#,
    )?;
    let started_ns = v["created_ns"].as_u64().unwrap_or(0);
    std::thread::sleep(std::time::Duration::from_millis(4500));
    let killed_ns = crate::clock::now_ns();
    d.child.kill()?;
    let _ = d.child.wait();
    let name = v["recording"].as_str().unwrap_or_default().to_string();
    let before = crate::format::info::info(&rec.join(&name))?;
    let mut d = start_daemon(&cfg)?;
    let after = crate::format::info::info(&rec.join(&name))?;
    let state = session_json(d.addr, v["id"].as_str().unwrap_or(""))?["state"].clone();
    let last = after.log_time_range.map_or(started_ns, |(_, b)| b);
    crate::outln!(
        "  kill -9 after {:.2} s: complete before restart {}, after {} (session {state}); {:.2} s of data kept, {:.2} s lost",
        (killed_ns - started_ns) as f64 * 1e-9,
        before.complete,
        after.complete,
        (last.saturating_sub(started_ns)) as f64 * 1e-9,
        killed_ns.saturating_sub(last) as f64 * 1e-9
    )?;
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &d.child.id().to_string()])
        .status();
    let _ = d.child.wait();
    Ok(())
}
