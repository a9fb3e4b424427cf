//! A structural model of an MCAP file for the fuzz harness: the records of the data and
//! summary sections (with the records inside uncompressed chunks parsed too), written
//! back with every length and CRC recomputed, so a structural mutation (a swapped,
//! duplicated, deleted or inserted record, an edited payload) reaches the decoders
//! instead of stopping at the first CRC. Writing also lists where every length field
//! of the output is, for the mutations that rewrite lengths to huge values.

/// The MCAP magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

pub const OP_HEADER: u8 = 0x01;
pub const OP_FOOTER: u8 = 0x02;
pub const OP_SCHEMA: u8 = 0x03;
pub const OP_CHANNEL: u8 = 0x04;
pub const OP_MESSAGE: u8 = 0x05;
pub const OP_CHUNK: u8 = 0x06;
pub const OP_MESSAGE_INDEX: u8 = 0x07;
pub const OP_CHUNK_INDEX: u8 = 0x08;
pub const OP_STATISTICS: u8 = 0x0B;
pub const OP_SUMMARY_OFFSET: u8 = 0x0E;
pub const OP_DATA_END: u8 = 0x0F;

/// Offset of the data inside a message record's body (channel, sequence, two times).
pub const MESSAGE_DATA: usize = 2 + 4 + 8 + 8;

/// One record.
#[derive(Clone, Debug)]
pub enum Rec {
    /// Any record but a chunk: its opcode and body.
    Raw { op: u8, body: Vec<u8> },
    /// A chunk.
    Chunk(Chunk),
}

/// A chunk record.
#[derive(Clone, Debug)]
pub struct Chunk {
    pub start: u64,
    pub end: u64,
    pub compression: Vec<u8>,
    pub content: Content,
}

/// What a chunk holds.
#[derive(Clone, Debug)]
pub enum Content {
    /// Uncompressed: its records (size and CRC recomputed when written, unless `crc` is
    /// set, which is then written as is).
    Records { recs: Vec<Rec>, crc: Option<u32> },
    /// Compressed: the bytes, with the header's uncompressed size and CRC as found.
    Opaque { data: Vec<u8>, size: u64, crc: u32 },
}

/// A whole file: the bytes before the first record (the magic), the records, and the
/// bytes after the last complete record (the end magic).
#[derive(Clone, Debug)]
pub struct Model {
    pub head: Vec<u8>,
    pub recs: Vec<Rec>,
    pub tail: Vec<u8>,
}

/// Where a length field of a written file is, and how wide it is (4 or 8 bytes).
#[derive(Clone, Copy, Debug)]
pub struct LenField {
    pub offset: usize,
    pub width: u8,
    /// What it measures (for the case description).
    pub what: &'static str,
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// Splits `b` into records; the unparsed rest is returned too.
fn parse_recs(b: &[u8], inner: bool) -> (Vec<Rec>, &[u8]) {
    let mut recs = Vec::new();
    let mut pos = 0;
    while let (Some(&op), Some(len)) = (b.get(pos), u64_at(b, pos + 1)) {
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| (pos + 9).checked_add(l))
            .filter(|&e| e <= b.len())
        else {
            break;
        };
        let body = &b[pos + 9..end];
        recs.push(match (op, inner) {
            (OP_CHUNK, false) => parse_chunk(body).unwrap_or(Rec::Raw {
                op,
                body: body.to_vec(),
            }),
            _ => Rec::Raw {
                op,
                body: body.to_vec(),
            },
        });
        pos = end;
        if op == OP_FOOTER && !inner {
            break;
        }
    }
    (recs, &b[pos..])
}

