//! Any valid MCAP layout of a recording replays to the same report as the file stagecal
//! wrote: each shipped recording rewritten by the `mcap` crate's writer with every
//! compression of the specification (zstd, lz4, none), in small and large chunks or
//! none, in file order or topic by topic (so that chunks overlap in time, as other
//! tools write them). Indexed files are read through their chunk indexes; unindexed
//! ones as a stream, where too much disorder is an error naming the log times.
//! (CI repeats this with the Python `mcap` writer: `tests/interop/rewrite_layouts.py`.)

use stagecal::align::CaptureConfig;
use stagecal::format::info::info;
use stagecal::format::{FormatError, FrameReader};
use stagecal::model::Frame;
use stagecal::pipeline::replay::replay_file;
use stagecal::report::RunReport;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn recording(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
}

#[derive(Clone, Copy, Debug)]
struct Layout {
    compression: Option<mcap::Compression>,
    /// None: no chunks.
    chunk_size: Option<u64>,
    /// Every topic written in turn (chunks overlap in time).
    by_topic: bool,
    /// Summary and indexes written.
    indexed: bool,
}

/// Rewrites `input` with the `mcap` writer in `layout`.
fn rewrite(input: &Path, out: &Path, layout: Layout) {
    let bytes = std::fs::read(input).unwrap();
    let mut messages: Vec<mcap::Message> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    if layout.by_topic {
        // Stable: each topic keeps its own order; `/session` first (format v1 needs
        // it first), then each topic in turn.
        messages.sort_by_key(|m| (m.channel.topic != "/session", m.channel.topic.clone()));
    }
    let mut opts = mcap::WriteOptions::new()
        .compression(layout.compression)
        .use_chunks(layout.chunk_size.is_some())
        .chunk_size(layout.chunk_size);
    if !layout.indexed {
        opts = opts
            .emit_summary_records(false)
            .emit_summary_offsets(false)
            .emit_message_indexes(false)
            .emit_chunk_indexes(false)
            .emit_statistics(false)
            .repeat_channels(false)
            .repeat_schemas(false);
    }
    let file = std::io::BufWriter::new(std::fs::File::create(out).unwrap());
    let mut w = opts.create(file).unwrap();
    for m in &messages {
        w.write(m).unwrap();
    }
    w.finish().unwrap();
}

fn report(path: &Path) -> Result<RunReport, FormatError> {
    replay_file(path, &CaptureConfig::default(), &|_| {}).map(|mut r| {
        r.recording = String::new();
        r
    })
}

fn frames(r: FrameReader<impl std::io::Read>) -> Vec<Frame> {
    r.collect::<Result<Vec<_>, _>>().unwrap()
}

fn layouts() -> Vec<Layout> {
    let mut v = Vec::new();
    for compression in [
        Some(mcap::Compression::Zstd),
        Some(mcap::Compression::Lz4),
        None,
    ] {
        for chunk_size in [Some(64 << 10), Some(1 << 20)] {
            for by_topic in [false, true] {
                v.push(Layout {
                    compression,
                    chunk_size,
                    by_topic,
                    indexed: true,
                });
            }
        }
    }
    v.push(Layout {
        compression: None,
        chunk_size: None,
        by_topic: false,
        indexed: true,
    });
    v.push(Layout {
        compression: Some(mcap::Compression::Lz4),
        chunk_size: Some(64 << 10),
        by_topic: false,
        indexed: false,
    });
    v
}

#[test]
fn shipped_recordings_read_the_same_indexed_and_streamed() {
    for name in ["paper-x.mcap", "paper-y.mcap", "paper-resolution-x.mcap"] {
        let p = recording(name);
        let r = FrameReader::open(&p).unwrap();
        assert!(
            r.is_indexed(),
            "{name}: a complete file is read through its indexes"
        );
        let a = frames(r);
        let s = FrameReader::open_streaming(&p).unwrap();
        assert!(!s.is_indexed());
        let b = frames(s);
        assert_eq!(a.len(), b.len(), "{name}");
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "{name}: frame {i}");
        }
    }
}

/// Every frame until the first error, and the error's message.
fn frames_until_error(r: FrameReader<impl std::io::Read>) -> (Vec<Frame>, Option<String>) {
    let mut ok = Vec::new();
    for f in r {
        match f {
            Ok(f) => ok.push(f),
            Err(e) => return (ok, Some(e.to_string())),
        }
    }
    (ok, None)
}

