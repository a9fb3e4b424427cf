//! The floor of `stagecal bench replay`: the fastest honest way to do the part of a
//! replay that cannot be avoided, which is to get every sample's ADC count out of the
//! file, checked.
//!
//! What it does, on one thread: the file memory-mapped; the `mcap` crate's sans-io
//! `LinearReader` over the map, handing out each chunk whole; the chunk decompressed in
//! one zstd call into a reused buffer and its CRC checked; each message record taken by
//! reference (no copy, no allocation per message); the message's channel looked up in a table built from the
//! channel records; the `SampleBlock`'s packed `sfixed32 counts` field (field 4, wire
//! type 2) found by walking the protobuf fields and decoded into one reused `Vec<i32>`.
//! A checksum over the counts keeps the compiler from dropping the work.
//!
//! What it leaves out, since replay needs it but it is not the unavoidable part: the
//! JSON of the session, commands and events (a few hundred small messages), the checks
//! of block times and channel metadata, scaling to micrometres, alignment and the
//! statistics. So `replay / floor` is the cost of everything stagecal does beyond
//! getting the counts out.
//!
//! It is not a reader: it trusts record lengths only as far as the `mcap` crate checks
//! them and stops at the first error. Nothing but the bench calls it.

use anyhow::{bail, Context};
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader};
use std::collections::HashMap;
use std::path::Path;

/// What the floor read: samples (counts), messages, and a checksum of the counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FloorCount {
    /// Counts decoded, over all `/daq/ai*` topics.
    pub samples: u64,
    /// Sample-block messages decoded.
    pub blocks: u64,
    /// Wrapping sum of every count (the same for any correct decoder).
    pub checksum: i64,
}

/// Decodes every sample block of the recording at `path` (see the module's doc).
pub fn floor(path: &Path) -> anyhow::Result<FloorCount> {
    let file = std::fs::File::open(path).with_context(|| path.display().to_string())?;
    // SAFETY: the map is read-only and lives only inside this function; the bench makes
    // the file itself and nothing writes it while the floor reads (a file truncated
    // under the map would fault, which only a bench could meet).
    let map = unsafe { memmap2::Mmap::map(&file) }.with_context(|| path.display().to_string())?;
    floor_bytes(&map).with_context(|| format!("floor: {}", path.display()))
}

/// [`floor`] over the bytes of a whole MCAP file.
pub fn floor_bytes(mut bytes: &[u8]) -> anyhow::Result<FloorCount> {
    // The chunks come out whole and are decompressed here, in one zstd call into a
    // reused buffer (the sans-io reader's own streaming decoder goes through zstd's
    // window: a tenth more work, which stagecal's reader does not do either).
    let options =
        crate::format::reader::mcap_options(Some(bytes.len() as u64)).with_emit_chunks(true);
    let mut reader = LinearReader::new_with_options(options);
    let mut state = State::default();
    let mut content: Vec<u8> = Vec::new();
    let mut zstd = zstd::bulk::Decompressor::new()?;
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(bytes.len());
                reader.insert(n).copy_from_slice(&bytes[..n]);
                reader.notify_read(n);
                bytes = &bytes[n..];
            }
            LinearReadEvent::Record {
                opcode: op::CHUNK,
                data,
            } => {
                let Record::Chunk { header, data } = mcap::parse_record(op::CHUNK, data)? else {
                    bail!("a chunk record that is not a chunk");
                };
                let size = usize::try_from(header.uncompressed_size)?;
                let records: &[u8] = match header.compression.as_str() {
                    "" => &data,
                    "zstd" => {
                        content.clear();
                        content.reserve(size);
                        zstd.decompress_to_buffer(&data[..], &mut content)?;
                        &content
                    }
                    other => bail!("chunk compression {other:?}: the floor reads zstd or none"),
                };
                if records.len() != size {
                    bail!("a chunk of {} bytes, its header says {size}", records.len());
                }
                if header.uncompressed_crc != 0
                    && crc32fast::hash(records) != header.uncompressed_crc
                {
                    bail!("a chunk whose CRC does not match");
                }
                // The chunk's records: opcode u8, length u64, body.
                let mut rest = records;
                while let Some((&opcode, after)) = rest.split_first() {
                    let (len, after) = after.split_first_chunk::<8>().context("a cut record")?;
                    let len = usize::try_from(u64::from_le_bytes(*len))?;
                    if len > after.len() {
                        bail!(
                            "a record of {len} bytes in {} left of its chunk",
                            after.len()
                        );
                    }
                    let (body, after) = after.split_at(len);
                    state.record(opcode, body)?;
                    rest = after;
                }
            }
            LinearReadEvent::Record {
                opcode: op::DATA_END,
                ..
            } => break,
            LinearReadEvent::Record { opcode, data } => state.record(opcode, data)?,
        }
    }
    Ok(state.out)
}

