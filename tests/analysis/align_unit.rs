//! Unit tests of the aligner (`src/align/`) on synthetic signals written in
//! `align_harness` (no simulator): every expected index, count and mean is derived by
//! hand in the comments there and here.

use super::align_harness;

use align_harness::*;
use rand::{Rng, SeedableRng};
use stagecal::align::{CaptureConfig, Output};
use stagecal::model::EventCode;
use stagecal::model::ScrewCommand;

#[test]
fn an_ideal_step_settles_at_the_hand_derived_sample() {
    // Command at 1000, x steps 0 → 10 at 1050. Smoothed x (mean of 10): 0 up to 1049,
    // (k − 1049) µm for 1050 ..= 1058, exactly 10 from 1059 on.
    // The dwell test runs from 1160. While the first difference at 1050 (10 µm) is among
    // the last 150 (k ≤ 1199) the noise band is 8·√(100/150/2)/√10 = 1.46 µm, but the
    // window of smoothed values still reaches back to 1050 where smoothed x ≤ 1 µm:
    // span ≥ 9 µm. From 1200 the band is 0.05 µm (all differences 0), and the span is
    // ≥ 1 µm while smoothed(1058) = 9 is inside (k − 149 ≤ 1058, k ≤ 1207).
    // At k = 1208 the dwell holds smoothed(1059 ..= 1208) = 10 exactly: span 0 → settled.
    // Window: samples 1209 ..= 1508 (300), final at 1528 (guard 20).
    let out = ideal().align(&cfg());
    let p = one_point(&out);
    assert_eq!(p.command, cmd(0));
    assert_eq!(p.command_ns, T0 + 1000 * NS);
    assert_eq!(p.first_sample, 1209);
    assert_eq!(p.samples, 300);
    assert_eq!(p.window_start_ns, T0 + 1209 * NS);
    assert!((p.settle_s - 0.209).abs() < 1e-12, "{}", p.settle_s);
    // Means, exact: input 32, x 10, z −2.25 (equal readings); y holds the markers at
    // 1209 and 1508 and not those at 1208 and 1509: (300·1.5 + 2/128)/300. A window one
    // sample early or late would hold 1/64 + 1/128 instead of 2/128.
    let y = (300.0 * 1.5 + 2.0 / 128.0) / 300.0;
    assert_eq!(p.mean, [Some(32.0), Some(10.0), Some(y), Some(-2.25)]);
    assert_eq!(p.sd[0], Some(0.0));
    assert_eq!(p.sd[1], Some(0.0));
    assert_eq!(p.sd[3], Some(0.0));
    // SD of y: two readings of 1.5 + 1/128 in 300, mean m = 1.5 + 1/19200:
    // SS = 2·(1/128 − 1/19200)² + 298·(1/19200)², SD = √(SS/299).
    let d: f64 = 1.0 / 19200.0;
    let ss = 2.0 * (1.0 / 128.0 - d) * (1.0 / 128.0 - d) + 298.0 * d * d;
    assert!((p.sd[2].unwrap() - (ss / 299.0).sqrt()).abs() < 1e-15);
}

#[test]
fn a_ring_down_delays_the_settle_until_the_ringing_stops() {
    // x = 10 + 4·e^(−(k−1050)/100)·cos(2π(k−1050)/16) µm for 1050 ≤ k < 1211, exactly
    // 10 from 1211 on (noise factor 0 here, so the band is 0.05 µm: the noise band is
    // tested on its own below). The last ringing sample, 1210, is 160 = 10 periods after
    // 1050: 4·e^(−1.6)·cos(20π) = 0.8076 µm, so smoothed(1219) = 10 + 0.0808 and any
    // dwell that holds row 1219 and a row ≥ 1220 (smoothed exactly 10) spans ≥ 0.08.
    // Dwells that end at or before 1219 lie in the ringing (a smoothed amplitude of
    // ≥ 0.8·0.47 µm): they span far more. The first dwell without 1219 is
    // 1220 ..= 1369: settled at 1369, window 1370 ..= 1669.
    let s = Signal::new(2200, |k| {
        if (1050..1211).contains(&k) {
            let t = (k - 1050) as f64;
            10.0 + 4.0 * (-t / 100.0).exp() * (2.0 * std::f64::consts::PI * t / 16.0).cos()
        } else {
            step(k)
        }
    });
    let c = CaptureConfig {
        band_noise_factor: 0.0,
        ..cfg()
    };
    let out = s.align(&c);
    let p = one_point(&out);
    assert_eq!(p.first_sample, 1370);
    assert_eq!(p.samples, 300);
    assert_eq!(p.mean[1], Some(10.0));
    assert!((p.settle_s - 0.370).abs() < 1e-12);
}

