//! The ring-down fit end to end (synthetic step responses, the twin's noise), its
//! input checks, acceptance, segment sizing and the run summary.

use super::peak::spectrum;
use super::*;
use nalgebra::Complex;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The stage's step response sampled as the aligner keeps it: `pre_s` of rest at
/// `−step` (relative to the settled level `settled`), then the release at a
/// fraction `frac` of a sample, then
/// `−step·e^(−σt)(cos ω_d t + σ/ω_d sin ω_d t)`, plus white noise of SD `noise`.
#[allow(clippy::too_many_arguments)]
fn step_response(
    f_n: f64,
    zeta: f64,
    fs: f64,
    pre_s: f64,
    total_s: f64,
    step: f64,
    noise: f64,
    seed: u64,
) -> Vec<f64> {
    let settled = 150.0;
    let wn = 2.0 * PI * f_n;
    let sigma = zeta * wn;
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise).unwrap();
    let n = (total_s * fs).round() as usize;
    let t_jump = pre_s + 0.37 / fs;
    (0..n)
        .map(|k| {
            let t = k as f64 / fs - t_jump;
            let x = if t < 0.0 {
                -step
            } else {
                -step * (-sigma * t).exp() * ((wd * t).cos() + sigma / wd * (wd * t).sin())
            };
            settled + x + normal.sample(&mut rng)
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn fft_matches_the_naive_dft() {
    // Oracle: X_k = Σ x_j e^(−2πi jk/n), computed term by term.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let normal = Normal::new(0.0, 1.0).unwrap();
    for n in [1usize, 2, 8, 64, 256] {
        let x: Vec<f64> = (0..n).map(|_| normal.sample(&mut rng)).collect();
        let fast = spectrum(&x, n);
        assert_eq!(fast.len(), n / 2 + 1);
        for (k, fk) in fast.iter().enumerate() {
            let slow: Complex<f64> = x
                .iter()
                .enumerate()
                .map(|(j, v)| {
                    let a = -2.0 * PI * (j * k) as f64 / n as f64;
                    Complex::new(v * a.cos(), v * a.sin())
                })
                .sum();
            assert!((fk - slow).norm() < 1e-10 * (n as f64), "n {n} k {k}");
        }
    }
}

#[test]
fn noise_free_damped_sinusoid_is_recovered_exactly() {
    // f_n = 500 Hz, ζ = 0.03: ω_n = 3141.593 rad/s, σ = ζω_n = 94.248 1/s,
    // ω_d = ω_n·sqrt(1 − 0.0009) = 3140.179 rad/s (f_d = 499.775 Hz). The ring
    // starts at the first sample (no approach), amplitude 0.4 µm, phase 0.7 rad,
    // 0.2 s at 10.24 kS/s. Without noise the fit is exact to rounding.
    let fs = 10_240.0;
    let (wn, zeta) = (2.0 * PI * 500.0, 0.03);
    let sigma = zeta * wn;
    let wd = wn * (1.0f64 - zeta * zeta).sqrt();
    assert!((wd / (2.0 * PI) - 499.775).abs() < 1e-3);
    let y: Vec<f64> = (0..2048)
        .map(|k| {
            let t = k as f64 / fs;
            42.0 + 0.4 * (-sigma * t).exp() * (wd * t + 0.7).cos()
        })
        .collect();
    let fit = fit_ringdown(&y, fs, 42.0).expect("a clean ring");
    assert!(rel(fit.natural_frequency_hz, 500.0) < 1e-9, "{fit:?}");
    assert!(rel(fit.damping_ratio, 0.03) < 1e-7, "{fit:?}");
    assert!(fit.residual_rms_um < 1e-9, "{fit:?}");
    // The fit starts half a period (period0 = round(10240 / 500) = 20 samples, so 10)
    // after the one-period window of largest demodulated sum, found here by brute
    // force: at f0 = 500 Hz (the bin, not the ring's 499.775) it is 4 samples in.
    // The amplitude at the start is 0.4·e^(−σ·14/fs). The segment is cut at 8 time
    // constants of the initial decay estimate (8/σ = 84.9 ms, 869 samples).
    let z: Vec<Complex<f64>> = y
        .iter()
        .enumerate()
        .map(|(k, v)| Complex::from_polar(v - 42.0, -2.0 * PI * 500.0 * k as f64 / fs))
        .collect();
    let sum = |k: usize| z[k..k + 20].iter().sum::<Complex<f64>>().norm_sqr();
    let ws = (0..=2048 - 20)
        .max_by(|a, b| sum(*a).total_cmp(&sum(*b)))
        .unwrap();
    assert_eq!(ws, 4);
    let want = 0.4 * (-sigma * 14.0 / fs).exp();
    assert!((fit.amplitude_um - want).abs() < 1e-9, "{fit:?} vs {want}");
    assert!((865..=875).contains(&fit.samples), "{fit:?}");
}

#[test]
fn step_response_at_several_sample_rates() {
    // 0.1 s of rest, then a 1 µm step response of 501 Hz, ζ = 0.03, under 0.01 µm
    // of noise, 0.4 s in all (as the aligner's transient_s). With A/σ_n = 100 the
    // decay rate's standard error is about sqrt(2·(σ_n/A)²·8σT) relative (the
    // damped-exponential Cramér–Rao bound for small σT): 0.4 % at 10.24 kS/s,
    // 0.9 % at 2.56 kS/s; the frequency's is ζ times that. Bounds: 0.1 % and 3 %.
    for (fs, seed) in [(2_560.0, 1), (10_240.0, 2), (25_600.0, 3), (102_400.0, 4)] {
        let y = step_response(501.0, 0.03, fs, 0.1, 0.4, 1.0, 0.01, seed);
        let fit = fit_ringdown(&y, fs, 150.0).unwrap_or_else(|| panic!("no fit at {fs}"));
        assert!(rel(fit.natural_frequency_hz, 501.0) < 1e-3, "{fs}: {fit:?}");
        assert!(rel(fit.damping_ratio, 0.03) < 0.03, "{fs}: {fit:?}");
        assert!(fit.residual_rms_um < 0.0125, "{fs}: {fit:?}");
    }
}

#[test]
fn y_axis_mode_with_the_twins_noise() {
    // 709 Hz, ζ = 0.03, 1.5 µm step under 0.03 µm (A/σ_n = 50): the relative SE of σ
    // is about 0.5 % at 51.2 kS/s and 1.6 % at 5.12 kS/s (σT = 0.026).
    for (fs, seed) in [(5_120.0, 11), (51_200.0, 12)] {
        let y = step_response(709.0, 0.03, fs, 0.2, 0.4, 1.5, 0.03, seed);
        let fit = fit_ringdown(&y, fs, 150.0).unwrap_or_else(|| panic!("no fit at {fs}"));
        assert!(rel(fit.natural_frequency_hz, 709.0) < 1e-3, "{fs}: {fit:?}");
        assert!(rel(fit.damping_ratio, 0.03) < 0.05, "{fs}: {fit:?}");
    }
}

#[test]
fn ring_after_a_min_jerk_approach() {
    // The approach: the last 0.25 s of a 10 µm min-jerk move (10τ³ − 15τ⁴ + 6τ⁵
    // over 0.5 s) ending 0.47 µm short of the settled level, then the release.
    let fs = 10_240.0;
    let (wn, zeta) = (2.0 * PI * 501.0, 0.03);
    let (sigma, wd) = (zeta * wn, wn * (1.0f64 - zeta * zeta).sqrt());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let normal = Normal::new(0.0, 0.01).unwrap();
    let (j, pre) = (0.47, 0.25);
    let y: Vec<f64> = (0..4096)
        .map(|k| {
            let t = k as f64 / fs;
            let x = if t < pre {
                let tau = (t + 0.25) / 0.5;
                let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
                -j - 10.0 * (1.0 - s)
            } else {
                let t = t - pre;
                -j * (-sigma * t).exp() * ((wd * t).cos() + sigma / wd * (wd * t).sin())
            };
            x + normal.sample(&mut rng)
        })
        .collect();
    let fit = fit_ringdown(&y, fs, 0.0).expect("a ring");
    assert!(rel(fit.natural_frequency_hz, 501.0) < 1e-3, "{fit:?}");
    assert!(rel(fit.damping_ratio, 0.03) < 0.03, "{fit:?}");
}

#[test]
fn ring_after_a_gap_over_the_release() {
    // Regression: the aligner keeps no transient samples while it is capturing, so
    // when a slow move's approach passes the settle test before the release and the
    // release then restarts the search, the buffer skips from the approach straight
    // into the ring (seen on the twin's 100 µm first move of paper-resolution-x: 90
    // samples missing from 2 ms before to 7 ms after the release). The sample
    // before the jump must not be fitted as part of the ring.
    let fs = 10_240.0;
    let full = step_response(501.0, 0.03, fs, 0.25, 0.49, 0.9, 0.03, 21);
    // Release at 0.25 s + 0.37 samples: sample 2560.37.
    let mut y = full[..2540].to_vec();
    y.extend_from_slice(&full[2630..]);
    let fit = fit_ringdown(&y, fs, 150.0).expect("the ring after the gap");
    assert!(rel(fit.natural_frequency_hz, 501.0) < 1e-3, "{fit:?}");
    assert!(rel(fit.damping_ratio, 0.03) < 0.05, "{fit:?}");
    assert!(fit.residual_rms_um < 0.033, "{fit:?}");
}

#[test]
fn median_of_realistic_rings_is_within_3_percent() {
    // The twin's numbers: 0.35 µm rings under 0.03 µm of noise at 10.24 kS/s; one
    // fit's ζ has ≈ 3 % SE, the median of 9 about 1.3 %.
    let fits: Vec<RingdownFit> = (0..9)
        .filter_map(|s| {
            let y = step_response(501.0, 0.03, 10_240.0, 0.24, 0.4, 0.35, 0.03, 100 + s);
            fit_ringdown(&y, 10_240.0, 150.0)
        })
        .collect();
    assert_eq!(fits.len(), 9);
    let d = summarize(&fits);
    assert_eq!(d.transients, 9);
    assert!(rel(d.natural_frequency_hz.unwrap(), 501.0) < 1e-3, "{d:?}");
    assert!(rel(d.damping_ratio.unwrap(), 0.03) < 0.03, "{d:?}");
    assert!(d.damping_ratio_sd.unwrap() < 0.003, "{d:?}");
}

#[test]
fn degenerate_inputs_give_none() {
    assert_eq!(fit_ringdown(&[], 10_240.0, 0.0), None);
    assert_eq!(fit_ringdown(&[1.0; 16], 10_240.0, 1.0), None);
    assert_eq!(fit_ringdown(&[1.0; 4096], 10_240.0, 1.0), None);
    assert_eq!(fit_ringdown(&[1.0; 4096], 10_240.0, 0.5), None);
    let ring = step_response(501.0, 0.03, 10_240.0, 0.1, 0.4, 1.0, 0.01, 1);
    assert_eq!(fit_ringdown(&ring, f64::NAN, 150.0), None);
    assert_eq!(fit_ringdown(&ring, 0.0, 150.0), None);
    assert_eq!(fit_ringdown(&ring, 10_240.0, f64::INFINITY), None);
    let mut spoiled = ring.clone();
    spoiled[100] = f64::NAN;
    assert_eq!(fit_ringdown(&spoiled, 10_240.0, 150.0), None);
    // A ramp (a move that has not settled) is no ring-down.
    let ramp: Vec<f64> = (0..4096).map(|k| k as f64 * 1e-3).collect();
    assert_eq!(fit_ringdown(&ramp, 10_240.0, 2.0), None);
}

#[test]
fn pure_noise_gives_none() {
    for (seed, fs) in [(1, 10_240.0), (2, 10_240.0), (3, 25_600.0), (4, 102_400.0)] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, 0.03).unwrap();
        let n = (0.4 * fs) as usize;
        let y: Vec<f64> = (0..n).map(|_| 150.0 + normal.sample(&mut rng)).collect();
        assert_eq!(fit_ringdown(&y, fs, 150.0), None, "seed {seed}");
    }
}

