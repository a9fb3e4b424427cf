//! The unit tests of [`super`] (`stage/lumped.rs`), in a file of their own so the code reads
//! in one sitting.

use super::*;
use crate::stage::hinge::Hinge;

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

fn reference_stiffness() -> HingeStiffness {
    // r = 1 mm, t = 0.5 mm, w = 10 mm, E = 72 GPa (flexure-model.md reference).
    Hinge::new(1e-3, 0.5e-3, 10e-3, 72e9).unwrap().stiffness()
}

fn masses() -> AxisMasses {
    AxisMasses::new(2.8e-3, 1.1e-3, 40e-3, 1.3e-3, 0.1e-6, 0.025e-6).unwrap()
}

#[test]
fn matrices_are_symmetric() {
    let k = reference_stiffness();
    let g = Geometry::new(20e-3, 6.6e-3, 15e-3).unwrap();
    for b in InputBoundary::ALL {
        let km = stiffness_matrix(&k, &g, b);
        assert_eq!(km, km.transpose(), "{b:?}");
    }
    let mm = mass_matrix(&g, &masses());
    assert_eq!(mm, mm.transpose());
}

#[test]
fn static_ratio_matches_closed_form() {
    let k = reference_stiffness();
    for &(l1, b1, l4) in &[
        (20e-3, 6.6e-3, 15e-3),
        (19.64e-3, 6.5e-3, 15e-3),
        (30e-3, 10e-3, 8e-3),
        (10e-3, 9e-3, 25e-3),
    ] {
        let g = Geometry::new(l1, b1, l4).unwrap();
        let s = static_response(&k, &g).unwrap();
        let oracle = ratio_closed_form(&k, &g).unwrap();
        assert!(rel(s.per_unit_input.x3c, oracle) < 1e-10, "{l1} {b1} {l4}");
        assert!(oracle < 0.0, "output moves opposite to the input");
        assert_eq!(s.boundary, InputBoundary::Held);
        assert_eq!(s.ratio, s.per_unit_input.x3c.abs());
    }
}

#[test]
fn ratio_tends_to_lever_ratio_for_rigid_axial_hinges() {
    // kx -> ∞ (kx/kphi·L1² ~ 1e8): x3C/eta1 -> −b1/L1 = −0.33.
    let k = HingeStiffness::new(1.0, 1e12, 1e10).unwrap();
    let g = Geometry::new(20e-3, 6.6e-3, 15e-3).unwrap();
    let r = ratio_closed_form(&k, &g).unwrap();
    assert!((r + 0.33).abs() < 1e-6, "{r}");
    let s = static_response(&k, &g).unwrap();
    assert!((s.ratio - 0.33).abs() < 1e-6);
}

#[test]
fn static_response_is_linear_and_rotation_is_lever() {
    let k = reference_stiffness();
    let g = Geometry::new(20e-3, 6.6e-3, 15e-3).unwrap();
    let s = static_response(&k, &g).unwrap();
    let at = static_response_at(&k, &g, 350e-6).unwrap();
    assert_eq!(at.boundary, InputBoundary::Held);
    assert!(rel(at.q.x3c.abs(), s.ratio * 350e-6) < 1e-14);
    assert!(rel(at.output_m, at.q.x3c.abs()) < 1e-15);
    // Lever rotation ≈ eta1/L1 = 350e-6/20e-3 = 0.0175 rad (a little less, since
    // the input hinge and pivot x2 take part of eta1); guides ≈ 115 µm/15 mm
    // = 0.0077 rad, so phi1 governs.
    assert_eq!(at.max_rotation, Rotation::Phi1);
    let phi = at.max_rotation_rad;
    assert!(rel(phi, at.q.phi1.abs()) < 1e-15);
    assert!(phi < 0.0175 && phi > 0.017, "{phi}");
    assert!(matches!(
        static_response_at(&k, &g, 0.0),
        Err(LumpedError::BadInput { .. })
    ));
    assert!(static_response_at(&k, &g, f64::NAN).is_err());
}

