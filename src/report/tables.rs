//! The table model the text and Markdown renderers share: what each line and cell of
//! a run's quantities, Table 3 and the workspace sentence says, with the decimals the
//! paper prints, already formatted. The renderers only lay it out (columns and
//! sentences in `text`, pipe tables in `markdown`); the error sub-tables of Tables
//! 1–2 are [`super::error_subtables`].

use super::{num, Report, ReportTable3, RunReport};
use crate::analysis::uncertainty::Budget;
use crate::analysis::Workspace;
use crate::model::Role;

/// A run's quantities besides Tables 1–2, formatted.
pub struct Quantities {
    /// The least-squares reduction ratio (5 decimals).
    pub ratio: String,
    /// The regression 95 % CI of the slope (5 decimals each), when known: the
    /// secondary figure, type A only.
    pub ratio_ci95: Option<[String; 2]>,
    /// The ratio's GUM expanded uncertainty (5 decimals), the headline interval.
    pub ratio_u: Option<Expanded>,
    /// The intercept, µm (3 decimals).
    pub intercept_um: String,
    /// R² (6 decimals).
    pub r_squared: String,
    /// The endpoint ratio (5 decimals).
    pub endpoint: String,
    /// The input stroke, µm (2 decimals).
    pub stroke_input_um: String,
    /// The output stroke, µm (2 decimals).
    pub stroke_output_um: String,
    /// The input stroke's expanded uncertainty, µm (2 decimals).
    pub stroke_input_u: Option<Expanded>,
    /// The output stroke's expanded uncertainty, µm (2 decimals).
    pub stroke_output_u: Option<Expanded>,
    /// Cross-coupling into each platform role present, % (3 decimals), in x, y, z order.
    pub cross_coupling: Vec<(Role, String)>,
    /// Present for a resolution run.
    pub resolution: Option<ResolutionCells>,
}

/// A GUM expanded uncertainty `U = k·u_c`, formatted: the headline interval of a
/// ratio, a stroke or the workspace, `value ± U (k = …, 95 %)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Expanded {
    /// `U`, with the decimals of the value it goes with (more when those would round
    /// it to zero: a `± 0.00000` would claim an exact value).
    pub u: String,
    /// The coverage factor `k` (3 decimals).
    pub k: String,
}

impl Expanded {
    /// The expanded uncertainty of `b`, printed with `decimals` (at least 2
    /// significant figures).
    pub fn of(b: &Budget, decimals: usize) -> Option<Expanded> {
        if !(b.expanded.is_finite() && b.coverage_factor.is_finite()) {
            return None;
        }
        let u = b.expanded.abs();
        let mut d = decimals;
        if u > 0.0 {
            // Digits after the point for two significant figures of u.
            let sig2 = (1.0 - u.log10().floor()).max(0.0) as usize;
            d = d.max(sig2.min(12));
        }
        Some(Expanded {
            u: format!("{u:.d$}"),
            k: format!("{:.3}", b.coverage_factor),
        })
    }
}

/// The name of the headline interval, after `± U`: `(GUM U, k = 1.961, 95 %)`, the
/// expanded uncertainty of the budget, so that no reader takes it for the regression's.
pub fn coverage_words(e: &Expanded) -> String {
    format!("(GUM U, k = {}, 95 %)", e.k)
}

/// `value ± U unit (k = …, 95 %)`, or `value unit (no GUM budget)` without one; `-`
/// values read as `n/a`.
pub fn headline(value: &str, unit: &str, u: Option<&Expanded>) -> String {
    let unit_sp = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    match u {
        _ if value == "-" => "n/a".to_string(),
        Some(e) => format!("{value} ± {}{unit_sp} {}", e.u, coverage_words(e)),
        None => format!("{value}{unit_sp} (no GUM budget)"),
    }
}

/// The regression interval, named as the secondary figure.
pub const REGRESSION_CI: &str = "regression 95 % CI of the slope";

/// The resolution of a run, formatted (4 decimals).
pub struct ResolutionCells {
    /// The input step, µm.
    pub input_step_um: String,
    /// The output step, µm.
    pub output_step_um: String,
    /// The SD of the output steps, µm.
    pub output_step_sd_um: String,
    /// The within-window noise, µm.
    pub noise_sd_um: String,
    /// How many steps.
    pub n_steps: u64,
    /// Whether the step is detectable at the 95 % level.
    pub detectable: bool,
}

