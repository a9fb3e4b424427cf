//! Recording format v1 end to end: what a recording embeds, what the reader says about
//! damaged and malformed files, flush cadence, recovery.

use stagecal::format::recorder::{Cadence, RecordMsg};
use stagecal::format::{info, FormatError, FrameReader, Recorder, RecorderConfig, RecordingWriter};
use stagecal::model::{Frame, SampleBlock, ScrewCommand, Session};
use stagecal::source::sim::{SimConfig, Simulation};
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;
use std::time::Duration;

fn small_config() -> SimConfig {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.program.sweep.count = 4;
    c.daq.sample_rate_hz = 2048.0;
    c
}

/// Writes a small twin recording into memory.
fn small_recording(c: SimConfig) -> Vec<u8> {
    let mut w = RecordingWriter::new("mem.mcap", Cursor::new(Vec::new())).unwrap();
    for f in Simulation::new(c).unwrap() {
        w.write_frame(&f).unwrap();
    }
    let (_, cur) = w.finish().unwrap();
    cur.into_inner()
}

fn read_all(name: &str, bytes: &[u8]) -> (Vec<Frame>, Option<FormatError>) {
    let mut frames = Vec::new();
    for f in FrameReader::new(name, Cursor::new(bytes)) {
        match f {
            Ok(f) => frames.push(f),
            Err(e) => return (frames, Some(e)),
        }
    }
    (frames, None)
}

#[test]
fn recording_embeds_exactly_the_schemas_in_the_repository() {
    let bytes = small_recording(small_config());
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fds = protox::compile(["stagecal/v1/sample_block.proto"], [root.join("schemas")]).unwrap();
    let mut fds = fds;
    for f in &mut fds.file {
        f.source_code_info = None;
    }
    let proto_bytes = prost::Message::encode_to_vec(&fds);
    let mut seen = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        let expected: Vec<u8> = match schema.name.as_str() {
            "stagecal.v1.SampleBlock" => proto_bytes.clone(),
            "stagecal.Session" => std::fs::read(root.join("schemas/session.schema.json")).unwrap(),
            "stagecal.ScrewCommand" => {
                std::fs::read(root.join("schemas/screw_command.schema.json")).unwrap()
            }
            other => panic!("unexpected schema {other}"),
        };
        assert_eq!(
            &schema.data[..],
            &expected[..],
            "{} on {}",
            schema.name,
            ch.topic
        );
        seen.insert(
            ch.topic.clone(),
            (ch.message_encoding.clone(), schema.encoding.clone()),
        );
    }
    assert_eq!(seen["/session"], ("json".into(), "jsonschema".into()));
    assert_eq!(seen["/daq/ai1"], ("protobuf".into(), "protobuf".into()));
    assert_eq!(seen["/screw/command"], ("json".into(), "jsonschema".into()));
}

#[test]
fn reader_yields_frames_in_log_time_order_and_round_trips_the_twin() {
    let c = small_config();
    let expected: Vec<Frame> = Simulation::new(c.clone()).unwrap().collect();
    let bytes = small_recording(c);
    let (frames, err) = read_all("mem.mcap", &bytes);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames, expected);
}

#[test]
fn not_an_mcap_file() {
    for bytes in [
        &b""[..],
        b"hello world, this is not a recording",
        b"\x89MCAP",
    ] {
        let (frames, err) = read_all("junk.bin", bytes);
        assert!(frames.is_empty());
        let e = err.expect("an error");
        assert!(matches!(e, FormatError::NotMcap { .. }), "{e}");
        assert!(e.to_string().contains("junk.bin: not an MCAP file"), "{e}");
    }
}

