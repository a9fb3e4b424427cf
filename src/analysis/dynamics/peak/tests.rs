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
