//! Replay: recording → reader → aligner → analysis → run report, streaming with flat
//! memory. Several recordings run in parallel, one per worker thread
//! ([`replay_each`], which `replay` and the nightly collector share).
//!
//! The workers are a scoped pool of plain threads taking the next file from an atomic
//! index, not rayon: a task is a whole recording (few and coarse, nothing to split or
//! steal), and it blocks, on file I/O and on its own decoder thread through a bounded
//! channel, which rayon's pool is not meant for (a blocked worker is a lost core to
//! its work stealing); `--threads` is per call, which with rayon means building a
//! pool per call anyway; and the results keep the files' order by writing each into
//! its own slot, with no new dependency in the daemon's tree.

use crate::align::{CaptureConfig, PendingFit};
use crate::format::{FormatError, FrameReader};
use crate::model::Frame;
use crate::report::{Report, RunReport};
use crate::run::{Fed, NoSession, RunCore};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Replays one recording. `progress` is told the bytes read so far, now and then.
///
/// A truncated or damaged file gives a run from what was read, with a warning; a
/// malformed message is skipped with a warning; a file that cannot be used at all (not
/// MCAP, no `/session`, a wrong schema) is an error.
pub fn replay_file(
    path: &Path,
    capture: &CaptureConfig,
    progress: &dyn Fn(u64),
) -> Result<RunReport, FormatError> {
    let reader = FrameReader::open(path)?;
    let name = path.display().to_string();
    // What `info` calls the file's problem is the run's warning too (exit 3, not 0).
    let damage = reader.summary_damage().map(|why| {
        format!("its summary section is damaged: {why}; the data section was read in file order")
    });
    // Decoding (the messages in log-time order, protobuf, the reader's checks) runs on
    // its own thread, reading and decompressing chunks on the reader's workers
    // (`format::decode_workers`), alignment and analysis on this one, the ring-down
    // fits on another (`align_frames`): the parts overlap on all cores. The channel is
    // bounded (64 frames, ~2.5 MiB of samples at 102.4 kS/s): the reader waits for
    // the aligner, never the other way round, and memory stays flat.
    let (tx, rx) = flume::bounded::<(Result<Frame, FormatError>, u64)>(64);
    let decoder = std::thread::Builder::new()
        .name("stagecal-decode".into())
        .spawn(move || {
            let mut reader = reader;
            while let Some(item) = reader.next() {
                let bytes = reader.bytes_read();
                if tx.send((item, bytes)).is_err() {
                    break;
                }
            }
        })
        .map_err(|source| FormatError::Io {
            path: name.clone(),
            source,
        })?;
    let result = align_frames(&name, capture, rx.into_iter(), progress, damage);
    // The decoder ends when the channel closes (the receiver is gone) or at the end.
    let _ = decoder.join();
    result
}

fn align_frames(
    name: &str,
    capture: &CaptureConfig,
    frames: impl Iterator<Item = (Result<Frame, FormatError>, u64)>,
    progress: &dyn Fn(u64),
    warning: Option<String>,
) -> Result<RunReport, FormatError> {
    // The ring-down fits (the dynamics, a sixth of a full-rate replay's work) run on a
    // thread of their own while the aligner goes on: the core hands each point's
    // ring-down over as it captures the point, and the fits are put back in the points
    // at the end. The same function of the same samples as fitting in the aligner. The
    // channel is bounded (8 ring-downs, 2 MiB at 102.4 kS/s and 0.3 s): the aligner
    // waits for the fits, never the other way round.
    let (tx, rx) = flume::bounded::<(usize, PendingFit)>(8);
    std::thread::scope(|s| {
        let fitter = s.spawn(move || {
            rx.into_iter()
                .map(|(i, p)| (i, p.fit()))
                .collect::<Vec<_>>()
        });
        let core = feed(name, capture, frames, progress, &tx, warning);
        drop(tx);
        let fits = fitter.join().unwrap_or_default();
        let mut core = core?;
        for (i, fit) in fits {
            core.set_ringdown(i, fit);
        }
        core.into_report().map_err(|e| FormatError::Session {
            path: name.to_string(),
            detail: e.to_string(),
        })
    })
}

