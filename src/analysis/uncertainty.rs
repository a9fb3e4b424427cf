//! The GUM uncertainty budget (JCGM 100:2008) of a run's reduction ratio and strokes,
//! and of the report's workspace: `uncertainty` of report JSON v1 (`schemas/README.md`
//! section 3). FUNCTIONAL CORE: pure functions of the points, the statistics, where
//! the readings sat in each sensor's range, the run's duration and the
//! [`Instruments`] figures.
//!
//! # The model equations
//!
//! A sensor's reading of a displacement `d` is `r = d·cos θ·(1 + ε)(1 + g)(1 + λ) + D + o`:
//! `ε` the ECL202's sensitivity error, `g` the USB-4432 channel's gain error, `λ` the
//! local slope error of the sensor's nonlinearity over the readings the run uses, `θ`
//! the sensor-to-motion angle (`δ = 1 − cos θ`), `D` the offset drift over the run,
//! `o` the channel's offset. With `b` the least-squares slope of the output readings on
//! the input readings (the measured ratio), and to first order in the small errors:
//!
//! ```text
//! R = b · (1+ε_in)(1+g_in)(1+λ_in)(1−δ_in) / [(1+ε_out)(1+g_out)(1+λ_out)(1−δ_out)]
//!       − D_out / s_in + b · D_in / s_in          (+ 0 · o_out + 0 · o_in)
//! ```
//!
//! (`s_in` the input stroke: a drift linear in time over a monotonic sweep adds a slope
//! `D / s_in`; a constant offset cancels in readings relative to the first point.) The
//! sensitivity coefficients at the estimates (all errors 0) are
//! `∂R/∂b = 1`; `∂R/∂ε_out = ∂R/∂g_out = ∂R/∂λ_out = −b`, `∂R/∂ε_in = ∂R/∂g_in =
//! ∂R/∂λ_in = +b` (the input sensor enters with the opposite sign); `∂R/∂δ_out = +b`,
//! `∂R/∂δ_in = −b`; `∂R/∂D_out = −1/s_in`, `∂R/∂D_in = +b/s_in`; `∂R/∂o = 0`.
//!
//! A stroke (max − min of one sensor's relative readings) is `S = S_m / [(1+ε)(1+g)(1+λ)(1−δ)] − D`:
//! `∂S/∂ε = ∂S/∂g = ∂S/∂λ = −S_m`, `∂S/∂δ = +S_m`, `∂S/∂D = −1`, `∂S/∂o = 0`; its type A
//! part is the scatter of its two end points about the line, `u = √2 · s_e` with
//! `n − 2` degrees of freedom. The workspace area `A = S_x · S_y` has
//! `∂A/∂S_x = S_y`, `∂A/∂S_y = S_x`, each stroke's `u_c` and `ν_eff` carried over (the
//! two runs' errors taken as independent).
//!
//! # The arithmetic ([`budget`])
//!
//! Type A of the ratio is the regression's standard error `SE(b) = s_e / √Sxx`
//! (`ν = n − 2`). Each type B figure is the half-width `a` of a rectangular
//! distribution, `u = a / √3`, `ν = ∞`. Contribution `u_i(y) = |c_i| · u_i`;
//! `u_c = √Σ u_i(y)²`; `ν_eff = u_c⁴ / Σ (u_i(y)⁴ / ν_i)` (Welch–Satterthwaite, GUM
//! G.2b; `∞` rows add nothing); `k = t(0.975, ν_eff)` with `ν_eff` truncated to the
//! next lower integer (GUM G.4.1), `1.95996` when `ν_eff` is infinite; `U = k · u_c`.

use super::instruments::Instruments;
use super::moments::Regression;
use super::run::RunStats;
use crate::model::{Axis, Point};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

/// How an input quantity's standard uncertainty was evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kind {
    /// Statistically, from the run's points.
    A,
    /// From the instrument figures.
    B,
    /// A combined standard uncertainty of another budget (the workspace's strokes).
    #[serde(rename = "combined")]
    Combined,
}

