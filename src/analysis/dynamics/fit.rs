//! The fit: the damped-sinusoid model with its gradient, and Levenberg–Marquardt from a
//! linear start (step 4 of the [module docs](super)); the standard errors of the
//! parameters come from the normal equations at the optimum.

use super::phasor::Phasor;
use super::*;
use nalgebra::{Complex, SMatrix, SVector};

/// The converged least-squares fit: parameters `[a, b, c, σ, ω]` (time from the
/// segment's first sample), residual sum of squares, standard error of σ, samples, and
/// the loop's passes.
pub(super) struct Fit {
    pub(super) p: SVector<f64, 5>,
    pub(super) ssr: f64,
    pub(super) se_sigma: Option<f64>,
    pub(super) n: usize,
    /// Passes of the Levenberg–Marquardt loop (steps tried, accepted or not): how the
    /// tests see which rule ended it.
    #[cfg_attr(not(test), allow(dead_code))]
    pub(super) iterations: usize,
}

impl Fit {
    /// RMS of the residuals.
    pub(super) fn rms(&self) -> f64 {
        (self.ssr / self.n as f64).sqrt()
    }
}

/// The model `e^(−σt)(a cos ωt + b sin ωt) + c` at `t`, and its gradient.
#[inline]
pub(super) fn model(p: &SVector<f64, 5>, t: f64) -> (f64, SVector<f64, 5>) {
    let e = (-p[3] * t).exp();
    let (s, c) = (p[4] * t).sin_cos();
    model_at(p, t, Complex::new(e * c, e * s))
}

/// [`model`] with the damped phasor `z = e^(−σt)·e^(iωt)` given (from a [`Phasor`]).
#[inline]
fn model_at(p: &SVector<f64, 5>, t: f64, z: Complex<f64>) -> (f64, SVector<f64, 5>) {
    let (a, b, c) = (p[0], p[1], p[2]);
    let (ec, es) = (z.re, z.im);
    let osc = a * ec + b * es;
    let grad = SVector::<f64, 5>::from([ec, es, 1.0, -t * osc, t * (b * ec - a * es)]);
    (osc + c, grad)
}

/// The model and its gradient at every sample `k` of a segment (`t = k/fs`).
fn along<'a>(
    y: &'a [f64],
    fs: f64,
    p: &'a SVector<f64, 5>,
) -> impl Iterator<Item = (f64, f64, SVector<f64, 5>)> + 'a {
    y.iter()
        .zip(Phasor::new(p[3], p[4], fs))
        .enumerate()
        .map(move |(k, (v, z))| {
            let (m, g) = model_at(p, k as f64 / fs, z);
            (*v, m, g)
        })
}

/// Residual sum of squares of `p` over `y`.
pub(super) fn ssr(y: &[f64], fs: f64, p: &SVector<f64, 5>) -> f64 {
    along(y, fs, p).map(|(v, m, _)| (v - m) * (v - m)).sum()
}

/// JᵀJ, Jᵀe and the residual sum of squares at `p`.
pub(super) fn normal_equations(
    y: &[f64],
    fs: f64,
    p: &SVector<f64, 5>,
) -> (SMatrix<f64, 5, 5>, SVector<f64, 5>, f64) {
    let mut jtj = SMatrix::<f64, 5, 5>::zeros();
    let mut jte = SVector::<f64, 5>::zeros();
    let mut ss = 0.0;
    for (v, m, g) in along(y, fs, p) {
        let e = v - m;
        jtj.syger(1.0, &g, &g, 1.0);
        jte.axpy(e, &g, 1.0);
        ss += e * e;
    }
    jtj.fill_upper_triangle_with_lower_triangle();
    (jtj, jte, ss)
}

/// Solves `(D⁻¹JᵀJD⁻¹ + λI) u = D⁻¹Jᵀe`, `δ = D⁻¹u` with `D = sqrt(diag JᵀJ)` (Marquardt's
/// scaling: the parameters' units differ by orders of magnitude).
pub(super) fn scaled_step(
    jtj: &SMatrix<f64, 5, 5>,
    jte: &SVector<f64, 5>,
    lambda: f64,
) -> Option<SVector<f64, 5>> {
    let d = jtj.diagonal().map(|x| x.sqrt());
    if d.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return None;
    }
    let mut a = SMatrix::<f64, 5, 5>::from_fn(|i, j| jtj[(i, j)] / (d[i] * d[j]));
    for i in 0..5 {
        a[(i, i)] += lambda;
    }
    let u = a.cholesky()?.solve(&jte.component_div(&d));
    Some(u.component_div(&d))
}

