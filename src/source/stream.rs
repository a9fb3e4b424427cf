//! A producer's stream as a live source: format-v1 frames an external acquisition
//! process streams into a stream session ([`Stream`]).
//!
//! [`Stream::spawn`] starts a decoder thread that reads the producer's bytes (handed
//! over as [`Chunk`]s through a bounded channel, see [`Inlet`]) with the very
//! [`FrameReader`] that reads recordings, so a stream is validated exactly as a file is
//! (session header first, schemas, `first_sample` continuity, rates). Every channel
//! between the producer and the aligner is bounded and blocking: a producer faster than
//! the pipeline is slowed down (the daemon stops reading its body, TCP does the rest),
//! never dropped.

use super::live::{Control, Ending, LiveSource, Step};
use crate::format::{FormatError, FrameReader, TopicKind};
use crate::model::{Frame, Session};
use std::io::Read;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A stream session that no producer attached to within this long, s, ends
/// `interrupted` (so a session created and forgotten does not hold a slot of
/// `max_sessions`); once attached, the connection's own idle timeout
/// (`daemon::stream::IDLE_S`, the same figure) bounds a silent producer.
pub const ATTACH_S: f64 = 30.0;

/// Byte chunks of the producer's body waiting for the decoder; with frames decoded
/// ahead ([`FRAMES_AHEAD`]), this bounds what the daemon holds for one producer.
pub const CHUNKS_AHEAD: usize = 16;
/// Frames decoded ahead of the session's thread.
pub const FRAMES_AHEAD: usize = 64;

/// What the connection hands the decoder.
#[derive(Debug)]
pub enum Chunk {
    /// Bytes of the producer's MCAP stream.
    Data(Vec<u8>),
    /// The body ended normally (the stream should have ended with its footer).
    End,
    /// The connection broke or went quiet; the sentence says how.
    Cut(String),
}

/// The producer's way in: the sending side of a stream session's chunk channel, taken
/// by the first producer that attaches ([`Inlet::attach`]): one producer per session.
pub struct Inlet {
    tx: Mutex<Option<flume::Sender<Chunk>>>,
    stopped: flume::Receiver<()>,
    attached: Arc<AtomicBool>,
}

/// What an attached producer's connection holds.
pub struct Producer {
    /// Where its bytes go.
    pub chunks: flume::Sender<Chunk>,
    /// Disconnected once the session stops: the connection then stops reading the
    /// body and sends [`Chunk::Cut`], so that the decoder, which reads every chunk
    /// until that one, records every byte the connection took.
    pub stopped: flume::Receiver<()>,
}

impl Inlet {
    /// Takes the sender; `None` when a producer already attached.
    pub fn attach(&self) -> Option<Producer> {
        let chunks = crate::sync::lock(&self.tx, "stream tx").take()?;
        self.attached.store(true, Ordering::SeqCst);
        Some(Producer {
            chunks,
            stopped: self.stopped.clone(),
        })
    }
}

/// Why no more bytes come from the producer, where no [`Chunk::Cut`] says so.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
enum NoMoreChunks {
    /// The first bytes did not come within [`ATTACH_S`].
    #[error("no producer attached within {} s", ATTACH_S)]
    NoProducer,
    /// The daemon dropped the sending side (the session is gone).
    #[error("the daemon's end of the stream closed")]
    Closed,
}

/// A `Read` over the chunk channel (blocking: the decoder thread's side).
struct ChunkRead {
    rx: flume::Receiver<Chunk>,
    buf: Vec<u8>,
    at: usize,
    cut: Arc<Mutex<Option<String>>>,
    done: bool,
    /// No byte came yet: the first waits at most [`ATTACH_S`].
    first: bool,
    /// The session stops: what the daemon received is read, then the stream ends here.
    stop: flume::Receiver<()>,
    /// A producer attached: on a stop, its connection's last chunk (its `Cut`) is
    /// waited for, so that no chunk it handed over is left unread.
    attached: Arc<AtomicBool>,
}

impl ChunkRead {
    /// The next chunk: at once while the session stops (what is queued, then the end),
    /// else waiting for the producer (or the stop).
    fn next_chunk(&mut self) -> Result<Chunk, NoMoreChunks> {
        let stopping = || Chunk::Cut("the session was stopped".into());
        if self.stop.is_disconnected() || !self.stop.is_empty() {
            return Ok(self.after_stop().unwrap_or_else(stopping));
        }
        let wait = flume::Selector::new()
            .recv(&self.rx, |r| r.map_err(|_| false))
            .recv(&self.stop, |_| Ok(Chunk::Cut(String::new())));
        let got = if self.first {
            wait.wait_timeout(Duration::from_secs_f64(ATTACH_S))
                .unwrap_or(Err(true))
        } else {
            wait.wait()
        };
        self.first = false;
        match got {
            // The stop came: whatever the connection handed over is still read.
            Ok(Chunk::Cut(why)) if why.is_empty() => Ok(self.after_stop().unwrap_or_else(stopping)),
            Ok(c) => Ok(c),
            Err(true) => Err(NoMoreChunks::NoProducer),
            Err(false) => Err(NoMoreChunks::Closed),
        }
    }
}

