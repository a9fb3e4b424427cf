//! Replay of bad input: every failure names the file, the topic or channel, the field
//! and the time where they apply; a usable file gives a report (with warnings) from
//! what is usable; nothing panics. The CLI maps these to its exit status: 2 when no
//! recording could be used, 3 for a report with warnings.

use stagecal::align::CaptureConfig;
use stagecal::format::{RecordingWriter, TopicKind};
use stagecal::model::{fmt_time_ns, Axis, Direction, Frame, Role, ScrewCommand};
use stagecal::pipeline::replay::replay_file;
use stagecal::report::RunReport;
use stagecal::source::sim::config::OverRange;
use stagecal::source::sim::{SimConfig, Simulation, Truth};
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A short x run at a low rate (4 targets, ~19 s at 2048 S/s, reads of 205 samples).
fn small() -> SimConfig {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.seed = 31;
    c.program.sweep.count = 4;
    c.daq.sample_rate_hz = 2048.0;
    c
}

fn sim(c: SimConfig) -> (Vec<Frame>, Truth) {
    let s = Simulation::new(c).unwrap();
    let truth = s.truth().clone();
    (s.collect(), truth)
}

/// Writes frames as a recording with the format's writer.
fn write(path: &Path, frames: impl IntoIterator<Item = Frame>) {
    let f = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = RecordingWriter::new(path.display().to_string(), f).unwrap();
    for f in frames {
        w.write_frame(&f).unwrap();
    }
    w.finish().unwrap().1.flush().unwrap();
}

fn replay(path: &Path) -> RunReport {
    replay_file(path, &CaptureConfig::default(), &|_| {})
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn replay_err(path: &Path) -> String {
    match replay_file(path, &CaptureConfig::default(), &|_| {}) {
        Ok(r) => panic!(
            "{}: expected an error, got {} points",
            path.display(),
            r.points.len()
        ),
        Err(e) => e.to_string(),
    }
}

/// `stagecal replay --format json FILE`: the exit status, stdout and stderr.
fn cli(path: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["replay", "--format", "json"])
        .arg(path)
        .output()
        .unwrap();
    (
        out.status.code().expect("exited, not killed by a signal"),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn has(warnings: &[String], parts: &[&str]) -> bool {
    warnings.iter().any(|w| parts.iter().all(|p| w.contains(p)))
}

#[track_caller]
fn assert_warning(warnings: &[String], parts: &[&str]) {
    assert!(
        has(warnings, parts),
        "no warning with all of {parts:?} in {warnings:#?}"
    );
}

fn command_time(truth: &Truth, id: u64) -> u64 {
    truth.points[id as usize].log_time_ns
}

#[test]
fn empty_file_is_unusable() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.mcap");
    std::fs::write(&path, b"").unwrap();
    let e = replay_err(&path);
    assert!(e.contains(&path.display().to_string()), "{e}");
    assert!(
        e.contains("not an MCAP file") && e.contains("empty (0 bytes)"),
        "{e}"
    );
    let (code, stdout, stderr) = cli(&path);
    assert_eq!(code, 2, "{stderr}");
    assert!(stdout.is_empty(), "{stdout}");
    assert!(stderr.contains(&path.display().to_string()), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn valid_mcap_without_messages_is_unusable() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nothing.mcap");
    write(&path, []);
    let e = replay_err(&path);
    assert!(e.contains(&path.display().to_string()), "{e}");
    assert!(e.contains("the recording is empty (no messages)"), "{e}");
    assert_eq!(cli(&path).0, 2);
}

#[test]
fn no_session_is_unusable() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-session.mcap");
    let (frames, _) = sim(small());
    let first = frames[1].log_time();
    assert!(matches!(frames[1], Frame::Block { .. }));
    write(&path, frames.into_iter().skip(1));
    let e = replay_err(&path);
    assert!(e.contains(&path.display().to_string()), "{e}");
    assert!(
        e.contains(&format!(
            "no /session message before the first message (/daq/ai0 at log time {})",
            fmt_time_ns(first)
        )),
        "{e}"
    );
    let (code, _, stderr) = cli(&path);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no /session"), "{stderr}");
}

/// Regression (unknown_channel reported once per block): the aligner's "report once per
/// channel" looked only at the outputs not yet returned, so every block of the channel
/// added the same warning again.
#[test]
fn a_channel_the_session_lacks_is_ignored_with_one_warning() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ai4.mcap");
    let mut c = small();
    c.daq.channels = vec![Role::Input, Role::X, Role::Y, Role::Z, Role::Aux];
    let (mut frames, truth) = sim(c);
    let Frame::Session { session, .. } = &mut frames[0] else {
        panic!()
    };
    session.channels.retain(|ch| ch.channel != 4);
    let first_ai4 = frames
        .iter()
        .find(|f| matches!(f, Frame::Block { block, .. } if block.channel == 4))
        .unwrap()
        .log_time();
    write(&path, frames);
    let r = replay(&path);
    assert_eq!(
        r.points.len(),
        truth.points.len(),
        "{:#?}",
        r.stats.warnings
    );
    let about_ai4: Vec<&String> = r
        .stats
        .warnings
        .iter()
        .filter(|w| w.contains("/daq/ai4"))
        .collect();
    assert_eq!(about_ai4.len(), 1, "{about_ai4:#?}");
    assert!(
        about_ai4[0].contains("the session lists no channel 4")
            && about_ai4[0].contains(&fmt_time_ns(first_ai4)),
        "{}",
        about_ai4[0]
    );
    assert_eq!(r.stats.warnings.len(), 1, "{:#?}", r.stats.warnings);
}

