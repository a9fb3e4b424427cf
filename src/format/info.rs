//! `stagecal info` and `stagecal recover`: what a recording holds, and how to rewrite
//! a truncated one as a valid indexed file.

use super::reader::{FrameReader, Gap, TopicStats};
use super::schemas::TopicKind;
use super::summary::NoSummary;
use super::writer::RecordingWriter;
use super::FormatError;
use crate::model::{fmt_time_ns, Frame};
use crate::render::{Document, Format, Options, RenderError};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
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

/// What `recover` did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recovery {
    /// Messages copied into the new file.
    pub kept: u64,
    /// Log time of the last message kept, ns.
    pub last_log_time: Option<u64>,
    /// Why the input ended early (None when it was complete).
    pub input_problem: Option<String>,
    /// The input ended on damage (a chunk whose CRC or framing is wrong, bytes after its
    /// footer), not on a cut: what followed the damage is not in the copy.
    pub damaged: bool,
}

/// What [`recover_in_place`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum InPlace {
    /// The file has its summary: nothing to do.
    Complete,
    /// A live writer holds the file (its writer lock): it was not touched.
    Held,
    /// The file was rewritten.
    Recovered(Recovery),
}

/// The MCAP magic, at both ends of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Rewrites every complete message of `input` (a truncated or complete recording)
/// into `output` as a valid indexed MCAP file with a summary.
///
/// Never destroys: an `output` that is `input` itself (the same file by device and
/// inode: through a symlink, a hard link or another spelling of the path) is
/// [`FormatError::SameFile`], before anything is written; the new file is written next to `output` under a
/// temporary name, verified (its summary must count the messages kept) and only then
/// renamed over `output`. An empty or non-MCAP input is [`FormatError::NotMcap`], one
/// without a single complete message [`FormatError::Empty`]: never a "recovered" file.
pub fn recover(input: &Path, output: &Path) -> Result<Recovery, FormatError> {
    // One file by any name (a link, `./x`): the policy every command's plan uses.
    use crate::datadir::outputs::identity;
    if identity(input) == identity(output) {
        return Err(FormatError::SameFile {
            input: input.display().to_string(),
            output: output.display().to_string(),
        });
    }
    match open_input(input)? {
        Input::File(file) => {
            let meta = file.metadata().ok();
            let len = meta.as_ref().map(|m| m.len());
            let written = meta.and_then(|m| m.modified().ok());
            recover_to(input, file, len, output, None, written)
        }
        // A stream given by name (`<(…)`): read once, its magic already taken.
        Input::Stream(head, file) => recover_to(
            input,
            std::io::Cursor::new(head).chain(file),
            None,
            output,
            None,
            None,
        ),
    }
}

/// Recovers `path` in place when it has no summary (the daemon's crash recovery):
/// as [`recover`] with the file as its own output, written to a temporary file and
/// renamed over it once verified. A file whose writer still holds it is
/// [`InPlace::Held`] and not touched; the lock is held here until the rename.
pub fn recover_in_place(path: &Path) -> Result<InPlace, FormatError> {
    let Input::File(file) = open_input(path)? else {
        return Err(FormatError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other("is a stream, not a file that can be repaired in place"),
        });
    };
    let io = |source| FormatError::Io {
        path: path.display().to_string(),
        source,
    };
    if !crate::datadir::try_lock_writer(&file).map_err(io)? {
        return Ok(InPlace::Held);
    }
    if read_summary(path)?.is_some() {
        return Ok(InPlace::Complete);
    }
    // A duplicate shares the lock, which `file` keeps until the rename is done.
    let reading = file.try_clone().map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    let written = meta.modified().ok();
    let r = recover_to(
        path,
        reading,
        Some(meta.len()),
        path,
        Some(meta.permissions()),
        written,
    )
    .map(InPlace::Recovered);
    drop(file);
    r
}

/// Opens a recording to recover, refusing an empty file or one without the MCAP magic.
/// A recording opened to be recovered.
enum Input {
    /// A regular file, at its start.
    File(File),
    /// A stream, with the bytes of its start already read from it.
    Stream(Vec<u8>, File),
}

fn open_input(input: &Path) -> Result<Input, FormatError> {
    let name = input.display().to_string();
    let io = |source| FormatError::Io {
        path: name.clone(),
        source,
    };
    // The magic is read first; a regular file is then read again from its start, a
    // stream (a FIFO, `<(…)`) goes on from there. Opened without blocking, so that a
    // FIFO nobody writes is not waited on at the open.
    let (mut file, kind) = crate::datadir::inputs::open_recording(input).map_err(io)?;
    let mut head = [0u8; 8];
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]).map_err(io)? {
            0 => break,
            n => got += n,
        }
    }
    let detail = match got {
        0 => Some("the file is empty (0 bytes)".to_string()),
        n if n < MAGIC.len() => Some(format!(
            "it is {n} bytes long, shorter than the 8-byte MCAP magic"
        )),
        _ if &head != MAGIC => Some("it does not start with the MCAP magic".to_string()),
        _ => None,
    };
    if let Some(detail) = detail {
        return Err(FormatError::NotMcap { path: name, detail });
    }
    if kind == crate::datadir::inputs::Kind::Stream {
        return Ok(Input::Stream(head.to_vec(), file));
    }
    file.rewind().map_err(io)?;
    Ok(Input::File(file))
}

