//! One core for every shell: a run's frames become its report here, and a report
//! of runs is finished here, whichever shell asks (replay, live and stream sessions,
//! recovery, the nightly collector, the daemon's routes, the coverage bench).
//!
//! - [`RunCore`]: frames → aligner → captured points → what the coverage needs →
//!   [`analyse`];
//! - [`analyse`]: captured points → the run's report (points relative to the first,
//!   statistics, resolution, ISO 230-2, dynamics, coverage, budget);
//! - [`Finishing`]: runs → the report (workspace, partial runs, Table 3's model rows,
//!   budgets with other instrument figures, the ISO reference);
//! - [`stored`]: the one rule by which a stored run stands for its recording;
//! - [`inputs`]: reading the stage description and the instrument figures.
//!
//! The statistics are `analysis`'s, the model `stage`'s, the rendering `report`'s.

mod assemble;
pub mod budget;
mod core;
mod finish;
pub mod inputs;
pub mod iso;
pub mod stored;

pub use self::core::{Fed, NoSession, RunCore};
pub use assemble::{assemble, attach_model};
pub use finish::{Finishing, FinishingError};

use crate::align::Captured;
use crate::analysis;
use crate::analysis::coverage::{self, Observed};
use crate::model::{Point, Role, RoleSd, Session};
use crate::report::{Identity, InputSource, Origin, RunReport};

/// Turns absolute captured points into a run report (points relative to the first)
/// and analyses it. `warnings` are the alignment's and the reader's, in order;
/// `observed` is what the reader saw besides the points (truncation, a stop event,
/// commands and samples read), for the run's coverage. A partial run whose reason has
/// no warning of its own yet (a stop, an unexplained end) gets one.
pub fn analyse(
    recording: &str,
    session: &Session,
    captured: &[Captured],
    warnings: Vec<String>,
    observed: &Observed,
) -> RunReport {
    let has_input = session.channel_for(Role::Input).is_some();
    let pitch = session.screw.pitch_um;
    let first = captured.first();
    let rel = |p: &Captured, i: usize| -> Option<f64> {
        let f = first?;
        Some(p.mean[i]? - f.mean[i]?)
    };
    let points: Vec<Point> = captured
        .iter()
        .map(|p| {
            let commanded = first.map_or(0.0, |f| {
                p.command.commanded_input_um(pitch) - f.command.commanded_input_um(pitch)
            });
            let input = if has_input {
                rel(p, 0).unwrap_or(f64::NAN)
            } else {
                commanded
            };
            Point {
                command_id: p.command.command_id,
                direction: p.command.direction,
                cycle: p.command.cycle,
                commanded_input_um: commanded,
                input_um: input,
                x_um: rel(p, 1),
                y_um: rel(p, 2),
                z_um: rel(p, 3),
                samples: p.samples,
                settle_s: p.settle_s,
                noise_sd_um: Some(RoleSd {
                    input: p.sd[0],
                    x: p.sd[1],
                    y: p.sd[2],
                    z: p.sd[3],
                }),
            }
        })
        .collect();
    let mut stats = analysis::analyze_run(session.axis, &points);
    let resolution = if analysis::is_resolution_run(&points) {
        match analysis::analyze_resolution(session.axis, &points) {
            Ok(r) => Some(r),
            Err(e) => {
                stats.warnings.push(format!("resolution: {e}"));
                None
            }
        }
    } else {
        None
    };
    let iso230_2 = iso::evaluate(session.axis, &points, &mut stats);
    let fits: Vec<_> = captured.iter().filter_map(|c| c.ringdown).collect();
    let dynamics = analysis::summarize_dynamics(&fits);
    let coverage = coverage::assess(session, observed, &points);
    let uncertainty = budget::run_uncertainty(session, captured, &points, &stats);
    let mut all = warnings;
    all.append(&mut stats.warnings);
    for r in &coverage.reasons {
        use coverage::ShortfallCode as C;
        if matches!(r.code, C::Stopped | C::EndedEarly) {
            all.push(format!("partial run: {}", r.message));
        }
    }
    stats.warnings = all;
    RunReport {
        recording: recording.to_string(),
        session_id: session.session_id.clone(),
        axis: session.axis,
        input_source: if has_input {
            InputSource::Sensor
        } else {
            InputSource::Commanded
        },
        points,
        stats,
        resolution,
        dynamics,
        coverage: Some(coverage),
        uncertainty: Some(uncertainty),
        iso230_2,
        origin: first.map(|f| Origin {
            command_id: f.command.command_id,
            target_deg: f.command.target_deg,
            commanded_input_um: f.command.commanded_input_um(pitch),
            pitch_um: pitch,
        }),
        operator: session.operator.clone(),
        notes: session.notes.clone(),
        identity: Some(Identity::from_session(session)),
    }
}