#[test]
fn a_session_without_z_sensor_has_null_z_errors_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-z.mcap");
    let mut c = small();
    c.daq.channels = vec![Role::Input, Role::X, Role::Y];
    let (frames, truth) = sim(c);
    write(&path, frames);
    let r = replay(&path);
    assert_eq!(r.points.len(), truth.points.len());
    assert!(r.points.iter().all(|p| p.z_um.is_none()));
    assert!(r.stats.errors.z.is_none());
    assert!(r.stats.errors.x.is_some() && r.stats.errors.y.is_some());
    assert_eq!(r.stats.cross_coupling_percent[&Role::Z], None);
    assert_warning(
        &r.stats.warnings,
        &[
            "errors.z",
            "cross_coupling_percent.z",
            "z_um missing",
            "4 of 4 points",
        ],
    );
    let (code, stdout, _) = cli(&path);
    assert_eq!(code, 3);
    assert!(stdout.contains("\"z\": null"), "{stdout}");
}

#[test]
fn a_command_for_another_axis_than_the_sessions_gives_no_point_and_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-y.mcap");
    let mut c = small();
    c.daq.channels = vec![Role::Input, Role::X, Role::Z];
    let (mut frames, truth) = sim(c);
    // A y-screw command shortly before command 2, after command 1's window is final.
    let t = command_time(&truth, 2) - 100_000_000;
    let at = frames.iter().position(|f| f.log_time() >= t).unwrap();
    let y = ScrewCommand {
        command_id: 99,
        axis: Axis::Y,
        target_deg: 90.0,
        direction: Direction::Up,
        cycle: 0,
    };
    frames.insert(
        at,
        Frame::Command {
            log_time: t,
            command: y,
        },
    );
    write(&path, frames);
    let r = replay(&path);
    let ids: Vec<u64> = r.points.iter().map(|p| p.command_id).collect();
    assert_eq!(ids, [0, 1, 2, 3], "{:#?}", r.stats.warnings);
    assert_warning(
        &r.stats.warnings,
        &[
            "command 100 (command_id 99)",
            &fmt_time_ns(t),
            "turns the y screw",
            "in a session of the x axis",
        ],
    );
}

#[test]
fn commands_without_samples_after_them() {
    let dir = tempfile::tempdir().unwrap();
    // Only the session and the commands: no point at all, a warning per command.
    let (frames, truth) = sim(small());
    let only_commands: Vec<Frame> = frames
        .iter()
        .filter(|f| matches!(f, Frame::Session { .. } | Frame::Command { .. }))
        .cloned()
        .collect();
    let path = dir.path().join("commands-only.mcap");
    write(&path, only_commands);
    let r = replay(&path);
    assert!(r.points.is_empty());
    for id in 0..4 {
        let t = fmt_time_ns(command_time(&truth, id));
        assert_warning(
            &r.stats.warnings,
            // People count commands from 1; the wire's command_id from 0.
            &[&format!("command {} at {t}", id + 1), "no samples after it"],
        );
    }
    assert_warning(
        &r.stats.warnings,
        &[&path.display().to_string(), "no point was captured"],
    );
    assert_eq!(cli(&path).0, 3);

    // One more command after the last sample: that one is warned about, the rest kept.
    let mut more = frames;
    let end = more.last().unwrap().log_time() + 1_000_000_000;
    more.push(Frame::Command {
        log_time: end,
        command: ScrewCommand {
            command_id: 4,
            axis: Axis::X,
            target_deg: 0.0,
            direction: Direction::Down,
            cycle: 0,
        },
    });
    let path = dir.path().join("late-command.mcap");
    write(&path, more);
    let r = replay(&path);
    assert_eq!(r.points.len(), 4);
    assert_warning(
        &r.stats.warnings,
        &[
            // command_id 4 is the fifth command: people count from 1.
            &format!("command 5 at {}", fmt_time_ns(end)),
            "no samples after it",
        ],
    );
    assert_eq!(r.stats.warnings.len(), 1, "{:#?}", r.stats.warnings);
}

