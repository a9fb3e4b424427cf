//! Edges of the aligner that mutation testing (`tests/mutants/README.md`) found no test
//! for: each test here names the code it holds and the deliberate bug it catches. The
//! synthetic signals and their hand derivations are those of `align_harness`.

mod align_harness;

use align_harness::*;

/// The ideal step of `ideal()` plus a second command at 2000 whose x steps 10 → 20 at
/// 2050: by the same derivation shifted by 1000 rows, its window is 2209 ..= 2508.
fn two_steps() -> Signal {
    let mut s = Signal::new(3000, |k| {
        if k < 1050 {
            0.0
        } else if k < 2050 {
            10.0
        } else {
            20.0
        }
    });
    s.commands.push((2000, cmd(1)));
    s
}

#[test]
fn two_ideal_steps_give_two_hand_derived_points() {
    let out = two_steps().align(&cfg());
    assert!(events(&out).is_empty(), "{:?}", events(&out));
    let p = points(&out);
    assert_eq!(p.len(), 2);
    assert_eq!((p[0].first_sample, p[0].samples), (1209, 300));
    assert_eq!((p[1].first_sample, p[1].samples), (2209, 300));
    assert_eq!(p[1].mean, [Some(32.0), Some(20.0), Some(1.5), Some(-2.25)]);
}

#[test]
fn a_gap_between_two_points_leaves_the_second_point_exact() {
    // x misses samples 1600 ..= 1609, after the first point's window (final at 1528)
    // and before the second command: the missing rows are filled as gaps, so every
    // later sample keeps its row (`push_block`'s `first_sample − expected` gap rows; a
    // wrong count shifts x against the other channels and the second step moves or
    // vanishes).
    let mut s = two_steps();
    for k in 1600..1610 {
        s.ch[1][k] = None;
    }
    let out = s.align(&cfg());
    let p = points(&out);
    assert_eq!(p.len(), 2, "{:?}", events(&out));
    assert_eq!((p[1].first_sample, p[1].samples), (2209, 300));
    assert_eq!(p[1].mean, [Some(32.0), Some(20.0), Some(1.5), Some(-2.25)]);
    assert!(
        events(&out).iter().all(|e| e.code == "gap"),
        "{:?}",
        events(&out)
    );
}

#[test]
fn a_channel_whose_first_blocks_are_lost_starts_with_gaps() {
    // x's first 700 samples never arrive: its first block starts at sample 700, so rows
    // 0 ..= 699 are gaps for x and sample 700 stays row 700 (no command is active
    // there). The point is the ideal step's, exactly.
    let mut s = ideal();
    for k in 0..700 {
        s.ch[1][k] = None;
    }
    let out = s.align(&cfg());
    let p = points(&out);
    assert_eq!(p.len(), 1, "{:?}", events(&out));
    assert_eq!((p[0].first_sample, p[0].samples), (1209, 300));
    let y = (300.0 * 1.5 + 2.0 / 128.0) / 300.0;
    assert_eq!(p[0].mean, [Some(32.0), Some(10.0), Some(y), Some(-2.25)]);
}

#[test]
fn samples_on_a_channel_the_session_does_not_list_are_reported_once() {
    // Blocks on /daq/ai7 (not in the session): one "unknown_channel" warning for the
    // first block that carries samples, none for an empty block before it, none for
    // the blocks after it; the point is unchanged.
    let mut a = Aligner::new(session(), cfg());
    let mut out = Vec::new();
    let stray = |first_sample: u64, n: usize| SampleBlock {
        channel: 7,
        first_sample,
        sample_rate_hz: 1000.0,
        counts: vec![5; n],
    };
    out.extend(a.push_block(T0, &stray(0, 0)));
    assert!(events(&out).is_empty(), "an empty block is no samples");
    out.extend(a.push_block(T0 + 99 * NS, &stray(0, 100)));
    out.extend(a.push_block(T0 + 199 * NS, &stray(100, 100)));
    for f in ideal().frames(&[
        vec![usize::MAX],
        vec![usize::MAX],
        vec![usize::MAX],
        vec![usize::MAX],
    ]) {
        match f {
            Frame::Block {
                log_time, block, ..
            } => out.extend(a.push_block(log_time, &block)),
            Frame::Command { log_time, command } => out.extend(a.push_command(log_time, command)),
            _ => unreachable!(),
        }
    }
    out.extend(a.finish());
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!((e[0].code, e[0].channel), ("unknown_channel", Some(7)));
    assert_eq!(e[0].log_time, T0 + 99 * NS);
    assert!(
        e[0].message.contains("/daq/ai7 carries samples"),
        "{}",
        e[0].message
    );
    assert_eq!(points(&out).len(), 1);
}
