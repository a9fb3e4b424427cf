//! The stage description: a TOML file naming the material, the hinge, the lever
//! geometry, the per-axis masses, the input range and (optionally) the paper's FEM
//! results, in the units written in each field name.
//!
//! [`StageDescription`] is the raw serde form (`deny_unknown_fields`, every field
//! documented); [`Stage`] is the checked form in SI units that the model functions
//! take. [`from_toml_str`] and [`load`] go straight to a [`Stage`]; [`load`] is the
//! only function of the stage core that does I/O. The shipped example
//! `deploy/stage.toml` is embedded as [`DEFAULT_STAGE_TOML`].

use crate::stage::hinge::{Hinge, HingeError};
use crate::stage::lumped::{AxisMasses, Geometry, LumpedError};
use crate::stage::table3::Table3Values;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use thiserror::Error;

/// The shipped description of the paper's stage (`deploy/stage.toml`), used when no
/// `--stage` file is given.
pub const DEFAULT_STAGE_TOML: &str = include_str!("../../deploy/stage.toml");

/// Why a stage description was refused.
#[derive(Debug, Error)]
pub enum DescriptionError {
    /// The file could not be read.
    #[error("cannot read stage description {path}")]
    Io {
        /// The path that was read.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema (unknown or missing keys).
    #[error("invalid TOML or keys")]
    Parse(#[from] toml::de::Error),
    /// A value was outside its allowed range.
    #[error("`{field}` {reason}, got {}", crate::model::Shown(*.value))]
    Invalid {
        /// The TOML key, e.g. `input.min_input_um`.
        field: &'static str,
        /// What was expected.
        reason: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The hinge was refused.
    #[error("invalid hinge")]
    Hinge(#[from] HingeError),
    /// The geometry or masses were refused.
    #[error("invalid lumped-model parameters")]
    Lumped(#[from] LumpedError),
    /// A file read by [`load`] was refused: the file, and why.
    #[error("stage description {}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// Why it was refused.
        #[source]
        source: Box<DescriptionError>,
    },
}

/// A stage description as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageDescription {
    /// A free-form name for reports.
    #[serde(default)]
    pub name: Option<String>,
    /// The hinge material.
    pub material: MaterialDescription,
    /// The hinge dimensions (all twelve hinges of an axis are identical).
    pub hinge: HingeDescription,
    /// The lever and guide lengths (identical for both axes).
    pub lever: LeverDescription,
    /// The input range used for the predictions.
    #[serde(default)]
    pub input: InputDescription,
    /// Rigid-body masses per axis.
    pub axis: AxesDescription,
    /// FEM results to compare with, per axis (the paper's Table 3).
    #[serde(default)]
    pub fem: Option<FemDescription>,
}

/// Material constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialDescription {
    /// Young's modulus, GPa.
    pub e_gpa: f64,
    /// Yield strength, MPa.
    pub yield_mpa: f64,
    /// Allowed fraction of the yield strength for the stress check, in (0, 1];
    /// default 0.9 (the paper's design limit).
    #[serde(default = "default_stress_limit")]
    pub stress_limit: f64,
}

fn default_stress_limit() -> f64 {
    0.9
}

/// Circular hinge dimensions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HingeDescription {
    /// Notch radius r, mm.
    pub r_mm: f64,
    /// Neck (minimum) thickness t, mm.
    pub t_mm: f64,
    /// Out-of-plane width w (the plate thickness), mm.
    pub w_mm: f64,
}

/// Lever and guide lengths of the lumped model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeverDescription {
    /// Lever pivot to input (screw) point, L1, mm.
    pub l1_mm: f64,
    /// Lever pivot to output link, b1, mm.
    pub b1_mm: f64,
    /// Guide (support) link length, L4, mm.
    pub l4_mm: f64,
}

/// The input displacements at which outputs and stress are reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputDescription {
    /// Maximum input displacement, µm; default 350 (the paper's).
    #[serde(default = "default_max_input_um")]
    pub max_input_um: f64,
    /// Minimum (resolution) input displacement, µm; default 0.5 (the paper's).
    #[serde(default = "default_min_input_um")]
    pub min_input_um: f64,
}

fn default_max_input_um() -> f64 {
    350.0
}

fn default_min_input_um() -> f64 {
    0.5
}

impl Default for InputDescription {
    fn default() -> Self {
        Self {
            max_input_um: default_max_input_um(),
            min_input_um: default_min_input_um(),
        }
    }
}

