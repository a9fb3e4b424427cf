//! Measured dynamics: natural frequency and damping ratio from the ring-down after a
//! settled step.
//!
//! # What this module owns
//!
//! - [`fit_ringdown`]: one ring-down (the raw output the aligner kept before a point's
//!   capture window, see `CaptureConfig::transient_s`) fitted by a damped sinusoid;
//! - [`summarize`]: a run's [`Dynamics`], the median over its fits.
//!
//! Both are pure functions of their arguments (no I/O, no clock, no logging). They do
//! not decide which points carry a transient (the aligner does) nor render anything.
//!
//! # The estimator, and why
//!
//! The stick-slip release at the end of a move is a step of the stage's input; the
//! output answers with the step response of its dominant mode,
//! `x(t) − x∞ = A·e^(−σt)·cos(ω_d t + φ)` with `σ = ζω_n`, `ω_d = ω_n·sqrt(1 − ζ²)`.
//! Sampled at `T = 1/fs`, that is `Re(C·z^k)` with the pole `z = e^((−σ + iω_d)T)`, and a
//! zero-order-hold discretization keeps the continuous mode's poles exactly at `e^(sT)`,
//! so fitting the *continuous* model to the samples recovers the continuous `f_n` and
//! `ζ` without a discretization bias (as long as `f_d < fs/2`: above Nyquist the fit
//! finds the alias).
//!
//! 1. **Noise**: `σ_n` from the median absolute second difference (`Var Δ²r = 6σ_n²` for
//!    white noise). Second differences ignore the smooth approach, and the median
//!    ignores the ring, which fills a small part of the buffer.
//! 2. **Where to look**: the buffer holds more than the ring — the release step
//!    (whose 1/f spectrum outweighs the resonance below about `f_n/Q`), the tail of
//!    the approach, the jump between the buffer's ends — but all of that is smooth in
//!    frequency while the ring is a peak `σ/π` wide. So `f₀` is the periodogram bin
//!    that stands highest above its neighbourhood (the lower of the mean powers over
//!    `[k/1.6, k/1.3]` and `[1.3k, 1.6k]`). The output is then demodulated at `f₀` and
//!    averaged over one period (a constant or a slow trend averages out, the ring does
//!    not); that envelope peaks when the one-period window has just reached the
//!    release (the pre-release offset still adds a little while the window straddles
//!    it, so the peak window starts about a quarter period early), and the fit starts
//!    half a period after the peak window's start: just after the release, losing a
//!    few % of the ring. Fitting across the release would bias both numbers; the
//!    smooth min-jerk approach before it is no part of the model.
//! 3. **Initial values**: `f_d` from the peak of the zero-padded (×4 or more) FFT of
//!    the segment, with parabolic interpolation over the three bins about it. The FFT
//!    alone resolves `fs/N` (≈ 2.5 Hz for 0.4 s); interpolation gets a fraction of that,
//!    good enough to start from but biased by the decay and by the ring's phase. The
//!    decay rate `σ` is the slope of the log of the one-period demodulated envelope
//!    while it stands clear of the noise. The segment is then cut at 8 time constants
//!    (the ring is below 0.04 % of its start; later samples only add noise, creep or
//!    drift).
//! 4. **Least squares**: `r_k = e^(−σt)(a cos ω t + b sin ω t) + c` (the settled level `c`
//!    is free: the capture window's mean need not be the ring's asymptote to the nm) by
//!    Levenberg–Marquardt with the analytic Jacobian on the Marquardt-scaled 5 × 5
//!    normal equations (nalgebra's Cholesky). The fit gives the frequency to a small
//!    fraction of an FFT bin and the decay rate directly, with their standard errors
//!    from `s²(JᵀJ)⁻¹`.
//!    A sample from before the ring that slipped into the segment (the far side of a
//!    jump in the buffer, see below) is an outlier of that fit within its first
//!    period (beyond 5 noise SDs): the start moves past the last one and the fit is
//!    redone, at most 3 times.
//! 5. **Acceptance**: a fit is reported only when it means something: the ring holds
//!    at least [`MIN_CYCLES`] periods, `0 < ζ ≤` [`MAX_DAMPING`], the amplitude is at
//!    least [`MIN_SNR`] times the residual RMS, the residual RMS is at most
//!    [`MAX_RESIDUAL_FACTOR`] times the independent noise estimate of step 1 (the model
//!    explains everything but the noise), and the decay rate's relative standard error
//!    is at most [`MAX_DECAY_REL_SE`]. A tiny move (a resolution run's 0.5 µm step rings
//!    with ≈ 0.015 µm under 0.03 µm of noise), pure noise or a constant gives `None`,
//!    never a made-up number.
//!
//! Known limits: the buffer is taken to be contiguous. The aligner's is not always:
//! it keeps no transient samples while capturing, so when a slow move's approach
//! passes the settle test before the release and the release restarts the search, the
//! buffer jumps from the approach into the ring. The outlier restart of step 4 copes
//! when the missing stretch ends before the fitted part begins (the ring after a jump
//! is still a clean ring); a gap *inside* the fitted ring would shift its phase and
//! be rejected by the residual test, or bias the fit. A smooth approach faster than
//! about `π·f·J` µm/s (J the ring's amplitude) inside the buffer could outshine the
//! ring's envelope in step 2. The residual test assumes white sensor noise: noise
//! coloured by a sensor filter would make the second differences underestimate it.
//!
//! The files: this one holds the entry points ([`fit_ringdown`], [`summarize`]), the
//! input checks, the segment's sizing and the acceptance (step 5); `peak` the FFT peak
//! and the fit's seeds (steps 1–3), `fit` the model and Levenberg–Marquardt (step 4).
//! Each has its unit tests in a `tests.rs` beside it.

