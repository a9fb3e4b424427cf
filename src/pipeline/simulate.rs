//! Simulation to a file: the twin ([`crate::source::sim`]) run as fast as the machine
//! allows into a recording through the recorder thread ([`crate::format::Recorder`]).
//! The work of `stagecal simulate`, shared by the benches and the tests.

use crate::format::recorder::RecordMsg;
use crate::format::{Recorder, RecorderConfig};
use crate::model::Frame;
use crate::source::sim::{SimConfig, Simulation};
use std::time::Instant;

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
) -> anyhow::Result<(SimulateReport, Simulation)> {
    let start = Instant::now();
    let sim = Simulation::new(config)?;
    let total = sim.total_samples();
    let n_channels = sim.session().channels.len();
    let fs = sim.session().daq.sample_rate_hz;
    let truth_sim = Simulation::new(sim.config().clone())?;
    let recorder = Recorder::create(out, RecorderConfig::default())?;
    let bar = if progress {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} simulating [{bar:40}] {percent}% {pos}/{len} samples ({eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut samples = 0u64;
    let mut commands = 0u64;
    for frame in sim {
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
        recorder.send(msg)?;
    }
    let summary = recorder.finish()?;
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