/// The distribution assigned to an input quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distribution {
    /// Normal (a type A estimate: Student's t with its degrees of freedom).
    Normal,
    /// Rectangular of half-width `a`: `u = a / √3`.
    Rectangular,
}

impl Distribution {
    /// The divisor from the half-width (or the estimate) to the standard uncertainty.
    pub fn divisor(self) -> f64 {
        match self {
            Distribution::Normal => 1.0,
            Distribution::Rectangular => 3f64.sqrt(),
        }
    }
}

/// One row of a budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The input quantity and its source (a regression statistic, an instruments key).
    pub quantity: String,
    /// Type A, B (or a carried-over combined uncertainty).
    pub kind: Kind,
    /// The assigned distribution.
    pub distribution: Distribution,
    /// The figure the standard uncertainty comes from (half-width `a`, or the
    /// estimate itself for a normal row), in `unit`.
    pub value: f64,
    /// `value / divisor` = `standard_uncertainty`.
    pub divisor: f64,
    /// Standard uncertainty of the input quantity, in `unit`.
    pub standard_uncertainty: f64,
    /// Unit of `value` and `standard_uncertainty` (`1`: a relative figure).
    pub unit: String,
    /// Sensitivity coefficient `∂y/∂x_i` (its sign says how the quantity enters).
    pub sensitivity: f64,
    /// `|sensitivity| · standard_uncertainty`, in the result's unit.
    pub contribution: f64,
    /// Degrees of freedom; `null` is infinite.
    pub dof: Option<f64>,
}

impl Row {
    /// A row from its figure: the divisor, `u` and the contribution follow.
    pub fn new(
        quantity: impl Into<String>,
        kind: Kind,
        distribution: Distribution,
        value: f64,
        unit: &str,
        sensitivity: f64,
        dof: Option<f64>,
    ) -> Row {
        let divisor = distribution.divisor();
        let u = value / divisor;
        Row {
            quantity: quantity.into(),
            kind,
            distribution,
            value,
            divisor,
            standard_uncertainty: u,
            unit: unit.to_string(),
            sensitivity,
            contribution: sensitivity.abs() * u,
            dof,
        }
    }

    /// A type B rectangular row of half-width `a` (`ν = ∞`).
    pub fn rectangular(quantity: impl Into<String>, a: f64, unit: &str, c: f64) -> Row {
        Row::new(
            quantity,
            Kind::B,
            Distribution::Rectangular,
            a,
            unit,
            c,
            None,
        )
    }
}

/// A budget: the rows and the combined, effective-dof, coverage and expanded figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    /// The estimate of the measurand.
    pub value: f64,
    /// Its unit (`1` for the ratio).
    pub unit: String,
    /// One per input quantity.
    pub rows: Vec<Row>,
    /// `u_c = √Σ contribution²`.
    pub combined: f64,
    /// Welch–Satterthwaite `ν_eff`; `null` is infinite.
    pub effective_dof: Option<f64>,
    /// `k = t(0.975, ⌊ν_eff⌋)`.
    pub coverage_factor: f64,
    /// `U = k · u_c`.
    pub expanded: f64,
    /// `[value − U, value + U]`.
    pub interval: [f64; 2],
}

/// Welch–Satterthwaite: `u_c⁴ / Σ (u_i(y)⁴ / ν_i)` over the rows with finite `ν_i`;
/// `None` (infinite) when no row has a finite one or every such row contributes 0.
pub fn welch_satterthwaite(rows: &[Row]) -> Option<f64> {
    let uc2: f64 = rows.iter().map(|r| r.contribution.powi(2)).sum();
    let denom: f64 = rows
        .iter()
        .filter_map(|r| Some(r.contribution.powi(4) / r.dof?))
        .sum();
    (denom > 0.0).then(|| uc2 * uc2 / denom)
}

