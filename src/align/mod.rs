//! FUNCTIONAL CORE: alignment of screw commands with the samples, and point capture.
//!
//! [`Aligner`] is a sans-io state machine in the style of the `mcap` crate's
//! `LinearReader`: feed it frames in log-time order ([`Aligner::push_block`],
//! [`Aligner::push_command`]) and [`Aligner::finish`] at the end; each call returns
//! the [`Output`]s (captured points and events) that became final. It never reads a
//! clock, awaits, allocates per sample, or logs: its time is the data's time. Replay and
//! the live pipeline run the same code.
//!
//! The steps, per command:
//! 1. *clock mapping* ([`clock`]): the command's host time becomes a sample index;
//! 2. *settle detection*: the output of the axis the command turns is smoothed by a
//!    moving average of `smoothing_s`; the stage has settled once the smoothed value
//!    has stayed within a band for `dwell_s`, all of it after the command. The band is
//!    `band_um`, or wider on noisy data: `band_noise_factor` times the smoothed
//!    signal's noise, estimated from the RMS of first differences of the raw samples
//!    over the dwell (σ ≈ rms(Δ)/√2, smoothed σ/√N);
//! 3. *capture*: every channel is averaged over `window_s` from the settle point. The
//!    window ends at least `guard_s` before the next command; cut short below
//!    `min_window_s`, the point is dropped. No point settles later than `timeout_s`
//!    after its command. Settle detection watches only the output under test, so the
//!    window is also checked on every channel: when the means of its `smoothing_s` chunks
//!    span more than the band (worked out per channel, as above), something else moved
//!    inside it and the search for the settle point starts again.
//!
//! A window that touches a gap or an over-range sample is never averaged across: the
//! point is dropped with an event naming the command, the channel and the time.
//!
//! The files: this one holds the state machine (its types and the `push_*`/`finish`
//! API); `row` the row loop (a row's values, the commands whose time has come, the
//! capture's rows, the gap/over-range notes), `settle` step 2, `capture` step 3 with
//! the window checks, `buffers` what one command's state hands to the next, `config`
//! the capture parameters, [`clock`] step 1.

mod buffers;
mod capture;
pub mod clock;
mod config;
mod row;
mod settle;

use crate::model::{
    fmt_time_ns, Axis, EventCode, Frame, Level, Role, SampleBlock, ScrewCommand, Session,
};
use buffers::Buffers;
use clock::ClockModel;
pub use config::{CaptureConfig, CaptureConfigError};
use serde::Serialize;
use std::collections::VecDeque;

/// A captured point, in sensor readings (absolute µm, not yet relative).
#[derive(Debug, Clone, PartialEq)]
pub struct Captured {
    /// The command.
    pub command: ScrewCommand,
    /// The command's log time, ns.
    pub command_ns: u64,
    /// Host time of the first sample of the window, ns.
    pub window_start_ns: u64,
    /// First sample index of the window.
    pub first_sample: u64,
    /// Samples averaged.
    pub samples: u64,
    /// Mean of each role over the window (input, x, y, z), µm.
    pub mean: [Option<f64>; 4],
    /// SD (n − 1) of each role over the window, µm.
    pub sd: [Option<f64>; 4],
    /// Time from the command to the window's start, s.
    pub settle_s: f64,
    /// Damped-sinusoid fit of the ring-down before the window, when one was found.
    pub ringdown: Option<crate::analysis::RingdownFit>,
    /// The ring-down still to be fitted, when the aligner defers fits
    /// ([`Aligner::defer_ringdown`]); `ringdown` is then `None` until it is.
    pub pending_fit: Option<PendingFit>,
}

/// The raw output before a capture window, for a ring-down fit made later (on another
/// thread: replay fits while the aligner goes on).
#[derive(Debug, Clone, PartialEq)]
pub struct PendingFit {
    /// The `transient_s` of raw output that ends where the window starts, µm.
    pub samples: Vec<f64>,
    /// Samples per second.
    pub sample_rate_hz: f64,
    /// The window's mean of the output, µm (what the ring decays to).
    pub settled_um: f64,
}

