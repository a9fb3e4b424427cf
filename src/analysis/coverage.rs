//! Run completeness ("coverage"): how much of its planned program a run holds, and why
//! it holds less. FUNCTIONAL CORE: pure, from the session header's
//! `program.planned` (when the writer recorded one), what the replay observed
//! ([`Observed`]: a truncated file, a `session_stopped` event, the commands and
//! samples read) and the captured points.
//!
//! A run is **complete** when nothing says it is not: not truncated, not stopped, not
//! recovered after a crash, every recorded command gave a point, and, when the plan
//! is known, every planned command was recorded. An incomplete run keeps its own
//! tables but never feeds the workspace, Table 3's measured rows or the trends unless
//! the user asks (`--allow-partial`).

use crate::model::{PlannedProgram, Point, Session};
use serde::{Deserialize, Serialize};

/// What a replay saw of a recording besides its points.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Observed {
    /// The reader's message when the file ends mid-way (truncated).
    pub truncated: Option<String>,
    /// The message of a `session_stopped` event.
    pub stopped: Option<String>,
    /// `/screw/command` messages read (`None`: not counted, e.g. a live snapshot).
    pub commands: Option<u64>,
    /// Recorded length, s: the end of the last sample block read, in nominal sample
    /// time from sample 0.
    pub duration_s: Option<f64>,
    /// True for a snapshot of a session still running: what it holds is progress,
    /// and the verdict (complete, or short of its plan) comes at its end.
    pub in_progress: bool,
}

/// Why a run is not complete.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShortfallCode {
    /// The file ends mid-way (a crash, a full disk, a copy cut short).
    Truncated,
    /// The session was recovered after the daemon stopped while it ran.
    Interrupted,
    /// The session was stopped before its program ended.
    Stopped,
    /// Recorded commands that gave no point (not settled, a gap, over range).
    DroppedPoints,
    /// Fewer commands were recorded than planned, and the recording does not say why.
    EndedEarly,
    /// Every planned command gave a point, but the commanded inputs span less than
    /// the plan's (an interactive operator's targets short of the plan's range).
    ShortSpan,
}

/// One reason a run is not complete.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shortfall {
    /// Machine-readable reason.
    pub code: ShortfallCode,
    /// One sentence.
    pub message: String,
}

/// `coverage` of a run: measured against planned, and whether it is complete.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// True when nothing says the run holds less than its program.
    pub complete: bool,
    /// The planned program of the session header (`null`: unknown, the recording has
    /// no `program.planned`).
    pub planned: Option<PlannedProgram>,
    /// Screw commands recorded (`null` when not counted).
    pub commands: Option<u64>,
    /// Points captured.
    pub points: u64,
    /// Measured input span: max − min of the points' `input_um`, µm.
    pub input_span_um: Option<f64>,
    /// Recorded length, s (the end of the last sample block, nominal sample time).
    pub duration_s: Option<f64>,
    /// True when the session was recovered after the daemon stopped while it ran.
    #[serde(default)]
    pub recovered: bool,
    /// True for a session still running (a live snapshot): `complete` is false and
    /// `reasons` holds only what is already certain (the verdict comes at its end).
    /// Absent (false) in every report of a finished run.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub in_progress: bool,
    /// Why the run is not complete (empty when it is).
    pub reasons: Vec<Shortfall>,
}

fn one(v: f64) -> String {
    format!("{v:.1}")
}

impl Coverage {
    /// `points of planned points, span of planned span um of input, s of planned s`,
    /// or the measured figures and "planned: unknown".
    pub fn summary(&self) -> String {
        let span = self.input_span_um.map_or("unknown".into(), one);
        let dur = self.duration_s.map_or("unknown".into(), one);
        match &self.planned {
            Some(p) => format!(
                "{} of {} points, {} of {} um of input, {} of {} s planned",
                self.points,
                p.commands,
                span,
                one(p.input_span_um()),
                dur,
                one(p.duration_s)
            ),
            None => format!(
                "{} points, {span} um of input, {dur} s recorded (planned: unknown)",
                self.points
            ),
        }
    }