/// What the floor keeps between records.
#[derive(Default)]
struct State {
    /// Channel id -> is a sample-block topic.
    daq: HashMap<u16, bool>,
    /// The counts of the last block (one buffer, reused).
    counts: Vec<i32>,
    out: FloorCount,
}

impl State {
    /// One record outside or inside a chunk.
    fn record(&mut self, opcode: u8, data: &[u8]) -> anyhow::Result<()> {
        match opcode {
            op::MESSAGE => {
                // Message header: channel id u16, sequence u32, log and publish time
                // u64 (22 bytes), then the message's data.
                if data.len() < 22 {
                    bail!("a message record of {} bytes", data.len());
                }
                let channel = u16::from_le_bytes([data[0], data[1]]);
                if self.daq.get(&channel).copied().unwrap_or(false) {
                    packed_counts(&data[22..], &mut self.counts)?;
                    let out = &mut self.out;
                    out.samples += self.counts.len() as u64;
                    out.blocks += 1;
                    out.checksum = self
                        .counts
                        .iter()
                        .fold(out.checksum, |s, &c| s.wrapping_add(c as i64));
                }
            }
            op::CHANNEL => {
                if let Record::Channel(c) = mcap::parse_record(opcode, data)? {
                    self.daq.insert(c.id, c.topic.starts_with("/daq/ai"));
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Decodes the packed `counts` (field 4, `repeated sfixed32`) of a `SampleBlock` into
/// `counts` (cleared first), skipping the other fields by their wire types.
pub fn packed_counts(mut msg: &[u8], counts: &mut Vec<i32>) -> anyhow::Result<()> {
    counts.clear();
    while !msg.is_empty() {
        let key = varint(&mut msg)?;
        match (key >> 3, key & 7) {
            (4, 2) => {
                let len = usize::try_from(varint(&mut msg)?)?;
                if len > msg.len() || len % 4 != 0 {
                    bail!("a counts field of {len} bytes in {} left", msg.len());
                }
                let (field, rest) = msg.split_at(len);
                counts.extend(
                    field
                        .chunks_exact(4)
                        .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                );
                msg = rest;
            }
            (_, 0) => {
                varint(&mut msg)?;
            }
            (_, 1) => msg = msg.get(8..).context("a truncated 64-bit field")?,
            (_, 5) => msg = msg.get(4..).context("a truncated 32-bit field")?,
            (_, 2) => {
                let len = usize::try_from(varint(&mut msg)?)?;
                msg = msg
                    .get(len..)
                    .context("a truncated length-delimited field")?;
            }
            (f, w) => bail!("field {f} has wire type {w}, which format v1 does not use"),
        }
    }
    Ok(())
}

fn varint(msg: &mut &[u8]) -> anyhow::Result<u64> {
    let mut v = 0u64;
    for (i, &b) in msg.iter().enumerate().take(10) {
        v |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            *msg = &msg[i + 1..];
            return Ok(v);
        }
    }
    bail!("a truncated or over-long varint")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::proto::SampleBlock;
    use prost::Message;

    #[test]
    fn packed_counts_reads_what_prost_writes() {
        let block = SampleBlock {
            channel: 3,
            first_sample: 1 << 40,
            sample_rate_hz: 102_400.0,
            counts: vec![0, -1, i32::MAX, i32::MIN, 12345],
        };
        let mut out = vec![99];
        packed_counts(&block.encode_to_vec(), &mut out).unwrap();
        assert_eq!(out, block.counts);
        // No counts at all: the field is absent, the buffer is emptied.
        let empty = SampleBlock {
            counts: vec![],
            ..block
        };
        packed_counts(&empty.encode_to_vec(), &mut out).unwrap();
        assert!(out.is_empty());
    }

    #[test]
    fn packed_counts_refuses_a_field_cut_short() {
        let block = SampleBlock {
            channel: 0,
            first_sample: 0,
            sample_rate_hz: 10_240.0,
            counts: vec![1, 2, 3],
        };
        let bytes = block.encode_to_vec();
        let mut out = Vec::new();
        assert!(packed_counts(&bytes[..bytes.len() - 1], &mut out).is_err());
    }

    #[test]
    fn the_floor_counts_every_sample_of_a_shipped_recording() {
        // The same samples and checksum as the project's reader: two decoders, one answer.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
        let f = floor(&path).unwrap();
        let (samples, checksum) = super::super::bare_loop(&path).unwrap();
        assert!(f.samples > 100_000, "{f:?}");
        assert_eq!((f.samples, f.checksum), (samples, checksum));
    }
}
