//! Edges of the aligner that mutation testing (`tests/mutants/README.md`) found no test
//! for: each test here names the code it holds and the deliberate bug it catches. The
//! synthetic signals and their hand derivations are those of `align_harness`.

use super::align_harness;

use align_harness::*;
use stagecal::model::EventCode;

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
    let whole = vec![usize::MAX];
    out.extend(feed(
        &mut a,
        ideal().frames(&[whole.clone(), whole.clone(), whole.clone(), whole]),
    ));
    out.extend(a.finish());
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(
        (e[0].code, e[0].channel),
        (EventCode::UnknownChannel, Some(7))
    );
    assert_eq!(e[0].log_time, T0 + 99 * NS);
    assert!(
        e[0].message.contains("/daq/ai7 carries samples"),
        "{}",
        e[0].message
    );
    assert_eq!(points(&out).len(), 1);
}

#[test]
fn a_window_cut_to_exactly_min_window_s_is_still_checked_for_steadiness() {
    // As `a_window_cut_to_min_window_s_is_kept…` (command 1 at 1328 leaves rows
    // 1209 ..= 1308, exactly min_window_s = 100 rows), with y stepping 1.5 → 2.5 µm at
    // 1260, inside those rows. `close` checks a window of at least min_window_s rows
    // (`keep >= min_window_n`) on every channel: y's 10-row chunk means span 1 µm, over
    // its band max(0.05, 8·σ/√10) with σ = √(1²/(2·99)) = 0.0711 (one jump of 1 µm in 99
    // differences): 0.180 µm. So no point for command 0, a not_settled warning naming y;
    // command 1's point is unaffected (y is 2.5 from 1260 on).
    let mut s = ideal();
    for k in 1260..2000 {
        s.ch[2][k] = Some(2.5);
    }
    s.commands.push((1328, cmd(1)));
    let out = s.align(&cfg());
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(
        (e[0].code, e[0].command_id),
        (EventCode::NotSettled, Some(0))
    );
    assert!(
        e[0].message.contains("the y reading moved by 1.000 µm")
            && e[0].message.contains("band 0.180 µm"),
        "{}",
        e[0].message
    );
    let p = points(&out);
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].command.command_id, 1);
    assert_eq!(p[0].mean[2], Some(2.5));
}

#[test]
fn the_ring_down_fit_sees_exactly_the_transient_s_before_the_window() {
    // x rings after the step at 1050: 10 + 3·e^(−12(t))·cos(2π·40·t) µm (t from 1050, in
    // s; 25 samples a period) plus a seeded ±0.002 µm noise, so the fit has something to
    // accept. The point's ring-down fit must be exactly `fit_ringdown` of the raw x
    // readings of the `transient_s` (400 samples) before the window's first sample, the
    // rows after the command's activation only (`emit`'s `k < start_k` filter): the
    // same numbers, bit for bit, from the same slice.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let noise: Vec<f64> = (0..3000).map(|_| rng.random_range(-0.002..0.002)).collect();
    let x = |k: u64| -> f64 {
        let v = if k < 1050 {
            0.0
        } else {
            let t = (k - 1050) as f64 / 1000.0;
            10.0 + 3.0 * (-12.0 * t).exp() * (2.0 * std::f64::consts::PI * 40.0 * t).cos()
        };
        // On the count grid, as the harness records it.
        ((v + noise[k as usize]) * 65536.0).round() / 65536.0
    };
    let s = Signal::new(3000, x);
    let out = s.align(&cfg());
    let p = one_point(&out);
    let fit = p.ringdown.as_ref().expect("the ring is fitted");
    let start = p.first_sample;
    let lo = start.saturating_sub(400).max(1000);
    let raw: Vec<f64> = (lo..start).map(x).collect();
    let want = stagecal::analysis::fit_ringdown(&raw, 1000.0, p.mean[1].unwrap());
    assert_eq!(Some(fit), want.as_ref(), "window from {start}");
    // The fit found the ring: 40 Hz damped (f_n = 40.07 Hz for ζ = 12/(2π·40) ≈ 0.048).
    assert!((fit.natural_frequency_hz - 40.0).abs() < 1.0, "{fit:?}");
    // Deferred (replay fits on another thread): the point carries exactly those samples
    // instead of the fit, and fitting them gives the same fit, bit for bit.
    let mut a = stagecal::align::Aligner::new(session(), cfg());
    a.defer_ringdown();
    let mut deferred = feed(
        &mut a,
        s.frames(&[vec![700], vec![700], vec![700], vec![700]]),
    );
    deferred.extend(a.finish());
    let d = one_point(&deferred);
    assert_eq!(d.ringdown, None);
    let pending = d
        .pending_fit
        .as_ref()
        .expect("the ring-down is handed over");
    assert_eq!(pending.samples, raw);
    assert_eq!(pending.sample_rate_hz, 1000.0);
    assert_eq!(Some(pending.settled_um), p.mean[1]);
    assert_eq!(pending.fit().as_ref(), Some(fit));
    assert_eq!(
        (d.first_sample, d.samples, d.mean),
        (p.first_sample, p.samples, p.mean)
    );
}

