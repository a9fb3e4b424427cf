//! The spectrum, the dominant frequency, the envelope's peak, the spectral peak and the
//! log-envelope decay, each on a signal whose answer is known by construction.

use super::*;

fn close(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} ± {tol:e}"
    );
}

/// `A·e^(−σt)·cos(2πft + φ)` at `t = k/fs`, `k = 0..n`.
fn ring(n: usize, fs: f64, f: f64, sigma: f64, a: f64, phi: f64) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let t = k as f64 / fs;
            a * (-sigma * t).exp() * (2.0 * PI * f * t + phi).cos()
        })
        .collect()
}

#[test]
fn the_zero_padded_spectrum_is_the_dft_of_the_padded_input() {
    // X_k = Σ_j x_j e^(−2πi jk/8) over the 5 samples (the 3 zeros add nothing).
    let x = [1.0, -2.0, 0.5, 3.0, -1.5];
    let got = spectrum(&x, 8);
    assert_eq!(got.len(), 5);
    for (k, gk) in got.iter().enumerate() {
        let want: Complex<f64> = x
            .iter()
            .enumerate()
            .map(|(j, v)| Complex::from_polar(*v, -2.0 * PI * (j * k) as f64 / 8.0))
            .sum();
        assert!((gk - want).norm() < 1e-12, "bin {k}: {gk} vs {want}");
    }
    // Bin 0 is the sum: 1 − 2 + 0.5 + 3 − 1.5 = 1; bin 4 the alternating sum:
    // 1 + 2 + 0.5 − 3 − 1.5 = −1.
    assert!((got[0] - Complex::new(1.0, 0.0)).norm() < 1e-15);
    assert!((got[4] - Complex::new(-1.0, 0.0)).norm() < 1e-15);
}

#[test]
fn demodulation_multiplies_by_the_conjugate_phasor() {
    // f = fs/4: e^(−2πi k/4) = 1, −i, −1, i.
    let z = demodulate(&[1.0, 2.0, 3.0, 4.0], 8.0, 2.0);
    let want = [
        Complex::new(1.0, 0.0),
        Complex::new(0.0, -2.0),
        Complex::new(-3.0, 0.0),
        Complex::new(0.0, 4.0),
    ];
    for (g, w) in z.iter().zip(want) {
        assert!((g - w).norm() < 1e-14, "{g} vs {w}");
    }
}

#[test]
fn the_dominant_frequency_is_a_narrow_peak_over_an_offset_a_ramp_and_a_step() {
    // 1000 samples at 1024 Hz, zero-padded to 1024: bins 1 Hz apart. A ring at 100 Hz of
    // 1e-3 on an offset of 150 and a ramp of 1000 over the buffer: with the line through
    // the end samples removed, the ramp and the offset vanish (the box they would make
    // in the zero padding leaks ~1e5 into every bin). Then a step of 0.5 at sample 400
    // (the release, a 1/f spectrum far stronger than the ring below 100 Hz): the ring
    // still stands highest above its neighbourhood.
    let fs = 1024.0;
    let r = ring(1000, fs, 100.0, 0.0, 1e-3, 0.3);
    let ramp: Vec<f64> = r
        .iter()
        .enumerate()
        .map(|(k, v)| v + 150.0 + k as f64)
        .collect();
    assert_eq!(dominant_frequency(&ramp, fs), Some(100.0));
    let stepped: Vec<f64> = r
        .iter()
        .enumerate()
        .map(|(k, v)| 50.0 * v + if k < 400 { -0.5 } else { 0.0 })
        .collect();
    assert_eq!(dominant_frequency(&stepped, fs), Some(100.0));
    // The same ring at 300 Hz and 37 Hz, and another sample rate (bins fs/m apart).
    let r = ring(1000, fs, 300.0, 5.0, 1.0, 0.0);
    assert_eq!(dominant_frequency(&r, fs), Some(300.0));
    let r = ring(1000, fs, 37.0, 5.0, 1.0, 1.0);
    assert_eq!(dominant_frequency(&r, fs), Some(37.0));
    let r = ring(2000, 2048.0, 300.0, 5.0, 1.0, 0.0);
    assert_eq!(dominant_frequency(&r, 2048.0), Some(300.0));
}