fn parse_chunk(body: &[u8]) -> Option<Rec> {
    let start = u64_at(body, 0)?;
    let end = u64_at(body, 8)?;
    let size = u64_at(body, 16)?;
    let crc = u32_at(body, 24)?;
    let clen = u32_at(body, 28)? as usize;
    let compression = body.get(32..32 + clen)?.to_vec();
    let rlen = usize::try_from(u64_at(body, 32 + clen)?).ok()?;
    let data = body.get(40 + clen..(40 + clen).checked_add(rlen)?)?;
    let content = if compression.is_empty() {
        let (recs, rest) = parse_recs(data, true);
        if !rest.is_empty() {
            return None;
        }
        Content::Records { recs, crc: None }
    } else {
        Content::Opaque {
            data: data.to_vec(),
            size,
            crc,
        }
    };
    Some(Rec::Chunk(Chunk {
        start,
        end,
        compression,
        content,
    }))
}

impl Model {
    /// Parses a well-formed file (the seeds).
    pub fn parse(b: &[u8]) -> Model {
        let head_len = if b.starts_with(MAGIC) { 8 } else { 0 };
        let (recs, tail) = parse_recs(&b[head_len..], false);
        Model {
            head: b[..head_len].to_vec(),
            recs,
            tail: tail.to_vec(),
        }
    }

    /// Writes the file with lengths and CRCs recomputed (a stale chunk CRC is kept when
    /// `Content::Records::crc` says so), and lists its length fields.
    pub fn write(&self) -> (Vec<u8>, Vec<LenField>) {
        let mut out = self.head.clone();
        let mut fields = Vec::new();
        let mut summary_start = None;
        let mut summary_offset_start = None;
        for r in &self.recs {
            let at = out.len();
            if let Rec::Raw {
                op: OP_DATA_END, ..
            } = r
            {
                let crc = crc32(&out);
                put_rec(&mut out, &mut fields, OP_DATA_END, &crc.to_le_bytes());
                summary_start = Some(out.len() as u64);
                continue;
            }
            if let Rec::Raw {
                op: OP_FOOTER,
                body,
            } = r
            {
                if body.len() == 20 {
                    let s = summary_start.unwrap_or(0);
                    let mut f = Vec::with_capacity(20);
                    f.extend_from_slice(&s.to_le_bytes());
                    f.extend_from_slice(&summary_offset_start.unwrap_or(0u64).to_le_bytes());
                    // The summary CRC covers the summary and the footer up to the CRC.
                    let mut covered = out[s as usize..].to_vec();
                    covered.push(OP_FOOTER);
                    covered.extend_from_slice(&20u64.to_le_bytes());
                    covered.extend_from_slice(&f);
                    f.extend_from_slice(&crc32(&covered).to_le_bytes());
                    put_rec(&mut out, &mut fields, OP_FOOTER, &f);
                    continue;
                }
            }
            if let Rec::Raw {
                op: OP_SUMMARY_OFFSET,
                ..
            } = r
            {
                summary_offset_start.get_or_insert(at as u64);
            }
            write_rec(&mut out, &mut fields, r);
        }
        out.extend_from_slice(&self.tail);
        (out, fields)
    }

    /// Record lists of the file: 0 is the top level, k > 0 the k-th uncompressed chunk.
    pub fn list_count(&self) -> usize {
        1 + self.recs.iter().filter(|r| is_records_chunk(r)).count()
    }

    /// The record list `k` (see [`Model::list_count`]).
    pub fn list_mut(&mut self, k: usize) -> &mut Vec<Rec> {
        if k == 0 {
            return &mut self.recs;
        }
        let r = self
            .recs
            .iter_mut()
            .filter(|r| is_records_chunk(r))
            .nth(k - 1)
            .expect("k < list_count()");
        match r {
            Rec::Chunk(Chunk {
                content: Content::Records { recs, .. },
                ..
            }) => recs,
            _ => unreachable!("filtered on uncompressed chunks"),
        }
    }
}

fn is_records_chunk(r: &Rec) -> bool {
    matches!(
        r,
        Rec::Chunk(Chunk {
            content: Content::Records { .. },
            ..
        })
    )
}