impl ChunkRead {
    /// The next chunk once the session stops: with a producer attached, every chunk its
    /// connection sends until it has seen the stop (its `Cut`, or its end); without
    /// one, what is queued. `None`: nothing more.
    fn after_stop(&self) -> Option<Chunk> {
        if self.attached.load(Ordering::SeqCst) {
            self.rx.recv().ok()
        } else {
            self.rx.try_recv().ok()
        }
    }
}

impl Read for ChunkRead {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        while self.at >= self.buf.len() {
            if self.done {
                return Ok(0);
            }
            match self.next_chunk() {
                Ok(Chunk::Data(b)) => {
                    self.buf = b;
                    self.at = 0;
                }
                Ok(Chunk::End) => self.done = true,
                Ok(Chunk::Cut(why)) => {
                    *crate::sync::lock(&self.cut, "stream cut") = Some(why);
                    self.done = true;
                }
                Err(why) => {
                    *crate::sync::lock(&self.cut, "stream cut") = Some(why.to_string());
                    self.done = true;
                }
            }
        }
        let n = out.len().min(self.buf.len() - self.at);
        out[..n].copy_from_slice(&self.buf[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

/// Frames from an external producer. See the module docs.
pub struct Stream {
    frames: flume::Receiver<Step>,
    session: Option<Session>,
    generated: u64,
    /// Dropped to tell the decoder the session stops: it reads what was received, then
    /// ends, and every frame of it still reaches the session ([`Stream::next`]).
    stop: Option<flume::Sender<()>>,
}

/// What a stream's `/session` header must pass before the stream is taken further:
/// [`Refused`] ends the session `failed` once the header is recorded.
pub type Admit = Box<dyn Fn(&Session) -> Result<(), Refused> + Send>;

/// Why a stream's header is refused, as a sentence.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

impl Stream {
    /// A stream source and its inlet; the decoder thread reads from the inlet's chunks,
    /// `name` names the stream in errors (as a file's path does), `admit` judges its
    /// header.
    pub fn spawn(name: String, admit: Admit) -> std::io::Result<(Stream, Inlet)> {
        let (chunk_tx, chunk_rx) = flume::bounded(CHUNKS_AHEAD);
        let (frame_tx, frame_rx) = flume::bounded(FRAMES_AHEAD);
        let (stop_tx, stop_rx) = flume::bounded(1);
        let attached = Arc::new(AtomicBool::new(false));
        std::thread::Builder::new()
            .name("stream-decode".into())
            .spawn({
                let stop_rx = stop_rx.clone();
                let attached = attached.clone();
                move || decode(name, chunk_rx, stop_rx, attached, &admit, &frame_tx)
            })?;
        Ok((
            Stream {
                frames: frame_rx,
                session: None,
                generated: 0,
                stop: Some(stop_tx),
            },
            Inlet {
                tx: Mutex::new(Some(chunk_tx)),
                stopped: stop_rx,
                attached,
            },
        ))
    }
}

/// The decoder thread: the producer's bytes through a [`FrameReader`], each frame (or
/// the end) to the session. Ends when the stream ends or the session stops taking.
fn decode(
    name: String,
    chunks: flume::Receiver<Chunk>,
    stop: flume::Receiver<()>,
    attached: Arc<AtomicBool>,
    admit: &Admit,
    out: &flume::Sender<Step>,
) {
    let cut = Arc::new(Mutex::new(None));
    let reader = FrameReader::new(
        name.clone(),
        ChunkRead {
            rx: chunks,
            buf: Vec::new(),
            at: 0,
            cut: cut.clone(),
            done: false,
            first: true,
            stop,
            attached,
        },
    )
    .live();
    let mut frames = 0u64;
    for item in reader {
        let step = match item {
            Ok(frame) => match producer_topic(&frame) {
                Ok(()) => {
                    frames += 1;
                    if let Frame::Session { session, .. } = &frame {
                        if let Err(why) = admit(session) {
                            // The header is recorded, then the session ends on it.
                            let _ = out.send(Step::Frame(frame));
                            let _ = out.send(Step::End {
                                ending: Ending::Failed,
                                reason: Some(format!("{name}: {why}")),
                            });
                            return;
                        }
                    }
                    Step::Frame(frame)
                }
                Err(e) => Step::End {
                    ending: Ending::Failed,
                    reason: Some(format!("{name}: {e}")),
                },
            },
            Err(e) => ended(
                &name,
                e,
                crate::sync::lock(&cut, "stream cut").take(),
                frames,
            ),
        };
        let end = matches!(step, Step::End { .. });
        if out.send(step).is_err() || end {
            return;
        }
    }
    let _ = out.send(Step::End {
        ending: Ending::Finished,
        reason: None,
    });
}

/// A producer sent a message on a topic the daemon writes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "topic {topic}, log time {}: a producer sends /session, /screw/command and /daq/ai<N> only; {topic} is written by the daemon",
    crate::model::fmt_time_ns(*.log_time)
)]
struct NotAProducerTopic {
    /// The topic.
    topic: String,
    /// The message's log time, ns.
    log_time: u64,
}

/// The topics a producer may send: what the acquisition knows. `/events` and the
/// derived topics are the daemon's own (it writes them from what it computes).
fn producer_topic(frame: &Frame) -> Result<(), NotAProducerTopic> {
    let topic = match frame {
        Frame::Session { .. } | Frame::Block { .. } | Frame::Command { .. } => return Ok(()),
        Frame::Event { .. } => TopicKind::Events.topic(),
        Frame::Derived { topic, .. } => topic.clone(),
    };
    Err(NotAProducerTopic {
        topic,
        log_time: frame.log_time(),
    })
}

/// The end a reader error means: a stream cut short (truncated, the connection gone)
/// is `Interrupted`, anything else the stream got wrong is `Failed`, with the reader's
/// own sentence (file, topic, field, log time).
fn ended(name: &str, e: FormatError, cut: Option<String>, frames: u64) -> Step {
    let truncated = matches!(e, FormatError::Truncated { .. } | FormatError::Empty { .. });
    // Cut before the magic was whole: as truncated (the producer never really came).
    let short = matches!(e, FormatError::NotMcap { .. });
    match cut {
        Some(why) if truncated || short => Step::End {
            ending: Ending::Interrupted,
            reason: Some(format!(
                "{name}: the producer's stream ended before its end after {frames} messages ({why}); everything received before was recorded"
            )),
        },
        None if truncated => Step::End {
            ending: Ending::Interrupted,
            reason: Some(format!(
                "{name}: the producer closed its stream without the MCAP footer after {frames} messages; everything received before was recorded ({e})"
            )),
        },
        _ => Step::End {
            ending: Ending::Failed,
            reason: Some(e.to_string()),
        },
    }
}

impl LiveSource for Stream {
    fn next(&mut self, control: &flume::Receiver<Control>) -> Step {
        #[allow(clippy::large_enum_variant)] // as `Step`
        enum Got {
            Step(Step),
            Stop,
            Ignored,
            DecoderGone,
        }
        if self.stop.is_none() {
            return self.drain();
        }
        loop {
            let got = flume::Selector::new()
                .recv(&self.frames, |r| r.map_or(Got::DecoderGone, Got::Step))
                .recv(control, |r| match r {
                    Ok(Control::Stop) | Err(_) => Got::Stop,
                    // The daemon refuses commands for a stream session before they get
                    // here; one that does is dropped (its poster hears "ended").
                    Ok(Control::Command { .. }) => Got::Ignored,
                })
                .wait();
            let step = match got {
                Got::Step(s) => s,
                Got::Stop => return self.drain(),
                Got::Ignored => continue,
                // The decoder always sends its end before it goes: say so if it did not.
                Got::DecoderGone => Step::End {
                    ending: Ending::Failed,
                    reason: Some("the stream's decoder stopped without an end".into()),
                },
            };
            if let Step::Frame(f) = &step {
                self.note(f);
            }
            return step;
        }
    }

