//! Unit tests of the aligner (`src/align/`) on synthetic signals written here, with no
//! simulator: every expected index, count and mean is derived by hand in the comments.
//!
//! The synthetic session: 1000 Hz, four channels (ai0 input, ai1 x, ai2 y, ai3 z), one
//! count = 2⁻¹⁶ µm (volts_per_count 2⁻¹⁶, 1 µm/V, offset 0, range 1000 µm, so readings
//! inside [−500, 500] µm). Every reading is a multiple of 2⁻¹⁶ µm, so the aligner's
//! sums are exact in f64 and a mean of equal readings is exactly that reading.
//!
//! The clock: every block arrives exactly at the host time of its last sample
//! (`T0 + k · 1 ms`, zero latency), so the clock model's lower envelope is that line
//! whatever the blocks are, and the host time of sample k is exactly `T0 + k · 1 ms`.
//! A command at sample c is pushed with log time `T0 + c · 1 ms`, before the blocks that
//! arrive at the same time (the twin's order), and becomes active at row c.
//!
//! The capture parameters are the defaults, in samples: smoothing 10, dwell 150,
//! window 300, min_window 100, guard 20, timeout 10 000, band 0.05 µm, noise factor 8.
//!
//! The settle rule (src/align/mod.rs), worked in samples for a command active from row
//! c: the smoothing ring starts empty at c, so the first smoothed value (mean of the
//! last 10 raw readings) is at c + 9; the dwell test runs from row c + 150 + 10 on, and
//! passes at the first row k at which the smoothed values of rows k − 149 ..= k span at
//! most the band (`band_um`, or `band_noise_factor · rms(Δraw)/√2/√10` over the last 150
//! first differences, whichever is wider). The window then starts at k + 1, holds 300
//! rows, and is final 20 rows (the guard) after its last one.
//!
//! This module is the harness both aligner test files share (`align_unit.rs`: the
//! behaviours of the issue; `align_edges.rs`: the edges mutation testing found).

#![allow(dead_code)]

pub use stagecal::align::{AlignEvent, Aligner, CaptureConfig, Captured, Output};
pub use stagecal::model::{
    Axis, ChannelInfo, DaqInfo, Direction, Frame, Role, SampleBlock, ScrewCommand, ScrewInfo,
    Session,
};

/// Host time of sample 0, ns (exact in f64).
pub const T0: u64 = 1_000_000_000_000;
/// ns per sample at 1000 Hz.
pub const NS: u64 = 1_000_000;
/// Counts per µm.
pub const CPU: f64 = 65536.0;

pub fn session() -> Session {
    let ch = |channel, role| ChannelInfo {
        channel,
        role,
        sensor: None,
        sensor_serial: None,
        um_per_volt: 1.0,
        offset_um: 0.0,
        range_um: 1000.0,
    };
    let s = Session {
        format: "stagecal/1".into(),
        session_id: "align-unit".into(),
        started_ns: T0,
        stage: None,
        axis: Axis::X,
        program: None,
        screw: ScrewInfo { pitch_um: 200.0 },
        daq: DaqInfo {
            model: None,
            serial: None,
            simulated: None,
            sample_rate_hz: 1000.0,
            volts_per_count: 1.0 / CPU,
        },
        channels: vec![
            ch(0, Role::Input),
            ch(1, Role::X),
            ch(2, Role::Y),
            ch(3, Role::Z),
        ],
        operator: None,
        notes: None,
    };
    s.validate().unwrap();
    s
}

/// The defaults, spelled out: the hand derivations below depend on them.
pub fn cfg() -> CaptureConfig {
    let c = CaptureConfig {
        smoothing_s: 0.01,
        band_um: 0.05,
        band_noise_factor: 8.0,
        dwell_s: 0.15,
        window_s: 0.3,
        min_window_s: 0.1,
        guard_s: 0.02,
        timeout_s: 10.0,
        transient_s: 0.4,
    };
    assert_eq!(c, CaptureConfig::default());
    c
}

pub fn cmd(id: u64) -> ScrewCommand {
    ScrewCommand {
        command_id: id,
        axis: Axis::X,
        // 3.6° a command: 2 µm of commanded input, a small step (below the 10 µm of
        // a long move, whose settle waits for the input to move; see
        // `a_long_move_is_settled_only_once_the_input_has_moved`).
        target_deg: 3.6 * id as f64,
        direction: Direction::Up,
        cycle: 0,
    }
}

/// A synthetic recording: per channel (input, x, y, z) the reading of every sample in
/// µm (`None`: the sample is missing, a gap), and the commands at their sample index.
#[derive(Clone)]
pub struct Signal {
    pub ch: [Vec<Option<f64>>; 4],
    pub commands: Vec<(u64, ScrewCommand)>,
}

impl Signal {
    /// `len` samples: input, y and z constant (32, 1.5, −2.25 µm), x from `x(k)`.
    pub fn new(len: usize, x: impl Fn(u64) -> f64) -> Signal {
        let c = |v: f64| vec![Some(v); len];
        Signal {
            ch: [
                c(32.0),
                (0..len as u64).map(|k| Some(x(k))).collect(),
                c(1.5),
                c(-2.25),
            ],
            commands: vec![(1000, cmd(0))],
        }
    }

