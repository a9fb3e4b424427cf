//! The 6-DOF lumped (Lagrangian) model of one axis of the stage: mass and stiffness
//! matrices, the static solve for the reduction ratio, the closed-form ratio oracle,
//! and the natural frequencies from the generalized symmetric eigenproblem.
//!
//! Generalized coordinates, in this order (see [`Coordinates`]):
//! `q = (x2, x2C, x5, x3C, phi1, phi3)`. The paper's "x1" is the lever's input point
//! `x2 + L1·phi1`. `M`, `K` and `F` are the Hessians of the paper's T and Π taken as
//! printed (paired terms carry no ½), as written out in
//! `src/stage/flexure-model.md`.
//!
//! # Input boundary conditions
//!
//! The paper does not say how it treated the actuator (screw) end, so every result
//! says which of the two [`InputBoundary`] conditions it used:
//!
//! - [`InputBoundary::Held`]: the printed model. The first potential term
//!   `k_x (x2 + L1 phi1 − eta1)²` couples the lever input point to the prescribed
//!   input `eta1`; for dynamics the actuator tip is held (`eta1` fixed). This is the
//!   only case with a static forcing, so the static ratio is defined only here.
//! - [`InputBoundary::Free`]: that first term removed from `K` (actuator tip free).
//!   There is no forcing at all, so only natural frequencies are reported.
//!
//! Units are SI throughout (m, kg, kg·m², N/m, N·m/rad, Hz).

use crate::stage::hinge::HingeStiffness;
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::Serialize;
use std::f64::consts::PI;
use thiserror::Error;

/// Number of generalized coordinates of one axis.
pub const DOF: usize = 6;

/// Why a lumped-model computation was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LumpedError {
    /// A length, mass or inertia was zero, negative, NaN or infinite.
    #[error("lumped-model parameter `{name}` must be positive and finite, got {}", crate::model::Shown(*.value))]
    NotPositive {
        /// Parameter name, with its unit.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The input displacement was zero or not finite (a ratio needs a nonzero input).
    #[error("input displacement must be nonzero and finite, got {} m", crate::model::Shown(*.value))]
    BadInput {
        /// The offending value, m.
        value: f64,
    },
    /// The mass matrix has no Cholesky factor (not symmetric positive definite).
    #[error("mass matrix is not positive definite")]
    MassNotPositiveDefinite,
    /// The stiffness matrix has no Cholesky factor, so the static solve is undefined.
    #[error("stiffness matrix is not positive definite (the structure is not anchored)")]
    StiffnessNotPositiveDefinite,
    /// A generalized eigenvalue came out clearly negative (unstable or invalid K).
    #[error("generalized eigenvalue {} < 0: stiffness matrix is indefinite", crate::model::Shown(*.value))]
    NegativeEigenvalue {
        /// The offending eigenvalue ω², rad²/s².
        value: f64,
    },
    /// The matrices are not square, not of the same size, or contain non-finite values.
    #[error("matrices must be square, of equal size and finite (got K {k_rows}x{k_cols}, M {m_rows}x{m_cols})")]
    BadMatrices {
        /// Rows of K.
        k_rows: usize,
        /// Columns of K.
        k_cols: usize,
        /// Rows of M.
        m_rows: usize,
        /// Columns of M.
        m_cols: usize,
    },
}

fn positive(name: &'static str, value: f64) -> Result<f64, LumpedError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(LumpedError::NotPositive { name, value })
    }
}

/// How the actuator end of the lever is treated. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputBoundary {
    /// The printed model: the input spring `k_x (x2 + L1 phi1 − eta1)²` is present and
    /// the actuator tip is held at `eta1`.
    Held,
    /// The input spring removed (actuator tip free); no static forcing exists.
    Free,
}

impl InputBoundary {
    /// Both conditions, in a fixed order (`Held`, `Free`).
    pub const ALL: [InputBoundary; 2] = [InputBoundary::Held, InputBoundary::Free];

    /// A lower-case name (`held`, `free`), the same as the JSON form.
    pub fn name(self) -> &'static str {
        match self {
            InputBoundary::Held => "held",
            InputBoundary::Free => "free",
        }
    }

    /// A one-line description for text output.
    pub fn describe(self) -> &'static str {
        match self {
            InputBoundary::Held => "input spring present, actuator tip held; as printed",
            InputBoundary::Free => "input spring removed, actuator tip free",
        }
    }
}