#[test]
fn resolution_step_ring_is_below_the_noise_and_gives_none() {
    // A 0.5 µm input step at ratio 0.31 releases 0.05 µm of input: 0.015 µm of
    // ring under 0.03 µm of noise.
    for seed in 1..=5 {
        let y = step_response(501.0, 0.03, 10_240.0, 0.24, 0.4, 0.015, 0.03, seed);
        assert_eq!(fit_ringdown(&y, 10_240.0, 150.0), None, "seed {seed}");
    }
}

#[test]
fn summarize_takes_medians_and_sds() {
    let fit = |f: f64, z: f64| RingdownFit {
        natural_frequency_hz: f,
        damping_ratio: z,
        amplitude_um: 0.4,
        residual_rms_um: 0.03,
        samples: 1000,
    };
    let none = summarize(&[]);
    assert_eq!(
        none,
        Dynamics {
            natural_frequency_hz: None,
            damping_ratio: None,
            transients: 0,
            natural_frequency_sd_hz: None,
            damping_ratio_sd: None,
        }
    );
    let one = summarize(&[fit(501.0, 0.03)]);
    assert_eq!(one.natural_frequency_hz, Some(501.0));
    assert_eq!(one.natural_frequency_sd_hz, None);
    // f = 500, 502, 504: median 502, SD sqrt((4 + 0 + 4)/2) = 2.
    // ζ = 0.03, 0.031, 0.5 (an odd transient): median 0.031.
    let three = summarize(&[fit(504.0, 0.5), fit(500.0, 0.03), fit(502.0, 0.031)]);
    assert_eq!(three.natural_frequency_hz, Some(502.0));
    assert!((three.natural_frequency_sd_hz.unwrap() - 2.0).abs() < 1e-12);
    assert_eq!(three.damping_ratio, Some(0.031));
    assert_eq!(three.transients, 3);
    // Even count: the mean of the middle two; a NaN fit is left out.
    let four = summarize(&[
        fit(500.0, 0.03),
        fit(f64::NAN, 0.03),
        fit(502.0, 0.032),
        fit(510.0, 0.04),
        fit(501.0, 0.031),
    ]);
    assert_eq!(four.transients, 4);
    assert_eq!(four.natural_frequency_hz, Some(501.5));
    assert!((four.damping_ratio.unwrap() - 0.0315).abs() < 1e-15);
}

