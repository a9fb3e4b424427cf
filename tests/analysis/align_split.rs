//! The aligner's points do not depend on how the samples were cut into blocks
//! (architecture.md, house style 9: "splitting the input anywhere gives the same
//! points").
//!
//! A short twin run is generated once. Each case concatenates every channel's counts,
//! cuts them again into blocks of proptest-chosen sizes (the same cut for every channel,
//! or a different one per channel), and gives each new block an arrival time consistent
//! with the original arrivals ([`Arrival`]): the arrival time of the original read that
//! holds its last sample (so no block arrives before its samples could have, and the
//! lower envelope of the arrivals — what the clock model estimates from — is that of the
//! original run wherever a new block ends where a read did), or that time less the
//! samples of the read after it (the read's own latency and jitter). Commands keep their
//! log times and go before the blocks that arrive at or after them, as the twin orders
//! them.
//!
//! The same rows must be averaged, so `first_sample`, `samples`, the means and the SDs
//! are compared exactly (1e-9 µm). The timing annotations (`settle_s`,
//! `window_start_ns`) come from the streaming clock estimate, which depends on the
//! arrivals seen so far and so on the cut; they get the tolerances explained at
//! [`TOL_WITH_ITS_READ_S`] and [`TOL_SAME_DELAY_S`].

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngAlgorithm, RngSeed};
use stagecal::align::{Aligner, CaptureConfig, Captured, Output};
use stagecal::model::{Frame, SampleBlock, ScrewCommand, Session};
use stagecal::source::sim::{SimConfig, Simulation};
use std::sync::OnceLock;

struct Run {
    session: Session,
    commands: Vec<(u64, ScrewCommand)>,
    /// Per channel: every count, in sample order.
    counts: Vec<Vec<i32>>,
    /// The original reads: (first sample, one past the last, arrival time).
    reads: Vec<(u64, u64, u64)>,
    sample_rate_hz: f64,
    /// The aligner's output for the original blocks.
    points: Vec<Captured>,
}

fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut c = SimConfig::preset("bidirectional-x").unwrap();
        c.seed = 9;
        c.program.sweep.count = 2;
        c.program.cycles = 1;
        c.daq.sample_rate_hz = 2048.0;
        // Tens of ms of jitter and a device clock far off nominal: the clock model has
        // something to estimate.
        c.daq.jitter_ms = 20.0;
        c.daq.clock_ppm = 500.0;
        let frames: Vec<Frame> = Simulation::new(c).unwrap().collect();
        let Frame::Session { session, .. } = &frames[0] else {
            panic!("session first")
        };
        let session = session.clone();
        let n = session.channels.len();
        let mut counts = vec![Vec::new(); n];
        let mut reads = Vec::new();
        let mut commands = Vec::new();
        for f in &frames {
            match f {
                Frame::Block {
                    log_time, block, ..
                } => {
                    let ch = block.channel as usize;
                    assert_eq!(counts[ch].len() as u64, block.first_sample, "no gaps");
                    counts[ch].extend_from_slice(&block.counts);
                    if ch == 0 {
                        let end = block.first_sample + block.counts.len() as u64;
                        reads.push((block.first_sample, end, *log_time));
                    }
                }
                Frame::Command { log_time, command } => commands.push((*log_time, command.clone())),
                _ => {}
            }
        }
        let points = align(&session, frames.iter().skip(1).cloned());
        assert_eq!(points.len(), commands.len(), "one point per command");
        Run {
            sample_rate_hz: session.daq.sample_rate_hz,
            session,
            commands,
            counts,
            reads,
            points,
        }
    })
}

/// Feeds frames (after the session) to an aligner; the points, and no event allowed.
fn align(session: &Session, frames: impl Iterator<Item = Frame>) -> Vec<Captured> {
    let mut a = Aligner::new(session.clone(), CaptureConfig::default());
    let mut out = Vec::new();
    for f in frames {
        match f {
            Frame::Block {
                log_time, block, ..
            } => out.extend(a.push_block(log_time, &block)),
            Frame::Command { log_time, command } => out.extend(a.push_command(log_time, command)),
            _ => {}
        }
    }
    out.extend(a.finish());
    out.into_iter()
        .map(|o| match o {
            Output::Point(p) => p,
            Output::Event(e) => panic!("unexpected event: {}", e.message),
        })
        .collect()
}

