//! The FFT peak: the spectrum (`realfft`, checked against a naive DFT in the tests), the
//! dominant frequency of the ring (step 1 of the [module docs](super)), the envelope's
//! peak where the fit starts (step 2), the refined spectral peak and the log-envelope
//! decay that seed the fit (step 3).

use super::super::moments::Regression;
use super::phasor::Phasor;
use nalgebra::Complex;
use std::f64::consts::PI;

/// The spectrum of `x` zero-padded to `m` (a power of two ≥ `x.len()`), bins `0..=m/2`
/// (`X_k = Σ x_j e^(−2πi jk/m)`; the rest mirror these for a real input), by `realfft`
/// with one planner per thread (a ring-down's sizes repeat, so plans are reused).
pub(super) fn spectrum(x: &[f64], m: usize) -> Vec<Complex<f64>> {
    use realfft::RealFftPlanner;
    use std::cell::RefCell;
    thread_local! {
        static PLANNER: RefCell<RealFftPlanner<f64>> = RefCell::new(RealFftPlanner::new());
    }
    debug_assert!(m >= x.len() && m.is_power_of_two());
    let fft = PLANNER.with(|p| p.borrow_mut().plan_fft_forward(m));
    let mut input = fft.make_input_vec();
    input[..x.len()].copy_from_slice(x);
    let mut output = fft.make_output_vec();
    // The lengths are the plan's own, so this cannot fail.
    fft.process(&mut input, &mut output)
        .expect("realfft buffers of the plan's own lengths");
    output
}

/// The frequency of the most prominent narrow peak of the periodogram of `r`, Hz.
///
/// The buffer holds more than the ring: the release step (its spectrum falls as 1/f
/// and, below `f_n/Q`, outweighs the resonance), the tail of the approach, and a jump
/// between its ends. All of these are smooth in frequency; the ring is a peak about
/// `σ/π` wide. So each bin's power is compared with its neighbourhood — the lower of the
/// mean powers over `[k/1.6, k/1.3]` and `[1.3k, 1.6k]` — and the bin with the largest
/// ratio wins (pure noise gives ratios of a few; a ring, tens to thousands). The line
/// through the end samples is removed first, so the zero-padded buffer has no jump.
/// `None` for a constant.
pub(super) fn dominant_frequency(r: &[f64], fs: f64) -> Option<f64> {
    let n = r.len();
    let (first, last) = (r[0], r[n - 1]);
    let slope = (last - first) / (n - 1) as f64;
    let detrended: Vec<f64> = r
        .iter()
        .enumerate()
        .map(|(k, v)| v - first - slope * k as f64)
        .collect();
    let m = n.next_power_of_two();
    let x = spectrum(&detrended, m);
    let power: Vec<f64> = x[..m / 2].iter().map(|xk| xk.norm_sqr()).collect();
    most_prominent(&power).map(|k| k as f64 * fs / m as f64)
}

/// The bin `k ≥ 1` of `power` (bins `0..half`) whose power stands highest above its
/// [`background`] (an infinite ratio over a zero background; the lowest such bin on a
/// tie); bins of zero power and bins without a background are passed over.
pub(super) fn most_prominent(power: &[f64]) -> Option<usize> {
    let mut prefix = Vec::with_capacity(power.len() + 1);
    prefix.push(0.0);
    let mut acc = 0.0;
    for p in power {
        acc += p;
        prefix.push(acc);
    }
    let mut best: Option<(usize, f64)> = None;
    for (k, &p) in power.iter().enumerate().skip(1) {
        let Some(background) = background(&prefix, k) else {
            continue;
        };
        if p <= 0.0 {
            continue;
        }
        // Over a zero background the ratio is +∞ (p > 0): above any finite one.
        let ratio = p / background;
        if best.is_none_or(|(_, b)| ratio > b) {
            best = Some((k, ratio));
        }
    }
    best.map(|(k, _)| k)
}

/// The background of bin `k`: the lower of the mean powers over the bins
/// `⌈k/1.6⌉..=⌊k/1.3⌋` and `⌈1.3k⌉..=⌊1.6k⌋` (the latter cut at the last bin), each
/// when it holds at least two bins; the left one alone when the right one does not;
/// `None` when the left one does not. `prefix[j]` is the power of bins `0..j`.
pub(super) fn background(prefix: &[f64], k: usize) -> Option<f64> {
    let last = prefix.len().checked_sub(2)?;
    let band = |lo: usize, hi: usize| -> Option<f64> {
        let hi = hi.min(last);
        (hi > lo).then(|| (prefix[hi + 1] - prefix[lo]) / (hi + 1 - lo) as f64)
    };
    let kf = k as f64;
    let left = band((kf / 1.6).ceil() as usize, (kf / 1.3).floor() as usize)?;
    match band((kf * 1.3).ceil() as usize, (kf * 1.6).floor() as usize) {
        Some(right) => Some(left.min(right)),
        None => Some(left),
    }
}

