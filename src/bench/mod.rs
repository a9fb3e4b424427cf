//! `stagecal bench`: the performance figures of the issues, printed. Nothing here is
//! asserted; the figures go into the issues' notes.
//!
//! - `bench simulate`: the twin plus the recorder at 102.4 kS/s × 5 channels (the
//!   `throughput` preset): samples per second of the whole run, ratio to real time,
//!   bytes per sample on disk.
//! - `bench replay`: two recordings, a generated 10 minutes at 102.4 kS/s × 5 channels
//!   (by default) and `simulate --preset paper-x --seed 1 --sample-rate 102400` (43 s,
//!   4 channels), each read three ways in this process, the best of five rounds in
//!   which the three take turns: the floor (`floor.rs`: the fastest honest way to get
//!   the counts out, one thread), the
//!   project's reader loop (`FrameReader` into counts, one thread) and the whole replay
//!   (read, decode, scale, align, analyze; decoder and aligner on two threads, as
//!   `stagecal replay` does), with their ratios to the floor, and on the paper-x file the
//!   numpy peer (`benches/peer_numpy.py`, when Python and numpy are there; not on the long
//!   file, whose arrays would take gigabytes in numpy); then the peak RSS of a
//!   `stagecal replay` child process on the long recording and on a 10-second one; then
//!   the nightly report (`nightly::generate`, every format written) of 20 recordings,
//!   with the process confined to one core and then on all of them, taking turns over
//!   three rounds (the best of each).
//! - `bench coverage` (`coverage.rs`): how often the ratio's regression CI and GUM
//!   expanded interval contain the twin's true ratio over N seeds, with and without
//!   the twin's instrument errors.

mod coverage;
mod floor;
mod http;
mod soak;

pub use floor::{floor, packed_counts, FloorCount};

pub use http::{cpu_seconds, http, http_load, HttpLoad};
use http::{create, session_json};

