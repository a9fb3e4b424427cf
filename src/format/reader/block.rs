//! A `SampleBlock` from its protobuf bytes, with one allocation of the exact size.
//!
//! prost decodes a packed repeated field one element at a time, growing the vector as
//! it goes: at 102.4 kS/s that is a dozen reallocations and copies per message, and it
//! was most of the decoder thread's page faults. The form stagecal's recorder writes,
//! and every proto3 encoder by default (fields 1–3 as scalars, field 4 packed once),
//! is read here directly; any other encoding (an unpacked or split `counts`, an unknown
//! field, a varint out of range, truncation) goes to prost, so the result, and the
//! error for a malformed message, are prost's in every case.

use crate::model::SampleBlock;
use prost::Message as _;

/// Decodes `data` as a `stagecal.v1.SampleBlock`.
pub(super) fn decode(data: &[u8]) -> Result<SampleBlock, prost::DecodeError> {
    match canonical(data) {
        Some(block) => Ok(block),
        None => SampleBlock::decode(data),
    }
}

/// The canonical encoding, or `None` for anything else (prost then decides).
fn canonical(mut b: &[u8]) -> Option<SampleBlock> {
    let mut out = SampleBlock::default();
    let mut counts_seen = false;
    while !b.is_empty() {
        // Keys: field << 3 | wire type (0 varint, 1 fixed64, 2 length-delimited).
        match varint(&mut b)? {
            0x08 => out.channel = u32::try_from(varint(&mut b)?).ok()?,
            0x10 => out.first_sample = varint(&mut b)?,
            0x19 => {
                let (x, rest) = b.split_first_chunk::<8>()?;
                out.sample_rate_hz = f64::from_le_bytes(*x);
                b = rest;
            }
            0x22 if !counts_seen => {
                let len = usize::try_from(varint(&mut b)?).ok()?;
                if len % 4 != 0 || len > b.len() {
                    return None;
                }
                let (packed, rest) = b.split_at(len);
                out.counts = packed
                    .chunks_exact(4)
                    .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                counts_seen = true;
                b = rest;
            }
            _ => return None,
        }
    }
    Some(out)
}

/// A base-128 varint as prost reads it (at most 10 bytes, the 10th at most 1).
fn varint(b: &mut &[u8]) -> Option<u64> {
    let mut value = 0u64;
    for i in 0..10 {
        let (&byte, rest) = b.split_first()?;
        *b = rest;
        value |= u64::from(byte & 0x7f) << (7 * i);
        if byte < 0x80 {
            return (i < 9 || byte <= 1).then_some(value);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn block(channel: u32, first: u64, rate: f64, counts: Vec<i32>) -> SampleBlock {
        SampleBlock {
            channel,
            first_sample: first,
            sample_rate_hz: rate,
            counts,
        }
    }

    /// The recorder's bytes take the direct path, and give what prost gives, for
    /// random blocks (a fixed seed) and the edges: no counts, zero fields (which proto3
    /// leaves out), the largest values.
    #[test]
    fn the_canonical_form_is_read_directly_and_equals_prost() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        let mut cases = vec![
            block(0, 0, 0.0, vec![]),
            block(
                u32::MAX,
                u64::MAX,
                f64::MAX,
                vec![i32::MIN, i32::MAX, 0, -1],
            ),
            block(3, 1 << 40, 102_400.0, vec![7]),
        ];
        for _ in 0..200 {
            let n = rng.random_range(0..3000);
            cases.push(block(
                rng.random_range(0..8),
                rng.random(),
                rng.random_range(1.0..2e5),
                (0..n).map(|_| rng.random()).collect(),
            ));
        }
        for b in cases {
            let bytes = b.encode_to_vec();
            let direct = canonical(&bytes).expect("the canonical form takes the direct path");
            assert_eq!(direct, b);
            assert_eq!(SampleBlock::decode(&bytes[..]).unwrap(), b);
            assert_eq!(decode(&bytes).unwrap(), b);
        }
    }

    /// Hand-encoded bytes: every other legal encoding goes to prost and gives its
    /// result; malformed bytes give prost's error.
    #[test]
    fn other_encodings_fall_back_to_prost() {
        // channel 2, first_sample 5, counts 1, -2 packed: 08 02 10 05 22 08 <8 bytes>.
        let packed: Vec<u8> = [0x08, 0x02, 0x10, 0x05, 0x22, 0x08]
            .into_iter()
            .chain(1i32.to_le_bytes())
            .chain((-2i32).to_le_bytes())
            .collect();
        assert_eq!(canonical(&packed).unwrap(), block(2, 5, 0.0, vec![1, -2]));
        // The same counts unpacked (wire type 5, key 0x25): legal, prost's path.
        let unpacked: Vec<u8> = [0x08, 0x02, 0x10, 0x05, 0x25]
            .into_iter()
            .chain(1i32.to_le_bytes())
            .chain([0x25])
            .chain((-2i32).to_le_bytes())
            .collect();
        assert!(canonical(&unpacked).is_none());
        assert_eq!(decode(&unpacked).unwrap(), block(2, 5, 0.0, vec![1, -2]));
        // counts split in two packed runs: prost concatenates them.
        let split: Vec<u8> = [0x22, 0x04]
            .into_iter()
            .chain(1i32.to_le_bytes())
            .chain([0x22, 0x04])
            .chain((-2i32).to_le_bytes())
            .collect();
        assert!(canonical(&split).is_none());
        assert_eq!(decode(&split).unwrap(), block(0, 0, 0.0, vec![1, -2]));
        // An unknown field (9, varint 1) is skipped by prost.
        let unknown = [0x08, 0x02, 0x48, 0x01];
        assert!(canonical(&unknown).is_none());
        assert_eq!(decode(&unknown).unwrap(), block(2, 0, 0.0, vec![]));
        // A channel past u32 (2^32 as a varint): prost truncates it; not ours to say.
        let wide = [0x08, 0x80, 0x80, 0x80, 0x80, 0x10];
        assert!(canonical(&wide).is_none());
        assert_eq!(
            decode(&wide).unwrap(),
            SampleBlock::decode(&wide[..]).unwrap()
        );
        // Overlong varints are legal and mean the same value.
        let overlong = [0x08, 0x82, 0x00];
        assert_eq!(canonical(&overlong).unwrap(), block(2, 0, 0.0, vec![]));
        // Malformed: truncated counts, a length not a multiple of 4, a cut rate, an
        // 11-byte varint. Each is prost's error, never a block.
        for bad in [
            &packed[..packed.len() - 1],
            &[0x22, 0x03, 1, 2, 3][..],
            &[0x19, 0, 0, 0][..],
            &[
                0x10, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x02,
            ][..],
        ] {
            assert!(canonical(bad).is_none(), "{bad:?}");
            let e = decode(bad).unwrap_err();
            assert_eq!(
                e.to_string(),
                SampleBlock::decode(bad).unwrap_err().to_string()
            );
        }
    }

    #[test]
    fn varints_as_prost_reads_them() {
        let read = |bytes: &[u8]| varint(&mut &bytes[..]);
        assert_eq!(read(&[0x00]), Some(0));
        assert_eq!(read(&[0x7f]), Some(127));
        assert_eq!(read(&[0x80, 0x01]), Some(128));
        // u64::MAX: nine bytes of 0xff and a last byte of 1.
        let max = [0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01];
        assert_eq!(read(&max), Some(u64::MAX));
        let mut too_big = max;
        too_big[9] = 0x02;
        assert_eq!(read(&too_big), None);
        assert_eq!(read(&[0x80]), None);
        assert_eq!(read(&[]), None);
    }
}