    fn session(&self) -> Option<&Session> {
        self.session.as_ref()
    }

    fn generated(&self) -> u64 {
        self.generated
    }
}

impl Stream {
    /// The stop: the decoder is told, reads what the daemon had received and ends; until
    /// then its frames go on to the session (each [`LiveSource::next`] returns one), and
    /// the stop is the last step. A stream whose footer had come ends `finished`, one that
    /// broke the format `failed`, as they would have without the stop.
    fn drain(&mut self) -> Step {
        self.stop = None;
        match self.frames.recv() {
            Ok(Step::Frame(f)) => {
                self.note(&f);
                Step::Frame(f)
            }
            Ok(Step::End {
                ending: Ending::Interrupted,
                ..
            })
            | Ok(Step::Stop)
            | Err(_) => Step::Stop,
            Ok(end) => end,
        }
    }

    fn note(&mut self, frame: &Frame) {
        match frame {
            Frame::Session { session, .. } => self.session = Some(session.clone()),
            Frame::Block { block, .. } => {
                let end = block.first_sample + block.counts.len() as u64;
                self.generated = self.generated.max(end);
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Admits every header.
    fn any() -> Admit {
        Box::new(|_| Ok(()))
    }

    /// The last step the decoder sends for `chunks`.
    fn end_of(chunks: Vec<Chunk>) -> Step {
        // Bounded as everywhere; a test sends a handful.
        let (tx, rx) = flume::bounded(16);
        for c in chunks {
            tx.send(c).unwrap();
        }
        let (out, steps) = flume::bounded(16);
        let (_stop, stop_rx) = flume::bounded(1);
        decode("s".into(), rx, stop_rx, Arc::default(), &any(), &out);
        steps.try_iter().last().unwrap()
    }

    /// A stop while the producer is still connected and quiet: what was queued is read
    /// to its end (every frame comes out), then the stream ends as cut by the stop.
    #[test]
    fn a_stop_reads_what_was_received_then_ends() {
        let (tx, rx) = flume::bounded(16);
        tx.send(Chunk::Data(b"\x89MCAP0\r\n".to_vec())).unwrap();
        let (stop_tx, stop_rx) = flume::bounded::<()>(1);
        let (out, steps) = flume::bounded(16);
        let t = std::thread::spawn(move || {
            decode("s".into(), rx, stop_rx, Arc::default(), &any(), &out)
        });
        // The producer stays connected (tx alive) and sends nothing more: only the stop
        // can end the read.
        std::thread::sleep(Duration::from_millis(100));
        drop(stop_tx);
        t.join().unwrap();
        let last = steps.try_iter().last().unwrap();
        let Step::End { ending, reason } = last else {
            panic!("{last:?}")
        };
        assert_eq!(ending, Ending::Interrupted, "{reason:?}");
        assert!(reason.unwrap().contains("the session was stopped"));
        drop(tx);
    }

    /// A stop while an attached producer's connection is still handing over bytes: the
    /// decoder reads every chunk until the connection's own `Cut`, so each frame of
    /// the bytes it took is recorded, those sent after the stop was given included.
    #[test]
    fn a_stop_reads_every_chunk_the_connection_took() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("recordings/paper-resolution-x.mcap");
        let bytes = std::fs::read(&path).unwrap();
        let want = FrameReader::open(&path)
            .unwrap()
            .filter(Result::is_ok)
            .count();
        let (tx, rx) = flume::bounded(16);
        let (stop_tx, stop_rx) = flume::bounded::<()>(1);
        // Room for every frame of the file and its end: the decoder never waits here.
        let (out, steps) = flume::bounded(want + 16);
        let attached = Arc::new(AtomicBool::new(true));
        let t = std::thread::spawn(move || decode("s".into(), rx, stop_rx, attached, &any(), &out));
        let (a, b) = bytes.split_at(bytes.len() / 2);
        tx.send(Chunk::Data(a.to_vec())).unwrap();
        drop(stop_tx);
        std::thread::sleep(Duration::from_millis(100));
        assert!(
            !t.is_finished(),
            "the decoder ended before the connection's last chunk"
        );
        for c in b.chunks(4096) {
            tx.send(Chunk::Data(c.to_vec())).unwrap();
        }
        let _ = tx.send(Chunk::Cut("the session was stopped".into()));
        t.join().unwrap();
        let frames = steps
            .try_iter()
            .filter(|s| matches!(s, Step::Frame(_)))
            .count();
        assert_eq!(
            frames, want,
            "frames of the bytes taken were not all decoded"
        );
    }

    #[test]
    fn a_stream_cut_before_any_byte_is_interrupted() {
        let step = end_of(vec![Chunk::Cut("gone".into())]);
        assert!(
            matches!(
                step,
                Step::End {
                    ending: Ending::Interrupted,
                    ..
                }
            ),
            "{step:?}"
        );
    }

    #[test]
    fn an_empty_body_is_not_mcap() {
        let step = end_of(vec![Chunk::End]);
        let Step::End { ending, reason } = step else {
            panic!("{step:?}")
        };
        assert_eq!(ending, Ending::Failed);
        assert!(reason.unwrap().contains("not an MCAP file"));
    }

    #[test]
    fn a_body_that_stops_mid_magic_is_interrupted_when_cut_and_failed_when_ended() {
        let cut = end_of(vec![
            Chunk::Data(b"\x89MC".to_vec()),
            Chunk::Cut("gone".into()),
        ]);
        assert!(
            matches!(
                cut,
                Step::End {
                    ending: Ending::Interrupted,
                    ..
                }
            ),
            "{cut:?}"
        );
        let ended = end_of(vec![Chunk::Data(b"\x89MC".to_vec()), Chunk::End]);
        assert!(
            matches!(
                ended,
                Step::End {
                    ending: Ending::Failed,
                    ..
                }
            ),
            "{ended:?}"
        );
    }
}
