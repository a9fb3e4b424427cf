//! The paper's layout as Markdown tables.

use super::tables::{self, WorkspaceLine};
use super::{count, error_subtables, residuals_caption, run_title, Report};
use std::fmt::Write;

/// Renders a report as Markdown.
pub fn render(report: &Report) -> String {
    let mut s = String::from("# stagecal calibration report\n\n");
    // The report's own warnings first: they say what the tables leave out.
    for w in &report.warnings {
        let _ = writeln!(s, "- **warning:** {w}");
    }
    if !report.warnings.is_empty() {
        s.push('\n');
    }
    for run in &report.runs {
        let st = &run.stats;
        let _ = writeln!(
            s,
            "## {} (axis {}){}\n",
            run.recording,
            run.axis,
            super::simulated_mark(run).map_or(String::new(), |m| format!(": {m}"))
        );
        let _ = writeln!(
            s,
            "Session `{}`, {}, input from the {}.\n",
            run.session_id,
            count(run.points.len() as u64, "point"),
            match run.input_source {
                super::InputSource::Sensor => "input sensor",
                super::InputSource::Commanded => "commanded angles",
            }
        );
        // One list item a line: the identity's, then who ran it and the notes.
        let identity = run.identity.iter().flat_map(super::Identity::lines);
        let mut any = false;
        for line in identity {
            any = true;
            let (label, value) = line.split_once(": ").unwrap_or((&line, ""));
            let _ = writeln!(s, "- **{label}:** {value}");
        }
        for (label, v) in super::people_lines(run) {
            any = true;
            let _ = writeln!(s, "- **{label}:** {}", md_text(&v));
        }
        if any {
            s.push('\n');
        }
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
        let (label, what) = run_title(run);
        let _ = writeln!(s, "**{label}.** {what} ({}).\n", residuals_caption(run));
        for (i, t) in error_subtables(run).iter().enumerate() {
            let [a, b, c] = t.headers;
            let gap = if i > 0 { "\n" } else { "" };
            let _ = writeln!(s, "{gap}| Axis | {a} (µm) | {b} (µm) | {c} (µm) |");
            let _ = writeln!(s, "|---|---:|---:|---:|");
            for (role, [x, y, z]) in &t.rows {
                let _ = writeln!(s, "| {role} | {x} | {y} | {z} |");
            }
        }
        let q = tables::quantities(run);
        let _ = writeln!(s, "\n| Quantity | Value |");
        let _ = writeln!(s, "|---|---:|");
        let ci = q
            .ratio_ci95
            .map(|[a, b]| format!("{a} to {b}"))
            .unwrap_or("-".into());
        let rows = vec![
            (
                "Reduction ratio (least squares) ± U".to_string(),
                tables::headline(&q.ratio, "", q.ratio_u.as_ref()),
            ),
            (
                format!("{} (type A only)", capitalised(tables::REGRESSION_CI)),
                ci,
            ),
            ("Intercept (µm)".into(), q.intercept_um),
            ("R²".into(), q.r_squared),
            ("Endpoint ratio".into(), q.endpoint),
            (
                "Input stroke ± U".into(),
                tables::headline(&q.stroke_input_um, "µm", q.stroke_input_u.as_ref()),
            ),
            (
                "Output stroke ± U".into(),
                tables::headline(&q.stroke_output_um, "µm", q.stroke_output_u.as_ref()),
            ),
        ];
        let mut rows = rows;
        for (role, v) in q.cross_coupling {
            rows.push((format!("Cross-coupling into {role} (%)"), v));
        }
        if let Some(res) = q.resolution {
            rows.extend([
                ("Resolution: input step (µm)".into(), res.input_step_um),
                ("Resolution: output step (µm)".into(), res.output_step_um),
                (
                    "Resolution: output step SD (µm)".into(),
                    res.output_step_sd_um,
                ),
                (
                    "Resolution: within-window noise (µm)".into(),
                    res.noise_sd_um,
                ),
                (
                    "Resolution: detectable at 95 %".into(),
                    if res.detectable { "yes" } else { "no" }.into(),
                ),
            ]);
        }
        for (quantity, value) in rows {
            let _ = writeln!(s, "| {quantity} | {value} |");
        }
        s.push_str(&super::iso::markdown(run));
        super::budget::markdown(&mut s, run);
        if !st.warnings.is_empty() {
            let _ = writeln!(s, "\nWarnings:\n");
            for w in &st.warnings {
                let _ = writeln!(s, "- {w}");
            }
        }
        s.push('\n');
    }
    match tables::workspace_line(report) {
        WorkspaceLine::Computed {
            workspace: w,
            partial,
        } => {
            let _ = writeln!(
                s,
                "**Workspace** (maximum inscribed rectangle): {}{}",
                tables::workspace_figure(report, w, "×", "µm", "µm²"),
                if partial {
                    " (**PARTIAL**: includes partial runs, `--allow-partial`)"
                } else {
                    ""
                }
            );
        }
        WorkspaceLine::NoCompleteRuns => {
            let _ = writeln!(
                s,
                "**Workspace**: not computed from complete runs (needs at least one x run and one y run; partial runs are left out)."
            );
        }
        WorkspaceLine::NotComputed => {
            let _ = writeln!(
                s,
                "**Workspace**: not computed (needs at least one x run and one y run)."
            );
        }
    }
    super::budget::workspace_markdown(&mut s, report);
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
            "| Method | Input (µm) | Output at max input (µm) | Output at min input (µm) | Average ratio |"
        );
        let _ = writeln!(s, "|---|---:|---:|---:|---:|");
        let cells = tables::table3_cells(t, "µm");
        for [method, input, at_max, at_min, ratio] in &cells.rows {
            let _ = writeln!(s, "| {method} | {input} | {at_max} | {at_min} | {ratio} |");
        }
        let _ = writeln!(
            s,
            "\n| Compared | Against | At max (%) | At min (%) | Ratio (%) |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|");
        for row in &cells.comparisons {
            let _ = writeln!(s, "| {} |", row.join(" | "));
        }
        for (row, scaled) in cells.comparisons.iter().zip(&cells.scaled) {
            if !scaled.is_empty() {
                let _ = writeln!(s, "\n- {} against {}: {scaled}.", row[0], row[1]);
            }
        }
        for n in &t.notes {
            let _ = writeln!(s, "\n- {n}");
        }
    }
    s
}

/// `s` with its first letter upper-case.
/// Free text as Markdown that shows it as typed: every ASCII punctuation character
/// backslash-escaped (CommonMark's escape for each), so `*`, `_`, `#`, `[x](y)` or a
/// `<tag>` in an operator's notes are text, not formatting or HTML.
fn md_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_ascii_punctuation() {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().chain(c).collect())
        .unwrap_or_default()
}