/// The ideal step (window 1209 ..= 1508) with y = 1.5 + a·(−1)^k, a = 1/8 µm, and y
/// stepping up by `h` from row 1359 (150 rows into the window, a chunk boundary).
fn noisy_y_step(h: f64) -> Signal {
    let mut s = Signal::new(2200, step);
    for k in 0..2200usize {
        let alt = if k % 2 == 0 { 0.125 } else { -0.125 };
        s.ch[2][k] = Some(1.5 + alt + if k >= 1359 { h } else { 0.0 });
    }
    s
}

#[test]
fn the_window_check_band_on_another_channel_is_its_noise_band() {
    // `unsteady` over the 300 window rows for y: the 10-row chunk means are exactly 1.5
    // and 1.5 + h (five +a and five −a each), span h. First differences: 298 of (2a)² =
    // 1/16 and, at 1359, (h − 2a)². σ = √((298/16 + (h − 1/4)²)/(2·299)), band =
    // max(0.05, 8σ/√10):
    // - h = 457/1024 = 0.446289: σ = √(18.66353/598) = 0.176663, band = 0.446927 > h:
    //   steady, the point is kept (y's mean: 150 rows at 1.5, 150 at 1.5 + h, the ±a
    //   cancel). Dividing by 2·301 instead of 2·299 would give band 0.445439 < h;
    // - h = 29/64 = 0.453125: σ = √(18.66626/598) = 0.176676, band = 0.446969 < h:
    //   not steady. At the window's end (row 1528, 300 + guard 20 rows in) that sends
    //   the command back to settling from row 1529 with the smoothing ring emptied: the
    //   dwell test runs from 1529 + 150 + 10 = 1689, where x (exactly 10) passes at once,
    //   so the point is the window 1690 ..= 1989, over which y only alternates.
    let out = noisy_y_step(457.0 / 1024.0).align(&cfg());
    let p = one_point(&out);
    assert_eq!((p.first_sample, p.samples), (1209, 300));
    assert_eq!(p.mean[2], Some(1.5 + 457.0 / 2048.0));
    let out = noisy_y_step(29.0 / 64.0).align(&cfg());
    let p = one_point(&out);
    assert_eq!((p.first_sample, p.samples), (1690, 300));
    assert_eq!(p.mean[2], Some(1.5 + 29.0 / 64.0));
}

#[test]
fn idle_rows_take_the_fast_path_up_to_the_row_before_a_due_command() {
    // The ideal step in blocks of 100 per channel, with the command pushed before any
    // block (an operator's command logged ahead of the data). Rows are processed a
    // block (100 rows) at a time; a batch goes through the fast path when no command is
    // active and the pending one is not due by the batch's last row. The command is due
    // at row 1000 (T0 + 1 s): batches [0, 100) … [900, 1000) end at row 999 ≤ 999 ms:
    // fast, 1000 rows. [1000, 1100) holds it: row by row, until the point is final at
    // 1528 (inside [1500, 1600), row by row to its end); [1600, 1700) … [1900, 2000):
    // fast, 400 rows. 1400 in all, and the point is the ideal one.
    let (idle, out) = in_hundreds_command_first(&ideal());
    assert_eq!(idle, 1400);
    let p = one_point(&out);
    assert_eq!((p.first_sample, p.samples), (1209, 300));
}

