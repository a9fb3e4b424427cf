//! A live acquisition session: the frames of a live source ([`crate::source::live`]:
//! the twin paced in real time, or a producer's stream) through the same aligner and
//! analysis as replay, with the recorder writing format
//! v1 including the derived topics `/calibration/point`, `/stage/preview` and `/events`.
//!
//! Each session runs on its own thread. Channel policies:
//! - **ingest blocks**: the recorder's channel is bounded and `send` waits, so a slow
//!   disk slows the session down instead of losing samples;
//! - **viewers drop**: events for HTTP viewers go through a `tokio::sync::broadcast`
//!   channel of [`EVENT_CAPACITY`]; a viewer that falls behind loses the oldest events
//!   and the loss is counted ([`Shared::viewer_drops`]);
//! - **control** (commands, stop) is a bounded channel of [`CONTROL_CAPACITY`]; a full
//!   one answers "busy" to the poster rather than queueing without bound.
//!
//! A point appears in the live state as soon as the aligner captures it.
//!
//! This file stays a little over 600 lines: the session's state machine (`Run`) and the
//! types its owner sees (`Shared`, `LiveEvent`) change together; the pieces it drives
//! (the source, the aligner, the recorder, the report) are elsewhere.

use crate::align::{Aligner, CaptureConfig};
use crate::format::recorder::FlushHandle;
use crate::format::recorder::RecordMsg;
use crate::format::{FormatError, Recorder, RecorderConfig};
use crate::model::{Event, Frame, Point, Preview, Role, Session};
use crate::report::Report;
use crate::run::{Fed, RunCore};
use crate::source::live::{Control, Ending, LiveSource, Step};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The pace of a live session, times real time: from a tenth to a thousand.
pub const SPEED: (f64, f64) = (0.1, 1000.0);
/// Events buffered per viewer before the oldest are dropped.
pub const EVENT_CAPACITY: usize = 1024;
/// Control messages queued per session.
pub const CONTROL_CAPACITY: usize = 16;

pub use crate::model::SessionState;

impl From<Ending> for SessionState {
    fn from(e: Ending) -> SessionState {
        match e {
            Ending::Finished => SessionState::Finished,
            Ending::Interrupted => SessionState::Interrupted,
            Ending::Failed => SessionState::Failed,
        }
    }
}

/// Settings of one live session.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Record to this file.
    pub record: Option<PathBuf>,
    /// Capture parameters.
    pub capture: CaptureConfig,
    /// Recorder settings.
    pub recorder: RecorderConfig,
}

/// Progress of a session.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Progress {
    /// Points captured.
    pub points: u64,
    /// Points planned (None when the session has no plan: a stream without one).
    pub planned: Option<u64>,
    /// Samples ingested (all channels).
    pub samples: u64,
    /// Samples lost in DAQ gaps.
    pub dropped_samples: u64,
    /// Events dropped for slow viewers.
    pub viewer_drops: u64,
    /// Simulated seconds acquired.
    pub elapsed_s: f64,
    /// The pace achieved so far, times real time (a simulated session: the asked
    /// `speed` unless the machine could not keep up; None for a stream session).
    pub achieved_speed: Option<f64>,
}

/// What a viewer sees.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum LiveEvent {
    /// A captured point.
    Point {
        /// The point (relative to the first).
        point: Point,
    },
    /// Progress, about once a second of data.
    Progress {
        /// The figures.
        progress: Progress,
    },
    /// A warning from the aligner.
    Warning {
        /// The sentence.
        message: String,
    },
    /// The session changed state.
    State {
        /// The new state.
        state: SessionState,
    },
    /// The live trace for viewers (the raw blocks never go to them): means over a
    /// window of data starting at `t_s`, about [`Shared::set_preview_hz`] a second of
    /// wall time (`pipeline::preview`).
    Preview {
        /// Data time of the window's start, s since the session's start.
        t_s: f64,
        /// The window's length, s of data.
        window_s: f64,
        /// The means, µm (a role the session does not have is absent).
        preview: Preview,
        /// The command the aligner has in hand and its phase (`null`: none).
        command: Option<crate::align::Activity>,
        /// The run's first captured point, absolute, µm (absent before it): what the
        /// points and tables are relative to, so that a viewer draws the trace on the
        /// same zero and states the offset.
        #[serde(skip_serializing_if = "Option::is_none")]
        origin_um: Option<Preview>,
    },
}