#[test]
fn a_creep_that_passes_the_dwell_and_then_leaves_the_band_settles_again() {
    // x = 10 + min(k − 1050, 600)·2⁻¹² µm from 1050: a creep of 2⁻¹² µm per sample that
    // stops at 1650. Smoothed x = 10 + (k − 1054.5)·2⁻¹² for 1059 ≤ k ≤ 1650.
    // A dwell of 150 smoothed values spans 149·2⁻¹² = 0.036 ≤ 0.05 µm (the differences
    // give a noise band of 8·2⁻¹²/√2/√10 = 0.0004 µm, below band_um), so the dwell passes
    // at 1208 as for the ideal step, and the window starts at 1209.
    // In the window the smoothed x keeps rising: it spans (k − 1209)·2⁻¹² > 0.05 first at
    // k = 1414 (205·2⁻¹² = 0.05005): not settled after all; the dwell restarts with
    // row 1414 and is complete 150 rows later (the smoothing ring is kept): the dwell
    // 1415 ..= 1564 spans 149·2⁻¹² again → window 1565 ..= 1864. There smoothed x spans
    // at most (600 − 510.5)·2⁻¹² = 0.022 µm, and the 10-sample chunk means span
    // (600 − 519.5)·2⁻¹² = 0.020 µm: the point stands.
    let unit = 1.0 / 4096.0;
    let s = Signal::new(2200, |k| {
        if k < 1050 {
            0.0
        } else {
            10.0 + (k - 1050).min(600) as f64 * unit
        }
    });
    let out = s.align(&cfg());
    let p = one_point(&out);
    assert_eq!(p.first_sample, 1565);
    assert_eq!(p.samples, 300);
    assert!((p.settle_s - 0.565).abs() < 1e-12);
    // Mean x: rows 1565 ..= 1649 have offsets 515 ..= 599 (85 rows, sum 47 345), rows
    // 1650 ..= 1864 have 600 (215 rows, 129 000): 10 + 176 345/300·2⁻¹².
    let want = 10.0 + 176_345.0 / 300.0 * unit;
    assert!((p.mean[1].unwrap() - want).abs() < 1e-12, "{:?}", p.mean[1]);
}

/// The ideal step with a second command (on the same axis) at sample `next`.
fn cut_at(next: u64) -> Vec<Output> {
    let mut s = ideal();
    s.commands.push((next, cmd(1)));
    s.align(&cfg())
}

#[test]
fn the_next_command_cuts_the_window_guard_s_before_it() {
    // Command 0's window starts at 1209. Command 1 at 1400: the window ends guard_s =
    // 20 ms before it, so it keeps the rows whose host time is ≤ T0 + 1380 ms:
    // 1209 ..= 1380, 172 samples. (With the guard's sign flipped it would keep every row
    // up to 1399, 191.) Command 1 (x stays at 10) settles at 1400 + 160: window 1561 ..=
    // 1860, 300 samples.
    let out = cut_at(1400);
    assert!(events(&out).is_empty(), "{:?}", events(&out));
    let p = points(&out);
    assert_eq!(p.len(), 2);
    assert_eq!((p[0].command.command_id, p[0].first_sample), (0, 1209));
    assert_eq!(p[0].samples, 172);
    // The y marker at 1209 is inside, the one at 1508 is not: (172·1.5 + 1/128)/172.
    assert_eq!(p[0].mean[2], Some((172.0 * 1.5 + 1.0 / 128.0) / 172.0));
    assert_eq!((p[1].command.command_id, p[1].first_sample), (1, 1561));
    assert_eq!(p[1].samples, 300);
    assert_eq!(p[1].mean[1], Some(10.0));
}

