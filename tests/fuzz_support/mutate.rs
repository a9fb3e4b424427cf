//! The mutations of the fuzz harness: structural ones on a [`Model`] (records swapped,
//! duplicated, deleted, inserted; message payloads edited as JSON or protobuf; times
//! and channel ids rewritten; chunk CRCs made stale) and byte-level ones on the
//! written file (bit flips, overwrites, truncation, length fields set to huge values).
//! Every choice comes from the case's RNG, so a case is replayed from its seed alone.

use super::model::{Chunk, Content, LenField, Model, Rec, MESSAGE_DATA, OP_MESSAGE};
use prost::Message as _;
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;
use stagecal::model::SampleBlock;

/// Lengths that claim far more than any file holds, and a few that are near misses.
fn huge_len(rng: &mut ChaCha8Rng, width: u8, file_len: usize, old: u64) -> u64 {
    let v = match rng.random_range(0..12) {
        0 => u64::MAX,
        1 => u64::MAX / 2,
        2 => u32::MAX as u64,
        3 => 1 << 30,
        4 => 4 << 30,
        5 => 16 << 30,
        6 => 1 << 40,
        7 => file_len as u64,
        8 => file_len as u64 + 1,
        9 => old.wrapping_add(1),
        10 => old.wrapping_sub(1),
        _ => rng.next_u64(),
    };
    if width == 4 {
        v.min(u32::MAX as u64)
    } else {
        v
    }
}

/// JSON payloads that a decoder must refuse or take without panicking.
const HOSTILE_JSON: &[&str] = &[
    "",
    "{",
    "}",
    "null",
    "[]",
    "{}",
    "{\"format\":\"stagecal/1\"}",
    "{\"a\":1}{\"b\":2}",
    "{\"command_id\":18446744073709551615,\"axis\":\"x\",\"target_deg\":1e308,\"direction\":\"up\",\"cycle\":4294967295}",
    "{\"command_id\":-1,\"axis\":\"x\",\"target_deg\":-1e308,\"direction\":\"down\"}",
    "{\"command_id\":1,\"axis\":\"x\",\"target_deg\":1e999,\"direction\":\"up\"}",
    "{\"command_id\":1,\"axis\":\"\\ud800\",\"target_deg\":1,\"direction\":\"up\"}",
    "{\"level\":\"warn\",\"message\":\"\\u0000\"}",
    "\u{feff}{}",
];

fn nested_json(depth: usize) -> Vec<u8> {
    let mut v = b"{\"a\":".to_vec();
    v.extend(std::iter::repeat_n(b'[', depth));
    v.extend(std::iter::repeat_n(b']', depth));
    v.push(b'}');
    v
}

fn hostile_value(rng: &mut ChaCha8Rng) -> serde_json::Value {
    use serde_json::json;
    match rng.random_range(0..16) {
        0 => json!(0),
        1 => json!(-1),
        2 => json!(1e308),
        3 => json!(-1e308),
        4 => json!(5e-324),
        5 => json!(u64::MAX),
        6 => json!(i64::MIN),
        7 => json!(""),
        8 => json!(null),
        9 => json!([]),
        10 => json!({}),
        11 => json!(true),
        12 => json!(4294967296u64),
        13 => json!("x".repeat(rng.random_range(0..5000))),
        14 => json!(0.5),
        _ => json!(rng.next_u64() as f64 * if rng.random() { 1.0 } else { -1e-9 }),
    }
}

/// Replaces one leaf (or one member) of a JSON document with a hostile value.
fn mutate_json(rng: &mut ChaCha8Rng, data: &[u8]) -> Option<Vec<u8>> {
    let mut v: serde_json::Value = serde_json::from_slice(data).ok()?;
    mutate_node(rng, &mut v);
    serde_json::to_vec(&v).ok()
}

fn mutate_node(rng: &mut ChaCha8Rng, node: &mut serde_json::Value) {
    // Now and then a whole object or array is replaced, not a leaf.
    let descend = rng.random_range(0..6) != 0;
    match node {
        serde_json::Value::Object(m) if descend && !m.is_empty() => {
            let Some(k) = m.keys().nth(rng.random_range(0..m.len())).cloned() else {
                return;
            };
            if rng.random_range(0..8) == 0 {
                m.remove(&k);
            } else if let Some(child) = m.get_mut(&k) {
                mutate_node(rng, child);
            }
        }
        serde_json::Value::Array(a) if descend && !a.is_empty() => {
            let i = rng.random_range(0..a.len());
            mutate_node(rng, &mut a[i]);
        }
        _ => *node = hostile_value(rng),
    }
}

