//! `bench replay`: the floor, the reader loop and the whole replay side by side, the
//! numpy peer, the peak RSS of a child replay, the nightly report on one core and on
//! all.

use super::*;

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

/// `stagecal bench replay`: replay against the floor, peak RSS, the nightly report on
/// one core and on all.
pub fn replay(
    seconds: f64,
    short_seconds: f64,
    files: usize,
    scaling_seconds: f64,
    dir: &Option<PathBuf>,
) -> anyhow::Result<()> {
    super::stop_cleanly_on_signals();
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
pub(super) fn on_one_core<T>(f: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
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
