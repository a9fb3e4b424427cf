//! The paper's layout as plain text: per run, Table 1 (x run) or Table 2 (y run) as
//! the two sub-tables Mean/SD/SE and Min/Max/Range, then ratio, strokes,
//! cross-coupling, resolution, the ISO 230-2 / VDI 3441 figures (`iso`), the GUM uncertainty budget; each run's coverage (complete or PARTIAL, and why);
//! then the workspace and which partial runs it leaves out.

use super::budget::Detail;
use super::tables::{self, WorkspaceLine};
use super::{count, error_subtables, residuals_caption, run_title, with_unit, Report, RunReport};
use std::fmt::Write;

/// Renders a report as text, each budget as its result line.
pub fn render(report: &Report) -> String {
    render_with(report, Detail::Summary)
}

/// Renders a report as text, the budgets in `detail`.
pub fn render_with(report: &Report, detail: Detail) -> String {
    let mut s = String::new();
    // The report's own warnings (a file not used, a file given twice) come first:
    // they say what the tables below leave out.
    for w in &report.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    if !report.warnings.is_empty() {
        s.push('\n');
    }
    for (i, run) in report.runs.iter().enumerate() {
        if i > 0 {
            s.push('\n');
        }
        run_text(&mut s, run, detail);
    }
    if !report.runs.is_empty() {
        s.push('\n');
    }
    match tables::workspace_line(report) {
        WorkspaceLine::Computed {
            workspace: w,
            partial,
        } => {
            let _ = writeln!(
                s,
                "Workspace (maximum inscribed rectangle): {}{}",
                tables::workspace_figure(report, w, "x", "um", "um^2"),
                if partial {
                    " (PARTIAL: includes partial runs, --allow-partial)"
                } else {
                    ""
                }
            );
        }
        WorkspaceLine::NoCompleteRuns => {
            let _ = writeln!(
                s,
                "Workspace: not computed from complete runs (needs at least one x run and one y run; partial runs are left out)"
            );
        }
        WorkspaceLine::NotComputed => {
            let _ = writeln!(
                s,
                "Workspace: not computed (needs at least one x run and one y run)"
            );
        }
    }
    super::budget::workspace_text(&mut s, report);
    if let Some(note) = report.partial_note() {
        let _ = writeln!(s, "note: {note}");
    }
    if let Some(t) = &report.table3 {
        let _ = writeln!(s);
        table3_text(&mut s, t);
    }
    s
}

fn table3_text(s: &mut String, t: &super::ReportTable3) {
    let _ = writeln!(
        s,
        "Table 3  Analytical model (input {}; stage: {}), FEM and measurement",
        t.boundary, t.stage
    );
    let _ = writeln!(
        s,
        "{:<26}{:>14}{:>14}{:>14}{:>10}",
        "Method", "Input (um)", "At max (um)", "At min (um)", "Ratio"
    );
    let cells = tables::table3_cells(t, "um");
    for [method, input, at_max, at_min, ratio] in &cells.rows {
        let _ = writeln!(
            s,
            "{method:<26}{input:>14}{at_max:>14}{at_min:>14}{ratio:>10}"
        );
    }
    for ([compared, reference, at_max, at_min, ratio], scaled) in
        cells.comparisons.iter().zip(&cells.scaled)
    {
        let _ = writeln!(
            s,
            "  |{reference} - {compared}| / {reference}: at max {}, at min {}, ratio {}{}",
            with_unit(at_max, "%"),
            with_unit(at_min, "%"),
            with_unit(ratio, "%"),
            if scaled.is_empty() {
                String::new()
            } else {
                format!("; {scaled}")
            }
        );
    }
    for n in &t.notes {
        let _ = writeln!(s, "  note: {n}");
    }
}

fn run_text(s: &mut String, run: &RunReport, detail: Detail) {
    let st = &run.stats;
    let _ = writeln!(
        s,
        "{}: {}session {}, axis {}, {}, input from {}",
        run.recording,
        super::simulated_mark(run).map_or(String::new(), |m| format!("{m}; ")),
        run.session_id,
        run.axis,
        count(run.points.len() as u64, "point"),
        match run.input_source {
            super::InputSource::Sensor => "the input sensor",
            super::InputSource::Commanded => "the commanded angles",
        }
    );
    for line in run.identity.iter().flat_map(super::Identity::lines) {
        let _ = writeln!(s, "{line}");
    }
    for (label, v) in super::people_lines(run) {
        let _ = writeln!(s, "{label}: {v}");
    }
    if let Some(c) = &run.coverage {
        let _ = writeln!(s, "Coverage: {}", c.describe());
    }
    let _ = writeln!(s);
    let (label, what) = run_title(run);
    let _ = writeln!(s, "{label}  {what} ({})", residuals_caption(run));
    for t in error_subtables(run) {
        let h = t.headers.map(|h| format!("{h} (um)"));
        let _ = writeln!(s, "{:<6}{:>12}{:>26}{:>18}", "Axis", h[0], h[1], h[2]);
        for (role, v) in &t.rows {
            let _ = writeln!(s, "{:<6}{:>12}{:>26}{:>18}", role, v[0], v[1], v[2]);
        }
    }
    let _ = writeln!(s);
    let q = tables::quantities(run);
    let _ = writeln!(
        s,
        "Reduction ratio (least squares): {}; intercept {}, R^2 {}",
        tables::headline(&q.ratio, "", q.ratio_u.as_ref()),
        with_unit(&q.intercept_um, "um"),
        with_unit(&q.r_squared, "")
    );
    if let Some([a, b]) = &q.ratio_ci95 {
        let _ = writeln!(
            s,
            "  {}: {a} to {b} (type A only: the scatter about the line)",
            tables::REGRESSION_CI
        );
    }
    let _ = writeln!(
        s,
        "Endpoint ratio (output stroke / input stroke): {}",
        with_unit(&q.endpoint, "")
    );
    let _ = writeln!(
        s,
        "Strokes: input {}, output {}",
        tables::headline(&q.stroke_input_um, "um", q.stroke_input_u.as_ref()),
        tables::headline(&q.stroke_output_um, "um", q.stroke_output_u.as_ref())
    );
    super::budget::text(s, run, detail);
    let cc: Vec<String> = q
        .cross_coupling
        .iter()
        .map(|(role, v)| format!("{role} {}", with_unit(v, "%")))
        .collect();
    if !cc.is_empty() {
        let _ = writeln!(
            s,
            "Cross-coupling (|slope of j| / |ratio|): {}",
            cc.join(", ")
        );
    }
    if let Some(res) = &q.resolution {
        let _ = writeln!(
            s,
            "Resolution: {} um output per {} um input step (SD {} over {}; within-window noise {}); {}",
            res.output_step_um,
            res.input_step_um,
            with_unit(&res.output_step_sd_um, "um"),
            count(res.n_steps, "step"),
            with_unit(&res.noise_sd_um, "um"),
            if res.detectable {
                "the step is detectable at the 95 % level"
            } else {
                "the step is NOT detectable at the 95 % level"
            }
        );
    }
    s.push_str(&super::iso::text(run));
    for w in &st.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
}