/// Rewrites a `SampleBlock`'s fields to edge values.
fn mutate_block(rng: &mut ChaCha8Rng, data: &[u8]) -> Option<Vec<u8>> {
    let mut b = SampleBlock::decode(data).ok()?;
    match rng.random_range(0..10) {
        0 => b.first_sample = u64::MAX - rng.random_range(0..4),
        1 => b.first_sample = rng.next_u64(),
        2 => {
            b.sample_rate_hz =
                [f64::NAN, f64::INFINITY, 0.0, -1.0, 5e-324, 1e308][rng.random_range(0..6)]
        }
        3 => b.channel = rng.random_range(0..8),
        4 => b.counts.clear(),
        5 => b.counts.iter_mut().for_each(|c| *c = i32::MAX),
        6 => b.counts.iter_mut().for_each(|c| *c = i32::MIN),
        7 => b.counts.truncate(rng.random_range(0..=b.counts.len())),
        8 => {
            let n = rng.random_range(0..20_000);
            b.counts.extend(std::iter::repeat_n(0x7F_FFFF, n));
        }
        _ => b.first_sample = b.first_sample.wrapping_sub(rng.random_range(1..10_000)),
    }
    Some(b.encode_to_vec())
}

/// Protobuf framing damage: a huge varint for the packed `counts` length, a bad tag,
/// a field with a length past the end.
fn mutate_protobuf_bytes(rng: &mut ChaCha8Rng, data: &[u8]) -> Vec<u8> {
    let mut d = data.to_vec();
    match rng.random_range(0..3) {
        0 => {
            // The packed field 4 (tag 0x22): its length varint set to a huge value.
            if let Some(i) = d.iter().position(|&b| b == 0x22) {
                let mut j = i + 1;
                while j < d.len() && d[j] & 0x80 != 0 {
                    j += 1;
                }
                let huge = [u64::MAX, u32::MAX as u64, 1 << 40, rng.next_u64()];
                let mut v = huge[rng.random_range(0..huge.len())];
                let mut enc = Vec::new();
                while v >= 0x80 {
                    enc.push((v as u8) | 0x80);
                    v >>= 7;
                }
                enc.push(v as u8);
                d.splice(i + 1..(j + 1).min(d.len()), enc);
            }
        }
        1 => {
            let i = rng.random_range(0..=d.len());
            d.insert(i, [0x07, 0x0F, 0xFF, 0x00][rng.random_range(0..4)]);
        }
        _ => d.extend_from_slice(&[0x2A, 0xFF, 0xFF, 0xFF, 0xFF, 0x0F]),
    }
    d
}

/// A record that does not belong: random bytes under a random or real opcode.
fn garbage_record(rng: &mut ChaCha8Rng) -> Rec {
    let op = match rng.random_range(0..3) {
        0 => rng.random(),
        1 => rng.random_range(0x01..=0x0F),
        _ => OP_MESSAGE,
    };
    let n = rng.random_range(0..64);
    let mut body = vec![0u8; n];
    rng.fill_bytes(&mut body);
    Rec::Raw { op, body }
}

/// Applies one structural mutation; returns what it did, or None when it found
/// nothing to act on (the caller tries another).
pub fn structural(rng: &mut ChaCha8Rng, m: &mut Model) -> Option<String> {
    let k = rng.random_range(0..m.list_count());
    let kind = rng.random_range(0..9);
    if kind == 8 {
        // A chunk's CRC made stale or zero (zero means "not checked").
        let chunks: Vec<&mut Rec> = m
            .recs
            .iter_mut()
            .filter(|r| matches!(r, Rec::Chunk(_)))
            .collect();
        let n = chunks.len();
        let Rec::Chunk(Chunk { content, .. }) =
            chunks.into_iter().nth(rng.random_range(0..n.max(1)))?
        else {
            return None;
        };
        let v = if rng.random() { 0 } else { rng.next_u32() };
        match content {
            Content::Records { crc, .. } => *crc = Some(v),
            Content::Opaque { crc, .. } => *crc = v,
        }
        return Some(format!("chunk crc := {v:#x}"));
    }
    let list = m.list_mut(k);
    let n = list.len();
    if n == 0 {
        return None;
    }
    let i = rng.random_range(0..n);
    match kind {
        0 => {
            let j = rng.random_range(0..n);
            list.swap(i, j);
            Some(format!("list {k}: swap records {i} and {j}"))
        }
        1 => {
            let r = list[i].clone();
            let j = rng.random_range(0..=n);
            list.insert(j, r);
            Some(format!("list {k}: duplicate record {i} at {j}"))
        }
        2 => {
            list.remove(i);
            Some(format!("list {k}: delete record {i}"))
        }
        3 => {
            list.insert(i, garbage_record(rng));
            Some(format!("list {k}: garbage record at {i}"))
        }
        _ => {
            // Edit a message: payload, times or channel.
            let msgs: Vec<usize> = (0..n)
                .filter(|&j| matches!(&list[j], Rec::Raw { op: OP_MESSAGE, body } if body.len() >= MESSAGE_DATA))
                .collect();
            let &j = msgs.get(rng.random_range(0..msgs.len().max(1)))?;
            let Rec::Raw { body, .. } = &mut list[j] else {
                return None;
            };
            Some(format!(
                "list {k}: message {j}: {}",
                edit_message(rng, body)
            ))
        }
    }
}

