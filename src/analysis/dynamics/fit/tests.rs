//! The damped-sinusoid model, its gradient, the normal equations, the Marquardt step and
//! the fit, each against a value computed another way (by hand, by finite differences,
//! by an unscaled solve of the same system).

use super::*;
use nalgebra::{SMatrix, SVector};

fn p(a: f64, b: f64, c: f64, sigma: f64, w: f64) -> SVector<f64, 5> {
    SVector::<f64, 5>::from([a, b, c, sigma, w])
}

fn close(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got:e}, want {want:e} ± {tol:e}"
    );
}

#[test]
fn rms_is_the_root_of_the_mean_square_residual() {
    // ssr 8 over 2 samples: sqrt(8 / 2) = 2.
    let f = Fit {
        p: p(0.0, 0.0, 0.0, 1.0, 1.0),
        ssr: 8.0,
        se_sigma: None,
        n: 2,
        iterations: 1,
    };
    assert_eq!(f.rms(), 2.0);
}

#[test]
fn the_model_and_its_gradient_by_hand() {
    // a = 3, b = 4, c = 5, σ = 0.5 /s, ω = 2 rad/s at t = 0.75 s:
    // e^(−0.375) = 0.68728928, cos 1.5 = 0.07073720, sin 1.5 = 0.99749499,
    // ec = 0.68728928 · 0.07073720 = 0.04861692, es = 0.68728928 · 0.99749499 = 0.68556761,
    // osc = 3 · 0.04861692 + 4 · 0.68556761 = 2.88812120, value = osc + 5 = 7.88812120;
    // ∂/∂σ = −t · osc = −2.16609090, ∂/∂ω = t (b·ec − a·es) = 0.75 · (0.19446768 − 2.05670283)
    // = −1.39667636.
    let (m, g) = model(&p(3.0, 4.0, 5.0, 0.5, 2.0), 0.75);
    close(m, 7.888_121_20, 1e-8, "value");
    let want = [
        0.048_616_92,
        0.685_567_61,
        1.0,
        -2.166_090_90,
        -1.396_676_36,
    ];
    for (i, w) in want.iter().enumerate() {
        close(g[i], *w, 1e-8, &format!("gradient {i}"));
    }
}

#[test]
fn the_gradient_is_the_derivative_of_the_model() {
    // Central differences, h = 1e-6: error O(h²) ≈ 1e-12 times the third derivative.
    let q = p(-1.3, 2.2, 0.7, 3.1, 40.0);
    for t in [0.0, 0.013, 0.2, 0.61] {
        let (_, g) = model(&q, t);
        for i in 0..5 {
            let h = 1e-6;
            let mut up = q;
            let mut down = q;
            up[i] += h;
            down[i] -= h;
            let fd = (model(&up, t).0 - model(&down, t).0) / (2.0 * h);
            close(
                g[i],
                fd,
                1e-6 * (1.0 + fd.abs()),
                &format!("∂/∂p{i} at t = {t}"),
            );
        }
    }
}

/// A noise-free damped sinusoid of `n` samples at `fs` from `q`, plus `extra` (cycled).
fn signal(q: &SVector<f64, 5>, fs: f64, n: usize, extra: &[f64]) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let e = if extra.is_empty() {
                0.0
            } else {
                extra[k % extra.len()]
            };
            model(q, k as f64 / fs).0 + e
        })
        .collect()
}

#[test]
fn ssr_sums_the_squared_residuals_at_t_k_over_fs() {
    // Residuals 1, −2, 3 repeated over 300 samples: 100 · (1 + 4 + 9) = 1400. The
    // samples are at t = k/fs with fs = 4 Hz (another fs shifts every model value).
    let q = p(1.5, -0.5, 0.25, 0.3, 5.0);
    let y = signal(&q, 4.0, 300, &[1.0, -2.0, 3.0]);
    close(ssr(&y, 4.0, &q), 1400.0, 1e-9, "ssr");
    let other = ssr(&y, 8.0, &q);
    assert!((other - 1400.0).abs() > 1.0, "ssr at another fs {other}");
}

