//! Simulation to a file: the twin ([`crate::source::sim`]) run as fast as the machine
//! allows into a recording through the recorder thread ([`crate::format::Recorder`]).
//! The work of `stagecal simulate`, shared by the benches and the tests.
//!
//! The recording is written whole or not at all: into a temporary file beside `out`
//! ([`crate::datadir::Staged`]), renamed over `out` once its footer is written. A
//! signal the command watches ([`crate::outcome::watch_signals`]) stops the run at the
//! next frame and removes the temporary file, and so does an error: `out` is then left
//! as it was. Why not keep a partial run, as `acquire` does: the twin runs as fast as
//! the machine allows and its seed gives the same run again, so a part of it is worth
//! nothing a rerun does not give, while a file at `out` that lacks most of its program
//! could pass for the run asked for (a script that checks the file exists, a previous
//! complete run replaced by a fragment).

use crate::format::recorder::RecordMsg;
use crate::format::{FormatError, Recorder, RecorderConfig};
use crate::model::Frame;
use crate::outcome::Interrupted;
use crate::source::sim::{ConfigError, SimConfig, Simulation};
use std::path::PathBuf;
use std::time::Instant;

/// Why `simulate` wrote no recording. Each variant keeps its cause as its `source()`,
/// so the command line finds it in the chain (its exit status, the signal to end by);
/// the variants that only pass a cause on print it as it is.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The twin's configuration cannot be run.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// The recording could not be written (or `out` cannot be one).
    #[error("{0}")]
    Recording(#[from] FormatError),
    /// A watched signal stopped the run; the temporary file is removed.
    #[error("{} was not written", out.display())]
    Interrupted {
        /// The recording asked for.
        out: PathBuf,
        /// The signal.
        #[source]
        signal: Interrupted,
    },
}

/// What one `simulate` run produced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimulateReport {
    /// Samples written (all channels).
    pub samples: u64,
    /// Channels.
    pub channels: usize,
    /// Simulated duration, s.
    pub sim_seconds: f64,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// File size, bytes.
    pub bytes: u64,
    /// Commands.
    pub commands: u64,
}

/// Runs the twin into a recording (the work of `simulate`, reusable by tests and benches).
pub fn simulate_to(
    config: SimConfig,
    out: &std::path::Path,
    progress: bool,
) -> Result<(SimulateReport, Simulation), SimulateError> {
    let start = Instant::now();
    let sim = Simulation::new(config)?;
    let total = sim.total_samples();
    let n_channels = sim.session().channels.len();
    let fs = sim.session().daq.sample_rate_hz;
    let truth_sim = Simulation::new(sim.config().clone())?;
    let name = out.display().to_string();
    let io = |source| FormatError::Io {
        path: name.clone(),
        source,
    };
    // What `out` may be (a new or regular file, written whole; a device or FIFO, in
    // place; a directory, block device or socket refused), settled before anything
    // opens it: opening a FIFO to look at it would wait for a reader.
    let staged = crate::datadir::Staged::new(out).map_err(io)?;
    // The target's writer lock, held until the rename: a recording another writer is
    // writing is refused (as `Recorder::create` refuses it) rather than renamed over.
    // Opened without blocking, should `out` have become a FIFO since.
    let open = || {
        use std::os::unix::fs::OpenOptionsExt;
        std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(out)
    };
    let _held = match (!staged.in_place()).then(open) {
        Some(Ok(f)) if f.metadata().is_ok_and(|m| m.is_file()) => {
            if !crate::datadir::try_lock_writer(&f).map_err(io)? {
                return Err(io(std::io::Error::new(
                    std::io::ErrorKind::WouldBlock,
                    "another writer holds this recording (its lock is taken); it is left as it is",
                ))
                .into());
            }
            Some(f)
        }
        _ => None,
    };
    // Errors name the file asked for, not its temporary name.
    let tmp_name = staged.path().display().to_string();
    let named = |e| as_target(e, &tmp_name, &name);
    let recorder = Recorder::create(staged.path(), RecorderConfig::default()).map_err(named)?;
    let bar = if progress {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} simulating [{bar:40}] {percent}% {pos}/{len} samples ({eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .tick_chars(crate::outcome::progress_chars().0)
        .progress_chars(crate::outcome::progress_chars().1),
    );
    let mut samples = 0u64;
    let mut commands = 0u64;
    for frame in sim {
        // Dropped on the way out, the recorder finishes the temporary file and then
        // `staged` removes it.
        if let Err(i) = crate::outcome::interrupted() {
            bar.finish_and_clear();
            return Err(SimulateError::Interrupted {
                out: out.to_path_buf(),
                signal: i,
            });
        }
        match &frame {
            Frame::Block { block, .. } => {
                samples += block.counts.len() as u64;
                if block.channel == 0 {
                    bar.set_position(block.first_sample + block.counts.len() as u64);
                }
            }
            Frame::Command { .. } => commands += 1,
            _ => {}
        }
        let Some(msg) = RecordMsg::from_frame(frame) else {
            continue;
        };
        if let Err(gone) = recorder.send(msg) {
            // The writer thread stopped on an error of its own: that error says why.
            bar.finish_and_clear();
            return Err(named(recorder.finish().err().unwrap_or(gone)).into());
        }
    }
    let summary = recorder.finish().map_err(named)?;
    staged.commit().map_err(io)?;
    bar.finish_and_clear();
    Ok((
        SimulateReport {
            samples,
            channels: n_channels,
            sim_seconds: total as f64 / fs,
            wall_seconds: start.elapsed().as_secs_f64(),
            bytes: summary.write.bytes,
            commands,
        },
        truth_sim,
    ))
}

/// `e` naming `target` where it names the temporary file `tmp`.
fn as_target(e: FormatError, tmp: &str, target: &str) -> FormatError {
    let name = |path: String| {
        if path == tmp {
            target.to_string()
        } else {
            path
        }
    };
    match e {
        FormatError::Io { path, source } => FormatError::Io {
            path: name(path),
            source,
        },
        FormatError::Write { path, source } => FormatError::Write {
            path: name(path),
            source,
        },
        FormatError::RecorderGone { path } => FormatError::RecorderGone { path: name(path) },
        e => e,
    }
}