impl PendingFit {
    /// The fit the aligner would have made ([`crate::analysis::fit_ringdown`]).
    pub fn fit(&self) -> Option<crate::analysis::RingdownFit> {
        crate::analysis::fit_ringdown(&self.samples, self.sample_rate_hz, self.settled_um)
    }
}

/// Something the aligner noticed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignEvent {
    /// Severity.
    pub level: Level,
    /// What happened (`gap`, `over_range`, `not_settled`, … on the wire).
    pub code: EventCode,
    /// The sentence a person reads.
    pub message: String,
    /// The command concerned.
    pub command_id: Option<u64>,
    /// The channel concerned.
    pub channel: Option<u32>,
    /// Host time concerned, ns.
    pub log_time: u64,
}

/// What is wrong with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    /// Missing (a gap in the channel's stream).
    Gap,
    /// Outside its sensor's range.
    OverRange,
}

/// The first bad sample of a row: the channel's index in `Aligner::channels`.
#[derive(Debug, Clone, Copy)]
struct BadSample {
    index: usize,
    fault: Fault,
}

/// The first bad sample inside a capture window: it spoils the point.
#[derive(Debug, Clone, Copy)]
struct Spoiled {
    /// The channel's number (`/daq/aiN`).
    channel: u32,
    /// The sample index and its host time, ns.
    k: u64,
    t: f64,
    fault: Fault,
}

/// What became final.
// One per command at most, moved straight into the run: a box per point would buy
// nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A captured point.
    Point(Captured),
    /// A warning or note.
    Event(AlignEvent),
}

const ROLE_SLOTS: [Role; 4] = [Role::Input, Role::X, Role::Y, Role::Z];

fn slot(role: Role) -> Option<usize> {
    ROLE_SLOTS.iter().position(|r| *r == role)
}

struct ChannelState {
    channel: u32,
    role: Role,
    slot: Option<usize>,
    scale: f64,
    offset: f64,
    lo: f64,
    hi: f64,
    /// Next sample index expected from this channel's blocks.
    next: Option<u64>,
    /// Scaled values not yet processed, starting at sample `queue_start`: a plain vector
    /// read by index while a batch of rows is processed, its processed front removed
    /// once after the batch (a `VecDeque` popped per row and channel was the aligner's
    /// largest cost).
    queue: Vec<f64>,
    queue_start: u64,
}

/// Marker for a missing sample (a gap) in a channel queue.
const GAP: f64 = f64::NEG_INFINITY;

#[derive(Debug)]
enum Phase {
    Settling,
    Capturing { start_k: u64, start_ns: f64 },
}

struct Active {
    /// For a long move: the input's motion still to be seen before a settle counts.
    motion: Option<settle::Motion>,
    command: ScrewCommand,
    command_ns: u64,
    role_slot: usize,
    phase: Phase,
    /// Smoothing ring (raw values) and running sum.
    smooth: VecDeque<f64>,
    smooth_sum: f64,
    /// Smoothed values over the dwell with their indices (for max/min by deques).
    dwell_max: VecDeque<(u64, f64)>,
    dwell_min: VecDeque<(u64, f64)>,
    /// Squared first differences of raw values over the dwell.
    diffs: VecDeque<f64>,
    diff_sum: f64,
    last_raw: Option<f64>,
    /// First index at which the dwell may be complete.
    dwell_from: u64,
    /// Captured window: per-row values of every role slot (NaN where absent).
    rows: Vec<[f64; 4]>,
    row_ns: Vec<f64>,
    /// The first gap or over-range sample inside the window.
    spoiled: Option<Spoiled>,
    /// Raw output with its sample index, the last `transient_s` plus a window's worth,
    /// kept in both phases so a capture that restarts leaves no hole (ring-down fit).
    transient: VecDeque<(u64, f64)>,
    /// The band in force (set when the dwell passed) and the smoothed output's extremes
    /// since the window started: the output must stay in the band for the whole window.
    band: f64,
    cap_max: f64,
    cap_min: f64,
}

