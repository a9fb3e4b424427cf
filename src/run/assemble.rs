//! A report of runs assembled: the workspace from the usable runs, the partial runs
//! listed, the workspace's budget, and Table 3 (the stage model against the measured
//! runs). The data types are `report`'s; this is the arithmetic over them.

use crate::analysis;
use crate::model::Axis;
use crate::report::{
    count, PartialRun, PartialRuns, Report, ReportTable3, RunReport, REPORT_FORMAT,
};
use crate::stage::command::ModelReport;
use crate::stage::table3::{table3, Method, Table3Inputs, Table3Values};

/// Assembles a report from runs. Partial runs feed the workspace (and later Table
/// 3) only when `allow_partial`; either way they are listed in `partial`.
pub fn assemble(runs: Vec<RunReport>, warnings: Vec<String>, allow_partial: bool) -> Report {
    let partial_runs: Vec<PartialRun> = runs
        .iter()
        .filter_map(|r| {
            Some(PartialRun {
                recording: r.recording.clone(),
                axis: r.axis,
                why: r.partial_why()?,
            })
        })
        .collect();
    let workspace_um = analysis::workspace(
        runs.iter()
            .filter(|r| allow_partial || !r.is_partial())
            .map(|r| (r.axis, r.stats.stroke_um.output)),
    );
    let mut report = Report {
        format: REPORT_FORMAT.into(),
        runs,
        workspace_um,
        table3: None,
        warnings,
        partial: (!partial_runs.is_empty()).then_some(PartialRuns {
            allowed: allow_partial,
            runs: partial_runs,
        }),
        workspace_uncertainty: None,
    };
    report.workspace_uncertainty = super::budget::workspace_uncertainty(&report);
    report
}

/// Adds Table 3: the model's predictions against the measured runs. The measured
/// row of an axis uses its sweep run with the largest output stroke (output at the
/// maximum input = that stroke; average ratio = its least-squares slope) and, for
/// the output at the minimum input, the mean output step of a resolution run of
/// the same axis when the report has one.
pub fn attach_model(report: &mut Report, model: &ModelReport) {
    let mut notes = Vec::new();
    let measured = |axis: Axis, notes: &mut Vec<String>| -> Option<Table3Values> {
        let sweep = report
            .usable_runs()
            .filter(|r| r.axis == axis && r.resolution.is_none())
            .filter(|r| r.stats.stroke_um.output.is_some() && r.stats.ratio.slope.is_some())
            .max_by(|a, b| {
                a.stats
                    .stroke_um
                    .output
                    .partial_cmp(&b.stats.stroke_um.output)
                    .unwrap_or(std::cmp::Ordering::Equal)
            })?;
        let min = report
            .usable_runs()
            .filter(|r| r.axis == axis)
            .find_map(|r| {
                r.resolution
                    .as_ref()
                    .map(|res| (r, res.output_step_um, res.input_step_um))
            });
        let input = sweep.stats.stroke_um.input.unwrap_or(0.0);
        notes.push(format!(
            "Measured, {axis}-axis: output at maximum input = output stroke of {}{} over {:.1} um of input; average ratio = its least-squares slope{}.",
            sweep.recording,
            if sweep.is_partial() { " (PARTIAL run)" } else { "" },
            input,
            match &min {
                Some((r, _, _)) => format!("; output at minimum input = mean output step of {}", r.recording),
                None => "; no resolution run, so no output at minimum input".to_string(),
            }
        ));
        Some(Table3Values {
            output_at_max_um: sweep.stats.stroke_um.output?,
            output_at_min_um: min.map(|(_, v, _)| v),
            ratio: sweep.stats.ratio.slope?.abs(),
            // The run's own spans: Table 3 compares the model there.
            input_at_max_um: sweep.stats.stroke_um.input,
            input_at_min_um: min.map(|(_, _, i)| i),
        })
    };
    let measured_x = measured(Axis::X, &mut notes);
    let measured_y = measured(Axis::Y, &mut notes);
    let base = &model.table3;
    let find = |m: Method| base.rows.iter().find(|r| r.method == m).map(|r| r.values);
    let analytical = match find(Method::Analytical) {
        Some(v) => v,
        None => return,
    };
    let table = table3(&Table3Inputs {
        analytical,
        fem_x: find(Method::FemX),
        fem_y: find(Method::FemY),
        measured_x,
        measured_y,
    });
    for run in &report.runs {
        let (Some(f), Some(z)) = (
            run.dynamics.natural_frequency_hz,
            run.dynamics.damping_ratio,
        ) else {
            continue;
        };
        let modes = |b: &str| {
            model
                .frequencies
                .iter()
                .find(|m| m.axis == run.axis && m.boundary.name() == b)
                .and_then(|m| m.frequencies_hz.first().copied())
        };
        notes.push(format!(
            "Dynamics of {} ({}-axis): measured {:.1} Hz, damping ratio {:.4} from {}; the model's lowest mode is {} Hz with the input held (as printed) and {} Hz with the input free.",
            run.recording,
            run.axis,
            f,
            z,
            count(run.dynamics.transients, "ring-down"),
            modes("held").map_or("-".into(), |v| format!("{v:.0}")),
            modes("free").map_or("-".into(), |v| format!("{v:.0}")),
        ));
    }
    report.table3 = Some(ReportTable3 {
        boundary: model.static_response.boundary.name().to_string(),
        stage: model.stage_source.clone(),
        table,
        notes,
    });
}
