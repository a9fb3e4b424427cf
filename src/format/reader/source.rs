//! The MCAP message source under [`FrameReader`](super::FrameReader): the `mcap`
//! crate's sans-io `LinearReader` driven over any [`Read`], linking messages to their
//! channels like `mcap::io::MessageReader`, but checking every length field inside a
//! record against the record before `mcap::parse_record` sees it.
//!
//! Why: `mcap` 0.26 parses strings through `binrw`, which reserves a string's claimed
//! length (an untrusted `u32`, up to 4 GiB) before reading it, so one damaged length in
//! a schema, channel or summary record allocated gigabytes. Record lengths themselves
//! are bounded by the reader's `record_length_limit` (see
//! [`record_limit`](super::record_limit)). A little over 600 lines: the byte source and
//! the record checks it applies are one trust boundary.

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{McapError, Message};
use std::borrow::Cow;
use std::io::Read;

/// The largest record (a message, a schema, an index) the reader will buffer, whatever
/// the file says: 64 MiB, 1,600 times the largest message format v1 writes (a 0.1 s
/// block of 102.4 kS/s is 41 KB) and 64 times the writer's 1 MiB chunks. Record lengths
/// are untrusted `u64`s and the `mcap` crate allocates a record's claimed length before
/// reading it, so without this bound one damaged length field asks for gigabytes.
pub const MAX_RECORD_BYTES: u64 = 64 << 20;

/// The smallest record limit for a file of known size: records inside a compressed
/// chunk may be larger than the whole (compressed) file, up to one chunk of the writer
/// (1 MiB), so a small file still accepts records of that size.
pub const MIN_RECORD_LIMIT: u64 = 1 << 20;

/// The record limit for a source of `len` bytes (None: unknown): no record of a file
/// can be longer than the file, except a compressed chunk's content (see
/// [`MIN_RECORD_LIMIT`]), and none is accepted beyond [`MAX_RECORD_BYTES`].
pub fn record_limit(len: Option<u64>) -> u64 {
    len.map_or(MAX_RECORD_BYTES, |n| n.max(MIN_RECORD_LIMIT))
        .min(MAX_RECORD_BYTES)
}

/// The `mcap` reader options every streaming read of format v1 uses (a truncated file,
/// a stream session, `recover`, the daemon's crash recovery):
/// - every chunk's CRC is checked *before* any of its messages is yielded
///   (`prevalidate_chunk_crcs`), so a damaged chunk gives no message at all rather than
///   its messages followed by an error;
/// - no record, compressed chunk content or declared uncompressed chunk size beyond
///   [`content_limit`] is buffered or decompressed: a chunk that claims 2 GB of
///   zeros is refused from its header, before a byte is inflated;
/// - nothing may follow the footer's magic (a second recording appended to a stream
///   is damage, not something to ignore).
pub fn mcap_options(len: Option<u64>) -> mcap::sans_io::LinearReaderOptions {
    let limit = usize::try_from(content_limit(record_limit(len))).unwrap_or(usize::MAX);
    mcap::sans_io::LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_check_finishes_after_end_magic(true)
        .with_record_length_limit(limit)
}

/// The most a chunk's content may hold, uncompressed, where records are bounded by
/// `record_limit`: one more [`MIN_RECORD_LIMIT`] of slack (a writer closes a chunk once it
/// passes its chunk size, 1 MiB, so the content may exceed it by one message), never
/// beyond [`MAX_RECORD_BYTES`]. Every read path (streaming and indexed) applies it.
pub fn content_limit(record_limit: u64) -> u64 {
    record_limit
        .saturating_add(MIN_RECORD_LIMIT)
        .min(MAX_RECORD_BYTES)
}
/// `, a message` etc. for the opcodes of MCAP records (empty for unknown ones).
pub(crate) fn mcap_record_name(opcode: u8) -> &'static str {
    use mcap::records::op;
    match opcode {
        op::HEADER => ", a header",
        op::FOOTER => ", a footer",
        op::SCHEMA => ", a schema",
        op::CHANNEL => ", a channel",
        op::MESSAGE => ", a message",
        op::CHUNK => ", a chunk",
        op::MESSAGE_INDEX => ", a message index",
        op::CHUNK_INDEX => ", a chunk index",
        op::ATTACHMENT => ", an attachment",
        op::ATTACHMENT_INDEX => ", an attachment index",
        op::STATISTICS => ", statistics",
        op::METADATA => ", metadata",
        op::METADATA_INDEX => ", a metadata index",
        op::SUMMARY_OFFSET => ", a summary offset",
        op::DATA_END => ", a data end",
        _ => "",
    }
}

