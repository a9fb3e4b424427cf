//! The paper's layout as Markdown tables.

use super::{error_subtables, num, table_number, Report};
use crate::model::Role;
use std::fmt::Write;

/// Renders a report as Markdown.
pub fn render(report: &Report) -> String {
    let mut s = String::from("# stagecal calibration report\n\n");
    for run in &report.runs {
        let st = &run.stats;
        let _ = writeln!(s, "## {} (axis {})\n", run.recording, run.axis);
        let _ = writeln!(
            s,
            "Session `{}`, {} points, input from the {}.\n",
            run.session_id,
            run.points.len(),
            match run.input_source {
                super::InputSource::Sensor => "input sensor",
                super::InputSource::Commanded => "commanded angles",
            }
        );
        if let Some(c) = &run.coverage {
            let _ = writeln!(
                s,
                "**Coverage:** {}\n",
                if c.complete {
                    c.describe()
                } else {
                    format!("**{}**", c.describe())
                }
            );
        }
        let _ = writeln!(
            s,
            "**Table {}.** Measured results in direction of {}-axis (residuals from each axis's least-squares line on the input).\n",
            table_number(run.axis),
            run.axis
        );
        for (i, t) in error_subtables(run).iter().enumerate() {
            let [a, b, c] = t.headers;
            let gap = if i > 0 { "\n" } else { "" };
            let _ = writeln!(s, "{gap}| Axis | {a} (µm) | {b} (µm) | {c} (µm) |");
            let _ = writeln!(s, "|---|---:|---:|---:|");
            for (role, [x, y, z]) in &t.rows {
                let _ = writeln!(s, "| {role} | {x} | {y} | {z} |");
            }
        }
        let r = &st.ratio;
        let _ = writeln!(s, "\n| Quantity | Value |");
        let _ = writeln!(s, "|---|---:|");
        let _ = writeln!(
            s,
            "| Reduction ratio (least squares) | {} |",
            num(r.slope, 5)
        );
        let _ = writeln!(
            s,
            "| 95 % CI of the ratio | {} |",
            r.slope_ci95
                .map(|[a, b]| format!("{a:.5} to {b:.5}"))
                .unwrap_or("-".into())
        );
        let _ = writeln!(s, "| Intercept (µm) | {} |", num(r.intercept_um, 3));
        let _ = writeln!(s, "| R² | {} |", num(r.r_squared, 6));
        let _ = writeln!(s, "| Endpoint ratio | {} |", num(r.endpoint, 5));
        let _ = writeln!(s, "| Input stroke (µm) | {} |", num(st.stroke_um.input, 2));
        let _ = writeln!(
            s,
            "| Output stroke (µm) | {} |",
            num(st.stroke_um.output, 2)
        );
        for role in [Role::X, Role::Y, Role::Z] {
            if let Some(v) = st.cross_coupling_percent.get(&role) {
                let _ = writeln!(s, "| Cross-coupling into {role} (%) | {} |", num(*v, 3));
            }
        }
        if let Some(res) = &run.resolution {
            let _ = writeln!(
                s,
                "| Resolution: input step (µm) | {} |",
                num(Some(res.input_step_um), 4)
            );
            let _ = writeln!(
                s,
                "| Resolution: output step (µm) | {} |",
                num(Some(res.output_step_um), 4)
            );
            let _ = writeln!(
                s,
                "| Resolution: output step SD (µm) | {} |",
                num(res.output_step_sd_um, 4)
            );
            let _ = writeln!(
                s,
                "| Resolution: within-window noise (µm) | {} |",
                num(res.noise_sd_um, 4)
            );
            let _ = writeln!(
                s,
                "| Resolution: detectable at 95 % | {} |",
                if res.detectable { "yes" } else { "no" }
            );
        }
        if !st.warnings.is_empty() {
            let _ = writeln!(s, "\nWarnings:\n");
            for w in &st.warnings {
                let _ = writeln!(s, "- {w}");
            }
        }
        s.push('\n');
    }
    let partial_used = report.partial_allowed();
    match &report.workspace_um {
        Some(w) => {
            let _ = writeln!(
                s,
                "**Workspace** (maximum inscribed rectangle): {:.1} × {:.1} µm = {:.1} µm²{}",
                w.x,
                w.y,
                w.area_um2,
                if partial_used {
                    " (**PARTIAL**: includes partial runs, `--allow-partial`)"
                } else {
                    ""
                }
            );
        }
        None if report.partial.is_some() && !partial_used => {
            let _ = writeln!(
                s,
                "**Workspace**: not computed from complete runs (needs at least one x run and one y run; partial runs are left out)."
            );
        }
        None => {
            let _ = writeln!(
                s,
                "**Workspace**: not computed (needs at least one x run and one y run)."
            );
        }
    }
    if let Some(note) = report.partial_note() {
        let _ = writeln!(s, "\n**Partial runs:** {note}");
    }
    if let Some(t) = &report.table3 {
        let _ = writeln!(
            s,
            "\n**Table 3.** Analytical model (input {}; stage: {}), FEM and measurement.\n",
            t.boundary, t.stage
        );
        let _ = writeln!(
            s,
            "| Method | Output at max input (µm) | Output at min input (µm) | Average ratio |"
        );
        let _ = writeln!(s, "|---|---:|---:|---:|");
        for r in &t.table.rows {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                r.method.label(),
                num(Some(r.values.output_at_max_um), 2),
                num(r.values.output_at_min_um, 3),
                num(Some(r.values.ratio), 4)
            );
        }
        let _ = writeln!(
            s,
            "\n| Compared | Against | At max (%) | At min (%) | Ratio (%) |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|");
        for c in &t.table.comparisons {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} |",
                c.compared.label(),
                c.reference.label(),
                num(c.errors.output_at_max_percent, 2),
                num(c.errors.output_at_min_percent, 2),
                num(c.errors.ratio_percent, 2)
            );
        }
        for n in &t.notes {
            let _ = writeln!(s, "\n- {n}");
        }
    }
    for w in &report.warnings {
        let _ = writeln!(s, "\n- warning: {w}");
    }
    s
}