#[test]
fn a_truncated_file_gives_a_report_from_what_was_read_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    // The shipped paper-x recording has several 1 MiB chunks.
    let full_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
    let full = replay(&full_path);
    assert!(full.stats.warnings.is_empty());
    assert_eq!(cli(&full_path).0, 0);
    let bytes = std::fs::read(&full_path).unwrap();
    let path = dir.path().join("cut60.mcap");
    std::fs::write(&path, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let r = replay(&path);
    assert!(
        !r.points.is_empty() && r.points.len() < full.points.len(),
        "{} points",
        r.points.len()
    );
    assert_warning(
        &r.stats.warnings,
        &[
            &path.display().to_string(),
            "truncated recording",
            "up to log time 2026-",
        ],
    );
    // What was read is what the full file says (the last point may have lost its window).
    for (p, q) in r.points.iter().zip(&full.points).take(r.points.len() - 1) {
        assert_eq!(p.command_id, q.command_id);
        assert_eq!(p.x_um, q.x_um, "command {}", p.command_id);
        assert_eq!(p.input_um, q.input_um, "command {}", p.command_id);
    }
    let (code, stdout, stderr) = cli(&path);
    assert_eq!(code, 3, "{stderr}");
    assert!(stdout.contains("truncated recording"), "{stdout}");

    // Anywhere else the file is cut: a report or an error, never a panic.
    let (frames, _) = sim(small());
    let small_path = dir.path().join("small.mcap");
    write(&small_path, frames);
    let bytes = std::fs::read(&small_path).unwrap();
    for k in 1..20 {
        let cut = dir.path().join(format!("cut-{k}.mcap"));
        std::fs::write(&cut, &bytes[..bytes.len() * k / 20]).unwrap();
        let _ = replay_file(&cut, &CaptureConfig::default(), &|_| {});
    }
}

/// Window of `id` in device seconds from the session start: (start, end).
fn window_s(r: &RunReport, truth: &Truth, id: u64) -> (f64, f64) {
    let p = r.points.iter().find(|p| p.command_id == id).unwrap();
    let started = truth.config.session.started_ns;
    let t0 = (command_time(truth, id) - started) as f64 * 1e-9 + p.settle_s;
    (t0, t0 + p.samples as f64 / truth.config.daq.sample_rate_hz)
}

#[test]
fn a_gap_inside_a_capture_window_drops_that_point_only() {
    let dir = tempfile::tempdir().unwrap();
    let c = small();
    let (frames, truth) = sim(c.clone());
    let base_path = dir.path().join("base.mcap");
    write(&base_path, frames);
    let base = replay(&base_path);
    // Drop the read in the middle of command 2's window (0.3 s; reads are 0.1 s).
    let (a, b) = window_s(&base, &truth, 2);
    let mid = (a + b) / 2.0 * truth.parameters.true_sample_rate_hz;
    let read = (mid / truth.parameters.block_size as f64) as u64;
    let mut c = c;
    c.daq.drop_blocks = vec![read];
    let (frames, _) = sim(c);
    let path = dir.path().join("gap.mcap");
    write(&path, frames);
    let r = replay(&path);
    let ids: Vec<u64> = r.points.iter().map(|p| p.command_id).collect();
    assert_eq!(ids, [0, 1, 3], "{:#?}", r.stats.warnings);
    let k = read * truth.parameters.block_size as u64;
    assert_warning(
        &r.stats.warnings,
        &[
            &format!("command 3 at {}", fmt_time_ns(command_time(&truth, 2))),
            "touches a gap",
            "/daq/ai0",
            &format!("at sample {k}, 2026-"),
            "no point",
        ],
    );
    // The read is lost on every channel; the aligner names the first channel of a bad
    // row.
    assert_warning(
        &r.stats.warnings,
        &[&format!(
            "/daq/ai0: samples missing from sample {k} at 2026-"
        )],
    );
    assert_eq!(r.stats.warnings.len(), 2, "{:#?}", r.stats.warnings);
    // The other points are those of the run without the gap.
    for p in &r.points {
        let q = base
            .points
            .iter()
            .find(|q| q.command_id == p.command_id)
            .unwrap();
        assert_eq!(
            (p.input_um, p.x_um, p.samples),
            (q.input_um, q.x_um, q.samples)
        );
    }
}