/// Why the source stopped.
#[derive(Debug)]
pub(crate) enum SourceError {
    /// The `mcap` reader's own error (I/O, EOF, CRC, framing).
    Mcap(McapError),
    /// A record whose content contradicts its own length (see [`check_record`]).
    Record {
        /// The record's opcode.
        opcode: u8,
        /// What is wrong.
        detail: String,
    },
    /// Damage after the data end record, in the summary section: every message of the
    /// data section was read (the words of the error that stopped the reading).
    Summary(String),
}

impl std::fmt::Display for SourceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceError::Mcap(e) => write!(f, "{e}"),
            SourceError::Record { opcode, detail } => write!(
                f,
                "a record (opcode {opcode:#04x}{}): {detail}",
                mcap_record_name(*opcode)
            ),
            SourceError::Summary(detail) => write!(f, "{detail}"),
        }
    }
}

/// The messages of an MCAP byte stream of `len` bytes (None: unknown), every record
/// bounded and checked as [`FrameReader`](super::FrameReader) reads them.
pub(crate) fn messages<R: Read>(source: R, len: Option<u64>) -> Source<Framed<R>> {
    Source::new(Framed::new(source, record_limit(len)), mcap_options(len))
}

impl SourceError {
    /// True when the stream was cut (it ended mid-record), not damaged: what a crash or a
    /// full disk leaves, where everything before the cut is sound. A chunk that ends
    /// mid-record is one the end of the file cut (its CRC cleared by [`Framed`]): a whole
    /// chunk's records were checked against its CRC, or against its length when it is
    /// stored uncompressed, before any of them was read. The same classes as
    /// [`FormatError::Truncated`](crate::format::FormatError) on the replay path.
    pub(crate) fn is_truncation(&self) -> bool {
        match self {
            SourceError::Mcap(McapError::UnexpectedEof | McapError::UnexpectedEoc) => true,
            SourceError::Mcap(McapError::Io(e)) => e.kind() == std::io::ErrorKind::UnexpectedEof,
            _ => false,
        }
    }
}

/// Messages of an MCAP byte stream in file order; nothing after the first error.
pub(crate) struct Source<R> {
    source: R,
    reader: LinearReader,
    channels: ChannelAccumulator<'static>,
    past_data_end: bool,
    done: bool,
}

impl<R: Read> Source<R> {
    pub(crate) fn new(source: R, options: LinearReaderOptions) -> Self {
        Source {
            source,
            reader: LinearReader::new_with_options(options.with_emit_chunks(false)),
            channels: ChannelAccumulator::default(),
            past_data_end: false,
            done: false,
        }
    }

    fn fail(&mut self, e: SourceError) -> Option<Result<Message<'static>, SourceError>> {
        self.done = true;
        Some(Err(e))
    }
}

impl<R: Read> Iterator for Source<R> {
    type Item = Result<Message<'static>, SourceError>;

    /// The next message; an error past the data end record is [`SourceError::Summary`]
    /// (the data section was read whole; a cut, a flipped byte or a stray record there
    /// loses nothing).
    fn next(&mut self) -> Option<Self::Item> {
        match self.next_record() {
            Some(Err(e)) if self.past_data_end => Some(Err(SourceError::Summary(e.to_string()))),
            other => other,
        }
    }
}