#[test]
fn normal_equations_are_the_sums_over_the_samples() {
    let q = p(1.5, -0.5, 0.25, 0.3, 5.0);
    let fs = 4.0;
    let y = signal(&q, fs, 150, &[0.1, -0.3, 0.2, 0.05]);
    // The other parameters than those that made y, so that every residual is non-zero.
    let at = p(1.4, -0.6, 0.2, 0.35, 5.1);
    let (jtj, jte, ss) = normal_equations(&y, fs, &at);
    let mut want_jtj = SMatrix::<f64, 5, 5>::zeros();
    let mut want_jte = SVector::<f64, 5>::zeros();
    let mut want_ss = 0.0;
    for (k, v) in y.iter().enumerate() {
        let (m, g) = model(&at, k as f64 / fs);
        let e = v - m;
        for i in 0..5 {
            want_jte[i] += e * g[i];
            for j in 0..5 {
                want_jtj[(i, j)] += g[i] * g[j];
            }
        }
        want_ss += e * e;
    }
    for i in 0..5 {
        close(
            jte[i],
            want_jte[i],
            1e-10 * (1.0 + want_jte[i].abs()),
            "Jᵀe",
        );
        for j in 0..5 {
            let w = want_jtj[(i, j)];
            close(
                jtj[(i, j)],
                w,
                1e-10 * (1.0 + w.abs()),
                &format!("JᵀJ[{i},{j}]"),
            );
        }
    }
    close(ss, want_ss, 1e-10 * want_ss, "ss");
    close(ss, ssr(&y, fs, &at), 1e-10 * want_ss, "ss = ssr");
}

#[test]
fn the_scaled_step_of_a_diagonal_system_by_hand() {
    // JᵀJ = diag(4, 9, 16, 25, 36), Jᵀe = (2, 3, 4, 5, 6): D = (2, 3, 4, 5, 6), the scaled
    // matrix is I. λ = 0: u = D⁻¹Jᵀe = 1, δ = D⁻¹u = (1/2, 1/3, 1/4, 1/5, 1/6) (Gauss–Newton).
    // λ = 1: (I + I) u = 1, u = 1/2, δ = (1/4, 1/6, 1/8, 1/10, 1/12).
    let jtj = SMatrix::<f64, 5, 5>::from_diagonal(&SVector::from([4.0, 9.0, 16.0, 25.0, 36.0]));
    let jte = SVector::<f64, 5>::from([2.0, 3.0, 4.0, 5.0, 6.0]);
    let gn = scaled_step(&jtj, &jte, 0.0).unwrap();
    let lm = scaled_step(&jtj, &jte, 1.0).unwrap();
    for i in 0..5 {
        let d = (i + 2) as f64;
        close(gn[i], 1.0 / d, 1e-15, "Gauss–Newton");
        close(lm[i], 0.5 / d, 1e-15, "λ = 1");
    }
}

#[test]
fn the_scaled_step_solves_the_damped_normal_equations() {
    // D⁻¹JᵀJD⁻¹ + λI = D⁻¹(JᵀJ + λD²)D⁻¹, so δ solves (JᵀJ + λ·diag JᵀJ) δ = Jᵀe: checked
    // by an LU solve of that unscaled system.
    let entries = noise(35, 2.0);
    let j = SMatrix::<f64, 7, 5>::from_fn(|r, c| entries[r * 5 + c] * (1.0 + c as f64));
    let jtj = j.transpose() * j;
    let jte = SVector::<f64, 5>::from([0.3, -1.2, 2.0, 0.1, -0.4]);
    for lambda in [0.0, 1e-3, 0.7, 30.0] {
        let got = scaled_step(&jtj, &jte, lambda).unwrap();
        let damped = jtj + SMatrix::<f64, 5, 5>::from_diagonal(&(jtj.diagonal() * lambda));
        let want = damped.lu().solve(&jte).unwrap();
        for i in 0..5 {
            close(
                got[i],
                want[i],
                1e-9 * (1.0 + want[i].abs()),
                &format!("λ {lambda}, δ{i}"),
            );
        }
    }
}

#[test]
fn no_step_without_a_positive_finite_diagonal_or_a_definite_matrix() {
    let jte = SVector::<f64, 5>::from([1.0; 5]);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut jtj = SMatrix::<f64, 5, 5>::identity();
        jtj[(3, 3)] = bad;
        assert_eq!(scaled_step(&jtj, &jte, 0.0), None, "diagonal {bad}");
    }
    // Positive diagonal, not positive definite: rows 0 and 1 are [1, 2; 2, 1].
    let mut jtj = SMatrix::<f64, 5, 5>::identity();
    jtj[(0, 1)] = 2.0;
    jtj[(1, 0)] = 2.0;
    assert_eq!(scaled_step(&jtj, &jte, 0.0), None);
    // Damped enough (scaled: [1+λ, 2; 2, 1+λ], definite for λ > 1) it has a step.
    assert!(scaled_step(&jtj, &jte, 1.5).is_some());
}