/// When a new block whose last sample is `last` arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Arrival {
    /// With the original read that holds its last sample.
    WithItsRead,
    /// As if the device had delivered it with the same latency and jitter as that read:
    /// earlier by the samples of the read after it (never before the previous read).
    SameDelay,
}

fn arrival(run: &Run, last: u64, model: Arrival) -> u64 {
    let read = run.reads.partition_point(|r| r.1 <= last);
    let (_, end, at) = run.reads[read];
    match model {
        Arrival::WithItsRead => at,
        Arrival::SameDelay => {
            let early = ((end - 1 - last) as f64 * 1e9 / run.sample_rate_hz).round() as u64;
            let previous = read.checked_sub(1).map_or(0, |r| run.reads[r].2);
            at.saturating_sub(early).max(previous)
        }
    }
}

/// The frames of `run` with each channel cut into blocks of `sizes[ch]` (cycled).
fn resplit(run: &Run, sizes: &[Vec<usize>], model: Arrival) -> Vec<Frame> {
    // (log time, 0 = command / 1 = block, first sample, channel): the twin's order.
    let mut keyed: Vec<((u64, u8, u64, u32), Frame)> = run
        .commands
        .iter()
        .map(|(t, c)| {
            (
                (*t, 0, 0, 0),
                Frame::Command {
                    log_time: *t,
                    command: c.clone(),
                },
            )
        })
        .collect();
    for (ch, counts) in run.counts.iter().enumerate() {
        let mut first = 0usize;
        for size in sizes[ch].iter().cycle() {
            if first >= counts.len() {
                break;
            }
            let end = (first + size).min(counts.len());
            let last = (end - 1) as u64;
            let log_time = arrival(run, last, model);
            let block = SampleBlock {
                channel: ch as u32,
                first_sample: first as u64,
                sample_rate_hz: run.sample_rate_hz,
                counts: counts[first..end].to_vec(),
            };
            keyed.push((
                (log_time, 1, first as u64, ch as u32),
                Frame::Block {
                    log_time,
                    publish_time: run.session.nominal_time_ns(first as u64),
                    block,
                },
            ));
            first = end;
        }
    }
    keyed.sort_by_key(|(k, _)| *k);
    keyed.into_iter().map(|(_, f)| f).collect()
}

fn timing_tolerance_s(model: Arrival) -> f64 {
    match model {
        Arrival::WithItsRead => TOL_WITH_ITS_READ_S,
        Arrival::SameDelay => TOL_SAME_DELAY_S,
    }
}

/// Tolerance on the timing annotations (`settle_s`, `window_start_ns`) when a new block
/// arrives with its read, s.
///
/// The host time of a sample comes from the lower envelope of the arrivals seen *so
/// far*. A new block that ends inside an original read carries that read's arrival time
/// for an earlier sample: a point above the true line by up to one read (0.1 s) plus the
/// read's latency and jitter (2 ms + at most 40 ms), and the read's own end point is
/// missing unless a new block ends there. So the estimated host time of a row can be
/// later by up to that much, most early in the run when few arrivals are known; the
/// timing fields inherit it. (Over 600 cases the largest difference seen was 0.09 s at
/// the first command, 0.04 s at the last.)
///
/// The displacements do not depend on it: moving the row at which a command becomes
/// active moves only the start of the settle search, and the twin's moves always end
/// after the dwell that follows it, so the same rows are averaged — which the exact
/// comparisons of `first_sample`, `samples`, means and SDs check.
const TOL_WITH_ITS_READ_S: f64 = 0.1 + 0.002 + 0.040;

/// The same when every new block arrives with its read's own latency and jitter. Then
/// every arrival point lies between 2 ms (the latency) and 42 ms (plus the largest
/// jitter) above the true host time of its last sample, and so does any lower-envelope
/// edge between two of them; but which edge is used (the one spanning the mean index of
/// the points seen so far) still depends on how many points there are and when, so two
/// estimates can differ by up to that band. (Over 600 cases the largest difference seen
/// was 0.022 s, at the first command.) The timing annotation is only as good as the
/// arrival times; the displacements are exact.
const TOL_SAME_DELAY_S: f64 = 0.002 + 0.040;