mod fit;
mod peak;
mod phasor;

use super::moments::Moments;
use fit::{levenberg_marquardt, model, Fit};
use peak::{dominant_frequency, envelope_peak, log_envelope_decay, spectral_peak};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Fewest samples [`fit_ringdown`] looks at.
pub const MIN_SAMPLES: usize = 32;
/// Fewest periods of the ring the fitted segment must hold.
pub const MIN_CYCLES: f64 = 3.0;
/// Largest damping ratio reported: above it a "ring" has too few visible cycles to tell
/// frequency from decay.
pub const MAX_DAMPING: f64 = 0.3;
/// The ring's initial amplitude must be at least this many times the residual RMS.
pub const MIN_SNR: f64 = 5.0;
/// The residual RMS must be at most this many times the noise estimated from the
/// second differences of the whole buffer.
pub const MAX_RESIDUAL_FACTOR: f64 = 1.5;
/// Largest relative standard error of the fitted decay rate.
pub const MAX_DECAY_REL_SE: f64 = 0.25;

/// Levenberg–Marquardt iteration cap (a safety net: from the spectral start it
/// converges in far fewer).
const MAX_ITER: usize = 100;
/// The segment is cut at this many time constants `1/σ` of the initial decay estimate.
const FIT_TIME_CONSTANTS: f64 = 8.0;
/// A residual beyond this many noise SDs in the first period of the segment marks a
/// sample from before the ring.
const OUTLIER_SDS: f64 = 5.0;
/// Times the start may move past such outliers.
const MAX_RESTARTS: usize = 3;

/// A damped-sinusoid fit of one ring-down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RingdownFit {
    /// Undamped natural frequency, Hz (f_d / sqrt(1 − ζ²)).
    pub natural_frequency_hz: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
    /// Initial amplitude of the ring (at the first fitted sample, just after the
    /// release), µm.
    pub amplitude_um: f64,
    /// RMS of the fit's residuals, µm.
    pub residual_rms_um: f64,
    /// Samples used.
    pub samples: usize,
}

