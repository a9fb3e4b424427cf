//! `stagecal info`: what a recording holds (rewriting a truncated one is
//! [`super::recover`]'s).

use super::reader::{FrameReader, Gap, TopicStats};
use super::schemas::TopicKind;
use super::summary::NoSummary;
use super::FormatError;
use crate::model::{fmt_time_ns, Frame};
use crate::render::{Document, Format, Options, RenderError};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Chunk facts from the summary section.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Compression {
    /// Chunks per compression name (`zstd`, `lz4`, `` for none).
    pub chunks: BTreeMap<String, u64>,
    /// Sum of the chunks' compressed sizes, bytes.
    pub compressed_bytes: u64,
    /// Sum of the chunks' uncompressed sizes, bytes.
    pub uncompressed_bytes: u64,
}

/// What `info` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Info {
    /// The file.
    pub path: String,
    /// File size, bytes.
    pub bytes: u64,
    /// True when every message was read and the file ends with its summary and footer.
    pub complete: bool,
    /// Why the file is incomplete, when it is.
    pub problem: Option<String>,
    /// Session id, axis, program, sample rate from `/session`.
    pub session: Option<SessionFacts>,
    /// First and last log time, ns.
    pub log_time_range: Option<(u64, u64)>,
    /// Duration between first and last log time, s.
    pub duration_s: f64,
    /// Per topic: messages, encodings, schema, samples.
    pub topics: BTreeMap<String, TopicStats>,
    /// Sample gaps.
    pub gaps: Vec<Gap>,
    /// Chunk compression, from the summary section (None without one).
    pub compression: Option<Compression>,
    /// Messages per topic recorded in the summary section's statistics.
    pub summary_messages: Option<u64>,
    /// How the file is laid out and how it was read (indexed or as a stream).
    pub layout: String,
    /// Messages that could not be decoded (each names topic, field and log time).
    pub malformed: Vec<String>,
}

/// `/session` facts for `info`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionFacts {
    /// Session id.
    pub session_id: String,
    /// Axis.
    pub axis: String,
    /// Program name.
    pub program: Option<String>,
    /// Nominal sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Channels as `aiN=role`.
    pub channels: Vec<String>,
}

pub use super::summary::read_summary;

/// The `/session` header of a recording, its first message by log time, read without
/// the rest of the file (an indexed file's first chunk, or a stream's first records).
/// `None` when the first message is not a header (a file still empty, or not a
/// stagecal recording).
pub fn read_header(path: &Path) -> Result<Option<crate::model::Session>, FormatError> {
    let mut reader = FrameReader::open_with_workers(path, 1)?;
    match reader.next() {
        Some(Ok(Frame::Session { session, .. })) => Ok(Some(session)),
        Some(Err(e)) => Err(e),
        _ => Ok(None),
    }
}

/// Reads the whole file once (streaming) and reports.
pub fn info(path: &Path) -> Result<Info, FormatError> {
    let name = path.display().to_string();
    let bytes = std::fs::metadata(path)
        .map_err(|source| FormatError::Io {
            path: name.clone(),
            source,
        })?
        .len();
    let mut reader = FrameReader::open(path)?;
    let mut session = None;
    let mut range: Option<(u64, u64)> = None;
    let mut problem = None;
    let mut malformed = Vec::new();
    for frame in reader.by_ref() {
        match frame {
            Ok(f) => {
                let t = f.log_time();
                range = Some(range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
                if let Frame::Session { session: s, .. } = f {
                    session = Some(SessionFacts {
                        session_id: s.session_id.clone(),
                        axis: s.axis.to_string(),
                        program: s.program.as_ref().map(|p| p.name.clone()),
                        sample_rate_hz: s.daq.sample_rate_hz,
                        channels: s
                            .channels
                            .iter()
                            .map(|c| format!("ai{}={}", c.channel, c.role))
                            .collect(),
                    });
                }
            }
            Err(FormatError::NotMcap { path, detail }) => {
                return Err(FormatError::NotMcap { path, detail })
            }
            Err(e) if e.is_message_error() => malformed.push(e.to_string()),
            Err(e) => problem = Some(e.to_string()),
        }
    }
    // A stream (a FIFO, `<(…)`) was read once, to its end: its footer was read with the
    // rest, and there is no end to seek back to for the summary.
    if !crate::datadir::inputs::is_regular(path) {
        return Ok(Info {
            path: name,
            bytes: reader.bytes_read(),
            complete: problem.is_none(),
            problem,
            session,
            log_time_range: range,
            duration_s: range.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9),
            topics: reader.topics().clone(),
            gaps: reader.gaps().to_vec(),
            compression: None,
            summary_messages: None,
            layout: "a stream: read once in file order, to its footer; its summary not looked at"
                .into(),
            malformed,
        });
    }
    let why = super::summary::read_summary_why(path)?;
    let layout = match (&why, reader.is_indexed()) {
        (Ok(s), true) => format!(
            "indexed: read in log-time order through its {} chunk indexes",
            s.chunk_indexes.len()
        ),
        (Ok(s), false) if !s.chunk_indexes.is_empty() => {
            "chunk indexes present but not usable (they do not match the data section): read as a stream in file order".into()
        }
        (Ok(_), false) => "summary without chunk indexes: read as a stream in file order".into(),
        (Err(NoSummary::NotWritten), _) => {
            "no summary section (its writer wrote none): read as a stream in file order".into()
        }
        (Err(_), _) => "no usable summary: read as a stream in file order".into(),
    };
    if problem.is_none() {
        problem = match &why {
            Ok(_) | Err(NoSummary::NotWritten) => None,
            Err(NoSummary::TooShort | NoSummary::NoFooter) => {
                Some("the file has no footer (it was cut short, or is still being written)".into())
            }
            Err(NoSummary::Damaged(d)) => Some(format!("its summary section is damaged: {d}")),
        };
    }
    let summary = why.ok();
    let compression = summary
        .as_ref()
        .filter(|s| !s.chunk_indexes.is_empty())
        .map(|s| {
            let mut c = Compression::default();
            for ci in &s.chunk_indexes {
                *c.chunks.entry(ci.compression.clone()).or_insert(0) += 1;
                // Sizes from the file: a damaged index must not overflow the sums.
                c.compressed_bytes = c.compressed_bytes.saturating_add(ci.compressed_size);
                c.uncompressed_bytes = c.uncompressed_bytes.saturating_add(ci.uncompressed_size);
            }
            c
        });
    let summary_messages = summary
        .as_ref()
        .and_then(|s| s.stats.as_ref())
        .map(|s| s.message_count);
    Ok(Info {
        path: name,
        bytes,
        complete: problem.is_none(),
        problem,
        session,
        log_time_range: range,
        duration_s: range.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9),
        topics: reader.topics().clone(),
        gaps: reader.gaps().to_vec(),
        compression,
        summary_messages,
        layout,
        malformed,
    })
}