fn check(sizes: Vec<Vec<usize>>, model: Arrival) -> Result<(), TestCaseError> {
    let run = run();
    let got = align(&run.session, resplit(run, &sizes, model).into_iter());
    let tol = timing_tolerance_s(model);
    prop_assert_eq!(got.len(), run.points.len());
    for (g, w) in got.iter().zip(&run.points) {
        let id = w.command.command_id;
        prop_assert_eq!(&g.command, &w.command);
        prop_assert_eq!(g.command_ns, w.command_ns);
        // The same rows are averaged ...
        prop_assert_eq!(g.first_sample, w.first_sample, "command {}", id);
        prop_assert_eq!(g.samples, w.samples, "command {}", id);
        // ... in the same order, so the means and SDs are equal (1e-9 µm: exact in
        // practice; the two-pass sums do not depend on the blocks).
        for s in 0..4 {
            let (gm, wm) = (g.mean[s].unwrap(), w.mean[s].unwrap());
            prop_assert!(
                (gm - wm).abs() <= 1e-9,
                "command {} slot {}: {} vs {}",
                id,
                s,
                gm,
                wm
            );
            let (gs, ws) = (g.sd[s].unwrap(), w.sd[s].unwrap());
            prop_assert!((gs - ws).abs() <= 1e-9, "command {} slot {} sd", id, s);
        }
        let settle = (g.settle_s - w.settle_s).abs();
        prop_assert!(
            settle <= tol,
            "command {}: settle {} vs {}",
            id,
            g.settle_s,
            w.settle_s
        );
        let dt = (g.window_start_ns as f64 - w.window_start_ns as f64).abs() * 1e-9;
        prop_assert!(dt <= tol, "command {}: window start off by {} s", id, dt);
    }
    Ok(())
}

fn arrival_model() -> impl Strategy<Value = Arrival> {
    prop_oneof![Just(Arrival::WithItsRead), Just(Arrival::SameDelay)]
}

fn sizes() -> impl Strategy<Value = Vec<usize>> {
    prop_oneof![
        // Mostly tiny blocks, including single samples.
        prop::collection::vec(1usize..8, 1..6),
        // Anything up to several original reads (205 samples each).
        prop::collection::vec(1usize..1500, 1..12),
    ]
}

/// Deterministic cases: a fixed seed (ChaCha), so every run tries the same cuts and a
/// mutation is caught every time or never; `PROPTEST_RNG_SEED=N` explores other cuts.
/// A failure prints its minimal input and is saved next to this file
/// (`tests/analysis/align_split.regressions`, to commit with the fix), and saved cases are
/// replayed first on every run.
fn config() -> ProptestConfig {
    let default = ProptestConfig::default();
    ProptestConfig {
        cases: 24,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: match default.rng_seed {
            RngSeed::Random => RngSeed::Fixed(18),
            fixed => fixed,
        },
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("regressions"))),
        ..default
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn same_cut_for_every_channel_gives_the_same_points(s in sizes(), m in arrival_model()) {
        let n = run().counts.len();
        check(vec![s; n], m)?;
    }

    #[test]
    fn a_different_cut_per_channel_gives_the_same_points(
        s in prop::collection::vec(sizes(), 4),
        m in arrival_model(),
    ) {
        check(s, m)?;
    }
}

#[test]
fn the_original_cut_reproduces_itself() {
    let run = run();
    let len = (run.reads[0].1 - run.reads[0].0) as usize;
    let sizes = vec![vec![len]; run.counts.len()];
    for model in [Arrival::WithItsRead, Arrival::SameDelay] {
        let got = align(&run.session, resplit(run, &sizes, model).into_iter());
        assert_eq!(got, run.points, "{model:?}");
    }
}

#[test]
fn one_sample_per_block_gives_the_same_points() {
    for model in [Arrival::WithItsRead, Arrival::SameDelay] {
        check(vec![vec![1]; run().counts.len()], model).unwrap();
    }
}
