//! The uncertainty budgets of a report rendered as text and Markdown. A run's budget
//! and the workspace's are `run::budget`'s, the arithmetic `analysis::uncertainty`'s.

use super::{Report, RunReport};
use crate::analysis::uncertainty::{self, Budget, Kind, RunUncertainty};
use std::fmt::Write;

/// Effective degrees of freedom as a person reads them: `inf` for none (only type B
/// terms with infinite degrees), `>1e6` beyond a million (k is 1.960 to four digits from
/// about 10^4 on; twenty digits of a Welch–Satterthwaite quotient say nothing more).
fn dof(v: Option<f64>) -> String {
    match v {
        None => "inf".into(),
        Some(v) if v.is_infinite() => "inf".into(),
        Some(v) if v >= 1e6 => ">1e6".into(),
        Some(v) => format!("{v:.1}"),
    }
}

fn kind(k: Kind) -> &'static str {
    match k {
        Kind::A => "A",
        Kind::B => "B",
        Kind::Combined => "u_c",
    }
}

fn dist(b: &uncertainty::Row) -> &'static str {
    match b.distribution {
        uncertainty::Distribution::Normal => "normal",
        uncertainty::Distribution::Rectangular => "rectangular",
    }
}

/// One line of a budget's result.
fn summary(name: &str, b: &Budget) -> String {
    let unit = unit_text(&b.unit);
    format!(
        "{name} {:.6}{}: u_c {}, ν_eff {}, k {:.3}, U {} (about 95 %: {:.6} to {:.6})",
        b.value,
        if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        },
        eng(b.combined, &b.unit),
        dof(b.effective_dof),
        b.coverage_factor,
        eng(b.expanded, &b.unit),
        b.interval[0],
        b.interval[1]
    )
}

/// A budget's unit as printed: `µm`, `µm²`, nothing for a relative (`1`) one.
fn unit_text(unit: &str) -> String {
    match unit {
        "1" => String::new(),
        "um2" => "µm²".into(),
        u => u.replace("um", "µm"),
    }
}

/// Superscript digits for an exponent: `⁻⁶`.
fn superscript(e: i32) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut out = String::new();
    if e < 0 {
        out.push('⁻');
    }
    for c in e.unsigned_abs().to_string().bytes() {
        out.push(DIGITS[usize::from(c - b'0')]);
    }
    out
}

/// Four significant figures of `m` (1 ≤ |m| < 1000 after scaling), with a minus sign
/// (U+2212), after which no line breaks as one does after a hyphen.
fn mantissa(m: f64) -> String {
    let a = m.abs();
    let decimals = if a >= 100.0 {
        1
    } else if a >= 10.0 {
        2
    } else {
        3
    };
    let s = format!("{a:.decimals$}");
    if m < 0.0 && s.bytes().any(|b| (b'1'..=b'9').contains(&b)) {
        format!("−{s}")
    } else {
        s
    }
}

/// A value in engineering notation with its unit and no break inside: a length with
/// the SI prefix that puts it in [1, 1000) (`415.8 nm`, `1.271 µm`), any other unit
/// as a mantissa times a power of ten that is a multiple of 3 (`498.6×10⁻⁶`,
/// `−312.5×10⁻³`, `12.28×10³ µm²`); zero as `0`. The space before the unit is a
/// no-break space. Four significant figures, the budget's precision; the full figures
/// are in the JSON.
pub fn eng(v: f64, unit: &str) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    let u = unit_text(unit);
    let with = |n: String, u: &str| {
        if u.is_empty() {
            n
        } else {
            format!("{n}\u{a0}{u}")
        }
    };
    if v == 0.0 {
        return with("0".into(), &u);
    }
    // The power of ten, a multiple of 3; rounding to four figures can carry into the
    // next one (999.96 is 1.000×10³, not 1000.0).
    let mut e = ((v.abs().log10() / 3.0).floor() as i32) * 3;
    if mantissa(v / 10f64.powi(e))
        .trim_start_matches('−')
        .starts_with("1000")
    {
        e += 3;
    }
    let m = v / 10f64.powi(e);
    if unit == "um" {
        let prefix = match e {
            -6 => Some("pm"),
            -3 => Some("nm"),
            0 => Some("µm"),
            3 => Some("mm"),
            _ => None,
        };
        if let Some(p) = prefix {
            return with(mantissa(m), p);
        }
    }
    let n = if e == 0 {
        mantissa(m)
    } else {
        format!("{}×10{}", mantissa(m), superscript(e))
    };
    with(n, &u)
}

/// The budgets of named measurands of a run.
fn named(u: &RunUncertainty) -> Vec<(&'static str, &Budget)> {
    [
        ("reduction ratio", u.ratio.as_ref()),
        ("input stroke", u.stroke_um.input.as_ref()),
        ("output stroke", u.stroke_um.output.as_ref()),
    ]
    .into_iter()
    .filter_map(|(n, b)| Some((n, b?)))
    .collect()
}

/// How much of a budget the text report shows: its result line (u_c, ν_eff, k, U),
/// or every row too (`replay --budget full`).
pub use crate::render::Detail;