/// `t(0.975, ⌊ν⌋)`, or the normal quantile 1.95996 for `ν = ∞` (and for `ν` beyond
/// [`NORMAL_DOF`]); `None` for `ν < 1`.
pub fn coverage_factor(dof: Option<f64>) -> Option<f64> {
    match dof {
        None => Some(Normal::standard().inverse_cdf(0.975)),
        // statrs' Student quantile does not return for ν of about 1e12 (its inverse
        // regularized beta loops); t and normal agree to 1e-6 from here on.
        Some(v) if v.is_finite() && v >= NORMAL_DOF => Some(Normal::standard().inverse_cdf(0.975)),
        Some(v) if v.is_finite() && v >= 1.0 => {
            let t = StudentsT::new(0.0, 1.0, v.floor()).ok()?;
            Some(t.inverse_cdf(0.975)).filter(|k| k.is_finite())
        }
        Some(_) => None,
    }
}

/// Degrees of freedom from which [`coverage_factor`] is the normal quantile:
/// `t(0.975, 1e6)` is 1.959966, the normal 1.959964 (statrs gives 1.959931 for the
/// former: the switch is below its own error).
pub const NORMAL_DOF: f64 = 1e6;

/// The GUM arithmetic over `rows`: `u_c`, `ν_eff`, `k`, `U`. `None` when a figure is
/// not finite or `ν_eff < 1`.
pub fn budget(value: f64, unit: &str, rows: Vec<Row>) -> Option<Budget> {
    let combined = rows
        .iter()
        .map(|r| r.contribution.powi(2))
        .sum::<f64>()
        .sqrt();
    let effective_dof = welch_satterthwaite(&rows);
    let k = coverage_factor(effective_dof)?;
    let expanded = k * combined;
    let ok = value.is_finite()
        && expanded.is_finite()
        && rows
            .iter()
            .all(|r| r.contribution.is_finite() && r.sensitivity.is_finite());
    ok.then(|| Budget {
        value,
        unit: unit.to_string(),
        rows,
        combined,
        effective_dof,
        coverage_factor: k,
        expanded,
        interval: [value - expanded, value + expanded],
    })
}

/// Where one sensor's readings sat in its range, for the nonlinearity bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorSpan {
    /// Reading at mid-range (the header's `offset_um`), µm.
    pub offset_um: f64,
    /// Full-scale range, µm.
    pub range_um: f64,
    /// Lowest and highest absolute reading over the run's points, µm.
    pub lo_um: f64,
    /// See `lo_um`.
    pub hi_um: f64,
    /// The sensor's scale, µm per volt (for the DAQ offset in µm).
    pub um_per_volt: f64,
}

impl SensorSpan {
    /// Largest `|u|`, `u = (r − offset) / (range / 2)`, over the readings.
    fn max_u(&self) -> f64 {
        let half = self.range_um / 2.0;
        ((self.lo_um - self.offset_um)
            .abs()
            .max((self.hi_um - self.offset_um).abs()))
            / half
    }
}

/// What the budget of a run needs besides its statistics.
#[derive(Debug, Clone, Copy)]
pub struct RunInputs<'a> {
    /// The axis driven.
    pub axis: Axis,
    /// The run's points (relative to the first).
    pub points: &'a [Point],
    /// The output sensor's readings.
    pub output: Option<SensorSpan>,
    /// The input sensor's readings; `None` when `input_um` is the commanded input.
    pub input: Option<SensorSpan>,
    /// Time between the first and the last capture, s.
    pub duration_s: Option<f64>,
}

/// What a run's budgets were computed from besides its points and statistics, so a
/// report can be budgeted again with other instrument figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BudgetInputs {
    /// Where the instrument figures came from (a file, or the embedded default).
    pub instruments: String,
    /// The output sensor's readings (`null`: no output sensor).
    pub output: Option<SensorSpan>,
    /// The input sensor's readings (`null`: a commanded input).
    pub input: Option<SensorSpan>,
    /// Time between the first and the last capture, s.
    pub duration_s: Option<f64>,
}