/// Masses of both axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxesDescription {
    /// The x axis (its platform carries the whole y stage).
    pub x: AxisMassDescription,
    /// The y axis.
    pub y: AxisMassDescription,
}

/// Rigid-body masses and inertias of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisMassDescription {
    /// Lever mass m1 (lumped at the lever input point as in the paper's T), g.
    pub m1_g: f64,
    /// Intermediate link mass m2, g.
    pub m2_g: f64,
    /// Output platform mass m3, g.
    pub m3_g: f64,
    /// Guide link mass m4, g.
    pub m4_g: f64,
    /// Lever centroidal moment of inertia I1C, kg·mm².
    pub i1c_kg_mm2: f64,
    /// Guide link centroidal moment of inertia I4C, kg·mm².
    pub i4c_kg_mm2: f64,
}

/// FEM results per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FemDescription {
    /// x-axis motion.
    #[serde(default)]
    pub x: Option<FemAxisDescription>,
    /// y-axis motion.
    #[serde(default)]
    pub y: Option<FemAxisDescription>,
}

/// One axis's FEM result (a Table 3 row).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FemAxisDescription {
    /// Output displacement at the maximum input, µm.
    pub output_at_max_um: f64,
    /// Output displacement at the minimum input, µm.
    pub output_at_min_um: f64,
    /// Average reduction ratio, dimensionless.
    pub ratio: f64,
}

/// A checked stage in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    /// Name from the description, if any.
    pub name: Option<String>,
    /// The hinge (identical for every hinge of both axes).
    pub hinge: Hinge,
    /// Yield strength, Pa.
    pub yield_pa: f64,
    /// Allowed fraction of the yield strength, in (0, 1].
    pub stress_limit: f64,
    /// Lever and guide lengths.
    pub geometry: Geometry,
    /// x-axis masses.
    pub masses_x: AxisMasses,
    /// y-axis masses.
    pub masses_y: AxisMasses,
    /// Maximum input displacement, m.
    pub max_input_m: f64,
    /// Minimum input displacement, m.
    pub min_input_m: f64,
    /// FEM row for x-axis motion, if given.
    pub fem_x: Option<Table3Values>,
    /// FEM row for y-axis motion, if given.
    pub fem_y: Option<Table3Values>,
}

fn check_positive(field: &'static str, value: f64) -> Result<f64, DescriptionError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DescriptionError::Invalid {
            field,
            reason: "must be positive and finite",
            value,
        })
    }
}

impl AxisMassDescription {
    fn to_masses(&self, axis: char) -> Result<AxisMasses, DescriptionError> {
        let f = |x_name, y_name| if axis == 'x' { x_name } else { y_name };
        Ok(AxisMasses::new(
            check_positive(f("axis.x.m1_g", "axis.y.m1_g"), self.m1_g)? * 1e-3,
            check_positive(f("axis.x.m2_g", "axis.y.m2_g"), self.m2_g)? * 1e-3,
            check_positive(f("axis.x.m3_g", "axis.y.m3_g"), self.m3_g)? * 1e-3,
            check_positive(f("axis.x.m4_g", "axis.y.m4_g"), self.m4_g)? * 1e-3,
            check_positive(f("axis.x.i1c_kg_mm2", "axis.y.i1c_kg_mm2"), self.i1c_kg_mm2)? * 1e-6,
            check_positive(f("axis.x.i4c_kg_mm2", "axis.y.i4c_kg_mm2"), self.i4c_kg_mm2)? * 1e-6,
        )?)
    }
}

impl FemAxisDescription {
    fn to_values(&self, axis: char) -> Result<Table3Values, DescriptionError> {
        let f = |x_name, y_name| if axis == 'x' { x_name } else { y_name };
        Ok(Table3Values {
            output_at_max_um: check_positive(
                f("fem.x.output_at_max_um", "fem.y.output_at_max_um"),
                self.output_at_max_um,
            )?,
            output_at_min_um: Some(check_positive(
                f("fem.x.output_at_min_um", "fem.y.output_at_min_um"),
                self.output_at_min_um,
            )?),
            ratio: check_positive(f("fem.x.ratio", "fem.y.ratio"), self.ratio)?,
            // At the stage's input limits: set where those are known (`model_report`).
            input_at_max_um: None,
            input_at_min_um: None,
        })
    }
}