    /// The reasons, `; `-separated (empty for a complete run).
    pub fn why(&self) -> String {
        self.reasons
            .iter()
            .map(|r| r.message.as_str())
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// One line for a renderer: `complete (summary)`, `in progress (summary)` or
    /// `PARTIAL (summary): why`.
    pub fn describe(&self) -> String {
        if self.complete {
            format!("complete ({})", self.summary())
        } else if self.in_progress && self.reasons.is_empty() {
            format!("in progress ({})", self.summary())
        } else {
            format!("PARTIAL ({}): {}", self.summary(), self.why())
        }
    }

    /// Marks the run as recovered after the daemon stopped while it ran (what
    /// `stagecal serve` does at start to a recording without an end). The recovered
    /// file reads as whole, so the unexplained shortfall becomes this reason.
    pub fn mark_recovered(&mut self) {
        if self.recovered {
            return;
        }
        self.recovered = true;
        self.reasons.retain(|r| r.code != ShortfallCode::EndedEarly);
        let dur = self.duration_s.map_or("unknown".into(), one);
        let message = match &self.planned {
            Some(p) => format!(
                "recovered after the daemon stopped: {} of {} points, {} of {} s planned",
                self.points,
                p.commands,
                dur,
                one(p.duration_s)
            ),
            None => format!(
                "recovered after the daemon stopped: {} points, {dur} s recorded (planned: unknown)",
                self.points
            ),
        };
        self.reasons.insert(
            0,
            Shortfall {
                code: ShortfallCode::Interrupted,
                message,
            },
        );
        self.complete = false;
    }
}

/// The coverage of a run of `session` with `points` (capture order), given what the
/// replay observed.
pub fn assess(session: &Session, observed: &Observed, points: &[Point]) -> Coverage {
    let planned = session.program.as_ref().and_then(|p| p.planned);
    let n = points.len() as u64;
    let inputs = points.iter().map(|p| p.input_um).filter(|v| v.is_finite());
    let input_span_um = match (inputs.clone().reduce(f64::min), inputs.reduce(f64::max)) {
        (Some(lo), Some(hi)) => Some(hi - lo),
        _ => None,
    };
    let mut reasons = Vec::new();
    if let Some(m) = &observed.truncated {
        reasons.push(Shortfall {
            code: ShortfallCode::Truncated,
            message: format!("the file is truncated ({m})"),
        });
    }
    if let Some(m) = &observed.stopped {
        reasons.push(Shortfall {
            code: ShortfallCode::Stopped,
            message: format!("the session was stopped before its program ended ({m})"),
        });
    }
    // While a session runs, its last command may still be settling and the rest of
    // its plan is still to come: neither is a shortfall yet.
    if let Some(c) = observed.commands.filter(|_| !observed.in_progress) {
        if c > n {
            reasons.push(Shortfall {
                code: ShortfallCode::DroppedPoints,
                message: format!("{} of {c} recorded commands gave no point", c - n),
            });
        }
    }
    if let Some(p) = planned.as_ref().filter(|_| !observed.in_progress) {
        let recorded = observed.commands.unwrap_or(n);
        if recorded < p.commands && reasons.is_empty() {
            reasons.push(Shortfall {
                code: ShortfallCode::EndedEarly,
                message: format!(
                    "the recording ends after {recorded} of {} planned commands and does not say why",
                    p.commands
                ),
            });
        }
    }
    if let Some(p) = planned.as_ref().filter(|_| !observed.in_progress) {
        // The commanded inputs are exact (no sensor in them), so the plan's span is met
        // to rounding when the run went where it was meant to.
        let commanded = points
            .iter()
            .map(|p| p.commanded_input_um)
            .filter(|v| v.is_finite());
        let span = match (
            commanded.clone().reduce(f64::min),
            commanded.reduce(f64::max),
        ) {
            (Some(lo), Some(hi)) => hi - lo,
            _ => 0.0,
        };
        let want = p.input_span_um();
        if reasons.is_empty() && span < want * (1.0 - 1e-6) - 1e-9 {
            reasons.push(Shortfall {
                code: ShortfallCode::ShortSpan,
                message: format!(
                    "its commands span {} of the planned {} um of input",
                    one(span),
                    one(want)
                ),
            });
        }
    }
    Coverage {
        complete: reasons.is_empty() && !observed.in_progress,
        planned,
        commands: observed.commands,
        points: n,
        input_span_um,
        duration_s: observed.duration_s,
        recovered: false,
        in_progress: observed.in_progress,
        reasons,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Direction, RoleSd};

    fn session(planned: Option<PlannedProgram>) -> Session {
        let mut s: Session =
            serde_json::from_str(include_str!("../../tests/data/session_example.json")).unwrap();
        if let Some(p) = s.program.as_mut() {
            p.planned = planned;
        }
        s
    }

    fn points(inputs: &[f64]) -> Vec<Point> {
        inputs
            .iter()
            .enumerate()
            .map(|(i, &u)| Point {
                command_id: i as u64,
                direction: Direction::Up,
                cycle: 0,
                commanded_input_um: u,
                input_um: u,
                x_um: Some(0.31 * u),
                y_um: Some(0.0),
                z_um: Some(0.0),
                samples: 3072,
                settle_s: 0.2,
                noise_sd_um: Some(RoleSd::default()),
            })
            .collect()
    }

    /// 32 planned commands 0 … 350 µm (step 350/31 = 11.290 µm), 45 s planned.
    const PAPER: PlannedProgram = PlannedProgram {
        commands: 32,
        input_from_um: 0.0,
        input_to_um: 350.0,
        duration_s: 45.0,
    };

    #[test]
    fn truncated_run_by_hand() {
        // A file cut after 8 commands; 7 gave points at 0, 11.29, …, 6·11.29 µm
        // (the 8th lost its window), the last block read ends at 12.1 s.
        // By hand: points 7 of 32; span = 6 · 350/31 = 67.741935… → "67.7 of 350.0 um";
        // commands 8 > points 7 → "1 of 8 recorded commands gave no point";
        // duration "12.1 of 45.0 s planned".
        let step = 350.0 / 31.0;
        let pts = points(&(0..7).map(|i| i as f64 * step).collect::<Vec<_>>());
        let obs = Observed {
            truncated: Some("truncated recording up to log time T".into()),
            stopped: None,
            commands: Some(8),
            duration_s: Some(12.1),
            in_progress: false,
        };
        let c = assess(&session(Some(PAPER)), &obs, &pts);
        assert!(!c.complete);
        assert_eq!(c.points, 7);
        assert!((c.input_span_um.unwrap() - 67.741_935_483_870_97).abs() < 1e-9);
        assert_eq!(
            c.reasons.iter().map(|r| r.code).collect::<Vec<_>>(),
            [ShortfallCode::Truncated, ShortfallCode::DroppedPoints]
        );
        assert_eq!(
            c.summary(),
            "7 of 32 points, 67.7 of 350.0 um of input, 12.1 of 45.0 s planned"
        );
        assert_eq!(
            c.why(),
            "the file is truncated (truncated recording up to log time T); \
             1 of 8 recorded commands gave no point"
        );
        assert!(c.describe().starts_with("PARTIAL (7 of 32 points"));
    }

    #[test]
    fn whole_run_is_complete_and_unknown_plan_says_so() {
        let step = 350.0 / 31.0;
        let pts = points(&(0..32).map(|i| i as f64 * step).collect::<Vec<_>>());
        let obs = Observed {
            commands: Some(32),
            duration_s: Some(45.0),
            ..Observed::default()
        };
        let c = assess(&session(Some(PAPER)), &obs, &pts);
        assert!(c.complete, "{c:?}");
        assert_eq!(
            c.describe(),
            "complete (32 of 32 points, 350.0 of 350.0 um of input, 45.0 of 45.0 s planned)"
        );
        // No plan in the header: complete unless something says otherwise.
        let c = assess(&session(None), &obs, &pts[..3]);
        assert_eq!(c.reasons.len(), 1, "{c:?}"); // 29 recorded commands gave no point
        let obs3 = Observed {
            commands: Some(3),
            ..obs.clone()
        };
        let c = assess(&session(None), &obs3, &pts[..3]);
        assert!(c.complete);
        assert_eq!(
            c.summary(),
            "3 points, 22.6 um of input, 45.0 s recorded (planned: unknown)"
        );
    }

    #[test]
    fn the_input_span_is_max_minus_min_wherever_the_run_starts() {
        // Inputs 20, 50, 30 µm (a run that does not start at 0, not in order) and one
        // unreadable input: span = 50 − 20 = 30 µm, the NaN left out.
        let pts = points(&[20.0, 50.0, f64::NAN, 30.0]);
        let c = assess(&session(None), &Observed::default(), &pts);
        assert_eq!(c.input_span_um, Some(30.0));
        assert_eq!(c.points, 4);
        // No finite input at all: the span is unknown, not 0.
        let c = assess(&session(None), &Observed::default(), &points(&[f64::NAN]));
        assert_eq!(c.input_span_um, None);
    }

    #[test]
    fn stopped_ended_early_and_recovered() {
        let pts = points(&[0.0, 11.29, 22.58]);
        let stop = Observed {
            stopped: Some("stop requested".into()),
            commands: Some(3),
            duration_s: Some(12.1),
            ..Observed::default()
        };
        let c = assess(&session(Some(PAPER)), &stop, &pts);
        assert_eq!(c.reasons[0].code, ShortfallCode::Stopped);
        assert_eq!(c.reasons.len(), 1);
        // A whole file with fewer commands than planned and no stop event.
        let quiet = Observed {
            stopped: None,
            ..stop
        };
        let mut c = assess(&session(Some(PAPER)), &quiet, &pts);
        assert_eq!(c.reasons[0].code, ShortfallCode::EndedEarly);
        assert!(!c.complete);
        c.mark_recovered();
        c.mark_recovered(); // once only
        assert!(c.recovered && !c.complete);
        assert_eq!(c.reasons.len(), 1);
        assert_eq!(
            c.reasons[0].message,
            "recovered after the daemon stopped: 3 of 32 points, 12.1 of 45.0 s planned"
        );
        // Recovered without a plan: still partial, with what is known.
        let mut c = assess(&session(None), &quiet, &pts);
        assert!(c.complete);
        c.mark_recovered();
        assert!(!c.complete);
        assert_eq!(
            c.why(),
            "recovered after the daemon stopped: 3 points, 12.1 s recorded (planned: unknown)"
        );
    }

    #[test]
    fn an_unknown_span_or_length_reads_as_unknown() {
        // A run with no points and no sample block: span and length unknown, said in
        // words (not "- um of input").
        let c = Coverage {
            complete: false,
            planned: None,
            commands: None,
            points: 0,
            input_span_um: None,
            duration_s: None,
            recovered: false,
            in_progress: false,
            reasons: Vec::new(),
        };
        assert_eq!(
            c.summary(),
            "0 points, unknown um of input, unknown s recorded (planned: unknown)"
        );
    }

    #[test]
    fn a_running_session_is_progress_not_a_verdict() {
        // 13 of 32 planned commands recorded, 12 points so far (the 13th still
        // settling), 17.0 s of 45.0: mid-run that is progress, no reason is given
        // and the run is neither complete nor partial yet.
        let step = 350.0 / 31.0;
        let pts = points(&(0..12).map(|i| i as f64 * step).collect::<Vec<_>>());
        let running = Observed {
            commands: Some(13),
            duration_s: Some(17.0),
            in_progress: true,
            ..Observed::default()
        };
        let c = assess(&session(Some(PAPER)), &running, &pts);
        assert!(!c.complete);
        assert!(c.in_progress);
        assert!(c.reasons.is_empty(), "{:?}", c.reasons);
        // Span 11 · 350/31 = 124.19…; "in progress", not "PARTIAL".
        assert_eq!(
            c.describe(),
            "in progress (12 of 32 points, 124.2 of 350.0 um of input, 17.0 of 45.0 s planned)"
        );
        // The same holdings once the session has ended are the verdict: short of
        // its plan (13 < 32) and a command without a point.
        let ended = Observed {
            in_progress: false,
            ..running.clone()
        };
        let c = assess(&session(Some(PAPER)), &ended, &pts);
        assert!(!c.complete && !c.in_progress);
        assert_eq!(
            c.reasons.iter().map(|r| r.code).collect::<Vec<_>>(),
            [ShortfallCode::DroppedPoints]
        );
        // What is already certain mid-run (a stop written into the stream) stays.
        let stopped = Observed {
            stopped: Some("stopped on request after 17.0 s".into()),
            ..running
        };
        let c = assess(&session(Some(PAPER)), &stopped, &pts);
        assert_eq!(c.reasons[0].code, ShortfallCode::Stopped);
        assert!(c.describe().starts_with("PARTIAL ("), "{}", c.describe());
    }

    #[test]
    fn in_progress_is_absent_from_a_finished_runs_json() {
        // Report v1 readers of finished runs see the shape they know.
        let done = assess(&session(Some(PAPER)), &Observed::default(), &points(&[0.0]));
        let json = serde_json::to_value(&done).unwrap();
        assert!(json.get("in_progress").is_none(), "{json}");
        let live = assess(
            &session(Some(PAPER)),
            &Observed {
                in_progress: true,
                ..Observed::default()
            },
            &points(&[0.0]),
        );
        assert_eq!(serde_json::to_value(&live).unwrap()["in_progress"], true);
    }

    #[test]
    fn all_commands_over_a_short_span_are_not_the_plan() {
        // 32 commands, all captured, but alternating 55.6 and 58.3 um of commanded
        // input (100° and 105° of a 200 um screw): span 2.78 of the planned 350.0 um.
        let inputs: Vec<f64> = (0..32)
            .map(|i| if i % 2 == 0 { 100.0 } else { 105.0 } / 360.0 * 200.0)
            .collect();
        let done = Observed {
            commands: Some(32),
            ..Observed::default()
        };
        let c = assess(&session(Some(PAPER)), &done, &points(&inputs));
        assert!(!c.complete);
        assert_eq!(c.reasons.len(), 1);
        assert_eq!(c.reasons[0].code, ShortfallCode::ShortSpan);
        // 5/360 · 200 = 2.777… → "2.8"
        assert_eq!(
            c.reasons[0].message,
            "its commands span 2.8 of the planned 350.0 um of input"
        );
        // The plan's own 32 targets over 0 … 350 um: complete.
        let step = 350.0 / 31.0;
        let plan: Vec<f64> = (0..32).map(|i| i as f64 * step).collect();
        let c = assess(&session(Some(PAPER)), &done, &points(&plan));
        assert!(c.complete, "{:?}", c.reasons);
        // Short by one part in a thousand (a target typed a little off): short.
        let mut short = plan.clone();
        short[31] = 349.65;
        let c = assess(&session(Some(PAPER)), &done, &points(&short));
        assert_eq!(c.reasons[0].code, ShortfallCode::ShortSpan);
    }
}
