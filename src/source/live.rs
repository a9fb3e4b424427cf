//! The one contract of a live source: what a live session's thread
//! (`pipeline::live`) asks of wherever its frames come from, the twin paced in real
//! time ([`super::twin::Twin`]) or format-v1 frames an external acquisition process
//! streams in ([`super::stream::Stream`]). The thread asks its source for the next
//! [`Step`] and runs every frame through the same aligner, recorder and events
//! whatever the source.
//!
//! A source also waits on the session's control channel ([`Control`]) while it waits
//! for its next frame (a stop, an interactive command), so that a session blocked on a
//! quiet producer still stops at once.

use crate::model::{Direction, Frame, ScrewCommand, Session};

/// A control message for a running session.
#[derive(Debug)]
pub enum Control {
    /// Turn the screw (interactive sessions).
    Command {
        /// Target angle, degrees.
        target_deg: f64,
        /// Approach direction.
        direction: Direction,
        /// Where the posted command is answered.
        reply: tokio::sync::oneshot::Sender<ScrewCommand>,
    },
    /// Finalize and stop.
    Stop,
}

/// How a source ended by itself (a stop on request is [`Step::Stop`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Its end: the program ran out, or the stream's footer came.
    Finished,
    /// The producer went away mid-session.
    Interrupted,
    /// The stream broke the format.
    Failed,
}

/// What a source gives the session's thread next.
// A frame is moved once, from the source to the session's thread; boxing it would
// allocate once per block for nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Step {
    /// A frame to process.
    Frame(Frame),
    /// Stop on request (or the daemon dropped the control channel).
    Stop,
    /// The source ended by itself; `reason` says why for an interrupted or failed one.
    End {
        /// How it ended.
        ending: Ending,
        /// Why, for an interrupted or failed source.
        reason: Option<String>,
    },
}

/// The pace of a source that sets its own (the twin), times real time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pace {
    /// What the session asked for.
    pub asked: f64,
    /// What the machine achieved so far.
    pub achieved: f64,
}

/// A live session's source of frames. See the module docs.
pub trait LiveSource: Send {
    /// The next step, waiting on `control` (and answering its commands) meanwhile.
    fn next(&mut self, control: &flume::Receiver<Control>) -> Step;
    /// The session header (a stream's is known once its `/session` came).
    fn session(&self) -> Option<&Session>;
    /// Samples per channel acquired so far.
    fn generated(&self) -> u64;
    /// The asked and achieved pace, for a source that sets its own (the twin); None
    /// for one paced from outside (a stream).
    fn pace(&self) -> Option<Pace> {
        None
    }
    /// Commands this source accepted (an interactive session's posts) whose turn had
    /// not come when it stopped: they are in no recording, so the stop says so.
    fn not_carried_out(&self) -> usize {
        0
    }
    /// True for a source without an end of its own (an interactive session): a stop
    /// is its end, and a shortfall only when fewer commands were recorded than its
    /// plan holds.
    fn open_ended(&self) -> bool {
        false
    }
}