impl StageDescription {
    /// Checks every value and converts to SI.
    pub fn validate(&self) -> Result<Stage, DescriptionError> {
        let m = &self.material;
        let e_gpa = check_positive("material.e_gpa", m.e_gpa)?;
        let yield_mpa = check_positive("material.yield_mpa", m.yield_mpa)?;
        if !(m.stress_limit.is_finite() && m.stress_limit > 0.0 && m.stress_limit <= 1.0) {
            return Err(DescriptionError::Invalid {
                field: "material.stress_limit",
                reason: "must be a fraction in (0, 1]",
                value: m.stress_limit,
            });
        }
        let h = &self.hinge;
        let hinge = Hinge::new(
            check_positive("hinge.r_mm", h.r_mm)? * 1e-3,
            check_positive("hinge.t_mm", h.t_mm)? * 1e-3,
            check_positive("hinge.w_mm", h.w_mm)? * 1e-3,
            e_gpa * 1e9,
        )?;
        let l = &self.lever;
        let geometry = Geometry::new(
            check_positive("lever.l1_mm", l.l1_mm)? * 1e-3,
            check_positive("lever.b1_mm", l.b1_mm)? * 1e-3,
            check_positive("lever.l4_mm", l.l4_mm)? * 1e-3,
        )?;
        let max_um = check_positive("input.max_input_um", self.input.max_input_um)?;
        let min_um = check_positive("input.min_input_um", self.input.min_input_um)?;
        if min_um > max_um {
            return Err(DescriptionError::Invalid {
                field: "input.min_input_um",
                reason: "must not exceed input.max_input_um",
                value: min_um,
            });
        }
        let (fem_x, fem_y) = match &self.fem {
            None => (None, None),
            Some(f) => (
                f.x.as_ref().map(|v| v.to_values('x')).transpose()?,
                f.y.as_ref().map(|v| v.to_values('y')).transpose()?,
            ),
        };
        Ok(Stage {
            name: self.name.clone(),
            hinge,
            yield_pa: yield_mpa * 1e6,
            stress_limit: m.stress_limit,
            geometry,
            masses_x: self.axis.x.to_masses('x')?,
            masses_y: self.axis.y.to_masses('y')?,
            max_input_m: max_um * 1e-6,
            min_input_m: min_um * 1e-6,
            fem_x,
            fem_y,
        })
    }
}

/// Parses and validates a TOML stage description.
pub fn from_toml_str(text: &str) -> Result<Stage, DescriptionError> {
    let d: StageDescription = toml::from_str(text)?;
    d.validate()
}