#[test]
fn the_linear_start_recovers_the_amplitudes_and_the_offset() {
    let q = p(1.5, -0.5, 0.25, 3.0, 60.0);
    let y = signal(&q, 500.0, 200, &[]);
    let s = linear_start(&y, 500.0, 3.0, 60.0).unwrap();
    for i in 0..5 {
        close(s[i], q[i], 1e-10, &format!("p{i}"));
    }
    // ω = 0: the sine column is zero, the 3 × 3 system singular.
    assert_eq!(linear_start(&y, 500.0, 3.0, 0.0), None);
}

#[test]
fn the_fit_recovers_a_noise_free_ring_from_a_start_off_by_ten_percent() {
    let q = p(1.5, -0.5, 0.25, 3.0, 60.0);
    let fs = 500.0;
    let y = signal(&q, fs, 400, &[]);
    for (s0, w0) in [(2.7, 66.0), (3.3, 54.0), (6.0, 63.0)] {
        let f = levenberg_marquardt(&y, fs, s0, w0).unwrap();
        for i in 0..5 {
            close(
                f.p[i],
                q[i],
                1e-9 * (1.0 + q[i].abs()),
                &format!("p{i} from ({s0}, {w0})"),
            );
        }
        assert!(f.ssr < 1e-20, "ssr {}", f.ssr);
        assert_eq!(f.n, 400);
    }
}

/// A fixed pseudo-random sequence in [−0.5, 0.5) (a linear congruential generator), so
/// the noisy fit below is the same on every run.
fn noise(n: usize, amplitude: f64) -> Vec<f64> {
    let mut s: u64 = 0x2545_f491_4f6c_dd1d;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            amplitude * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
        })
        .collect()
}

#[test]
fn a_noisy_fit_is_a_minimum_and_its_decay_se_is_s2_times_the_inverse() {
    let q = p(1.5, -0.5, 0.25, 3.0, 60.0);
    let fs = 500.0;
    let n = 400;
    let y = signal(&q, fs, n, &noise(n, 0.2));
    let f = levenberg_marquardt(&y, fs, 3.3, 63.0).unwrap();
    // At the optimum the gradient of the ssr, −2Jᵀe, vanishes (relative to its scale
    // sqrt(diag JᵀJ · ssr)), and no parameter moved either way lowers the ssr.
    let (jtj, jte, ss) = normal_equations(&y, fs, &f.p);
    assert_eq!(ss, f.ssr);
    for i in 0..5 {
        let scale = (jtj[(i, i)] * ss).sqrt();
        assert!(
            jte[i].abs() <= 1e-6 * scale,
            "Jᵀe{i} = {:e} of {scale:e}",
            jte[i]
        );
        for h in [1e-4, -1e-4] {
            let mut moved = f.p;
            moved[i] += h * (1.0 + f.p[i].abs());
            assert!(ssr(&y, fs, &moved) > f.ssr, "p{i} moved by {h}");
        }
    }
    // SE(σ) = sqrt(s² · [(JᵀJ)⁻¹]₃₃), s² = ssr / (n − 5): the unscaled inverse by LU.
    let inv = jtj.lu().try_inverse().unwrap();
    let want = (ss / (n - 5) as f64 * inv[(3, 3)]).sqrt();
    close(f.se_sigma.unwrap(), want, 1e-9 * want, "SE(σ)");
    // And it says something: the noise (SD 0.2/√12 = 0.058) against a 1.58 amplitude.
    assert!(want > 0.0 && want < 0.1 * q[3], "SE(σ) {want}");
    close(f.p[3], q[3], 0.1 * q[3], "σ near the truth");
}

#[test]
fn a_growing_ring_is_fitted_with_a_positive_decay_rate() {
    // σ = −0.5 /s (a ring that grows): every accepted step keeps σ > 0, so the fit ends
    // at σ > 0 however well a negative σ would fit.
    let q = p(1.5, -0.5, 0.25, -0.5, 60.0);
    let fs = 500.0;
    let y = signal(&q, fs, 400, &[]);
    let f = levenberg_marquardt(&y, fs, 1.0, 60.0).unwrap();
    assert!(f.p[3] > 0.0, "σ {}", f.p[3]);
    assert!(f.p.iter().all(|v| v.is_finite()));
}

#[test]
fn no_fit_of_a_signal_without_amplitude_or_with_too_few_samples() {
    // All zeros: a = b = 0, so σ and ω have no influence (zero columns of J).
    assert!(levenberg_marquardt(&[0.0; 64], 500.0, 3.0, 60.0).is_none());
    // Fewer samples than the 5 parameters: underdetermined (the 3 × 3 linear start of
    // two samples is singular too, but rounding can let its Cholesky through).
    for n in 1..5 {
        let y: Vec<f64> = (0..n).map(|k| 1.0 - 0.3 * k as f64).collect();
        assert!(
            levenberg_marquardt(&y, 500.0, 3.0, 60.0).is_none(),
            "{n} samples"
        );
    }
}