#[test]
fn a_window_cut_to_min_window_s_is_kept_and_one_sample_less_is_dropped() {
    // Command 1 at 1328: rows 1209 ..= 1308 are ≥ 20 ms before it, 100 = min_window_s:
    // the point is kept with 100 samples.
    let out = cut_at(1328);
    let p = points(&out);
    assert!(events(&out).is_empty(), "{:?}", events(&out));
    assert_eq!((p[0].command.command_id, p[0].samples), (0, 100));
    // At 1327: 99 rows, below min_window_s: command 0 gives no point, with a warning.
    let out = cut_at(1327);
    let p = points(&out);
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].command.command_id, 1);
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(e[0].code, "window_short");
    assert_eq!(e[0].command_id, Some(0));
    assert_eq!(e[0].log_time, T0 + 1327 * NS);
    assert!(
        e[0].message
            .contains("only 0.099 s of stable data before the next command")
            && e[0].message.contains("capture.min_window_s = 0.1"),
        "{}",
        e[0].message
    );
}

/// x = 10 ± 1 µm in a square wave of 40 samples from 1050 until `end`, then 10.
fn square_until(end: u64) -> Signal {
    Signal::new(3200, move |k| {
        if (1050..end).contains(&k) {
            if ((k - 1050) / 20) % 2 == 0 {
                11.0
            } else {
                9.0
            }
        } else {
            step(k)
        }
    })
}

#[test]
fn a_command_that_never_settles_times_out() {
    // timeout_s = 1: with the square wave running to the end of the data every dwell
    // spans 2 µm (smoothed ±1 plateaus; noise factor 0). At row 2001 the command is
    // 1.001 s old: "not settled", no point.
    let c = CaptureConfig {
        band_noise_factor: 0.0,
        timeout_s: 1.0,
        ..cfg()
    };
    let out = square_until(u64::MAX).align(&c);
    assert!(points(&out).is_empty());
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(e[0].code, "not_settled");
    assert_eq!(e[0].command_id, Some(0));
    assert_eq!(e[0].log_time, T0 + 1000 * NS);
    assert!(
        e[0].message.contains("did not settle within 1 s"),
        "{}",
        e[0].message
    );
    // At the limit. The square wave ends at `end`; the last square sample is ±1 µm off,
    // so smoothed(end + 8) is 0.1 µm off and the first dwell without it ends at
    // end + 158 (as for the ring-down). end = 1842: settled at row 2000, exactly 1 s
    // after the command, which is not more than timeout_s: a point at 2001.
    let p = one_point(&square_until(1842).align(&c)).clone();
    assert_eq!(p.first_sample, 2001);
    // end = 1843: it would settle at 2001, but at 2001 the command is past timeout_s.
    let out = square_until(1843).align(&c);
    assert!(points(&out).is_empty());
    assert_eq!(events(&out)[0].code, "not_settled");
}

/// x = 10 + p(k) everywhere with p = (+1, +1, −1, −1) µm by k mod 4, and no step: the
/// command at 1000 moves nothing.
fn noisy() -> Signal {
    Signal::new(2600, |k| if k % 4 < 2 { 11.0 } else { 9.0 })
}

#[test]
fn noise_widens_the_band_by_band_noise_factor() {
    // Smoothed x: a sum of 10 consecutive p is two full periods (0) plus two more
    // samples: +2, 0 or −2 µm, so smoothed x ∈ {10.2, 10, 9.8} and every dwell spans
    // 0.4 µm, far more than band_um. The first differences alternate 0 and ±2 µm: over
    // 150 of them rms(Δ)² = 75·4/150 = 2, σ = √(2/2) = 1 µm, and the noise band is
    // factor · 1/√10. It covers 0.4 µm for factor ≥ 0.4·√10 = 1.265.
    // factor 1.3: band 0.411 ≥ 0.4: settled at the first dwell test, 1160; window
    // 1161 ..= 1460, 75 whole periods: mean exactly 10. (The 10-sample chunk means of the
    // window, from phases 1 and 3 of p, are all exactly 10.)
    let c = |f: f64| CaptureConfig {
        band_noise_factor: f,
        timeout_s: 1.0,
        ..cfg()
    };
    let out = noisy().align(&c(1.3));
    let p = one_point(&out);
    assert_eq!(p.first_sample, 1161);
    assert_eq!(p.samples, 300);
    assert_eq!(p.mean[1], Some(10.0));
    // SD of x: 300 readings of ±1 about 10: √(300/299).
    assert!((p.sd[1].unwrap() - (300.0f64 / 299.0).sqrt()).abs() < 1e-12);
    // factor 1.2: band 0.379 < 0.4: it never settles.
    let out = noisy().align(&c(1.2));
    assert!(points(&out).is_empty());
    assert_eq!(events(&out)[0].code, "not_settled");
    // The default 8 (band 2.53 µm) settles the same way as 1.3.
    assert_eq!(one_point(&noisy().align(&cfg())).first_sample, 1161);
}

