//! The summary section of an MCAP file, read by our own bounded parser: the footer,
//! the summary CRC, then every record of the summary checked against its own length
//! ([`check_record`](super::reader::check_record)) before `mcap::parse_record` sees it.
//!
//! Why not `mcap::sans_io::SummaryReader`: it follows the summary offsets wherever they
//! point and parses strings through `binrw`, which reserves a string's claimed length
//! (an untrusted `u32`, up to 4 GiB) before reading it; fuzzed files made it allocate
//! 1.9–4 GiB for a file of a few kilobytes. Here nothing larger than the file is ever
//! allocated: the summary is read once, as one slice of the file, and every record in
//! it is bounded by that slice. The summary offsets are not needed (they index records
//! of that same slice) and are not followed.

use super::reader::{check_record, Malformed};
use super::FormatError;
use mcap::records::{op, ChunkIndex, Record, Statistics};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The MCAP magic, at both ends of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Footer record: opcode, length, summary start, summary offset start, summary CRC.
const FOOTER: u64 = 1 + 8 + 8 + 8 + 4;

/// What the summary section says (the records format v1 uses; attachments and
/// metadata indexes are counted, not kept).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// The statistics record, if the summary has one.
    pub stats: Option<Statistics>,
    /// Every chunk index, in file order.
    pub chunk_indexes: Vec<ChunkIndex>,
    /// The channel records, in file order.
    pub channels: Vec<mcap::records::Channel>,
    /// The schema records (header and data), in file order.
    pub schemas: Vec<(mcap::records::SchemaHeader, Vec<u8>)>,
    /// Where the summary section starts (the data section ends there), byte.
    pub start: u64,
    /// Attachment and metadata index records (ignored by stagecal).
    pub other_indexes: u64,
}

/// Why a file has no usable summary (kept for `info`'s wording and for tests).
#[derive(Debug, Clone, PartialEq)]
pub enum NoSummary {
    /// Shorter than a header magic, a footer and a trailing magic.
    TooShort,
    /// The last 8 bytes are not the MCAP magic, or no footer record precedes them: a
    /// live or truncated file.
    NoFooter,
    /// The footer says the writer wrote no summary (summary start 0).
    NotWritten,
    /// The footer or the summary contradicts itself; says how.
    Damaged(String),
}

/// Reads the summary section of a file: `Ok(None)` when it has none or it is damaged
/// (no footer, a footer pointing outside the file, a CRC mismatch, a record that does
/// not fit), which callers treat alike: the file must be read from its data section.
pub fn read_summary(path: &Path) -> Result<Option<Summary>, FormatError> {
    Ok(read_summary_why(path)?.ok())
}

/// [`read_summary`], saying why there is no summary.
pub fn read_summary_why(path: &Path) -> Result<Result<Summary, NoSummary>, FormatError> {
    let name = path.display().to_string();
    let io = |source| FormatError::Io {
        path: name.clone(),
        source,
    };
    // A stream (a FIFO, a device) has no end to seek to: read once, in order, by the
    // caller. Opened without blocking, so a FIFO nobody writes never waits here.
    let (mut f, kind) = crate::datadir::inputs::open_recording(path).map_err(io)?;
    if kind == crate::datadir::inputs::Kind::Stream {
        return Ok(Err(NoSummary::TooShort));
    }
    let size = f.metadata().map_err(io)?.len();
    let Some(footer_at) = size.checked_sub(FOOTER + 8).filter(|&a| a >= 8) else {
        return Ok(Err(NoSummary::TooShort));
    };
    let mut tail = [0u8; (FOOTER + 8) as usize];
    f.seek(SeekFrom::Start(footer_at)).map_err(io)?;
    f.read_exact(&mut tail).map_err(io)?;
    let u64_at = |k: usize| u64::from_le_bytes(tail[k..k + 8].try_into().unwrap_or_default());
    if &tail[FOOTER as usize..] != MAGIC || tail[0] != op::FOOTER || u64_at(1) != FOOTER - 9 {
        return Ok(Err(NoSummary::NoFooter));
    }
    let (start, offsets_at) = (u64_at(9), u64_at(17));
    let crc = u32::from_le_bytes(tail[25..29].try_into().unwrap_or_default());
    if start == 0 {
        return Ok(Err(NoSummary::NotWritten));
    }
    if start < 8 || start > footer_at {
        return Ok(Err(NoSummary::Damaged(format!(
            "the footer puts the summary at byte {start}, outside the data (8..{footer_at})"
        ))));
    }
    if offsets_at != 0 && (offsets_at < start || offsets_at > footer_at) {
        return Ok(Err(NoSummary::Damaged(format!(
            "the footer puts the summary offsets at byte {offsets_at}, outside the summary \
             ({start}..{footer_at})"
        ))));
    }
    // Bounded by the file: start..footer_at lies inside it.
    let mut bytes = Vec::new();
    f.seek(SeekFrom::Start(start)).map_err(io)?;
    f.by_ref()
        .take(footer_at - start)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 != footer_at - start {
        return Ok(Err(NoSummary::Damaged("the file shrank while read".into())));
    }
    if crc != 0 {
        // Summary CRC: the summary through the footer's summary offset start field.
        let mut h = crc32fast::Hasher::new();
        h.update(&bytes);
        h.update(&tail[..25]);
        let got = h.finalize();
        if got != crc {
            return Ok(Err(NoSummary::Damaged(format!(
                "summary CRC {got:#010x}, footer says {crc:#010x}"
            ))));
        }
    }
    Ok(parse_records(&bytes)
        .map(|s| Summary { start, ..s })
        .map_err(|e| NoSummary::Damaged(e.to_string())))
}