/// Fits the ring-down in `samples` (raw output readings before the capture window,
/// oldest first) that settles at `settled_um`.
///
/// `None` when there is no significant ring (see the module docs, step 5), when the
/// input is too short or not finite, or when the fit does not converge.
pub fn fit_ringdown(samples: &[f64], sample_rate_hz: f64, settled_um: f64) -> Option<RingdownFit> {
    let fs = sample_rate_hz;
    if !usable(samples, fs, settled_um) {
        return None;
    }
    let r: Vec<f64> = samples.iter().map(|v| v - settled_um).collect();
    let noise = noise_sd(&r)?;
    // Step 2: where is the ring?
    let f0 = dominant_frequency(&r, fs)?;
    let period0 = ((fs / f0).round() as usize).max(2);
    let window_start = envelope_peak(&r, fs, f0, period0)?;
    let mut start = window_start + period0 / 2;
    // Steps 3 and 4.
    let mut fit = fit_from(&r, start, fs, f0, noise)?;
    // A sample from before the ring (the approach, or the far side of a jump in the
    // buffer) that slipped into the segment is an outlier of the fit near its start:
    // start after the last one and fit again.
    for _ in 0..MAX_RESTARTS {
        let reference = noise.max(fit.rms());
        // The first period of the segment (the fit's own samples: it holds more than
        // MIN_CYCLES periods of f1, within 20 % of f0).
        let Some(j) = r[start..]
            .iter()
            .take(period0)
            .enumerate()
            .rev()
            .find(|(j, v)| {
                let (m, _) = model(&fit.p, *j as f64 / fs);
                (*v - m).abs() > OUTLIER_SDS * reference
            })
            .map(|(j, _)| j)
        else {
            break;
        };
        start += j + 1;
        fit = fit_from(&r, start, fs, f0, noise)?;
    }
    // Step 5: is it significant?
    accept(&fit, fs, noise)
}

/// Whether [`fit_ringdown`] looks at its input at all: a positive finite sample rate, a
/// finite settled level, at least [`MIN_SAMPLES`] samples, all finite. (What it refuses
/// would fail later too, a NaN in the FFT or a segment too short for the fit; this says
/// so first.)
fn usable(samples: &[f64], fs: f64, settled_um: f64) -> bool {
    fs.is_finite()
        && fs > 0.0
        && settled_um.is_finite()
        && samples.len() >= MIN_SAMPLES
        && samples.iter().all(|v| v.is_finite())
}

/// Step 5 of the module docs: the fit as a [`RingdownFit`] when it means something,
/// with `noise` the SD from the second differences. (`ω_d > 0` follows from the
/// cycles: `n / fs · ω_d / 2π ≥ MIN_CYCLES` with `n` and `fs` positive.)
fn accept(fit: &Fit, fs: f64, noise: f64) -> Option<RingdownFit> {
    let (sigma, wd) = (fit.p[3], fit.p[4]);
    let amplitude = fit.p[0].hypot(fit.p[1]);
    let rms = fit.rms();
    let wn = sigma.hypot(wd);
    let zeta = sigma / wn;
    let cycles = fit.n as f64 / fs * wd / (2.0 * PI);
    let ok = sigma > 0.0
        && wd < PI * fs
        && zeta <= MAX_DAMPING
        && cycles >= MIN_CYCLES
        && amplitude >= MIN_SNR * rms
        && (rms <= MAX_RESIDUAL_FACTOR * noise || rms <= 1e-9 * amplitude)
        && fit
            .se_sigma
            .is_some_and(|se| se <= MAX_DECAY_REL_SE * sigma);
    ok.then(|| RingdownFit {
        natural_frequency_hz: wn / (2.0 * PI),
        damping_ratio: zeta,
        amplitude_um: amplitude,
        residual_rms_um: rms,
        samples: fit.n,
    })
}

/// Steps 3 and 4 of the module docs on `r[start..]`: initial values, the segment cut
/// at [`FIT_TIME_CONSTANTS`], and the least-squares fit. `f0`: the frequency the ring
/// was found at.
fn fit_from(r: &[f64], start: usize, fs: f64, f0: f64, noise: f64) -> Option<Fit> {
    let seg = r.get(start..)?;
    if !long_enough(seg.len(), fs, f0) {
        return None;
    }
    let f1 = spectral_peak(seg, fs, f0)?;
    let period1 = ((fs / f1).round() as usize).max(2);
    let decay = log_envelope_decay(seg, fs, f1, period1, noise);
    let s = start_of(seg.len(), fs, f1, decay)?;
    levenberg_marquardt(&seg[..s.samples], fs, s.sigma0, s.w0)
}

