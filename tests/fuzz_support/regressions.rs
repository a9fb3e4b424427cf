//! One test per bug the fuzzer (or reading the `mcap` crate for it) found: each builds
//! a minimal damaged recording as bytes and checks for the error, not the panic or the
//! allocation. They share the counting allocator, so they hold `SERIAL`.

use super::model::{Chunk, Content, Model, Rec, OP_CHUNK, OP_MESSAGE};
use super::{alloc_bound, install_hook, reset_max, take_panics, MAX_ALLOC, SERIAL};
use stagecal::align::CaptureConfig;
use stagecal::format::info::{info, read_summary};
use stagecal::format::{FormatError, FrameReader, RecordingWriter, TopicKind};
use stagecal::model::{Frame, SampleBlock, Session};
use stagecal::pipeline::replay::replay_file;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::sync::atomic::Ordering;

fn session() -> Session {
    serde_json::from_slice(include_bytes!("../data/session_example.json")).unwrap()
}

fn block(first_sample: u64) -> SampleBlock {
    SampleBlock {
        channel: 1,
        first_sample,
        sample_rate_hz: 10_240.0,
        counts: vec![0; 100],
    }
}

/// `/session` and blocks every 10 ms of the session's own clock, written by the `mcap`
/// writer without chunks (`chunk_size` None) or in uncompressed chunks.
fn tiny_file(chunk_size: Option<u64>, firsts: &[u64]) -> Vec<u8> {
    tiny_file_late(chunk_size, firsts, 0)
}

/// [`tiny_file`] with every block arriving `late_ns` later.
fn tiny_file_late(chunk_size: Option<u64>, firsts: &[u64], late_ns: u64) -> Vec<u8> {
    use prost::Message as _;
    let mut w = mcap::WriteOptions::new()
        .use_chunks(chunk_size.is_some())
        .chunk_size(chunk_size)
        .compression(None)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let channel = |w: &mut mcap::Writer<_>, kind: TopicKind| {
        let spec = kind.spec();
        let s = w
            .add_schema(spec.schema_name, spec.schema_encoding, spec.schema_data)
            .unwrap();
        w.add_channel(s, &kind.topic(), spec.message_encoding, &BTreeMap::new())
            .unwrap()
    };
    let (s_ch, b_ch) = (
        channel(&mut w, TopicKind::Session),
        channel(&mut w, TopicKind::Daq(1)),
    );
    let s = session();
    let t0 = s.started_ns;
    let hdr = |channel_id, log_time| mcap::records::MessageHeader {
        channel_id,
        sequence: 0,
        log_time,
        publish_time: log_time,
    };
    w.write_to_known_channel(&hdr(s_ch, t0), &serde_json::to_vec(&s).unwrap())
        .unwrap();
    for (i, &f) in firsts.iter().enumerate() {
        let t = t0 + late_ns + (i as u64 + 1) * 10_000_000;
        w.write_to_known_channel(&hdr(b_ch, t), &block(f).encode_to_vec())
            .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// The index among the top-level records of the `k`-th message (0-based).
fn message_record(bytes: &[u8], k: usize) -> usize {
    let m = Model::parse(bytes);
    (0..m.recs.len())
        .filter(|&i| matches!(&m.recs[i], Rec::Raw { op: OP_MESSAGE, .. }))
        .nth(k)
        .expect("enough messages")
}

/// Rewrites the `nth` length field described by `what`.
fn set_len(bytes: &[u8], what: &str, nth: usize, value: u64) -> Vec<u8> {
    let (mut b, fields) = Model::parse(bytes).write();
    assert_eq!(b, bytes, "the model writes the file back byte for byte");
    let f = fields
        .iter()
        .filter(|f| f.what == what)
        .nth(nth)
        .unwrap_or_else(|| panic!("no {what} #{nth}"));
    let w = f.width as usize;
    b[f.offset..f.offset + w].copy_from_slice(&value.to_le_bytes()[..w]);
    b
}

/// Reads `bytes` in memory and from a file (reader, replay, info); returns the reader's
/// errors and the largest allocation; fails on any panic.
fn read_everything(bytes: &[u8]) -> (Vec<FormatError>, usize) {
    install_hook();
    take_panics();
    reset_max();
    let errors: Vec<FormatError> =
        FrameReader::with_len("case.mcap", Cursor::new(bytes), Some(bytes.len() as u64))
            .filter_map(Result::err)
            .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.mcap");
    std::fs::write(&path, bytes).unwrap();
    let _ = FrameReader::open(&path).unwrap().count();
    let _ = replay_file(&path, &CaptureConfig::default(), &|_| {});
    let _ = info(&path);
    let _ = read_summary(&path);
    let panics = take_panics();
    assert!(panics.is_empty(), "panics: {panics:?}");
    (errors, MAX_ALLOC.load(Ordering::Relaxed))
}

fn assert_bounded(bytes: &[u8], alloc: usize) {
    assert!(
        alloc <= alloc_bound(bytes.len()),
        "an allocation of {alloc} bytes for a file of {} bytes",
        bytes.len()
    );
}

#[test]
fn record_length_claiming_gigabytes_is_damage_not_an_allocation() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let file = tiny_file(None, &[0, 100]);
    // The second block's record (unchunked: one "record length" per top-level record).
    let nth = message_record(&file, 2);
    for claim in [u64::MAX, 16 << 30, 4 << 30, 64 << 20] {
        let bad = set_len(&file, "record length", nth, claim);
        let (errors, alloc) = read_everything(&bad);
        assert_bounded(&bad, alloc);
        let e = errors.last().expect("an error").to_string();
        assert!(e.contains(&format!("claims {claim} bytes")), "{claim}: {e}");
        assert!(e.contains("case.mcap") && e.contains("a message"), "{e}");
    }
}

#[test]
fn string_length_claiming_gigabytes_is_damage_not_an_allocation() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let file = tiny_file(None, &[0, 100]);
    // A channel's topic in the data section (0) and in the summary (6: each channel
    // record has three length fields); then a chunk index's compression.
    let what = "channel topic/encoding/metadata length";
    for nth in [0, 6] {
        let bad = set_len(&file, what, nth, u32::MAX as u64);
        let (errors, alloc) = read_everything(&bad);
        assert_bounded(&bad, alloc);
        if nth == 0 {
            let e = errors.last().expect("an error").to_string();
            assert!(e.contains("topic length claims 4294967295 bytes"), "{e}");
        }
    }
    let chunked = tiny_file(Some(64), &[0, 100, 200]);
    let bad = set_len(
        &chunked,
        "chunk index compression length",
        0,
        u32::MAX as u64,
    );
    let (_, alloc) = read_everything(&bad);
    assert_bounded(&bad, alloc);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.mcap");
    std::fs::write(&p, &bad).unwrap();
    assert!(
        read_summary(&p).unwrap().is_none(),
        "a damaged summary is no summary"
    );
}

