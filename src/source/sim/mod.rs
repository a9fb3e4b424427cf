//! The twin: a deterministic simulation of the paper's set-up, producing the frames a
//! real NI USB-4432 session would record. Every part is a named model with its
//! parameters in [`SimConfig`]:
//!
//! - **screw and operator** ([`plan`]): timed commands, minimum-jerk moves, reading
//!   error on the knob, overrun before reversals, stick-slip release, backlash;
//! - **stage statics** ([`AxisModel`]): reduction ratio, a parabolic bow,
//!   cross-coupling into the other axis and z, point-to-point repeatability;
//! - **stage dynamics**: one second-order mode per axis (501 Hz for x, 709 Hz for y,
//!   ζ = 0.03 by default), discretized exactly (zero-order hold), so steps ring and settle;
//! - **sensors** (ECL202): stand-off, white noise, a slow linear offset drift per
//!   sensor, saturation past the range ends;
//! - **instrument errors** ([`instruments`], off by default): per-run sensitivity,
//!   nonlinearity, gain, offset and alignment errors of each channel;
//! - **DAQ** (USB-4432): 24-bit codes over ±40 V, a sample clock off nominal by
//!   `clock_ppm`, blocks delivered with latency and exponential jitter (the block's
//!   `log_time`), dropped reads (gaps) and injected over-range bursts.
//!
//! [`Simulation`] is an iterator of [`Frame`]s in log-time order; [`Simulation::truth`]
//! tells what really happened, for tests.

/// The twin's DAQ serial, written to `session.daq.serial`.
pub const DAQ_SERIAL: &str = "SIM-4432-0001";

pub mod bounds;
pub mod config;
pub mod instruments;
pub mod plan;
mod preset;
mod truth;
mod validate;

pub use config::{AxisModel, ConfigError, SimConfig, PRESETS, VOLTS_PER_COUNT};

use crate::model::{
    Axis, ChannelInfo, DaqInfo, Direction, Frame, PlannedProgram, ProgramInfo, Role, SampleBlock,
    ScrewCommand, ScrewInfo, Session, StageInfo, SESSION_FORMAT,
};
use plan::{Backlash, Plan};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;
use std::collections::BTreeMap;
pub use truth::{Truth, TruthParameters, TruthPoint, TruthRelative};

/// Random streams, one per model, so changing one part does not reshuffle the others.
mod stream {
    pub const OPERATOR: u64 = 1;
    pub const REPEAT: u64 = 2;
    pub const DRIFT: u64 = 3;
    pub const JITTER: u64 = 4;
    pub const DROPS: u64 = 5;
    pub const INSTRUMENTS: u64 = 6;
    pub const NOISE_BASE: u64 = 16;
}

/// Exact zero-order-hold discretization of x'' + 2ζω x' + ω² x = ω² s.
#[derive(Debug, Clone, Copy)]
struct Mode {
    phi: [[f64; 2]; 2],
}

impl Mode {
    fn new(f_hz: f64, zeta: f64, dt: f64) -> Mode {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let sigma = zeta * w;
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let e = (-sigma * dt).exp();
        let (s, c) = (wd * dt).sin_cos();
        Mode {
            phi: [
                [e * (c + sigma / wd * s), e * s / wd],
                [-e * w * w / wd * s, e * (c - sigma / wd * s)],
            ],
        }
    }

    /// Advances state (x, v) by one sample with the input held at `s`: equilibrium is
    /// x = s, so x' − s = Φ (x − s).
    #[inline]
    fn step(&self, state: &mut [f64; 2], s: f64) {
        let dx = state[0] - s;
        let dv = state[1];
        state[0] = s + self.phi[0][0] * dx + self.phi[0][1] * dv;
        state[1] = self.phi[1][0] * dx + self.phi[1][1] * dv;
    }
}

struct ChannelModel {
    index: u32,
    role: Role,
    standoff: f64,
    drift: f64,
    noise: ChaCha8Rng,
    /// Its instrument errors (none unless `[instruments]` is enabled).
    errors: instruments::Drawn,
    /// Over-range bursts, sample index ranges.
    bursts: Vec<(u64, u64)>,
}