use crate::align::CaptureConfig;
use crate::format::FrameReader;
use crate::model::Frame;
use crate::source::sim::SimConfig;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// `stagecal bench` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Twin + recorder throughput at 102.4 kS/s x 5 channels.
    Simulate {
        /// Simulated seconds.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Where to write the recording (default: a temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// The daemon under load: 4 live sessions at 102.4 kS/s x 5 channels with recording,
    /// 200 concurrent GETs, SIGTERM, kill -9 and recovery (a child `stagecal serve`).
    Daemon {
        /// Live sessions at once.
        #[arg(long, default_value_t = 4)]
        sessions: usize,
        /// Operator hold per point, s (32 points; 1.5 s gives about 62 s sessions).
        #[arg(long, default_value_t = 1.5)]
        hold_s: f64,
        /// Concurrent HTTP connections.
        #[arg(long, default_value_t = 200)]
        connections: usize,
        /// Length of the HTTP load, s.
        #[arg(long, default_value_t = 30.0)]
        http_seconds: f64,
    },
    /// A long full-rate live session under HTTP polling and SSE viewers that come and
    /// go: the daemon's RSS slope, CPU, dropped samples and viewer drops.
    Soak {
        /// Length of the soak, minutes.
        #[arg(long, default_value_t = 60.0)]
        minutes: f64,
        /// SSE viewers connecting and dropping (the last one reads slowly).
        #[arg(long, default_value_t = 4)]
        viewers: usize,
    },
    /// Replay throughput against the bare decode loop, peak RSS, and the nightly report on
    /// one core and on all.
    Replay {
        /// Length of the big recording, s (600 = 10 minutes, about 300 M samples).
        #[arg(long, default_value_t = 600.0)]
        seconds: f64,
        /// Length of the small recording for the memory comparison, s.
        #[arg(long, default_value_t = 10.0)]
        short_seconds: f64,
        /// Recordings in the nightly report timed on one core and on all.
        #[arg(long, default_value_t = 20)]
        files: usize,
        /// Length asked of each of those, s (the throughput twin holds each of its
        /// commands at least 0.5 s, so short ones come out longer).
        #[arg(long, default_value_t = 15.0)]
        scaling_seconds: f64,
        /// Where to write the recordings (default: a temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// How often the ratio's 95 % CI and GUM expanded interval contain the twin's true
    /// ratio over N seeds, without and with the twin's instrument errors.
    Coverage {
        /// Simulated runs (seeds 1..N) per twin set-up.
        #[arg(long, default_value_t = 200)]
        runs: u64,
        /// Twin preset.
        #[arg(long, default_value = "paper-x", value_parser = ["paper-x", "paper-y"])]
        preset: String,
        /// Sample rate, S/s.
        #[arg(long, default_value_t = 2048.0)]
        sample_rate: f64,
    },
}

/// A throughput-preset configuration lasting `seconds` (to within its last block): the
/// preset's 32 targets with the hold stretched to fill the time, or, for a time too
/// short for 32 commands with the shortest hold, the first of them only (the same
/// steps, a shorter sweep). A time too short for two commands is refused, naming the
/// shortest.
pub fn throughput_config(seconds: f64, seed: u64) -> anyhow::Result<SimConfig> {
    const MIN_HOLD_S: f64 = 0.5;
    let mut c = SimConfig::preset("throughput")?;
    c.seed = seed;
    let duration = |c: &SimConfig| -> anyhow::Result<f64> {
        let sim = crate::source::sim::Simulation::new(c.clone())?;
        Ok(sim.total_samples() as f64 / c.daq.sample_rate_hz)
    };
    let mut shortest = f64::INFINITY;
    let (count, from, to) = (
        c.program.sweep.count,
        c.program.sweep.from_um,
        c.program.sweep.to_um,
    );
    for n in (2..=count).rev() {
        c.program.sweep.count = n;
        c.program.sweep.to_um = from + (to - from) * f64::from(n - 1) / f64::from(count - 1);
        c.operator.hold_s = MIN_HOLD_S;
        let base = duration(&c)?;
        shortest = shortest.min(base);
        if base <= seconds {
            c.operator.hold_s = MIN_HOLD_S + (seconds - base) / f64::from(n);
            c.validate()?;
            return Ok(c);
        }
    }
    Err(crate::source::sim::ConfigError::OutOfBounds {
        field: "--seconds",
        value: crate::model::Shown(seconds).to_string(),
        bound: format!("at least {shortest:.1} s (two commands of the throughput preset)"),
    }
    .into())
}

fn workdir(dir: &Option<PathBuf>) -> anyhow::Result<(PathBuf, Option<tempfile::TempDir>)> {
    match dir {
        Some(d) => {
            // A directory that cannot be made is the user's --dir (exit 2).
            std::fs::create_dir_all(d)
                .map_err(|e| crate::outcome::Unusable::new(format!("--dir {}", d.display()), e))?;
            Ok((d.clone(), None))
        }
        None => {
            let t = tempfile::Builder::new()
                .prefix("stagecal-bench-")
                .tempdir()?;
            Ok((t.path().to_path_buf(), Some(t)))
        }
    }
}

fn generate(
    path: &Path,
    seconds: f64,
    seed: u64,
) -> anyhow::Result<crate::pipeline::simulate::SimulateReport> {
    let (r, _) =
        crate::pipeline::simulate::simulate_to(throughput_config(seconds, seed)?, path, false)?;
    Ok(r)
}

/// Runs a bench subcommand.
///
/// Those that write recordings or run a daemon stop cleanly on SIGHUP, SIGINT and
/// SIGTERM ([`crate::outcome::watch_signals`]): a recording being generated is removed
/// (`simulate_to`), a child daemon is stopped with SIGTERM, which finalizes its
/// sessions' recordings ([`Child`]'s drop), and the scratch directories go. The steps
/// look at the signal between them (a step in progress, such as the HTTP load or a
/// child replay, runs to its end first). `bench coverage` writes nothing and keeps the
/// default: a signal ends it at once.
pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    if !matches!(cmd, BenchCommand::Coverage { .. }) {
        crate::outcome::watch_signals();
    }
    match cmd {
        BenchCommand::Simulate { seconds, dir } => {
            let (dir, _guard) = workdir(dir)?;
            let path = dir.join("bench-simulate.mcap");
            let r = generate(&path, *seconds, 1)?;
            crate::outln!(
                "bench simulate: preset throughput (102.4 kS/s x 5 channels), {:.1} s simulated",
                r.sim_seconds
            )?;
            crate::outln!(
                "  {} samples in {:.2} s wall: {:.2} M samples/s ({:.1}x real time)",
                r.samples,
                r.wall_seconds,
                r.samples as f64 / r.wall_seconds / 1e6,
                r.sim_seconds / r.wall_seconds
            )?;
            crate::outln!(
                "  {} bytes on disk: {:.3} bytes/sample (raw counts, zstd)",
                r.bytes,
                r.bytes as f64 / r.samples as f64
            )?;
            crate::outln!("  cores: the twin on one thread, the recorder and zstd on the others ({} available)", cores())?;
            Ok(())
        }
        BenchCommand::Replay {
            seconds,
            short_seconds,
            files,
            scaling_seconds,
            dir,
        } => bench_replay(*seconds, *short_seconds, *files, *scaling_seconds, dir),
        BenchCommand::Daemon {
            sessions,
            hold_s,
            connections,
            http_seconds,
        } => bench_daemon(*sessions, *hold_s, *connections, *http_seconds),
        BenchCommand::Soak { minutes, viewers } => soak::run(*minutes, *viewers),
        BenchCommand::Coverage {
            runs,
            preset,
            sample_rate,
        } => coverage::run(*runs, preset, *sample_rate),
    }
}