impl<R: Read> Source<R> {
    fn next_record(&mut self) -> Option<Result<Message<'static>, SourceError>> {
        if self.done {
            return None;
        }
        loop {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => return self.fail(SourceError::Mcap(e)),
                Some(Ok(event)) => event,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    let n = loop {
                        match self.source.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => {
                                self.done = true;
                                let framing = e
                                    .get_ref()
                                    .and_then(|x| x.downcast_ref::<ChunkFraming>())
                                    .map(|f| (f.0.clone(), f.1));
                                return Some(Err(match framing {
                                    Some((detail, opcode)) => {
                                        SourceError::Record { opcode, detail }
                                    }
                                    None => SourceError::Mcap(e.into()),
                                }));
                            }
                        }
                    };
                    self.reader.notify_read(n);
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            if opcode == op::DATA_END {
                // The summary repeats schemas and channels: they are parsed, not re-checked.
                self.past_data_end = true;
                continue;
            }
            if let Err(m) = check_record(opcode, data) {
                self.done = true;
                return Some(Err(SourceError::Record {
                    opcode,
                    detail: m.to_string(),
                }));
            }
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => {
                    self.done = true;
                    return Some(Err(SourceError::Mcap(e)));
                }
            };
            let res = match record {
                // A valid file has none; one here would be dropped without a word.
                Record::Message { .. } if self.past_data_end => Err(SourceError::Record {
                    opcode,
                    detail: "a message after the data end record".into(),
                }),
                _ if self.past_data_end => continue,
                Record::Schema { header, data } => self
                    .channels
                    .add_schema(header, Cow::Owned(data.into_owned()))
                    .map_err(SourceError::Mcap),
                Record::Channel(c) => self.channels.add_channel(c).map_err(SourceError::Mcap),
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(header.channel_id) else {
                        let e = McapError::UnknownChannel(header.sequence, header.channel_id);
                        return self.fail(SourceError::Mcap(e));
                    };
                    return Some(Ok(Message {
                        channel,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data: Cow::Owned(data.into_owned()),
                    }));
                }
                _ => continue,
            };
            if let Err(e) = res {
                return self.fail(e);
            }
        }
    }
}

/// The error [`Framed`] returns through `Read` for a chunk whose records do not fit it.
#[derive(Debug)]
struct ChunkFraming(String, u8);

impl std::fmt::Display for ChunkFraming {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ChunkFraming {}

/// A [`Read`] adapter that follows the top-level record framing of the bytes it hands
/// out and checks, before an uncompressed chunk is handed over, that its records tile
/// it exactly: `mcap` 0.26 subtracts each inner record's claimed length from the
/// chunk's remaining bytes unchecked (an overflow, a panic where overflow checks are
/// on, a reader lost in the file where not). Compressed chunks are checked by the
/// decompressor's bounds; everything else passes through unbuffered.
pub(crate) struct Framed<R> {
    inner: R,
    /// Chunks longer than this pass through unchecked (the `mcap` reader refuses them).
    limit: u64,
    started: bool,
    /// Examined bytes waiting to be handed out.
    buf: Vec<u8>,
    at: usize,
    /// Bytes of the current record to pass through unexamined.
    through: u64,
    /// After the footer or a cut header: everything passes through.
    raw: bool,
}

impl<R: Read> Framed<R> {
    pub(crate) fn new(inner: R, limit: u64) -> Self {
        Framed {
            inner,
            limit,
            started: false,
            buf: Vec::new(),
            at: 0,
            through: 0,
            raw: false,
        }
    }