#[test]
fn chunk_inside_a_chunk_with_a_huge_compression_length() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let file = tiny_file(Some(64), &[0, 100, 200]);
    let mut m = Model::parse(&file);
    // A chunk record whose compression string claims 2 GiB, inside the first chunk.
    let mut body = vec![0u8; 28];
    body.extend((2u32 << 30).to_le_bytes());
    body.extend([0u8; 8]);
    m.list_mut(1).insert(0, Rec::Raw { op: OP_CHUNK, body });
    let bad = m.write().0;
    let (errors, alloc) = read_everything(&bad);
    assert_bounded(&bad, alloc);
    let e = errors.last().expect("an error").to_string();
    assert!(
        e.contains("compression length claims 2147483648 bytes"),
        "{e}"
    );
}

#[test]
fn uncompressed_chunk_record_longer_than_its_chunk() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let file = tiny_file(Some(1 << 20), &[0, 100]);
    let mut m = Model::parse(&file);
    assert_eq!(m.list_count(), 2, "one uncompressed chunk");
    // CRC 0 (not checked), so only the framing is wrong.
    if let Some(Rec::Chunk(Chunk {
        content: Content::Records { crc, .. },
        ..
    })) = m.recs.iter_mut().find(|r| matches!(r, Rec::Chunk(_)))
    {
        *crc = Some(0);
    }
    let mut bad = m.write().0;
    // The chunk's last record claims 100 bytes more than the chunk holds.
    let mut pos = 8;
    while bad[pos] != OP_CHUNK {
        pos += 9 + u64::from_le_bytes(bad[pos + 1..pos + 9].try_into().unwrap()) as usize;
    }
    let clen = u32::from_le_bytes(bad[pos + 37..pos + 41].try_into().unwrap()) as usize;
    let rlen = u64::from_le_bytes(bad[pos + 41 + clen..pos + 49 + clen].try_into().unwrap());
    let (start, end) = (pos + 49 + clen, pos + 49 + clen + rlen as usize);
    let mut at = start;
    let mut last = at;
    while at < end {
        last = at;
        at += 9 + u64::from_le_bytes(bad[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    let v = u64::from_le_bytes(bad[last + 1..last + 9].try_into().unwrap()) + 100;
    bad[last + 1..last + 9].copy_from_slice(&v.to_le_bytes());
    let (errors, alloc) = read_everything(&bad);
    assert_bounded(&bad, alloc);
    let e = errors.last().expect("an error").to_string();
    assert!(e.contains("an uncompressed chunk: its record at +"), "{e}");
}

#[test]
fn first_sample_near_u64_max_is_a_malformed_block() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let bad = tiny_file(None, &[0, u64::MAX - 10, 100]);
    let (errors, alloc) = read_everything(&bad);
    assert_bounded(&bad, alloc);
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].is_message_error(),
        "reading goes on: {}",
        errors[0]
    );
    assert!(
        errors[0]
            .to_string()
            .contains("past the largest sample index"),
        "{}",
        errors[0]
    );
}

