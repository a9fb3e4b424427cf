//! The recorder: a [`RecordingWriter`] on its own thread, fed by a bounded channel.
//!
//! Policy: the channel is bounded ([`RecorderConfig::capacity`] messages) and senders
//! *block* when it is full, so a slow disk slows the source down instead of losing
//! samples (ingest never drops). The thread closes the open chunk at least once per
//! [`RecorderConfig::flush_interval`] of wall time while data is arriving, so a crash
//! loses at most about that much. [`Recorder::finish`] drains the channel, writes the
//! summary section and reports what was written.

use super::writer::{RecordingWriter, WriteSummary};
use super::FormatError;
use crate::model::{Event, Preview, SampleBlock, ScrewCommand, Session};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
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
    /// Close the open chunk now.
    Flush,
}

/// Settings of a [`Recorder`].
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// Capacity of the channel into the writer thread, in messages.
    pub capacity: usize,
    /// Longest wall time between chunk closes while messages arrive.
    pub flush_interval: Duration,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        // 256 messages is a quarter of a second of 5 channels in 100 ms blocks at any
        // rate: enough to ride out a slow write, small enough to bound memory (a block
        // at 102.4 kS/s is 40 KiB, so at most ~10 MiB queued).
        RecorderConfig {
            capacity: 256,
            flush_interval: Duration::from_secs(1),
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

/// A recording being written by a background thread.
pub struct Recorder {
    path: PathBuf,
    tx: Option<flume::Sender<RecordMsg>>,
    thread: Option<std::thread::JoinHandle<Result<RecorderSummary, FormatError>>>,
}

impl Recorder {
    /// Creates `path` and starts the writer thread.
    pub fn create(path: impl AsRef<Path>, config: RecorderConfig) -> Result<Recorder, FormatError> {
        let path = path.as_ref().to_path_buf();
        let name = path.display().to_string();
        let file = File::create(&path).map_err(|source| FormatError::Io {
            path: name.clone(),
            source,
        })?;
        let writer = RecordingWriter::new(name.clone(), BufWriter::with_capacity(1 << 20, file))?;
        let (tx, rx) = flume::bounded(config.capacity);
        let thread_path = path.clone();
        let thread = std::thread::Builder::new()
            .name("stagecal-recorder".into())
            .spawn(move || run(writer, rx, config.flush_interval, thread_path))
            .map_err(|source| FormatError::Io { path: name, source })?;
        Ok(Recorder {
            path,
            tx: Some(tx),
            thread: Some(thread),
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

fn run(
    mut w: RecordingWriter<BufWriter<File>>,
    rx: flume::Receiver<RecordMsg>,
    flush_interval: Duration,
    path: PathBuf,
) -> Result<RecorderSummary, FormatError> {
    let mut last_flush = Instant::now();
    let mut dirty = false;
    loop {
        let wait = flush_interval.saturating_sub(last_flush.elapsed());
        // Why a timeout: an idle source must still get its last data onto the disk
        // within the flush interval.
        match rx.recv_timeout(wait) {
            Ok(RecordMsg::Flush) => {
                w.flush()?;
                last_flush = Instant::now();
                dirty = false;
            }
            Ok(msg) => {
                write_one(&mut w, msg)?;
                dirty = true;
            }
            Err(flume::RecvTimeoutError::Timeout) => {}
            Err(flume::RecvTimeoutError::Disconnected) => break,
        }
        if dirty && last_flush.elapsed() >= flush_interval {
            w.flush()?;
            last_flush = Instant::now();
            dirty = false;
        }
    }
    let (write, buf) = w.finish()?;
    let name = path.display().to_string();
    let file = buf.into_inner().map_err(|e| FormatError::Io {
        path: name.clone(),
        source: e.into_error(),
    })?;
    file.sync_all()
        .map_err(|source| FormatError::Io { path: name, source })?;
    let bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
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
        RecordMsg::Flush => w.flush(),
    }
}