/// `session.program.planned` of a plan: its commands, the span of their commanded
/// inputs and the acquisition's length in nominal sample time (`total` samples at
/// `fs`, which is what a replay measures of a whole recording). `None` for a plan
/// without commands.
fn planned_program(plan: &Plan, pitch_um: f64, total: u64, fs: f64) -> Option<PlannedProgram> {
    let inputs: Vec<f64> = plan
        .commands
        .iter()
        .map(|c| c.command.commanded_input_um(pitch_um))
        .collect();
    let from = inputs.iter().copied().reduce(f64::min)?;
    let to = inputs.iter().copied().reduce(f64::max)?;
    Some(PlannedProgram {
        commands: inputs.len() as u64,
        input_from_um: from,
        input_to_um: to,
        duration_s: total as f64 / fs,
    })
}

/// The twin, as an iterator of frames in log-time order.
pub struct Simulation {
    config: SimConfig,
    session: Session,
    plan: Plan,
    truth: Truth,
    channels: Vec<ChannelModel>,
    model: AxisModel,
    mode: Mode,
    backlash: Backlash,
    /// State of the mode for the three platform roles (axis under test, other, z).
    states: [[f64; 3]; 2],
    repeat: Vec<[f64; 3]>,
    jitter_rng: ChaCha8Rng,
    drop_rng: ChaCha8Rng,
    fs_true: f64,
    block: u64,
    block_len: u64,
    total: u64,
    seg_cursor: usize,
    cmd_cursor: usize,
    rep_cursor: usize,
    emitted_commands: usize,
    session_sent: bool,
    last_arrival: u64,
    queue: std::collections::VecDeque<Frame>,
    scratch: Vec<Vec<i32>>,
    /// For commands posted while running (interactive sessions).
    operator: plan::Operator,
    operator_rng: ChaCha8Rng,
    repeat_rng: ChaCha8Rng,
}