/// A record of the summary section that cannot be used ([`NoSummary::Damaged`] says
/// it). `at` is the record's place in the section, byte.
#[derive(Debug, thiserror::Error)]
enum BadSummaryRecord {
    /// The section ends inside a record header.
    #[error("a record at summary byte {at} has no length")]
    NoLength {
        /// Where.
        at: usize,
    },
    /// A record claims more bytes than the section has left.
    #[error(
        "a record (opcode {opcode:#04x}) at summary byte {at} claims {len} bytes, {left} remain"
    )]
    PastEnd {
        /// The record's opcode.
        opcode: u8,
        /// Where.
        at: usize,
        /// The length it claims.
        len: u64,
        /// The bytes left after its header.
        left: usize,
    },
    /// A record's length fields contradict it.
    #[error("record (opcode {opcode:#04x}) at summary byte {at}: {problem}")]
    Malformed {
        /// The record's opcode.
        opcode: u8,
        /// Where.
        at: usize,
        /// What is wrong.
        #[source]
        problem: Malformed,
    },
    /// `mcap` cannot parse a record.
    #[error("record (opcode {opcode:#04x}) at summary byte {at}: {source}")]
    Unparsable {
        /// The record's opcode.
        opcode: u8,
        /// Where.
        at: usize,
        /// Why.
        #[source]
        source: mcap::McapError,
    },
    /// A second statistics record (which one holds?).
    #[error("a second statistics record at summary byte {at}")]
    SecondStatistics {
        /// Where.
        at: usize,
    },
    /// A record only the data section may hold.
    #[error("a data-section record (opcode {opcode:#04x}) at summary byte {at}")]
    DataRecord {
        /// The record's opcode.
        opcode: u8,
        /// Where.
        at: usize,
    },
}