/// The default pace of [`LiveEvent::Preview`], events a second of wall time.
pub const PREVIEW_HZ: f64 = 20.0;

/// The live state of a session, shared with readers.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    /// State.
    pub state: SessionState,
    /// Progress.
    pub progress: Progress,
    /// The report so far (report v1).
    pub report: Option<Report>,
    /// The error that failed the session.
    pub error: Option<String>,
    /// Bytes written by the recorder (at the end). Its chunk closes are counted live
    /// by its [`FlushHandle`].
    pub recorder_bytes: u64,
    /// The session's `/session` header, once it arrived (the twin's at once, a
    /// producer's when its stream begins): what the session runs, in its own words.
    #[serde(skip)]
    pub header: Option<Arc<Session>>,
}

/// What a session shares with the daemon.
pub struct Shared {
    /// The live state.
    pub snapshot: Mutex<Snapshot>,
    /// Viewer events.
    pub events: tokio::sync::broadcast::Sender<LiveEvent>,
    /// Events dropped for slow viewers (added by the viewers).
    pub viewer_drops: AtomicU64,
    /// Samples ingested (for metrics).
    pub samples: AtomicU64,
    /// Points captured (for metrics).
    pub points: AtomicU64,
    /// An observer of every recorded message (the daemon's Foxglove view), set before
    /// the session starts; see [`crate::pipeline::tap`].
    pub tap: std::sync::OnceLock<Arc<dyn crate::pipeline::tap::Tap>>,
    /// Windows and paces [`LiveEvent::Preview`] (`pipeline::preview`).
    preview: Mutex<crate::pipeline::preview::Pacer>,
}

impl Shared {
    /// A fresh shared state for a running session.
    pub fn new(planned: Option<u64>) -> Arc<Shared> {
        let (events, _) = tokio::sync::broadcast::channel(EVENT_CAPACITY);
        Arc::new(Shared {
            snapshot: Mutex::new(Snapshot {
                state: SessionState::Running,
                progress: Progress {
                    planned,
                    ..Default::default()
                },
                report: None,
                error: None,
                recorder_bytes: 0,
                header: None,
            }),
            events,
            viewer_drops: AtomicU64::new(0),
            samples: AtomicU64::new(0),
            points: AtomicU64::new(0),
            tap: std::sync::OnceLock::new(),
            preview: Mutex::new(crate::pipeline::preview::Pacer::new(PREVIEW_HZ)),
        })
    }

    /// Sets the pace of [`LiveEvent::Preview`], events a second of wall time (the
    /// caller checks its range: `[console] preview_hz`).
    pub fn set_preview_hz(&self, hz: f64) {
        crate::sync::lock(&self.preview, "live preview pacer").set_hz(hz);
    }

    /// The windows of a viewer's trace this block completes (`pipeline::preview`).
    fn preview_windows(
        &self,
        session: &Session,
        block: &crate::model::SampleBlock,
    ) -> Vec<crate::pipeline::preview::Window> {
        let now = std::time::Instant::now();
        crate::sync::lock(&self.preview, "live preview pacer").block(now, session, block)
    }

    /// A copy of the live state.
    pub fn snapshot(&self) -> Snapshot {
        let mut s = crate::sync::lock(&self.snapshot, "live snapshot").clone();
        s.progress.viewer_drops = self.viewer_drops.load(Ordering::Relaxed);
        s
    }