impl Simulation {
    /// Prepares a run of `config` (validated first).
    pub fn new(config: SimConfig) -> Result<Simulation, ConfigError> {
        config.validate()?;
        let seed = config.seed;
        let rng = |s: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(s);
            r
        };
        let mut operator_rng = rng(stream::OPERATOR);
        let plan = plan::plan(&config, &mut operator_rng);
        bounds::check_duration(plan.duration_s, plan.commands.len())?;
        let model = config.stage.axis(config.program.axis).clone();
        let fs = config.daq.sample_rate_hz;
        let fs_true = fs * (1.0 + config.daq.clock_ppm * 1e-6);
        let total = (plan.duration_s * fs_true).ceil() as u64;
        let s = &config.sensors;
        let mut drift_rng = rng(stream::DRIFT);
        let drawn = config.instruments.draw(seed, config.daq.channels.len());
        let mut channels = Vec::new();
        for (i, role) in config.daq.channels.iter().enumerate() {
            let standoff = match role {
                Role::Input => s.standoff_input_um,
                _ => s.standoff_platform_um,
            };
            let drift = drift_rng.sample::<f64, _>(StandardNormal) * s.drift_sd_um_per_s;
            let bursts = config
                .daq
                .over_range
                .iter()
                .filter(|o| o.role == *role)
                .map(|o| {
                    (
                        (o.at_s * fs_true) as u64,
                        ((o.at_s + o.duration_s) * fs_true).ceil() as u64,
                    )
                })
                .collect();
            channels.push(ChannelModel {
                index: i as u32,
                role: *role,
                standoff,
                drift,
                noise: rng(stream::NOISE_BASE + i as u64),
                errors: drawn[i],
                bursts,
            });
        }
        // Repeatability: one draw per command, scaled by the size of its final approach.
        let mut rep_rng = rng(stream::REPEAT);
        let repeat: Vec<[f64; 3]> = plan
            .commands
            .iter()
            .map(|c| repeat_draw(&model, c.move_um, &mut rep_rng))
            .collect();
        let started = config.session.started_ns;
        let session_id = if config.session.session_id.is_empty() {
            crate::model::session_id(started, &config.program.name)
        } else {
            config.session.session_id.clone()
        };
        let session = Session {
            format: SESSION_FORMAT.into(),
            session_id,
            started_ns: started,
            stage: Some(StageInfo {
                id: config.session.stage_id.clone(),
            }),
            axis: config.program.axis,
            program: Some(ProgramInfo {
                name: config.program.name.clone(),
                planned: planned_program(&plan, config.session.pitch_um, total, fs),
            }),
            screw: ScrewInfo {
                pitch_um: config.session.pitch_um,
            },
            daq: DaqInfo {
                model: Some("NI USB-4432".into()),
                serial: Some(DAQ_SERIAL.into()),
                simulated: Some(true),
                sample_rate_hz: fs,
                volts_per_count: VOLTS_PER_COUNT,
            },
            channels: channels
                .iter()
                .map(|c| ChannelInfo {
                    channel: c.index,
                    role: c.role,
                    sensor: Some("ECL202".into()),
                    sensor_serial: config.session.sensor_serials.get(&c.role).cloned(),
                    um_per_volt: s.um_per_volt,
                    offset_um: s.offset_um,
                    range_um: s.range_um,
                })
                .collect(),
            operator: config.session.operator.clone(),
            notes: config.session.notes.clone(),
        };
        let config_for_operator = config.clone();
        let backlash = Backlash::new(
            config.operator.backlash_deg * config.session.pitch_um / 360.0,
            0.0,
        );
        let truth = truth::truth(
            &config, &plan, &model, &repeat, backlash, fs_true, total, &channels,
        );
        let mode = Mode::new(model.natural_hz, model.damping, 1.0 / fs_true);
        let block_len = config.daq.block_len() as u64;
        // Start the platform at rest at its static position for the initial input.
        let initial = static_target(&model, backlash.nut(), &[0.0; 3]);
        let n = channels.len();
        Ok(Simulation {
            jitter_rng: rng(stream::JITTER),
            drop_rng: rng(stream::DROPS),
            states: [[initial[0], initial[1], initial[2]], [0.0; 3]],
            config,
            session,
            plan,
            truth,
            channels,
            model,
            mode,
            backlash,
            repeat,
            fs_true,
            block: 0,
            block_len,
            total,
            seg_cursor: 0,
            cmd_cursor: 0,
            rep_cursor: 0,
            emitted_commands: 0,
            session_sent: false,
            last_arrival: 0,
            queue: Default::default(),
            scratch: vec![Vec::new(); n],
            operator: plan::Operator::new(&config_for_operator),
            operator_rng,
            repeat_rng: rep_rng,
        })
    }

    /// An interactive run: nothing moves until [`Simulation::push_command`]; the
    /// acquisition runs until the caller stops pulling frames.
    ///
    /// Its header's `program.planned` is the plan its operator follows: one upward
    /// pass over the program's targets (the preset's sweep, or `targets_um`), the
    /// plan the console guides by, with that pass's duration at the twin operator's
    /// pace. So a stop after 4 of 32 steps is a partial run, as for a program.
    pub fn interactive(mut config: SimConfig) -> Result<Simulation, ConfigError> {
        let mut pass = config.clone();
        pass.program.cycles = 1;
        pass.program.bidirectional = false;
        let planned = Simulation::new(pass)?
            .session
            .program
            .and_then(|p| p.planned);
        config.program.targets_um.clear();
        config.program.sweep.count = 1;
        config.program.cycles = 1;
        config.program.bidirectional = false;
        let mut sim = Simulation::new(config)?;
        sim.plan.commands.clear();
        sim.plan.segments.clear();
        sim.repeat.clear();
        sim.truth.points.clear();
        sim.total = u64::MAX;
        // The commands come as they are posted; the plan is the pass they follow.
        if let Some(p) = sim.session.program.as_mut() {
            p.planned = planned;
        }
        sim.operator = plan::Operator::new(&sim.config);
        Ok(sim)
    }

    /// Posts a command (interactive sessions): the operator starts turning the knob
    /// as soon as the samples generated so far end. Returns the command and its log
    /// time; the frame itself comes out of the iterator in log-time order.
    pub fn push_command(&mut self, target_deg: f64, direction: Direction) -> (u64, ScrewCommand) {
        let started = self.session.started_ns;
        let generated_s = self.generated() as f64 / self.fs_true;
        let arrived_s = self.last_arrival.saturating_sub(started) as f64 * 1e-9;
        let target_um = target_deg / 360.0 * self.config.session.pitch_um;
        let mut planned = self.operator.command(
            target_um,
            direction,
            0,
            generated_s.max(arrived_s),
            &mut self.operator_rng,
            &mut self.plan.segments,
        );
        // The command is recorded and echoed as posted: the operator plans in µm, and
        // `target_um * 360 / pitch` is not always the angle given (120° would come
        // back as 119.99999999999999°).
        planned.command.target_deg = target_deg;
        self.repeat.push(repeat_draw(
            &self.model,
            planned.move_um,
            &mut self.repeat_rng,
        ));
        let out = (
            started + secs_to_ns(planned.t_start),
            planned.command.clone(),
        );
        self.plan.commands.push(planned);
        out
    }

    /// True for an interactive run ([`Simulation::interactive`]): it has no end of
    /// its own; a stop ends it.
    pub fn is_interactive(&self) -> bool {
        self.total == u64::MAX
    }

    /// The session header this run records.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// What really happened (known before the run: the twin is deterministic).
    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Samples per channel the run produces (including dropped reads).
    pub fn total_samples(&self) -> u64 {
        self.total
    }

    /// Samples generated so far per channel.
    pub fn generated(&self) -> u64 {
        (self.block * self.block_len).min(self.total)
    }

    /// The planned commands with their timing (for live pacing).
    pub fn commands(&self) -> impl Iterator<Item = (u64, &ScrewCommand)> {
        let started = self.session.started_ns;
        self.plan
            .commands
            .iter()
            .map(move |c| (started + secs_to_ns(c.t_start), &c.command))
    }

    fn knob_at(&mut self, t: f64) -> f64 {
        let segs = &self.plan.segments;
        while self.seg_cursor + 1 < segs.len() && segs[self.seg_cursor + 1].t0 <= t {
            self.seg_cursor += 1;
        }
        match segs.get(self.seg_cursor) {
            Some(s) if s.t0 <= t => s.at(t),
            _ => 0.0,
        }
    }

    /// Generates one read: every channel's next block. Returns the arrival time.
    fn generate_block(&mut self) -> (u64, u64, u64) {
        let first = self.block * self.block_len;
        let last = (first + self.block_len).min(self.total);
        let n = (last - first) as usize;
        for buf in &mut self.scratch {
            buf.clear();
            buf.reserve(n);
        }
        let s = &self.config.sensors;
        let inv_vpc = 1.0 / VOLTS_PER_COUNT;
        let inv_upv = 1.0 / s.um_per_volt;
        let (lo_v, hi_v) = (-s.clip_v, s.clip_v);
        let over_um = s.offset_um + s.range_um / 2.0 + 0.05 * s.range_um;
        let (offset_um, noise_um) = (s.offset_um, s.noise_um);
        let (range_um, upv) = (s.range_um, s.um_per_volt);
        let with_errors = !self.config.instruments.is_off();
        for k in first..last {
            let t = k as f64 / self.fs_true;
            let knob = self.knob_at(t);
            let nut = self.backlash.update(knob);
            // The repeatability draw of a command applies once its knob is released.
            let cmds = &self.plan.commands;
            while self.rep_cursor < cmds.len() && cmds[self.rep_cursor].t_end <= t {
                self.rep_cursor += 1;
            }
            let rep = if self.rep_cursor == 0 {
                [0.0; 3]
            } else {
                self.repeat[self.rep_cursor - 1]
            };
            let target = static_target(&self.model, nut, &rep);
            for (j, tj) in target.iter().enumerate() {
                let mut st = [self.states[0][j], self.states[1][j]];
                self.mode.step(&mut st, *tj);
                self.states[0][j] = st[0];
                self.states[1][j] = st[1];
            }
            let (aut, other, z) = (self.states[0][0], self.states[0][1], self.states[0][2]);
            let (xv, yv) = match self.config.program.axis {
                Axis::X => (aut, other),
                Axis::Y => (other, aut),
            };
            for (c, buf) in self.channels.iter_mut().zip(self.scratch.iter_mut()) {
                let disp = match c.role {
                    Role::Input => nut,
                    Role::X => xv,
                    Role::Y => yv,
                    Role::Z => z,
                    Role::Aux => 0.0,
                };
                let noise: f64 = c.noise.sample(StandardNormal);
                let disp = if with_errors {
                    disp * c.errors.cos()
                } else {
                    disp
                };
                let mut reading = c.standoff + disp + c.drift * t + noise * noise_um;
                if c.bursts.iter().any(|(a, b)| (*a..*b).contains(&k)) {
                    reading = over_um;
                }
                let volts = if with_errors {
                    c.errors.volts(reading, offset_um, range_um, upv)
                } else {
                    (reading - offset_um) * inv_upv
                };
                let volts = volts.clamp(lo_v, hi_v);
                let code = (volts * inv_vpc).round().clamp(-8_388_608.0, 8_388_607.0) as i32;
                buf.push(code);
            }
        }
        let d = &self.config.daq;
        let t_last = (last.saturating_sub(1)) as f64 / self.fs_true;
        let jitter = if d.jitter_ms > 0.0 {
            let u: f64 = self.jitter_rng.random();
            (-(1.0 - u).ln() * d.jitter_ms).min(d.jitter_max_ms)
        } else {
            0.0
        };
        let arrival = self.session.started_ns + secs_to_ns(t_last + (d.latency_ms + jitter) * 1e-3);
        let arrival = arrival.max(self.last_arrival);
        self.last_arrival = arrival;
        (arrival, first, last)
    }
}