#[test]
fn two_mass_spring_chain() {
    // ground —k1=3— m1=1 —k2=2— m2=2:
    // K = [[5, −2], [−2, 2]], M = diag(1, 2);
    // det(K − λM) = (5 − λ)(2 − 2λ) − 4 = 2λ² − 12λ + 6 = 0 → λ = 3 ∓ √6
    // = 0.5505103, 5.4494897; f = sqrt(λ)/2π = 0.1180872, 0.3715330 Hz.
    let k = DMatrix::from_row_slice(2, 2, &[5.0, -2.0, -2.0, 2.0]);
    let m = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]);
    let e = generalized_symmetric_eigen(&k, &m).unwrap();
    let s6 = 6.0_f64.sqrt();
    assert!(rel(e.eigenvalues[0], 3.0 - s6) < 1e-12);
    assert!(rel(e.eigenvalues[1], 3.0 + s6) < 1e-12);
    let f0 = e.eigenvalues[0].sqrt() / (2.0 * PI);
    assert!(rel(f0, 0.1180872) < 1e-6, "{f0}");
    // M-orthonormal: φᵀ M φ = I.
    let g = e.eigenvectors.transpose() * &m * &e.eigenvectors;
    assert!((g - DMatrix::identity(2, 2)).abs().max() < 1e-12);
}

#[test]
fn coupled_mass_matrix() {
    // M = [[2, 1], [1, 2]] has eigenpairs (1, (1,−1)) and (3, (1,1)); with K = 3·I
    // the generalized eigenvalues are 3/1 = 3 and 3/3 = 1: λ = {1, 3}.
    let k = DMatrix::from_row_slice(2, 2, &[3.0, 0.0, 0.0, 3.0]);
    let m = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
    let e = generalized_symmetric_eigen(&k, &m).unwrap();
    assert!(rel(e.eigenvalues[0], 1.0) < 1e-12);
    assert!(rel(e.eigenvalues[1], 3.0) < 1e-12);
    // The λ = 1 mode is the symmetric one: φ ∝ (1, 1).
    let v = e.eigenvectors.column(0);
    assert!((v[0] - v[1]).abs() < 1e-12);
}

#[test]
fn stage_eigenpairs_satisfy_k_phi_equals_lambda_m_phi() {
    let k = reference_stiffness();
    let g = Geometry::new(20e-3, 6.6e-3, 15e-3).unwrap();
    let mm = mass_matrix(&g, &masses());
    for b in InputBoundary::ALL {
        let km = stiffness_matrix(&k, &g, b);
        let e = generalized_symmetric_eigen(&km, &mm).unwrap();
        assert!(e.eigenvalues.windows(2).all(|w| w[0] <= w[1]));
        for (i, &lambda) in e.eigenvalues.iter().enumerate() {
            assert!(lambda > 0.0, "{b:?}: anchored structure has no rigid mode");
            let phi = e.eigenvectors.column(i);
            let resid = &km * phi - (&mm * phi) * lambda;
            let size = (&km * phi).norm();
            assert!(resid.norm() <= 1e-8 * size, "{b:?} mode {i}");
        }
    }
}

#[test]
fn free_input_lowers_every_frequency() {
    // Removing a spring (a positive semidefinite term) can only lower the
    // eigenvalues (Rayleigh quotient), mode by mode.
    let k = reference_stiffness();
    let g = Geometry::new(20e-3, 6.6e-3, 15e-3).unwrap();
    let held = natural_frequencies(&k, &g, &masses(), InputBoundary::Held).unwrap();
    let free = natural_frequencies(&k, &g, &masses(), InputBoundary::Free).unwrap();
    assert_eq!(held.boundary, InputBoundary::Held);
    assert_eq!(free.boundary, InputBoundary::Free);
    assert_eq!(held.frequencies_hz.len(), DOF);
    for (h, f) in held.frequencies_hz.iter().zip(&free.frequencies_hz) {
        assert!(f <= &(h * (1.0 + 1e-12)));
    }
    assert!(free.frequencies_hz[0] < 0.5 * held.frequencies_hz[0]);
}

