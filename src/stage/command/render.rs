//! The text of `stagecal model`: the hinge and model reports as text (numbers to
//! significant digits), and what a failed stress check means and what to change.

use super::{HingeReport, InputBoundary, Method, ModelReport};
use crate::render::{Document, Format, Options, RenderError};
use std::fmt::Write as _;

/// `x` with `n` significant digits, in fixed notation for moderate magnitudes and
/// scientific notation otherwise.
pub(crate) fn sig(x: f64, n: usize) -> String {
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
pub(crate) fn num(x: f64, n: usize) -> String {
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
    if !st.pass {
        for line in stress_fail_explanation(r) {
            let _ = writeln!(out, "  {line}");
        }
    }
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

/// What a failed stress check means, why (for the embedded default stage) and what to
/// change, one sentence a line. Empty when the check passes.
pub fn stress_fail_explanation(r: &ModelReport) -> Vec<String> {
    let st = &r.stress;
    if st.pass {
        return Vec::new();
    }
    let mut lines = vec![format!(
        "FAIL means: at the maximum input ({} µm) the most-bent hinge ({}) is stressed to {} MPa, above the design limit of {} % of yield ({} MPa) the stage description sets (material.stress_limit).",
        num(st.input_um, 6),
        st.rotation.name(),
        sig(st.max_stress_mpa, 4),
        num(st.limit_percent_of_yield, 6),
        sig(st.limit_mpa, 4)
    )];
    if r.stage_source == DEFAULT_SOURCE {
        lines.push(
            "This is the embedded default stage: its hinge and lever dimensions are ASSUMED (the paper gives none), chosen to reproduce the paper's own 454.5 MPa, which is itself above the paper's 90 % limit; so this FAIL is the paper's figure, not a property of your stage.".to_string(),
        );
    }
    lines.push(format!(
        "To pass: keep the input at or below {} µm (input.max_input_um), or lower the stress per µm of input (a longer lever.l1_mm, a larger hinge.r_mm or a thinner hinge.t_mm); for your own stage, copy deploy/stage.toml, enter its real dimensions and give it with --stage FILE.",
        sig(st.input_at_limit_um, 4)
    ));
    lines
}

/// The one-line warning of a failed stress check (stderr), or `None` when it passes.
pub fn stress_warning(r: &ModelReport) -> Option<String> {
    let st = &r.stress;
    (!st.pass).then(|| {
        format!(
            "stress check FAIL: {} MPa at {} µm input is {:.1} % of yield, above the {} % limit ({} MPa); the model is printed in full, exit status 3",
            sig(st.max_stress_mpa, 4),
            num(st.input_um, 6),
            st.percent_of_yield,
            num(st.limit_percent_of_yield, 6),
            sig(st.limit_mpa, 4)
        )
    })
}

/// The `stage_source` of the embedded default stage.
pub const DEFAULT_SOURCE: &str = "embedded default (deploy/stage.toml)";

fn short(m: Method) -> &'static str {
    match m {
        Method::Analytical => "analytical",
        Method::FemX => "FEM x",
        Method::FemY => "FEM y",
        Method::MeasuredX => "measured x",
        Method::MeasuredY => "measured y",
    }
}

impl crate::render::Render for ModelReport {
    const FORMATS: &'static [Format] = &[Format::Text, Format::Json];

    fn about(format: Format) -> &'static str {
        model_about(format)
    }

    fn render(&self, format: Format, _: &Options) -> Result<Document, RenderError> {
        text_or_json(format, self, render_model_text)
    }
}

impl crate::render::Render for HingeReport {
    const FORMATS: &'static [Format] = &[Format::Text, Format::Json];

    fn about(format: Format) -> &'static str {
        model_about(format)
    }

    fn render(&self, format: Format, _: &Options) -> Result<Document, RenderError> {
        text_or_json(format, self, render_hinge_text)
    }
}

/// A model's text or its JSON (both printed without a final newline).
fn text_or_json<T: serde::Serialize>(
    format: Format,
    value: &T,
    text: fn(&T) -> String,
) -> Result<Document, RenderError> {
    match format {
        Format::Text => Ok(Document::one(text(value))),
        Format::Json => Ok(Document::one(serde_json::to_string_pretty(value)?)),
        Format::Markdown | Format::Csv | Format::Html => Err(RenderError::NoSuchForm(format)),
    }
}

/// What each form of `stagecal model` and `model hinge` holds.
fn model_about(format: Format) -> &'static str {
    match format {
        Format::Text => "Human-readable text.",
        Format::Json => "Pretty-printed JSON (snake_case keys with units in their names).",
        Format::Markdown | Format::Csv | Format::Html => format.about(),
    }
}