/// The start of the one-period window (`period` samples) over which the output
/// demodulated at `f_hz` is largest: the ring just after the release.
pub(super) fn envelope_peak(r: &[f64], fs: f64, f_hz: f64, period: usize) -> Option<usize> {
    if r.len() < period {
        return None;
    }
    let mut sum = Complex::new(0.0, 0.0);
    let mut best: Option<(usize, f64)> = None;
    let z = demodulate(r, fs, f_hz);
    for k in 0..z.len() {
        sum += z[k];
        if k >= period {
            sum -= z[k - period];
        }
        if k + 1 >= period {
            let e = sum.norm_sqr();
            if best.is_none_or(|(_, b)| e > b) {
                best = Some((k + 1 - period, e));
            }
        }
    }
    best.map(|(k, _)| k)
}

/// The damped frequency of `seg`, Hz: peak of the FFT zero-padded to at least 4× the
/// segment, within ±20 % of `f_guess`, refined by a parabola through the peak bin and
/// its neighbours.
pub(super) fn spectral_peak(seg: &[f64], fs: f64, f_guess: f64) -> Option<f64> {
    let mean = seg.iter().sum::<f64>() / seg.len() as f64;
    let centred: Vec<f64> = seg.iter().map(|v| v - mean).collect();
    let m = padded(seg.len());
    let x = spectrum(&centred, m);
    let bin = fs / m as f64;
    let (lo, hi) = search_bins(m, bin, f_guess);
    let mag = |k: usize| x[k].norm();
    let k = (lo..=hi).max_by(|a, b| mag(*a).total_cmp(&mag(*b)))?;
    let delta = vertex(mag(k - 1), mag(k), mag(k + 1));
    // Positive: k ≥ 1 and the vertex is within ±½ of it.
    Some((k as f64 + delta) * bin)
}

/// The zero-padded length of a segment of `n` samples: the power of two at or above
/// `4n` (bins 4 × finer than the segment's own).
pub(super) fn padded(n: usize) -> usize {
    (4 * n).next_power_of_two()
}

/// The bins `lo..=hi` of an `m`-point spectrum (bins `bin` Hz apart) within −20 % and
/// +20 % of `f_guess`, kept inside `1..=m/2 − 1` so that each has two neighbours.
pub(super) fn search_bins(m: usize, bin: f64, f_guess: f64) -> (usize, usize) {
    let lo = ((0.8 * f_guess / bin).floor() as usize).max(1);
    let hi = ((1.2 * f_guess / bin).ceil() as usize).min(m / 2 - 1);
    (lo, hi)
}

/// The vertex of the parabola through `(−1, a)`, `(0, b)`, `(1, c)`: `(a − c) / 2(a − 2b
/// + c)`, within ±½; 0 when the three do not make a peak (`a − 2b + c ≥ 0`).
pub(super) fn vertex(a: f64, b: f64, c: f64) -> f64 {
    let den = a - 2.0 * b + c;
    if den < 0.0 {
        (0.5 * (a - c) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

/// Initial decay rate σ, 1/s: the slope of ln(envelope) against time, the envelope
/// being the one-period average of `seg` demodulated at `f_hz`, sampled every half
/// period while it stays above 8 noise SDs of the envelope (`2σ_n/√period`).
pub(super) fn log_envelope_decay(
    seg: &[f64],
    fs: f64,
    f_hz: f64,
    period: usize,
    noise: f64,
) -> Option<f64> {
    let env = envelope(seg, fs, f_hz, period);
    let peak = env.iter().map(|e| e.1).fold(0.0, f64::max);
    let floor = (8.0 * 2.0 * noise / (period as f64).sqrt()).max(1e-9 * peak);
    let reg: Regression = env
        .iter()
        .take_while(|(_, e)| *e > floor)
        .map(|(t, e)| (*t, e.ln()))
        .collect();
    if reg.n() < 3 {
        return None;
    }
    reg.slope().map(|s| -s)
}

/// The one-period envelope of `seg` at `f_hz` every half period (`period` samples a
/// period): `(t, 2·abs(Σ d)/period)` over the windows of `period` demodulated samples `d`
/// ending at `period`, `period + period/2`, …, with `t` the window's middle, s.
pub(super) fn envelope(seg: &[f64], fs: f64, f_hz: f64, period: usize) -> Vec<(f64, f64)> {
    let step = (period / 2).max(1);
    let d = demodulate(seg, fs, f_hz);
    let mut env: Vec<(f64, f64)> = Vec::new();
    let mut k = period;
    while k <= seg.len() {
        let s: Complex<f64> = d[k - period..k].iter().sum();
        let t = (k as f64 - period as f64 / 2.0) / fs;
        env.push((t, 2.0 * s.norm() / period as f64));
        k += step;
    }
    env
}

/// `r_k·e^(−2πi f k/fs)`: `r` demodulated at `f_hz`.
fn demodulate(r: &[f64], fs: f64, f_hz: f64) -> Vec<Complex<f64>> {
    r.iter()
        .zip(Phasor::new(0.0, 2.0 * PI * f_hz, fs))
        .map(|(v, z)| z.conj() * *v)
        .collect()
}

#[cfg(test)]
mod tests;
