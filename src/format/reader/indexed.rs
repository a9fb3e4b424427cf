//! The indexed message source under [`FrameReader`](super::FrameReader): a file with a
//! summary is read through its chunk indexes in log-time order, so files whose chunks
//! overlap in time (other MCAP tools write each topic in turn, or flush topics to
//! separate chunks) replay as well as the files stagecal writes.
//!
//! Chunks are loaded in the order of their first log time; a message is released once
//! no chunk still to be loaded can start before it. Memory is the chunks that overlap
//! in time, not the file: one chunk for the files stagecal writes, one per topic for a
//! file written topic by topic. Ties in log time keep file order (chunk offset, then
//! the record's place in its chunk), the order the streaming source gives, so the same
//! recording in any layout gives the same frames.
//!
//! Every chunk is checked as the streaming source checks it: its record and the chunk
//! index agree, lengths are bounded by the file ([`record_limit`](super::record_limit)),
//! the decompressed size and CRC match, the records tile the chunk, every message lies
//! inside its index's time range. A file on which the plan cannot be trusted (chunks
//! outside the data section or overlapping in bytes, a message outside every chunk) is
//! read by the streaming source instead, which reports what is wrong with it.
//!
//! Chunks are independent, so reading, decompressing and checking them (most of the
//! cost of reading a recording) runs ahead on worker threads ([`decode_workers`]): worker
//! `w` of `n` fetches chunks `w, w + n, …` of the load order into a bounded channel of
//! its own (two chunks), and the reader takes them back in load order, so the messages
//! and the first error come out exactly as one thread would give them. Decompressed
//! buffers go back to the workers for reuse. Memory: at most three chunks a worker
//! besides the overlapping ones.
//!
//! Why not `mcap::sans_io::IndexedReader`: it neither checks chunk CRCs nor reads the
//! schema and channel records inside chunks, and the summary it starts from comes from
//! the crate's summary reader (see [`crate::format::summary`]).

use super::source::{check_record, check_tiling, Malformed, SourceError};
use crate::format::summary::Summary;
use mcap::read::ChannelAccumulator;
use mcap::records::{op, ChunkIndex, Record};
use mcap::Message;
use std::borrow::Cow;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Worker threads fetching chunks ahead of the reader: one per core beyond the one the
/// reader's consumer (the aligner) needs, at least one, at most four (decompression
/// stops being the bottleneck well before that).
pub fn decode_workers() -> usize {
    std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .saturating_sub(1)
        .clamp(1, 4)
}

/// Chunks each worker may have fetched ahead of the reader.
const AHEAD: usize = 2;

/// What a worker hands back for one chunk: its checked, decompressed records.
type Fetched = Result<Vec<u8>, ChunkError>;

