//! Issue 18's question: "a shorter legal `--window-s` seems to make capture depend on
//! where blocks split (command 1's `first_sample` 4491 vs 23153)". It is a real bug,
//! and not only about block splits: this file reproduced it on the twin's own blocks.
//!
//! What happens. The long moves of a bidirectional run (a full-travel move of the knob
//! lasting about 9.4 s) start slowly: backlash take-up, then the knob accelerating, so
//! for a few tenths of a second the output hardly moves. The settle rule accepts any
//! `dwell_s` within the band after the command, and a capture window is dropped only
//! when the output (or another channel) leaves the band inside it; with the default
//! `window_s` (0.3 s) the slow start always leaves the band before the window is final,
//! the search restarts, and the point is taken after the move. With `window_s` = 0.1
//! (legal: `min_window_s` = 0.1) dwell + window + guard is only 0.27 s, the slow start
//! stays inside the band, and the point is captured 0.16 s after the command — at the
//! *previous* position, about 96 µm from the truth, with no warning at all.
//!
//! Why block splits changed it in `tests/analysis/align_split.rs`: the command becomes active at
//! the first row whose estimated host time reaches its log time, and the streaming clock
//! estimate (a lower envelope of the arrivals seen so far) depends on the arrivals; a
//! cut whose blocks arrive with their read (late by up to 0.1 s) activates the command
//! that much earlier, so the 0.2 s window there ended before the slow start left the
//! band. The split changed the clock estimate; the wrong number comes from the settle
//! rule.
//!
//! The fix (`align::settle`): a long move (a commanded input change of at least
//! `MOTION_CHECK_UM`, 10 µm) is settled only once the input sensor has moved by a quarter
//! of the commanded change; the dwell counts from then on. Small steps (resolution runs,
//! backlash of about 1 µm) are not checked. Without the check this test fails with
//! "command 1: x off the truth by −96.24 µm".

use stagecal::align::{Aligner, CaptureConfig, Output};
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation};

#[test]
fn a_short_window_does_not_capture_before_a_long_move() {
    let mut c = SimConfig::preset("bidirectional-x").unwrap();
    c.seed = 1;
    c.program.sweep.count = 2;
    c.program.cycles = 1;
    let sim = Simulation::new(c).unwrap();
    let truth = sim.truth().clone();
    let frames: Vec<Frame> = sim.collect();
    let Frame::Session { session, .. } = &frames[0] else {
        panic!("session first")
    };
    let config = CaptureConfig {
        window_s: 0.1,
        min_window_s: 0.1,
        ..CaptureConfig::default()
    };
    config.validate().unwrap();
    let mut a = Aligner::new(session.clone(), config);
    let mut out = Vec::new();
    for f in frames.iter().skip(1) {
        match f {
            Frame::Block {
                log_time, block, ..
            } => out.extend(a.push_block(*log_time, block)),
            Frame::Command { log_time, command } => {
                out.extend(a.push_command(*log_time, command.clone()))
            }
            _ => {}
        }
    }
    out.extend(a.finish());
    let points: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::Point(p) => Some(p),
            Output::Event(_) => None,
        })
        .collect();
    assert_eq!(
        points.len(),
        truth.points.len(),
        "every command gives its point"
    );
    let (x0, t0) = (points[0].mean[1].unwrap(), truth.points[0].x_um);
    for p in &points {
        let t = &truth.points[p.command.command_id as usize];
        let err = (p.mean[1].unwrap() - x0) - (t.x_um - t0);
        assert!(
            err.abs() < 0.5,
            "command {}: x off the truth by {err:.2} µm (captured {:.3} s after the command; the move took {:.3} s)",
            p.command.command_id,
            p.settle_s,
            (t.move_end_ns - t.log_time_ns) as f64 * 1e-9
        );
    }
}
