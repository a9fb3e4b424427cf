//! A synchronous writer of format v1 on top of `mcap::Writer`: registers each topic's
//! schema and channel on first use, encodes each message, and finishes the file.
//! The [`Recorder`](super::Recorder) runs one of these on its own thread.

use super::schemas::TopicKind;
use super::{library_string, FormatError, PROFILE};
use crate::model::{Event, Preview, ScrewCommand, Session};
use mcap::records::MessageHeader;
use prost::Message as _;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// What a finished recording holds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct WriteSummary {
    /// Messages per topic (sorted by topic).
    pub messages: BTreeMap<String, u64>,
    /// Chunks closed by explicit flushes (not counting size-triggered ones).
    pub flushes: u64,
    /// First and last log time, ns.
    pub log_time_range: Option<(u64, u64)>,
    /// Total bytes written, when known.
    pub bytes: u64,
}

impl WriteSummary {
    /// All messages.
    pub fn total_messages(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// Writes one recording of format v1.
pub struct RecordingWriter<W: Write + Seek> {
    path: String,
    inner: mcap::Writer<W>,
    channels: BTreeMap<TopicKind, (u16, u32)>,
    summary: WriteSummary,
    scratch: Vec<u8>,
}

impl<S: Write> RecordingWriter<mcap::write::NoSeek<S>> {
    /// Starts a recording on a stream that cannot seek (a pipe, an HTTP body): each
    /// chunk is written whole when it closes ([`RecordingWriter::flush`]), so a reader
    /// at the other end gets complete chunks as they close.
    pub fn streaming(path: impl Into<String>, w: S) -> Result<Self, FormatError> {
        let made = options()
            .disable_seeking(true)
            .create(mcap::write::NoSeek::new(w));
        Self::made(path.into(), made)
    }
}

/// The options of every recording: the profile, zstd chunks of the default size.
fn options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .profile(PROFILE)
        .library(library_string())
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(mcap::WriteOptions::DEFAULT_CHUNK_SIZE))
}

impl<W: Write + Seek> RecordingWriter<W> {
    /// Starts a recording on `w`; `path` names it in errors.
    pub fn new(path: impl Into<String>, w: W) -> Result<Self, FormatError> {
        Self::made(path.into(), options().create(w))
    }

    /// The writer around a started mcap writer, or the error naming `path`.
    fn made(
        path: String,
        made: Result<mcap::Writer<W>, mcap::McapError>,
    ) -> Result<Self, FormatError> {
        let inner = made.map_err(|source| FormatError::Write {
            path: path.clone(),
            source,
        })?;
        Ok(RecordingWriter {
            path,
            inner,
            channels: BTreeMap::new(),
            summary: WriteSummary::default(),
            scratch: Vec::new(),
        })
    }

