//! What `stagecal model` reports, built and rendered: pure report builders
//! ([`model_report`], [`hinge_report`]) and their text renderers. The command itself
//! (its flags, reading the stage description) is `cli::model`'s.
//!
//! `stagecal model` prints the hinge stiffnesses, the predicted reduction ratio
//! (boundary `held`), the outputs at the maximum and minimum input, all six natural
//! frequencies of both axes under both input boundary conditions, the stress check at
//! the maximum input and Table 3 (analytical and FEM rows). `stagecal model hinge`
//! prints one hinge's compliances and stiffnesses.

use crate::stage::description::Stage;
use crate::stage::hinge::{Hinge, HingeError};
use crate::stage::lumped::{
    natural_frequencies, ratio_closed_form, static_response, AxisMasses, InputBoundary,
    LumpedError, Rotation,
};
use crate::stage::table3::{table3, Method, Table3, Table3Inputs, Table3Values};
use serde::Serialize;

mod render;
pub(crate) use render::num;
#[cfg(test)]
pub(crate) use render::sig;
pub use render::{
    render_hinge_text, render_model_text, stress_fail_explanation, stress_warning, DEFAULT_SOURCE,
};

/// Why the `model` report could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The lumped model was refused (e.g. a matrix is not positive definite).
    #[error(transparent)]
    Lumped(#[from] LumpedError),
    /// The stress check was refused.
    #[error(transparent)]
    Hinge(#[from] HingeError),
    /// The static solve gave a non-finite hinge rotation.
    #[error("the static solve gave a non-finite hinge rotation {}", crate::model::Shown(*.value))]
    NonFiniteRotation {
        /// The offending rotation, rad.
        value: f64,
    },
}

/// Which axis a result belongs to (the crate's axis type).
pub use crate::model::Axis;

/// One hinge's dimensions, compliances and stiffnesses (the `model hinge` output).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HingeReport {
    /// Notch radius, mm.
    pub r_mm: f64,
    /// Neck thickness, mm.
    pub t_mm: f64,
    /// Width, mm.
    pub w_mm: f64,
    /// Young's modulus, GPa.
    pub e_gpa: f64,
    /// Rotational stiffness, N·m/rad.
    pub k_phi_nm_per_rad: f64,
    /// Axial stiffness, N/m.
    pub k_x_n_per_m: f64,
    /// Transverse stiffness, N/m.
    pub k_y_n_per_m: f64,
    /// Angular compliance C_thM, rad/(N·m).
    pub c_thm_rad_per_nm: f64,
    /// Axial compliance C_xF, m/N.
    pub c_x_m_per_n: f64,
    /// Transverse compliance C_yF, m/N.
    pub c_y_m_per_n: f64,
    /// Stress concentration factor K_t, dimensionless.
    pub stress_concentration: f64,
}

/// The static prediction (always boundary `held`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StaticReport {
    /// The boundary condition used (`held`; the ratio is undefined for `free`).
    pub boundary: InputBoundary,
    /// Reduction ratio |x3C/eta1| from the static solve.
    pub ratio: f64,
    /// The same from the closed-form oracle (|value|), or `None` if undefined.
    pub ratio_closed_form: Option<f64>,
    /// True: the output platform moves opposite to the input (x3C/eta1 < 0).
    pub output_opposite_to_input: bool,
    /// Maximum input, µm.
    pub max_input_um: f64,
    /// Output |x3C| at the maximum input, µm.
    pub output_at_max_um: f64,
    /// Minimum input, µm.
    pub min_input_um: f64,
    /// Output |x3C| at the minimum input, µm.
    pub output_at_min_um: f64,
    /// Guide-link translation |x5| per unit input (parasitic), dimensionless.
    pub x5_per_input: f64,
}

/// Natural frequencies of one axis under one boundary condition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisModes {
    /// The axis.
    pub axis: Axis,
    /// The boundary condition used.
    pub boundary: InputBoundary,
    /// All six natural frequencies, Hz, ascending.
    pub frequencies_hz: Vec<f64>,
}

/// The hinge stress check at the maximum input.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StressReport {
    /// The boundary condition used (`held`, from the static solve).
    pub boundary: InputBoundary,
    /// The input at which the stress is evaluated, µm.
    pub input_um: f64,
    /// The generalized rotation with the largest magnitude.
    pub rotation: Rotation,
    /// Its magnitude, rad.
    pub rotation_rad: f64,
    /// Maximum bending stress, MPa.
    pub max_stress_mpa: f64,
    /// Yield strength, MPa.
    pub yield_mpa: f64,
    /// Maximum stress as a percentage of the yield strength.
    pub percent_of_yield: f64,
    /// The allowed stress, percent of yield.
    pub limit_percent_of_yield: f64,
    /// The allowed stress, MPa.
    pub limit_mpa: f64,
    /// Rotation at which the allowed stress is reached, rad.
    pub allowable_rotation_rad: f64,
    /// Input at which the allowed stress is reached (linear model), µm.
    pub input_at_limit_um: f64,
    /// Whether the maximum stress is within the limit.
    pub pass: bool,
}