/// The embedded default stage ([`DEFAULT_STAGE_TOML`]).
pub fn default_stage() -> Result<Stage, DescriptionError> {
    from_toml_str(DEFAULT_STAGE_TOML)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_description_parses() {
        let s = default_stage().unwrap();
        assert_eq!(s.stress_limit, 0.9);
        assert_eq!(s.yield_pa, 503e6);
        assert_eq!(s.hinge.e_pa(), 72e9);
        assert_eq!(s.max_input_m, 350e-6);
        assert_eq!(s.min_input_m, 0.5e-6);
        let fx = s.fem_x.unwrap();
        let fy = s.fem_y.unwrap();
        assert_eq!(
            (fx.output_at_max_um, fx.output_at_min_um, fx.ratio),
            (111.53, Some(0.155), 0.3077)
        );
        assert_eq!(
            (fy.output_at_max_um, fy.output_at_min_um, fy.ratio),
            (113.05, Some(0.157), 0.3082)
        );
    }

    const MINIMAL: &str = r#"
        [material]
        e_gpa = 72.0
        yield_mpa = 503.0
        [hinge]
        r_mm = 1.0
        t_mm = 0.5
        w_mm = 10.0
        [lever]
        l1_mm = 20.0
        b1_mm = 6.6
        l4_mm = 15.0
        [axis.x]
        m1_g = 2.8
        m2_g = 1.1
        m3_g = 40.0
        m4_g = 1.3
        i1c_kg_mm2 = 0.1
        i4c_kg_mm2 = 0.025
        [axis.y]
        m1_g = 2.8
        m2_g = 1.1
        m3_g = 15.0
        m4_g = 1.3
        i1c_kg_mm2 = 0.1
        i4c_kg_mm2 = 0.025
    "#;

    #[test]
    fn defaults_apply() {
        let s = from_toml_str(MINIMAL).unwrap();
        assert_eq!(s.stress_limit, 0.9);
        assert_eq!(s.max_input_m, 350e-6);
        assert_eq!(s.min_input_m, 0.5e-6);
        assert_eq!(s.fem_x, None);
        assert!((s.geometry.b1_m() - 6.6e-3).abs() < 1e-18);
        assert!((s.masses_x.m3_kg() - 0.040).abs() < 1e-15);
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let bad = MINIMAL.replace("t_mm = 0.5", "t_mm = 0.5\nthickness = 1");
        assert!(matches!(
            from_toml_str(&bad),
            Err(DescriptionError::Parse(_))
        ));
    }

    #[test]
    fn bad_values_are_rejected() {
        let bad = MINIMAL.replace("t_mm = 0.5", "t_mm = -0.5");
        assert!(matches!(
            from_toml_str(&bad),
            Err(DescriptionError::Invalid {
                field: "hinge.t_mm",
                ..
            })
        ));
        let bad = MINIMAL.replace("yield_mpa = 503.0", "yield_mpa = 503.0\nstress_limit = 1.2");
        assert!(matches!(
            from_toml_str(&bad),
            Err(DescriptionError::Invalid {
                field: "material.stress_limit",
                ..
            })
        ));
        let bad = MINIMAL.replace("m3_g = 15.0", "m3_g = 0.0");
        assert!(matches!(
            from_toml_str(&bad),
            Err(DescriptionError::Invalid {
                field: "axis.y.m3_g",
                ..
            })
        ));
        let bad = format!("{MINIMAL}\n[input]\nmax_input_um = 0.1\n");
        assert!(from_toml_str(&bad).is_err());
    }

    /// Grams to kilograms (× 1e-3) and kg·mm² to kg·m² (× 1e-6), every mass of both
    /// axes: MINIMAL's x axis is m = 2.8, 1.1, 40, 1.3 g and I = 0.1, 0.025 kg·mm²,
    /// its y axis the same with m3 = 15 g.
    #[test]
    fn masses_are_converted_to_si() {
        let s = from_toml_str(MINIMAL).unwrap();
        for (masses, m3) in [(&s.masses_x, 40e-3), (&s.masses_y, 15e-3)] {
            let v = serde_json::to_value(masses).unwrap();
            for (key, want) in [
                ("m1_kg", 2.8e-3),
                ("m2_kg", 1.1e-3),
                ("m3_kg", m3),
                ("m4_kg", 1.3e-3),
                ("i1c_kg_m2", 0.1e-6),
                ("i4c_kg_m2", 0.025e-6),
            ] {
                let got = v[key].as_f64().unwrap();
                assert!((got - want).abs() <= 1e-12 * want, "{key}: {got} != {want}");
            }
        }
    }

    /// The limits at their edges: a stress limit of exactly 1 (the yield) is allowed and
    /// 0 is not; a minimum input equal to the maximum is allowed; a bad FEM value of the
    /// y axis is named as the y axis's.
    #[test]
    fn edges_of_the_checks() {
        let with = |limit: &str| {
            MINIMAL.replace(
                "yield_mpa = 503.0",
                &format!("yield_mpa = 503.0\nstress_limit = {limit}"),
            )
        };
        assert_eq!(from_toml_str(&with("1.0")).unwrap().stress_limit, 1.0);
        assert!(matches!(
            from_toml_str(&with("0.0")),
            Err(DescriptionError::Invalid {
                field: "material.stress_limit",
                ..
            })
        ));
        let equal = format!("{MINIMAL}\n[input]\nmax_input_um = 2.0\nmin_input_um = 2.0\n");
        let s = from_toml_str(&equal).unwrap();
        assert_eq!((s.max_input_m, s.min_input_m), (2e-6, 2e-6));
        let fem = "\n[fem.x]\noutput_at_max_um = 111.0\noutput_at_min_um = 0.15\nratio = 0.31\n\
                   [fem.y]\noutput_at_max_um = 113.0\noutput_at_min_um = 0.15\nratio = -0.31\n";
        assert!(matches!(
            from_toml_str(&format!("{MINIMAL}{fem}")),
            Err(DescriptionError::Invalid {
                field: "fem.y.ratio",
                ..
            })
        ));
        let fem_x_bad = fem.replace("ratio = 0.31", "ratio = 0.0");
        assert!(matches!(
            from_toml_str(&format!(
                "{MINIMAL}{}",
                fem_x_bad.replace("ratio = -0.31", "ratio = 0.31")
            )),
            Err(DescriptionError::Invalid {
                field: "fem.x.ratio",
                ..
            })
        ));
    }
}