#[test]
fn an_over_range_sensor_inside_a_capture_window_drops_that_point_only() {
    let dir = tempfile::tempdir().unwrap();
    let c = small();
    let (frames, truth) = sim(c.clone());
    let base_path = dir.path().join("base.mcap");
    write(&base_path, frames);
    let base = replay(&base_path);
    let (a, b) = window_s(&base, &truth, 1);
    let mut c = c;
    c.daq.over_range = vec![OverRange {
        role: Role::X,
        at_s: (a + b) / 2.0,
        duration_s: 0.01,
    }];
    let (frames, _) = sim(c);
    let path = dir.path().join("over.mcap");
    write(&path, frames);
    let r = replay(&path);
    let ids: Vec<u64> = r.points.iter().map(|p| p.command_id).collect();
    assert_eq!(ids, [0, 2, 3], "{:#?}", r.stats.warnings);
    assert_warning(
        &r.stats.warnings,
        &[
            &format!("command 2 at {}", fmt_time_ns(command_time(&truth, 1))),
            "touches an over-range sample on /daq/ai1 at sample",
            ", 2026-",
            "no point",
        ],
    );
    assert_warning(
        &r.stats.warnings,
        &[
            "/daq/ai1 (x): reading outside its range [0, 500] µm at sample",
            "2026-",
        ],
    );
    for p in &r.points {
        let q = base
            .points
            .iter()
            .find(|q| q.command_id == p.command_id)
            .unwrap();
        assert_eq!(
            (p.input_um, p.x_um, p.samples),
            (q.input_um, q.x_um, q.samples)
        );
    }
}

/// Writes frames with the raw `mcap` writer, replacing the JSON of the command with
/// id `bad_id` by `bad_json`.
fn write_raw_with_bad_command(path: &Path, frames: &[Frame], bad_id: u64, bad_json: &[u8]) {
    let f = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("stagecal")
        .create(f)
        .unwrap();
    let mut channels: BTreeMap<TopicKind, u16> = BTreeMap::new();
    let mut channel = |w: &mut mcap::Writer<_>, kind: TopicKind| -> u16 {
        *channels.entry(kind).or_insert_with(|| {
            let s = kind.spec();
            let schema = w
                .add_schema(s.schema_name, s.schema_encoding, s.schema_data)
                .unwrap();
            w.add_channel(schema, &kind.topic(), s.message_encoding, &BTreeMap::new())
                .unwrap()
        })
    };
    for f in frames {
        let (kind, log_time, publish_time, data) = match f {
            Frame::Session { log_time, session } => (
                TopicKind::Session,
                *log_time,
                *log_time,
                serde_json::to_vec(session).unwrap(),
            ),
            Frame::Block {
                log_time,
                publish_time,
                block,
            } => (
                TopicKind::Daq(block.channel),
                *log_time,
                *publish_time,
                prost::Message::encode_to_vec(block),
            ),
            Frame::Command { log_time, command } => {
                let data = if command.command_id == bad_id {
                    bad_json.to_vec()
                } else {
                    serde_json::to_vec(command).unwrap()
                };
                (TopicKind::Command, *log_time, *log_time, data)
            }
            _ => continue,
        };
        let channel_id = channel(&mut w, kind);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: 0,
            log_time,
            publish_time,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().flush().unwrap();
}

#[test]
fn a_malformed_command_is_skipped_with_a_warning_and_the_rest_analyzed() {
    let dir = tempfile::tempdir().unwrap();
    let (frames, truth) = sim(small());
    let base_path = dir.path().join("base.mcap");
    write(&base_path, frames.clone());
    let base = replay(&base_path);
    let cases: [(&str, &[u8], &str); 3] = [
        (
            "wrong-type",
            br#"{"command_id":2,"axis":"x","target_deg":"far","direction":"up"}"#,
            "field target_deg",
        ),
        (
            "missing-field",
            br#"{"command_id":2,"axis":"x","direction":"up"}"#,
            "field target_deg",
        ),
        ("not-json", b"\x00\x01garbage", "field (message)"),
    ];
    let t = fmt_time_ns(command_time(&truth, 2));
    for (name, json, field) in cases {
        let path: PathBuf = dir.path().join(format!("{name}.mcap"));
        write_raw_with_bad_command(&path, &frames, 2, json);
        let r = replay(&path);
        assert_warning(
            &r.stats.warnings,
            &[
                "skipped a malformed message",
                &path.display().to_string(),
                "topic /screw/command",
                field,
                &format!("log time {t}"),
            ],
        );
        let ids: Vec<u64> = r.points.iter().map(|p| p.command_id).collect();
        assert_eq!(ids, [0, 1, 3], "{name}: {:#?}", r.stats.warnings);
        for p in &r.points {
            let q = base
                .points
                .iter()
                .find(|q| q.command_id == p.command_id)
                .unwrap();
            assert_eq!((p.input_um, p.x_um), (q.input_um, q.x_um), "{name}");
        }
        assert!(
            r.stats.ratio.slope.is_some(),
            "{name}: the rest is analyzed"
        );
        if name == "wrong-type" {
            let (code, stdout, stderr) = cli(&path);
            assert_eq!(code, 3, "{stderr}");
            assert!(stdout.contains("skipped a malformed message"), "{stdout}");
        }
    }
}
