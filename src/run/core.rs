//! [`RunCore`]: the one path from a recording's frames to its run report (aligner →
//! captured points → what the coverage needs → [`super::analyse`]). Replay, live and
//! stream sessions, recovery, the nightly collector and the coverage bench all feed
//! their frames here, so a run reads the same whichever shell made it: a shell adds
//! only what is its own (reading a file, recording, the live view's events).

use crate::align::{AlignEvent, Aligner, CaptureConfig, Captured, Output, PendingFit};
use crate::analysis::coverage::Observed;
use crate::analysis::RingdownFit;
use crate::model::{EventCode, Frame, Session};
use crate::report::RunReport;

/// What feeding a frame gave, for the shell to pass on.
#[derive(Debug)]
pub enum Fed {
    /// A point was captured: `RunCore::captured()[index]`.
    Point { index: usize },
    /// The ring-down of point `index`, to fit (only with [`RunCore::defer_ringdown`]):
    /// the shell fits it where it likes and gives it back with
    /// [`RunCore::set_ringdown`].
    Ringdown { index: usize, pending: PendingFit },
    /// A warning of the alignment (its message is already among the run's warnings).
    Event(AlignEvent),
}

/// A run being built from its frames.
pub struct RunCore {
    name: String,
    capture: CaptureConfig,
    defer_ringdown: bool,
    session: Option<Session>,
    aligner: Option<Aligner>,
    captured: Vec<Captured>,
    warnings: Vec<String>,
    observed: Observed,
    /// The end of the last sample block, in samples from sample 0 (any channel).
    samples_end: u64,
}

impl RunCore {
    /// A run named `name` (its recording), captured with `capture`.
    pub fn new(name: &str, capture: &CaptureConfig) -> RunCore {
        RunCore {
            name: name.to_string(),
            capture: capture.clone(),
            defer_ringdown: false,
            session: None,
            aligner: None,
            captured: Vec::new(),
            warnings: Vec::new(),
            observed: Observed {
                commands: Some(0),
                ..Observed::default()
            },
            samples_end: 0,
        }
    }

    /// Ring-downs are handed to the shell ([`Fed::Ringdown`]) instead of fitted as
    /// points are captured: a replay fits them on a thread of its own.
    pub fn defer_ringdown(mut self) -> RunCore {
        self.defer_ringdown = true;
        self
    }

    /// A session still running: its report is progress, the verdict comes at the end
    /// ([`RunCore::set_in_progress`] `(false)`).
    pub fn in_progress(mut self) -> RunCore {
        self.observed.in_progress = true;
        self
    }

    /// Feeds one frame. A `/session` header starts the alignment (a second one
    /// starts it again); blocks and commands before any header are counted but align
    /// nothing; a `session_stopped` event says the run was stopped.
    pub fn push(&mut self, frame: &Frame) -> Vec<Fed> {
        match frame {
            Frame::Session { session, .. } => {
                let mut a = Aligner::new(session.clone(), self.capture.clone());
                if self.defer_ringdown {
                    a.defer_ringdown();
                }
                self.aligner = Some(a);
                self.session = Some(session.clone());
                Vec::new()
            }
            Frame::Block {
                log_time, block, ..
            } => {
                let end = block.first_sample + block.counts.len() as u64;
                self.samples_end = self.samples_end.max(end);
                match self.aligner.as_mut() {
                    Some(a) => {
                        let o = a.push_block(*log_time, block);
                        self.take(o)
                    }
                    None => Vec::new(),
                }
            }
            Frame::Command { log_time, command } => {
                self.observed.commands = self.observed.commands.map(|c| c + 1);
                match self.aligner.as_mut() {
                    Some(a) => {
                        let o = a.push_command(*log_time, command.clone());
                        self.take(o)
                    }
                    None => Vec::new(),
                }
            }
            Frame::Event { event, .. } if event.code == EventCode::SessionStopped => {
                self.observed.stopped = Some(event.message.clone());
                Vec::new()
            }
            Frame::Event { .. } | Frame::Derived { .. } => Vec::new(),
        }
    }