    fn err(&self, source: mcap::McapError) -> FormatError {
        FormatError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn channel(&mut self, kind: TopicKind) -> Result<u16, FormatError> {
        if let Some((id, _)) = self.channels.get(&kind) {
            return Ok(*id);
        }
        let spec = kind.spec();
        let schema = self
            .inner
            .add_schema(spec.schema_name, spec.schema_encoding, spec.schema_data)
            .map_err(|e| self.err(e))?;
        let id = self
            .inner
            .add_channel(
                schema,
                &kind.topic(),
                spec.message_encoding,
                &BTreeMap::new(),
            )
            .map_err(|e| self.err(e))?;
        self.channels.insert(kind, (id, 0));
        Ok(id)
    }

    fn write_raw(
        &mut self,
        kind: TopicKind,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), FormatError> {
        let channel_id = self.channel(kind)?;
        let seq = self.channels.get_mut(&kind).map(|(_, s)| {
            let this = *s;
            *s = s.wrapping_add(1);
            this
        });
        let header = MessageHeader {
            channel_id,
            sequence: seq.unwrap_or(0),
            log_time,
            publish_time,
        };
        self.inner
            .write_to_known_channel(&header, data)
            .map_err(|e| self.err(e))?;
        *self.summary.messages.entry(kind.topic()).or_insert(0) += 1;
        self.summary.log_time_range = Some(match self.summary.log_time_range {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        Ok(())
    }

    fn write_json<T: serde::Serialize>(
        &mut self,
        kind: TopicKind,
        log_time: u64,
        v: &T,
    ) -> Result<(), FormatError> {
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        // Serializing these plain structs cannot fail (no maps with non-string keys).
        serde_json::to_writer(&mut buf, v).map_err(|e| FormatError::Json {
            path: self.path.clone(),
            topic: kind.topic(),
            field: "(message)".into(),
            log_time,
            detail: e.to_string(),
        })?;
        let res = self.write_raw(kind, log_time, log_time, &buf);
        self.scratch = buf;
        res
    }

    /// Writes the `/session` header (publish time = log time).
    pub fn write_session(&mut self, log_time: u64, session: &Session) -> Result<(), FormatError> {
        self.write_json(TopicKind::Session, log_time, session)
    }

    /// Writes one `/daq/aiN` block; `publish_time` is the nominal device time of `counts[0]`.
    pub fn write_block(
        &mut self,
        log_time: u64,
        publish_time: u64,
        block: &crate::model::SampleBlock,
    ) -> Result<(), FormatError> {
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        buf.reserve(block.encoded_len());
        // Encoding into a Vec only fails for lack of capacity, which Vec grows.
        let _ = block.encode(&mut buf);
        let res = self.write_raw(TopicKind::Daq(block.channel), log_time, publish_time, &buf);
        self.scratch = buf;
        res
    }

    /// Writes a `/screw/command` (publish time = log time).
    pub fn write_command(
        &mut self,
        log_time: u64,
        command: &ScrewCommand,
    ) -> Result<(), FormatError> {
        self.write_json(TopicKind::Command, log_time, command)
    }

    /// Writes an `/events` message.
    pub fn write_event(&mut self, log_time: u64, event: &Event) -> Result<(), FormatError> {
        self.write_json(TopicKind::Events, log_time, event)
    }

    /// Writes a `/stage/preview` message.
    pub fn write_preview(&mut self, log_time: u64, preview: &Preview) -> Result<(), FormatError> {
        self.write_json(TopicKind::Preview, log_time, preview)
    }

    /// Writes a `/calibration/point` message (any serializable point object).
    pub fn write_point<T: serde::Serialize>(
        &mut self,
        log_time: u64,
        point: &T,
    ) -> Result<(), FormatError> {
        self.write_json(TopicKind::Point, log_time, point)
    }

    /// Writes one decoded frame back as its message (a twin's output, or a frame a
    /// reader gave). A [`Frame::Derived`] carries only its topic, not its payload, so it
    /// cannot be written: `Ok(false)`; every other frame: `Ok(true)`.
    ///
    /// [`Frame::Derived`]: crate::model::Frame::Derived
    pub fn write_frame(&mut self, frame: &crate::model::Frame) -> Result<bool, FormatError> {
        use crate::model::Frame;
        match frame {
            Frame::Session { log_time, session } => self.write_session(*log_time, session)?,
            Frame::Block {
                log_time,
                publish_time,
                block,
            } => self.write_block(*log_time, *publish_time, block)?,
            Frame::Command { log_time, command } => self.write_command(*log_time, command)?,
            Frame::Event { log_time, event } => self.write_event(*log_time, event)?,
            Frame::Derived { .. } => return Ok(false),
        }
        Ok(true)
    }

    /// Copies a message read from another file with its own channel and schema (used
    /// by `recover`, so that nothing, not even a topic unknown to format v1, is lost).
    pub fn copy_message(&mut self, message: &mcap::Message<'_>) -> Result<(), FormatError> {
        self.inner.write(message).map_err(|e| self.err(e))?;
        *self
            .summary
            .messages
            .entry(message.channel.topic.clone())
            .or_insert(0) += 1;
        let t = message.log_time;
        self.summary.log_time_range = Some(match self.summary.log_time_range {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
        Ok(())
    }

    /// Closes the open chunk and flushes it to the file, so that a crash after this
    /// point loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), FormatError> {
        self.inner.flush().map_err(|e| self.err(e))?;
        self.summary.flushes += 1;
        Ok(())
    }

    /// The summary so far.
    pub fn summary(&self) -> &WriteSummary {
        &self.summary
    }

    /// Writes the summary section and footer, and returns the writer's summary and the
    /// underlying stream.
    pub fn finish(mut self) -> Result<(WriteSummary, W), FormatError> {
        self.inner.finish().map_err(|e| self.err(e))?;
        let summary = self.summary.clone();
        Ok((summary, self.inner.into_inner()))
    }
}

#[cfg(test)]
mod tests {
    use super::RecordingWriter;
    use crate::model::Frame;

    #[test]
    fn write_frame_writes_what_it_can_and_says_so() {
        let mut w = RecordingWriter::new("mem.mcap", std::io::Cursor::new(Vec::new())).unwrap();
        let derived = Frame::Derived {
            log_time: 5,
            topic: "/stage/preview".into(),
        };
        assert!(
            !w.write_frame(&derived).unwrap(),
            "a derived frame has no payload to write"
        );
        let event = Frame::Event {
            log_time: 6,
            event: crate::model::Event {
                level: crate::model::Level::Warn,
                code: crate::model::EventCode::Gap.as_str().into(),
                message: "a gap".into(),
                channel: None,
            },
        };
        assert!(w.write_frame(&event).unwrap());
        let (summary, _) = w.finish().unwrap();
        let only: Vec<_> = summary.messages.iter().collect();
        assert_eq!(only, [(&"/events".to_string(), &1)], "{summary:?}");
    }
}