    /// Appends up to `n` bytes (fewer only at the end of the source); true when all came.
    fn fill(&mut self, n: usize) -> std::io::Result<bool> {
        let want = self.buf.len() + n;
        while self.buf.len() < want {
            let got = (&mut self.inner)
                .take((want - self.buf.len()) as u64)
                .read_to_end(&mut self.buf)?;
            if got == 0 {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// A chunk the end of the source cut: its CRC (header bytes 33..37 of `buf`) is
    /// cleared, since no CRC can be checked of part of a chunk, and the rest passes
    /// through as it comes.
    fn cut_chunk(&mut self) {
        if let Some(crc) = self.buf.get_mut(33..37) {
            crc.fill(0);
        }
        self.raw = true;
    }

    /// Reads the next record's framing into `buf` (and the whole record content when it
    /// is a chunk: an uncompressed one is then checked).
    fn next_record(&mut self) -> std::io::Result<()> {
        if !self.started {
            self.started = true;
            if !self.fill(8)? {
                self.raw = true;
            }
            return Ok(());
        }
        if !self.fill(9)? {
            self.raw = true;
            return Ok(());
        }
        let op = self.buf[0];
        let len = u64::from_le_bytes(self.buf[1..9].try_into().unwrap_or_default());
        // No MCAP record has opcode 0 (0x01-0x7F are the format's, 0x80-0xFF
        // extensions'): bytes zeroed from here (a preallocated or wiped file) would
        // otherwise read as gigabytes of 9-byte unknown records, skipped one by one.
        if op == 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                ChunkFraming(
                    "opcode 0x00, which no MCAP record has (the bytes from here are not records: zeroed or overwritten)".into(),
                    0,
                ),
            ));
        }
        if op == op::FOOTER {
            self.raw = true;
            return Ok(());
        }
        // Chunk header: start, end, uncompressed size, CRC, compression (u32 + bytes),
        // records (u64 + bytes).
        if op != op::CHUNK || !(40..=self.limit).contains(&len) {
            self.through = len;
            return Ok(());
        }
        if !self.fill(32)? {
            self.raw = true;
            return Ok(());
        }
        // The declared uncompressed size is checked before a byte is inflated, whatever
        // the chunk's CRC field says (`mcap` checks it only for a chunk with a CRC, and
        // a CRC of 0 means none): a small file whose chunk claims gigabytes of zeros is
        // refused here, not after seconds of decompressing records of nothing.
        let usize_claimed = u64::from_le_bytes(self.buf[25..33].try_into().unwrap_or_default());
        let content_limit = content_limit(self.limit);
        if usize_claimed > content_limit {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                ChunkFraming(format!(
                    "a chunk claims {usize_claimed} bytes uncompressed, more than the limit of {content_limit} bytes for a chunk's content (the record limit plus {MIN_RECORD_LIMIT} bytes: one writer chunk of slack)"
                ), op::CHUNK),
            ));
        }
        let clen = u64::from(u32::from_le_bytes(
            self.buf[37..41].try_into().unwrap_or_default(),
        ));
        if clen != 0 {
            // The whole chunk (bounded by the limit above) before any of it goes on: a
            // whole chunk is checked against its CRC by `mcap` before it yields a
            // message, and one cut by the end of the file cannot be, so its CRC is
            // cleared and what it holds is read as a truncated file's tail always was.
            if !self.fill((len - 32) as usize)? {
                self.cut_chunk();
            }
            return Ok(());
        }
        if !self.fill(8)? {
            self.cut_chunk();
            return Ok(());
        }
        let rlen = u64::from_le_bytes(self.buf[41..49].try_into().unwrap_or_default());
        let Some(rest) = (len - 40).checked_sub(rlen) else {
            // The records claim more than the chunk: `mcap` reports that itself.
            self.through = len - 40;
            return Ok(());
        };
        if !self.fill(rlen as usize)? {
            self.cut_chunk();
            return Ok(());
        }
        check_tiling(&self.buf[49..]).map_err(|m| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                ChunkFraming(format!("an uncompressed chunk: {m}"), op::CHUNK),
            )
        })?;
        self.through = rest;
        Ok(())
    }
}

impl<R: Read> Read for Framed<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        loop {
            if self.at < self.buf.len() {
                let n = out.len().min(self.buf.len() - self.at);
                out[..n].copy_from_slice(&self.buf[self.at..self.at + n]);
                self.at += n;
                return Ok(n);
            }
            self.buf.clear();
            self.at = 0;
            if self.raw {
                return self.inner.read(out);
            }
            if self.through > 0 {
                let n = out
                    .len()
                    .min(usize::try_from(self.through).unwrap_or(usize::MAX));
                let got = self.inner.read(&mut out[..n])?;
                self.through -= got as u64;
                if got == 0 {
                    self.raw = true;
                }
                return Ok(got);
            }
            self.next_record()?;
        }
    }
}