    pub fn counts(&self, c: usize) -> Vec<Option<i32>> {
        self.ch[c]
            .iter()
            .map(|v| v.map(|v| (v * CPU).round() as i32))
            .collect()
    }

    /// The frames, each channel cut into blocks of `sizes[c]` (cycled; a gap also ends
    /// a block), in the twin's order: by log time, commands before blocks.
    pub fn frames(&self, sizes: &[Vec<usize>; 4]) -> Vec<Frame> {
        let mut keyed: Vec<((u64, u8, u32, u64), Frame)> = self
            .commands
            .iter()
            .map(|(k, c)| {
                let log_time = T0 + k * NS;
                (
                    (log_time, 0, 0, 0),
                    Frame::Command {
                        log_time,
                        command: c.clone(),
                    },
                )
            })
            .collect();
        for (c, sizes) in sizes.iter().enumerate() {
            let counts = self.counts(c);
            let mut size = sizes.iter().cycle();
            let mut k = 0usize;
            while k < counts.len() {
                if counts[k].is_none() {
                    k += 1;
                    continue;
                }
                let want = *size.next().unwrap();
                let mut end = k;
                while end < counts.len() && end - k < want && counts[end].is_some() {
                    end += 1;
                }
                let log_time = T0 + (end as u64 - 1) * NS;
                let block = SampleBlock {
                    channel: c as u32,
                    first_sample: k as u64,
                    sample_rate_hz: 1000.0,
                    counts: counts[k..end].iter().map(|v| v.unwrap()).collect(),
                };
                keyed.push((
                    (log_time, 1, c as u32, k as u64),
                    Frame::Block {
                        log_time,
                        publish_time: T0 + k as u64 * NS,
                        block,
                    },
                ));
                k = end;
            }
        }
        keyed.sort_by_key(|(k, _)| *k);
        keyed.into_iter().map(|(_, f)| f).collect()
    }

    /// Everything the aligner said for the frames cut into `sizes`.
    pub fn align_cut(&self, config: &CaptureConfig, sizes: &[Vec<usize>; 4]) -> Vec<Output> {
        config.validate().unwrap();
        let mut a = Aligner::new(session(), config.clone());
        let mut out = feed(&mut a, self.frames(sizes));
        out.extend(a.finish());
        out
    }

    /// Everything the aligner said, with one block per channel (per run between gaps).
    pub fn align(&self, config: &CaptureConfig) -> Vec<Output> {
        let whole = vec![usize::MAX];
        self.align_cut(
            config,
            &[whole.clone(), whole.clone(), whole.clone(), whole],
        )
    }
}

pub fn points(out: &[Output]) -> Vec<&Captured> {
    out.iter()
        .filter_map(|o| match o {
            Output::Point(p) => Some(p),
            _ => None,
        })
        .collect()
}

pub fn events(out: &[Output]) -> Vec<&AlignEvent> {
    out.iter()
        .filter_map(|o| match o {
            Output::Event(e) => Some(e),
            _ => None,
        })
        .collect()
}

/// The only output is one point; it is returned.
pub fn one_point(out: &[Output]) -> &Captured {
    assert!(
        events(out).is_empty(),
        "no event expected: {:?}",
        events(out)
    );
    let p = points(out);
    assert_eq!(p.len(), 1, "one point expected");
    p[0]
}

/// x of the ideal step: 0 before sample 1050 (the move takes 50 ms after the command at
/// 1000), 10 µm from 1050 on.
pub fn step(k: u64) -> f64 {
    if k < 1050 {
        0.0
    } else {
        10.0
    }
}

/// The ideal step, with markers on y at the window's edges: y is 1.5 everywhere except
/// 1.5 + 1/128 at samples 1209 and 1508 (the window's first and last) and 1.5 + 1/64 at
/// 1208 and 1509 (just outside), so the y mean says which rows were averaged.
pub fn ideal() -> Signal {
    let mut s = Signal::new(2000, step);
    for (k, v) in [(1208, 1.5 + 1.0 / 64.0), (1209, 1.5 + 1.0 / 128.0)] {
        s.ch[2][k] = Some(v);
    }
    for (k, v) in [(1508, 1.5 + 1.0 / 128.0), (1509, 1.5 + 1.0 / 64.0)] {
        s.ch[2][k] = Some(v);
    }
    s
}

/// Pushes `frames` (blocks and commands) into `a`; what it said meanwhile.
pub fn feed(a: &mut Aligner, frames: impl IntoIterator<Item = Frame>) -> Vec<Output> {
    let mut out = Vec::new();
    for f in frames {
        match f {
            Frame::Block {
                log_time, block, ..
            } => out.extend(a.push_block(log_time, &block)),
            Frame::Command { log_time, command } => out.extend(a.push_command(log_time, command)),
            _ => unreachable!("the harness makes blocks and commands only"),
        }
    }
    out
}