/// A fit of `n` samples at `fs` with amplitude `amp`, decay `sigma`, damped angular
/// frequency `wd`, residual sum of squares `ssr` and SE(σ) `se`.
fn a_fit(amp: f64, sigma: f64, wd: f64, ssr: f64, se: Option<f64>, n: usize) -> Fit {
    Fit {
        p: nalgebra::SVector::<f64, 5>::from([amp, 0.0, 0.0, sigma, wd]),
        ssr,
        se_sigma: se,
        n,
        iterations: 1,
    }
}

#[test]
fn acceptance_of_a_fit_reports_its_numbers() {
    // 1024 samples at 1024 Hz (1 s), ω_d = 2π·10 (10 cycles), σ = 3: ω_n =
    // sqrt(9 + 3947.842) = 62.90343, f_n = 10.011392 Hz, ζ = 3/ω_n = 0.047692;
    // amplitude 1, rms sqrt(0.0625 / 1024) = 2⁻⁷, noise 2⁻⁷.
    let wd = 2.0 * PI * 10.0;
    let fit = a_fit(1.0, 3.0, wd, 0.0625, Some(0.3), 1024);
    let got = accept(&fit, 1024.0, 0.0078125).unwrap();
    let wn = (9.0 + wd * wd).sqrt();
    assert!(
        (got.natural_frequency_hz - wn / (2.0 * PI)).abs() < 1e-12,
        "{got:?}"
    );
    assert!(
        (got.natural_frequency_hz - 10.011_392).abs() < 1e-6,
        "{got:?}"
    );
    assert!((got.damping_ratio - 3.0 / wn).abs() < 1e-15, "{got:?}");
    assert!((got.damping_ratio - 0.047_692).abs() < 1e-6, "{got:?}");
    assert_eq!(got.amplitude_um, 1.0);
    assert_eq!(got.residual_rms_um, 0.0078125);
    assert_eq!(got.samples, 1024);
    // The amplitude is |a + ib|: (0.6, 0.8) is 1.
    let mut tilted = fit;
    tilted.p[0] = 0.6;
    tilted.p[1] = 0.8;
    assert_eq!(
        accept(&tilted, 1024.0, 0.0078125).unwrap().amplitude_um,
        1.0
    );
}