/// A length field that contradicts the bytes around it: what [`check_tiling`] and
/// [`check_record`] find. Worded to follow the record or chunk it is in ("the chunk at
/// byte N: its ...").
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub(crate) enum Malformed {
    /// A chunk's records end in bytes too few for one more record header.
    #[error("{left} bytes at its end are too few for a record header")]
    ShortHeader {
        /// The bytes left.
        left: usize,
    },
    /// A record inside a chunk claims more bytes than the chunk has left.
    #[error(
        "its record at +{at} (opcode {opcode:#04x}) claims {len} bytes, the chunk has {left} left"
    )]
    RecordPastChunk {
        /// Where the record starts in the chunk's records.
        at: usize,
        /// The record's opcode.
        opcode: u8,
        /// The length it claims.
        len: u64,
        /// The bytes the chunk has after its header.
        left: usize,
    },
    /// A length-prefixed field claims more bytes than its record has left.
    #[error("its {what} claims {len} bytes, the record has {left} left")]
    FieldPastRecord {
        /// The field's length (`name length`, `data length`).
        what: &'static str,
        /// The length it claims.
        len: u64,
        /// The bytes the record has after it.
        left: u64,
    },
    /// An array of fixed-size entries whose byte length is not a multiple of one entry.
    #[error("its {what} is {len} bytes, not a whole number of {entry}-byte entries")]
    PartialEntry {
        /// The array's length field.
        what: &'static str,
        /// The length it gives.
        len: u64,
        /// The size of one entry.
        entry: u64,
    },
}

/// Checks that records (opcode, u64 length, content) fill `b` exactly.
pub(crate) fn check_tiling(b: &[u8]) -> Result<(), Malformed> {
    let mut at = 0usize;
    while at < b.len() {
        let left = b.len() - at;
        if left < 9 {
            return Err(Malformed::ShortHeader { left });
        }
        let len = u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap_or_default());
        if len > (left - 9) as u64 {
            return Err(Malformed::RecordPastChunk {
                at,
                opcode: b[at],
                len,
                left: left - 9,
            });
        }
        at += 9 + len as usize;
    }
    Ok(())
}

/// Walks a record body, checking each length-prefixed field against what is left.
struct Walk<'a> {
    b: &'a [u8],
    at: usize,
}

impl Walk<'_> {
    fn skip(&mut self, n: usize) -> Result<(), Malformed> {
        // A record too short for its fixed fields is left to `parse_record` to report.
        self.at = self.at.saturating_add(n).min(self.b.len());
        Ok(())
    }

    fn prefixed(&mut self, width: usize, what: &'static str) -> Result<(), Malformed> {
        let Some(raw) = self.b.get(self.at..self.at + width) else {
            self.at = self.b.len();
            return Ok(());
        };
        let mut le = [0u8; 8];
        le[..width].copy_from_slice(raw);
        let len = u64::from_le_bytes(le);
        self.at += width;
        let left = (self.b.len() - self.at) as u64;
        if len > left {
            return Err(Malformed::FieldPastRecord { what, len, left });
        }
        self.at += len as usize;
        Ok(())
    }

    /// A byte-length-prefixed array of fixed-size entries: `mcap` reads entries while
    /// fewer than the length's bytes are consumed, so a length that is not a whole number
    /// of entries makes it read past the array, and every later field (a string length,
    /// in a chunk index) from the wrong place.
    fn entries(&mut self, entry: u64, what: &'static str) -> Result<(), Malformed> {
        let Some(raw) = self.b.get(self.at..self.at + 4) else {
            self.at = self.b.len();
            return Ok(());
        };
        let len = u64::from(u32::from_le_bytes(raw.try_into().unwrap_or_default()));
        if len % entry != 0 {
            return Err(Malformed::PartialEntry { what, len, entry });
        }
        self.prefixed(4, what)
    }

    fn string(&mut self, what: &'static str) -> Result<(), Malformed> {
        self.prefixed(4, what)
    }

    /// A map of strings to strings: the map's byte length, then each key and value.
    fn string_map(&mut self, what: &'static str) -> Result<(), Malformed> {
        let start = self.at + 4;
        self.prefixed(4, what)?;
        let mut inner = Walk {
            b: &self.b[start.min(self.at)..self.at],
            at: 0,
        };
        while inner.at < inner.b.len() {
            inner.string(what)?;
            inner.string(what)?;
        }
        Ok(())
    }
}