#[test]
fn bad_inputs_are_errors() {
    assert!(Geometry::new(0.0, 1e-3, 1e-3).is_err());
    assert!(AxisMasses::new(1.0, 1.0, f64::NAN, 1.0, 1.0, 1.0).is_err());
    let k = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
    let m_bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert_eq!(
        generalized_symmetric_eigen(&k, &m_bad),
        Err(LumpedError::MassNotPositiveDefinite)
    );
    let k_neg = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 1.0]);
    let m = DMatrix::identity(2, 2);
    assert!(matches!(
        generalized_symmetric_eigen(&k_neg, &m),
        Err(LumpedError::NegativeEigenvalue { .. })
    ));
    let k3 = DMatrix::<f64>::identity(3, 3);
    assert!(matches!(
        generalized_symmetric_eigen(&k3, &m),
        Err(LumpedError::BadMatrices { .. })
    ));
}

/// Small distinct integers, none of them 1 or 2 (where `2·v` and `2 + v`, or `v·w` and
/// `v/w`, would agree), so that every entry of the printed matrices is a different exact
/// number and a wrong factor, sign or symbol in any one entry changes it:
/// kφ = 5, kx = 3, ky = 7 (N·m/rad, N/m); L1 = 11, b1 = 13, L4 = 17 (m);
/// m1 = 3, m2 = 5, m3 = 7, m4 = 11 (kg), I1C = 13, I4C = 17 (kg·m²).
fn integer_stage() -> (HingeStiffness, Geometry, AxisMasses) {
    (
        HingeStiffness::new(5.0, 3.0, 7.0).unwrap(),
        Geometry::new(11.0, 13.0, 17.0).unwrap(),
        AxisMasses::new(3.0, 5.0, 7.0, 11.0, 13.0, 17.0).unwrap(),
    )
}

#[test]
fn stiffness_matrix_is_the_printed_matrix_entry_by_entry() {
    let (k, g, _) = integer_stage();
    // flexure-model.md, K, by hand with the values of `integer_stage`:
    // 6kx = 18, 2kx = 6, 4kx = 12, 2(L1 − b1)kx = 2·(−2)·3 = −12, 2 b1 kx = 78,
    // 4ky = 28, 2ky = 14, 2 L4 ky = 238, 2kx + 2ky = 20,
    // 2 L1² kx + 2 b1² kx + 6kφ = 726 + 1014 + 30 = 1770,
    // 2 L4² ky + 4kφ = 4046 + 20 = 4066.
    #[rustfmt::skip]
    let held = [
        18.0,  -6.0,   0.0,    0.0,  -12.0,    0.0,
        -6.0,  12.0,   0.0,   -6.0,   78.0,    0.0,
         0.0,   0.0,  28.0,  -14.0,    0.0,  238.0,
         0.0,  -6.0, -14.0,   20.0,    0.0, -238.0,
       -12.0,  78.0,   0.0,    0.0, 1770.0,    0.0,
         0.0,   0.0, 238.0, -238.0,    0.0, 4066.0,
    ];
    assert_eq!(
        stiffness_matrix(&k, &g, InputBoundary::Held),
        DMatrix::from_row_slice(DOF, DOF, &held)
    );
    // Free drops the Hessian of kx (x2 + L1 φ1 − η1)²: 2kx = 6 from (x2, x2),
    // 2kx L1 = 66 from (x2, φ1) and (φ1, x2), 2kx L1² = 726 from (φ1, φ1).
    let mut free = held;
    free[0] = 12.0;
    free[4] = -78.0;
    free[4 * DOF] = -78.0;
    free[4 * DOF + 4] = 1044.0;
    assert_eq!(
        stiffness_matrix(&k, &g, InputBoundary::Free),
        DMatrix::from_row_slice(DOF, DOF, &free)
    );
}

