//! The streaming reader: yields typed [`Frame`]s of a recording in log-time order with
//! memory bounded by one chunk plus a small reorder window, whatever the file's length.
//!
//! It checks what the format promises and names what breaks: not an MCAP file; a
//! truncated file (every complete chunk is yielded first, then the error says how far
//! it got); a topic whose schema is missing or wrong; a malformed JSON or protobuf
//! message (topic, field, log time); a block whose `first_sample` goes backwards; no
//! `/session` first. A gap in a channel's samples is not an error: it is recorded in
//! [`FrameReader::gaps`] and the consumer decides (the aligner drops points that touch it).

mod block;
mod decode;
mod errors;
mod indexed;
mod source;

use super::schemas::TopicKind;
use super::FormatError;
use crate::model::Frame;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::io::Read;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Messages held back to restore log-time order when a writer interleaved topics
/// slightly out of order (blocks of several channels that arrived together, a command
/// written after a block that arrived later). 256 messages are about five seconds of
/// five channels in 100 ms blocks, and at most ~10 MiB of decoded samples at
/// 102.4 kS/s (the window is what keeps memory flat, so it is counted in messages, not
/// time); beyond that, disorder is reported as an error.
pub const REORDER_WINDOW: usize = 256;

/// How long a live stream's reader holds a message back to restore log-time order, s
/// of log time: a message is released once one this much newer was read (or the
/// window of [`REORDER_WINDOW`] is full). A producer writes in order, or nearly (blocks of
/// several channels that arrived together); holding more would only delay the live
/// view and what a `kill -9` of the daemon can lose.
pub const STREAM_HOLD_S: f64 = 1.0;

/// How long before its arrival (log time) a block may claim its last sample was taken,
/// s: clocks of host and device disagree by tens of ms; 10 s is a wide margin.
pub const SAMPLES_AHEAD_S: f64 = 10.0;

/// How long after its first sample was taken a block may arrive, s (transfer latency
/// and jitter are milliseconds; a stalled USB read is seconds).
pub const SAMPLES_LATE_S: f64 = 60.0;

/// The fastest sample rate the bounds of [`SAMPLES_AHEAD_S`] believe, Hz: twice the
/// 102.4 kS/s of format v1's device.
pub const MAX_SAMPLE_RATE_HZ: f64 = 204_800.0;

/// Device against host clock, relative: the USB-4432 is specified at tens of ppm.
const CLOCK_TOLERANCE: f64 = 1e-3;

pub use indexed::decode_workers;
use source::mcap_record_name;
pub(crate) use source::{check_record, messages, Malformed, SourceError};
pub use source::{content_limit, mcap_options, record_limit, MAX_RECORD_BYTES, MIN_RECORD_LIMIT};

/// Samples missing in one channel: the next block started later than the previous ended.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Gap {
    /// Analog input index.
    pub channel: u32,
    /// The sample index the previous block implied.
    pub expected: u64,
    /// The block's `first_sample`.
    pub got: u64,
    /// Log time of the block after the gap, ns.
    pub log_time: u64,
}

impl Gap {
    /// Samples lost.
    pub fn missing(&self) -> u64 {
        self.got - self.expected
    }
}

struct Counting<R> {
    inner: R,
    count: Arc<AtomicU64>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

/// Where messages come from: the file's chunk indexes (a file with a summary), or the
/// byte stream in file order (a live or truncated file, any other reader).
enum Inner<R> {
    Stream(Box<source::Source<Counting<source::Framed<R>>>>),
    Indexed(indexed::Indexed),
}

impl<R: Read> Iterator for Inner<R> {
    type Item = Result<mcap::Message<'static>, source::SourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Inner::Stream(s) => s.next(),
            Inner::Indexed(s) => s.next(),
        }
    }
}

struct Pending {
    log_time: u64,
    seq: u64,
    /// A frame, or a message that could not be decoded (reported in order, not fatal).
    frame: Result<Frame, FormatError>,
}

impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        (self.log_time, self.seq) == (o.log_time, o.seq)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.log_time, self.seq).cmp(&(o.log_time, o.seq))
    }
}

/// Per-topic facts gathered while reading (for `info`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TopicStats {
    /// Messages.
    pub messages: u64,
    /// Message encoding.
    pub message_encoding: String,
    /// Schema name.
    pub schema_name: String,
    /// Schema encoding.
    pub schema_encoding: String,
    /// Samples (for `/daq/*`).
    pub samples: u64,
}