/// `s` in blocks of 100 per channel with its commands pushed before any block; the
/// rows the idle fast path took and the outputs.
fn in_hundreds_command_first(s: &Signal) -> (u64, Vec<Output>) {
    let hundred = vec![100];
    let mut frames = s.frames(&[hundred.clone(), hundred.clone(), hundred.clone(), hundred]);
    frames.sort_by_key(|f| !matches!(f, Frame::Command { .. }));
    let mut a = Aligner::new(session(), cfg());
    let mut out = feed(&mut a, frames);
    let idle = a.idle_rows();
    out.extend(a.finish());
    (idle, out)
}

#[test]
fn an_over_range_reading_while_idle_is_reported_not_skipped() {
    // As above, with x = 600 µm (outside its ±500 µm range) at row 1850, after the
    // point: the batch [1800, 1900) holds a bad row, so it goes row by row and the
    // reading is reported (no command active: no command id); idle rows 1400 − 100.
    let mut s = ideal();
    s.ch[1][1850] = Some(600.0);
    let (idle, out) = in_hundreds_command_first(&s);
    assert_eq!(idle, 1300);
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(
        (e[0].code, e[0].command_id, e[0].channel),
        (EventCode::OverRange, None, Some(1))
    );
    assert_eq!(e[0].log_time, T0 + 1850 * NS);
    assert_eq!(points(&out).len(), 1);
}

#[test]
fn motion_in_the_guard_after_the_window_does_not_touch_the_point() {
    // The ideal step with x moving on by 1 µm from 1509, the first row after the window
    // 1209 ..= 1508 (the guard rows 1509 ..= 1528 only wait for a next command). The
    // capture's band check watches the window's rows only (`in_window`): the point is
    // the ideal one, x exactly 10. Watching the guard row too would see smoothed x reach
    // 10.1 at 1509, leave the 0.05 µm band and settle again elsewhere.
    let mut s = ideal();
    for k in 1509..2000 {
        s.ch[1][k] = Some(11.0);
    }
    let out = s.align(&cfg());
    let p = one_point(&out);
    assert_eq!((p.first_sample, p.samples), (1209, 300));
    assert_eq!(p.mean[1], Some(10.0));
}

#[test]
fn a_capture_whose_smoothed_output_spans_exactly_the_band_is_kept() {
    // band_um = 1/16 (dyadic, so the arithmetic is exact) and noise factor 0, so the band
    // is exactly 1/16 µm. x reads 10 + 5/8 at row 1300 alone, inside the window
    // 1209 ..= 1508: the smoothed values (sums of ten readings / 10) are 10 and
    // (100 + 5/8)/10 = 10.0625 exactly, a span of exactly the band, which is "in the
    // band" (`>` band leaves it). The window's 10-row chunk means span the same 1/16,
    // steady too. The point keeps the reading: x = (299·10 + 10.625)/300.
    let mut s = ideal();
    s.ch[1][1300] = Some(10.625);
    let c = CaptureConfig {
        band_um: 1.0 / 16.0,
        band_noise_factor: 0.0,
        ..cfg()
    };
    let out = s.align(&c);
    let p = one_point(&out);
    assert_eq!((p.first_sample, p.samples), (1209, 300));
    assert_eq!(p.mean[1], Some((299.0 * 10.0 + 10.625) / 300.0));
}