#[test]
fn block_far_ahead_of_its_arrival_is_damage_not_a_gap() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // 2^40 samples at 10.24 kS/s are three years after a block that arrived 20 ms in:
    // the aligner would have filled three years of gap rows.
    let bad = tiny_file(None, &[0, 1 << 40, 100]);
    let (errors, alloc) = read_everything(&bad);
    assert_bounded(&bad, alloc);
    assert_eq!(errors.len(), 1, "{errors:?}");
    let e = errors[0].to_string();
    assert!(
        e.contains("field first_sample") && e.contains("but it arrived 0.020 s after the start"),
        "{e}"
    );
    // Blocks that arrive two hours after their samples were taken (a log time from
    // another clock, or damaged): every one is refused, none is taken as a gap.
    let bad = tiny_file_late(None, &[0, 100], 7_200_000_000_000);
    let (errors, _) = read_everything(&bad);
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert!(
        errors[0]
            .to_string()
            .contains("but arrived 7200.010 s after the start"),
        "{}",
        errors[0]
    );
}

#[test]
fn channel_starting_late_does_not_break_the_aligner_fast_path() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // The fuzzer's case: a twin recording whose first block of one channel is lost,
    // so that channel's queue starts one block after the others'.
    let frames = super::twin_frames();
    let mut w = RecordingWriter::new("late.mcap", Cursor::new(Vec::new())).unwrap();
    let mut dropped = false;
    for f in &frames {
        match f {
            Frame::Session { log_time, session } => w.write_session(*log_time, session).unwrap(),
            Frame::Block {
                log_time,
                publish_time,
                block,
            } => {
                if block.channel == 1 && !dropped {
                    dropped = true;
                    continue;
                }
                w.write_block(*log_time, *publish_time, block).unwrap()
            }
            Frame::Command { log_time, command } => w.write_command(*log_time, command).unwrap(),
            _ => {}
        }
    }
    let bytes = w.finish().unwrap().1.into_inner();
    let (errors, alloc) = read_everything(&bytes);
    assert!(errors.is_empty(), "{errors:?}");
    assert_bounded(&bytes, alloc);
}

#[test]
fn first_blocks_lost_do_not_hang_the_aligner() {
    let _s = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // The fuzzer's hang (case 99540129:16977): the first blocks of every channel are
    // unreadable, so every channel starts at sample 1025, not 0; the aligner chased a
    // queue that started after its next row, doubling it for ever.
    let frames = super::twin_frames();
    let mut w = RecordingWriter::new("lost.mcap", Cursor::new(Vec::new())).unwrap();
    for f in &frames {
        match f {
            Frame::Session { log_time, session } => w.write_session(*log_time, session).unwrap(),
            Frame::Block {
                log_time,
                publish_time,
                block,
            } if block.first_sample >= 1000 => {
                w.write_block(*log_time, *publish_time, block).unwrap()
            }
            Frame::Command { log_time, command } => w.write_command(*log_time, command).unwrap(),
            _ => {}
        }
    }
    let bytes = w.finish().unwrap().1.into_inner();
    // One result, sent once: a channel of one.
    let (tx, rx) = flume::bounded(1);
    std::thread::spawn(move || tx.send(read_everything(&bytes)).unwrap());
    let (errors, _) = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("replay ends (it hung before the fix)");
    assert!(errors.is_empty(), "{errors:?}");
}
