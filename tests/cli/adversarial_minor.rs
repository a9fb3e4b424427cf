//! The minor findings of issue 27 (item 13), each with what is like it:
//! - an `auth_token` no client can send (empty, a space, non-ASCII) stops `serve` at
//!   start, naming the key;
//! - one recording given twice under any name (a hard link too) is used once;
//! - a run whose every point commands the same input has no ratio (not 0.70), and the
//!   report says why;
//! - a block whose rate is not the header's, a command of another axis, a command id
//!   that does not increase: each is named, not accepted silently;
//! - an interactive session stopped with accepted commands still waiting says how many
//!   were not carried out.

use crate::common;

use serde_json::{json, Value};
use stagecal::format::RecordingWriter;
use stagecal::model::{Axis, Frame};
use stagecal::source::sim::{SimConfig, Simulation};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_stagecal")
}

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn a_token_no_client_can_send_stops_serve_at_start() {
    let d = tempfile::tempdir().unwrap();
    for (what, token) in [
        ("empty", "\"\""),
        ("a space", "\"two words\""),
        ("non-ASCII", "\"jeton-\u{e9}\""),
        ("a tab", "\"a\\tb\""),
    ] {
        let cfg = d.path().join("s.toml");
        std::fs::write(
            &cfg,
            format!("[daemon]\nauth_token = {token}\nrecordings_dir = 'rec'\ndata_dir = 'var'\n"),
        )
        .unwrap();
        let o = Command::new(bin())
            .args(["serve", "--config"])
            .arg(&cfg)
            .args(["--bind", "127.0.0.1:0"])
            .current_dir(d.path())
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains("daemon.auth_token"), "{what}: {err}");
    }
}

#[test]
fn one_recording_under_any_name_is_used_once() {
    let d = tempfile::tempdir().unwrap();
    let rec = d.path().join("r.mcap");
    std::fs::copy(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/recordings/paper-resolution-x.mcap"
        ),
        &rec,
    )
    .unwrap();
    std::fs::hard_link(&rec, d.path().join("hard.mcap")).unwrap();
    std::os::unix::fs::symlink(&rec, d.path().join("soft.mcap")).unwrap();
    let o = run(
        d.path(),
        &[
            "replay",
            "--format",
            "json",
            "r.mcap",
            "hard.mcap",
            "soft.mcap",
            "./r.mcap",
        ],
    );
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 1, "{err}");
    assert_eq!(err.matches("is given twice").count(), 3, "{err}");
}

/// The nightly report likewise: a recordings directory holding one file under three
/// names (itself, a hard link, a symlink) reports one run, and says which names it
/// counted once.
#[test]
fn the_nightly_report_counts_a_linked_recording_once() {
    let d = tempfile::tempdir().unwrap();
    let recs = d.path().join("recs");
    std::fs::create_dir(&recs).unwrap();
    let rec = recs.join("a.mcap");
    std::fs::copy(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/recordings/paper-resolution-x.mcap"
        ),
        &rec,
    )
    .unwrap();
    std::fs::hard_link(&rec, recs.join("b-hard.mcap")).unwrap();
    std::os::unix::fs::symlink(&rec, recs.join("c-soft.mcap")).unwrap();
    let o = run(
        d.path(),
        &[
            "report",
            "--since",
            "24h",
            "--recordings",
            "recs",
            "--data",
            "var",
            "--out",
            "out",
            "--format",
            "json",
        ],
    );
    let err = text(&o.stderr);
    assert!(o.status.code().is_some_and(|c| c == 0 || c == 3), "{err}");
    let day = std::fs::read_dir(d.path().join("out"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let v: Value =
        serde_json::from_slice(&std::fs::read(day.join("report.json")).unwrap()).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 1, "{v}");
    let all = v.to_string();
    for name in ["b-hard.mcap", "c-soft.mcap"] {
        assert!(
            all.contains(&format!("{name} is the same file as a.mcap")),
            "{name}: {all}"
        );
    }
}

