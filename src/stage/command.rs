//! The `stagecal model` subcommand: clap argument structs (for the CLI to wire in),
//! pure report builders and renderers, and [`run`], which loads the stage description
//! (the one I/O call) and returns the text or JSON to print.
//!
//! `stagecal model` prints the hinge stiffnesses, the predicted reduction ratio
//! (boundary `held`), the outputs at the maximum and minimum input, all six natural
//! frequencies of both axes under both input boundary conditions, the stress check at
//! the maximum input and Table 3 (analytical and FEM rows). `stagecal model hinge`
//! prints one hinge's compliances and stiffnesses.

use crate::stage::description::{self, Stage};
use crate::stage::hinge::{Hinge, HingeError};
use crate::stage::lumped::{
    natural_frequencies, ratio_closed_form, static_response, AxisMasses, InputBoundary,
    LumpedError, Rotation,
};
use crate::stage::table3::{table3, Method, Table3, Table3Inputs, Table3Values};
use anyhow::Context;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `stagecal model`.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Stage description TOML (default: the embedded deploy/stage.toml).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: ModelFormat,
    /// Optional subcommand (`hinge`).
    #[command(subcommand)]
    pub hinge: Option<ModelCommand>,
}

/// Output format of `stagecal model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelFormat {
    /// Human-readable text.
    Text,
    /// Pretty-printed JSON (snake_case keys with units in their names).
    Json,
}

/// Subcommands of `stagecal model`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ModelCommand {
    /// Compliances and stiffnesses of one circular flexure hinge.
    Hinge(HingeArgs),
}