struct Child {
    child: std::process::Child,
    addr: std::net::SocketAddr,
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

fn start_daemon(config: &Path) -> anyhow::Result<Child> {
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
fn scratch(name: &str, extra: &str) -> anyhow::Result<(tempfile::TempDir, PathBuf, PathBuf)> {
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

fn bench_daemon(
    n: usize,
    hold_s: f64,
    connections: usize,
    http_seconds: f64,
) -> anyhow::Result<()> {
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

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The bare loop: read, decompress and decode every block into counts.
pub fn bare_loop(path: &Path) -> anyhow::Result<(u64, i64)> {
    let mut samples = 0u64;
    let mut checksum = 0i64;
    for f in FrameReader::open(path)? {
        if let Frame::Block { block, .. } = f? {
            samples += block.counts.len() as u64;
            checksum = checksum.wrapping_add(block.counts.iter().map(|&c| c as i64).sum::<i64>());
        }
    }
    Ok((samples, checksum))
}

/// Rounds of the floor, the reader loop and the replay in [`versus_floor`].
const ROUNDS: usize = 5;

/// Rounds of the nightly report's 1-core and 2-core runs (each about 10 s and 5 s).
const SCALING_ROUNDS: usize = 3;

/// Times `f`, returning the seconds and its value.
fn timed<T>(f: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<(f64, T)> {
    let t = Instant::now();
    let v = f()?;
    Ok((t.elapsed().as_secs_f64(), v))
}

/// Prints the floor, the project's bare reader loop and the whole replay of `path`, and
/// their ratios to the floor, each the best of [`ROUNDS`] runs in this process. The
/// three take turns within each round, so a slow spell of the machine (a shared VM's
/// steal time) falls on all three rather than on one of them.
fn versus_floor(path: &Path, what: &str) -> anyhow::Result<(f64, crate::report::RunReport)> {
    let (mut t_floor, mut t_bare, mut t_replay) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut last = None;
    for _ in 0..ROUNDS {
        crate::outcome::interrupted()?;
        let (t, f) = timed(|| floor(path))?;
        t_floor = t_floor.min(t);
        let (t, (samples, checksum)) = timed(|| bare_loop(path))?;
        t_bare = t_bare.min(t);
        if (samples, checksum) != (f.samples, f.checksum) {
            anyhow::bail!(
                "{}: the floor decoded {} samples (checksum {}), the reader {samples} ({checksum})",
                path.display(),
                f.samples,
                f.checksum
            );
        }
        let (t, run) = timed(|| {
            crate::pipeline::replay::replay_file(path, &CaptureConfig::default(), &|_| {})
                .map_err(anyhow::Error::from)
        })?;
        t_replay = t_replay.min(t);
        last = Some((f, samples, run));
    }
    let (f, samples, run) = last.context("no round ran")?;
    let ms = |s: u64, t: f64| s as f64 / t / 1e6;
    crate::outln!("  {what}: {samples} samples in {} blocks", f.blocks)?;
    crate::outln!(
        "    floor (mmap + mcap sans-io + CRC + zstd + counts into a reused buffer), 1 thread: {t_floor:.3} s = {:.1} M samples/s",
        ms(samples, t_floor)
    )?;
    crate::outln!(
        "    reader loop (FrameReader: checked frames, one SampleBlock per message), chunks fetched on {} worker thread(s): {t_bare:.3} s = {:.1} M samples/s = {:.2}x the floor",
        crate::format::decode_workers(),
        ms(samples, t_bare),
        t_bare / t_floor
    )?;
    crate::outln!(
        "    replay (read + decode + scale + align + analyze + dynamics): chunk workers, decoder, aligner and fitter threads: {t_replay:.3} s = {:.1} M samples/s, {} points = {:.2}x the floor",
        ms(samples, t_replay),
        run.points.len(),
        t_replay / t_floor
    )?;
    Ok((t_replay, run))
}

/// Runs the numpy peer (`benches/peer_numpy.py`, the same points and statistics without
/// the dynamics, in Python) on `path` and prints its time beside replay's.
fn versus_peer(
    path: &Path,
    t_replay: f64,
    run: &crate::report::RunReport,
) -> Result<(), crate::outcome::StdoutError> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peer_numpy.py");
    if !script.exists() {
        crate::outln!(
            "    numpy peer: not run ({} is not here: run the bench from a source checkout)",
            script.display()
        )?;
        return Ok(());
    }
    let out = match std::process::Command::new("python3")
        .arg(&script)
        .arg(path)
        .arg("--json")
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            crate::outln!("    numpy peer: not run (python3: {e})")?;
            return Ok(());
        }
    };
    if !out.status.success() {
        crate::outln!(
            "    numpy peer: not run ({})",
            String::from_utf8_lossy(&out.stderr).trim()
        )?;
        return Ok(());
    }
    let v: serde_json::Value = match serde_json::from_slice(&out.stdout) {
        Ok(v) => v,
        Err(e) => {
            crate::outln!("    numpy peer: its output is not JSON ({e})")?;
            return Ok(());
        }
    };
    let Some(t_peer) = v["seconds"].as_f64() else {
        crate::outln!("    numpy peer: no `seconds` in its output")?;
        return Ok(());
    };
    let points = v["points"].as_array().map_or(0, |p| p.len());
    let slope_diff = match (v["ratio"]["slope"].as_f64(), run.stats.ratio.slope) {
        (Some(a), Some(b)) => format!("{:.2e}", (a - b).abs()),
        _ => "n/a".into(),
    };
    crate::outln!(
        "    numpy peer (mcap + numpy, points and statistics without dynamics), 1 thread: {t_peer:.3} s, {points} points (|slope - replay's| = {slope_diff}): replay is {:.1}x faster (goal >= 20)",
        t_peer / t_replay
    )
}

fn child_peak_rss(path: &Path) -> anyhow::Result<u64> {
    let exe = std::env::current_exe()?;
    let out = std::process::Command::new(exe)
        .args([
            "replay",
            "--format",
            "json",
            "--threads",
            "1",
            "--out",
            "/dev/null",
        ])
        .arg(path)
        .env("STAGECAL_PEAK_RSS", "1")
        .output()
        .context("running stagecal replay")?;
    let err = String::from_utf8_lossy(&out.stderr);
    err.lines()
        .find_map(|l| l.strip_prefix("peak_rss_kib="))
        .and_then(|v| v.trim().parse().ok())
        .with_context(|| format!("no peak RSS in the child's output: {err}"))
}

fn bench_replay(
    seconds: f64,
    short_seconds: f64,
    files: usize,
    scaling_seconds: f64,
    dir: &Option<PathBuf>,
) -> anyhow::Result<()> {
    let (dir, _guard) = workdir(dir)?;
    let big = dir.join("bench-replay-long.mcap");
    crate::outln!("bench replay: generating {seconds:.0} s at 102.4 kS/s x 5 channels ...")?;
    let g = generate(&big, seconds, 7)?;
    crate::outln!(
        "  {} samples, {} bytes ({:.3} bytes/sample), generated in {:.1} s",
        g.samples,
        g.bytes,
        g.bytes as f64 / g.samples as f64,
        g.wall_seconds
    )?;
    versus_floor(
        &big,
        &format!("{seconds:.0}-s throughput recording (5 channels)"),
    )?;
    let paper = dir.join("bench-replay-paper-x-full-rate.mcap");
    crate::outln!(
        "bench replay: generating `simulate --preset paper-x --seed 1 --sample-rate 102400` ..."
    )?;
    let mut c = SimConfig::preset("paper-x")?;
    c.seed = 1;
    c.daq.sample_rate_hz = 102_400.0;
    c.validate()?;
    let (g, _) = crate::pipeline::simulate::simulate_to(c, &paper, false)?;
    crate::outln!(
        "  {:.1} s, {} samples, {} bytes",
        g.sim_seconds,
        g.samples,
        g.bytes
    )?;
    let (t_replay, run) = versus_floor(&paper, "paper-x at 102.4 kS/s (4 channels)")?;
    versus_peer(&paper, t_replay, &run)?;
    let small = dir.join("bench-replay-short.mcap");
    generate(&small, short_seconds, 8)?;
    let rss_big = child_peak_rss(&big)?;
    let rss_small = child_peak_rss(&small)?;
    crate::outln!(
        "  peak RSS of `stagecal replay`: {:.1} MiB ({seconds:.0} s recording) vs {:.1} MiB ({short_seconds:.0} s): difference {:.1} MiB (goal <= 32)",
        rss_big as f64 / 1024.0,
        rss_small as f64 / 1024.0,
        (rss_big as f64 - rss_small as f64) / 1024.0
    )?;
    // The nightly report itself (`stagecal report`'s job: find the period's recordings,
    // replay them, store the runs, write every format), each time into a new data
    // directory so that no run comes from the store.
    let recordings = dir.join("nightly-recordings");
    std::fs::create_dir_all(&recordings)?;
    let (mut samples, mut sim_seconds) = (0, 0.0);
    for i in 0..files {
        let p = recordings.join(format!("bench-nightly-{i:02}.mcap"));
        let g = generate(&p, scaling_seconds, 20 + i as u64)?;
        samples += g.samples;
        sim_seconds += g.sim_seconds;
    }
    // Cores, not threads: one recording already keeps two cores busy (chunk workers,
    // decoder, aligner, fitter), so the figure is the same report (one replay worker
    // per core) confined to one core, then on all of them. The two take turns over
    // SCALING_ROUNDS rounds and each keeps its best time, like the replay figures: one
    // pair alone gave 1.31x and 1.65x in two runs on this shared VM (a neighbour busy on
    // the second core slows the 2-core run only); the best of three gave 1.82x to 1.92x
    // in five runs.
    let mut times = [f64::INFINITY; 2];
    for (n, one_core) in (0..SCALING_ROUNDS).flat_map(|_| [true, false].into_iter().enumerate()) {
        crate::outcome::interrupted()?;
        let run = || {
            let work = dir.join(format!("nightly-run-{n}"));
            let _ = std::fs::remove_dir_all(&work);
            let now = chrono::Local::now();
            let period = crate::nightly::Period::since(&now, &crate::nightly::period::Span::day());
            let opts = crate::nightly::NightlyOptions::new(
                period,
                &recordings,
                work.join("data"),
                work.join("reports"),
            );
            let t = Instant::now();
            let summary = crate::nightly::generate(&opts, None, &now)?;
            let elapsed = t.elapsed().as_secs_f64();
            anyhow::ensure!(
                summary.analyzed == files && summary.failed == 0,
                "the nightly report replayed {} of {files} recordings ({} failed)",
                summary.analyzed,
                summary.failed
            );
            anyhow::Ok(elapsed)
        };
        let t = if one_core { on_one_core(run)? } else { run()? };
        times[n] = times[n].min(t);
    }
    crate::outln!(
        "  the nightly report of {files} recordings ({:.0} s of data in all, {:.0} M samples, every one replayed; best of {SCALING_ROUNDS} rounds): {:.2} s on 1 core, {:.2} s on {}: speed-up {:.2}x (goal >= 1.8 on 2)",
        sim_seconds,
        samples as f64 / 1e6,
        times[0],
        times[1],
        cores(),
        times[0] / times[1]
    )?;
    Ok(())
}

/// Runs `f` with this thread, and every thread it starts, on one core (the first this
/// process may use), then restores the cores it had. Linux `sched_setaffinity`.
fn on_one_core<T>(f: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
    // SAFETY: cpu_set_t is plain data, zeroed is the empty set; the calls only read and
    // write the sets passed, for the calling thread (pid 0).
    unsafe {
        let mut old: libc::cpu_set_t = std::mem::zeroed();
        let size = std::mem::size_of::<libc::cpu_set_t>();
        if libc::sched_getaffinity(0, size, &mut old) != 0 {
            anyhow::bail!("sched_getaffinity: {}", std::io::Error::last_os_error());
        }
        let first = (0..libc::CPU_SETSIZE as usize)
            .find(|&c| libc::CPU_ISSET(c, &old))
            .context("this process may run on no core")?;
        let mut one: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(first, &mut one);
        if libc::sched_setaffinity(0, size, &one) != 0 {
            anyhow::bail!("sched_setaffinity: {}", std::io::Error::last_os_error());
        }
        let r = f();
        if libc::sched_setaffinity(0, size, &old) != 0 {
            anyhow::bail!(
                "sched_setaffinity (restoring): {}",
                std::io::Error::last_os_error()
            );
        }
        r
    }
}

/// Peak resident set size of this process, KiB (Linux `/proc/self/status` VmHWM).
pub fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}