/// The phase of the command in hand ([`Aligner::activity`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ActivityPhase {
    /// The move: less than one dwell since the command (or, for a long move, the input
    /// has not yet moved a quarter of the commanded change).
    Moving,
    /// Waiting for the output to stay within the band for the dwell.
    Settling,
    /// Settled: the capture window is filling.
    Capturing,
}

/// The command in hand and its phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Activity {
    /// The command.
    pub command_id: u64,
    /// Its phase.
    pub phase: ActivityPhase,
    /// The band in force, µm (capturing only).
    pub band_um: Option<f64>,
    /// How much of the capture window is filled, 0 to 1 (capturing only).
    pub window_fraction: Option<f64>,
}

/// The aligner. See the module docs.
pub struct Aligner {
    config: CaptureConfig,
    session: Session,
    clock: ClockModel,
    channels: Vec<ChannelState>,
    /// Index of the next row to process.
    next_row: u64,
    pending: VecDeque<(u64, ScrewCommand)>,
    /// The command being settled or captured (boxed: `row` takes it out and puts it
    /// back on every row, and a box moves as one pointer).
    active: Option<Box<Active>>,
    /// The previous command's commanded input, µm (the screw's zero before the first).
    prev_commanded_um: f64,
    smooth_n: usize,
    dwell_n: u64,
    window_n: u64,
    min_window_n: u64,
    transient_n: usize,
    out: Vec<Output>,
    present: [bool; 4],
    gap_reported: Vec<bool>,
    over_reported: Vec<Option<u64>>,
    /// Channels not in the session that were already reported.
    unknown_reported: Vec<u32>,
    /// Rows dropped by the fast path ([`Self::idle`]).
    idle_rows: u64,
    /// Hand ring-downs out as [`PendingFit`]s instead of fitting them.
    defer_fits: bool,
    /// The last resolved command's buffers, for the next command.
    spare: Option<Buffers>,
}

impl Aligner {
    /// An aligner for one session (already validated) with capture parameters (validated).
    pub fn new(session: Session, config: CaptureConfig) -> Aligner {
        let fs = session.daq.sample_rate_hz;
        let n = |s: f64| ((s * fs).round() as u64).max(1);
        let channels: Vec<ChannelState> = session
            .channels
            .iter()
            .map(|c| ChannelState {
                channel: c.channel,
                role: c.role,
                slot: slot(c.role),
                scale: session.daq.volts_per_count * c.um_per_volt,
                offset: c.offset_um,
                lo: c.min_um(),
                hi: c.max_um(),
                next: None,
                queue: Vec::new(),
                queue_start: 0,
            })
            .collect();
        let mut present = [false; 4];
        for c in &channels {
            if let Some(s) = c.slot {
                present[s] = true;
            }
        }
        let nch = channels.len();
        Aligner {
            smooth_n: n(config.smoothing_s) as usize,
            dwell_n: n(config.dwell_s),
            window_n: n(config.window_s),
            min_window_n: n(config.min_window_s),
            transient_n: n(config.transient_s) as usize,
            clock: ClockModel::new(fs),
            config,
            session,
            channels,
            next_row: 0,
            pending: VecDeque::new(),
            prev_commanded_um: 0.0,
            active: None,
            out: Vec::new(),
            present,
            gap_reported: vec![false; nch],
            over_reported: vec![None; nch],
            unknown_reported: Vec::new(),
            idle_rows: 0,
            defer_fits: false,
            spare: None,
        }
    }