#[test]
fn acceptance_at_each_of_its_limits() {
    let fs = 1024.0;
    let wd = 2.0 * PI * 10.0;
    let (noise, ssr) = (0.0078125, 0.0625); // rms = noise = 2⁻⁷
    let ok = |f: &Fit, noise: f64| accept(f, fs, noise).is_some();
    // σ > 0: a ring that does not decay is none (its SE 0 passes its own test).
    assert!(!ok(&a_fit(1.0, 0.0, wd, ssr, Some(0.0), 1024), noise));
    assert!(!ok(&a_fit(1.0, -1.0, wd, ssr, Some(0.0), 1024), noise));
    assert!(ok(&a_fit(1.0, 1e-6, wd, ssr, Some(0.0), 1024), noise));
    // ω_d < π·fs (below Nyquist).
    let nyq = PI * fs;
    assert!(!ok(&a_fit(1.0, 3.0, nyq, ssr, Some(0.3), 1024), noise));
    assert!(ok(
        &a_fit(1.0, 3.0, nyq * (1.0 - 1e-12), ssr, Some(0.3), 1024),
        noise
    ));
    // ζ ≤ 0.3: σ = 0.3·k, ω_d = sqrt(0.91)·k give ζ = 0.3 exactly (k = 30).
    let (s3, w3) = (0.3f64 * 30.0, 0.91f64.sqrt() * 30.0);
    assert_eq!(s3 / s3.hypot(w3), MAX_DAMPING);
    assert!(ok(&a_fit(1.0, s3, w3, ssr, Some(0.1), 1024), noise));
    assert!(!ok(
        &a_fit(1.0, s3 * (1.0 + 1e-9), w3, ssr, Some(0.1), 1024),
        noise
    ));
    // Cycles ≥ 3: 1024 samples at 1024 Hz of ω_d = 2π·3 are 3.0 cycles.
    let w_3 = 2.0 * PI * 3.0;
    assert_eq!(1024.0 / fs * w_3 / (2.0 * PI), MIN_CYCLES);
    assert!(ok(&a_fit(1.0, 1.0, w_3, ssr, Some(0.1), 1024), noise));
    assert!(!ok(
        &a_fit(1.0, 1.0, w_3 * (1.0 - 1e-12), ssr, Some(0.1), 1024),
        noise
    ));
    // And over another duration: 512 samples (0.5 s) of 2π·6 are 3 cycles.
    assert!(ok(
        &a_fit(1.0, 1.0, 2.0 * w_3, ssr / 2.0, Some(0.1), 512),
        noise
    ));
    assert!(!ok(&a_fit(1.0, 1.0, w_3, ssr / 2.0, Some(0.1), 512), noise));
    // Amplitude ≥ 5 · rms = 5 · 2⁻⁷ = 0.0390625 (exact).
    assert!(ok(&a_fit(0.0390625, 3.0, wd, ssr, Some(0.3), 1024), noise));
    let below = 0.0390625 * (1.0 - 1e-12);
    assert!(!ok(&a_fit(below, 3.0, wd, ssr, Some(0.3), 1024), noise));
    // rms ≤ 1.5 · noise: ssr = 9·2⁻⁴ gives rms = 3·2⁻⁷ = 1.5 · 2⁻⁶ (exact).
    let noisy = a_fit(1.0, 3.0, wd, 0.5625, Some(0.3), 1024);
    assert!(ok(&noisy, 0.015625));
    assert!(!ok(&noisy, 0.015625 * (1.0 - 1e-12)));
    // …or rms ≤ 1e-9 · amplitude (a noise-free ring, noise 0): 8 samples of ssr
    // 8e-18 have rms 1e-9 exactly; ω_d = 0.75π·fs gives 8/fs·ω_d/2π = 3 cycles.
    let w8 = 0.75 * PI * fs;
    assert!(ok(&a_fit(1.0, 3.0, w8, 8e-18, Some(0.3), 8), 0.0));
    assert!(!ok(&a_fit(1.0, 3.0, w8, 8e-18 * 1.01, Some(0.3), 8), 0.0));
    // The bound is relative to the amplitude: 1e-9 · 2 = 2e-9 µm passes an rms of
    // 1.5e-9 (ssr = 8 · 2.25e-18), and 1e-9 · 0.5 does not.
    assert!(ok(&a_fit(2.0, 3.0, w8, 1.8e-17, Some(0.3), 8), 0.0));
    assert!(!ok(&a_fit(0.5, 3.0, w8, 1.8e-17, Some(0.3), 8), 0.0));
    // SE(σ) ≤ 0.25 σ: σ = 4, SE 1 (exact); none without an SE.
    assert!(ok(&a_fit(1.0, 4.0, wd, ssr, Some(1.0), 1024), noise));
    assert!(!ok(
        &a_fit(1.0, 4.0, wd, ssr, Some(1.0 + 1e-12), 1024),
        noise
    ));
    assert!(!ok(&a_fit(1.0, 4.0, wd, ssr, None, 1024), noise));
}