#[test]
fn truncated_at_any_offset_reads_complete_chunks_then_says_how_far() {
    let mut c = small_config();
    c.daq.sample_rate_hz = 10_240.0; // several chunks
    let bytes = small_recording(c);
    let (all, err) = read_all("full.mcap", &bytes);
    assert!(err.is_none());
    let n = bytes.len();
    let mut offsets: Vec<usize> = (1..40).map(|i| i * n / 40).collect();
    offsets.extend([1, 7, 8, 9, 30, n - 1, n - 8, n - 30]);
    for cut in offsets {
        let (frames, err) = read_all("cut.mcap", &bytes[..cut]);
        let e = err.unwrap_or_else(|| panic!("cut at {cut} of {n}: no error"));
        match &e {
            FormatError::Truncated {
                messages, bytes, ..
            } => {
                assert!(*bytes <= cut as u64);
                assert!(*messages as usize >= frames.len());
                assert!(e.to_string().contains("truncated recording"), "{e}");
            }
            // A cut after the data end record, in the summary: every frame was read.
            FormatError::SummaryDamaged { .. } => {
                assert_eq!(frames, all, "cut at {cut}: {e}");
                assert!(e.to_string().contains("read whole"), "{e}");
            }
            FormatError::NotMcap { .. } => assert!(cut <= 8, "cut at {cut}: {e}"),
            FormatError::Session { .. } | FormatError::Empty { .. } => {
                assert!(frames.is_empty(), "cut at {cut}: {e}")
            }
            other => panic!("cut at {cut}: unexpected error {other}"),
        }
        // Whatever was yielded is a prefix of the full read.
        assert_eq!(&all[..frames.len()], &frames[..], "cut at {cut}");
    }
}

fn raw_file(
    topic: &str,
    message_encoding: &str,
    schema: Option<(&str, &str, &[u8])>,
    data: &[u8],
) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let sid = schema.map_or(0, |(n, e, d)| w.add_schema(n, e, d).unwrap());
    let session = include_bytes!("../data/session_example.json");
    let s_schema = w
        .add_schema(
            "stagecal.Session",
            "jsonschema",
            stagecal::format::schemas::SESSION_SCHEMA.as_bytes(),
        )
        .unwrap();
    let s_ch = w
        .add_channel(s_schema, "/session", "json", &BTreeMap::new())
        .unwrap();
    let ch = w
        .add_channel(sid, topic, message_encoding, &BTreeMap::new())
        .unwrap();
    let hdr = |c, t| mcap::records::MessageHeader {
        channel_id: c,
        sequence: 0,
        log_time: t,
        publish_time: t,
    };
    w.write_to_known_channel(&hdr(s_ch, 1_000), session)
        .unwrap();
    w.write_to_known_channel(&hdr(ch, 2_000), data).unwrap();
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn missing_and_unknown_schemas_are_named() {
    let cmd = br#"{"command_id":0,"axis":"x","target_deg":1.0,"direction":"up"}"#;
    let f = raw_file("/screw/command", "json", None, cmd);
    let (_, e) = read_all("a.mcap", &f);
    let e = e.unwrap().to_string();
    assert!(
        e.contains("topic /screw/command") && e.contains("no schema"),
        "{e}"
    );
    let f = raw_file(
        "/screw/command",
        "json",
        Some(("other.Thing", "jsonschema", b"{}")),
        cmd,
    );
    let e = read_all("a.mcap", &f).1.unwrap().to_string();
    assert!(e.contains("unknown schema other.Thing"), "{e}");
    let f = raw_file(
        "/daq/ai1",
        "cdr",
        Some(("stagecal.v1.SampleBlock", "ros2msg", b"x")),
        b"",
    );
    let e = read_all("a.mcap", &f).1.unwrap().to_string();
    assert!(
        e.contains("/daq/ai1") && e.contains("message encoding"),
        "{e}"
    );
}

#[test]
fn malformed_json_and_protobuf_name_topic_field_and_time() {
    let schema = stagecal::format::schemas::SCREW_COMMAND_SCHEMA.as_bytes();
    let f = raw_file(
        "/screw/command",
        "json",
        Some(("stagecal.ScrewCommand", "jsonschema", schema)),
        br#"{"command_id":0,"axis":"x","target_deg":"far","direction":"up"}"#,
    );
    let e = read_all("a.mcap", &f).1.unwrap();
    match &e {
        FormatError::Json {
            topic,
            field,
            log_time,
            ..
        } => {
            assert_eq!(
                (topic.as_str(), field.as_str(), *log_time),
                ("/screw/command", "target_deg", 2_000)
            );
        }
        other => panic!("{other}"),
    }
    assert!(
        e.to_string()
            .contains("field target_deg, log time 1970-01-01T00:00:00.000Z"),
        "{e}"
    );
    let fds = stagecal::format::schemas::SAMPLE_BLOCK_FDS;
    let f = raw_file(
        "/daq/ai1",
        "protobuf",
        Some(("stagecal.v1.SampleBlock", "protobuf", fds)),
        &[0x0a, 0xff, 0xff],
    );
    let e = read_all("a.mcap", &f).1.unwrap();
    assert!(matches!(e, FormatError::Protobuf { .. }), "{e}");
    assert!(e.to_string().contains("topic /daq/ai1"), "{e}");
    // a block whose channel field contradicts its topic
    let block = SampleBlock {
        channel: 2,
        first_sample: 0,
        sample_rate_hz: 1000.0,
        counts: vec![1, 2, 3],
    };
    let f = raw_file(
        "/daq/ai1",
        "protobuf",
        Some(("stagecal.v1.SampleBlock", "protobuf", fds)),
        &prost::Message::encode_to_vec(&block),
    );
    let e = read_all("a.mcap", &f).1.unwrap().to_string();
    assert!(
        e.contains("field channel") && e.contains("says channel 2"),
        "{e}"
    );
}

