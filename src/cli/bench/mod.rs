//! `stagecal bench`: the performance figures of the issues, printed. Nothing here is
//! asserted; the figures go into the issues' notes. A shell of the command line only
//! (a child `stagecal serve`, generated recordings, the figures on stdout), so it lives
//! in `cli` and ends its errors there.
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
//! - `bench fleet` (`fleet.rs`): the writes one PostgreSQL central store takes from K
//!   stations at once, and the drain of one station's outbox after an outage.
//! - `bench coverage` (`coverage.rs`): how often the ratio's regression CI and GUM
//!   expanded interval contain the twin's true ratio over N seeds, with and without
//!   the twin's instrument errors.

mod command;
mod coverage;
mod daemon;
mod fleet;
mod floor;
mod http;
mod replay;
mod soak;

pub use command::{run, BenchCommand};
pub use floor::{floor, packed_counts, FloorCount};

pub use daemon::daemon;
use daemon::{scratch, start_daemon};
pub use http::{cpu_seconds, http, http_load, HttpLoad};
pub use replay::bare_loop;
pub use replay::replay;

use crate::align::CaptureConfig;
use crate::format::FrameReader;
use crate::model::Frame;
use crate::source::sim::SimConfig;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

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
            // A directory that cannot be made is the user's --dir (exit 2). Only the
            // last component is made: a mistyped parent is said, not created.
            let made = match std::fs::create_dir(d) {
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && d.is_dir() => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    Err(std::io::Error::other("is not a directory"))
                }
                r => r,
            };
            made.map_err(|e| crate::outcome::Unusable::new(format!("--dir {}", d.display()), e))?;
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

/// Whether a bench stops cleanly on a signal.
///
/// Those that write recordings or run a daemon stop cleanly on SIGHUP, SIGINT and
/// SIGTERM ([`crate::outcome::watch_signals`]): a recording being generated is removed
/// (`simulate_to`), a child daemon is stopped with SIGTERM, which finalizes its
/// sessions' recordings ([`Child`]'s drop), and the scratch directories go. The steps
/// look at the signal between them (a step in progress, such as the HTTP load or a
/// child replay, runs to its end first). `bench coverage` writes nothing and keeps the
/// default: a signal ends it at once.
fn stop_cleanly_on_signals() {
    crate::outcome::watch_signals();
}

/// `stagecal bench simulate`: twin + recorder throughput for `seconds` of the
/// `throughput` preset, written under `dir` (default: a temporary directory).
pub fn simulate(seconds: f64, dir: &Option<PathBuf>) -> anyhow::Result<()> {
    stop_cleanly_on_signals();
    let (dir, _guard) = workdir(dir)?;
    let path = dir.join("bench-simulate.mcap");
    let r = generate(&path, seconds, 1)?;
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
    crate::outln!(
        "  cores: the twin on one thread, the recorder and zstd on the others ({} available)",
        cores()
    )?;
    Ok(())
}

/// `stagecal bench soak`: a long full-rate session under pollers and viewers.
pub fn soak(minutes: f64, viewers: usize) -> anyhow::Result<()> {
    stop_cleanly_on_signals();
    soak::run(minutes, viewers)
}

/// `stagecal bench coverage`: the intervals' coverage of the twin's true ratio.
pub fn coverage(runs: u64, preset: &str, sample_rate: f64) -> anyhow::Result<()> {
    coverage::run(runs, preset, sample_rate)
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Peak resident set size of this process, KiB (Linux `/proc/self/status` VmHWM).
pub fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}