/// `uncertainty` of a run: the budgets of the ratio and of each stroke.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunUncertainty {
    /// Of `ratio.slope`.
    pub ratio: Option<Budget>,
    /// Of `stroke_um.input` and `stroke_um.output`.
    pub stroke_um: StrokeBudgets,
    /// What the budget leaves out or why a budget is `null`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// What they were computed from.
    pub inputs: BudgetInputs,
}

/// The budgets of the two strokes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrokeBudgets {
    /// Of `stroke_um.input` (`null` for a commanded input).
    pub input: Option<Budget>,
    /// Of `stroke_um.output`.
    pub output: Option<Budget>,
}

/// The instrument rows of one sensor for a measurand `y` whose sensitivity to the
/// sensor's relative scale errors is `c_rel` (alignment enters with `−c_rel`) and to
/// its drift `c_drift`.
fn sensor_rows(
    name: &str,
    span: &SensorSpan,
    duration_s: Option<f64>,
    inst: &Instruments,
    c_rel: f64,
    c_drift: f64,
) -> (Vec<Row>, Option<String>) {
    let lin = 4.0 * inst.ecl202.linearity_fs * span.max_u();
    let cos_err = 1.0 - inst.alignment.max_angle_deg.to_radians().cos();
    let mut rows = vec![
        Row::rectangular(
            format!("{name} sensor sensitivity (ecl202.sensitivity_tolerance)"),
            inst.ecl202.sensitivity_tolerance,
            "1",
            c_rel,
        ),
        Row::rectangular(
            format!(
                "{name} sensor nonlinearity over readings {:.1}..{:.1} of {:.0} um (ecl202.linearity_fs, 4·a·max abs(u) = 4·{}·{:.3})",
                span.lo_um, span.hi_um, span.range_um, inst.ecl202.linearity_fs, span.max_u()
            ),
            lin,
            "1",
            c_rel,
        ),
        Row::rectangular(
            format!("{name} channel gain (usb4432.gain_accuracy)"),
            inst.usb4432.gain_accuracy,
            "1",
            c_rel,
        ),
        Row::rectangular(
            format!("{name} channel offset (usb4432.offset_accuracy_v; cancels in relative readings)"),
            inst.usb4432.offset_accuracy_v * span.um_per_volt,
            "um",
            0.0,
        ),
        Row::rectangular(
            format!("{name} sensor alignment, 1 − cos θ (alignment.max_angle_deg)"),
            cos_err,
            "1",
            -c_rel,
        ),
    ];
    let note = match duration_s {
        Some(t) if t.is_finite() && t >= 0.0 => {
            rows.push(Row::rectangular(
                format!("{name} sensor drift over {t:.1} s (drift.rate_um_per_s)"),
                inst.drift.rate_um_per_s * t,
                "um",
                c_drift,
            ));
            None
        }
        _ => Some(format!(
            "{name} sensor drift not budgeted: the run's duration is unknown"
        )),
    };
    (rows, note)
}

/// The least-squares line of the output on the input over the points, when defined.
fn regression(axis: Axis, points: &[Point]) -> Option<Regression> {
    let mut reg = Regression::new();
    for p in points {
        let y = p.get(axis.role()).filter(|v| v.is_finite())?;
        if !p.input_um.is_finite() {
            return None;
        }
        reg.push(p.input_um, y);
    }
    (reg.n() >= 3).then_some(reg)
}