fn session() -> Session {
    serde_json::from_slice(include_bytes!("../data/session_example.json")).unwrap()
}

fn blocks_file(firsts: &[u64]) -> Vec<u8> {
    let mut w = RecordingWriter::new("mem", Cursor::new(Vec::new())).unwrap();
    w.write_session(0, &session()).unwrap();
    for (i, first) in firsts.iter().enumerate() {
        let b = SampleBlock {
            channel: 1,
            first_sample: *first,
            sample_rate_hz: 10_240.0,
            counts: vec![0; 100],
        };
        w.write_block(1_000 + i as u64, 0, &b).unwrap();
    }
    w.finish().unwrap().1.into_inner()
}

#[test]
fn gap_is_reported_and_backwards_is_an_error() {
    let f = blocks_file(&[0, 100, 250, 350]);
    let mut r = FrameReader::new("g.mcap", Cursor::new(&f));
    let frames: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 5);
    assert_eq!(r.gaps().len(), 1);
    assert_eq!(
        (r.gaps()[0].expected, r.gaps()[0].got, r.gaps()[0].missing()),
        (200, 250, 50)
    );
    let f = blocks_file(&[0, 100, 150]);
    let e = read_all("b.mcap", &f).1.unwrap();
    assert!(
        matches!(
            e,
            FormatError::Backwards {
                expected: 200,
                got: 150,
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string().contains("/daq/ai1, field first_sample"),
        "{e}"
    );
}

#[test]
fn no_session_first_and_empty_recording() {
    let mut w = RecordingWriter::new("mem", Cursor::new(Vec::new())).unwrap();
    let c = ScrewCommand {
        command_id: 0,
        axis: stagecal::model::Axis::X,
        target_deg: 0.0,
        direction: stagecal::model::Direction::Up,
        cycle: 0,
    };
    w.write_command(5, &c).unwrap();
    let f = w.finish().unwrap().1.into_inner();
    let e = read_all("n.mcap", &f).1.unwrap().to_string();
    assert!(
        e.contains("no /session message before the first message (/screw/command"),
        "{e}"
    );
    let w = RecordingWriter::new("mem", Cursor::new(Vec::new())).unwrap();
    let f = w.finish().unwrap().1.into_inner();
    let e = read_all("e.mcap", &f).1.unwrap();
    assert!(matches!(e, FormatError::Empty { .. }), "{e}");
}

/// A recorder on `path` that has been sent the `/session` header.
fn recorder_with_session(path: &Path, capacity: usize, cadence: Cadence) -> Recorder {
    let rec = Recorder::create(path, RecorderConfig { capacity, cadence }).unwrap();
    rec.send(RecordMsg::Session {
        log_time: 0,
        session: Box::new(session()),
    })
    .unwrap();
    rec
}

/// The `i`th block of 10 samples on channel 1.
fn tiny_block(i: u64) -> RecordMsg {
    RecordMsg::Block {
        log_time: 1 + i,
        publish_time: 0,
        block: SampleBlock {
            channel: 1,
            first_sample: i * 10,
            sample_rate_hz: 10_240.0,
            counts: vec![7; 10],
        },
    }
}

#[test]
fn recorder_closes_a_chunk_within_the_flush_interval_so_a_crash_loses_little() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let rec = recorder_with_session(&path, 16, Cadence::Every(Duration::from_millis(200)));
    for i in 0..10u64 {
        rec.send(tiny_block(i)).unwrap();
    }
    // Without any further message, the recorder must put the data on disk.
    std::thread::sleep(Duration::from_millis(700));
    let on_disk = std::fs::read(&path).unwrap();
    let (frames, err) = read_all("live.mcap", &on_disk);
    assert_eq!(
        frames.len(),
        11,
        "everything sent is readable before finish"
    );
    assert!(
        matches!(err, Some(FormatError::Truncated { .. })),
        "{err:?}"
    );
    let summary = rec.finish().unwrap();
    assert_eq!(summary.write.total_messages(), 11);
    assert!(summary.write.flushes >= 1);
    let i = info::info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
}

