//! The circular flexure hinge: closed-form compliances, stiffnesses and the bending
//! stress check.
//!
//! The hinge spans `0 ≤ s ≤ 2r` with thickness `h(s) = t + 2r − 2·sqrt(r² − (s − r)²)`,
//! clamped at one end and loaded at the other. The closed forms are those of
//! `src/stage/flexure-model.md` (the paper's equations (1), (3) and a corrected
//! (5)); the tests check each against numerical quadrature of its Euler–Bernoulli
//! integral:
//!
//! ```text
//! C_thM = ∫ 12 ds / (E w h³)        angular compliance   [rad/(N·m)]
//! C_xF  = ∫ ds / (E w h)            axial compliance     [m/N]
//! C_yF  = ∫ 12 s² ds / (E w h³)     transverse compliance [m/N]
//! ```
//!
//! All quantities are SI (metres, pascals, radians). A [`Hinge`] is validated once at
//! construction; its getters cannot fail afterwards.

use serde::Serialize;
use std::f64::consts::PI;
use thiserror::Error;

/// Why a hinge (or a stress check on it) was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HingeError {
    /// A dimension or material constant was zero, negative, NaN or infinite.
    #[error("hinge parameter `{name}` must be positive and finite, got {}", crate::model::Shown(*.value))]
    NotPositive {
        /// Parameter name, with its unit (e.g. `t_m`).
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The stress limit (a fraction of the yield strength) is outside (0, 1].
    #[error("stress limit must be a fraction in (0, 1], got {}", crate::model::Shown(*.value))]
    LimitOutOfRange {
        /// The offending value.
        value: f64,
    },
    /// The inputs were individually valid but a compliance over- or under-flowed
    /// (e.g. an absurd t/r ratio), so no finite stiffness exists.
    #[error("hinge r={r_m} m, t={t_m} m gives a non-finite {what}")]
    Degenerate {
        /// Which quantity came out non-finite or non-positive.
        what: &'static str,
        /// Notch radius, m.
        r_m: f64,
        /// Neck thickness, m.
        t_m: f64,
    },
}

/// Checks that `value` is positive and finite.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, HingeError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(HingeError::NotPositive { name, value })
    }
}

/// The three stiffnesses of a hinge (or of any lumped elastic element).
///
/// Constructed only through [`HingeStiffness::new`] or [`Hinge::stiffness`], so every
/// value is positive and finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HingeStiffness {
    k_phi: f64,
    k_x: f64,
    k_y: f64,
}

impl HingeStiffness {
    /// Builds a stiffness set from `k_phi` [N·m/rad], `k_x` and `k_y` [N/m].
    pub fn new(k_phi: f64, k_x: f64, k_y: f64) -> Result<Self, HingeError> {
        Ok(Self {
            k_phi: positive("k_phi_nm_per_rad", k_phi)?,
            k_x: positive("k_x_n_per_m", k_x)?,
            k_y: positive("k_y_n_per_m", k_y)?,
        })
    }

    /// Rotational stiffness about the hinge axis, N·m/rad.
    pub fn k_phi(&self) -> f64 {
        self.k_phi
    }

    /// Axial (along the hinge, x) stiffness, N/m.
    pub fn k_x(&self) -> f64 {
        self.k_x
    }

    /// Transverse (y) stiffness at the free end, N/m.
    pub fn k_y(&self) -> f64 {
        self.k_y
    }
}

/// A circular flexure hinge with validated dimensions and its precomputed compliances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hinge {
    r_m: f64,
    t_m: f64,
    w_m: f64,
    e_pa: f64,
    c_thm: f64,
    c_xf: f64,
    c_yf: f64,
}

impl Hinge {
    /// Builds a hinge from notch radius `r_m`, neck thickness `t_m`, out-of-plane width
    /// `w_m` (all metres) and Young's modulus `e_pa` (pascals).
    ///
    /// Every input must be positive and finite; the resulting compliances must be too.
    pub fn new(r_m: f64, t_m: f64, w_m: f64, e_pa: f64) -> Result<Self, HingeError> {
        let r = positive("r_m", r_m)?;
        let t = positive("t_m", t_m)?;
        let w = positive("w_m", w_m)?;
        let e = positive("e_pa", e_pa)?;
        let c_thm = c_thm(r, t, w, e);
        let c_xf = c_xf(r, t, w, e);
        let c_yf = c_yf(r, t, w, e);
        for (what, c) in [("C_thM", c_thm), ("C_xF", c_xf), ("C_yF", c_yf)] {
            let usable = c.is_finite() && c > 0.0 && (1.0 / c).is_finite();
            if !usable {
                return Err(HingeError::Degenerate {
                    what,
                    r_m: r,
                    t_m: t,
                });
            }
        }
        Ok(Self {
            r_m: r,
            t_m: t,
            w_m: w,
            e_pa: e,
            c_thm,
            c_xf,
            c_yf,
        })
    }