/// Reads a recording frame by frame. See the module docs.
///
/// A message that cannot be decoded ([`FormatError::is_message_error`]) is yielded as an
/// `Err` in its log-time place and reading goes on; any other error ends the iteration.
pub struct FrameReader<R: Read> {
    path: String,
    inner: Inner<R>,
    bytes: Arc<AtomicU64>,
    /// The source's length when known (a file), for errors and the record limit.
    len: Option<u64>,
    heap: BinaryHeap<Reverse<Pending>>,
    seq: u64,
    /// Channel ids whose schema was checked: Some(kind) to decode, None to skip.
    checked: HashMap<u16, Option<TopicKind>>,
    next_sample: HashMap<u32, u64>,
    /// Per channel, the log time of its last block; and over all channels, the largest
    /// block end and its log time (how far a gap or a late channel may jump).
    last_block_time: HashMap<u32, u64>,
    frontier: (u64, u64),
    gaps: Vec<Gap>,
    topics: BTreeMap<String, TopicStats>,
    messages: u64,
    last_emitted: Option<u64>,
    last_read: Option<u64>,
    session_seen: bool,
    /// The session's `started_ns` (sample 0) and sample rate, once `/session` is read.
    clock: Option<(u64, f64)>,
    pending_error: Option<FormatError>,
    source_done: bool,
    finished: bool,
    /// A live stream's hold ([`FrameReader::live`]), ns of log time.
    hold_ns: Option<u64>,
    /// The session's axis, once `/session` is read: a command must be for it.
    axis: Option<crate::model::Axis>,
    /// The last command's id: ids increase.
    last_command: Option<u64>,
    /// Why the file's summary section cannot be used, when it is there but damaged
    /// (a CRC, a length): the data are then read in file order, and the run says so.
    summary_damage: Option<String>,
}

impl FrameReader<std::io::BufReader<std::fs::File>> {
    /// Opens a recording file. A file with a valid summary and chunk indexes is read
    /// through them in log-time order (chunks that overlap in time are merged, memory
    /// bounded by the overlap); any other file (live, truncated, unchunked, an index
    /// that cannot be trusted) is read as a stream in file order.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        FrameReader::open_with_workers(path, decode_workers())
    }

    /// [`FrameReader::open`] with `workers` threads (at least one) reading and
    /// decompressing the chunks of an indexed file ahead of the reader; the frames are
    /// the same for any number.
    pub fn open_with_workers(path: impl AsRef<Path>, workers: usize) -> Result<Self, FormatError> {
        let p = path.as_ref();
        let mut r = FrameReader::open_streaming(p)?;
        let summary = match super::summary::read_summary_why(p)? {
            Ok(summary) => Some(summary),
            Err(super::summary::NoSummary::Damaged(why)) => {
                r.summary_damage = Some(why);
                None
            }
            Err(_) => None,
        };
        if let Some(summary) = summary {
            let io = |source| FormatError::Io {
                path: r.path.clone(),
                source,
            };
            let len = r.len.unwrap_or(0);
            let file = std::fs::File::open(p).map_err(io)?;
            let limit = record_limit(Some(len));
            if let Some(plan) =
                indexed::Indexed::plan(file, len, &summary, limit, workers, r.bytes.clone())
                    .map_err(io)?
            {
                r.inner = Inner::Indexed(plan);
            }
        }
        Ok(r)
    }

    /// Opens a recording file and reads it as a byte stream in file order, whether or
    /// not it has a summary (what [`FrameReader::open`] does for a file without one).
    pub fn open_streaming(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        let p = path.as_ref();
        let name = p.display().to_string();
        let io = |source| FormatError::Io {
            path: name.clone(),
            source,
        };
        // A regular file, or a stream (a FIFO such as a shell's `<(…)`, read once, of
        // unknown length); opened without blocking, a directory or socket refused.
        let (file, kind) = crate::datadir::inputs::open_recording(p).map_err(io)?;
        if kind == crate::datadir::inputs::Kind::Stream {
            let buffered = std::io::BufReader::with_capacity(1 << 20, file);
            return Ok(FrameReader::with_len(name, buffered, None));
        }
        let len = file.metadata().map_err(io)?.len();
        Ok(FrameReader::open_streaming_file(name, file, len))
    }

    fn open_streaming_file(name: String, file: std::fs::File, len: u64) -> Self {
        // The buffer never needs to be larger than the file.
        let cap = usize::try_from(len.clamp(1, 1 << 20)).unwrap_or(1 << 20);
        FrameReader::with_len(
            name,
            std::io::BufReader::with_capacity(cap, file),
            Some(len),
        )
    }
}

impl<R: Read> FrameReader<R> {
    /// Reads from any byte source of unknown length; `path` names it in errors.
    /// Records are bounded by [`MAX_RECORD_BYTES`].
    pub fn new(path: impl Into<String>, source: R) -> Self {
        FrameReader::with_len(path, source, None)
    }