#[test]
fn a_command_inside_the_guard_after_a_full_window_still_cuts_it() {
    // Command 0's window 1209 ..= 1508 is final only 20 rows (guard_s) later, at 1528.
    // Command 1 at 1515 comes first: the window keeps the rows at least guard_s before
    // it, host time ≤ T0 + 1495 ms: 1209 ..= 1495, 287 samples (the y marker at 1508 is
    // out). Command 1 (x stays 10) settles 160 rows after 1515: window 1676 ..= 1975.
    let mut s = ideal();
    s.commands.push((1515, cmd(1)));
    let out = s.align(&cfg());
    assert!(events(&out).is_empty(), "{:?}", events(&out));
    let p = points(&out);
    assert_eq!(p.len(), 2);
    assert_eq!((p[0].first_sample, p[0].samples), (1209, 287));
    assert_eq!(p[0].mean[2], Some((287.0 * 1.5 + 1.0 / 128.0) / 287.0));
    assert_eq!((p[1].first_sample, p[1].samples), (1676, 300));
}

#[test]
fn a_run_of_over_range_readings_is_reported_once_a_new_run_again() {
    // x over range (600 µm) at 1850 and 1851, in range at 1852, over again at 1853,
    // after the point: one over_range event per run of consecutive bad rows (1850 and
    // 1853), none for 1851.
    let mut s = ideal();
    for k in [1850, 1851, 1853] {
        s.ch[1][k] = Some(600.0);
    }
    let out = s.align(&cfg());
    let e = events(&out);
    let at: Vec<u64> = e.iter().map(|e| (e.log_time - T0) / NS).collect();
    assert_eq!(at, [1850, 1853], "{e:?}");
    assert!(e
        .iter()
        .all(|e| e.code == "over_range" && e.channel == Some(1)));
    assert!(e[1].message.contains("at sample 1853"), "{}", e[1].message);
    assert_eq!(points(&out).len(), 1);
}

#[test]
fn a_window_with_a_gap_cut_by_the_next_command_reports_the_gap() {
    // The ideal step with z missing 1300 ..= 1309 (inside the window from 1209), and
    // command 1 at 1400 cutting the window to 1209 ..= 1380. `close` skips the
    // steadiness check of a spoiled window (its rows hold the gap's −∞) and reports the
    // gap: the "gap" event when it is met, and one for the window, no not_settled.
    let mut s = ideal();
    for k in 1300..1310 {
        s.ch[3][k] = None;
    }
    s.commands.push((1400, cmd(1)));
    let out = s.align(&cfg());
    let e = events(&out);
    assert!(e.iter().all(|e| e.code == "gap"), "{e:?}");
    assert_eq!(e.len(), 2, "{e:?}");
    assert!(e[1].message.contains("touches a gap"), "{}", e[1].message);
    // Command 0 gives no point; command 1 does.
    let p = points(&out);
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].command.command_id, 1);
}

#[test]
fn a_window_of_two_smoothing_chunks_is_checked_for_steadiness() {
    // min_window_s = 0.02 (20 rows, two 10-row chunks). The step alone (no markers),
    // window from 1209; command 1 at 1248 keeps the rows ≤ 1228 ms: 1209 ..= 1228, 20
    // rows, which is min_window_s. y steps 1.5 → 2.5 at 1219: chunk means 1.5 and 2.5,
    // span 1; σ = √(1/(2·19)) = 0.1622, band max(0.05, 8σ/√10) = 0.410 µm: unsteady, no
    // point for command 0. (`unsteady` needs at least two chunks to compare, and two
    // are enough.)
    let mut s = Signal::new(2400, step);
    for k in 1219..2400 {
        s.ch[2][k] = Some(2.5);
    }
    s.commands.push((1248, cmd(1)));
    let c = CaptureConfig {
        min_window_s: 0.02,
        ..cfg()
    };
    let out = s.align(&c);
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(
        (e[0].code, e[0].command_id),
        (EventCode::NotSettled, Some(0))
    );
    assert!(
        e[0].message.contains("the y reading moved by 1.000 µm")
            && e[0].message.contains("band 0.410 µm"),
        "{}",
        e[0].message
    );
    assert_eq!(points(&out).len(), 1);
}