#[test]
fn a_strong_broad_hump_loses_to_a_weaker_narrow_peak() {
    // A strongly damped mode at 60 Hz (σ = 150/s: ζ ≈ 0.37, a hump ~50 Hz wide) of
    // amplitude 5, and a ring at 250 Hz (σ = 2/s, ~1 Hz wide) of amplitude 0.03: the hump
    // holds the most power, the ring the highest ratio to its neighbourhood.
    let fs = 1024.0;
    let hump = ring(1024, fs, 60.0, 150.0, 5.0, 0.0);
    let peak = ring(1024, fs, 250.0, 2.0, 0.03, 0.0);
    let r: Vec<f64> = hump.iter().zip(&peak).map(|(a, b)| a + b).collect();
    let x = spectrum(&r, 1024);
    let strongest = (1..512)
        .max_by(|a, b| x[*a].norm_sqr().total_cmp(&x[*b].norm_sqr()))
        .unwrap();
    assert!((55..=65).contains(&strongest), "{strongest}");
    assert_eq!(dominant_frequency(&r, fs), Some(250.0));
}

#[test]
fn a_constant_or_a_straight_line_has_no_dominant_frequency() {
    assert_eq!(dominant_frequency(&[3.0; 100], 1000.0), None);
    let line: Vec<f64> = (0..100).map(|k| 0.25 * k as f64 - 7.0).collect();
    assert_eq!(dominant_frequency(&line, 1000.0), None);
}

#[test]
fn the_envelope_peaks_at_the_windows_first_full_period_of_the_ring() {
    // 40 samples of rest, then a ring of period 8 samples (fs/8) decaying: the one-period
    // window of largest demodulated sum starts where the ring does.
    let fs = 800.0;
    let mut r = vec![0.0; 40];
    r.extend(ring(200, fs, 100.0, 20.0, 1.0, 0.4));
    assert_eq!(envelope_peak(&r, fs, 100.0, 8), Some(40));
    // No ring at all: every window sums to 0, and the earliest is taken.
    assert_eq!(envelope_peak(&[0.0; 50], fs, 100.0, 8), Some(0));
    // A ring that grows, then stops: the last full period before it stops.
    let mut r: Vec<f64> = ring(80, fs, 100.0, -20.0, 1.0, 0.0);
    r.extend(vec![0.0; 30]);
    assert_eq!(envelope_peak(&r, fs, 100.0, 8), Some(72));
    // Shorter than a period: none; exactly a period: the one window.
    assert_eq!(envelope_peak(&r[..7], fs, 100.0, 8), None);
    assert_eq!(envelope_peak(&r[..8], fs, 100.0, 8), Some(0));
}

#[test]
fn the_spectral_peak_interpolates_between_bins() {
    // 256 samples at 1024 Hz padded to 1024: bins 1 Hz apart. On a bin the neighbours are
    // equal and the parabola's vertex is the bin; between bins it moves toward the
    // larger neighbour. A parabola through a sinc-shaped main lobe is biased by a few
    // hundredths of a bin, far less than the 0.3 bin offsets here.
    let fs = 1024.0;
    for f in [100.0, 100.3, 99.7, 250.45] {
        let seg: Vec<f64> = ring(256, fs, f, 0.0, 1.0, 0.2)
            .iter()
            .map(|v| v + 40.0)
            .collect();
        let got = spectral_peak(&seg, fs, f * 1.1).unwrap();
        close(got, f, 0.05, &format!("{f} Hz"));
    }
    // A guess 40 % off: the search stays within ±20 % of it (112..168 Hz), where the
    // largest magnitude is the ring's sidelobe at 100 + 4·3.5 = 114 Hz (lobes fs/256 =
    // 4 Hz wide).
    let seg = ring(256, fs, 100.0, 0.0, 1.0, 0.0);
    let got = spectral_peak(&seg, fs, 140.0).unwrap();
    assert!((112.0..=116.0).contains(&got), "{got}");
}

#[test]
fn the_spectral_peak_search_stays_inside_the_spectrum() {
    // A guess at Nyquist (512 Hz, 1.2 × that is bin 615): the search ends at bin
    // m/2 − 1 = 511, whose neighbour m/2 exists; a guess near 0: it starts at bin 1.
    let fs = 1024.0;
    let seg = ring(256, fs, 480.0, 0.0, 1.0, 0.0);
    let got = spectral_peak(&seg, fs, 512.0).unwrap();
    // (The image at −480 Hz, 64 Hz away across Nyquist, pulls it by < 0.1 Hz.)
    close(got, 480.0, 0.1, "near Nyquist");
    let seg = ring(256, fs, 2.0, 0.0, 1.0, 0.0);
    assert!(spectral_peak(&seg, fs, 0.5).is_some_and(|f| f > 0.0 && f < 4.0));
}