impl crate::render::Render for Info {
    const FORMATS: &'static [Format] = &[Format::Text, Format::Json];

    fn about(format: Format) -> &'static str {
        match format {
            Format::Text => "Human-readable.",
            Format::Json => "JSON.",
            Format::Markdown | Format::Csv | Format::Html => format.about(),
        }
    }

    fn render(&self, format: Format, _: &Options) -> Result<Document, RenderError> {
        match format {
            Format::Text => Ok(Document::one(self.to_text())),
            Format::Json => Ok(Document::one(crate::render::json(self)?)),
            Format::Markdown | Format::Csv | Format::Html => Err(RenderError::NoSuchForm(format)),
        }
    }
}

impl Info {
    /// The human-readable listing.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "file:        {} ({} bytes)", self.path, self.bytes);
        match &self.problem {
            None => {
                let _ = writeln!(s, "complete:    yes (every message read, footer present)");
            }
            Some(p) => {
                let _ = writeln!(s, "complete:    NO: {p}");
            }
        }
        let _ = writeln!(s, "layout:      {}", self.layout);
        if let Some(se) = &self.session {
            let _ = writeln!(
                s,
                "session:     {} (axis {}, program {}, {} S/s, {})",
                se.session_id,
                se.axis,
                se.program.as_deref().unwrap_or("-"),
                se.sample_rate_hz,
                se.channels.join(" ")
            );
        }
        if let Some((a, b)) = self.log_time_range {
            let _ = writeln!(
                s,
                "duration:    {:.3} s ({} to {})",
                self.duration_s,
                fmt_time_ns(a),
                fmt_time_ns(b)
            );
        }
        match &self.compression {
            Some(c) => {
                let names: Vec<String> = c
                    .chunks
                    .iter()
                    .map(|(k, v)| format!("{} x{v}", if k.is_empty() { "none" } else { k }))
                    .collect();
                let ratio = if c.compressed_bytes > 0 {
                    c.uncompressed_bytes as f64 / c.compressed_bytes as f64
                } else {
                    0.0
                };
                let _ = writeln!(
                    s,
                    "compression: {} chunks: {} ({} -> {} bytes, {:.2}:1)",
                    c.chunks.values().sum::<u64>(),
                    names.join(", "),
                    c.uncompressed_bytes,
                    c.compressed_bytes,
                    ratio
                );
            }
            None => {
                let _ = writeln!(s, "compression: unknown (no chunk indexes)");
            }
        }
        let _ = writeln!(s, "topics:");
        let _ = writeln!(
            s,
            "  {:<20} {:>9} {:>12}  {:<9} schema",
            "topic", "messages", "samples", "encoding"
        );
        for (t, st) in &self.topics {
            let samples = if matches!(TopicKind::parse(t), Some(TopicKind::Daq(_))) {
                st.samples.to_string()
            } else {
                "-".into()
            };
            let _ = writeln!(
                s,
                "  {:<20} {:>9} {:>12}  {:<9} {} ({})",
                t, st.messages, samples, st.message_encoding, st.schema_name, st.schema_encoding
            );
        }
        for m in &self.malformed {
            let _ = writeln!(s, "malformed:   {m}");
        }
        if self.gaps.is_empty() {
            let _ = writeln!(s, "gaps:        none");
        } else {
            let _ = writeln!(s, "gaps:        {}", self.gaps.len());
            for g in &self.gaps {
                let _ = writeln!(
                    s,
                    "  /daq/ai{}: {} samples missing ({}..{}), block at {}",
                    g.channel,
                    g.missing(),
                    g.expected,
                    g.got,
                    fmt_time_ns(g.log_time)
                );
            }
        }
        s
    }
}