/// Everything `stagecal model` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelReport {
    /// The description's name, if any.
    pub stage_name: Option<String>,
    /// Where the description came from (a path, or the embedded default).
    pub stage_source: String,
    /// The hinge.
    pub hinge: HingeReport,
    /// The static prediction.
    #[serde(rename = "static")]
    pub static_response: StaticReport,
    /// Natural frequencies: x held, x free, y held, y free.
    pub frequencies: Vec<AxisModes>,
    /// The stress check at the maximum input.
    pub stress: StressReport,
    /// Table 3: analytical and FEM rows (measurements come from the analysis layer).
    pub table3: Table3,
}

/// The `model hinge` report of one hinge (pure).
pub fn hinge_report(h: &Hinge) -> HingeReport {
    let k = h.stiffness();
    HingeReport {
        r_mm: h.r_m() * 1e3,
        t_mm: h.t_m() * 1e3,
        w_mm: h.w_m() * 1e3,
        e_gpa: h.e_pa() * 1e-9,
        k_phi_nm_per_rad: k.k_phi(),
        k_x_n_per_m: k.k_x(),
        k_y_n_per_m: k.k_y(),
        c_thm_rad_per_nm: h.c_thm(),
        c_x_m_per_n: h.c_xf(),
        c_y_m_per_n: h.c_yf(),
        stress_concentration: h.stress_concentration(),
    }
}

/// The `model` report of a stage (pure). `stage_source` is only echoed.
pub fn model_report(stage: &Stage, stage_source: &str) -> Result<ModelReport, ModelError> {
    let k = stage.hinge.stiffness();
    let g = &stage.geometry;
    let s = static_response(&k, g)?;
    let (max_in, min_in) = (stage.max_input_m, stage.min_input_m);
    let static_report = StaticReport {
        boundary: s.boundary,
        ratio: s.ratio,
        ratio_closed_form: ratio_closed_form(&k, g).map(f64::abs),
        output_opposite_to_input: s.per_unit_input.x3c < 0.0,
        max_input_um: max_in * 1e6,
        output_at_max_um: s.output_m(max_in) * 1e6,
        min_input_um: min_in * 1e6,
        output_at_min_um: s.output_m(min_in) * 1e6,
        x5_per_input: s.per_unit_input.x5.abs(),
    };

    let axes: [(Axis, &AxisMasses); 2] = [(Axis::X, &stage.masses_x), (Axis::Y, &stage.masses_y)];
    let mut frequencies = Vec::with_capacity(4);
    for (axis, masses) in axes {
        for boundary in InputBoundary::ALL {
            let modes = natural_frequencies(&k, g, masses, boundary)?;
            frequencies.push(AxisModes {
                axis,
                boundary: modes.boundary,
                frequencies_hz: modes.frequencies_hz,
            });
        }
    }

    let (rotation, rotation_rad) = s.max_rotation_rad(max_in);
    let hinge = &stage.hinge;
    let stress_pa = hinge
        .max_stress_pa(rotation_rad)
        .ok_or(ModelError::NonFiniteRotation {
            value: rotation_rad,
        })?;
    let phi_allow = hinge.allowable_rotation_rad(stage.yield_pa, stage.stress_limit)?;
    let limit_pa = stage.stress_limit * stage.yield_pa;
    let stress = StressReport {
        boundary: s.boundary,
        input_um: max_in * 1e6,
        rotation,
        rotation_rad,
        max_stress_mpa: stress_pa * 1e-6,
        yield_mpa: stage.yield_pa * 1e-6,
        percent_of_yield: stress_pa / stage.yield_pa * 100.0,
        limit_percent_of_yield: stage.stress_limit * 100.0,
        limit_mpa: limit_pa * 1e-6,
        allowable_rotation_rad: phi_allow,
        input_at_limit_um: max_in * phi_allow / rotation_rad * 1e6,
        pass: stress_pa <= limit_pa,
    };

    // The model rows hold at the description's input limits (the FEM figures are
    // given at the same ones).
    let limits = |v: Table3Values| Table3Values {
        input_at_max_um: Some(max_in * 1e6),
        input_at_min_um: Some(min_in * 1e6),
        ..v
    };
    let table = table3(&Table3Inputs {
        analytical: limits(Table3Values {
            output_at_max_um: static_report.output_at_max_um,
            output_at_min_um: Some(static_report.output_at_min_um),
            ratio: static_report.ratio,
            input_at_max_um: None,
            input_at_min_um: None,
        }),
        fem_x: stage.fem_x.map(limits),
        fem_y: stage.fem_y.map(limits),
        measured_x: None,
        measured_y: None,
    });

    Ok(ModelReport {
        stage_name: stage.name.clone(),
        stage_source: stage_source.to_string(),
        hinge: hinge_report(hinge),
        static_response: static_report,
        frequencies,
        stress,
        table3: table,
    })
}