/// Checks every string, map and byte-array length inside a record against the bytes
/// the record has, for the record types of MCAP (others pass: `parse_record` keeps
/// them as opaque bytes). `Err` says which field claims how much.
pub(crate) fn check_record(opcode: u8, body: &[u8]) -> Result<(), Malformed> {
    let mut w = Walk { b: body, at: 0 };
    match opcode {
        op::HEADER => {
            w.string("profile length")?;
            w.string("library length")
        }
        op::SCHEMA => {
            w.skip(2)?;
            w.string("name length")?;
            w.string("encoding length")?;
            w.prefixed(4, "data length")
        }
        op::CHANNEL => {
            w.skip(4)?;
            w.string("topic length")?;
            w.string("message encoding length")?;
            w.string_map("metadata length")
        }
        // A chunk is parsed as a record only where it does not belong (inside a chunk).
        op::CHUNK => {
            w.skip(28)?;
            w.string("compression length")?;
            w.prefixed(8, "records length")
        }
        op::MESSAGE_INDEX => {
            w.skip(2)?;
            w.entries(16, "records length")
        }
        op::CHUNK_INDEX => {
            w.skip(32)?;
            w.entries(10, "message index offsets length")?;
            w.skip(8)?;
            w.string("compression length")
        }
        op::ATTACHMENT => {
            w.skip(16)?;
            w.string("name length")?;
            w.string("media type length")?;
            w.prefixed(8, "data length")
        }
        op::ATTACHMENT_INDEX => {
            w.skip(40)?;
            w.string("name length")?;
            w.string("media type length")
        }
        op::STATISTICS => {
            w.skip(42)?;
            w.entries(10, "channel message counts length")
        }
        op::METADATA => {
            w.string("name length")?;
            w.string_map("metadata length")
        }
        op::METADATA_INDEX => {
            w.skip(16)?;
            w.string("name length")
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &[u8], claimed: u32) -> Vec<u8> {
        let mut v = claimed.to_le_bytes().to_vec();
        v.extend_from_slice(s);
        v
    }

    #[test]
    fn string_lengths_past_the_record_are_named() {
        let mut ok = string(b"stagecal", 8);
        ok.extend(string(b"lib", 3));
        assert_eq!(check_record(op::HEADER, &ok), Ok(()));
        let mut bad = string(b"stagecal", 8);
        bad.extend(string(b"lib", u32::MAX));
        let e = check_record(op::HEADER, &bad).unwrap_err().to_string();
        assert!(e.contains("library length claims 4294967295 bytes"), "{e}");
        assert!(e.contains("has 3 left"), "{e}");
    }

    #[test]
    fn arrays_of_fixed_entries_must_hold_whole_entries() {
        // A chunk index whose offsets map claims 25 bytes (2.5 entries of 10): `mcap`
        // would read 30 and take the compression length from the wrong place.
        let mut b = vec![0u8; 32];
        b.extend_from_slice(&25u32.to_le_bytes());
        b.extend_from_slice(&[0u8; 25]);
        b.extend_from_slice(&[0u8; 8]);
        b.extend_from_slice(&string(b"", 0));
        b.extend_from_slice(&[0u8; 16]);
        let e = check_record(op::CHUNK_INDEX, &b).unwrap_err().to_string();
        assert!(e.contains("whole number of 10-byte entries"), "{e}");
        // 20 bytes (two entries) is fine.
        let mut b = vec![0u8; 32];
        b.extend_from_slice(&20u32.to_le_bytes());
        b.extend_from_slice(&[0u8; 20]);
        b.extend_from_slice(&[0u8; 8]);
        b.extend_from_slice(&string(b"", 0));
        b.extend_from_slice(&[0u8; 16]);
        check_record(op::CHUNK_INDEX, &b).unwrap();
        // Message index entries are 16 bytes.
        let mut m = vec![0u8; 2];
        m.extend_from_slice(&24u32.to_le_bytes());
        m.extend_from_slice(&[0u8; 24]);
        assert!(check_record(op::MESSAGE_INDEX, &m).is_err());
    }

    #[test]
    fn map_entries_are_checked_inside_the_map() {
        // Channel: id, schema id, topic, encoding, then a map of one entry whose value
        // claims more than the map holds (but less than the record).
        let mut body = vec![1, 0, 1, 0];
        body.extend(string(b"/t", 2));
        body.extend(string(b"json", 4));
        let mut entry = string(b"k", 1);
        entry.extend(string(b"v", 9));
        body.extend((entry.len() as u32).to_le_bytes());
        body.extend(&entry);
        body.extend([0u8; 16]);
        let e = check_record(op::CHANNEL, &body).unwrap_err().to_string();
        assert!(e.contains("metadata length claims 9 bytes"), "{e}");
    }
}