#[test]
fn any_number_of_chunk_workers_gives_the_same_frames_and_the_same_first_error() {
    // Chunks are fetched on worker threads (worker w of n takes chunks w, w + n, ...):
    // the frames, and where a damaged chunk stops them, must not depend on n. paper-x
    // rewritten topic by topic in 64 KiB chunks: many chunks, overlapping in time.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("by-topic.mcap");
    rewrite(
        &recording("paper-x.mcap"),
        &file,
        Layout {
            compression: Some(mcap::Compression::Zstd),
            chunk_size: Some(64 << 10),
            by_topic: true,
            indexed: true,
        },
    );
    let streamed = frames(FrameReader::open_streaming(recording("paper-x.mcap")).unwrap());
    for workers in 1..=4 {
        let r = FrameReader::open_with_workers(&file, workers).unwrap();
        assert!(r.is_indexed());
        let got = frames(r);
        assert_eq!(got.len(), streamed.len(), "{workers} workers");
        // The by-topic file has the same messages; in log-time order they tie-break
        // by file order, so compare as sets of (log time, frame) per topic order.
        let key = |f: &Frame| format!("{f:?}");
        let mut a: Vec<String> = got.iter().map(key).collect();
        let mut b: Vec<String> = streamed.iter().map(key).collect();
        a.sort();
        b.sort();
        assert!(a == b, "{workers} workers: other frames");
    }
    // A damaged chunk halfway through: the CRC check fails in a worker; the reader
    // gives every frame before that chunk's, then the error, whatever the count.
    let bytes = std::fs::read(recording("paper-x.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    assert!(chunks.len() >= 4, "{} chunks", chunks.len());
    let c = &chunks[chunks.len() / 2];
    let at = (c.chunk_start_offset + c.chunk_length - 16) as usize;
    let mut damaged = bytes.clone();
    damaged[at] ^= 0x55;
    let bad = dir.path().join("damaged.mcap");
    std::fs::write(&bad, &damaged).unwrap();
    let one = frames_until_error(FrameReader::open_with_workers(&bad, 1).unwrap());
    let err = one.1.clone().expect("the damaged chunk is an error");
    assert!(
        err.contains(&format!("byte {}", c.chunk_start_offset)),
        "names the chunk: {err}"
    );
    assert!(
        !one.0.is_empty() && one.0.len() < streamed.len(),
        "{}",
        one.0.len()
    );
    for workers in 2..=4 {
        let n = frames_until_error(FrameReader::open_with_workers(&bad, workers).unwrap());
        assert_eq!(n.1, one.1, "{workers} workers: the error");
        assert!(n.0 == one.0, "{workers} workers: the frames before it");
    }
}

#[test]
fn every_layout_replays_to_the_same_report() {
    let dir = tempfile::tempdir().unwrap();
    let mut checked = BTreeMap::new();
    for name in ["paper-resolution-x.mcap", "paper-y.mcap"] {
        let original = report(&recording(name)).unwrap();
        assert!(original.points.len() >= 10, "{name}");
        for (k, layout) in layouts().into_iter().enumerate() {
            let out = dir.path().join(format!("{k}-{name}"));
            rewrite(&recording(name), &out, layout);
            let r = FrameReader::open(&out).unwrap();
            assert_eq!(
                r.is_indexed(),
                layout.indexed && layout.chunk_size.is_some(),
                "{name} {layout:?}"
            );
            let got = report(&out).unwrap_or_else(|e| panic!("{name} {layout:?}: {e}"));
            assert_eq!(got.points, original.points, "{name} {layout:?}: points");
            assert_eq!(got, original, "{name} {layout:?}: report");
            let i = info(&out).unwrap();
            assert!(i.complete, "{name} {layout:?}: {:?}", i.problem);
            assert_eq!(i.topics, info(&recording(name)).unwrap().topics);
            *checked.entry(name).or_insert(0) += 1;
        }
    }
    assert_eq!(checked.len(), 2);
}

#[test]
fn info_describes_each_layout() {
    let dir = tempfile::tempdir().unwrap();
    let src = recording("paper-resolution-x.mcap");
    let cases = [
        (Some(mcap::Compression::Lz4), Some(64 << 10), "lz4"),
        (Some(mcap::Compression::Zstd), Some(64 << 10), "zstd"),
        (None, Some(64 << 10), ""),
    ];
    for (compression, chunk_size, key) in cases {
        let out = dir.path().join(format!("{key}.mcap"));
        rewrite(
            &src,
            &out,
            Layout {
                compression,
                chunk_size,
                by_topic: true,
                indexed: true,
            },
        );
        let i = info(&out).unwrap();
        let c = i.compression.as_ref().expect("chunk facts");
        assert_eq!(c.chunks.keys().collect::<Vec<_>>(), vec![key], "{key}");
        assert!(c.chunks[key] > 10, "{key}: {:?}", c.chunks);
        let text = i.to_text();
        assert!(text.contains("complete:    yes"), "{text}");
    }
    // No chunks: no chunk facts, and the listing says how the file is laid out.
    let out = dir.path().join("unchunked.mcap");
    rewrite(
        &src,
        &out,
        Layout {
            compression: None,
            chunk_size: None,
            by_topic: false,
            indexed: true,
        },
    );
    let i = info(&out).unwrap();
    assert!(i.complete);
    assert!(i.compression.is_none());
}

#[test]
fn an_unindexed_file_out_of_order_is_an_error_naming_log_times() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("by-topic-unindexed.mcap");
    rewrite(
        &recording("paper-resolution-x.mcap"),
        &out,
        Layout {
            compression: Some(mcap::Compression::Zstd),
            chunk_size: Some(64 << 10),
            by_topic: true,
            indexed: false,
        },
    );
    assert!(!FrameReader::open(&out).unwrap().is_indexed());
    let e = report(&out).expect_err("too much disorder to stream");
    assert!(
        matches!(e, FormatError::Disorder { indexed: false, .. }),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("log time") && msg.contains("more out of order"),
        "{msg}"
    );
    assert!(msg.contains("by-topic-unindexed.mcap"), "{msg}");
}