fn put_rec(out: &mut Vec<u8>, fields: &mut Vec<LenField>, op: u8, body: &[u8]) {
    out.push(op);
    fields.push(LenField {
        offset: out.len(),
        width: 8,
        what: "record length",
    });
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    let base = out.len();
    for (off, width, what) in body_len_fields(op, body) {
        fields.push(LenField {
            offset: base + off,
            width,
            what,
        });
    }
    out.extend_from_slice(body);
}

fn write_rec(out: &mut Vec<u8>, fields: &mut Vec<LenField>, r: &Rec) {
    match r {
        Rec::Raw { op, body } => put_rec(out, fields, *op, body),
        Rec::Chunk(c) => {
            let mut inner_fields = Vec::new();
            let (data, size, crc) = match &c.content {
                Content::Records { recs, crc } => {
                    let mut inner = Vec::new();
                    for r in recs {
                        write_rec(&mut inner, &mut inner_fields, r);
                    }
                    let size = inner.len() as u64;
                    let crc = crc.unwrap_or_else(|| crc32(&inner));
                    (inner, size, crc)
                }
                Content::Opaque { data, size, crc } => (data.clone(), *size, *crc),
            };
            out.push(OP_CHUNK);
            let body_len = 40 + c.compression.len() + data.len();
            let len_at = out.len();
            out.extend_from_slice(&(body_len as u64).to_le_bytes());
            out.extend_from_slice(&c.start.to_le_bytes());
            out.extend_from_slice(&c.end.to_le_bytes());
            let size_at = out.len();
            out.extend_from_slice(&size.to_le_bytes());
            out.extend_from_slice(&crc.to_le_bytes());
            let clen_at = out.len();
            out.extend_from_slice(&(c.compression.len() as u32).to_le_bytes());
            out.extend_from_slice(&c.compression);
            let rlen_at = out.len();
            out.extend_from_slice(&(data.len() as u64).to_le_bytes());
            let base = out.len();
            out.extend_from_slice(&data);
            fields.extend([
                LenField {
                    offset: len_at,
                    width: 8,
                    what: "chunk record length",
                },
                LenField {
                    offset: size_at,
                    width: 8,
                    what: "chunk uncompressed_size",
                },
                LenField {
                    offset: clen_at,
                    width: 4,
                    what: "chunk compression length",
                },
                LenField {
                    offset: rlen_at,
                    width: 8,
                    what: "chunk records length",
                },
            ]);
            fields.extend(inner_fields.into_iter().map(|f| LenField {
                offset: base + f.offset,
                ..f
            }));
        }
    }
}

/// Length fields inside a record body: strings, byte arrays and maps.
fn body_len_fields(op: u8, b: &[u8]) -> Vec<(usize, u8, &'static str)> {
    let mut v = Vec::new();
    // Walks `n` length-prefixed (u32) fields from `at`, recording each prefix.
    let mut walk = |mut at: usize, n: usize, what: &'static str| -> Option<usize> {
        for _ in 0..n {
            let len = u32_at(b, at)? as usize;
            v.push((at, 4, what));
            at = at.checked_add(4 + len)?;
        }
        Some(at)
    };
    match op {
        OP_HEADER => {
            walk(0, 2, "header string length");
        }
        OP_SCHEMA => {
            walk(2, 3, "schema name/encoding/data length");
        }
        OP_CHANNEL => {
            walk(4, 3, "channel topic/encoding/metadata length");
        }
        OP_MESSAGE_INDEX => {
            walk(2, 1, "message index records length");
        }
        OP_CHUNK_INDEX => {
            if let Some(at) = walk(32, 1, "chunk index offsets map length") {
                walk(at + 8, 1, "chunk index compression length");
            }
        }
        OP_STATISTICS => {
            walk(8 + 2 + 4 * 4 + 16, 1, "statistics channel counts length");
        }
        _ => {}
    }
    v
}

/// CRC-32 (IEEE), as MCAP uses.
pub fn crc32(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    !data.iter().fold(!0u32, |c, &b| {
        t[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8)
    })
}