fn edit_message(rng: &mut ChaCha8Rng, body: &mut Vec<u8>) -> String {
    let data = body[MESSAGE_DATA..].to_vec();
    let is_json = data.first() == Some(&b'{');
    let new = match rng.random_range(0..8) {
        0 => {
            let t = [0, 1, u64::MAX, u64::MAX - 1, rng.next_u64()][rng.random_range(0..5)];
            let at = if rng.random() { 6 } else { 14 };
            body[at..at + 8].copy_from_slice(&t.to_le_bytes());
            return format!("time at {at} := {t}");
        }
        1 => {
            let c: u16 = rng.random_range(0..12);
            body[0..2].copy_from_slice(&c.to_le_bytes());
            return format!("channel := {c}");
        }
        2 if is_json => mutate_json(rng, &data).map(|d| (d, "json leaf")),
        3 if is_json => {
            let h = HOSTILE_JSON[rng.random_range(0..HOSTILE_JSON.len())];
            Some((h.as_bytes().to_vec(), "hostile json"))
        }
        4 if is_json => Some((nested_json(rng.random_range(100..3000)), "nested json")),
        2..=4 => mutate_block(rng, &data).map(|d| (d, "block field")),
        5 if !is_json => Some((mutate_protobuf_bytes(rng, &data), "protobuf framing")),
        _ => {
            let mut d = data.clone();
            if !d.is_empty() {
                let cut = rng.random_range(0..d.len());
                if rng.random() {
                    d.truncate(cut);
                } else {
                    d[cut] ^= 1 << rng.random_range(0..8);
                }
            }
            Some((d, "payload cut or flip"))
        }
    };
    match new {
        Some((d, what)) => {
            body.truncate(MESSAGE_DATA);
            body.extend_from_slice(&d);
            what.to_string()
        }
        None => "payload unchanged".to_string(),
    }
}

/// Applies one byte-level mutation to the written file.
pub fn bytes(rng: &mut ChaCha8Rng, b: &mut Vec<u8>, fields: &[LenField]) -> String {
    if b.is_empty() {
        return "empty".into();
    }
    match rng.random_range(0..4) {
        0 => {
            let n = rng.random_range(1..=8);
            let mut at = Vec::new();
            for _ in 0..n {
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
                at.push(i);
            }
            format!("bit flips at {at:?}")
        }
        1 => {
            let i = rng.random_range(0..b.len());
            let n = rng.random_range(1..=16).min(b.len() - i);
            let fill = rng.random_range(0..3);
            for x in &mut b[i..i + n] {
                *x = match fill {
                    0 => 0,
                    1 => 0xFF,
                    _ => rng.random(),
                };
            }
            format!("overwrite {n} bytes at {i}")
        }
        2 => {
            let cut = rng.random_range(0..b.len());
            b.truncate(cut);
            format!("truncate at {cut}")
        }
        _ => {
            let live: Vec<&LenField> = fields
                .iter()
                .filter(|f| f.offset + f.width as usize <= b.len())
                .collect();
            let Some(f) = live.get(rng.random_range(0..live.len().max(1))) else {
                return "no length field".into();
            };
            let w = f.width as usize;
            let mut old = [0u8; 8];
            old[..w].copy_from_slice(&b[f.offset..f.offset + w]);
            let v = huge_len(rng, f.width, b.len(), u64::from_le_bytes(old));
            b[f.offset..f.offset + w].copy_from_slice(&v.to_le_bytes()[..w]);
            format!("{} at {} := {v}", f.what, f.offset)
        }
    }
}