/// A run's budgets as text (after its strokes line).
pub fn text(s: &mut String, run: &RunReport, detail: Detail) {
    let Some(u) = &run.uncertainty else { return };
    let _ = writeln!(
        s,
        "Uncertainty budget (GUM; instruments: {}){}",
        u.inputs.instruments,
        if detail == Detail::Full {
            ""
        } else {
            "; its rows with --budget full"
        }
    );
    for (name, b) in named(u) {
        let _ = writeln!(s, "  {}", summary(name, b));
        if detail == Detail::Summary {
            continue;
        }
        let _ = writeln!(
            s,
            "    {:<5}{:<12}{:>14}{:>8}{:>14}{:>12}{:>14}{:>8}  quantity",
            "type", "dist", "value", "divisor", "u", "c", "u_i(y)", "ν"
        );
        for r in &b.rows {
            let _ = writeln!(
                s,
                "    {:<5}{:<12}{:>14}{:>8.4}{:>14}{:>12}{:>14}{:>8}  {}",
                kind(r.kind),
                dist(r),
                eng(r.value, &r.unit),
                r.divisor,
                eng(r.standard_uncertainty, &r.unit),
                eng(r.sensitivity, "1"),
                eng(r.contribution, &b.unit),
                dof(r.dof),
                r.quantity
            );
        }
    }
    for n in &u.notes {
        let _ = writeln!(s, "  note: {n}");
    }
}

/// A run's budgets as Markdown tables.
pub fn markdown(s: &mut String, run: &RunReport) {
    let Some(u) = &run.uncertainty else { return };
    let _ = writeln!(
        s,
        "\n**Uncertainty budget** (GUM; instrument figures of `{}`).\n",
        u.inputs.instruments
    );
    for (name, b) in named(u) {
        let _ = writeln!(s, "{}.\n", summary(name, b));
        markdown_rows(s, b);
        s.push('\n');
    }
    for n in &u.notes {
        let _ = writeln!(s, "- {n}");
    }
}

fn markdown_rows(s: &mut String, b: &Budget) {
    let _ = writeln!(
        s,
        "| Quantity | Type | Distribution | Value | Divisor | u | c | u_i(y) | ν |"
    );
    let _ = writeln!(s, "|---|---|---|---:|---:|---:|---:|---:|---:|");
    for r in &b.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.4} | {} | {} | {} | {} |",
            r.quantity.replace('|', "\\|"),
            kind(r.kind),
            dist(r),
            eng(r.value, &r.unit),
            r.divisor,
            eng(r.standard_uncertainty, &r.unit),
            eng(r.sensitivity, "1"),
            eng(r.contribution, &b.unit),
            dof(r.dof)
        );
    }
}

/// The workspace budget's line (text).
pub fn workspace_text(s: &mut String, report: &Report) {
    if let Some(b) = &report.workspace_uncertainty {
        let _ = writeln!(s, "  {}", summary("workspace area", b));
    }
}

/// The workspace budget (Markdown).
pub fn workspace_markdown(s: &mut String, report: &Report) {
    if let Some(b) = &report.workspace_uncertainty {
        let _ = writeln!(s, "\n{}.\n", summary("Workspace area", b));
        markdown_rows(s, b);
    }
}

#[cfg(test)]
mod tests {
    use super::{dof, eng};

    /// Engineering notation: lengths with an SI prefix, other units as a power of ten
    /// that is a multiple of 3 in superscript, four figures, a true minus sign, and a
    /// no-break space before the unit: nothing inside a number a line can break at.
    #[test]
    fn budget_figures_read_in_engineering_notation() {
        let nb = |s: &str| s.replace(' ', "\u{a0}");
        for (v, unit, want) in [
            (4.158e-1, "um", "415.8 nm"),
            (1.271, "um", "1.271 µm"),
            (2.492, "um", "2.492 µm"),
            (349.99, "um", "350.0 µm"),
            (1234.6, "um", "1.235 mm"),
            (3.1e-7, "um", "310.0×10⁻⁹ µm"),
            (3.1e-6, "um", "3.100 pm"),
            (4.986e-4, "1", "498.6×10⁻⁶"),
            (-3.1247e-1, "1", "−312.5×10⁻³"),
            (-2.8572e-3, "1", "−2.857×10⁻³"),
            (1.0, "1", "1.000"),
            (-349.99, "1", "−350.0"),
            (0.0, "um", "0 µm"),
            (0.0, "1", "0"),
            (78.6, "um2", "78.60 µm²"),
            (12276.86, "um2", "12.28×10³ µm²"),
            (999.96, "1", "1.000×10³"),
            (-0.00004, "1", "−40.00×10⁻⁶"),
            (f64::NAN, "1", "-"),
        ] {
            assert_eq!(eng(v, unit), nb(want), "{v} {unit}");
        }
    }

    /// Degrees of freedom as printed: one decimal up to a million, then `>1e6`; none
    /// (type B only) or infinite, `inf`. The Welch–Satterthwaite quotient of a long run
    /// printed 11557464492649893888.0.
    #[test]
    fn degrees_of_freedom_read_as_a_person_reads_them() {
        assert_eq!(dof(Some(4.0)), "4.0");
        assert_eq!(dof(Some(999_999.94)), "999999.9");
        assert_eq!(dof(Some(1e6)), ">1e6");
        assert_eq!(dof(Some(11_557_464_492_649_893_888.0)), ">1e6");
        assert_eq!(dof(Some(f64::INFINITY)), "inf");
        assert_eq!(dof(None), "inf");
    }
}