#[test]
fn a_gap_inside_the_window_drops_the_point() {
    // The ideal step (window 1209 ..= 1508) with ai3 (z) missing samples 1300 ..= 1309:
    // one "gap" event when the gap is met (naming the command), one when the window is
    // dropped, and no point.
    let mut s = ideal();
    for k in 1300..1310 {
        s.ch[3][k] = None;
    }
    let out = s.align(&cfg());
    assert!(points(&out).is_empty());
    let e = events(&out);
    assert_eq!(e.len(), 2, "{e:?}");
    for e in &e {
        assert_eq!(e.code, "gap");
        assert_eq!(e.channel, Some(3));
        assert_eq!(e.command_id, Some(0));
        assert_eq!(e.log_time, T0 + 1300 * NS);
    }
    assert!(e[0].message.contains("samples missing from sample 1300"));
    assert!(
        e[1].message
            .contains("touches a gap (missing samples) on /daq/ai3 at sample 1300"),
        "{}",
        e[1].message
    );
}

#[test]
fn a_gap_on_the_last_window_sample_drops_the_point_one_after_it_does_not() {
    let with_gap = |k: usize| {
        let mut s = ideal();
        s.ch[3][k] = None;
        s.align(&cfg())
    };
    // 1508 is the window's last sample.
    let out = with_gap(1508);
    assert!(points(&out).is_empty());
    assert_eq!(events(&out).len(), 2);
    // 1509 is after it (inside the guard): the point stands, the gap is still reported.
    let out = with_gap(1509);
    let p = points(&out);
    assert_eq!(p.len(), 1);
    assert_eq!((p[0].first_sample, p[0].samples), (1209, 300));
    assert_eq!(p[0].mean[3], Some(-2.25));
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!((e[0].code, e[0].log_time), (EventCode::Gap, T0 + 1509 * NS));
}

#[test]
fn an_over_range_sample_inside_the_window_drops_the_point() {
    // y reads 600 µm (its range is ±500) at sample 1400, inside the window.
    let mut s = ideal();
    s.ch[2][1400] = Some(600.0);
    let out = s.align(&cfg());
    assert!(points(&out).is_empty());
    let e = events(&out);
    assert_eq!(e.len(), 2, "{e:?}");
    for e in &e {
        assert_eq!(e.code, "over_range");
        assert_eq!(e.channel, Some(2));
        assert_eq!(e.command_id, Some(0));
        assert_eq!(e.log_time, T0 + 1400 * NS);
    }
    assert!(
        e[0].message
            .contains("outside its range [-500, 500] µm at sample 1400"),
        "{}",
        e[0].message
    );
    assert!(
        e[1].message
            .contains("touches an over-range sample on /daq/ai2 at sample 1400"),
        "{}",
        e[1].message
    );
    // An over-range reading of the output itself at 1208, the row at which the dwell
    // would have passed, restarts the settle search: the smoothing ring is cleared and
    // refilled from 1209 (first smoothed value at 1218), the dwell test runs from
    // 1209 + 150 + 10 = 1369, where the dwell 1220 ..= 1369 is all 10: window
    // 1370 ..= 1669. The over-range row is reported once.
    let mut s = ideal();
    s.ch[1][1208] = Some(600.0);
    let out = s.align(&cfg());
    let p = points(&out);
    assert_eq!(p.len(), 1, "{:?}", events(&out));
    assert_eq!(p[0].first_sample, 1370);
    assert_eq!(p[0].mean[1], Some(10.0));
    let e = events(&out);
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!((e[0].code, e[0].channel), (EventCode::OverRange, Some(1)));
}