/// The budgets of a run (module docs: the model equations and the arithmetic).
/// `source` names where `inst` came from.
pub fn run_uncertainty(
    inp: &RunInputs,
    stats: &RunStats,
    inst: &Instruments,
    source: &str,
) -> RunUncertainty {
    let inputs = BudgetInputs {
        instruments: source.to_string(),
        output: inp.output,
        input: inp.input,
        duration_s: inp.duration_s,
    };
    let mut notes = Vec::new();
    let reg = regression(inp.axis, inp.points);
    let nu = reg.as_ref().map(|r| (r.n() - 2) as f64);
    let se_b = reg.as_ref().and_then(|r| r.se_slope());
    let s_e = reg.as_ref().and_then(|r| r.s_e());
    let (b, s_in, s_out) = (
        stats.ratio.slope,
        stats.stroke_um.input,
        stats.stroke_um.output,
    );
    if inp.input.is_none() {
        notes.push(
            "input_um is the commanded input: the screw's pitch error and the operator's reading are not budgeted (no input sensor rows)"
                .to_string(),
        );
    }
    let Some(out_span) = inp.output else {
        notes.push("no output sensor in the session header: no budget".into());
        return RunUncertainty {
            ratio: None,
            stroke_um: StrokeBudgets {
                input: None,
                output: None,
            },
            notes,
            inputs,
        };
    };
    let push_note = |n: Option<String>, notes: &mut Vec<String>| {
        if let Some(n) = n.filter(|n| !notes.contains(n)) {
            notes.push(n);
        }
    };

    let ratio = match (b, se_b, nu, s_in) {
        (Some(b), Some(se), Some(nu), Some(s_in)) if s_in > 0.0 => {
            let mut rows = vec![Row::new(
                "regression: SE of the slope, s_e/sqrt(Sxx)",
                Kind::A,
                Distribution::Normal,
                se,
                "1",
                1.0,
                Some(nu),
            )];
            let (r, n) = sensor_rows("output", &out_span, inp.duration_s, inst, -b, -1.0 / s_in);
            rows.extend(r);
            push_note(n, &mut notes);
            if let Some(in_span) = &inp.input {
                let (r, n) = sensor_rows("input", in_span, inp.duration_s, inst, b, b / s_in);
                rows.extend(r);
                push_note(n, &mut notes);
            }
            budget(b, "1", rows)
        }
        _ => {
            notes.push("ratio: no budget (needs a slope, 3 points and an input stroke)".into());
            None
        }
    };

    let stroke = |s: Option<f64>, span: &SensorSpan, name: &str, notes: &mut Vec<String>| {
        let (s, s_e, nu) = (s?, s_e?, nu?);
        let mut rows = vec![Row::new(
            "regression: scatter of the two end points, sqrt(2)·s_e",
            Kind::A,
            Distribution::Normal,
            2f64.sqrt() * s_e,
            "um",
            1.0,
            Some(nu),
        )];
        let (r, n) = sensor_rows(name, span, inp.duration_s, inst, -s, -1.0);
        rows.extend(r);
        push_note(n, notes);
        budget(s, "um", rows)
    };
    let output = stroke(s_out, &out_span, "output", &mut notes);
    let input = inp
        .input
        .and_then(|span| stroke(s_in, &span, "input", &mut notes));
    RunUncertainty {
        ratio,
        stroke_um: StrokeBudgets { input, output },
        notes,
        inputs,
    }
}

/// The budget of the workspace area `S_x · S_y` from the output-stroke budgets of the
/// x and y runs that gave its strokes (`label`: the recording, for the row).
pub fn workspace_budget(x: (&str, &Budget), y: (&str, &Budget)) -> Option<Budget> {
    let row = |axis: &str, (label, b): (&str, &Budget), c: f64| {
        Row::new(
            format!("{axis} output stroke of {label} (its u_c)"),
            Kind::Combined,
            Distribution::Normal,
            b.combined,
            "um",
            c,
            b.effective_dof,
        )
    };
    let (sx, sy) = (x.1.value, y.1.value);
    budget(sx * sy, "um2", vec![row("x", x, sy), row("y", y, sx)])
}

#[cfg(test)]
mod tests;