/// A driven recorder (the daemon's) closes chunks only when its flush handle asks, never
/// on its own clock; a close with nothing new writes nothing; the handle does not keep
/// the recorder alive (`finish` returns with a handle still held), and says so after.
/// The daemon's timer that asks is tested on tokio's paused clock in
/// tests/daemon/daemon_pause.rs.
#[test]
fn a_driven_recorder_closes_chunks_when_asked_and_only_then() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("driven.mcap");
    let rec = recorder_with_session(&path, 4, Cadence::Driven);
    let flush = rec.flush_handle().unwrap();
    for i in 0..10 {
        rec.send(tiny_block(i)).unwrap();
    }
    // Far past the default 1 s interval: nothing closed, nothing readable yet.
    std::thread::sleep(Duration::from_millis(1300));
    assert_eq!(
        flush.flushes(),
        0,
        "a driven recorder keeps no clock of its own"
    );
    let (frames, _) = read_all("driven.mcap", &std::fs::read(&path).unwrap());
    assert!(
        frames.is_empty(),
        "no chunk on disk before a close: {}",
        frames.len()
    );

    let wait_flushes = |n: u64| {
        let t = std::time::Instant::now();
        while flush.flushes() < n && t.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(2));
        }
        flush.flushes()
    };
    assert!(flush.request());
    assert_eq!(wait_flushes(1), 1);
    let (frames, err) = read_all("driven.mcap", &std::fs::read(&path).unwrap());
    assert_eq!(frames.len(), 11, "the close put everything sent on disk");
    assert!(
        matches!(err, Some(FormatError::Truncated { .. })),
        "{err:?}"
    );

    // Nothing new: a request writes no empty chunk.
    assert!(flush.request());
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(flush.flushes(), 1);
    // A request made while blocks are queued is done after the blocks before it.
    for i in 10..30 {
        rec.send(tiny_block(i)).unwrap();
        if i == 12 {
            assert!(flush.request());
        }
    }
    assert_eq!(wait_flushes(2), 2);

    let summary = rec.finish().unwrap();
    assert_eq!(summary.write.total_messages(), 31);
    assert_eq!(summary.write.flushes, 2);
    assert!(!flush.request(), "the recorder has finished");
    let i = info::info(&path).unwrap();
    assert!(i.complete, "{:?}", i.problem);
}

#[test]
fn recover_rewrites_a_truncated_file_that_info_calls_complete() {
    let mut c = small_config();
    c.daq.sample_rate_hz = 10_240.0;
    let bytes = small_recording(c);
    let dir = tempfile::tempdir().unwrap();
    for frac in [3, 5, 9] {
        let cut = bytes.len() * frac / 10;
        let damaged = dir.path().join(format!("cut{frac}.mcap"));
        std::fs::write(&damaged, &bytes[..cut]).unwrap();
        let before = info::info(&damaged).unwrap();
        assert!(!before.complete);
        let (frames, _) = read_all("x", &bytes[..cut]);
        let out = dir.path().join(format!("rec{frac}.mcap"));
        let r = stagecal::format::recover::recover(&damaged, &out).unwrap();
        assert!(r.input_problem.is_some());
        assert_eq!(r.kept as usize, frames.len());
        let after = info::info(&out).unwrap();
        assert!(after.complete, "{:?}", after.problem);
        let (again, err) = read_all("y", &std::fs::read(&out).unwrap());
        assert!(err.is_none());
        assert_eq!(again, frames);
    }
}

#[test]
fn info_reports_gaps_from_dropped_reads() {
    let mut c = small_config();
    c.daq.drop_blocks = vec![5, 9];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gaps.mcap");
    std::fs::write(&path, small_recording(c)).unwrap();
    let i = info::info(&path).unwrap();
    assert!(i.complete);
    // two dropped reads, each a gap on all four channels
    assert_eq!(i.gaps.len(), 8);
    assert!(i.to_text().contains("samples missing"));
}