    /// Ends the alignment: the points the last command still held.
    pub fn finish_alignment(&mut self) -> Vec<Fed> {
        match self.aligner.take() {
            Some(a) => {
                let o = a.finish();
                self.take(o)
            }
            None => Vec::new(),
        }
    }

    fn take(&mut self, outs: Vec<Output>) -> Vec<Fed> {
        let mut fed = Vec::with_capacity(outs.len());
        for o in outs {
            match o {
                Output::Point(mut p) => {
                    let index = self.captured.len();
                    let pending = p.pending_fit.take();
                    self.captured.push(p);
                    fed.push(Fed::Point { index });
                    if let Some(pending) = pending {
                        fed.push(Fed::Ringdown { index, pending });
                    }
                }
                Output::Event(e) => {
                    self.warnings.push(e.message.clone());
                    fed.push(Fed::Event(e));
                }
            }
        }
        fed
    }

    /// The fit of point `index`'s ring-down (deferred, [`Fed::Ringdown`]).
    pub fn set_ringdown(&mut self, index: usize, fit: Option<RingdownFit>) {
        if let Some(c) = self.captured.get_mut(index) {
            c.ringdown = fit;
        }
    }

    /// The file ends mid-way: the run is what was read, truncated.
    pub fn truncated(&mut self, message: String) {
        self.observed.truncated = Some(message.clone());
        self.warnings.push(message);
    }

    /// The session was stopped before its plan ended (the sentence of its
    /// `session_stopped` event).
    pub fn stopped(&mut self, message: String) {
        self.observed.stopped = Some(message);
    }

    /// A warning of the run, in the order it came.
    pub fn warn(&mut self, message: String) {
        self.warnings.push(message);
    }

    /// False once the session has ended: the report is its verdict.
    pub fn set_in_progress(&mut self, running: bool) {
        self.observed.in_progress = running;
    }

    /// The session header, once read.
    pub fn session(&self) -> Option<&Session> {
        self.session.as_ref()
    }

    /// The aligner, while it runs (the live view asks it what it is doing).
    pub fn aligner(&self) -> Option<&Aligner> {
        self.aligner.as_ref()
    }

    /// The points captured so far, absolute.
    pub fn captured(&self) -> &[Captured] {
        &self.captured
    }

    /// The `/screw/command` messages fed so far.
    pub fn commands(&self) -> u64 {
        self.observed.commands.unwrap_or(0)
    }

    /// What the frames said of the run besides its points, its length in `session`'s
    /// sample time.
    fn observed(&self, session: &Session) -> Observed {
        Observed {
            duration_s: Some(self.samples_end as f64 / session.daq.sample_rate_hz),
            ..self.observed.clone()
        }
    }

    /// The run's report as it stands (`None` before the header).
    pub fn report(&self) -> Option<RunReport> {
        let session = self.session.as_ref()?;
        Some(self.report_with(session, self.warnings.clone()))
    }

    fn report_with(&self, session: &Session, mut warnings: Vec<String>) -> RunReport {
        if self.captured.is_empty() && !self.observed.in_progress {
            warnings.push(format!("{}: no point was captured", self.name));
        }
        super::analyse(
            &self.name,
            session,
            &self.captured,
            warnings,
            &self.observed(session),
        )
    }

    /// The run's report at its end: the alignment finished, `Err(NoSession)` when no
    /// header was read (nothing says what the frames were).
    pub fn into_report(mut self) -> Result<RunReport, NoSession> {
        // A shell that wants the last points' outputs finishes the alignment first;
        // here a deferred ring-down is fitted in place, never dropped.
        for fed in self.finish_alignment() {
            if let Fed::Ringdown { index, pending } = fed {
                self.set_ringdown(index, pending.fit());
            }
        }
        let session = self.session.take().ok_or(NoSession)?;
        let warnings = std::mem::take(&mut self.warnings);
        Ok(self.report_with(&session, warnings))
    }
}