#[test]
fn the_log_envelope_slope_is_the_decay_rate() {
    // A ring at fs/16 decaying at σ = 30/s: the one-period demodulated average of
    // e^(−σt)cos(ωt + φ) is e^(−σt) times a constant (plus a double-frequency term that
    // a whole period nearly cancels), so its log falls with slope −σ.
    let fs = 1600.0;
    let seg = ring(800, fs, 100.0, 30.0, 2.0, 0.9);
    let s = log_envelope_decay(&seg, fs, 100.0, 16, 0.0).unwrap();
    close(s, 30.0, 0.03, "σ, noise-free");
    // Another sample rate and period (the time axis is in seconds, not samples).
    let seg = ring(1600, 3200.0, 100.0, 30.0, 2.0, 0.9);
    let s = log_envelope_decay(&seg, 3200.0, 100.0, 32, 0.0).unwrap();
    close(s, 30.0, 0.03, "σ at 3200 Hz");
}

#[test]
fn the_envelope_is_read_only_while_it_stands_above_the_noise() {
    // σ = 30/s over 0.5 s: the envelope falls from 2 to 2·e^(−15) = 6e-7. A noise SD of
    // 0.05 puts the floor at 8 · 2 · 0.05 / √16 = 0.2, reached at t = ln(10)/30 = 77 ms:
    // about 15 envelope points (every 8 samples = 5 ms) above it. Below the floor the
    // envelope here is still exact, so the slope is the same; a floor above the peak
    // leaves no point and no estimate.
    let fs = 1600.0;
    let seg = ring(800, fs, 100.0, 30.0, 2.0, 0.9);
    let s = log_envelope_decay(&seg, fs, 100.0, 16, 0.05).unwrap();
    close(s, 30.0, 0.05, "σ above a floor");
    assert_eq!(log_envelope_decay(&seg, fs, 100.0, 16, 1.0), None);
    // The floor at 0.2 with a ring whose envelope is 0.2 after two half-periods: fewer
    // than 3 points above it.
    let short = ring(800, fs, 100.0, 230.0, 0.33, 0.0);
    assert_eq!(log_envelope_decay(&short, fs, 100.0, 16, 0.05), None);
}

fn prefix_of(power: &[f64]) -> Vec<f64> {
    std::iter::once(0.0)
        .chain(power.iter().scan(0.0, |acc, p| {
            *acc += p;
            Some(*acc)
        }))
        .collect()
}

#[test]
fn the_background_by_hand() {
    // Power p_j = j over 64 bins: a band lo..=hi has the mean (lo + hi) / 2.
    let power: Vec<f64> = (0..64).map(|j| j as f64).collect();
    let prefix = prefix_of(&power);
    // k = 20: left ⌈12.5⌉..=⌊15.38⌋ = 13..=15 (mean 14), right 26..=32 (mean 29): 14.
    assert_eq!(background(&prefix, 20), Some(14.0));
    // k = 10: left ⌈6.25⌉..=⌊7.69⌋ = 7..=7, one bin: no background.
    assert_eq!(background(&prefix, 10), None);
    // k = 13: left 9..=10 (mean 9.5), right 17..=20 (18.5): 9.5.
    assert_eq!(background(&prefix, 13), Some(9.5));
    // k = 45: left 29..=34 (31.5); right ⌈58.5⌉ = 59..=⌊72⌋, cut at bin 63: 59..=63
    // (mean 61): 31.5. k = 50: right 65..: beyond the last bin, the left alone,
    // 32..=38 (35).
    assert_eq!(background(&prefix, 45), Some(31.5));
    assert_eq!(background(&prefix, 50), Some(35.0));
    // k = 40: right 52..=63 (cut from 64; mean 57.5), left 25..=30 (27.5).
    assert_eq!(background(&prefix, 40), Some(27.5));
    // Decreasing power (p_j = 100 − j): the right band is the lower one. k = 20: left
    // 13..=15 → 86, right 26..=32 → 71.
    let down: Vec<f64> = (0..64).map(|j| 100.0 - j as f64).collect();
    assert_eq!(background(&prefix_of(&down), 20), Some(71.0));
    assert_eq!(background(&[], 3), None);
    assert_eq!(background(&[0.0], 3), None);
}