/// One command's repeatability draw (axis under test, other axis, z), scaled by the
/// size of its final approach.
fn repeat_draw(model: &AxisModel, move_um: f64, rng: &mut ChaCha8Rng) -> [f64; 3] {
    let scale = (move_um / model.repeat_full_move_um).min(1.0);
    let mut d = [0.0; 3];
    for (k, sd) in [
        model.repeat_sd_um,
        model.repeat_other_sd_um,
        model.repeat_z_sd_um,
    ]
    .into_iter()
    .enumerate()
    {
        d[k] = rng.sample::<f64, _>(StandardNormal) * sd * scale;
    }
    d
}

fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round().max(0.0) as u64
}

/// Static displacement of the platform (axis under test, other axis, z) for a nut
/// position and a repeatability draw.
#[inline]
fn static_target(m: &AxisModel, nut: f64, rep: &[f64; 3]) -> [f64; 3] {
    let u = nut / m.bow_span_um;
    [
        m.ratio * nut + m.bow_um * 4.0 * u * (1.0 - u) + rep[0],
        m.coupling_other * nut + rep[1],
        m.coupling_z * nut + rep[2],
    ]
}

fn is_dropped(config: &SimConfig, rng: &mut ChaCha8Rng, block: u64) -> bool {
    // Always draw, so the stream stays aligned with block indices.
    let u: f64 = rng.random();
    config.daq.drop_blocks.contains(&block) || u < config.daq.drop_probability
}