#[test]
fn mass_matrix_is_the_printed_matrix_entry_by_entry() {
    let (_, g, m) = integer_stage();
    // flexure-model.md, M: 2m1 = 6, 2 L1 m1 = 66, 2m2 = 10, 2m4 = 22, L4 m4 = 187, m3 = 7,
    // 2 I1C + 2 L1² m1 = 26 + 726 = 752, 2 I4C + L4² m4 / 2 = 34 + 3179/2 = 1623.5.
    #[rustfmt::skip]
    let expected = [
         6.0,  0.0,   0.0, 0.0,  66.0,    0.0,
         0.0, 10.0,   0.0, 0.0,   0.0,    0.0,
         0.0,  0.0,  22.0, 0.0,   0.0,  187.0,
         0.0,  0.0,   0.0, 7.0,   0.0,    0.0,
        66.0,  0.0,   0.0, 0.0, 752.0,    0.0,
         0.0,  0.0, 187.0, 0.0,   0.0, 1623.5,
    ];
    assert_eq!(
        mass_matrix(&g, &m),
        DMatrix::from_row_slice(DOF, DOF, &expected)
    );
    assert_eq!(m.m3_kg(), 7.0);
}

#[test]
fn input_force_is_the_printed_vector() {
    let (k, g, _) = integer_stage();
    // F = (2 kx η1, 0, 0, 0, 2 kx L1 η1, 0) at η1 = 3: (18, 0, 0, 0, 198, 0).
    assert_eq!(
        input_force(&k, &g, 3.0),
        DVector::from_row_slice(&[18.0, 0.0, 0.0, 0.0, 198.0, 0.0])
    );
}

#[test]
fn natural_frequencies_are_the_square_roots_of_the_eigenvalues_over_two_pi() {
    let (k, g, m) = integer_stage();
    for b in InputBoundary::ALL {
        let e = generalized_symmetric_eigen(&stiffness_matrix(&k, &g, b), &mass_matrix(&g, &m))
            .unwrap();
        let modes = natural_frequencies(&k, &g, &m, b).unwrap();
        assert_eq!(modes.boundary, b);
        let expected: Vec<f64> = e
            .eigenvalues
            .iter()
            .map(|l| l.sqrt() / (2.0 * PI))
            .collect();
        assert_eq!(modes.frequencies_hz, expected, "{b:?}");
    }
}

#[test]
fn names_are_the_json_names() {
    for b in InputBoundary::ALL {
        assert_eq!(serde_json::to_value(b).unwrap(), b.name());
    }
    assert_eq!(InputBoundary::Held.name(), "held");
    assert_eq!(InputBoundary::Free.name(), "free");
    for r in [Rotation::Phi1, Rotation::Phi3] {
        assert_eq!(serde_json::to_value(r).unwrap(), r.name());
    }
    assert_eq!(Rotation::Phi3.name(), "phi3");
    assert!(InputBoundary::Held.describe().contains("held"));
    assert!(InputBoundary::Free.describe().contains("free"));
}

#[test]
fn geometry_accessors_return_what_was_given() {
    let g = Geometry::new(7.0, 11.0, 13.0).unwrap();
    assert_eq!((g.l1_m(), g.b1_m(), g.l4_m()), (7.0, 11.0, 13.0));
}