/// The quantities of `run`.
pub fn quantities(run: &RunReport) -> Quantities {
    let st = &run.stats;
    let r = &st.ratio;
    let u = run.uncertainty.as_ref();
    Quantities {
        ratio_u: u
            .and_then(|u| u.ratio.as_ref())
            .and_then(|b| Expanded::of(b, 5)),
        stroke_input_u: u
            .and_then(|u| u.stroke_um.input.as_ref())
            .and_then(|b| Expanded::of(b, 2)),
        stroke_output_u: u
            .and_then(|u| u.stroke_um.output.as_ref())
            .and_then(|b| Expanded::of(b, 2)),
        ratio: num(r.slope, 5),
        ratio_ci95: r
            .slope_ci95
            .map(|[a, b]| [format!("{a:.5}"), format!("{b:.5}")]),
        intercept_um: num(r.intercept_um, 3),
        r_squared: num(r.r_squared, 6),
        endpoint: num(r.endpoint, 5),
        stroke_input_um: num(st.stroke_um.input, 2),
        stroke_output_um: num(st.stroke_um.output, 2),
        cross_coupling: [Role::X, Role::Y, Role::Z]
            .into_iter()
            .filter_map(|role| {
                st.cross_coupling_percent
                    .get(&role)
                    .map(|v| (role, num(*v, 3)))
            })
            .collect(),
        resolution: run.resolution.as_ref().map(|res| ResolutionCells {
            input_step_um: num(Some(res.input_step_um), 4),
            output_step_um: num(Some(res.output_step_um), 4),
            output_step_sd_um: num(res.output_step_sd_um, 4),
            noise_sd_um: num(res.noise_sd_um, 4),
            n_steps: res.n_steps,
            detectable: res.detectable,
        }),
    }
}

/// Table 3, formatted.
pub struct Table3Cells {
    /// Per row: method, the input of its "at max" output (2 decimals), output at the
    /// maximum input (2), at the minimum input (3), average ratio (4).
    pub rows: Vec<[String; 5]>,
    /// Per comparison: compared, reference, relative error at max, at min and of the
    /// ratio, % (2 decimals each).
    pub comparisons: Vec<[String; 5]>,
    /// Per comparison, where the reference was taken at another input than its own
    /// (a measurement over a shorter or longer stroke): the sentence saying so, else
    /// empty.
    pub scaled: Vec<String>,
}

/// "at max at the run's own 311.29 um of input (the reference there: 102.54 um)"
/// when the comparison took the reference at another input than its own and that
/// shows in the printed value (the Input column says the rest).
fn scaled_note(t: &ReportTable3, c: &crate::stage::table3::Comparison, um: &str) -> String {
    let own = t
        .table
        .rows
        .iter()
        .find(|r| r.method == c.reference)
        .map(|r| r.values.output_at_max_um);
    match (own, c.at_max_input_um, c.reference_at_max_um) {
        (Some(own), Some(at), Some(there)) if num(Some(own), 2) != num(Some(there), 2) => {
            format!(
                "at max at the run's own {} {um} of input ({} there: {} {um}, linear in the input)",
                num(Some(at), 2),
                c.reference.label(),
                num(Some(there), 2)
            )
        }
        _ => String::new(),
    }
}

/// The cells of `t`, with `um` the unit's spelling of the renderer.
pub fn table3_cells(t: &ReportTable3, um: &str) -> Table3Cells {
    Table3Cells {
        rows: t
            .table
            .rows
            .iter()
            .map(|r| {
                [
                    r.method.label().to_string(),
                    num(r.values.input_at_max_um, 2),
                    num(Some(r.values.output_at_max_um), 2),
                    num(r.values.output_at_min_um, 3),
                    num(Some(r.values.ratio), 4),
                ]
            })
            .collect(),
        comparisons: t
            .table
            .comparisons
            .iter()
            .map(|c| {
                [
                    c.compared.label().to_string(),
                    c.reference.label().to_string(),
                    num(c.errors.output_at_max_percent, 2),
                    num(c.errors.output_at_min_percent, 2),
                    num(c.errors.ratio_percent, 2),
                ]
            })
            .collect(),
        scaled: t
            .table
            .comparisons
            .iter()
            .map(|c| scaled_note(t, c, um))
            .collect(),
    }
}

/// What the workspace sentence of a report says.
pub enum WorkspaceLine<'a> {
    /// Computed; `partial` when partial runs fed it (`--allow-partial`).
    Computed {
        /// The workspace.
        workspace: &'a Workspace,
        /// True when partial runs were used.
        partial: bool,
    },
    /// Not computed from the complete runs, partial runs being left out.
    NoCompleteRuns,
    /// Not computed: no x run and y run.
    NotComputed,
}

/// The workspace area's expanded uncertainty, µm² (1 decimal, as the area prints).
pub fn workspace_u(report: &Report) -> Option<Expanded> {
    report
        .workspace_uncertainty
        .as_ref()
        .and_then(|b| Expanded::of(b, 1))
}

/// The workspace as every report prints it: `X x Y unit = AREA ± U area_unit (GUM U,
/// k = …, 95 %)`, with the `times` sign and the units of the renderer's spelling.
pub fn workspace_figure(
    report: &Report,
    w: &Workspace,
    times: &str,
    unit: &str,
    area_unit: &str,
) -> String {
    format!(
        "{:.1} {times} {:.1} {unit} = {}",
        w.x,
        w.y,
        headline(
            &format!("{:.1}", w.area_um2),
            area_unit,
            workspace_u(report).as_ref()
        )
    )
}

/// The workspace sentence of `report`.
pub fn workspace_line(report: &Report) -> WorkspaceLine<'_> {
    let partial_used = report.partial_allowed();
    match &report.workspace_um {
        Some(workspace) => WorkspaceLine::Computed {
            workspace,
            partial: partial_used,
        },
        None if report.partial.is_some() && !partial_used => WorkspaceLine::NoCompleteRuns,
        None => WorkspaceLine::NotComputed,
    }
}