#[test]
fn usable_input_by_each_condition() {
    let ring = vec![1.0; MIN_SAMPLES];
    assert!(usable(&ring, 10_240.0, 0.0));
    assert!(!usable(&ring[1..], 10_240.0, 0.0));
    for fs in [0.0, -10_240.0, f64::NAN, f64::INFINITY] {
        assert!(!usable(&ring, fs, 0.0), "fs {fs}");
    }
    assert!(usable(&ring, 1e-3, 0.0));
    for settled in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(!usable(&ring, 10_240.0, settled), "settled {settled}");
    }
    for bad in [f64::NAN, f64::INFINITY] {
        let mut spoiled = ring.clone();
        spoiled[MIN_SAMPLES - 1] = bad;
        assert!(!usable(&spoiled, 10_240.0, 0.0), "sample {bad}");
    }
}

#[test]
fn the_settled_level_is_taken_off_first() {
    // The same noisy ring at 0 and at 1e6 µm: the same fit to rounding (the samples
    // hold the ring to 1e-10 µm). Left on, 1e6 µm would swamp the one-period
    // envelope of a ring whose period is not a whole number of samples.
    let ring = step_response(501.0, 0.03, 10_240.0, 0.1, 0.4, 1.0, 0.01, 1);
    let at0: Vec<f64> = ring.iter().map(|v| v - 150.0).collect();
    let high: Vec<f64> = at0.iter().map(|v| v + 1e6).collect();
    let a = fit_ringdown(&at0, 10_240.0, 0.0).unwrap();
    let b = fit_ringdown(&high, 10_240.0, 1e6).unwrap();
    assert_eq!(a.samples, b.samples);
    assert!(
        rel(a.natural_frequency_hz, b.natural_frequency_hz) < 1e-9,
        "{a:?} {b:?}"
    );
    assert!(rel(a.damping_ratio, b.damping_ratio) < 1e-6, "{a:?} {b:?}");
}

