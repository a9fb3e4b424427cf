//! `stagecal bench`: the performance figures of the issues, printed. Nothing here is
//! asserted; the figures go into the issues' notes.
//!
//! - `bench simulate`: the twin plus the recorder at 102.4 kS/s × 5 channels (the
//!   `throughput` preset): samples per second of the whole run, ratio to real time,
//!   bytes per sample on disk.
//! - `bench replay`: a generated recording (10 minutes at 102.4 kS/s × 5 channels by
//!   default) replayed end to end (read, decompress, decode, scale, align, analyze)
//!   next to the bare loop that only reads, decompresses and decodes it into counts,
//!   both on one thread in this process; then the peak RSS of a `stagecal replay`
//!   child process on that recording and on a 10-second one; then several recordings
//!   replayed on one worker thread and on two.

use crate::align::CaptureConfig;
use crate::format::FrameReader;
use crate::model::Frame;
use crate::source::sim::SimConfig;
use anyhow::Context;
use std::path::{Path, PathBuf};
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
    /// Replay throughput against the bare decode loop, peak RSS, and 2-core scaling.
    Replay {
        /// Length of the big recording, s (600 = 10 minutes, about 300 M samples).
        #[arg(long, default_value_t = 600.0)]
        seconds: f64,
        /// Length of the small recording for the memory comparison, s.
        #[arg(long, default_value_t = 10.0)]
        short_seconds: f64,
        /// Recordings replayed at once for the scaling figure.
        #[arg(long, default_value_t = 4)]
        files: usize,
        /// Length of each of those, s.
        #[arg(long, default_value_t = 60.0)]
        scaling_seconds: f64,
        /// Where to write the recordings (default: a temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
}

/// A throughput-preset configuration lasting about `seconds`.
pub fn throughput_config(seconds: f64, seed: u64) -> anyhow::Result<SimConfig> {
    let mut c = SimConfig::preset("throughput")?;
    c.seed = seed;
    let n = c.program.sweep.count as f64;
    // Each command: a move of ~0.1 s + 20°/60 °/s, then the hold.
    let per = (seconds - c.operator.lead_s) / n;
    c.operator.hold_s = (per - 0.44).max(0.5);
    c.validate()?;
    Ok(c)
}

fn workdir(dir: &Option<PathBuf>) -> anyhow::Result<(PathBuf, Option<tempfile::TempDir>)> {
    match dir {
        Some(d) => {
            std::fs::create_dir_all(d)?;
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

fn generate(path: &Path, seconds: f64, seed: u64) -> anyhow::Result<crate::cli::SimulateReport> {
    let (r, _) = crate::cli::simulate_to(throughput_config(seconds, seed)?, path, false)?;
    Ok(r)
}

/// Runs a bench subcommand.
pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Simulate { seconds, dir } => {
            let (dir, _guard) = workdir(dir)?;
            let path = dir.join("bench-simulate.mcap");
            let r = generate(&path, *seconds, 1)?;
            println!(
                "bench simulate: preset throughput (102.4 kS/s x 5 channels), {:.1} s simulated",
                r.sim_seconds
            );
            println!(
                "  {} samples in {:.2} s wall: {:.2} M samples/s ({:.1}x real time)",
                r.samples,
                r.wall_seconds,
                r.samples as f64 / r.wall_seconds / 1e6,
                r.sim_seconds / r.wall_seconds
            );
            println!(
                "  {} bytes on disk: {:.3} bytes/sample (raw counts, zstd)",
                r.bytes,
                r.bytes as f64 / r.samples as f64
            );
            println!("  cores: the twin on one thread, the recorder and zstd on the others ({} available)", cores());
            Ok(())
        }
        BenchCommand::Replay {
            seconds,
            short_seconds,
            files,
            scaling_seconds,
            dir,
        } => bench_replay(*seconds, *short_seconds, *files, *scaling_seconds, dir),
    }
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
    println!("bench replay: generating {seconds:.0} s at 102.4 kS/s x 5 channels ...");
    let g = generate(&big, seconds, 7)?;
    println!(
        "  {} samples, {} bytes ({:.3} bytes/sample), generated in {:.1} s",
        g.samples,
        g.bytes,
        g.bytes as f64 / g.samples as f64,
        g.wall_seconds
    );
    // Warm the page cache so both loops read from memory, not disk.
    let _ = bare_loop(&big)?;
    let t = Instant::now();
    let (samples, _) = bare_loop(&big)?;
    let bare = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let run = crate::pipeline::replay::replay_file(&big, &CaptureConfig::default(), &|_| {})?;
    let full = t.elapsed().as_secs_f64();
    println!(
        "  bare loop (read + decompress + decode into counts), 1 thread: {bare:.2} s = {:.1} M samples/s",
        samples as f64 / bare / 1e6
    );
    println!(
        "  replay (read + decompress + decode + scale + align + analyze), 1 thread: {full:.2} s = {:.1} M samples/s, {} points",
        samples as f64 / full / 1e6,
        run.points.len()
    );
    println!(
        "  replay / bare loop time ratio: {:.3} (goal <= 1.5)",
        full / bare
    );
    let small = dir.join("bench-replay-short.mcap");
    generate(&small, short_seconds, 8)?;
    let rss_big = child_peak_rss(&big)?;
    let rss_small = child_peak_rss(&small)?;
    println!(
        "  peak RSS of `stagecal replay`: {:.1} MiB ({seconds:.0} s recording) vs {:.1} MiB ({short_seconds:.0} s): difference {:.1} MiB (goal <= 32)",
        rss_big as f64 / 1024.0,
        rss_small as f64 / 1024.0,
        (rss_big as f64 - rss_small as f64) / 1024.0
    );
    let mut paths = Vec::new();
    for i in 0..files {
        let p = dir.join(format!("bench-replay-scale-{i}.mcap"));
        generate(&p, scaling_seconds, 20 + i as u64)?;
        paths.push(p);
    }
    let mut times = Vec::new();
    for threads in [1usize, 2] {
        let t = Instant::now();
        crate::pipeline::replay::replay(&paths, &CaptureConfig::default(), threads, &|_| {})?;
        times.push(t.elapsed().as_secs_f64());
    }
    println!(
        "  {files} recordings of {scaling_seconds:.0} s: {:.2} s on 1 worker thread, {:.2} s on 2: speed-up {:.2}x ({} cores)",
        times[0],
        times[1],
        times[0] / times[1],
        cores()
    );
    Ok(())
}

/// Peak resident set size of this process, KiB (Linux `/proc/self/status` VmHWM).
pub fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}