/// Feeds a recording's frames to the core: the reader's errors are the replay's
/// (a malformed message is skipped, a truncated file ends the run where it ends).
fn feed(
    name: &str,
    capture: &CaptureConfig,
    frames: impl Iterator<Item = (Result<Frame, FormatError>, u64)>,
    progress: &dyn Fn(u64),
    fits: &flume::Sender<(usize, PendingFit)>,
    warning: Option<String>,
) -> Result<RunCore, FormatError> {
    let mut core = RunCore::new(name, capture).defer_ringdown();
    if let Some(w) = warning {
        core.warn(w);
    }
    let hand_over = |fed: Vec<Fed>| {
        for f in fed {
            if let Fed::Ringdown { index, pending } = f {
                // Only fails when the fitter is gone (it panicked): no fit.
                let _ = fits.send((index, pending));
            }
        }
    };
    let mut n = 0u64;
    let mut bytes = 0;
    for (item, b) in frames {
        n += 1;
        bytes = b;
        if n.is_multiple_of(256) {
            progress(bytes);
            // A signal the command watches ends the replay here: its caller discards it.
            if let Err(source) = crate::outcome::interrupted() {
                return Err(FormatError::Interrupted {
                    path: name.to_string(),
                    source,
                });
            }
        }
        match item {
            Ok(frame) => hand_over(core.push(&frame)),
            Err(e) if e.is_message_error() => {
                core.warn(format!("skipped a malformed message: {e}"))
            }
            Err(e) if e.is_summary_damage() => core.warn(e.to_string()),
            Err(e) if e.is_partial() && core.session().is_some() => {
                core.truncated(e.to_string());
                break;
            }
            Err(e) => return Err(e),
        }
    }
    progress(bytes);
    if core.session().is_none() {
        return Err(FormatError::Session {
            path: name.to_string(),
            detail: NoSession.to_string(),
        });
    }
    hand_over(core.finish_alignment());
    Ok(core)
}

/// Replays each of `paths` on up to `threads` worker threads (0: one per core): the
/// results in the order of `paths`. `progress` is told the bytes read of all the files
/// so far, now and then.
pub fn replay_each<P: AsRef<Path> + Sync>(
    paths: &[P],
    capture: &CaptureConfig,
    threads: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<Result<RunReport, FormatError>> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
    .min(paths.len().max(1));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<RunReport, FormatError>>>> =
        Mutex::new((0..paths.len()).map(|_| None).collect());
    let done_bytes = AtomicU64::new(0);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(path) = paths.get(i) else { break };
                if let Err(source) = crate::outcome::interrupted() {
                    // The files left are not begun after a signal.
                    crate::sync::lock(&results, "replay results")[i] =
                        Some(Err(FormatError::Interrupted {
                            path: path.as_ref().display().to_string(),
                            source,
                        }));
                    continue;
                }
                let base = AtomicU64::new(0);
                let r = replay_file(path.as_ref(), capture, &|b| {
                    let prev = base.swap(b, Ordering::Relaxed);
                    let total = done_bytes.fetch_add(b.saturating_sub(prev), Ordering::Relaxed)
                        + b.saturating_sub(prev);
                    progress(total);
                });
                crate::sync::lock(&results, "replay results")[i] = Some(r);
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .flatten()
        .collect()
}

/// Replays several recordings on up to `threads` worker threads (0: one per core) and
/// assembles the report in the order given. Files that cannot be used become
/// report-level warnings; the error is returned only when none could be used.
pub fn replay(
    paths: &[PathBuf],
    capture: &CaptureConfig,
    threads: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Report, FormatError> {
    let results = replay_each(paths, capture, threads, progress);
    let mut runs = Vec::new();
    let mut warnings = Vec::new();
    let mut first_err = None;
    for r in results {
        match r {
            Ok(run) => runs.push(run),
            Err(e) => {
                warnings.push(format!("not used: {e}"));
                first_err.get_or_insert(e);
            }
        }
    }
    if runs.is_empty() {
        if let Some(e) = first_err {
            return Err(e);
        }
    }
    Ok(crate::run::assemble(runs, warnings, false))
}
