//! CSV: the points of every run, and the error tables (one row per run and role,
//! with the run's coverage: `complete` yes/no and its description). The ratio's
//! headline interval is its GUM expanded uncertainty (`ratio_expanded_u`, with
//! `ratio_coverage_k`, about 95 %); `ratio_ci95_lo`/`_hi` are the regression 95 % CI
//! of the slope, the secondary, type-A-only figure. The ISO 230-2
//! figures, when a run has them, are a third file ([`iso230`]).
//!
//! The error columns are those of the text report: `mean_um` is the mean of the
//! least-squares residuals, zero by construction, printed rounded to 1e-9 µm (below
//! which it is floating-point noise, e.g. -1.3e-14); `sd_um` and `se_um` are empty
//! where undefined (a run of 2 points, whose line passes through both).

use super::{table_roles, Report};
use std::fmt::Write;

/// The points of every run, one row each.
pub fn points(report: &Report) -> String {
    let mut s = String::from(
        "recording,session_id,axis,command_id,direction,cycle,commanded_input_um,input_um,x_um,y_um,z_um,samples,settle_s\n",
    );
    for run in &report.runs {
        for p in &run.points {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                field(&run.recording),
                field(&run.session_id),
                run.axis,
                p.command_id,
                p.direction,
                p.cycle,
                p.commanded_input_um,
                p.input_um,
                opt(p.x_um),
                opt(p.y_um),
                opt(p.z_um),
                p.samples,
                p.settle_s
            );
        }
    }
    s
}

/// The error tables (Tables 1–2) and ratio of every run.
pub fn tables(report: &Report) -> String {
    let mut s = String::from(
        "recording,axis,role,n,mean_um,sd_um,se_um,min_um,max_um,range_um,ratio,ratio_ci95_lo,ratio_ci95_hi,stroke_input_um,stroke_output_um,complete,coverage,ratio_expanded_u,ratio_coverage_k,stroke_input_expanded_u_um,stroke_output_expanded_u_um\n",
    );
    for run in &report.runs {
        let st = &run.stats;
        for role in table_roles(run.axis) {
            let e = st.errors.get(role);
            let ci = st.ratio.slope_ci95;
            let u = run.uncertainty.as_ref();
            let ratio_u = u.and_then(|u| u.ratio.as_ref());
            let _ = writeln!(
                s,
                "{},{},{role},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                field(&run.recording),
                run.axis,
                e.map(|e| e.n.to_string()).unwrap_or_default(),
                opt(e.map(|e| residual_mean(e.mean_um))),
                opt(e.and_then(super::spread).map(|s| s.0)),
                opt(e.and_then(super::spread).map(|s| s.1)),
                opt(e.map(|e| e.min_um)),
                opt(e.map(|e| e.max_um)),
                opt(e.map(|e| e.range_um)),
                opt(st.ratio.slope),
                opt(ci.map(|c| c[0])),
                opt(ci.map(|c| c[1])),
                opt(st.stroke_um.input),
                opt(st.stroke_um.output),
                run.coverage
                    .as_ref()
                    .map_or("", |c| if c.complete { "yes" } else { "no" }),
                field(
                    &run.coverage
                        .as_ref()
                        .map(|c| c.describe())
                        .unwrap_or_default()
                ),
                opt(ratio_u.map(|b| b.expanded)),
                opt(ratio_u.map(|b| b.coverage_factor)),
                opt(u
                    .and_then(|u| u.stroke_um.input.as_ref())
                    .map(|b| b.expanded)),
                opt(u
                    .and_then(|u| u.stroke_um.output.as_ref())
                    .map(|b| b.expanded)),
            );
        }
    }
    s
}

/// The ISO 230-2 / VDI 3441 figures of the runs that have them (`None` when none
/// does): written beside the points as `NAME-iso230.csv`; see [`super::iso::csv`].
pub fn iso230(report: &Report) -> Option<String> {
    super::iso::csv(report)
}

/// The mean of least-squares residuals, rounded to 1e-9 µm (never -0).
fn residual_mean(m: f64) -> f64 {
    let r = (m * 1e9).round() / 1e9;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

fn opt(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite())
        .map(|v| v.to_string())
        .unwrap_or_default()
}

/// Quotes a field when it holds a comma, a quote or a newline (RFC 4180).
pub(super) fn field(v: &str) -> String {
    if v.contains([',', '"', '\n']) {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_string()
    }
}