/// The frames held no `/session` header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("no /session message in the recording")]
pub struct NoSession;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Event, Level};
    use crate::source::sim::{SimConfig, Simulation};

    fn frames() -> Vec<Frame> {
        let mut c = SimConfig::preset("paper-x").expect("preset");
        c.daq.sample_rate_hz = 2048.0;
        Simulation::new(c).expect("twin").collect()
    }

    fn run(frames: &[Frame], defer: bool) -> RunReport {
        let mut core = RunCore::new("t", &CaptureConfig::default());
        if defer {
            core = core.defer_ringdown();
        }
        let mut pending = Vec::new();
        for f in frames {
            for fed in core.push(f) {
                if let Fed::Ringdown { index, pending: p } = fed {
                    pending.push((index, p));
                }
            }
        }
        for fed in core.finish_alignment() {
            if let Fed::Ringdown { index, pending: p } = fed {
                pending.push((index, p));
            }
        }
        assert_eq!(
            pending.is_empty(),
            !defer,
            "ring-downs handed over only when deferred"
        );
        for (i, p) in pending {
            core.set_ringdown(i, p.fit());
        }
        core.into_report().expect("a header")
    }

    #[test]
    fn a_deferred_ring_down_fit_gives_the_same_run_as_one_fitted_in_place() {
        let f = frames();
        let inline = run(&f, false);
        let deferred = run(&f, true);
        assert_eq!(inline.points.len(), 32);
        assert!(inline.dynamics.natural_frequency_hz.is_some());
        assert_eq!(
            serde_json::to_string(&inline).unwrap(),
            serde_json::to_string(&deferred).unwrap()
        );
    }

    #[test]
    fn what_the_frames_say_of_the_run_reaches_its_coverage() {
        let f = frames();
        let commands = f
            .iter()
            .filter(|f| matches!(f, Frame::Command { .. }))
            .count();
        // Cut after half the commands, with a stop event: a stopped, partial run.
        let cut = f
            .iter()
            .enumerate()
            .filter(|(_, f)| matches!(f, Frame::Command { .. }))
            .nth(commands / 2)
            .map(|(i, _)| i)
            .unwrap();
        let mut core = RunCore::new("t", &CaptureConfig::default());
        for frame in &f[..cut] {
            core.push(frame);
        }
        assert_eq!(core.commands(), (commands / 2) as u64);
        core.push(&Frame::Event {
            log_time: 0,
            event: Event {
                level: Level::Warn,
                code: EventCode::SessionStopped.as_str().into(),
                message: "stopped on request after 20.0 s".into(),
                channel: None,
            },
        });
        let run = core.into_report().unwrap();
        let c = run.coverage.as_ref().unwrap();
        assert!(!c.complete);
        assert_eq!(c.commands, Some((commands / 2) as u64));
        assert!(run
            .stats
            .warnings
            .iter()
            .any(|w| w.contains("stopped on request after 20.0 s")));
    }

    #[test]
    fn frames_without_a_header_are_no_run_and_a_run_without_points_says_so() {
        let f = frames();
        let mut core = RunCore::new("t", &CaptureConfig::default());
        for frame in f.iter().skip(1) {
            core.push(frame);
        }
        assert_eq!(core.into_report().unwrap_err(), NoSession);
        let mut core = RunCore::new("t", &CaptureConfig::default());
        core.push(&f[0]);
        let run = core.into_report().unwrap();
        assert!(run
            .stats
            .warnings
            .iter()
            .any(|w| w == "t: no point was captured"));
        let mut live = RunCore::new("t", &CaptureConfig::default()).in_progress();
        live.push(&f[0]);
        let progress = live.report().unwrap();
        assert!(
            !progress
                .stats
                .warnings
                .iter()
                .any(|w| w.contains("no point was captured")),
            "progress, no verdict: {:?}",
            progress.stats.warnings
        );
    }
}