    fn event(
        &mut self,
        level: Level,
        code: EventCode,
        message: String,
        command_id: Option<u64>,
        channel: Option<u32>,
        t: u64,
    ) {
        self.out.push(Output::Event(AlignEvent {
            level,
            code,
            message,
            command_id,
            channel,
            log_time: t,
        }));
    }

    /// One frame of a recording or the twin: a block or a command is pushed; the
    /// others (the session, events, derived topics) say nothing to the aligner.
    pub fn push_frame(&mut self, frame: Frame) -> Vec<Output> {
        match frame {
            Frame::Block {
                log_time, block, ..
            } => self.push_block(log_time, &block),
            Frame::Command { log_time, command } => self.push_command(log_time, command),
            _ => Vec::new(),
        }
    }

    /// A command, at its log time (the move's start).
    pub fn push_command(&mut self, log_time: u64, command: ScrewCommand) -> Vec<Output> {
        let role = command.axis.role();
        if self.session.channel_for(role).is_none() {
            let msg = format!(
                "command {} at {} turns the {} screw, but the session has no {} sensor: no point",
                command.number(),
                fmt_time_ns(log_time),
                command.axis,
                role
            );
            self.event(
                Level::Warn,
                EventCode::NoSensor,
                msg,
                Some(command.command_id),
                None,
                log_time,
            );
        }
        self.pending.push_back((log_time, command));
        std::mem::take(&mut self.out)
    }

    /// One block of one channel, at its arrival time.
    pub fn push_block(&mut self, log_time: u64, block: &SampleBlock) -> Vec<Output> {
        let Some(ci) = self
            .channels
            .iter()
            .position(|c| c.channel == block.channel)
        else {
            // Report once per channel (the outputs are handed out on every call, so the
            // aligner remembers which channels it has reported).
            if !block.counts.is_empty() && !self.unknown_reported.contains(&block.channel) {
                self.unknown_reported.push(block.channel);
                let msg = format!(
                    "/daq/ai{} carries samples (first at {}) but the session lists no channel {}: ignored",
                    block.channel,
                    fmt_time_ns(log_time),
                    block.channel
                );
                self.event(
                    Level::Warn,
                    EventCode::UnknownChannel,
                    msg,
                    None,
                    Some(block.channel),
                    log_time,
                );
            }
            return std::mem::take(&mut self.out);
        };
        if block.counts.is_empty() {
            return std::mem::take(&mut self.out);
        }
        let last = block.first_sample + block.counts.len() as u64 - 1;
        self.clock.push(last, log_time);
        let c = &mut self.channels[ci];
        match c.next {
            None => {
                // No row is processed before every channel has delivered (`process`
                // takes the minimum over the channels, 0 for one that has not), so a
                // channel's first block always meets `next_row == 0`: its queue starts
                // at row 0, and the rows before its first sample (a channel that starts
                // late, or whose first blocks were lost) are gaps for it.
                debug_assert_eq!(self.next_row, 0);
                c.queue_start = 0;
                c.queue
                    .extend(std::iter::repeat_n(GAP, block.first_sample as usize));
            }
            Some(expected) => {
                // Samples missing since the channel's last block: gap rows, so every
                // later sample keeps its row.
                let missing = block.first_sample.saturating_sub(expected);
                c.queue.extend(std::iter::repeat_n(GAP, missing as usize));
            }
        }
        let (scale, offset) = (c.scale, c.offset);
        c.queue
            .extend(block.counts.iter().map(|&n| n as f64 * scale + offset));
        c.next = Some(block.first_sample + block.counts.len() as u64);
        self.process();
        std::mem::take(&mut self.out)
    }

    /// End of input: every command still open is resolved.
    pub fn finish(mut self) -> Vec<Output> {
        self.process();
        let end_ns = self
            .clock
            .host_time(self.next_row)
            .map(|t| t as u64)
            .unwrap_or(0);
        if let Some(mut a) = self.active.take() {
            self.close(&mut a, None, end_ns);
        }
        while let Some((t, c)) = self.pending.pop_front() {
            let msg = format!(
                "command {} at {}: no samples after it: no point",
                c.number(),
                fmt_time_ns(t)
            );
            self.event(
                Level::Warn,
                EventCode::NoSamples,
                msg,
                Some(c.command_id),
                None,
                t,
            );
        }
        self.out
    }