#[test]
fn the_response_at_an_input_scales_every_coordinate() {
    // Per unit input (2, 3, 5, 7, 11, 13), at η1 = −0.5: (−1, −1.5, −2.5, −3.5, −5.5, −6.5).
    let per = Coordinates {
        x2: 2.0,
        x2c: 3.0,
        x5: 5.0,
        x3c: 7.0,
        phi1: 11.0,
        phi3: 13.0,
    };
    let r = StaticResponse {
        boundary: InputBoundary::Held,
        per_unit_input: per,
        ratio: 7.0,
    };
    let q = r.at_input(-0.5);
    assert_eq!(
        (q.x2, q.x2c, q.x5, q.x3c, q.phi1, q.phi3),
        (-1.0, -1.5, -2.5, -3.5, -5.5, -6.5)
    );
    assert_eq!(r.output_m(-0.5), 3.5);
    // phi3 (13) is larger than phi1 (11): it governs, |13 · −0.5| = 6.5 rad.
    assert_eq!(r.max_rotation_rad(-0.5), (Rotation::Phi3, 6.5));
}

#[test]
fn the_larger_rotation_governs_and_a_tie_is_the_lever_s() {
    let with = |phi1: f64, phi3: f64| StaticResponse {
        boundary: InputBoundary::Held,
        per_unit_input: Coordinates {
            x2: 0.0,
            x2c: 0.0,
            x5: 0.0,
            x3c: 0.3,
            phi1,
            phi3,
        },
        ratio: 0.3,
    };
    assert_eq!(with(-2.0, 1.0).max_rotation_rad(2.0), (Rotation::Phi1, 4.0));
    assert_eq!(with(1.0, -2.0).max_rotation_rad(2.0), (Rotation::Phi3, 4.0));
    // Equal magnitudes: phi1 (the same stress either way; the lever is named).
    assert_eq!(with(1.5, -1.5).max_rotation_rad(2.0), (Rotation::Phi1, 3.0));
}

#[test]
fn non_finite_or_empty_matrices_are_refused() {
    let m = DMatrix::identity(2, 2);
    let k_nan = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, f64::NAN, 1.0]);
    assert!(matches!(
        generalized_symmetric_eigen(&k_nan, &m),
        Err(LumpedError::BadMatrices { k_rows: 2, .. })
    ));
    let m_inf = DMatrix::from_row_slice(2, 2, &[f64::INFINITY, 0.0, 0.0, 1.0]);
    assert!(matches!(
        generalized_symmetric_eigen(&DMatrix::identity(2, 2), &m_inf),
        Err(LumpedError::BadMatrices { .. })
    ));
    let empty = DMatrix::<f64>::zeros(0, 0);
    assert!(matches!(
        generalized_symmetric_eigen(&empty, &empty),
        Err(LumpedError::BadMatrices { k_rows: 0, .. })
    ));
}

#[test]
fn the_closed_form_is_none_when_it_overflows() {
    // kx = ky = kφ = 1e120 (SI): D ~ L1² L4² kx² ky ~ 1e353 overflows to ∞ (and so does the
    // numerator): ∞/∞ is NaN, not a ratio. D is not 0 here, so only the finiteness
    // check can refuse it.
    let k = HingeStiffness::new(1e120, 1e120, 1e120).unwrap();
    let g = Geometry::new(20e-3, 6.6e-3, 15e-3).unwrap();
    assert_eq!(ratio_closed_form(&k, &g), None);
}

#[test]
fn a_round_off_negative_eigenvalue_is_clamped_relative_to_the_largest() {
    // K = diag(−1e-9, 1e6), M = I: λ = −1e-9 and 1e6. The clamp allows
    // |λ| ≤ 1e-12 · max|λ| = 1e-6, so −1e-9 is round-off: 0. −2e-6 is past it: refused.
    let m = DMatrix::identity(2, 2);
    let k = DMatrix::from_row_slice(2, 2, &[-1e-9, 0.0, 0.0, 1e6]);
    let e = generalized_symmetric_eigen(&k, &m).unwrap();
    assert_eq!(e.eigenvalues, [0.0, 1e6]);
    let k = DMatrix::from_row_slice(2, 2, &[-2e-6, 0.0, 0.0, 1e6]);
    assert_eq!(
        generalized_symmetric_eigen(&k, &m),
        Err(LumpedError::NegativeEigenvalue { value: -2e-6 })
    );
}