#[test]
fn another_channel_spanning_exactly_its_band_is_steady() {
    // band_um = 1/16 and noise factor 0: every band is exactly 1/16 µm. y steps by
    // exactly 1/16 at 1359 (a chunk boundary of the window 1209 ..= 1508): its chunk
    // means are 1.5 and 1.5625, a span of exactly the band, which is steady (`>` band is
    // not): the point is kept where it is.
    let mut s = Signal::new(2000, step);
    for k in 1359..2000 {
        s.ch[2][k] = Some(1.5 + 1.0 / 16.0);
    }
    let c = CaptureConfig {
        band_um: 1.0 / 16.0,
        band_noise_factor: 0.0,
        ..cfg()
    };
    let out = s.align(&c);
    let p = one_point(&out);
    assert_eq!((p.first_sample, p.samples), (1209, 300));
    assert_eq!(p.mean[2], Some(1.5 + 1.0 / 32.0));
}

#[test]
fn a_one_sample_window_has_a_mean_and_no_sd() {
    // min_window_s = 0.001 (one row). Command 1 at 1229 keeps the rows ≤ 1209 ms of
    // command 0's window: 1209 alone. Its point has the readings of row 1209 as means
    // and no SD (n − 1 = 0: undefined, not 0 and not NaN).
    let mut s = Signal::new(2400, step);
    s.commands.push((1229, cmd(1)));
    let c = CaptureConfig {
        min_window_s: 0.001,
        ..cfg()
    };
    let out = s.align(&c);
    let p = points(&out);
    assert_eq!(
        (p[0].command.command_id, p[0].first_sample, p[0].samples),
        (0, 1209, 1)
    );
    assert_eq!(p[0].mean, [Some(32.0), Some(10.0), Some(1.5), Some(-2.25)]);
    assert_eq!(p[0].sd, [None; 4]);
}

#[test]
fn the_noise_band_counts_exactly_dwell_n_first_differences() {
    // x = 10 µm everywhere but a 1 µm spike at row 1010 (11 µm): first differences +1 at
    // 1010 and −1 at 1011, 0 elsewhere; smoothed x (mean of 10) is 10.1 at rows
    // 1010 ..= 1019 and 10 elsewhere. The command at 1000 moves nothing (2 µm, no motion
    // check); the dwell test starts at 1160, over smoothed rows 1011 ..= 1160: span 0.1 µm,
    // above band_um (0.05). The noise band counts the last 150 differences, rows
    // 1011 ..= 1160 at 1160: one of them is 1² (row 1011), σ = √(1/150/2) = 1/√300, band
    // = 8/√300/√10 = 0.146 µm ≥ 0.1: settled at 1160, window from 1161. Counting 149
    // (rows 1012 ..= 1160) there is no spike difference left: band 0.05 < 0.1, and the
    // settle waits until the spike's smoothed rows leave the dwell (1019 + 150 = 1169):
    // window from 1170.
    let s = Signal::new(2000, |k| if k == 1010 { 11.0 } else { 10.0 });
    let p = one_point(&s.align(&cfg())).clone();
    assert_eq!(p.first_sample, 1161);
    assert_eq!(p.samples, 300);
    assert_eq!(p.mean[1], Some(10.0));
}

#[test]
fn a_long_move_seen_late_on_the_input_waits_a_whole_dwell_from_there() {
    // Command 0 at 1000: 36° = 20 µm of input, a long move (a quarter, 5 µm, must show on
    // the input). x steps at 1010 and is steady from 1019 (smoothed); the input jumps
    // 32 → 52 µm only at 1300 (a sensor that lags, or a slow start of the screw). The
    // dwell counts from 1300 + 150 = 1450: the span test (smoothed x constant since 1019)
    // passes there at once: window from 1451. (Counting from 1300 − 150 would let the
    // dwell that already held pass at 1300: a window from 1301.)
    let long = ScrewCommand {
        target_deg: 36.0,
        ..cmd(0)
    };
    let mut s = Signal::new(2000, |k| if k < 1010 { 0.0 } else { 6.2 });
    s.commands = vec![(1000, long)];
    s.ch[0] = (0..2000u64)
        .map(|k| Some(if k < 1300 { 32.0 } else { 52.0 }))
        .collect();
    let p = one_point(&s.align(&cfg())).clone();
    assert_eq!(p.first_sample, 1451);
    assert_eq!(p.samples, 300);
    assert_eq!(p.mean[0], Some(52.0));
}