#[test]
fn the_background_of_every_bin_against_a_direct_sum() {
    // The mean over each band summed term by term, for 1000 bins of pseudo-random power.
    let mut s: u64 = 12_345;
    let power: Vec<f64> = (0..1000)
        .map(|_| {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (s >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect();
    let prefix = prefix_of(&power);
    let mean = |lo: usize, hi: usize| -> Option<f64> {
        let hi = hi.min(999);
        if hi <= lo {
            return None;
        }
        Some(power[lo..=hi].iter().sum::<f64>() / (hi - lo + 1) as f64)
    };
    for k in 1..1000usize {
        let left = mean((k * 10).div_ceil(16), k * 10 / 13);
        let right = mean((k * 13).div_ceil(10), k * 16 / 10);
        let want = match (left, right) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (Some(a), None) => Some(a),
            _ => None,
        };
        let got = background(&prefix, k);
        match (got, want) {
            (Some(g), Some(w)) => assert!((g - w).abs() <= 1e-12 * w, "bin {k}: {g} vs {w}"),
            _ => assert_eq!(got, want, "bin {k}"),
        }
    }
}

#[test]
fn the_most_prominent_bin_by_hand() {
    // Flat power 1 with a peak of 50 at bin 20: its ratio is 50, every other bin's ≤ 1
    // (or about 1.05 beside the peak, whose band holds it: 1 / mean(…) < 1).
    let mut power = vec![1.0; 64];
    power[20] = 50.0;
    assert_eq!(most_prominent(&power), Some(20));
    // Two equal peaks (20 and 40, each over a flat background): the lower bin.
    power[40] = 50.0;
    assert_eq!(most_prominent(&power), Some(20));
    // A peak over silence: a zero background, an infinite ratio.
    let mut lone = vec![0.0; 64];
    lone[30] = 1e-9;
    assert_eq!(most_prominent(&lone), Some(30));
    // …above any finite one: flat 1 up to bin 33 with the peak of 50 at 20, silence
    // above. The bins whose right band lies in the silence win, not bin 20.
    let mut edge = vec![0.0; 64];
    edge[..34].fill(1.0);
    edge[20] = 50.0;
    let k = most_prominent(&edge).unwrap();
    assert_eq!(background(&prefix_of(&edge), k), Some(0.0), "bin {k}");
    assert_ne!(k, 20);
    // Bin 0 (the mean) is never the answer; no power at all, none.
    let mut dc = vec![1.0; 64];
    dc[0] = 1e9;
    assert_ne!(most_prominent(&dc), Some(0));
    assert_eq!(most_prominent(&[0.0; 64]), None);
    // A broad hump (a triangle of height 40 and half-width 15 bins about bin 20, over a
    // floor of 1: 41 at its top, the strongest bin) and a narrow line of 30 at bin 100
    // over the floor: the hump's ratios are at most 22.3 (bin 27, where its flank falls
    // into a right band of floor), the line's 30.
    let mut hump: Vec<f64> = (0..128)
        .map(|j| 40.0 * (1.0 - (j as f64 - 20.0).abs() / 15.0).max(0.0) + 1.0)
        .collect();
    hump[100] = 30.0;
    assert_eq!(most_prominent(&hump), Some(100));
    hump[100] = 20.0;
    assert_eq!(most_prominent(&hump), Some(27));
}

#[test]
fn padding_search_range_and_vertex_by_hand() {
    assert_eq!(padded(256), 1024);
    assert_eq!(padded(300), 2048);
    assert_eq!(padded(1), 4);
    // 1 Hz bins: 80..=120 about 100 Hz; 0.5 Hz bins: 160..=240.
    assert_eq!(search_bins(1024, 1.0, 100.0), (80, 120));
    assert_eq!(search_bins(1024, 0.5, 100.0), (160, 240));
    // A guess near 0 starts at bin 1; one near Nyquist ends at bin 511 (of 512).
    assert_eq!(search_bins(1024, 1.0, 0.5), (1, 1));
    assert_eq!(search_bins(1024, 1.0, 512.0), (409, 511));
    // The parabola through (−1, 1), (0, 4), (1, 3) is −2x² + x + 4: vertex at x = 1/4.
    assert_eq!(vertex(1.0, 4.0, 3.0), 0.25);
    assert_eq!(vertex(3.0, 4.0, 1.0), -0.25);
    // Beyond half a bin it is clamped: (0, 1, 1) gives ½, (0, 1, 1.5) 3/2 → ½.
    assert_eq!(vertex(0.0, 1.0, 1.0), 0.5);
    assert_eq!(vertex(0.0, 1.0, 1.5), 0.5);
    assert_eq!(vertex(1.5, 1.0, 0.0), -0.5);
    // Flat (a − 2b + c = 0) or a valley: no offset.
    assert_eq!(vertex(2.0, 2.0, 2.0), 0.0);
    assert_eq!(vertex(1.0, 2.0, 3.0), 0.0);
    assert_eq!(vertex(3.0, 1.0, 3.0), 0.0);
}

#[test]
fn the_spectral_peak_search_ends_below_nyquist() {
    // ±1 alternating (fs/2 = 512 Hz): its peak is at bin m/2, outside the search range,
    // which ends at 511 (whose neighbour 512 exists).
    let alt: Vec<f64> = (0..256)
        .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    let f = spectral_peak(&alt, 1024.0, 500.0).unwrap();
    assert!(f <= 511.5, "{f}");
}

#[test]
fn the_envelope_is_read_every_half_period_at_the_windows_middle() {
    // cos(2πk/8) at 800 Hz (100 Hz, period 8): over a whole period its demodulated sum is
    // 8/2 = 4 (the double-frequency part cancels), so every envelope value is 2·4/8 = 1.
    // 40 samples: windows ending at 8, 12, …, 40 (9 of them), middles at 4, 8, …, 36
    // samples = 5, 10, …, 45 ms.
    let fs = 800.0;
    let seg = ring(40, fs, 100.0, 0.0, 1.0, 0.0);
    let env = envelope(&seg, fs, 100.0, 8);
    assert_eq!(env.len(), 9);
    for (i, (t, e)) in env.iter().enumerate() {
        close(*t, (4 * (i + 1)) as f64 / fs, 1e-15, &format!("t{i}"));
        close(*e, 1.0, 1e-12, &format!("e{i}"));
    }
    // An amplitude of 3: 3 everywhere. A period of 3 samples: every sample (⌊3/2⌋ = 1),
    // the middles at 1.5, 2.5, … samples.
    let env = envelope(&ring(40, fs, 100.0, 0.0, 3.0, 0.0), fs, 100.0, 8);
    assert!(env.iter().all(|(_, e)| (e - 3.0).abs() < 1e-12));
    let env = envelope(&[1.0; 6], fs, 100.0, 3);
    assert_eq!(env.len(), 4);
    for ((t, _), want) in env.iter().zip([1.5, 2.5, 3.5, 4.5]) {
        close(t * fs, want, 1e-12, "t of period 3");
    }
    // Shorter than a period: nothing.
    assert!(envelope(&seg[..7], fs, 100.0, 8).is_empty());
}

#[test]
fn without_noise_the_envelope_is_read_down_to_a_billionth_of_its_peak() {
    // A ring of 1e3 decaying at σ = 92/s over 1 s on an offset of 1e6: a whole period
    // of the offset demodulates to 0 but for rounding, about 1e6 · 16 · 1e-16 ≈ 1e-9
    // of envelope; the ring falls below that after 0.3 s. With no noise the floor is
    // 1e-9 of the peak (1e-6 here), above the rounding: the log of what is read is a
    // straight line of slope −σ. Read down to an absolute 1e-12, the flat rounding
    // tail would bend it.
    let fs = 1600.0;
    let seg: Vec<f64> = ring(1600, fs, 100.0, 92.0, 1e3, 0.4)
        .iter()
        .map(|v| v + 1e6)
        .collect();
    let s = log_envelope_decay(&seg, fs, 100.0, 16, 0.0).unwrap();
    close(s, 92.0, 0.1, "σ of a ring that decays into the rounding");
}

#[test]
fn three_envelope_points_are_the_fewest_that_give_a_decay() {
    // Period 16, read every 8 samples: 32 samples give windows ending at 16, 24, 32
    // (3 points, a slope), 24 samples two (none).
    let fs = 1600.0;
    let seg = ring(32, fs, 100.0, 30.0, 2.0, 0.9);
    assert_eq!(envelope(&seg, fs, 100.0, 16).len(), 3);
    let s = log_envelope_decay(&seg, fs, 100.0, 16, 0.0).unwrap();
    close(s, 30.0, 3.0, "σ from 3 points");
    assert_eq!(envelope(&seg[..24], fs, 100.0, 16).len(), 2);
    assert_eq!(log_envelope_decay(&seg[..24], fs, 100.0, 16, 0.0), None);
}