/// Lever and guide lengths of one axis, validated positive and finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Geometry {
    l1_m: f64,
    b1_m: f64,
    l4_m: f64,
}

impl Geometry {
    /// `l1_m`: lever pivot to input point; `b1_m`: lever pivot to output link;
    /// `l4_m`: length of the guide (support) links. All metres.
    pub fn new(l1_m: f64, b1_m: f64, l4_m: f64) -> Result<Self, LumpedError> {
        Ok(Self {
            l1_m: positive("l1_m", l1_m)?,
            b1_m: positive("b1_m", b1_m)?,
            l4_m: positive("l4_m", l4_m)?,
        })
    }

    /// L1, m.
    pub fn l1_m(&self) -> f64 {
        self.l1_m
    }

    /// b1, m.
    pub fn b1_m(&self) -> f64 {
        self.b1_m
    }

    /// L4, m.
    pub fn l4_m(&self) -> f64 {
        self.l4_m
    }
}

/// Rigid-body masses and inertias of one axis, validated positive and finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisMasses {
    m1_kg: f64,
    m2_kg: f64,
    m3_kg: f64,
    m4_kg: f64,
    i1c_kg_m2: f64,
    i4c_kg_m2: f64,
}

impl AxisMasses {
    /// `m1` lever, `m2` intermediate link, `m3` output platform, `m4` guide link (kg);
    /// `i1c`, `i4c` centroidal inertias of lever and guide link (kg·m²).
    pub fn new(
        m1_kg: f64,
        m2_kg: f64,
        m3_kg: f64,
        m4_kg: f64,
        i1c_kg_m2: f64,
        i4c_kg_m2: f64,
    ) -> Result<Self, LumpedError> {
        Ok(Self {
            m1_kg: positive("m1_kg", m1_kg)?,
            m2_kg: positive("m2_kg", m2_kg)?,
            m3_kg: positive("m3_kg", m3_kg)?,
            m4_kg: positive("m4_kg", m4_kg)?,
            i1c_kg_m2: positive("i1c_kg_m2", i1c_kg_m2)?,
            i4c_kg_m2: positive("i4c_kg_m2", i4c_kg_m2)?,
        })
    }

    /// Output platform mass m3, kg.
    pub fn m3_kg(&self) -> f64 {
        self.m3_kg
    }
}

/// The six generalized coordinates (or their values per unit input).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Coordinates {
    /// Lever pivot translation x2.
    pub x2: f64,
    /// Intermediate link translation x2C.
    pub x2c: f64,
    /// Guide link translation x5.
    pub x5: f64,
    /// Output platform translation x3C (the stage output).
    pub x3c: f64,
    /// Lever rotation phi1 (also the rotation of the lever's hinges).
    pub phi1: f64,
    /// Guide link rotation phi3 (also the rotation of the guide hinges).
    pub phi3: f64,
}

impl Coordinates {
    fn from_vector(q: &DVector<f64>) -> Self {
        Self {
            x2: q[0],
            x2c: q[1],
            x5: q[2],
            x3c: q[3],
            phi1: q[4],
            phi3: q[5],
        }
    }

    fn scaled(&self, s: f64) -> Self {
        Self {
            x2: self.x2 * s,
            x2c: self.x2c * s,
            x5: self.x5 * s,
            x3c: self.x3c * s,
            phi1: self.phi1 * s,
            phi3: self.phi3 * s,
        }
    }
}

/// Which generalized rotation governs the hinge stress.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rotation {
    /// The lever rotation phi1.
    Phi1,
    /// The guide-link rotation phi3.
    Phi3,
}

impl Rotation {
    /// `phi1` or `phi3`.
    pub fn name(self) -> &'static str {
        match self {
            Rotation::Phi1 => "phi1",
            Rotation::Phi3 => "phi3",
        }
    }
}

/// The static response to the input, always for [`InputBoundary::Held`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StaticResponse {
    /// The boundary condition used; always `Held` (the only one with a forcing).
    pub boundary: InputBoundary,
    /// The solution of `K q = F` per metre of input `eta1` (m/m and rad/m).
    pub per_unit_input: Coordinates,
    /// The reduction ratio `|x3C / eta1|`.
    pub ratio: f64,
}