    /// Reads from a byte source of `len` bytes (None: unknown); `path` names it in
    /// errors. No record longer than [`record_limit`]`(len)` is buffered: a length field
    /// claiming more is reported as damage, not allocated.
    pub fn with_len(path: impl Into<String>, source: R, len: Option<u64>) -> Self {
        let bytes = Arc::new(AtomicU64::new(0));
        let counting = Counting {
            inner: source::Framed::new(source, record_limit(len)),
            count: bytes.clone(),
        };
        FrameReader {
            path: path.into(),
            inner: Inner::Stream(Box::new(source::Source::new(counting, mcap_options(len)))),
            bytes,
            len,
            heap: BinaryHeap::new(),
            seq: 0,
            checked: HashMap::new(),
            next_sample: HashMap::new(),
            last_block_time: HashMap::new(),
            frontier: (0, 0),
            gaps: Vec::new(),
            topics: BTreeMap::new(),
            messages: 0,
            last_emitted: None,
            last_read: None,
            session_seen: false,
            clock: None,
            pending_error: None,
            source_done: false,
            finished: false,
            hold_ns: None,
            axis: None,
            last_command: None,
            summary_damage: None,
        }
    }

    /// A reader of a live stream: a message is held for reordering only until one
    /// [`STREAM_HOLD_S`] newer in log time was read (as well as at most
    /// [`REORDER_WINDOW`] messages), so what arrived is released within a second of log
    /// time, not after the next 256 messages.
    pub fn live(mut self) -> Self {
        self.hold_ns = Some((STREAM_HOLD_S * 1e9) as u64);
        self
    }

    /// True when the oldest held message may go: a newer one is past the hold.
    fn held_long_enough(&self) -> bool {
        match (self.hold_ns, self.heap.peek(), self.last_read) {
            (Some(hold), Some(Reverse(p)), Some(newest)) => {
                newest.saturating_sub(p.log_time) > hold
            }
            _ => false,
        }
    }

    /// The name used in errors.
    pub fn path(&self) -> &str {
        &self.path
    }
    /// True when the file is read through its chunk indexes (see [`FrameReader::open`]).
    pub fn is_indexed(&self) -> bool {
        matches!(self.inner, Inner::Indexed(_))
    }

    /// Why the file's summary section was not used, when it is there but damaged: what
    /// `stagecal info` calls the file's problem, which a run of it must say too.
    pub fn summary_damage(&self) -> Option<&str> {
        self.summary_damage.as_deref()
    }

    /// Gaps found so far, in log-time order.
    pub fn gaps(&self) -> &[Gap] {
        &self.gaps
    }

    /// Per-topic statistics so far (sorted by topic).
    pub fn topics(&self) -> &BTreeMap<String, TopicStats> {
        &self.topics
    }

    /// Bytes consumed from the source so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    /// Reads messages until one frame can be released from the reorder window.
    fn fill(&mut self) {
        while !self.source_done && self.heap.len() <= REORDER_WINDOW && !self.held_long_enough() {
            match self.inner.next() {
                None => self.source_done = true,
                Some(Err(source::SourceError::Mcap(e))) => {
                    self.pending_error = Some(self.map_mcap_error(e));
                    self.source_done = true;
                }
                Some(Err(source::SourceError::Summary(detail))) => {
                    // Said once: a summary already found damaged at the open is said
                    // by its caller.
                    if self.summary_damage.is_none() {
                        self.pending_error = Some(FormatError::SummaryDamaged {
                            path: self.path.clone(),
                            detail,
                        });
                    }
                    self.source_done = true;
                }
                Some(Err(source::SourceError::Record { opcode, detail })) => {
                    let bytes = self.bytes.load(Ordering::Relaxed);
                    self.pending_error = Some(FormatError::Corrupt {
                        path: self.path.clone(),
                        messages: self.messages,
                        bytes,
                        detail: format!(
                            "a record (opcode {opcode:#04x}{}) read up to byte {bytes}: {detail}",
                            mcap_record_name(opcode)
                        ),
                    });
                    self.source_done = true;
                }
                Some(Ok(msg)) => {
                    self.messages += 1;
                    self.last_read =
                        Some(self.last_read.map_or(msg.log_time, |t| t.max(msg.log_time)));
                    let log_time = msg.log_time;
                    match self.decode(msg) {
                        Ok(Some(frame)) => {
                            self.seq += 1;
                            self.heap.push(Reverse(Pending {
                                log_time: frame.log_time(),
                                seq: self.seq,
                                frame: Ok(frame),
                            }));
                        }
                        Ok(None) => {}
                        // One malformed message: reported in its place, reading goes on.
                        Err(e) if e.is_message_error() => {
                            self.seq += 1;
                            self.heap.push(Reverse(Pending {
                                log_time,
                                seq: self.seq,
                                frame: Err(e),
                            }));
                        }
                        Err(e) => {
                            self.pending_error = Some(e);
                            self.source_done = true;
                        }
                    }
                }
            }
        }
    }

