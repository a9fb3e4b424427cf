//! `stagecal model` and `stagecal model hinge`: the clap arguments, and [`run`], which
//! loads the stage description (the one I/O call) and returns the text or JSON to
//! print. The model and its rendering are `stage::command`'s.

use crate::render::{Format, Options, Render};
use crate::stage::command::{
    hinge_report, model_report, num, stress_warning, HingeReport, ModelReport, DEFAULT_SOURCE,
};
use crate::stage::description;
use crate::stage::hinge::{Hinge, HingeError};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `stagecal model`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = MODEL_STATUS)]
pub struct ModelArgs {
    /// Stage description TOML (default: the embedded deploy/stage.toml).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_parser = super::formats::of::<ModelReport>(), default_value = "text")]
    pub format: Format,
    /// Optional subcommand (`hinge`).
    #[command(subcommand)]
    pub hinge: Option<ModelCommand>,
}

/// How a failed model check ends `stagecal model`, as its `--help` says.
pub const MODEL_STATUS: &str = "A failed check (the stress check's FAIL) is a result, not an \
error: the whole model is printed, the output explains the failure, a warning on stderr \
names it and the exit status is 3 (0 when every check passes; 2 for a stage file or flag \
value that cannot be used).";

/// Subcommands of `stagecal model`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ModelCommand {
    /// Compliances and stiffnesses of one circular flexure hinge.
    Hinge(HingeArgs),
}

/// Arguments of `stagecal model hinge`. Any dimension not given is taken from the
/// stage description (`--stage`, or the embedded default, whose values the help states).
#[derive(Debug, Clone, clap::Args)]
pub struct HingeArgs {
    /// Notch radius r, mm (default: the stage's hinge.r_mm; 1 mm in the embedded
    /// deploy/stage.toml).
    #[arg(long, allow_negative_numbers = true)]
    pub r_mm: Option<f64>,
    /// Neck thickness t, mm (default: the stage's hinge.t_mm; 0.5 mm in the embedded
    /// deploy/stage.toml).
    #[arg(long, allow_negative_numbers = true)]
    pub t_mm: Option<f64>,
    /// Out-of-plane width w, mm (default: the stage's hinge.w_mm; 10 mm in the embedded
    /// deploy/stage.toml).
    #[arg(long, allow_negative_numbers = true)]
    pub w_mm: Option<f64>,
    /// Young's modulus E, GPa (default: the stage's material.e_gpa; 72 GPa in the
    /// embedded deploy/stage.toml).
    #[arg(long, allow_negative_numbers = true)]
    pub e_gpa: Option<f64>,
    /// Output format (default: that of `stagecal model --format`).
    #[arg(long, value_parser = super::formats::of::<HingeReport>())]
    pub format: Option<Format>,
}

/// What `stagecal model` prints: the text or JSON for stdout and the warnings for
/// stderr (a failed check; the exit status is then 3).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelOutput {
    /// The text or JSON to print (no trailing newline).
    pub text: String,
    /// One line per failed check.
    pub warnings: Vec<String>,
}

/// Runs `stagecal model` (or `stagecal model hinge`) and returns the text or JSON to
/// print (no trailing newline). The only I/O is reading `--stage` when given.
pub fn run(args: &ModelArgs) -> anyhow::Result<String> {
    Ok(run_checked(args)?.text)
}

/// [`run`] with the warnings of the failed checks.
pub fn run_checked(args: &ModelArgs) -> anyhow::Result<ModelOutput> {
    let (stage, source) = match &args.stage {
        // The error names the file.
        Some(path) => (crate::run::inputs::stage(path)?, path.display().to_string()),
        None => (
            description::default_stage().context("embedded default stage description")?,
            DEFAULT_SOURCE.to_string(),
        ),
    };
    match &args.hinge {
        Some(ModelCommand::Hinge(h)) => {
            let report = hinge_report(&flag_hinge(h, &stage.hinge)?);
            let text = report
                .render(h.format.unwrap_or(args.format), &Options::default())?
                .main;
            Ok(ModelOutput {
                text,
                warnings: Vec::new(),
            })
        }
        None => {
            let report = model_report(&stage, &source).context("stage model")?;
            let text = report.render(args.format, &Options::default())?.main;
            Ok(ModelOutput {
                text,
                warnings: stress_warning(&report).into_iter().collect(),
            })
        }
    }
}

/// The hinge of `model hinge`: each flag given (checked in the unit the user typed,
/// named as typed), the stage's value for each flag not given.
fn flag_hinge(h: &HingeArgs, d: &Hinge) -> Result<Hinge, crate::outcome::Unusable> {
    let given = |flag: &str, v: Option<f64>, what: &str, unit: &str, scale: f64, dflt: f64| match v
    {
        None => Ok(dflt),
        Some(v) if v.is_finite() && v > 0.0 => Ok(v * scale),
        Some(v) => Err(crate::outcome::Unusable::new(
            format!("{flag} {v}"),
            format!("the {what} must be a positive number of {unit}"),
        )),
    };
    let r = given(
        "--r-mm",
        h.r_mm,
        "notch radius",
        "millimetres",
        1e-3,
        d.r_m(),
    )?;
    let t = given(
        "--t-mm",
        h.t_mm,
        "neck thickness",
        "millimetres",
        1e-3,
        d.t_m(),
    )?;
    let w = given("--w-mm", h.w_mm, "width", "millimetres", 1e-3, d.w_m())?;
    let e = given("--e-gpa", h.e_gpa, "Young's modulus", "GPa", 1e9, d.e_pa())?;
    Hinge::new(r, t, w, e).map_err(|err| {
        let what = match err {
            HingeError::Degenerate { what, .. } => what,
            _ => "stiffness",
        };
        crate::outcome::Unusable::new(
            format!(
                "the hinge r {} mm, t {} mm, w {} mm, E {} GPa",
                num(r * 1e3, 6),
                num(t * 1e3, 6),
                num(w * 1e3, 6),
                num(e * 1e-9, 6)
            ),
            format!("it has no finite {what} (is t/r absurd?)"),
        )
    })
}

#[cfg(test)]
mod tests;
