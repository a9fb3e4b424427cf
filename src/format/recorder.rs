//! The recorder: a [`RecordingWriter`] on its own thread, fed by a bounded channel.
//!
//! Policy: the channel is bounded ([`RecorderConfig::capacity`] messages) and senders
//! *block* when it is full, so a slow disk slows the source down instead of losing
//! samples (ingest never drops). While data is arriving the open chunk is closed (and
//! the file flushed) once per flush interval, so a crash loses at most about that much.
//! Who keeps that cadence is the [`Cadence`]: the thread itself on the wall clock
//! (`acquire`, `simulate`), or the owner through a [`FlushHandle`] (the daemon, whose
//! tokio timer per session drives it, so the cadence follows tokio's clock and is tested
//! on a paused one). [`Recorder::finish`] drains the channel, writes the summary section
//! and reports what was written.

use super::writer::{RecordingWriter, WriteSummary};
use super::FormatError;
use crate::model::{Event, Frame, Preview, SampleBlock, ScrewCommand, Session};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// One message for the recorder.
#[derive(Debug, Clone)]
pub enum RecordMsg {
    /// `/session`.
    Session {
        /// Log time, ns.
        log_time: u64,
        /// Header.
        session: Box<Session>,
    },
    /// `/daq/aiN`.
    Block {
        /// Arrival time, ns.
        log_time: u64,
        /// Nominal device time of `counts[0]`, ns.
        publish_time: u64,
        /// Samples.
        block: SampleBlock,
    },
    /// `/screw/command`.
    Command {
        /// Move start, ns.
        log_time: u64,
        /// Command.
        command: ScrewCommand,
    },
    /// `/events`.
    Event {
        /// Log time, ns.
        log_time: u64,
        /// Event.
        event: Event,
    },
    /// `/stage/preview`.
    Preview {
        /// Time of the window's first sample, ns.
        log_time: u64,
        /// Means.
        preview: Preview,
    },
    /// `/calibration/point`, already serialized as a JSON object.
    Point {
        /// Log time, ns.
        log_time: u64,
        /// The point.
        point: serde_json::Value,
    },
    /// Close the open chunk now (if it holds anything).
    Flush,
}

impl RecordMsg {
    /// The message that records a frame as read or simulated: the same topic, the same
    /// times. `None` for a derived frame (`/stage/preview`, `/calibration/point` as
    /// read back), which a recorder writes from its own typed values instead.
    pub fn from_frame(frame: Frame) -> Option<RecordMsg> {
        Some(match frame {
            Frame::Session { log_time, session } => RecordMsg::Session {
                log_time,
                session: Box::new(session),
            },
            Frame::Block {
                log_time,
                publish_time,
                block,
            } => RecordMsg::Block {
                log_time,
                publish_time,
                block,
            },
            Frame::Command { log_time, command } => RecordMsg::Command { log_time, command },
            Frame::Event { log_time, event } => RecordMsg::Event { log_time, event },
            Frame::Derived { .. } => return None,
        })
    }
}

/// Who closes the open chunk, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cadence {
    /// The writer thread, at most this long of wall time after the last close while
    /// messages arrive (and also when the source goes idle).
    Every(Duration),
    /// The owner, through [`Recorder::flush_handle`]: the thread closes a chunk only
    /// when asked (and at `finish`). The owner's timer is the flush cadence.
    Driven,
}

/// Settings of a [`Recorder`].
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// Capacity of the channel into the writer thread, in messages.
    pub capacity: usize,
    /// The flush cadence.
    pub cadence: Cadence,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        // 256 messages is a quarter of a second of 5 channels in 100 ms blocks at any
        // rate: enough to ride out a slow write, small enough to bound memory (a block
        // at 102.4 kS/s is 40 KiB, so at most ~10 MiB queued).
        RecorderConfig {
            capacity: 256,
            cadence: Cadence::Every(Duration::from_secs(1)),
        }
    }
}

/// What the recorder wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecorderSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages per topic, flushes, log-time range.
    #[serde(flatten)]
    pub write: WriteSummary,
}

/// Asks a [`Recorder`] to close its open chunk, without keeping it alive: it holds a
/// weak sender, so `finish` still ends when the recorder's own senders are gone.
#[derive(Debug, Clone)]
pub struct FlushHandle {
    tx: flume::WeakSender<RecordMsg>,
    flags: Arc<Flags>,
}

