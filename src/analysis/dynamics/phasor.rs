//! The damped phasor `e^(−σt)·e^(iωt)` at the sample times `t = k/fs`, `k = 0, 1, …`,
//! without an `exp` and a `sin_cos` per sample: the fit, the demodulation and the
//! envelope evaluate it at every sample of a ring-down, every iteration, and those two
//! calls were a sixth of a full-rate replay's time.
//!
//! The recurrence `z_{k+1} = z_k·z_1` costs one complex multiplication a sample; each
//! multiplication adds about one rounding (`2⁻⁵³` relative), so it is re-anchored by a
//! direct evaluation every [`ANCHOR`] samples: the recurrence adds at most about
//! `ANCHOR · 2⁻⁵² ≈ 1.4·10⁻¹⁴` relative to the direct value's own rounding (that of its
//! argument `ωt`), far below what a fit of noisy data resolves
//! (unit test `the_recurrence_stays_within_rounding_of_the_direct_value`).

use nalgebra::Complex;

/// Samples between two direct evaluations.
pub(super) const ANCHOR: usize = 64;

/// The iterator of `e^((−σ + iω)k/fs)` for `k = 0, 1, 2, …` (never ends).
#[derive(Debug, Clone)]
pub(super) struct Phasor {
    sigma: f64,
    w: f64,
    fs: f64,
    step: Complex<f64>,
    z: Complex<f64>,
    k: usize,
}

impl Phasor {
    /// The phasor of decay rate `sigma` (1/s) and angular frequency `w` (rad/s) sampled
    /// at `fs` (Hz); `sigma = 0` gives the undamped `e^(iωk/fs)`.
    pub(super) fn new(sigma: f64, w: f64, fs: f64) -> Phasor {
        let mut p = Phasor {
            sigma,
            w,
            fs,
            step: Complex::new(1.0, 0.0),
            z: Complex::new(1.0, 0.0),
            k: 0,
        };
        p.step = p.direct(1);
        p
    }

    /// `e^((−σ + iω)k/fs)` evaluated directly.
    pub(super) fn direct(&self, k: usize) -> Complex<f64> {
        let t = k as f64 / self.fs;
        let e = (-self.sigma * t).exp();
        let (s, c) = (self.w * t).sin_cos();
        Complex::new(e * c, e * s)
    }
}

impl Iterator for Phasor {
    type Item = Complex<f64>;

    #[inline]
    fn next(&mut self) -> Option<Complex<f64>> {
        let z = if self.k.is_multiple_of(ANCHOR) {
            self.direct(self.k)
        } else {
            self.z * self.step
        };
        self.z = z;
        self.k += 1;
        Some(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recurrence_stays_within_rounding_of_the_direct_value() {
        // A ring-down of the fit's size: 500 Hz, σ = 94 1/s, 102.4 kS/s, 40 000 samples
        // (the phasor falls to e^(−36.8) ≈ 1e-16 of its start, so the error is taken
        // relative to each value's own magnitude).
        let p = Phasor::new(94.25, 2.0 * std::f64::consts::PI * 500.0, 102_400.0);
        let mut worst = 0.0f64;
        for (k, z) in p.clone().take(40_000).enumerate() {
            let d = p.direct(k);
            worst = worst.max((z - d).norm() / d.norm());
        }
        // The direct value is itself off by the rounding of its argument ωt (up to
        // 1.2·10³ rad here: 1.2·10³ · 2⁻⁵³ ≈ 1.4·10⁻¹³ rad), and the recurrence adds at most
        // about ANCHOR · 2⁻⁵² ≈ 1.4·10⁻¹⁴; without the anchors, 40 000 multiplications
        // would drift to about 40 000 · 2⁻⁵² ≈ 9·10⁻¹², so 10⁻¹² tells the two apart.
        assert!(worst < 1e-12, "worst {worst:e}");
        // The anchors themselves are exact: the direct value, bit for bit.
        let z: Vec<_> = p.clone().take(3 * ANCHOR + 1).collect();
        assert_eq!(z[2 * ANCHOR], p.direct(2 * ANCHOR));
        assert_eq!(z[0], Complex::new(1.0, 0.0));
    }

    #[test]
    fn an_undamped_phasor_turns_at_its_frequency() {
        // ω = 2π·fs/4: a quarter turn a sample, 1, i, −1, −i, ...
        let fs = 1000.0;
        let z: Vec<_> = Phasor::new(0.0, 2.0 * std::f64::consts::PI * fs / 4.0, fs)
            .take(5)
            .collect();
        let want = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 0.0)];
        for (z, (re, im)) in z.iter().zip(want) {
            assert!(
                (z.re - re).abs() < 1e-15 && (z.im - im).abs() < 1e-15,
                "{z}"
            );
        }
    }
}