/// Every scenario above, for the split test.
fn scenarios() -> Vec<(&'static str, Signal, CaptureConfig)> {
    let f0 = CaptureConfig {
        band_noise_factor: 0.0,
        timeout_s: 1.0,
        ..cfg()
    };
    let mut gap = ideal();
    for k in 1300..1310 {
        gap.ch[3][k] = None;
    }
    let mut over = ideal();
    over.ch[2][1400] = Some(600.0);
    let mut cut = ideal();
    cut.commands.push((1400, cmd(1)));
    let mut short = ideal();
    short.commands.push((1327, cmd(1)));
    let creep = Signal::new(2200, |k| {
        if k < 1050 {
            0.0
        } else {
            10.0 + (k - 1050).min(600) as f64 / 4096.0
        }
    });
    let ring = Signal::new(2200, |k| {
        if (1050..1211).contains(&k) {
            let t = (k - 1050) as f64;
            10.0 + 4.0 * (-t / 100.0).exp() * (2.0 * std::f64::consts::PI * t / 16.0).cos()
        } else {
            step(k)
        }
    });
    vec![
        ("ideal", ideal(), cfg()),
        ("ring-down", ring, f0.clone()),
        ("creep", creep, cfg()),
        ("cut", cut, cfg()),
        ("short", short, cfg()),
        ("timeout", square_until(u64::MAX), f0.clone()),
        ("square-1842", square_until(1842), f0),
        (
            "noise",
            noisy(),
            CaptureConfig {
                band_noise_factor: 1.3,
                ..cfg()
            },
        ),
        ("gap", gap, cfg()),
        ("over-range", over, cfg()),
    ]
}

#[test]
fn every_block_split_gives_the_same_outputs() {
    // Fixed seed: the same 40 cuts every run. Half the cuts use one size sequence for
    // every channel, half a different one per channel; sizes are tiny (1–8 samples) or
    // up to several hundred. Because the blocks arrive on the exact clock line, the host
    // times are exact whatever the cut, so *everything* must be equal: points (indices,
    // means, SDs, timing, ring-down fits) and events (codes, messages, times).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
    for (name, s, c) in scenarios() {
        let want = s.align(&c);
        assert!(!want.is_empty(), "{name}");
        for case in 0..40 {
            let sizes = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<usize> {
                let max = if rng.random_bool(0.5) { 8 } else { 700 };
                let n = rng.random_range(1..12);
                (0..n).map(|_| rng.random_range(1..=max)).collect()
            };
            let cut: [Vec<usize>; 4] = if case % 2 == 0 {
                let one = sizes(&mut rng);
                [one.clone(), one.clone(), one.clone(), one]
            } else {
                [
                    sizes(&mut rng),
                    sizes(&mut rng),
                    sizes(&mut rng),
                    sizes(&mut rng),
                ]
            };
            let got = s.align_cut(&c, &cut);
            assert_eq!(got, want, "{name}, case {case}, cut {cut:?}");
        }
        // And one sample per block.
        let ones = vec![1usize];
        let got = s.align_cut(&c, &[ones.clone(), ones.clone(), ones.clone(), ones]);
        assert_eq!(got, want, "{name}, one sample per block");
    }
}

#[test]
fn a_long_move_is_settled_only_once_the_input_has_moved() {
    // Command 0 at 1000 commands 36° = 20 µm of input (pitch 200 µm), a long move. x
    // steps at 1050 as in `ideal`. With the input standing still at 32 µm the output's
    // settle is never accepted (the move has not been seen; before the fix it was,
    // at 1208, the previous position of a slow-starting move): no point, a warning.
    let long = ScrewCommand {
        target_deg: 36.0,
        ..cmd(0)
    };
    let mut still = Signal::new(2000, step);
    still.commands = vec![(1000, long.clone())];
    let out = still.align(&cfg());
    assert!(points(&out).is_empty(), "{:?}", points(&out));
    assert_eq!(events(&out).len(), 1, "{:?}", events(&out));
    assert_eq!(events(&out)[0].code, "not_settled");
    // The input moving 20 µm at 1050 (a quarter is 5 µm: seen at 1050): the dwell counts
    // from 1050 + 150 = 1200 at the earliest, later than the ideal step's 1160, and the
    // span test passes at 1208 as there: the same window 1209 ..= 1508.
    let mut moving = Signal::new(2000, step);
    moving.commands = vec![(1000, long)];
    moving.ch[0] = (0..2000u64)
        .map(|k| Some(if k < 1050 { 32.0 } else { 52.0 }))
        .collect();
    let out = moving.align(&cfg());
    let p = one_point(&out);
    assert_eq!(p.first_sample, 1209);
    assert_eq!(p.samples, 300);
}