/// Shared between a recorder's thread and its flush handles.
#[derive(Debug, Default)]
struct Flags {
    /// A close was asked for and not yet done.
    requested: AtomicBool,
    /// Chunks closed so far.
    flushes: AtomicU64,
}

impl FlushHandle {
    /// Asks for the open chunk to be closed; false once the recorder has finished.
    ///
    /// Never blocks, and one request is at most one close: a `Flush` message, closed in
    /// order after what was queued before it; when the channel is full, a flag instead,
    /// which the thread (busy with the queue) sees after its next message.
    pub fn request(&self) -> bool {
        let Some(tx) = self.tx.upgrade() else {
            return false;
        };
        match tx.try_send(RecordMsg::Flush) {
            Ok(()) => true,
            Err(flume::TrySendError::Full(_)) => {
                self.flags.requested.store(true, Ordering::Release);
                true
            }
            Err(flume::TrySendError::Disconnected(_)) => false,
        }
    }

    /// Chunks closed so far (by requests, by the thread's own timer, or at `finish`).
    pub fn flushes(&self) -> u64 {
        self.flags.flushes.load(Ordering::Acquire)
    }
}

/// A recording being written by a background thread.
pub struct Recorder {
    path: PathBuf,
    tx: Option<flume::Sender<RecordMsg>>,
    flags: Arc<Flags>,
    thread: Option<std::thread::JoinHandle<Result<RecorderSummary, FormatError>>>,
}

impl Recorder {
    /// Creates `path` and starts the writer thread. The thread holds the file's
    /// writer lock ([`crate::datadir::try_lock_writer`]) until the file is final, so
    /// crash recovery leaves it alone; a file another writer holds is refused, and
    /// left as it is (it is emptied only once the lock is ours).
    pub fn create(path: impl AsRef<Path>, config: RecorderConfig) -> Result<Recorder, FormatError> {
        let path = path.as_ref().to_path_buf();
        let name = path.display().to_string();
        let io = |source| FormatError::Io {
            path: name.clone(),
            source,
        };
        use crate::datadir::outputs::{self, Target};
        let (tx, rx) = flume::bounded(config.capacity);
        let thread_path = path.clone();
        let flags = Arc::new(Flags::default());
        let thread_flags = flags.clone();
        let spawn = |work: Box<dyn FnOnce() -> Result<RecorderSummary, FormatError> + Send>| {
            std::thread::Builder::new()
                .name("stagecal-recorder".into())
                .spawn(work)
                .map_err(|source| FormatError::Io {
                    path: name.clone(),
                    source,
                })
        };
        let thread = match outputs::target(&path).map_err(|r| io(r.into()))? {
            // A stream (a pipe a consumer reads, /dev/null): written as it comes, each
            // chunk whole when it closes (a stream cannot seek back to a chunk's header);
            // no lock, nothing to truncate, nothing for crash recovery to find.
            Target::Stream(p) => {
                let file = outputs::open_stream(&p).map_err(io)?;
                let writer = RecordingWriter::streaming(
                    name.clone(),
                    BufWriter::with_capacity(1 << 20, file),
                )?;
                spawn(Box::new(move || {
                    run(writer, rx, config.cadence, &thread_flags, thread_path)
                }))?
            }
            Target::File(p) => {
                let file = {
                    use std::os::unix::fs::OpenOptionsExt;
                    std::fs::OpenOptions::new()
                        .write(true)
                        .create(true)
                        .truncate(false)
                        .mode(crate::datadir::FILE_MODE)
                        .open(&p)
                        .map_err(io)?
                };
                if !crate::datadir::try_lock_writer(&file).map_err(io)? {
                    return Err(io(std::io::Error::new(
                        std::io::ErrorKind::WouldBlock,
                        "another writer holds this recording (its lock is taken); it is left as it is",
                    )));
                }
                file.set_len(0).map_err(io)?;
                let writer =
                    RecordingWriter::new(name.clone(), BufWriter::with_capacity(1 << 20, file))?;
                spawn(Box::new(move || {
                    run(writer, rx, config.cadence, &thread_flags, thread_path)
                }))?
            }
        };
        Ok(Recorder {
            path,
            tx: Some(tx),
            flags,
            thread: Some(thread),
        })
    }