/// Parses the records of a summary section, each checked before it is parsed.
fn parse_records(mut rest: &[u8]) -> Result<Summary, BadSummaryRecord> {
    let mut s = Summary::default();
    let mut at = 0usize;
    while let Some((&opcode, tail)) = rest.split_first() {
        let len = tail
            .get(..8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or_default()))
            .ok_or(BadSummaryRecord::NoLength { at })?;
        let body = usize::try_from(len)
            .ok()
            .and_then(|n| tail[8..].get(..n))
            .ok_or(BadSummaryRecord::PastEnd {
                opcode,
                at,
                len,
                left: tail.len() - 8,
            })?;
        check_record(opcode, body).map_err(|problem| BadSummaryRecord::Malformed {
            opcode,
            at,
            problem,
        })?;
        let record = mcap::parse_record(opcode, body)
            .map_err(|source| BadSummaryRecord::Unparsable { opcode, at, source })?;
        match record {
            Record::Statistics(_) if s.stats.is_some() => {
                return Err(BadSummaryRecord::SecondStatistics { at })
            }
            Record::Statistics(st) => s.stats = Some(st),
            Record::ChunkIndex(ci) => s.chunk_indexes.push(ci),
            Record::Channel(c) => s.channels.push(c),
            Record::Schema { header, data } => s.schemas.push((header, data.into_owned())),
            Record::AttachmentIndex(_) | Record::MetadataIndex(_) => s.other_indexes += 1,
            Record::Message { .. } | Record::Chunk { .. } | Record::Header(_) => {
                return Err(BadSummaryRecord::DataRecord { opcode, at })
            }
            _ => {}
        }
        let used = 1 + 8 + body.len();
        at += used;
        rest = &rest[used..];
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A small indexed file from the `mcap` writer: one schema, one channel, three
    /// messages in one chunk.
    fn file() -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let s = w.add_schema("S", "jsonschema", b"{}").unwrap();
        let c = w.add_channel(s, "/t", "json", &Default::default()).unwrap();
        for t in 1..=3u64 {
            let h = mcap::records::MessageHeader {
                channel_id: c,
                sequence: t as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&h, b"{}").unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    fn read(bytes: &[u8]) -> Result<Summary, NoSummary> {
        let mut t = tempfile::NamedTempFile::new().unwrap();
        t.write_all(bytes).unwrap();
        read_summary_why(t.path()).unwrap()
    }

    #[test]
    fn a_written_summary_is_read_whole() {
        let s = read(&file()).unwrap();
        assert_eq!(s.stats.as_ref().map(|st| st.message_count), Some(3));
        assert_eq!(s.chunk_indexes.len(), 1);
        let c = &s.channels[..];
        assert_eq!(c.len(), 1);
        assert_eq!((c[0].id, &c[0].topic[..], c[0].schema_id), (1, "/t", 1));
        assert_eq!(s.schemas.len(), 1);
        assert_eq!((s.schemas[0].0.id, &s.schemas[0].0.name[..]), (1, "S"));
        assert_eq!(&s.schemas[0].1[..], b"{}");
        // The same as the `mcap` crate's reader says.
        let theirs = mcap::Summary::read(&file()).unwrap().unwrap();
        assert_eq!(s.stats, theirs.stats);
        assert_eq!(s.chunk_indexes, theirs.chunk_indexes);
    }

    #[test]
    fn no_footer_no_summary_and_damage_are_told_apart() {
        let f = file();
        assert_eq!(read(&f[..f.len() - 1]), Err(NoSummary::NoFooter));
        assert_eq!(read(&f[..20]), Err(NoSummary::TooShort));
        // A flipped bit inside the summary: the CRC says so.
        let mut g = f.clone();
        let at = g.len() - 8 - 29 - 10;
        g[at] ^= 1;
        assert!(
            matches!(read(&g), Err(NoSummary::Damaged(d)) if d.contains("CRC")),
            "{:?}",
            read(&g)
        );
        // Summary start outside the file.
        let mut h = f.clone();
        let s = h.len() - 8 - 29 + 9;
        h[s..s + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(read(&h), Err(NoSummary::Damaged(d)) if d.contains("outside")));
    }

    #[test]
    fn a_string_claiming_gigabytes_is_damage_not_an_allocation() {
        // Rewrite the summary's schema name length to 4 GiB − 1 and fix the CRC, so
        // only the length check can refuse it.
        let mut f = file();
        let footer_at = f.len() - 8 - 29;
        let start = u64::from_le_bytes(f[footer_at + 9..footer_at + 17].try_into().unwrap());
        let start = start as usize;
        assert_eq!(f[start], op::SCHEMA);
        // opcode, length, id (2), then the name length.
        let name_len = start + 1 + 8 + 2;
        f[name_len..name_len + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let mut h = crc32fast::Hasher::new();
        h.update(&f[start..footer_at + 25]);
        let crc = h.finalize();
        f[footer_at + 25..footer_at + 29].copy_from_slice(&crc.to_le_bytes());
        match read(&f) {
            Err(NoSummary::Damaged(d)) => assert!(d.contains("name length"), "{d}"),
            other => panic!("{other:?}"),
        }
    }
}