#[test]
fn with_few_samples_the_se_uses_one_degree_of_freedom_at_least() {
    // 6 samples: n − 5 = 1. The fit of 6 noisy samples need not mean anything; its SE
    // is still s² = ssr / 1 times the inverse.
    let q = p(1.5, -0.5, 0.25, 3.0, 600.0);
    let fs = 500.0;
    let y = signal(&q, fs, 6, &noise(6, 0.2));
    let f = levenberg_marquardt(&y, fs, 3.3, 630.0).unwrap();
    if let Some(se) = f.se_sigma {
        let (jtj, _, ss) = normal_equations(&y, fs, &f.p);
        let want = (ss / 1.0 * jtj.lu().try_inverse().unwrap()[(3, 3)]).sqrt();
        close(se, want, 1e-6 * want, "SE(σ) with 1 dof");
    }
}

#[test]
fn a_step_is_admissible_only_to_a_decaying_ring_below_nyquist() {
    let fs = 1000.0;
    let nyquist = PI * fs;
    assert!(admissible(&p(1.0, -1.0, 0.5, 3.0, 60.0), fs));
    assert!(admissible(&p(1.0, -1.0, 0.5, 1e-300, 1e-300), fs));
    assert!(admissible(
        &p(1.0, -1.0, 0.5, 3.0, nyquist * (1.0 - 1e-15)),
        fs
    ));
    for (sigma, w) in [
        (0.0, 60.0),
        (-3.0, 60.0),
        (3.0, 0.0),
        (3.0, -60.0),
        (3.0, nyquist),
    ] {
        assert!(
            !admissible(&p(1.0, -1.0, 0.5, sigma, w), fs),
            "σ {sigma}, ω {w}"
        );
    }
    // Nyquist of another rate: 2000 Hz allows ω = 1.5·π·1000.
    assert!(admissible(&p(1.0, -1.0, 0.5, 3.0, 1.5 * nyquist), 2.0 * fs));
    assert!(!admissible(&p(1.0, -1.0, 0.5, 3.0, 1.5 * nyquist), fs));
    for i in 0..5 {
        let mut q = p(1.0, -1.0, 0.5, 3.0, 60.0);
        q[i] = f64::NAN;
        assert!(!admissible(&q, fs), "NaN p{i}");
        q[i] = f64::INFINITY;
        assert!(!admissible(&q, fs), "∞ p{i}");
    }
}

#[test]
fn the_stop_rule_at_each_of_its_limits() {
    // q: σ = 4, ω = 2⁹ = 512 (so 1e-10·σ and 1e-12·ω are the limits on their steps);
    // a gain of 1 from ss = 2 (far above 1e-14·ss), unless said.
    let q = p(0.3, 0.2, 0.1, 4.0, 512.0);
    let step = |ds: f64, dw: f64| SVector::<f64, 5>::from([1.0, 1.0, 1.0, ds, dw]);
    let (lim_s, lim_w) = (1e-10 * 4.0, 1e-12 * 512.0);
    assert!(converged(&step(lim_s, lim_w), &q, 2.0, 1.0));
    assert!(converged(&step(-lim_s, -lim_w), &q, 2.0, 1.0));
    assert!(!converged(&step(lim_s * 1.001, lim_w), &q, 2.0, 1.0));
    assert!(!converged(&step(lim_s, lim_w * 1.001), &q, 2.0, 1.0));
    assert!(!converged(&step(-lim_s * 1.001, 0.0), &q, 2.0, 1.0));
    assert!(!converged(&step(0.0, -lim_w * 1.001), &q, 2.0, 1.0));
    // The limits scale with the values: at σ = 8, ω = 1024 twice the steps pass.
    let q2 = p(0.3, 0.2, 0.1, 8.0, 1024.0);
    assert!(converged(&step(2.0 * lim_s, 2.0 * lim_w), &q2, 2.0, 1.0));
    assert!(!converged(&step(2.0 * lim_s, 2.0 * lim_w), &q, 2.0, 1.0));
    // A large step with a gain of at most 1e-14 of the sum stops too: ss = 1, the gain
    // 2⁻⁴⁷ = 7.1e-15 ≤ 1e-14; 2⁻⁴⁶ = 1.42e-14 is not.
    let big = step(1.0, 1.0);
    assert!(converged(&big, &q, 1.0, 1.0 - 2f64.powi(-47)));
    assert!(!converged(&big, &q, 1.0, 1.0 - 2f64.powi(-46)));
    // At ss = 2⁴⁰ the same relative gains.
    let s = 2f64.powi(40);
    assert!(converged(&big, &q, s, s - 2f64.powi(-7)));
    assert!(!converged(&big, &q, s, s - 2f64.powi(-6)));
}

