//! A run's uncertainty budget: assembled from its captured points (where the readings
//! sat in each sensor's range, the run's duration, the embedded
//! `deploy/instruments.toml`), and again with other instrument figures
//! ([`rebudget`]). The arithmetic is `analysis::uncertainty`'s; the rendering
//! `report::budget`'s.

use crate::align::Captured;
use crate::analysis::instruments::{default_instruments, Instruments};
use crate::analysis::uncertainty::{self, Budget, RunInputs, RunUncertainty, SensorSpan};
use crate::analysis::RunStats;
use crate::assets::Assets;
use crate::model::{Point, Role, Session};
use crate::report::{Report, RunReport};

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
        rebudget_run(run, instruments, source);
    }
    report.workspace_uncertainty = workspace_uncertainty(report);
}

/// Budgets one run (that has a budget) again with `instruments`.
fn rebudget_run(run: &mut RunReport, instruments: &Instruments, source: &str) {
    let Some(u) = &run.uncertainty else { return };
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

/// Budgets `run` with the figures of the certificates of the instruments it names
/// (over `base`, from `source`, for what it does not name), and adds a warning for
/// each named instrument the register does not know or whose certificate was past
/// its due date on the run's day: the warning goes wherever the run is reported.
pub fn with_certificates(run: &mut RunReport, assets: &Assets, base: &Instruments, source: &str) {
    let used = run.used();
    let mut warnings = Vec::new();
    for serial in used.serials() {
        if assets.instrument(serial).is_none() {
            warnings.push(format!(
                "instrument {serial} is not in the asset register: its figures are not its certificate's"
            ));
        }
    }
    if let Some(day) = run.end_day() {
        for o in assets.overdue(&used, day) {
            warnings.push(format!("{o}; this run was made until {day}"));
        }
    }
    let figures = assets.figures(&used, base, source);
    if figures.source != source {
        rebudget_run(run, &figures.instruments, &figures.source);
    }
    for w in warnings {
        if !run.stats.warnings.contains(&w) {
            run.stats.warnings.push(w);
        }
    }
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

/// Every run of `report` budgeted with its instruments' certificates over the
/// embedded figures ([`with_certificates`]), and the workspace with them.
pub fn with_register(report: &mut Report, assets: &Assets) {
    let base = default_instruments();
    for run in &mut report.runs {
        with_certificates(run, assets, &base, EMBEDDED);
    }
    report.workspace_uncertainty = workspace_uncertainty(report);
}
