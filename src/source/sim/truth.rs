//! What really happened in a simulation ([`Truth`]): the settled physical displacements
//! at every command, the drawn model parameters and the dropped blocks, replayed from the
//! same plan and random streams as the samples ([`truth`]), for `simulate --truth` and
//! the accuracy tests.

use super::*;

/// What really happened at one command: the settled physical displacements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthPoint {
    /// The command.
    pub command_id: u64,
    /// Target, degrees.
    pub target_deg: f64,
    /// Approach direction.
    pub direction: Direction,
    /// Cycle.
    pub cycle: u32,
    /// Move start (the command's log time), ns.
    pub log_time_ns: u64,
    /// Knob released (end of the move), ns.
    pub move_end_ns: u64,
    /// `target_deg / 360 · pitch`, µm.
    pub commanded_input_um: f64,
    /// Settled input displacement (the nut), µm from the session's zero.
    pub input_um: f64,
    /// Settled platform x, µm.
    pub x_um: f64,
    /// Settled platform y, µm.
    pub y_um: f64,
    /// Settled platform z, µm.
    pub z_um: f64,
    /// The same, relative to the first command's (as a report's points are).
    pub relative: TruthRelative,
}

/// Settled displacements relative to the first command's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthRelative {
    /// Commanded input, µm.
    pub commanded_input_um: f64,
    /// Input, µm.
    pub input_um: f64,
    /// Platform x, µm.
    pub x_um: f64,
    /// Platform y, µm.
    pub y_um: f64,
    /// Platform z, µm.
    pub z_um: f64,
}

/// The twin's true parameters, after drawing the random ones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthParameters {
    /// The axis driven.
    pub axis: Axis,
    /// Its model.
    pub model: AxisModel,
    /// Nominal sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Actual sample rate of the device clock, Hz.
    pub true_sample_rate_hz: f64,
    /// Drift rate of each sensor, µm/s, by channel.
    pub drift_um_per_s: BTreeMap<u32, f64>,
    /// Samples per block.
    pub block_size: u32,
    /// The instrument errors each channel drew, by channel (absent when off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instrument_errors: Option<BTreeMap<u32, super::instruments::Drawn>>,
}

/// What the twin knows and an analysis must recover.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truth {
    /// Seed.
    pub seed: u64,
    /// The configuration that ran.
    pub config: SimConfig,
    /// Drawn parameters.
    pub parameters: TruthParameters,
    /// One entry per command.
    pub points: Vec<TruthPoint>,
    /// Samples per channel generated (including dropped ones).
    pub samples_per_channel: u64,
    /// Indices of reads that were dropped (gaps).
    pub dropped_blocks: Vec<u64>,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn truth(
    config: &SimConfig,
    plan: &Plan,
    model: &AxisModel,
    repeat: &[[f64; 3]],
    mut backlash: Backlash,
    fs_true: f64,
    total: u64,
    channels: &[ChannelModel],
) -> Truth {
    let started = config.session.started_ns;
    let pitch = config.session.pitch_um;
    let mut points: Vec<TruthPoint> = Vec::new();
    let mut seg = 0;
    for (i, c) in plan.commands.iter().enumerate() {
        // Replay the knob path through the backlash up to the end of this move.
        while seg < plan.segments.len() && plan.segments[seg].t1 <= c.t_end + 1e-12 {
            let s = plan.segments[seg];
            backlash.update(s.a_smooth);
            backlash.update(s.a1);
            seg += 1;
        }
        let nut = backlash.nut();
        let st = static_target(model, nut, &repeat[i]);
        let (x, y) = match config.program.axis {
            Axis::X => (st[0], st[1]),
            Axis::Y => (st[1], st[0]),
        };
        let commanded = c.command.commanded_input_um(pitch);
        let relative = match points.first() {
            None => TruthRelative {
                commanded_input_um: 0.0,
                input_um: 0.0,
                x_um: 0.0,
                y_um: 0.0,
                z_um: 0.0,
            },
            Some(f) => TruthRelative {
                commanded_input_um: commanded - f.commanded_input_um,
                input_um: nut - f.input_um,
                x_um: x - f.x_um,
                y_um: y - f.y_um,
                z_um: st[2] - f.z_um,
            },
        };
        points.push(TruthPoint {
            command_id: c.command.command_id,
            target_deg: c.command.target_deg,
            direction: c.command.direction,
            cycle: c.command.cycle,
            log_time_ns: started + secs_to_ns(c.t_start),
            move_end_ns: started + secs_to_ns(c.t_end),
            commanded_input_um: commanded,
            input_um: nut,
            x_um: x,
            y_um: y,
            z_um: st[2],
            relative,
        });
    }
    // Dropped reads are decided by their own stream, replayed here.
    let block_len = config.daq.block_len() as u64;
    let blocks = total.div_ceil(block_len);
    let mut drop_rng = {
        let mut r = ChaCha8Rng::seed_from_u64(config.seed);
        r.set_stream(stream::DROPS);
        r
    };
    let dropped_blocks = (0..blocks)
        .filter(|j| is_dropped(config, &mut drop_rng, *j))
        .collect();
    Truth {
        seed: config.seed,
        config: config.clone(),
        parameters: TruthParameters {
            axis: config.program.axis,
            model: model.clone(),
            sample_rate_hz: config.daq.sample_rate_hz,
            true_sample_rate_hz: fs_true,
            drift_um_per_s: channels.iter().map(|c| (c.index, c.drift)).collect(),
            block_size: block_len as u32,
            instrument_errors: (!config.instruments.is_off())
                .then(|| channels.iter().map(|c| (c.index, c.errors)).collect()),
        },
        points,
        samples_per_channel: total,
        dropped_blocks,
    }
}