/// Linear least squares for `a, b, c` with σ and ω fixed.
pub(super) fn linear_start(y: &[f64], fs: f64, sigma: f64, w: f64) -> Option<SVector<f64, 5>> {
    let mut ata = SMatrix::<f64, 3, 3>::zeros();
    let mut aty = SVector::<f64, 3>::zeros();
    for (v, z) in y.iter().zip(Phasor::new(sigma, w, fs)) {
        let g = SVector::<f64, 3>::from([z.re, z.im, 1.0]);
        ata.syger(1.0, &g, &g, 1.0);
        aty.axpy(*v, &g, 1.0);
    }
    ata.fill_upper_triangle_with_lower_triangle();
    let abc = ata.cholesky()?.solve(&aty);
    Some(SVector::<f64, 5>::from([abc[0], abc[1], abc[2], sigma, w]))
}

/// The [`scaled_step`] at the first damping from `lambda` up, ×10 a try, at which the
/// scaled system is positive definite, and that damping; `None` past 1e10 (a parameter
/// without influence, e.g. no amplitude, fails at every damping).
pub(super) fn damped_step(
    jtj: &SMatrix<f64, 5, 5>,
    jte: &SVector<f64, 5>,
    mut lambda: f64,
) -> Option<(SVector<f64, 5>, f64)> {
    loop {
        if let Some(delta) = scaled_step(jtj, jte, lambda) {
            return Some((delta, lambda));
        }
        lambda *= 10.0;
        if lambda > 1e10 {
            return None;
        }
    }
}

/// Whether the fit may step to `q`: a decaying ring (σ > 0) of a positive frequency
/// below Nyquist (0 < ω < π·fs), every parameter finite.
pub(super) fn admissible(q: &SVector<f64, 5>, fs: f64) -> bool {
    q[3] > 0.0 && q[4] > 0.0 && q[4] < PI * fs && q.iter().all(|v| v.is_finite())
}

/// The stop rule after a step `delta` to `q` that lowered the residual sum of squares
/// from `ss` to `sq`: the decay rate's step within 1e-10 and the frequency's within
/// 1e-12 of their values (the frequency is known to far more digits), or a gain below
/// 1e-14 of the sum (rounding).
pub(super) fn converged(delta: &SVector<f64, 5>, q: &SVector<f64, 5>, ss: f64, sq: f64) -> bool {
    let small_step = delta[3].abs() <= 1e-10 * q[3].abs() && delta[4].abs() <= 1e-12 * q[4].abs();
    let small_gain = ss - sq <= 1e-14 * ss;
    small_step || small_gain
}

/// Levenberg–Marquardt from (σ₀, ω₀) with the amplitudes and the offset from linear
/// least squares. `None` when the problem is singular (no amplitude, under 5 samples).
pub(super) fn levenberg_marquardt(y: &[f64], fs: f64, sigma0: f64, w0: f64) -> Option<Fit> {
    let mut p = linear_start(y, fs, sigma0, w0).filter(|_| y.len() >= 5)?;
    let (mut jtj, mut jte, mut ss) = normal_equations(y, fs, &p);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..MAX_ITER {
        iterations += 1;
        let (delta, damped) = damped_step(&jtj, &jte, lambda)?;
        lambda = damped;
        let q = p + delta;
        let sq = if admissible(&q, fs) {
            ssr(y, fs, &q)
        } else {
            f64::INFINITY
        };
        if sq < ss {
            let done = converged(&delta, &q, ss, sq);
            p = q;
            (jtj, jte, ss) = normal_equations(y, fs, &p);
            lambda = (lambda / 10.0).max(1e-12);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e10 {
                break;
            }
        }
    }
    let dof = y.len().saturating_sub(5).max(1) as f64;
    let d = jtj.diagonal().map(|x| x.sqrt());
    let se_sigma = SMatrix::<f64, 5, 5>::from_fn(|i, j| jtj[(i, j)] / (d[i] * d[j]))
        .cholesky()
        .map(|c| c.inverse()[(3, 3)] / (d[3] * d[3]))
        .map(|v| (ss / dof * v).sqrt())
        .filter(|v| v.is_finite());
    Some(Fit {
        p,
        ssr: ss,
        se_sigma,
        n: y.len(),
        iterations,
    })
}

#[cfg(test)]
mod tests;