    fn update(&self, f: impl FnOnce(&mut Snapshot)) {
        f(&mut crate::sync::lock(&self.snapshot, "live snapshot"));
    }
}

/// How a session ended.
#[derive(Debug, Clone)]
pub struct LiveResult {
    /// Final state.
    pub state: SessionState,
    /// Final report.
    pub report: Option<Report>,
    /// The recording, if any.
    pub recording: Option<PathBuf>,
    /// The error, for a failed session (or why an interrupted one ended).
    pub error: Option<String>,
}

/// Why a live session could not start, or failed. Each variant keeps its cause as its
/// `source()`; the ones that only pass a cause on print it as it is.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The recording could not be created.
    #[error("{0}")]
    Create(#[source] FormatError),
    /// The session's thread could not be started.
    #[error("{0}")]
    Thread(#[source] std::io::Error),
    /// The recorder stopped taking messages: with its own error when it has one (a
    /// write that failed: disk full, a file-size limit).
    #[error("the recording stopped")]
    RecordingStopped(#[source] Option<FormatError>),
    /// A calibration point could not be written as JSON.
    #[error("{0}")]
    Point(#[source] serde_json::Error),
    /// The recording could not be finished (its footer, the last chunk).
    #[error("{0}")]
    Finish(#[source] FormatError),
}

/// A running session: its control channel and thread.
pub struct LiveHandle {
    /// Control messages.
    pub control: flume::Sender<Control>,
    /// Asks the recorder to close its chunk (for a [`Cadence::Driven`] recorder,
    /// this is the flush cadence); `None` without a recording.
    ///
    /// [`Cadence::Driven`]: crate::format::recorder::Cadence::Driven
    pub flush: Option<FlushHandle>,
    /// The session's thread.
    pub thread: std::thread::JoinHandle<LiveResult>,
}

/// Creates the recording (if any) and starts the session on its own thread.
pub fn spawn(
    name: String,
    source: Box<dyn LiveSource>,
    opts: LiveOptions,
    shared: Arc<Shared>,
) -> Result<LiveHandle, LiveError> {
    let (tx, rx) = flume::bounded(CONTROL_CAPACITY);
    let recorder = match &opts.record {
        Some(p) => Some(Recorder::create(p, opts.recorder.clone()).map_err(LiveError::Create)?),
        None => None,
    };
    let flush = recorder.as_ref().and_then(Recorder::flush_handle);
    let thread = std::thread::Builder::new()
        .name(format!("session-{name}"))
        .spawn(move || {
            let res = run(&name, source, recorder, &opts, &shared, &rx);
            let (state, report, error) = match &res {
                Ok((state, report, why)) => (*state, Some(report.clone()), why.clone()),
                Err(e) => (
                    SessionState::Failed,
                    None,
                    Some(crate::outcome::sentence(e)),
                ),
            };
            shared.update(|s| {
                s.state = state;
                if report.is_some() {
                    s.report = report.clone();
                }
                s.error = error.clone();
            });
            let _ = shared.events.send(LiveEvent::State { state });
            LiveResult {
                state,
                report,
                recording: opts.record.clone(),
                error,
            }
        })
        .map_err(LiveError::Thread)?;
    Ok(LiveHandle {
        control: tx,
        flush,
        thread,
    })
}

struct Run<'a> {
    /// The run itself, as a replay of the recording will build it.
    core: RunCore,
    recorder: Option<Recorder>,
    shared: &'a Shared,
    next_sample: Vec<(u32, u64)>,
    preview: Vec<(u32, f64, u64)>,
    last_progress: u64,
}

impl Run<'_> {
    /// Queues a message for the recording. When the recorder has stopped (a write
    /// error: disk full, a file-size limit), the session fails with the recorder's own
    /// reason; the file keeps every chunk closed before it (recoverable).
    fn record(&mut self, msg: RecordMsg) -> Result<(), LiveError> {
        // The tap first (it never blocks): a session without a recording is tapped too.
        if let Some(tap) = self.shared.tap.get() {
            crate::pipeline::tap::offer(tap.as_ref(), &msg);
        }
        let Some(r) = &self.recorder else {
            return Ok(());
        };
        if r.send(msg).is_ok() {
            return Ok(());
        }
        let gone = self.recorder.take().map(Recorder::finish);
        Err(LiveError::RecordingStopped(gone.and_then(Result::err)))
    }

    fn report(&self) -> Option<Report> {
        Some(crate::run::assemble(
            vec![self.core.report()?],
            Vec::new(),
            false,
        ))
    }

    fn outputs(&mut self, fed: Vec<Fed>, now: u64) -> Result<(), LiveError> {
        let mut new_point = false;
        for f in fed {
            match f {
                Fed::Point { .. } => new_point = true,
                // Not deferred in a live run: each point comes with its fit.
                Fed::Ringdown { .. } => {}
                Fed::Event(e) => {
                    let ev = Event {
                        level: e.level,
                        code: e.code.as_str().into(),
                        message: e.message.clone(),
                        channel: e.channel,
                    };
                    self.record(RecordMsg::Event {
                        log_time: e.log_time.max(now),
                        event: ev,
                    })?;
                    let _ = self
                        .shared
                        .events
                        .send(LiveEvent::Warning { message: e.message });
                }
            }
        }
        if new_point {
            let report = self.report();
            if let Some(point) = report
                .as_ref()
                .and_then(|r| r.runs.first())
                .and_then(|r| r.points.last())
                .cloned()
            {
                self.record(RecordMsg::Point {
                    log_time: now,
                    point: serde_json::to_value(&point).map_err(LiveError::Point)?,
                })?;
                self.shared.points.fetch_add(1, Ordering::Relaxed);
                let _ = self.shared.events.send(LiveEvent::Point { point });
            }
            let n = self.core.captured().len() as u64;
            self.shared.update(|s| {
                s.report = report;
                s.progress.points = n;
            });
        }
        Ok(())
    }

    fn frame(&mut self, frame: Frame) -> Result<(), LiveError> {
        match &frame {
            Frame::Session { log_time, session } => {
                self.record(RecordMsg::Session {
                    log_time: *log_time,
                    session: Box::new(session.clone()),
                })?;
                self.core.push(&frame);
                // A producer's header brings its plan: a stream session's progress is
                // "N of M points" from then on, as a program session's is.
                let header = Arc::new(session.clone());
                self.shared.update(|s| {
                    if s.progress.planned.is_none() {
                        s.progress.planned = header
                            .program
                            .as_ref()
                            .and_then(|p| p.planned)
                            .map(|p| p.commands);
                    }
                    s.header = Some(header);
                });
            }
            Frame::Command { log_time, command } => {
                self.record(RecordMsg::Command {
                    log_time: *log_time,
                    command: command.clone(),
                })?;
                let fed = self.core.push(&frame);
                self.outputs(fed, *log_time)?;
            }
            Frame::Block {
                log_time, block, ..
            } => {
                let log_time = *log_time;
                let n = block.counts.len() as u64;
                // Samples lost in transport (DAQ gaps), per channel.
                match self
                    .next_sample
                    .iter_mut()
                    .find(|(c, _)| *c == block.channel)
                {
                    Some((_, next)) => {
                        if block.first_sample > *next {
                            let lost = block.first_sample - *next;
                            self.shared.update(|s| s.progress.dropped_samples += lost);
                        }
                        *next = block.first_sample + n;
                    }
                    None => self
                        .next_sample
                        .push((block.channel, block.first_sample + n)),
                }
                self.preview_block(log_time, block)?;
                let fed = self.core.push(&frame);
                self.outputs(fed, log_time)?;
                self.shared.samples.fetch_add(n, Ordering::Relaxed);
                let Frame::Block {
                    publish_time,
                    block,
                    ..
                } = frame
                else {
                    return Ok(());
                };
                let (samples, elapsed, first_channel) = match self.core.session() {
                    Some(s) => (
                        n,
                        (block.first_sample + n) as f64 / s.daq.sample_rate_hz,
                        s.channels.first().map(|c| c.channel) == Some(block.channel),
                    ),
                    None => (n, 0.0, false),
                };
                self.shared.update(|s| {
                    s.progress.samples += samples;
                    if first_channel {
                        s.progress.elapsed_s = elapsed;
                    }
                });
                if first_channel && elapsed as u64 > self.last_progress {
                    self.last_progress = elapsed as u64;
                    let progress = self.shared.snapshot().progress;
                    let _ = self.shared.events.send(LiveEvent::Progress { progress });
                }
                self.record(RecordMsg::Block {
                    log_time,
                    publish_time,
                    block,
                })?;
            }
            // A producer's own events and derived messages are not a run's input: the
            // session writes its own.
            Frame::Event { .. } | Frame::Derived { .. } => {}
        }
        Ok(())
    }

    /// `/stage/preview`: 10 ms means of each role, written once every channel of a read
    /// has arrived (blocks of one read share their first sample).
    fn preview_block(
        &mut self,
        _log_time: u64,
        block: &crate::model::SampleBlock,
    ) -> Result<(), LiveError> {
        let Some(session) = self.core.session() else {
            return Ok(());
        };
        if self.shared.events.receiver_count() > 0 {
            let command = self.core.aligner().and_then(Aligner::activity);
            let origin_um = self.core.captured().first().map(|c| Preview {
                input_um: c.mean[0],
                x_um: c.mean[1],
                y_um: c.mean[2],
                z_um: c.mean[3],
            });
            for w in self.shared.preview_windows(session, block) {
                let _ = self.shared.events.send(LiveEvent::Preview {
                    t_s: w.t_s,
                    window_s: w.window_s,
                    preview: w.preview,
                    command,
                    origin_um: origin_um.clone(),
                });
            }
        }
        let Some(ch) = session.channel(block.channel) else {
            return Ok(());
        };
        let fs = session.daq.sample_rate_hz;
        let per = ((fs * 0.01).round() as usize).max(1);
        let n = block.counts.len().min(per);
        if n == 0 {
            return Ok(());
        }
        let mean = block.counts[..n]
            .iter()
            .map(|&c| session.scale(ch, c))
            .sum::<f64>()
            / n as f64;
        self.preview
            .retain(|(_, _, first)| *first == block.first_sample);
        self.preview.push((block.channel, mean, block.first_sample));
        if self.preview.len() == session.channels.len() {
            let mut p = Preview::default();
            for (c, m, _) in &self.preview {
                match session.channel(*c).map(|c| c.role) {
                    Some(Role::Input) => p.input_um = Some(*m),
                    Some(Role::X) => p.x_um = Some(*m),
                    Some(Role::Y) => p.y_um = Some(*m),
                    Some(Role::Z) => p.z_um = Some(*m),
                    _ => {}
                }
            }
            self.preview.clear();
            let t = session.nominal_time_ns(block.first_sample);
            self.record(RecordMsg::Preview {
                log_time: t,
                preview: p,
            })?;
        }
        Ok(())
    }
}

/// `message`, and how many accepted commands never ran, when some did not.
fn with_not_carried_out(message: String, n: usize) -> String {
    match n {
        0 => message,
        1 => format!("{message}; 1 accepted command was not carried out (the session stopped before its turn)"),
        n => format!("{message}; {n} accepted commands were not carried out (the session stopped before their turn)"),
    }
}

fn run(
    name: &str,
    mut source: Box<dyn LiveSource>,
    recorder: Option<Recorder>,
    opts: &LiveOptions,
    shared: &Shared,
    control: &flume::Receiver<Control>,
) -> Result<(SessionState, Report, Option<String>), LiveError> {
    let mut run = Run {
        core: RunCore::new(name, &opts.capture).in_progress(),
        recorder,
        shared,
        next_sample: Vec::new(),
        preview: Vec::new(),
        last_progress: 0,
    };
    let mut frames = 0u64;
    let (state, why) = loop {
        match source.next(control) {
            Step::Frame(frame) => {
                run.frame(frame)?;
                frames += 1;
                if frames.is_multiple_of(64) {
                    let pace = source.pace().map(|p| p.achieved);
                    shared.update(|s| s.progress.achieved_speed = pace);
                }
            }
            Step::Stop => break (SessionState::Stopped, None),
            Step::End { ending, reason } => break (ending.into(), reason),
        }
    };
    if let Some(pace) = source.pace() {
        shared.update(|s| s.progress.achieved_speed = Some(pace.achieved));
        // Below 95 % of the asked pace is worth a sentence: the session took longer
        // than asked (no sample was lost for it).
        if pace.achieved < 0.95 * pace.asked {
            let message = format!(
                "{name}: the twin ran at {:.1}x real time, slower than the asked {}x: the machine could not keep up (no sample was lost; the session took longer)",
                pace.achieved, pace.asked
            );
            tracing::warn!("{message}");
        }
    }
    // Drain: everything generated so far is processed (ingest never drops).
    let generated = source.generated();
    let now = |s: &Session| s.nominal_time_ns(generated);
    let last = run.core.finish_alignment();
    run.outputs(last, source.session().map_or(0, now))?;
    let plan = source
        .session()
        .and_then(|s| s.program.as_ref())
        .and_then(|p| p.planned);
    let recorded = run.core.commands();
    let open_ended = source.open_ended();
    // A program stopped before its end (on request, or its stream cut short) is short
    // of its plan; an open-ended (interactive) session ends only by a stop, which is
    // short when fewer commands were recorded than its plan holds. Either way the
    // recording says so, so a replay knows the run is partial. Without a plan there
    // is nothing to be short of.
    let short = match plan {
        None => false,
        Some(p) if open_ended => recorded < p.commands,
        Some(_) => state != SessionState::Finished,
    };
    if let Some(session) = source.session().filter(|_| short) {
        let log_time = now(session);
        let elapsed_s = generated as f64 / session.daq.sample_rate_hz;
        let mut message = match state {
            SessionState::Stopped => format!("stopped on request after {elapsed_s:.1} s"),
            _ => format!("the stream ended after {elapsed_s:.1} s, before the program's end"),
        };
        if let (Some(p), true) = (plan, open_ended) {
            message = format!(
                "{message}, {recorded} of {} planned commands carried out",
                p.commands
            );
        }
        run.core.stopped(message.clone());
        run.record(RecordMsg::Event {
            log_time,
            event: Event {
                level: crate::model::Level::Warn,
                code: crate::model::EventCode::SessionStopped.as_str().into(),
                message,
                channel: None,
            },
        })?;
    }
    if open_ended && source.not_carried_out() > 0 {
        // Commands the operator posted that never ran are in no recording: a warning
        // of its run.
        let n = source.not_carried_out();
        let message = with_not_carried_out(String::from("stopped"), n);
        tracing::warn!("{name}: {message}");
        run.core.warn(message);
    }
    // The verdict: what the recording's replay will say of the whole run.
    run.core.set_in_progress(false);
    let report = run
        .report()
        .unwrap_or_else(|| crate::run::assemble(Vec::new(), Vec::new(), false));
    if let Some(r) = run.recorder.take() {
        let summary = r.finish().map_err(LiveError::Finish)?;
        shared.update(|s| {
            s.recorder_bytes = summary.write.bytes;
        });
    }
    Ok((state, report, why))
}