impl StaticResponse {
    /// All coordinates at input `eta1_m` (the model is linear).
    pub fn at_input(&self, eta1_m: f64) -> Coordinates {
        self.per_unit_input.scaled(eta1_m)
    }

    /// Magnitude of the output `|x3C|`, m, at input `eta1_m`.
    pub fn output_m(&self, eta1_m: f64) -> f64 {
        (self.per_unit_input.x3c * eta1_m).abs()
    }

    /// The largest hinge rotation `max(|phi1|, |phi3|)`, rad, at input `eta1_m`, and
    /// which generalized rotation it is (phi1 when the two are equal).
    pub fn max_rotation_rad(&self, eta1_m: f64) -> (Rotation, f64) {
        let p1 = (self.per_unit_input.phi1 * eta1_m).abs();
        let p3 = (self.per_unit_input.phi3 * eta1_m).abs();
        if p3 > p1 {
            (Rotation::Phi3, p3)
        } else {
            (Rotation::Phi1, p1)
        }
    }
}

/// Natural frequencies of one axis under one boundary condition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Modes {
    /// The boundary condition used.
    pub boundary: InputBoundary,
    /// The six natural frequencies, Hz, ascending.
    pub frequencies_hz: Vec<f64>,
}

/// The solution of a generalized symmetric eigenproblem `K φ = λ M φ`.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralizedEigen {
    /// Eigenvalues λ = ω², ascending (rad²/s² when K and M are SI).
    pub eigenvalues: Vec<f64>,
    /// M-orthonormal eigenvectors, one column per eigenvalue, in the same order.
    pub eigenvectors: DMatrix<f64>,
}

/// The stiffness matrix `K` for `boundary` (6×6, SI).
///
/// `Held` is exactly the printed matrix; `Free` drops the Hessian of
/// `k_x (x2 + L1 phi1 − eta1)²`, i.e. `2kx` from (x2,x2), `2kx L1` from (x2,phi1)
/// and (phi1,x2), and `2kx L1²` from (phi1,phi1).
pub fn stiffness_matrix(k: &HingeStiffness, g: &Geometry, boundary: InputBoundary) -> DMatrix<f64> {
    let (kx, ky, kp) = (k.k_x(), k.k_y(), k.k_phi());
    let (l1, b1, l4) = (g.l1_m, g.b1_m, g.l4_m);
    #[rustfmt::skip]
    let mut km = DMatrix::from_row_slice(DOF, DOF, &[
        6.0 * kx,              -2.0 * kx,     0.0,            0.0,                   2.0 * (l1 - b1) * kx,                              0.0,
        -2.0 * kx,             4.0 * kx,      0.0,            -2.0 * kx,             2.0 * b1 * kx,                                     0.0,
        0.0,                   0.0,           4.0 * ky,       -2.0 * ky,             0.0,                                               2.0 * l4 * ky,
        0.0,                   -2.0 * kx,     -2.0 * ky,      2.0 * kx + 2.0 * ky,   0.0,                                               -2.0 * l4 * ky,
        2.0 * (l1 - b1) * kx,  2.0 * b1 * kx, 0.0,            0.0,                   2.0 * l1 * l1 * kx + 2.0 * b1 * b1 * kx + 6.0 * kp, 0.0,
        0.0,                   0.0,           2.0 * l4 * ky,  -2.0 * l4 * ky,        0.0,                                               2.0 * l4 * l4 * ky + 4.0 * kp,
    ]);
    if boundary == InputBoundary::Free {
        km[(0, 0)] -= 2.0 * kx;
        km[(0, 4)] -= 2.0 * kx * l1;
        km[(4, 0)] -= 2.0 * kx * l1;
        km[(4, 4)] -= 2.0 * kx * l1 * l1;
    }
    km
}