#[test]
fn only_the_first_period_is_searched_for_samples_from_before_the_ring() {
    // The clean ring of `noise_free_damped_sinusoid_is_recovered_exactly` (at 0 µm),
    // fitted from sample 14: its first period is samples 14..34. One sample spoiled
    // by 0.5 µm (an eighth of a window's sum, so the envelope's peak stays put): at
    // sample 20, in the first period, the start moves past it and the ring is fitted
    // clean; at sample 50, in the second, it is part of the ring, and its residual
    // (rms ≈ 0.5/√869 = 0.017 µm against the noise-free ring's second-difference
    // "noise" of 9.4e-7 µm) fails the acceptance.
    let fs = 10_240.0;
    let (wn, zeta) = (2.0 * PI * 500.0, 0.03);
    let sigma = zeta * wn;
    let wd = wn * (1.0f64 - zeta * zeta).sqrt();
    let y: Vec<f64> = (0..2048)
        .map(|k| {
            let t = k as f64 / fs;
            0.4 * (-sigma * t).exp() * (wd * t + 0.7).cos()
        })
        .collect();
    let mut early = y.clone();
    early[20] += 0.5;
    let fit = fit_ringdown(&early, fs, 0.0).expect("refitted past the spike");
    assert!(rel(fit.natural_frequency_hz, 500.0) < 1e-9, "{fit:?}");
    assert!(fit.residual_rms_um < 1e-12, "{fit:?}");
    // Started after sample 20: an amplitude at most that of sample 21.
    assert!(
        fit.amplitude_um <= 0.4 * (-sigma * 21.0 / fs).exp(),
        "{fit:?}"
    );
    let mut late = y.clone();
    late[50] += 0.5;
    assert_eq!(fit_ringdown(&late, fs, 0.0), None);
}