    /// Notch radius r, m.
    pub fn r_m(&self) -> f64 {
        self.r_m
    }

    /// Neck (minimum) thickness t, m.
    pub fn t_m(&self) -> f64 {
        self.t_m
    }

    /// Out-of-plane width w, m.
    pub fn w_m(&self) -> f64 {
        self.w_m
    }

    /// Young's modulus E, Pa.
    pub fn e_pa(&self) -> f64 {
        self.e_pa
    }

    /// Angular compliance C_thM = dφ/dM_z, rad/(N·m).
    pub fn c_thm(&self) -> f64 {
        self.c_thm
    }

    /// Axial compliance C_xF = dx/dF_x, m/N.
    pub fn c_xf(&self) -> f64 {
        self.c_xf
    }

    /// Transverse compliance C_yF = dy/dF_y at the free end, m/N.
    pub fn c_yf(&self) -> f64 {
        self.c_yf
    }

    /// The stiffnesses `k_phi = 1/C_thM`, `k_x = 1/C_xF`, `k_y = 1/C_yF`.
    pub fn stiffness(&self) -> HingeStiffness {
        // Finite and positive by construction (checked in `new`).
        HingeStiffness {
            k_phi: 1.0 / self.c_thm,
            k_x: 1.0 / self.c_xf,
            k_y: 1.0 / self.c_yf,
        }
    }

    /// Stress concentration factor `K_t = (1 + t/(2r))^(9/20)`.
    pub fn stress_concentration(&self) -> f64 {
        (1.0 + self.t_m / (2.0 * self.r_m)).powf(0.45)
    }

    /// Maximum bending stress, Pa, when the hinge is rotated by `phi_rad`:
    /// `sigma_max = K_t · 6 · k_phi · |phi| / (w t²)`.
    ///
    /// `None` if `phi_rad` is not finite.
    pub fn max_stress_pa(&self, phi_rad: f64) -> Option<f64> {
        if !phi_rad.is_finite() {
            return None;
        }
        let k_phi = 1.0 / self.c_thm;
        Some(
            self.stress_concentration() * 6.0 * k_phi * phi_rad.abs()
                / (self.w_m * self.t_m * self.t_m),
        )
    }

    /// Allowable rotation, rad, at which the maximum stress reaches
    /// `limit · sigma_yield`: `phi_allow = limit · sigma_yield · w t² / (6 K_t k_phi)`.
    ///
    /// `yield_pa` must be positive and finite and `limit` in (0, 1].
    pub fn allowable_rotation_rad(&self, yield_pa: f64, limit: f64) -> Result<f64, HingeError> {
        let sy = positive("yield_pa", yield_pa)?;
        if !(limit.is_finite() && limit > 0.0 && limit <= 1.0) {
            return Err(HingeError::LimitOutOfRange { value: limit });
        }
        let k_phi = 1.0 / self.c_thm;
        Ok(limit * sy * self.w_m * self.t_m * self.t_m
            / (6.0 * self.stress_concentration() * k_phi))
    }
}

/// `atan(sqrt(1 + 4r/t))`, shared by the closed forms.
fn atan_term(r: f64, t: f64) -> f64 {
    (1.0 + 4.0 * r / t).sqrt().atan()
}

/// Closed-form angular compliance, rad/(N·m).
fn c_thm(r: f64, t: f64, w: f64, e: f64) -> f64 {
    let a = 2.0 * r + t;
    let b = 4.0 * r + t;
    24.0 * r / (e * w * t.powi(3) * a * b.powi(3))
        * (t * b * (6.0 * r * r + 4.0 * r * t + t * t)
            + 6.0 * r * a * a * (t * b).sqrt() * atan_term(r, t))
}

/// Closed-form axial compliance, m/N.
fn c_xf(r: f64, t: f64, w: f64, e: f64) -> f64 {
    let a = 2.0 * r + t;
    let b = 4.0 * r + t;
    (2.0 * a / (t * b).sqrt() * atan_term(r, t) - PI / 2.0) / (e * w)
}