/// A program of five identical targets (the twin's own noise is all the input spans):
/// no ratio, the reason in the report's warnings, exit 3.
#[test]
fn five_identical_targets_have_no_ratio() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[program]\ntargets_um = [50.0, 50.0, 50.0, 50.0, 50.0]\n",
    )
    .unwrap();
    let rec = d.path().join("same.mcap");
    let o = run(
        d.path(),
        &[
            "simulate",
            "--preset",
            "paper-x",
            "--sample-rate",
            "2048",
            "--config",
            "c.toml",
            "--out",
            "same.mcap",
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = run(
        d.path(),
        &["replay", "--format", "json", &rec.display().to_string()],
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let run0 = &v["runs"][0];
    assert_eq!(run0["points"].as_array().unwrap().len(), 5, "{run0}");
    assert!(run0["ratio"]["slope"].is_null(), "{}", run0["ratio"]);
    let warnings = run0["warnings"].to_string();
    assert!(
        warnings.contains("a run without an input span has no ratio"),
        "{warnings}"
    );
}

/// The twin's frames (paper-resolution-x at 2048 S/s), one of them changed by `edit`,
/// written as a recording; the replay's exit status, and its stdout (the JSON report's
/// warnings) and stderr together.
fn replay_edited(edit: impl Fn(&mut Vec<Frame>)) -> (Option<i32>, String) {
    let mut c = SimConfig::preset("paper-resolution-x").unwrap();
    c.daq.sample_rate_hz = 2048.0;
    c.session.started_ns = 1_797_000_000_000_000_000;
    let mut frames: Vec<Frame> = Simulation::new(c).unwrap().collect();
    edit(&mut frames);
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("edited.mcap");
    let f = std::fs::File::create(&p).unwrap();
    let mut w = RecordingWriter::new("edited", std::io::BufWriter::new(f)).unwrap();
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
    let o = run(d.path(), &["replay", "--format", "json", "edited.mcap"]);
    (o.status.code(), text(&o.stdout) + &text(&o.stderr))
}

#[test]
fn a_block_or_command_that_contradicts_its_header_is_named() {
    let (code, err) = replay_edited(|frames| {
        let b = frames
            .iter_mut()
            .find_map(|f| match f {
                Frame::Block { block, .. } if block.first_sample > 2048 => Some(block),
                _ => None,
            })
            .unwrap();
        b.sample_rate_hz = 4096.0;
    });
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("sample_rate_hz") && err.contains("the session header 2048 S/s"),
        "{err}"
    );

    let (code, err) = replay_edited(|frames| {
        let cmd = frames
            .iter_mut()
            .filter_map(|f| match f {
                Frame::Command { command, .. } => Some(command),
                _ => None,
            })
            .nth(3)
            .unwrap();
        cmd.axis = Axis::Y;
    });
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("turns the y screw in a session of the x axis"),
        "{err}"
    );

    let (code, err) = replay_edited(|frames| {
        let cmd = frames
            .iter_mut()
            .filter_map(|f| match f {
                Frame::Command { command, .. } => Some(command),
                _ => None,
            })
            .nth(4)
            .unwrap();
        cmd.command_id = 1;
    });
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("command_id 1 after command_id 3"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_interactive_session_stopped_early_says_which_commands_never_ran() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = common::config(dir.path());
    let server = common::start(&cfg).await;
    let addr = server.addr;
    let r = common::post(
        addr,
        "/api/v1/sessions",
        &json!({
            "kind": "interactive",
            "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 2.0,
                       "seed": 2, "sample_rate_hz": 2048},
            "record": true
        }),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    // Ten targets posted at once: at twice real time each takes seconds, so most wait.
    for i in 0..10 {
        let r = common::post(
            addr,
            &format!("/api/v1/sessions/{id}/commands"),
            &json!({"axis": "x", "target_deg": 10.0 * (i + 1) as f64, "direction": "up"}),
        )
        .await;
        assert_eq!(r.status, 202, "{}", r.text());
    }
    let r = common::post_empty(addr, &format!("/api/v1/sessions/{id}/stop")).await;
    assert!(r.status < 300, "{}", r.text());
    let v = common::wait_for("the session to end", Duration::from_secs(60), || async {
        let v = common::get(addr, &format!("/api/v1/sessions/{id}"))
            .await
            .json();
        (v["state"] != "running").then_some(v)
    })
    .await;
    assert_eq!(v["state"], "stopped", "{v}");
    // The pace achieved is never above the one asked (a twin that keeps up reports it
    // exactly; on a loaded machine it says how far behind it fell).
    let achieved = v["progress"]["achieved_speed"].as_f64().unwrap();
    assert!(achieved > 0.0 && achieved <= 2.0, "{v}");
    let warnings =
        v["report"]["runs"][0]["warnings"].to_string() + &v["report"]["warnings"].to_string();
    assert!(
        warnings.contains("accepted commands were not carried out"),
        "{warnings}\n{v}"
    );
    server.shutdown().await.unwrap();
}