/// Copies `file` (opened from `input`) to a verified temporary file renamed over
/// `output`. The new file gets `mode` (the original's, in place) or, like a created
/// file, 0666 less the umask.
fn recover_to(
    input: &Path,
    file: impl Read,
    len: Option<u64>,
    output: &Path,
    mode: Option<std::fs::Permissions>,
    written: Option<std::time::SystemTime>,
) -> Result<Recovery, FormatError> {
    let in_name = input.display().to_string();
    let out_name = output.display().to_string();
    let io = |source| FormatError::Io {
        path: out_name.clone(),
        source,
    };
    use crate::datadir::outputs::{self, Target};
    // A stream OUT (a device, a FIFO, stdout) is written in place once the copy
    // verified: the copy is made in the temporary directory, never beside the device.
    let target = outputs::target(output).map_err(|r| io(r.into()))?;
    let (resolved, temp_dir) = match &target {
        Target::File(p) => (p.clone(), None),
        Target::Stream(p) => (p.clone(), Some(std::env::temp_dir())),
    };
    let output = resolved.as_path();
    let dir = match (&temp_dir, output.parent()) {
        (Some(t), _) => t.as_path(),
        (None, Some(d)) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let stem = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Removed on every early return (dropped); renamed over `output` at the end.
    let prefix = format!(".{stem}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".recovering");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let tmp = builder.tempfile_in(dir).map_err(io)?;
    if let Some(mode) = mode {
        tmp.as_file().set_permissions(mode).map_err(io)?;
    }
    let tmp_name = tmp.path().display().to_string();
    let out = tmp.as_file().try_clone().map_err(io)?;
    let mut w = RecordingWriter::new(tmp_name.clone(), BufWriter::with_capacity(1 << 20, out))?;
    // The same bounded source as replay: no record longer than the file is buffered,
    // and every length inside a record is checked before it is parsed.
    let reader = super::reader::messages(BufReader::with_capacity(1 << 20, file), len);
    let mut kept = 0u64;
    let mut last = None;
    let mut problem = None;
    let mut damaged = false;
    for m in reader {
        // A signal `stagecal recover` watches stops it here; the temporary file goes.
        if let Err(source) = crate::outcome::interrupted() {
            return Err(FormatError::Interrupted {
                path: in_name,
                source,
            });
        }
        match m {
            Ok(m) => {
                w.copy_message(&m)?;
                kept += 1;
                last = Some(m.log_time);
            }
            Err(super::reader::SourceError::Mcap(mcap::McapError::BadMagic)) if kept == 0 => {
                return Err(FormatError::NotMcap {
                    path: in_name,
                    detail: "it does not start with the MCAP magic".into(),
                })
            }
            Err(e) => {
                damaged = !e.is_truncation();
                problem = Some(e.to_string());
                break;
            }
        }
    }
    if kept == 0 {
        // Damage before the first message is named, not called an empty file.
        return Err(match problem.filter(|_| damaged) {
            Some(detail) => FormatError::Corrupt {
                path: in_name,
                messages: 0,
                bytes: 0,
                detail,
            },
            None => FormatError::Empty { path: in_name },
        });
    }
    let (_, buf) = w.finish()?;
    let f = buf.into_inner().map_err(|e| io(e.into_error()))?;
    f.sync_all().map_err(io)?;
    drop(f);
    // Verify before replacing: the copy must have a summary counting what was kept.
    match read_summary(tmp.path())? {
        Some(s) if s.stats.as_ref().map(|st| st.message_count) == Some(kept) => {}
        _ => {
            return Err(io(std::io::Error::other(format!(
                "the recovered copy of {in_name} did not verify; {out_name} is left as it was"
            ))))
        }
    }
    if temp_dir.is_some() {
        let mut from = File::open(tmp.path()).map_err(io)?;
        let mut to = outputs::open_stream(output).map_err(io)?;
        std::io::copy(&mut from, &mut to)
            .and_then(|_| to.flush())
            .map_err(io)?;
        return Ok(Recovery {
            kept,
            last_log_time: last,
            input_problem: problem,
            damaged,
        });
    }
    // The copy keeps the modification time of what it was recovered from: that is when
    // its data was written, and the nightly report files a recording by it (a night's
    // crashed run recovered the next morning still belongs to that night).
    if let Some(t) = written {
        tmp.as_file().set_modified(t).map_err(io)?;
    }
    tmp.persist(output).map_err(|e| io(e.error))?;
    // The rename is durable once the directory is synced (best effort: not every
    // filesystem lets a directory be opened).
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(Recovery {
        kept,
        last_log_time: last,
        input_problem: problem,
        damaged,
    })
}