#[test]
fn the_damping_grows_tenfold_until_the_system_is_definite() {
    // Unit diagonal, so the scaled matrix is JᵀJ itself: rows 0 and 1 are [1, b; b, 1],
    // positive definite with λI added exactly when 1 + λ > b.
    let with = |b: f64| {
        let mut jtj = SMatrix::<f64, 5, 5>::identity();
        jtj[(0, 1)] = b;
        jtj[(1, 0)] = b;
        jtj
    };
    let jte = SVector::<f64, 5>::from([1.0, 0.0, 0.0, 0.0, 0.0]);
    // b = 2.5: definite from λ > 1.5, so 1e-3, 1e-2, 0.1 and 1 fail, 10 is taken.
    let (delta, lambda) = damped_step(&with(2.5), &jte, 1e-3).unwrap();
    assert_eq!(lambda, 10.0);
    assert_eq!(Some(delta), scaled_step(&with(2.5), &jte, 10.0));
    // Already definite: the damping asked for.
    assert_eq!(damped_step(&with(0.5), &jte, 1e-3).unwrap().1, 1e-3);
    // b = 5e9: 1e9 fails and 1e-3·10¹³ = 1e10 exactly (checked) is the last damping
    // tried; b = 2e10 needs more than the cap.
    let mut top = 1e-3;
    for _ in 0..13 {
        top *= 10.0;
    }
    assert_eq!(top, 1e10);
    assert_eq!(damped_step(&with(5e9), &jte, 1e-3).unwrap().1, 1e10);
    assert_eq!(damped_step(&with(2e10), &jte, 1e-3), None);
    // A zero diagonal fails at every damping.
    let mut flat = SMatrix::<f64, 5, 5>::identity();
    flat[(4, 4)] = 0.0;
    assert_eq!(damped_step(&flat, &jte, 1e-3), None);
}

#[test]
fn the_fit_ends_on_its_stop_rule_or_its_damping_cap_not_its_iteration_cap() {
    // From the truth itself the first step is already below the stop rule's limits.
    let q = p(1.5, -0.5, 0.25, 3.0, 60.0);
    let fs = 500.0;
    let y = signal(&q, fs, 400, &[]);
    assert_eq!(
        levenberg_marquardt(&y, fs, 3.0, 60.0).unwrap().iterations,
        1
    );
    // From 10 % off, and with noise, a handful of passes.
    assert!(levenberg_marquardt(&y, fs, 2.7, 66.0).unwrap().iterations <= 15);
    let noisy = signal(&q, fs, 400, &noise(400, 0.2));
    assert!(
        levenberg_marquardt(&noisy, fs, 3.3, 63.0)
            .unwrap()
            .iterations
            <= 15
    );
    // A growing ring drives σ toward 0, where every step past it is refused: the
    // damping grows tenfold a refusal, and the fit ends when it passes 1e10, before
    // MAX_ITER passes.
    let g = p(1.5, -0.5, 0.25, -0.5, 60.0);
    let y = signal(&g, fs, 400, &[]);
    let f = levenberg_marquardt(&y, fs, 0.1, 60.0).unwrap();
    assert!(f.iterations < MAX_ITER, "{} passes", f.iterations);
    assert!(f.p[3] > 0.0 && f.p[3] < 1e-6, "σ {}", f.p[3]);
}

#[test]
fn a_fit_whose_every_step_is_refused_ends_when_the_damping_passes_1e10() {
    // A growing ring (σ = −0.5/s) from σ₀ = 1e-300: every step wants σ < 0 and leaves
    // σ₀ + δσ < 0 (δσ is far larger than 1e-300 at any damping here), so every step is
    // refused and the damping goes 1e-3 → 1e-2 → … The pass that refuses at 1e-3 · 10¹³
    // = 1e10 exactly (checked in `the_damping_grows_tenfold_until_the_system_is_definite`)
    // continues; the next, at 1e11, ends the fit: 14 passes, at the start.
    let g = p(1.5, -0.5, 0.25, -0.5, 60.0);
    let fs = 500.0;
    let y = signal(&g, fs, 400, &[]);
    let f = levenberg_marquardt(&y, fs, 1e-300, 60.0).unwrap();
    assert_eq!(f.iterations, 14);
    assert_eq!(f.p[3], 1e-300);
    assert_eq!(f.p[4], 60.0);
}
