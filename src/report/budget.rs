//! The uncertainty budget of a report: its assembly from a run's captured points
//! ([`run_uncertainty`]: where the readings sat in each sensor's range, the run's
//! duration, the embedded `deploy/instruments.toml`) and of the workspace's
//! ([`workspace_uncertainty`]), and its rendering as text and Markdown. The arithmetic
//! is `analysis::uncertainty`'s.

use super::{Report, RunReport};
use crate::align::Captured;
use crate::analysis::instruments::{default_instruments, Instruments};
use crate::analysis::uncertainty::{self, Budget, Kind, RunInputs, RunUncertainty, SensorSpan};
use crate::analysis::RunStats;
use crate::model::{Point, Role, Session};
use std::fmt::Write;

/// The span of one role's absolute readings over the captured points, with its
/// channel's scale and range from the session header.
fn span(session: &Session, captured: &[Captured], role: Role, index: usize) -> Option<SensorSpan> {
    let ch = session.channel_for(role)?;
    let values: Vec<f64> = captured
        .iter()
        .filter_map(|c| c.mean[index])
        .filter(|v| v.is_finite())
        .collect();
    let lo = values.iter().copied().reduce(f64::min)?;
    let hi = values.iter().copied().reduce(f64::max)?;
    (ch.range_um > 0.0).then_some(SensorSpan {
        offset_um: ch.offset_um,
        range_um: ch.range_um,
        lo_um: lo,
        hi_um: hi,
        um_per_volt: ch.um_per_volt,
    })
}

/// The `instruments` source of a budget made with the embedded figures.
pub const EMBEDDED: &str = "deploy/instruments.toml (built in)";

/// The budgets of a run from its captured points, with the embedded instrument figures
/// (`replay --instruments FILE` budgets the report again with [`rebudget`]).
pub fn run_uncertainty(
    session: &Session,
    captured: &[Captured],
    points: &[Point],
    stats: &RunStats,
) -> RunUncertainty {
    let axis = session.axis;
    let out_index = match axis.role() {
        Role::X => 1,
        _ => 2,
    };
    let duration_s = match (captured.first(), captured.last()) {
        (Some(a), Some(b)) => {
            Some(b.window_start_ns.saturating_sub(a.window_start_ns) as f64 * 1e-9)
        }
        _ => None,
    };
    let inputs = RunInputs {
        axis,
        points,
        output: span(session, captured, axis.role(), out_index),
        input: span(session, captured, Role::Input, 0),
        duration_s,
    };
    uncertainty::run_uncertainty(&inputs, stats, &default_instruments(), EMBEDDED)
}

/// Budgets every run of `report` (that has a budget) again with `instruments`, from
/// the inputs its budget recorded, and the workspace with them; `source` names the
/// figures (the file).
pub fn rebudget(report: &mut Report, instruments: &Instruments, source: &str) {
    for run in &mut report.runs {
        let Some(u) = &run.uncertainty else { continue };
        let inputs = RunInputs {
            axis: run.axis,
            points: &run.points,
            output: u.inputs.output,
            input: u.inputs.input,
            duration_s: u.inputs.duration_s,
        };
        let again = uncertainty::run_uncertainty(&inputs, &run.stats, instruments, source);
        run.uncertainty = Some(again);
    }
    report.workspace_uncertainty = workspace_uncertainty(report);
}

/// The workspace area's budget: from the output-stroke budgets of the usable x and y
/// runs whose strokes the workspace took.
pub fn workspace_uncertainty(report: &Report) -> Option<Budget> {
    let w = report.workspace_um?;
    let pick = |axis: crate::model::Axis, stroke: f64| {
        report
            .usable_runs()
            .filter(|r| r.axis == axis && r.stats.stroke_um.output == Some(stroke))
            .find_map(|r| {
                let b = r.uncertainty.as_ref()?.stroke_um.output.as_ref()?;
                Some((r.recording.as_str(), b))
            })
    };
    let x = pick(crate::model::Axis::X, w.x)?;
    let y = pick(crate::model::Axis::Y, w.y)?;
    uncertainty::workspace_budget(x, y)
}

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
    let unit = if b.unit == "1" {
        String::new()
    } else {
        format!(" {}", b.unit.replace("um2", "um^2"))
    };
    format!(
        "{name} {:.6}{unit}: u_c {:.3e}, nu_eff {}, k {:.3}, U {:.3e} (about 95 %: {:.6} to {:.6})",
        b.value,
        b.combined,
        dof(b.effective_dof),
        b.coverage_factor,
        b.expanded,
        b.interval[0],
        b.interval[1]
    )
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

/// A run's budgets as text (after its strokes line).
pub fn text(s: &mut String, run: &RunReport) {
    let Some(u) = &run.uncertainty else { return };
    let _ = writeln!(
        s,
        "Uncertainty budget (GUM; instruments: {})",
        u.inputs.instruments
    );
    for (name, b) in named(u) {
        let _ = writeln!(s, "  {}", summary(name, b));
        let _ = writeln!(
            s,
            "    {:<5}{:<12}{:>11}{:>8}{:>11}{:>12}{:>11}{:>8}  quantity",
            "type", "dist", "value", "divisor", "u", "c", "u_i(y)", "nu"
        );
        for r in &b.rows {
            let _ = writeln!(
                s,
                "    {:<5}{:<12}{:>11.3e}{:>8.4}{:>11.3e}{:>12.4e}{:>11.3e}{:>8}  {} [{}]",
                kind(r.kind),
                dist(r),
                r.value,
                r.divisor,
                r.standard_uncertainty,
                r.sensitivity,
                r.contribution,
                dof(r.dof),
                r.quantity,
                r.unit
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
        let _ = writeln!(
            s,
            "{}.\n",
            summary(name, b)
                .replace("um^2", "µm²")
                .replace(" um", " µm")
        );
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
        "| Quantity | Type | Distribution | Value | Divisor | u | Unit | c | u_i(y) | ν |"
    );
    let _ = writeln!(s, "|---|---|---|---:|---:|---:|---|---:|---:|---:|");
    for r in &b.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3e} | {:.4} | {:.3e} | {} | {:.4e} | {:.3e} | {} |",
            r.quantity.replace('|', "\\|"),
            kind(r.kind),
            dist(r),
            r.value,
            r.divisor,
            r.standard_uncertainty,
            r.unit,
            r.sensitivity,
            r.contribution,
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
        let _ = writeln!(
            s,
            "\n{}.\n",
            summary("Workspace area", b).replace("um^2", "µm²")
        );
        markdown_rows(s, b);
    }
}

#[cfg(test)]
mod tests {
    use super::dof;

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