    fn release(&mut self, p: Pending) -> Result<Frame, FormatError> {
        if let Some(last) = self.last_emitted {
            if p.log_time < last {
                return Err(FormatError::Disorder {
                    path: self.path.clone(),
                    log_time: p.log_time,
                    after: last,
                    messages: self.messages,
                    indexed: self.is_indexed(),
                });
            }
        }
        self.last_emitted = Some(p.log_time);
        let frame = p.frame?;
        match &frame {
            Frame::Session { log_time, session } => {
                if self.session_seen {
                    return Err(FormatError::Session {
                        path: self.path.clone(),
                        detail: format!(
                            "a second /session message at log time {}",
                            crate::model::fmt_time_ns(*log_time)
                        ),
                    });
                }
                self.session_seen = true;
                self.clock = Some((session.started_ns, session.daq.sample_rate_hz));
                self.axis = Some(session.axis);
                self.frontier = (0, session.started_ns);
            }
            other if !self.session_seen => {
                let topic = match other {
                    Frame::Block { block, .. } => TopicKind::Daq(block.channel).topic(),
                    Frame::Command { .. } => "/screw/command".into(),
                    Frame::Event { .. } => "/events".into(),
                    Frame::Derived { topic, .. } => topic.clone(),
                    Frame::Session { .. } => unreachable!("handled above"),
                };
                return Err(FormatError::Session {
                    path: self.path.clone(),
                    detail: format!(
                        "no /session message before the first message ({topic} at log time {})",
                        crate::model::fmt_time_ns(other.log_time())
                    ),
                });
            }
            Frame::Command { log_time, command } => {
                let bad = |field: &str, detail: String| FormatError::Protobuf {
                    path: self.path.clone(),
                    topic: "/screw/command".into(),
                    field: field.into(),
                    log_time: *log_time,
                    detail,
                };
                if let Some(axis) = self.axis.filter(|a| *a != command.axis) {
                    return Err(bad(
                        "axis",
                        format!(
                            "command {} (command_id {}) turns the {} screw in a session of the {axis} axis (its /session header): the run's points would mix two axes",
                            command.number(), command.command_id, command.axis
                        ),
                    ));
                }
                if let Some(last) = self.last_command.filter(|l| command.command_id <= *l) {
                    return Err(bad(
                        "command_id",
                        format!(
                            "command_id {} after command_id {last}: ids increase by one per command",
                            command.command_id
                        ),
                    ));
                }
                self.last_command = Some(command.command_id);
            }
            Frame::Block {
                log_time, block, ..
            } => {
                if let Some((_, rate)) = self.clock.filter(|(_, r)| *r != block.sample_rate_hz) {
                    return Err(FormatError::Protobuf {
                        path: self.path.clone(),
                        topic: TopicKind::Daq(block.channel).topic(),
                        field: "sample_rate_hz".into(),
                        log_time: *log_time,
                        detail: format!(
                            "the block says {} S/s, the session header {rate} S/s: one device clock per session",
                            block.sample_rate_hz
                        ),
                    });
                }
                let end = self.check_block_time(*log_time, block)?;
                self.last_block_time.insert(block.channel, *log_time);
                if end > self.frontier.0 {
                    self.frontier = (end, *log_time);
                }
                if let Some(expected) = self.next_sample.insert(block.channel, end) {
                    if block.first_sample < expected {
                        return Err(FormatError::Backwards {
                            path: self.path.clone(),
                            topic: TopicKind::Daq(block.channel).topic(),
                            log_time: *log_time,
                            expected,
                            got: block.first_sample,
                        });
                    }
                    if block.first_sample > expected {
                        self.gaps.push(Gap {
                            channel: block.channel,
                            expected,
                            got: block.first_sample,
                            log_time: *log_time,
                        });
                    }
                }
            }
            _ => {}
        }
        Ok(frame)
    }
}

impl<R: Read> Iterator for FrameReader<R> {
    type Item = Result<Frame, FormatError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        self.fill();
        if let Some(Reverse(p)) = self.heap.pop() {
            let res = self.release(p);
            if res.as_ref().is_err_and(|e| !e.is_message_error()) {
                self.finished = true;
            }
            return Some(res);
        }
        self.finished = true;
        if let Some(e) = self.pending_error.take() {
            return Some(Err(e));
        }
        if self.messages == 0 {
            return Some(Err(FormatError::Empty {
                path: self.path.clone(),
            }));
        }
        if !self.session_seen {
            return Some(Err(FormatError::Session {
                path: self.path.clone(),
                detail: "no /session message in the recording".into(),
            }));
        }
        None
    }
}