/// The mass matrix `M` (6×6, SI), as printed.
#[rustfmt::skip]
pub fn mass_matrix(g: &Geometry, m: &AxisMasses) -> DMatrix<f64> {
    let (l1, l4) = (g.l1_m, g.l4_m);
    let (m1, m2, m3, m4) = (m.m1_kg, m.m2_kg, m.m3_kg, m.m4_kg);
    let (i1, i4) = (m.i1c_kg_m2, m.i4c_kg_m2);
    DMatrix::from_row_slice(DOF, DOF, &[
        2.0 * m1,      0.0,       0.0,       0.0, 2.0 * l1 * m1,                 0.0,
        0.0,           2.0 * m2,  0.0,       0.0, 0.0,                           0.0,
        0.0,           0.0,       2.0 * m4,  0.0, 0.0,                           l4 * m4,
        0.0,           0.0,       0.0,       m3,  0.0,                           0.0,
        2.0 * l1 * m1, 0.0,       0.0,       0.0, 2.0 * i1 + 2.0 * l1 * l1 * m1, 0.0,
        0.0,           0.0,       l4 * m4,   0.0, 0.0,                           2.0 * i4 + l4 * l4 * m4 / 2.0,
    ])
}

/// The generalized force `F = (2 kx eta1, 0, 0, 0, 2 kx L1 eta1, 0)` of the `Held`
/// model (the `Free` model has none).
pub fn input_force(k: &HingeStiffness, g: &Geometry, eta1_m: f64) -> DVector<f64> {
    let kx = k.k_x();
    DVector::from_row_slice(&[
        2.0 * kx * eta1_m,
        0.0,
        0.0,
        0.0,
        2.0 * kx * g.l1_m * eta1_m,
        0.0,
    ])
}

/// Solves `K q = F` (boundary `Held`) for a unit input and returns the response per
/// unit input and the ratio `|x3C/eta1|`.
///
/// There is no `Free` variant: with the input spring removed nothing forces the
/// stage, so a static ratio does not exist for that boundary condition.
pub fn static_response(k: &HingeStiffness, g: &Geometry) -> Result<StaticResponse, LumpedError> {
    let km = stiffness_matrix(k, g, InputBoundary::Held);
    let f = input_force(k, g, 1.0);
    let chol = km
        .cholesky()
        .ok_or(LumpedError::StiffnessNotPositiveDefinite)?;
    let q = chol.solve(&f);
    if q.iter().any(|v| !v.is_finite()) {
        return Err(LumpedError::StiffnessNotPositiveDefinite);
    }
    let per_unit_input = Coordinates::from_vector(&q);
    Ok(StaticResponse {
        boundary: InputBoundary::Held,
        ratio: per_unit_input.x3c.abs(),
        per_unit_input,
    })
}

/// The static state at one input displacement, boundary `Held`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StaticAtInput {
    /// The boundary condition used; always `Held`.
    pub boundary: InputBoundary,
    /// The input displacement eta1, m.
    pub eta1_m: f64,
    /// All generalized coordinates at this input (m and rad).
    pub q: Coordinates,
    /// Magnitude of the output `|x3C|`, m.
    pub output_m: f64,
    /// The generalized rotation with the largest magnitude.
    pub max_rotation: Rotation,
    /// Its magnitude, rad (the rotation of the most-bent hinges).
    pub max_rotation_rad: f64,
}

/// The static state at input `eta1_m` (nonzero and finite), boundary `Held`.
pub fn static_response_at(
    k: &HingeStiffness,
    g: &Geometry,
    eta1_m: f64,
) -> Result<StaticAtInput, LumpedError> {
    if !(eta1_m.is_finite() && eta1_m != 0.0) {
        return Err(LumpedError::BadInput { value: eta1_m });
    }
    let r = static_response(k, g)?;
    let (max_rotation, max_rotation_rad) = r.max_rotation_rad(eta1_m);
    Ok(StaticAtInput {
        boundary: r.boundary,
        eta1_m,
        q: r.at_input(eta1_m),
        output_m: r.output_m(eta1_m),
        max_rotation,
        max_rotation_rad,
    })
}