/// Closed-form transverse compliance at the free end, m/N.
fn c_yf(r: f64, t: f64, w: f64, e: f64) -> f64 {
    let a = 2.0 * r + t;
    let b = 4.0 * r + t;
    let s5 = (t.powi(5) * b.powi(5)).sqrt();
    let poly = -80.0 * r.powi(4)
        + 24.0 * r.powi(3) * t
        + 8.0 * (3.0 + 2.0 * PI) * r * r * t * t
        + 4.0 * (1.0 + 2.0 * PI) * r * t.powi(3)
        + PI * t.powi(4);
    let braces = 2.0 * (2.0 + PI) * r
        + PI * t
        + 8.0 * r.powi(3) * (44.0 * r * r + 28.0 * r * t + 5.0 * t * t) / (t * t * b * b)
        + a * (t * b).sqrt() * poly / s5
        - 8.0 * a.powi(4) * (-6.0 * r * r + 4.0 * r * t + t * t) / s5 * atan_term(r, t);
    3.0 / (4.0 * e * w * a) * braces
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adaptive Simpson quadrature on [a, b] with an absolute tolerance `tol`.
    fn adaptive_simpson(f: &dyn Fn(f64) -> f64, a: f64, b: f64, tol: f64) -> f64 {
        fn simpson(f: &dyn Fn(f64) -> f64, a: f64, fa: f64, b: f64, fb: f64) -> (f64, f64, f64) {
            let m = 0.5 * (a + b);
            let fm = f(m);
            (m, fm, (b - a) / 6.0 * (fa + 4.0 * fm + fb))
        }
        #[allow(clippy::too_many_arguments)]
        fn recurse(
            f: &dyn Fn(f64) -> f64,
            a: f64,
            fa: f64,
            b: f64,
            fb: f64,
            m: f64,
            fm: f64,
            whole: f64,
            tol: f64,
            depth: u32,
        ) -> f64 {
            let (lm, flm, left) = simpson(f, a, fa, m, fm);
            let (rm, frm, right) = simpson(f, m, fm, b, fb);
            let delta = left + right - whole;
            if depth == 0 || delta.abs() <= 15.0 * tol {
                return left + right + delta / 15.0;
            }
            recurse(f, a, fa, m, fm, lm, flm, left, tol / 2.0, depth - 1)
                + recurse(f, m, fm, b, fb, rm, frm, right, tol / 2.0, depth - 1)
        }
        let (fa, fb) = (f(a), f(b));
        let (m, fm, whole) = simpson(f, a, fa, b, fb);
        recurse(f, a, fa, b, fb, m, fm, whole, tol, 60)
    }

    /// h(s) = t + 2r − 2·sqrt(r² − (s − r)²) on 0 ≤ s ≤ 2r.
    fn thickness(r: f64, t: f64, s: f64) -> f64 {
        t + 2.0 * r - 2.0 * (r * r - (s - r) * (s - r)).max(0.0).sqrt()
    }

    /// The three Euler–Bernoulli integrals by brute-force quadrature.
    fn integrals(r: f64, t: f64, w: f64, e: f64) -> (f64, f64, f64) {
        let rough = |f: &dyn Fn(f64) -> f64| {
            // Tolerance relative to a coarse estimate so every integral gets ~1e-12.
            let n = 2000;
            let h = 2.0 * r / n as f64;
            let est: f64 = (0..n).map(|i| f((i as f64 + 0.5) * h) * h).sum();
            adaptive_simpson(f, 0.0, 2.0 * r, est.abs() * 1e-13)
        };
        let c_th = rough(&|s| 12.0 / (e * w * thickness(r, t, s).powi(3)));
        let c_x = rough(&|s| 1.0 / (e * w * thickness(r, t, s)));
        let c_y = rough(&|s| 12.0 * s * s / (e * w * thickness(r, t, s).powi(3)));
        (c_th, c_x, c_y)
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn closed_forms_match_quadrature() {
        // Thin, reference-like, and thick hinges (t/r from 0.02 to 2).
        for &(r, t) in &[
            (1e-3, 0.5e-3),
            (2e-3, 0.04e-3),
            (1e-3, 2e-3),
            (3e-3, 0.3e-3),
            (0.5e-3, 0.25e-3),
        ] {
            let (w, e) = (10e-3, 72e9);
            let hinge = Hinge::new(r, t, w, e).unwrap();
            let (q_th, q_x, q_y) = integrals(r, t, w, e);
            assert!(rel(hinge.c_thm(), q_th) < 1e-8, "C_thM r={r} t={t}");
            assert!(rel(hinge.c_xf(), q_x) < 1e-8, "C_xF r={r} t={t}");
            assert!(rel(hinge.c_yf(), q_y) < 1e-8, "C_yF r={r} t={t}");
        }
    }

    #[test]
    fn reference_hinge_values() {
        // flexure-model.md: r = 1 mm, t = 0.5 mm, w = 10 mm, E = 72 GPa gives
        // k_phi = 9.61815 N·m/rad, k_x = 2.77704e8 N/m, k_y = 8.70444e6 N/m.
        let k = Hinge::new(1e-3, 0.5e-3, 10e-3, 72e9).unwrap().stiffness();
        assert!(rel(k.k_phi(), 9.61815) < 1e-6, "{}", k.k_phi());
        assert!(rel(k.k_x(), 2.77704e8) < 1e-6, "{}", k.k_x());
        assert!(rel(k.k_y(), 8.70444e6) < 1e-6, "{}", k.k_y());
    }

    #[test]
    fn thin_hinge_limit() {
        // As t/r -> 0, C_thM / (9π sqrt(r) / (2 E w t^(5/2))) -> 1 − (t/r)/8; the next
        // term is O((t/r)²), so at t/r = 1e-3 the difference is ~1e-7.
        let (r, w, e) = (1e-3, 10e-3, 72e9);
        for &eps in &[1e-2, 1e-3, 1e-4] {
            let t = eps * r;
            let hinge = Hinge::new(r, t, w, e).unwrap();
            let thin = 9.0 * PI * r.sqrt() / (2.0 * e * w * t.powf(2.5));
            let ratio = hinge.c_thm() / thin;
            assert!(
                (ratio - (1.0 - eps / 8.0)).abs() < 2.0 * eps * eps,
                "eps={eps}"
            );
        }
    }

    #[test]
    fn compliances_scale_as_one_over_e_w() {
        let a = Hinge::new(1.2e-3, 0.4e-3, 8e-3, 70e9).unwrap();
        // E·w multiplied by 2.5 · 3 = 7.5.
        let b = Hinge::new(1.2e-3, 0.4e-3, 8e-3 * 2.5, 70e9 * 3.0).unwrap();
        for (ca, cb) in [
            (a.c_thm(), b.c_thm()),
            (a.c_xf(), b.c_xf()),
            (a.c_yf(), b.c_yf()),
        ] {
            assert!(rel(ca / cb, 7.5) < 1e-13);
        }
    }

    #[test]
    fn stress_by_hand() {
        // r = 1 mm, t = 0.5 mm, w = 10 mm, E = 72 GPa, phi = 0.01 rad:
        // K_t = 1.25^0.45 = exp(0.45 · 0.2231436) = 1.1056292
        // M = k_phi·phi = 9.6181506 · 0.01 = 0.096181506 N·m
        // 6M/(w t²) = 0.57708904 / (0.01 · 2.5e-7) = 2.3083561e8 Pa
        // sigma_max = 1.1056292 · 2.3083561e8 = 2.5521860e8 Pa (255.22 MPa)
        let hinge = Hinge::new(1e-3, 0.5e-3, 10e-3, 72e9).unwrap();
        assert!(rel(hinge.stress_concentration(), 1.1056292) < 1e-7);
        let s = hinge.max_stress_pa(0.01).unwrap();
        assert!(rel(s, 2.5521860e8) < 1e-6, "{s}");
        assert_eq!(hinge.max_stress_pa(-0.01), Some(s));
        assert_eq!(hinge.max_stress_pa(f64::NAN), None);
        // phi_allow at 90 % of 503 MPa = 452.7 MPa; the stress per radian is
        // 2.5521860e8 / 0.01 = 2.5521860e10 Pa/rad, so phi_allow = 0.0177377 rad.
        let phi = hinge.allowable_rotation_rad(503e6, 0.9).unwrap();
        assert!(rel(phi, 0.0177377) < 1e-5, "{phi}");
        assert!(rel(hinge.max_stress_pa(phi).unwrap(), 452.7e6) < 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        assert!(matches!(
            Hinge::new(0.0, 1e-3, 1e-2, 7e10),
            Err(HingeError::NotPositive { name: "r_m", .. })
        ));
        assert!(Hinge::new(1e-3, -1e-3, 1e-2, 7e10).is_err());
        assert!(Hinge::new(1e-3, 1e-3, f64::NAN, 7e10).is_err());
        assert!(Hinge::new(1e-3, 1e-3, 1e-2, f64::INFINITY).is_err());
        assert!(matches!(
            Hinge::new(1e-3, 1e-300, 1e-2, 7e10),
            Err(HingeError::Degenerate { .. })
        ));
        let h = Hinge::new(1e-3, 0.5e-3, 1e-2, 7.2e10).unwrap();
        assert!(matches!(
            h.allowable_rotation_rad(503e6, 1.5),
            Err(HingeError::LimitOutOfRange { .. })
        ));
        assert!(h.allowable_rotation_rad(-1.0, 0.9).is_err());
        // The limit's edges: 0 is out, 1 (the yield itself) in, just above 1 out.
        assert!(matches!(
            h.allowable_rotation_rad(503e6, 0.0),
            Err(HingeError::LimitOutOfRange { .. })
        ));
        assert!(h.allowable_rotation_rad(503e6, 1.0).is_ok());
        assert!(h.allowable_rotation_rad(503e6, 1.0 + f64::EPSILON).is_err());
        assert!(HingeStiffness::new(1.0, 0.0, 1.0).is_err());
    }
}