    /// Processes every row that all channels have delivered.
    fn process(&mut self) {
        loop {
            let ready = self
                .channels
                .iter()
                .map(|c| {
                    if c.next.is_some() {
                        c.queue_start + c.queue.len() as u64
                    } else {
                        0
                    }
                })
                .min()
                .unwrap_or(0);
            if ready <= self.next_row {
                return;
            }
            if self.idle(self.next_row, ready) {
                self.idle_rows += ready - self.next_row;
            } else {
                for k in self.next_row..ready {
                    self.row(k);
                }
            }
            // Every queue starts at the next row (each starts at row 0, see
            // `push_block`), so the rows done are dropped from all.
            for c in &mut self.channels {
                debug_assert_eq!(c.queue_start, self.next_row);
                c.queue.drain(..(ready - c.queue_start) as usize);
                c.queue_start = ready;
            }
            self.next_row = ready;
        }
    }

    /// The fast path: rows `[from, to)` while no command is active or due, and none of
    /// them is a gap or over range, need nothing but dropping (the per-row path would
    /// do only that). Returns false when the rows must go through [`Self::row`].
    fn idle(&mut self, from: u64, to: u64) -> bool {
        if self.active.is_some() {
            return false;
        }
        let Some(t_end) = self.clock.host_time(to - 1) else {
            return false;
        };
        if self
            .pending
            .front()
            .is_some_and(|(tc, _)| (*tc as f64) <= t_end)
        {
            return false;
        }
        let n = (to - from) as usize;
        // A gap (GAP = −∞) is outside every range, like an over-range reading.
        self.channels.iter().all(|c| {
            c.queue
                .get(..n)
                .is_some_and(|q| q.iter().all(|v| (c.lo..=c.hi).contains(v)))
        })
    }

    /// From now on, points carry their ring-down as a [`PendingFit`] for the caller to
    /// fit (where it likes: replay fits on another thread) instead of a fitted
    /// `ringdown`. The fit is the same function of the same samples either way.
    pub fn defer_ringdown(&mut self) {
        self.defer_fits = true;
    }

    /// Rows the idle fast path dropped without looking at them one by one (a performance
    /// figure: the outputs are the same either way; tests check that idle stretches take
    /// the fast path).
    pub fn idle_rows(&self) -> u64 {
        self.idle_rows
    }

    /// What the aligner is doing with the command in hand, for a viewer (`None`: no
    /// command is active, the last one was captured or dropped).
    pub fn activity(&self) -> Option<Activity> {
        let a = self.active.as_ref()?;
        let command_id = a.command.command_id;
        Some(match a.phase {
            Phase::Settling => Activity {
                command_id,
                // Before the first dwell since the command (or, for a long move, since
                // the input was seen moving) the output cannot have settled yet.
                phase: if a.motion.is_some() || self.next_row < a.dwell_from {
                    ActivityPhase::Moving
                } else {
                    ActivityPhase::Settling
                },
                band_um: None,
                window_fraction: None,
            },
            Phase::Capturing { start_k, .. } => Activity {
                command_id,
                phase: ActivityPhase::Capturing,
                band_um: Some(a.band),
                window_fraction: Some(
                    (self.next_row.saturating_sub(start_k) as f64 / self.window_n.max(1) as f64)
                        .min(1.0),
                ),
            },
        })
    }
}

/// The role slot order of [`Captured::mean`].
pub const SLOTS: [Role; 4] = ROLE_SLOTS;

/// The output role of an axis's screw.
pub fn output_role(axis: Axis) -> Role {
    axis.role()
}