#[test]
fn noise_from_the_median_absolute_second_difference() {
    // 0, 1, 0, 1, …: every second difference is ±2, the median |Δ²| 2, so
    // σ_n = 1.4826 · 2 / √6 = 1.210 538 (a white noise of SD σ has Var Δ² = 6σ²).
    let alt: Vec<f64> = (0..11).map(|k| (k % 2) as f64).collect();
    let got = noise_sd(&alt).unwrap();
    assert!((got - 1.4826 * 2.0 / 6f64.sqrt()).abs() < 1e-15, "{got}");
    assert!((got - 1.210_538).abs() < 1e-6, "{got}");
    // The |Δ²| of 0, 1, 3, 6, 106, 406, 906 are 1, 1, 97, 200, 200: the median is the
    // middle one, 97 (the large ones do not pull it as a mean would).
    let r = [0.0, 1.0, 3.0, 6.0, 106.0, 406.0, 906.0];
    let got = noise_sd(&r).unwrap();
    assert!((got - 1.4826 * 97.0 / 6f64.sqrt()).abs() < 1e-12, "{got}");
    // A straight line has no noise; three samples are the fewest.
    assert_eq!(noise_sd(&[1.0, 2.0, 3.0]), Some(0.0));
    assert_eq!(noise_sd(&[1.0, 2.0]), None);
}

#[test]
fn a_segment_is_long_enough_for_three_periods_and_32_samples() {
    // 1000 Hz: 3 periods of 60 Hz are 50 samples, of 100 Hz 30 (so 32 rule).
    assert!(long_enough(50, 1000.0, 60.0));
    assert!(!long_enough(49, 1000.0, 60.0));
    assert!(long_enough(32, 1000.0, 100.0));
    assert!(!long_enough(31, 1000.0, 100.0));
    // 4000 Hz: 3 periods of 60 Hz are 200 samples.
    assert!(long_enough(200, 4000.0, 60.0));
    assert!(!long_enough(199, 4000.0, 60.0));
}

#[test]
fn the_fits_start_by_hand() {
    let (fs, f1) = (1000.0, 100.0);
    // σ₀ = 10/s: cut at 8/10 s = 800 samples.
    let s = start_of(10_000, fs, f1, Some(10.0)).unwrap();
    assert_eq!(s.samples, 800);
    assert_eq!(s.sigma0, 10.0);
    assert_eq!(s.w0, 2.0 * PI * 100.0);
    // A shorter segment is used whole.
    assert_eq!(start_of(500, fs, f1, Some(10.0)).unwrap().samples, 500);
    // No decay, or none that is positive and finite: σ₀ = 0.02·2π·100 = 12.566/s,
    // cut at ⌈8 / 12.566 · 1000⌉ = ⌈636.6⌉ = 637.
    for d in [
        None,
        Some(0.0),
        Some(-3.0),
        Some(f64::NAN),
        Some(f64::INFINITY),
    ] {
        let s = start_of(10_000, fs, f1, d).unwrap();
        assert!((s.sigma0 - 0.04 * PI * 100.0).abs() < 1e-12, "{d:?}: {s:?}");
        assert_eq!(s.samples, 637, "{d:?}");
    }
    // A fast decay (σ₀ = 1e4: 8/σ₀ is one sample): at least 32 samples, and at
    // least ⌈3·1000/20⌉ + 1 = 151 for a 20 Hz ring.
    assert_eq!(start_of(10_000, fs, f1, Some(1e4)).unwrap().samples, 32);
    assert_eq!(start_of(10_000, fs, 20.0, Some(1e4)).unwrap().samples, 151);
    // …and ⌈3·4000/300⌉ + 1 = 41 at 4 kS/s and 300 Hz (above the 32).
    assert_eq!(
        start_of(10_000, 4000.0, 300.0, Some(1e5)).unwrap().samples,
        41
    );
    // Fewer than 3 periods left: 150 samples of 20 Hz at 1000 Hz (3 are 150: kept),
    // 149 are not.
    assert_eq!(start_of(150, fs, 20.0, Some(1e4)).unwrap().samples, 150);
    assert_eq!(start_of(149, fs, 20.0, Some(1e4)), None);
    // At 4 kS/s: 8/σ₀ of σ₀ = 10 is 3200 samples.
    assert_eq!(
        start_of(10_000, 4000.0, f1, Some(10.0)).unwrap().samples,
        3200
    );
}