/// Arguments of `stagecal model hinge`. Any dimension not given is taken from the
/// stage description (`--stage`, or the embedded default).
#[derive(Debug, Clone, clap::Args)]
pub struct HingeArgs {
    /// Notch radius r, mm.
    #[arg(long)]
    pub r_mm: Option<f64>,
    /// Neck thickness t, mm.
    #[arg(long)]
    pub t_mm: Option<f64>,
    /// Out-of-plane width w, mm.
    #[arg(long)]
    pub w_mm: Option<f64>,
    /// Young's modulus E, GPa.
    #[arg(long)]
    pub e_gpa: Option<f64>,
    /// Output format (default: that of `stagecal model --format`).
    #[arg(long, value_enum)]
    pub format: Option<ModelFormat>,
}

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
    #[error("the static solve gave a non-finite hinge rotation {value}")]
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

    let table = table3(&Table3Inputs {
        analytical: Table3Values {
            output_at_max_um: static_report.output_at_max_um,
            output_at_min_um: Some(static_report.output_at_min_um),
            ratio: static_report.ratio,
        },
        fem_x: stage.fem_x,
        fem_y: stage.fem_y,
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

/// `x` with `n` significant digits, in fixed notation for moderate magnitudes and
/// scientific notation otherwise.
fn sig(x: f64, n: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let mag = x.abs().log10().floor() as i32;
    if (-3..6).contains(&mag) {
        let decimals = (n as i32 - 1 - mag).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{:.*e}", n.saturating_sub(1), x)
    }
}

/// Like [`sig`] but without trailing zeros in fixed notation (for inputs such as
/// dimensions, which read better as `0.5` than `0.5000`).
fn num(x: f64, n: usize) -> String {
    let s = sig(x, n);
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Renders the `model hinge` report as text (no trailing newline).
pub fn render_hinge_text(h: &HingeReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Circular flexure hinge: r {} mm, t {} mm, w {} mm, E {} GPa (K_t {})",
        num(h.r_mm, 6),
        num(h.t_mm, 6),
        num(h.w_mm, 6),
        num(h.e_gpa, 6),
        sig(h.stress_concentration, 6)
    );
    let _ = writeln!(
        out,
        "  k_phi  {:<14} N·m/rad   C_thM  {} rad/(N·m)",
        sig(h.k_phi_nm_per_rad, 6),
        sig(h.c_thm_rad_per_nm, 6)
    );
    let _ = writeln!(
        out,
        "  k_x    {:<14} N/m       C_xF   {} m/N",
        sig(h.k_x_n_per_m, 6),
        sig(h.c_x_m_per_n, 6)
    );
    let _ = write!(
        out,
        "  k_y    {:<14} N/m       C_yF   {} m/N",
        sig(h.k_y_n_per_m, 6),
        sig(h.c_y_m_per_n, 6)
    );
    out
}

/// Renders the `model` report as text (no trailing newline).
pub fn render_model_text(r: &ModelReport) -> String {
    let mut out = String::new();
    let name = r.stage_name.as_deref().unwrap_or("(unnamed stage)");
    let _ = writeln!(out, "Stage: {name}");
    let _ = writeln!(out, "Source: {}", r.stage_source);
    let _ = writeln!(out);
    let _ = writeln!(out, "{}", render_hinge_text(&r.hinge));
    let _ = writeln!(out);

    let s = &r.static_response;
    let _ = writeln!(
        out,
        "Static response, input boundary {} ({})",
        s.boundary.name(),
        s.boundary.describe()
    );
    let closed = s.ratio_closed_form.map_or("n/a".to_string(), |v| sig(v, 6));
    let _ = writeln!(
        out,
        "  reduction ratio |x3C/eta1|  {}  (closed form {}){}",
        sig(s.ratio, 4),
        closed,
        if s.output_opposite_to_input {
            "; the output moves opposite to the input"
        } else {
            ""
        }
    );
    let _ = writeln!(
        out,
        "  output at {} µm input  {} µm",
        num(s.max_input_um, 6),
        sig(s.output_at_max_um, 5)
    );
    let _ = writeln!(
        out,
        "  output at {} µm input  {} µm",
        num(s.min_input_um, 6),
        sig(s.output_at_min_um, 4)
    );
    let _ = writeln!(
        out,
        "  (a static ratio exists only for the held boundary: with the input spring removed nothing forces the stage)"
    );
    let _ = writeln!(out);

    let _ = writeln!(out, "Natural frequencies, Hz (6 modes, ascending)");
    for m in &r.frequencies {
        let fs: Vec<String> = m
            .frequencies_hz
            .iter()
            .map(|f| format!("{:>9}", sig(*f, 4)))
            .collect();
        let _ = writeln!(
            out,
            "  {} axis, {:<4} {}",
            m.axis.as_str(),
            m.boundary.name(),
            fs.join(" ")
        );
    }
    let _ = writeln!(
        out,
        "  held: {}; free: {}",
        InputBoundary::Held.describe(),
        InputBoundary::Free.describe()
    );
    let _ = writeln!(out);

    let st = &r.stress;
    let _ = writeln!(
        out,
        "Stress at {} µm input (boundary {}): {} = {} rad",
        num(st.input_um, 6),
        st.boundary.name(),
        st.rotation.name(),
        sig(st.rotation_rad, 5)
    );
    let _ = writeln!(
        out,
        "  max stress {} MPa = {:.1} % of yield {} MPa; limit {} % = {} MPa  {}",
        sig(st.max_stress_mpa, 4),
        st.percent_of_yield,
        num(st.yield_mpa, 6),
        num(st.limit_percent_of_yield, 6),
        sig(st.limit_mpa, 4),
        if st.pass { "PASS" } else { "FAIL" }
    );
    let _ = writeln!(
        out,
        "  allowable rotation {} rad, reached at {} µm input",
        sig(st.allowable_rotation_rad, 4),
        sig(st.input_at_limit_um, 4)
    );
    let _ = writeln!(out);

    let _ = writeln!(out, "Table 3");
    let (method, ratio) = ("method", "ratio");
    let _ = writeln!(
        out,
        "  {method:<25} {:>12} {:>12} {ratio:>8}",
        format!("{} µm", num(s.max_input_um, 6)),
        format!("{} µm", num(s.min_input_um, 6)),
    );
    for row in &r.table3.rows {
        let v = &row.values;
        let _ = writeln!(
            out,
            "  {:<25} {:>12.2} {:>12} {:>8.4}",
            row.method.label(),
            v.output_at_max_um,
            v.output_at_min_um
                .map_or("-".to_string(), |m| format!("{m:.3}")),
            v.ratio
        );
    }
    let pct = |p: Option<f64>| p.map_or("n/a".to_string(), |v| format!("{v:.2} %"));
    for c in &r.table3.comparisons {
        let _ = writeln!(
            out,
            "  {} vs {}: {} at max input, {} at min input, {} on ratio",
            short(c.compared),
            short(c.reference),
            pct(c.errors.output_at_max_percent),
            pct(c.errors.output_at_min_percent),
            pct(c.errors.ratio_percent)
        );
    }
    out.truncate(out.trim_end().len());
    out
}

fn short(m: Method) -> &'static str {
    match m {
        Method::Analytical => "analytical",
        Method::FemX => "FEM x",
        Method::FemY => "FEM y",
        Method::MeasuredX => "measured x",
        Method::MeasuredY => "measured y",
    }
}

/// Runs `stagecal model` (or `stagecal model hinge`) and returns the text or JSON to
/// print (no trailing newline). The only I/O is reading `--stage` when given.
pub fn run(args: &ModelArgs) -> anyhow::Result<String> {
    let (stage, source) = match &args.stage {
        Some(path) => (
            description::load(path)
                .with_context(|| format!("loading stage description {}", path.display()))?,
            path.display().to_string(),
        ),
        None => (
            description::default_stage().context("embedded default stage description")?,
            "embedded default (deploy/stage.toml)".to_string(),
        ),
    };
    match &args.hinge {
        Some(ModelCommand::Hinge(h)) => {
            let d = &stage.hinge;
            let hinge = Hinge::new(
                h.r_mm.map_or(d.r_m(), |v| v * 1e-3),
                h.t_mm.map_or(d.t_m(), |v| v * 1e-3),
                h.w_mm.map_or(d.w_m(), |v| v * 1e-3),
                h.e_gpa.map_or(d.e_pa(), |v| v * 1e9),
            )
            .context("invalid hinge")?;
            let report = hinge_report(&hinge);
            Ok(match h.format.unwrap_or(args.format) {
                ModelFormat::Text => render_hinge_text(&report),
                ModelFormat::Json => serde_json::to_string_pretty(&report)?,
            })
        }
        None => {
            let report = model_report(&stage, &source).context("stage model")?;
            Ok(match args.format {
                ModelFormat::Text => render_model_text(&report),
                ModelFormat::Json => serde_json::to_string_pretty(&report)?,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        model: ModelArgs,
    }

    fn parse(args: &[&str]) -> ModelArgs {
        Cli::try_parse_from(std::iter::once("model").chain(args.iter().copied()))
            .unwrap()
            .model
    }

    #[test]
    fn clap_definitions_are_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
        let a = parse(&["--format", "json", "hinge", "--t-mm", "0.3"]);
        assert_eq!(a.format, ModelFormat::Json);
        match a.hinge {
            Some(ModelCommand::Hinge(h)) => {
                assert_eq!(h.t_mm, Some(0.3));
                assert_eq!(h.r_mm, None);
                assert_eq!(h.format, None);
            }
            None => panic!("hinge subcommand not parsed"),
        }
    }

    #[test]
    fn hinge_json_keys() {
        // The reference hinge r = 1, t = 0.5, w = 10 mm, E = 72 GPa:
        // k_phi = 9.61815 N·m/rad (flexure-model.md).
        let a = parse(&[
            "hinge", "--r-mm", "1", "--t-mm", "0.5", "--w-mm", "10", "--e-gpa", "72", "--format",
            "json",
        ]);
        let v: serde_json::Value = serde_json::from_str(&run(&a).unwrap()).unwrap();
        for key in [
            "k_phi_nm_per_rad",
            "k_x_n_per_m",
            "k_y_n_per_m",
            "c_thm_rad_per_nm",
            "c_x_m_per_n",
            "c_y_m_per_n",
        ] {
            assert!(v[key].is_number(), "{key}");
        }
        let k_phi = v["k_phi_nm_per_rad"].as_f64().unwrap();
        assert!((k_phi - 9.61815).abs() < 1e-4);
        let c = v["c_thm_rad_per_nm"].as_f64().unwrap();
        assert!((c * k_phi - 1.0).abs() < 1e-14);
    }

    #[test]
    fn bad_hinge_is_an_error() {
        let a = parse(&["hinge", "--t-mm=-1"]);
        assert!(run(&a).is_err());
    }

    #[test]
    fn sig_formats() {
        assert_eq!(sig(9.618150572, 6), "9.61815");
        assert_eq!(sig(277703896.8, 6), "2.77704e8");
        assert_eq!(sig(0.32940, 4), "0.3294");
        assert_eq!(sig(115.2934, 5), "115.29");
        assert_eq!(num(0.9 * 100.0, 6), "90");
        assert_eq!(num(0.5, 6), "0.5");
        assert_eq!(num(350.0, 6), "350");
    }

    #[test]
    fn default_stage_matches_the_tuned_targets() {
        // deploy/stage.toml was tuned for ratio 0.3294 (held) and 454.5 MPa at 350 µm;
        // output at 350 µm = 0.3294 · 350 = 115.29 µm.
        let stage = description::default_stage().unwrap();
        let r = model_report(&stage, "test").unwrap();
        assert_eq!(r.static_response.boundary, InputBoundary::Held);
        assert_eq!(format!("{:.4}", r.static_response.ratio), "0.3294");
        assert!((r.static_response.output_at_max_um - 115.29).abs() < 0.01);
        assert!((r.stress.max_stress_mpa - 454.5).abs() < 0.05);
        assert_eq!(r.stress.rotation, Rotation::Phi1);
        // 454.5 > 0.9 · 503 = 452.7 MPa: the paper's own number fails its own limit.
        assert!(!r.stress.pass);
        assert_eq!(r.frequencies.len(), 4);
        for m in &r.frequencies {
            assert_eq!(m.frequencies_hz.len(), 6);
        }
    }

    #[test]
    fn print_default_model() {
        // Visible with `cargo test --lib stage::command -- --nocapture`.
        let text = run(&parse(&[])).unwrap();
        println!("{text}");
        // The verdict line of the default stage, exactly: 454.5 MPa is 90.4 % of the
        // 503 MPa yield, above the 90 % limit (452.7 MPa), so FAIL — and no PASS
        // anywhere (the only verdict in the text).
        let line = "  max stress 454.5 MPa = 90.4 % of yield 503 MPa; limit 90 % = 452.7 MPa  FAIL";
        assert!(text.lines().any(|l| l == line), "{text}");
        assert!(!text.contains("PASS"), "{text}");
    }
}