/// The closed-form static oracle, signed: `x3C/eta1 = −kx (L4² ky + 4kφ)(L1 b1 kx − 3kφ) / D`
/// with `D` as in `flexure-model.md`. Negative means the output moves opposite to the
/// input. `None` if `D` is zero or the result is not finite.
pub fn ratio_closed_form(k: &HingeStiffness, g: &Geometry) -> Option<f64> {
    let (kx, ky, kp) = (k.k_x(), k.k_y(), k.k_phi());
    let (l1, b1, l4) = (g.l1_m, g.b1_m, g.l4_m);
    let d = l1 * l1 * l4 * l4 * kx * kx * ky
        + 4.0 * l1 * l1 * kp * kx * kx
        + 6.0 * l1 * l1 * kp * kx * ky
        + 4.0 * l1 * b1 * kp * kx * ky
        + 6.0 * l4 * l4 * kp * kx * ky
        + 4.0 * b1 * b1 * kp * kx * ky
        + 24.0 * kp * kp * kx
        + 30.0 * kp * kp * ky;
    let r = -kx * (l4 * l4 * ky + 4.0 * kp) * (l1 * b1 * kx - 3.0 * kp) / d;
    (d != 0.0 && r.is_finite()).then_some(r)
}

/// Solves the generalized symmetric eigenproblem `K φ = λ M φ` for symmetric `K` and
/// symmetric positive definite `M`: Cholesky `M = L Lᵀ`, then the eigenvalues of
/// `A = L⁻¹ K L⁻ᵀ` (nalgebra's `SymmetricEigen`) and `φ = L⁻ᵀ v`.
///
/// Eigenvalues are returned ascending. Round-off negatives of size ≤ 1e-12·max|λ|
/// (rigid-body modes) are clamped to 0; larger negatives are an error.
pub fn generalized_symmetric_eigen(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
) -> Result<GeneralizedEigen, LumpedError> {
    let n = k.nrows();
    if !k.is_square()
        || m.shape() != k.shape()
        || n == 0
        || k.iter().chain(m.iter()).any(|v| !v.is_finite())
    {
        return Err(LumpedError::BadMatrices {
            k_rows: k.nrows(),
            k_cols: k.ncols(),
            m_rows: m.nrows(),
            m_cols: m.ncols(),
        });
    }
    let chol = m
        .clone()
        .cholesky()
        .ok_or(LumpedError::MassNotPositiveDefinite)?;
    let l = chol.l();
    // X = L⁻¹ K, then A = L⁻¹ Xᵀ = L⁻¹ Kᵀ L⁻ᵀ = L⁻¹ K L⁻ᵀ (K symmetric).
    let x = l
        .solve_lower_triangular(k)
        .ok_or(LumpedError::MassNotPositiveDefinite)?;
    let a = l
        .solve_lower_triangular(&x.transpose())
        .ok_or(LumpedError::MassNotPositiveDefinite)?;
    // Remove round-off asymmetry before the symmetric solver.
    let a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let scale = eig.eigenvalues.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let mut eigenvalues = Vec::with_capacity(n);
    let mut vectors = DMatrix::zeros(n, n);
    let lt = l.transpose();
    for (col, &i) in order.iter().enumerate() {
        let mut lambda = eig.eigenvalues[i];
        if lambda < 0.0 {
            if lambda.abs() <= 1e-12 * scale {
                lambda = 0.0;
            } else {
                return Err(LumpedError::NegativeEigenvalue { value: lambda });
            }
        }
        eigenvalues.push(lambda);
        let v = eig.eigenvectors.column(i).into_owned();
        let phi = lt
            .solve_upper_triangular(&v)
            .ok_or(LumpedError::MassNotPositiveDefinite)?;
        vectors.set_column(col, &phi);
    }
    Ok(GeneralizedEigen {
        eigenvalues,
        eigenvectors: vectors,
    })
}

/// Natural frequencies `f = sqrt(λ)/2π`, Hz, ascending, of one axis under `boundary`.
pub fn natural_frequencies(
    k: &HingeStiffness,
    g: &Geometry,
    m: &AxisMasses,
    boundary: InputBoundary,
) -> Result<Modes, LumpedError> {
    let eig = generalized_symmetric_eigen(&stiffness_matrix(k, g, boundary), &mass_matrix(g, m))?;
    Ok(Modes {
        boundary,
        frequencies_hz: eig
            .eigenvalues
            .iter()
            .map(|l| l.sqrt() / (2.0 * PI))
            .collect(),
    })
}

#[cfg(test)]
mod tests;