/// Whether `n` samples at `fs` hold a ring of `f` Hz worth fitting: at least
/// [`MIN_CYCLES`] periods and [`MIN_SAMPLES`] samples.
fn long_enough(n: usize, fs: f64, f: f64) -> bool {
    n as f64 >= MIN_CYCLES * fs / f && n >= MIN_SAMPLES
}

/// Where the least-squares fit starts (step 3 of the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Start {
    /// Initial decay rate, 1/s.
    sigma0: f64,
    /// Initial damped angular frequency, rad/s.
    w0: f64,
    /// Samples of the segment the fit uses.
    samples: usize,
}

/// The fit's start for a segment of `n` samples at `fs` whose spectral peak is `f1` Hz
/// and whose log-envelope decay is `decay`: σ₀ the decay (ζ = 2 % without a positive
/// finite one), ω₀ = 2π·f1, and the segment cut at [`FIT_TIME_CONSTANTS`] / σ₀ but kept
/// to at least [`MIN_CYCLES`] periods plus a sample and [`MIN_SAMPLES`]; `None` when what
/// is left holds fewer than [`MIN_CYCLES`] periods.
fn start_of(n: usize, fs: f64, f1: f64, decay: Option<f64>) -> Option<Start> {
    let sigma0 = decay
        .filter(|s| *s > 0.0 && s.is_finite())
        // No clean envelope: start from ζ = 2 % and let the fit decide.
        .unwrap_or(0.02 * 2.0 * PI * f1);
    let keep = ((FIT_TIME_CONSTANTS / sigma0 * fs).ceil() as usize)
        .max((MIN_CYCLES * fs / f1).ceil() as usize + 1)
        .max(MIN_SAMPLES);
    let samples = n.min(keep);
    (samples as f64 >= MIN_CYCLES * fs / f1).then_some(Start {
        sigma0,
        w0: 2.0 * PI * f1,
        samples,
    })
}

/// A run's dynamics: `dynamics` in report v1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dynamics {
    /// Natural frequency, Hz (median over the transients).
    pub natural_frequency_hz: Option<f64>,
    /// Damping ratio (median over the transients).
    pub damping_ratio: Option<f64>,
    /// Ring-downs that were fitted.
    pub transients: u64,
    /// Sample SD (n − 1) of the transients' natural frequencies, Hz; `None` below two.
    #[serde(default)]
    pub natural_frequency_sd_hz: Option<f64>,
    /// Sample SD (n − 1) of the transients' damping ratios; `None` below two.
    #[serde(default)]
    pub damping_ratio_sd: Option<f64>,
}

/// Summarizes the fits of a run: medians (one odd transient does not move them) and
/// sample SDs. Fits with a non-finite frequency or damping are left out (and not
/// counted in `transients`); no fit gives `None` everywhere, never NaN.
pub fn summarize(fits: &[RingdownFit]) -> Dynamics {
    let used: Vec<&RingdownFit> = fits
        .iter()
        .filter(|f| f.natural_frequency_hz.is_finite() && f.damping_ratio.is_finite())
        .collect();
    let f: Vec<f64> = used.iter().map(|f| f.natural_frequency_hz).collect();
    let z: Vec<f64> = used.iter().map(|f| f.damping_ratio).collect();
    Dynamics {
        natural_frequency_hz: median(&f),
        damping_ratio: median(&z),
        transients: used.len() as u64,
        natural_frequency_sd_hz: f.iter().copied().collect::<Moments>().sd(),
        damping_ratio_sd: z.iter().copied().collect::<Moments>().sd(),
    }
}

/// Median of finite values; `None` when empty.
fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    Some(if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    })
}

/// White-noise SD from the median absolute second difference: for white noise
/// `Δ²r_k = r_(k+1) − 2r_k + r_(k−1)` has variance `6σ²`, and `1.4826·MAD` is the SD of a
/// normal variable. `None` when there are too few samples.
fn noise_sd(r: &[f64]) -> Option<f64> {
    if r.len() < 3 {
        return None;
    }
    let mut d2: Vec<f64> = r
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .collect();
    let mid = d2.len() / 2;
    let (_, m, _) = d2.select_nth_unstable_by(mid, f64::total_cmp);
    Some(1.4826 * *m / 6f64.sqrt())
}

#[cfg(test)]
mod tests;