    /// A handle that asks for chunk closes (the cadence of [`Cadence::Driven`]).
    pub fn flush_handle(&self) -> Option<FlushHandle> {
        Some(FlushHandle {
            tx: self.tx.as_ref()?.downgrade(),
            flags: self.flags.clone(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A sender for async producers (`send_async`) or other threads.
    pub fn sender(&self) -> Option<flume::Sender<RecordMsg>> {
        self.tx.clone()
    }

    /// Queues one message; blocks while the channel is full.
    pub fn send(&self, msg: RecordMsg) -> Result<(), FormatError> {
        let gone = || FormatError::RecorderGone {
            path: self.path.display().to_string(),
        };
        self.tx
            .as_ref()
            .ok_or_else(gone)?
            .send(msg)
            .map_err(|_| gone())
    }

    /// Drains the queue, writes the summary section and footer, and reports.
    pub fn finish(mut self) -> Result<RecorderSummary, FormatError> {
        self.tx.take();
        let path = self.path.display().to_string();
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(res)) => res,
            Some(Err(_)) | None => Err(FormatError::RecorderGone { path }),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Dropping without `finish` still finalizes the file: close the channel and
        // wait for the thread, so no orderly exit leaves a file without a summary.
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Where a recorder writes: a file, made durable and measured at the end, or a
/// stream, flushed and measured by what went into it.
trait Sink: std::io::Write + std::io::Seek + Send + 'static {
    /// Makes everything written durable; the bytes written.
    fn close(self, name: &str) -> Result<u64, FormatError>;
}

impl Sink for BufWriter<File> {
    fn close(self, name: &str) -> Result<u64, FormatError> {
        let io = |source| FormatError::Io {
            path: name.to_string(),
            source,
        };
        let file = self.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        Ok(file.metadata().map(|m| m.len()).unwrap_or(0))
    }
}

impl Sink for mcap::write::NoSeek<BufWriter<File>> {
    fn close(mut self, name: &str) -> Result<u64, FormatError> {
        use std::io::{Seek, Write};
        let io = |source| FormatError::Io {
            path: name.to_string(),
            source,
        };
        self.flush().map_err(io)?;
        // The position `NoSeek` keeps is the count of bytes written.
        self.stream_position().map_err(io)
    }
}

fn run<W: Sink>(
    mut w: RecordingWriter<W>,
    rx: flume::Receiver<RecordMsg>,
    cadence: Cadence,
    flags: &Flags,
    path: PathBuf,
) -> Result<RecorderSummary, FormatError> {
    let mut last_flush = Instant::now();
    let mut dirty = false;
    loop {
        let got = match cadence {
            // Why a timeout: an idle source must still get its last data onto the
            // disk within the flush interval.
            Cadence::Every(interval) => {
                rx.recv_timeout(interval.saturating_sub(last_flush.elapsed()))
            }
            Cadence::Driven => rx.recv().map_err(|_| flume::RecvTimeoutError::Disconnected),
        };
        let mut due = match got {
            Ok(RecordMsg::Flush) => true,
            Ok(msg) => {
                write_one(&mut w, msg)?;
                dirty = true;
                false
            }
            Err(flume::RecvTimeoutError::Timeout) => false,
            Err(flume::RecvTimeoutError::Disconnected) => break,
        };
        due |= flags.requested.swap(false, Ordering::AcqRel);
        if let Cadence::Every(interval) = cadence {
            due |= last_flush.elapsed() >= interval;
        }
        // An empty chunk is not written: a close with nothing new is no close.
        if due && dirty {
            w.flush()?;
            flags.flushes.store(w.summary().flushes, Ordering::Release);
            last_flush = Instant::now();
            dirty = false;
        }
    }
    let (write, sink) = w.finish()?;
    flags.flushes.store(write.flushes, Ordering::Release);
    let bytes = sink.close(&path.display().to_string())?;
    Ok(RecorderSummary {
        path,
        write: WriteSummary { bytes, ..write },
    })
}

fn write_one<W: std::io::Write + std::io::Seek>(
    w: &mut RecordingWriter<W>,
    msg: RecordMsg,
) -> Result<(), FormatError> {
    match msg {
        RecordMsg::Session { log_time, session } => w.write_session(log_time, &session),
        RecordMsg::Block {
            log_time,
            publish_time,
            block,
        } => w.write_block(log_time, publish_time, &block),
        RecordMsg::Command { log_time, command } => w.write_command(log_time, &command),
        RecordMsg::Event { log_time, event } => w.write_event(log_time, &event),
        RecordMsg::Preview { log_time, preview } => w.write_preview(log_time, &preview),
        RecordMsg::Point { log_time, point } => w.write_point(log_time, &point),
        // Closes are decided in `run`, which never passes a `Flush` here.
        RecordMsg::Flush => Ok(()),
    }
}