impl Iterator for Simulation {
    type Item = Frame;

    fn next(&mut self) -> Option<Frame> {
        if !self.session_sent {
            self.session_sent = true;
            return Some(Frame::Session {
                log_time: self.session.started_ns,
                session: self.session.clone(),
            });
        }
        loop {
            if let Some(f) = self.queue.pop_front() {
                return Some(f);
            }
            let started = self.session.started_ns;
            if self.generated() >= self.total {
                // Commands planned after the last sample (none by construction) still go out.
                let c = self.plan.commands.get(self.emitted_commands)?;
                self.emitted_commands += 1;
                return Some(Frame::Command {
                    log_time: started + secs_to_ns(c.t_start),
                    command: c.command.clone(),
                });
            }
            let (arrival, first, _last) = self.generate_block();
            let dropped = is_dropped(&self.config, &mut self.drop_rng, self.block);
            self.block += 1;
            while let Some(c) = self.plan.commands.get(self.emitted_commands) {
                let t = started + secs_to_ns(c.t_start);
                if t > arrival {
                    break;
                }
                self.queue.push_back(Frame::Command {
                    log_time: t,
                    command: c.command.clone(),
                });
                self.emitted_commands += 1;
            }
            let _ = self.cmd_cursor;
            if !dropped {
                let fs = self.config.daq.sample_rate_hz;
                let publish = self.session.nominal_time_ns(first);
                for (c, buf) in self.channels.iter().zip(self.scratch.iter_mut()) {
                    self.queue.push_back(Frame::Block {
                        log_time: arrival,
                        publish_time: publish,
                        block: SampleBlock {
                            channel: c.index,
                            first_sample: first,
                            sample_rate_hz: fs,
                            counts: std::mem::take(buf),
                        },
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