/// Why a chunk of an indexed read cannot be used: the detail of the
/// [`SourceError::Record`] the read ends with.
#[derive(Debug, thiserror::Error)]
enum ChunkError {
    /// The chunk index gives a chunk longer than a record may be.
    #[error("the chunk at byte {at} is {len} bytes, more than the limit of {limit} for a record")]
    TooLarge {
        /// Where the chunk starts, byte.
        at: u64,
        /// The chunk record's content, bytes.
        len: u64,
        /// The record limit.
        limit: u64,
    },
    /// No chunk record of the indexed length is where the index points.
    #[error("the chunk index points at byte {at}, where no chunk of {len} bytes is")]
    Missing {
        /// Where the index points, byte.
        at: u64,
        /// The chunk's length in the index, bytes.
        len: u64,
    },
    /// The file could not be read there.
    #[error("{0}")]
    Read(#[source] std::io::Error),
    /// The chunk record's own length fields, or its records' tiling, are wrong.
    #[error("the chunk at byte {at}: {problem}")]
    Malformed {
        /// Where the chunk starts, byte.
        at: u64,
        /// What is wrong.
        #[source]
        problem: Malformed,
    },
    /// `mcap` cannot parse the chunk record.
    #[error("the chunk at byte {at} cannot be parsed")]
    Unparsable {
        /// Where the chunk starts, byte.
        at: u64,
    },
    /// The chunk claims more content than a chunk may hold.
    #[error("the chunk at byte {at} claims {claimed} bytes uncompressed, more than the limit of {limit} for a chunk's content")]
    ContentTooLarge {
        /// Where the chunk starts, byte.
        at: u64,
        /// Its header's uncompressed size.
        claimed: u64,
        /// The content limit.
        limit: u64,
    },
    /// Its content cannot be decompressed.
    #[error("the chunk at byte {at}: {source}")]
    Decompress {
        /// Where the chunk starts, byte.
        at: u64,
        /// Why.
        #[source]
        source: DecompressError,
    },
    /// Its content decompresses to another size than its header says.
    #[error("the chunk at byte {at} decompresses to {got} bytes, its header says {size}")]
    SizeMismatch {
        /// Where the chunk starts, byte.
        at: u64,
        /// The bytes decompressed.
        got: usize,
        /// Its header's uncompressed size.
        size: usize,
    },
    /// Its content's CRC is not its header's.
    #[error("the chunk at byte {at} has CRC {got:#010x}, its header says {header:#010x}")]
    Crc {
        /// Where the chunk starts, byte.
        at: u64,
        /// The content's CRC.
        got: u32,
        /// The header's.
        header: u32,
    },
    /// The worker fetching the chunk ended without handing it over.
    #[error("the chunk at byte {at}: its reader thread stopped")]
    WorkerStopped {
        /// Where the chunk starts, byte.
        at: u64,
    },
    /// A record inside the chunk cannot be used.
    #[error("the chunk at byte {at}, record at +{off}: {problem}")]
    Record {
        /// Where the chunk starts, byte.
        at: u64,
        /// Where the record starts in the chunk's content.
        off: usize,
        /// What is wrong.
        #[source]
        problem: RecordProblem,
    },
}

/// What is wrong with a record inside a chunk ([`ChunkError::Record`]).
#[derive(Debug, thiserror::Error)]
enum RecordProblem {
    /// A schema or channel record whose lengths contradict it.
    #[error("{0}")]
    Malformed(#[source] Malformed),
    /// `mcap` refused a schema or channel record.
    #[error("{0}")]
    Mcap(#[source] mcap::McapError),
    /// A message record too short for its header.
    #[error("a message of {0} bytes, shorter than its header")]
    ShortMessage(usize),
    /// A message outside the time range its chunk index gives.
    #[error("a message at log time {t} ns, outside the chunk index's {start}..{end} ns")]
    OutsideIndex {
        /// The message's log time, ns.
        t: u64,
        /// The index's first message time, ns.
        start: u64,
        /// The index's last.
        end: u64,
    },
    /// A chunk record inside a chunk.
    #[error("a chunk inside a chunk")]
    ChunkInChunk,
}

/// Why a chunk's content cannot be decompressed.
#[derive(Debug, thiserror::Error)]
enum DecompressError {
    /// A compression the MCAP specification does not name.
    #[error("unsupported compression {0:?}")]
    Unsupported(String),
    /// The lz4 decoder could not be set up.
    #[error("{0}")]
    Lz4Decoder(#[source] std::io::Error),
    /// The decompressor failed.
    #[error("{compression} decompression: {source}")]
    Failed {
        /// The compression.
        compression: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// A message waiting in a loaded chunk: (log time, chunk offset, record offset, slot).
type Waiting = Reverse<(u64, u64, usize, usize)>;

/// Messages of an indexed file in log-time order; nothing after the first error.
pub(crate) struct Indexed {
    /// Chunk indexes in load order: (message start time, chunk offset).
    chunks: Arc<Vec<ChunkIndex>>,
    next: usize,
    /// Worker `w`'s chunks, in load order (chunk `i` comes from worker `i % n`).
    fetched: Vec<flume::Receiver<Fetched>>,
    /// Emptied chunk buffers, back to the workers.
    free: flume::Sender<Vec<u8>>,
    /// Decompressed chunks and how many of their messages are still waiting.
    slots: Vec<(Vec<u8>, usize)>,
    waiting: BinaryHeap<Waiting>,
    channels: ChannelAccumulator<'static>,
    /// How far into the file the loaded chunks reach (for errors).
    bytes: Arc<AtomicU64>,
    done: bool,
}

impl Indexed {
    /// The indexed plan for `file` (of `len` bytes) and its summary, or None when the
    /// file must be streamed: no chunk indexes, chunks outside the data section or
    /// overlapping one another, a message or chunk between the indexed chunks, or a
    /// record there that does not fit.
    pub(crate) fn plan(
        mut file: File,
        len: u64,
        summary: &Summary,
        limit: u64,
        workers: usize,
        bytes: Arc<AtomicU64>,
    ) -> std::io::Result<Option<Indexed>> {
        if summary.chunk_indexes.is_empty() {
            return Ok(None);
        }
        let data_end = summary.start.min(len);
        let mut by_offset: Vec<&ChunkIndex> = summary.chunk_indexes.iter().collect();
        by_offset.sort_by_key(|c| c.chunk_start_offset);
        let mut channels = ChannelAccumulator::default();
        for (header, data) in &summary.schemas {
            if channels
                .add_schema(header.clone(), Cow::Owned(data.clone()))
                .is_err()
            {
                return Ok(None);
            }
        }
        for c in &summary.channels {
            if channels.add_channel(c.clone()).is_err() {
                return Ok(None);
            }
        }
        // The gaps between chunks (from the end of the magic to the summary): only the
        // records the data section may hold outside chunks, and no message.
        let mut at = 8u64;
        for c in by_offset.iter().map(|c| Some(*c)).chain([None]) {
            let (gap_end, next_at) = match c {
                Some(c) => {
                    let end = c.chunk_start_offset.checked_add(c.chunk_length);
                    match end {
                        Some(end)
                            if c.chunk_start_offset >= at
                                && end <= data_end
                                && c.chunk_length >= 9 =>
                        {
                            (c.chunk_start_offset, end)
                        }
                        _ => return Ok(None),
                    }
                }
                None => (data_end, data_end),
            };
            if !scan_gap(&mut file, at, gap_end, limit, &mut channels)? {
                return Ok(None);
            }
            at = next_at;
        }
        let mut chunks = summary.chunk_indexes.clone();
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        let chunks = Arc::new(chunks);
        let file = Arc::new(file);
        let workers = workers.clamp(1, chunks.len().max(1));
        // Bounded by what can be in flight; a buffer that does not fit is freed.
        let (free, free_rx) = flume::bounded::<Vec<u8>>(workers * (AHEAD + 1));
        let mut fetched = Vec::with_capacity(workers);
        for w in 0..workers {
            let (tx, rx) = flume::bounded::<Fetched>(AHEAD);
            let (file, chunks, free_rx) = (file.clone(), chunks.clone(), free_rx.clone());
            std::thread::Builder::new()
                .name("stagecal-chunks".into())
                .spawn(move || {
                    let mut raw = Vec::new();
                    for ci in chunks.iter().skip(w).step_by(workers) {
                        let buf = free_rx.try_recv().unwrap_or_default();
                        let r = fetch(&file, ci, limit, &mut raw, buf);
                        // An error ends this worker: the reader stops at it.
                        let last = r.is_err();
                        if tx.send(r).is_err() || last {
                            break;
                        }
                    }
                })?;
            fetched.push(rx);
        }
        Ok(Some(Indexed {
            chunks,
            next: 0,
            fetched,
            free,
            slots: Vec::new(),
            waiting: BinaryHeap::new(),
            channels,
            bytes,
            done: false,
        }))
    }

    fn fail(&mut self, e: ChunkError) -> Option<Result<Message<'static>, SourceError>> {
        self.done = true;
        Some(Err(SourceError::Record {
            opcode: op::CHUNK,
            detail: e.to_string(),
        }))
    }

    /// Takes chunk `i` from its worker (read, checked and decompressed there) and
    /// queues its messages.
    fn load(&mut self, i: usize) -> Result<(), ChunkError> {
        let ci = self.chunks[i].clone();
        let at = ci.chunk_start_offset;
        let worker = &self.fetched[i % self.fetched.len()];
        let buf = worker
            .recv()
            .map_err(|_| ChunkError::WorkerStopped { at })??;
        self.bytes
            .fetch_max(at + ci.chunk_length, Ordering::Relaxed);
        let slot = match self.slots.iter().position(|(_, n)| *n == 0) {
            Some(s) => s,
            None => {
                self.slots.push((Vec::new(), 0));
                self.slots.len() - 1
            }
        };
        let old = std::mem::take(&mut self.slots[slot].0);
        if old.capacity() > 0 {
            // Back to the workers; they allocate when none is there.
            let _ = self.free.try_send(old);
        }
        let mut off = 0usize;
        let mut queued = 0usize;
        while off < buf.len() {
            let opcode = buf[off];
            let len = u64::from_le_bytes(buf[off + 1..off + 9].try_into().unwrap_or_default());
            let rec = &buf[off + 9..off + 9 + len as usize];
            let bad = |problem| ChunkError::Record { at, off, problem };
            match opcode {
                op::SCHEMA | op::CHANNEL => {
                    check_record(opcode, rec).map_err(|m| bad(RecordProblem::Malformed(m)))?;
                    let r =
                        mcap::parse_record(opcode, rec).map_err(|e| bad(RecordProblem::Mcap(e)))?;
                    let added = match r {
                        Record::Schema { header, data } => self
                            .channels
                            .add_schema(header, Cow::Owned(data.into_owned())),
                        Record::Channel(c) => self.channels.add_channel(c),
                        _ => Ok(()),
                    };
                    added.map_err(|e| bad(RecordProblem::Mcap(e)))?;
                }
                op::MESSAGE => {
                    // channel id (2), sequence (4), log time (8), publish time (8).
                    if rec.len() < 22 {
                        return Err(bad(RecordProblem::ShortMessage(rec.len())));
                    }
                    let t = u64::from_le_bytes(rec[6..14].try_into().unwrap_or_default());
                    if t < ci.message_start_time || t > ci.message_end_time {
                        return Err(bad(RecordProblem::OutsideIndex {
                            t,
                            start: ci.message_start_time,
                            end: ci.message_end_time,
                        }));
                    }
                    self.waiting.push(Reverse((t, at, off, slot)));
                    queued += 1;
                }
                op::CHUNK => return Err(bad(RecordProblem::ChunkInChunk)),
                _ => {}
            }
            off += 9 + len as usize;
        }
        self.slots[slot] = (buf, queued);
        Ok(())
    }
}

impl Iterator for Indexed {
    type Item = Result<Message<'static>, SourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            let first = self.waiting.peek().map(|Reverse(w)| w.0);
            if let Some(c) = self.chunks.get(self.next) {
                if first.is_none_or(|t| c.message_start_time <= t) {
                    let i = self.next;
                    self.next += 1;
                    if let Err(d) = self.load(i) {
                        return self.fail(d);
                    }
                    continue;
                }
            }
            let Some(Reverse((log_time, _, off, slot))) = self.waiting.pop() else {
                self.done = true;
                return None;
            };
            let (buf, left) = &mut self.slots[slot];
            *left -= 1;
            let len = u64::from_le_bytes(buf[off + 1..off + 9].try_into().unwrap_or_default());
            let rec = &buf[off + 9..off + 9 + len as usize];
            let channel_id = u16::from_le_bytes([rec[0], rec[1]]);
            let sequence = u32::from_le_bytes(rec[2..6].try_into().unwrap_or_default());
            let publish_time = u64::from_le_bytes(rec[14..22].try_into().unwrap_or_default());
            let Some(channel) = self.channels.get(channel_id) else {
                self.done = true;
                return Some(Err(SourceError::Mcap(mcap::McapError::UnknownChannel(
                    sequence, channel_id,
                ))));
            };
            return Some(Ok(Message {
                channel,
                sequence,
                log_time,
                publish_time,
                data: Cow::Owned(rec[22..].to_vec()),
            }));
        }
    }
}

/// Reads chunk `ci` from `file` (into `raw`, reused), checks it as the streaming source
/// would (its record, the index, the size limits, the CRC, the records tiling it) and
/// decompresses it into `buf`: the worker threads' half of [`Indexed::load`].
fn fetch(file: &File, ci: &ChunkIndex, limit: u64, raw: &mut Vec<u8>, mut buf: Vec<u8>) -> Fetched {
    let at = ci.chunk_start_offset;
    let body_len = ci.chunk_length - 9;
    if body_len > limit {
        return Err(ChunkError::TooLarge {
            at,
            len: body_len,
            limit,
        });
    }
    let missing = || ChunkError::Missing {
        at,
        len: ci.chunk_length,
    };
    raw.clear();
    raw.resize(usize::try_from(ci.chunk_length).map_err(|_| missing())?, 0);
    match read_at(file, raw, at) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Err(missing()),
        Err(e) => return Err(ChunkError::Read(e)),
    }
    let raw = &raw[..];
    if raw[0] != op::CHUNK
        || u64::from_le_bytes(raw[1..9].try_into().unwrap_or_default()) != body_len
    {
        return Err(missing());
    }
    let body = &raw[9..];
    let malformed = |problem| ChunkError::Malformed { at, problem };
    check_record(op::CHUNK, body).map_err(malformed)?;
    let Ok(Record::Chunk { header, data }) = mcap::parse_record(op::CHUNK, body) else {
        return Err(ChunkError::Unparsable { at });
    };
    let content_limit = super::source::content_limit(limit);
    if header.uncompressed_size > content_limit {
        return Err(ChunkError::ContentTooLarge {
            at,
            claimed: header.uncompressed_size,
            limit: content_limit,
        });
    }
    let size = header.uncompressed_size as usize;
    buf.clear();
    decompress(&header.compression, &data, size, &mut buf)
        .map_err(|source| ChunkError::Decompress { at, source })?;
    if buf.len() != size {
        return Err(ChunkError::SizeMismatch {
            at,
            got: buf.len(),
            size,
        });
    }
    if header.uncompressed_crc != 0 {
        let got = crc32fast::hash(&buf);
        if got != header.uncompressed_crc {
            return Err(ChunkError::Crc {
                at,
                got,
                header: header.uncompressed_crc,
            });
        }
    }
    check_tiling(&buf).map_err(malformed)?;
    Ok(buf)
}

/// Fills `buf` from `file` at byte `at`, without moving a shared file position (the
/// workers read one file at once).
#[cfg(unix)]
fn read_at(file: &File, buf: &mut [u8], at: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, at)
}

#[cfg(windows)]
fn read_at(file: &File, mut buf: &mut [u8], mut at: u64) -> std::io::Result<()> {
    while !buf.is_empty() {
        match std::os::windows::fs::FileExt::seek_read(file, buf, at)? {
            0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            n => {
                buf = &mut buf[n..];
                at += n as u64;
            }
        }
    }
    Ok(())
}

thread_local! {
    /// The zstd context of a chunk worker thread.
    static ZSTD: std::cell::RefCell<Option<zstd::bulk::Decompressor<'static>>> =
        const { std::cell::RefCell::new(None) };
}

/// Decompresses a chunk's records: `""` (none), `zstd` or `lz4` (frame format), the
/// compressions of the MCAP specification; at most `size` bytes, plus one to notice
/// a chunk longer than its header says.
fn decompress(
    compression: &str,
    data: &[u8],
    size: usize,
    out: &mut Vec<u8>,
) -> Result<(), DecompressError> {
    let cap = size as u64 + 1;
    // The whole chunk at once (its size is bounded by the caller's limit): growing the
    // buffer as it fills copies it over and over.
    out.reserve((size + 1).saturating_sub(out.len()));
    let r = match compression {
        "" => {
            out.extend_from_slice(&data[..data.len().min(size + 1)]);
            Ok(())
        }
        // In one call, straight into the buffer's spare capacity: the streaming decoder
        // behind `read_to_end` zeroed the buffer first and copied through its window,
        // a tenth of a full-rate replay's decompression. A content larger than the
        // buffer is zstd's error; a smaller one the caller's size check. One context
        // per thread (the chunk workers), reused from chunk to chunk.
        "zstd" => ZSTD.with(|z| {
            let mut z = z.borrow_mut();
            let d = match &mut *z {
                Some(d) => d,
                empty => empty.insert(zstd::bulk::Decompressor::new()?),
            };
            d.decompress_to_buffer(data, out).map(|_| ())
        }),
        "lz4" => lz4::Decoder::new(data)
            .map_err(DecompressError::Lz4Decoder)?
            .take(cap)
            .read_to_end(out)
            .map(|_| ()),
        other => return Err(DecompressError::Unsupported(other.to_string())),
    };
    r.map_err(|source| DecompressError::Failed {
        compression: compression.to_string(),
        source,
    })
}

/// Reads the record headers from `from` to `to` (a gap between chunks): true when they
/// tile it with records a data section may hold outside chunks (schemas and channels
/// are added to `channels`), false at a message, a chunk, or a record that does not fit.
fn scan_gap(
    file: &mut File,
    from: u64,
    to: u64,
    limit: u64,
    channels: &mut ChannelAccumulator<'static>,
) -> std::io::Result<bool> {
    let mut at = from;
    let mut head = [0u8; 9];
    while at < to {
        if to - at < 9 {
            return Ok(false);
        }
        file.seek(SeekFrom::Start(at))?;
        file.read_exact(&mut head)?;
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
        let Some(end) = (at + 9).checked_add(len).filter(|&e| e <= to) else {
            return Ok(false);
        };
        match head[0] {
            op::MESSAGE | op::CHUNK => return Ok(false),
            op::SCHEMA | op::CHANNEL => {
                if len > limit {
                    return Ok(false);
                }
                let mut rec = Vec::new();
                file.by_ref().take(len).read_to_end(&mut rec)?;
                if check_record(head[0], &rec).is_err() {
                    return Ok(false);
                }
                let added = match mcap::parse_record(head[0], &rec) {
                    Ok(Record::Schema { header, data }) => {
                        channels.add_schema(header, Cow::Owned(data.into_owned()))
                    }
                    Ok(Record::Channel(c)) => channels.add_channel(c),
                    _ => return Ok(false),
                };
                if added.is_err() {
                    return Ok(false);
                }
            }
            // Header, message indexes, attachments, metadata, data end, unknown records.
            _ => {}
        }
        at = end;
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::decompress;

    fn zstd(bytes: &[u8]) -> Vec<u8> {
        zstd::bulk::compress(bytes, 3).unwrap()
    }

    /// A chunk's content whole, in a buffer that held another chunk before; two zstd
    /// frames one after the other (legal in a chunk) as one content.
    #[test]
    fn zstd_content_whole_and_in_frames() {
        let a: Vec<u8> = (0..50_000u32).map(|i| (i * 7 % 251) as u8).collect();
        let mut out = vec![9u8; 123];
        out.clear();
        decompress("zstd", &zstd(&a), a.len(), &mut out).unwrap();
        assert_eq!(out, a);
        let two = [zstd(&a[..20_000]), zstd(&a[20_000..])].concat();
        out.clear();
        decompress("zstd", &two, a.len(), &mut out).unwrap();
        assert_eq!(out, a);
    }

    /// A content longer than the header's size is an error or longer than `size` (the
    /// caller refuses both); a shorter one comes out shorter; bytes that are not zstd
    /// are an error naming the compression. Never a panic, never a silent cut.
    #[test]
    fn zstd_sizes_other_than_the_headers_are_seen() {
        let a = vec![5u8; 10_000];
        let mut out = Vec::new();
        match decompress("zstd", &zstd(&a), 4_000, &mut out) {
            Err(e) => assert!(e.to_string().starts_with("zstd decompression: "), "{e}"),
            Ok(()) => assert!(out.len() > 4_000, "{}", out.len()),
        }
        out.clear();
        decompress("zstd", &zstd(&a), 20_000, &mut out).unwrap();
        assert_eq!(out.len(), 10_000);
        out.clear();
        let e = decompress("zstd", b"not zstd at all", 100, &mut out).unwrap_err();
        assert!(e.to_string().starts_with("zstd decompression: "), "{e}");
        let mut cut = zstd(&a);
        cut.truncate(cut.len() / 2);
        out.clear();
        assert!(decompress("zstd", &cut, 10_000, &mut out).is_err());
    }
}