/// The aligner's `activity()` after every row of `s` (fed one sample per block, so a
/// row completes with each z block): `(row, activity)`.
fn activity_by_row(s: &Signal) -> Vec<(u64, Option<stagecal::align::Activity>)> {
    let mut a = Aligner::new(session(), cfg());
    let one = vec![1usize];
    let mut seen = Vec::new();
    for f in s.frames(&[one.clone(), one.clone(), one.clone(), one]) {
        let row = match &f {
            Frame::Block { block, .. } if block.channel == 3 => Some(block.first_sample),
            _ => None,
        };
        feed(&mut a, [f]);
        if let Some(k) = row {
            seen.push((k, a.activity()));
        }
    }
    seen
}

#[test]
fn activity_follows_the_command_from_the_move_to_the_capture() {
    use stagecal::align::{Activity, ActivityPhase};
    // The ideal step (command at 1000, settled at row 1208, window 1209 ..= 1508, final
    // at 1528: `an_ideal_step_settles_at_the_hand_derived_sample`).
    // - Before row 1000 no command is active: None.
    // - From row 1000 the command is in hand. The dwell test runs from row
    //   1000 + 150 + 10 = 1160: after rows 1000 ..= 1158 (the next row below 1160) it is
    //   moving, after rows 1159 ..= 1207 settling.
    // - After row 1208 it captures with the band 0.05 µm; after row k the window holds
    //   k + 1 − 1209 of its 300 rows: 0 after 1208, 1/2 after 1358, all after 1508 and
    //   until the guard ends (shown as 1, not more).
    // - After row 1528 the point is out: None.
    let seen = activity_by_row(&ideal());
    let at = |k: u64| seen[k as usize].1;
    assert_eq!(seen.len(), 2000);
    assert!(seen.iter().enumerate().all(|(i, (k, _))| *k == i as u64));
    let state = |phase, band_um, window_fraction| {
        Some(Activity {
            command_id: 0,
            phase,
            band_um,
            window_fraction,
        })
    };
    let moving = state(ActivityPhase::Moving, None, None);
    let settling = state(ActivityPhase::Settling, None, None);
    let capturing = |f: f64| state(ActivityPhase::Capturing, Some(0.05), Some(f));
    assert_eq!(at(0), None);
    assert_eq!(at(999), None);
    assert_eq!(at(1000), moving);
    assert_eq!(at(1158), moving);
    assert_eq!(at(1159), settling);
    assert_eq!(at(1207), settling);
    assert_eq!(at(1208), capturing(0.0));
    assert_eq!(at(1209), capturing(1.0 / 300.0));
    assert_eq!(at(1358), capturing(0.5));
    assert_eq!(at(1507), capturing(299.0 / 300.0));
    assert_eq!(at(1508), capturing(1.0));
    assert_eq!(at(1527), capturing(1.0));
    assert_eq!(at(1528), None);
    assert_eq!(at(1999), None);
}

#[test]
fn a_long_move_is_moving_until_the_input_has_moved() {
    use stagecal::align::ActivityPhase;
    // 36° (20 µm of input) from 1000: the input standing still, the command stays
    // "moving" past the dwell (1160) however still the output is, until it times out;
    // with the input stepping 20 µm at 1050 (seen there), the dwell counts from
    // 1050 + 150 = 1200: moving after row 1198, settling after 1199, capturing from
    // 1208 as for the small step.
    let long = ScrewCommand {
        target_deg: 36.0,
        ..cmd(0)
    };
    let mut still = Signal::new(2000, step);
    still.commands = vec![(1000, long.clone())];
    let seen = activity_by_row(&still);
    let phase =
        |seen: &[(u64, Option<stagecal::align::Activity>)], k: usize| seen[k].1.map(|a| a.phase);
    assert_eq!(phase(&seen, 1500), Some(ActivityPhase::Moving));
    assert_eq!(phase(&seen, 1999), Some(ActivityPhase::Moving));
    let mut moving = still.clone();
    moving.ch[0] = (0..2000u64)
        .map(|k| Some(if k < 1050 { 32.0 } else { 52.0 }))
        .collect();
    let seen = activity_by_row(&moving);
    assert_eq!(phase(&seen, 1049), Some(ActivityPhase::Moving));
    assert_eq!(phase(&seen, 1198), Some(ActivityPhase::Moving));
    assert_eq!(phase(&seen, 1199), Some(ActivityPhase::Settling));
    assert_eq!(phase(&seen, 1208), Some(ActivityPhase::Capturing));
}
