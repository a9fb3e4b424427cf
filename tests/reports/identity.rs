//! Every report names what was measured: the stage, the start, the DAQ and the
//! sensors from the session header, and a twin run says prominently that it is not a
//! measurement. Checked over every renderer (`RENDERERS`: replay's text, Markdown
//! and JSON; the nightly page, report.md and report.json) × every kind of header
//! (`CASES`: the twin's, a header saying `simulated: false`, a header with no stage
//! and no DAQ identity), through the binary, on recordings written here with the
//! format's writer.

use chrono::{Local, NaiveDate, NaiveTime};
use stagecal::format::RecordingWriter;
use stagecal::model::{Frame, Session};
use stagecal::source::sim::{SimConfig, Simulation};
use std::io::{BufWriter, Write};
use std::path::Path;
use std::process::Command;

const TWIN: &str = "SIMULATED (physics twin), not a measurement";

/// A header kind, how to make it from the twin's, and what every renderer must show.
struct Case {
    name: &'static str,
    edit: fn(&mut Session),
    /// Texts every output of the run holds.
    shows: &'static [&'static str],
    simulated: bool,
    /// `identity.stage_id` and `identity.daq_serial` in JSON.
    stage: Option<&'static str>,
    serial: Option<&'static str>,
}

const CASES: [Case; 3] = [
    Case {
        name: "twin",
        edit: |_| {},
        shows: &[
            "FPS-01",
            "NI USB-4432",
            "SIM-4432-0001",
            "ECL202",
            "2026-12-13",
        ],
        simulated: true,
        stage: Some("FPS-01"),
        serial: Some("SIM-4432-0001"),
    },
    Case {
        name: "measured",
        edit: |s| {
            s.stage.as_mut().unwrap().id = "FPS-07".into();
            s.daq.serial = Some("01F2A3B4".into());
            s.daq.simulated = Some(false);
            s.channels[1].sensor = Some("ECL202-C3".into());
        },
        shows: &[
            "FPS-07",
            "NI USB-4432",
            "01F2A3B4",
            "ECL202-C3",
            "simulated: false",
        ],
        simulated: false,
        stage: Some("FPS-07"),
        serial: Some("01F2A3B4"),
    },
    Case {
        name: "bare",
        edit: |s| {
            s.stage = None;
            s.daq.model = None;
            s.daq.serial = None;
            s.daq.simulated = None;
            for c in &mut s.channels {
                c.sensor = None;
            }
        },
        shows: &[
            "not named in the session header",
            "sensor not named",
            "not stated in the session header",
        ],
        simulated: false,
        stage: None,
        serial: None,
    },
];

/// The outputs: a name, and the output of one run through it (`dir` holds the
/// recording `run.mcap` alone).
type Render = fn(&Path) -> String;

const RENDERERS: [(&str, Render); 6] = [
    ("replay text", |d| replay(d, "text")),
    ("replay markdown", |d| replay(d, "markdown")),
    ("replay json", |d| replay(d, "json")),
    ("nightly page", |d| nightly(d, "index.html")),
    ("nightly report.md", |d| nightly(d, "report.md")),
    ("nightly report.json", |d| nightly(d, "report.json")),
];

const DAY: (i32, u32, u32) = (2026, 12, 13);

fn stagecal() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stagecal"));
    c.env_remove("STAGECAL_LOG").env("NO_COLOR", "1");
    c
}

fn replay(dir: &Path, format: &str) -> String {
    let out = stagecal()
        .args(["replay", "--format", format])
        .arg(dir.join("run.mcap"))
        .output()
        .unwrap();
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 3),
        "replay --format {format}: {out:?}"
    );
    String::from_utf8(out.stdout).unwrap()
}

fn nightly(dir: &Path, file: &str) -> String {
    let rec = dir.join("recordings");
    if !dir.join("reports").exists() {
        std::fs::create_dir_all(&rec).unwrap();
        std::fs::copy(dir.join("run.mcap"), rec.join("run.mcap")).unwrap();
        let day = NaiveDate::from_ymd_opt(DAY.0, DAY.1, DAY.2).unwrap();
        let t = stagecal::nightly::period::local_at(
            &Local,
            day,
            NaiveTime::from_hms_opt(1, 10, 0).unwrap(),
        );
        let f = std::fs::File::options()
            .write(true)
            .open(rec.join("run.mcap"))
            .unwrap();
        f.set_modified(std::time::SystemTime::from(t)).unwrap();
        let out = stagecal()
            .args(["report", "--date", "2026-12-13", "--recordings"])
            .arg(&rec)
            .arg("--data")
            .arg(dir.join("var"))
            .arg("--out")
            .arg(dir.join("reports"))
            .output()
            .unwrap();
        assert!(
            out.status.code().is_some_and(|c| c == 0 || c == 3),
            "report: {out:?}"
        );
    }
    std::fs::read_to_string(dir.join("reports/2026-12-13").join(file)).unwrap()
}

/// A short x run of the twin, started on the day, its header edited by `edit`.
fn write_run(path: &Path, edit: fn(&mut Session)) {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.seed = 5;
    c.program.sweep.count = 4;
    c.daq.sample_rate_hz = 2048.0;
    // 2026-12-13T00:30:00Z.
    c.session.started_ns = 1_797_121_800_000_000_000;
    let f = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = RecordingWriter::new(path.display().to_string(), f).unwrap();
    for mut frame in Simulation::new(c).unwrap() {
        if let Frame::Session { session, .. } = &mut frame {
            edit(session);
        }
        w.write_frame(&frame).unwrap();
    }
    w.finish().unwrap().1.flush().unwrap();
}

/// The line that titles the run in each output: the one naming the recording first.
fn title_line<'a>(renderer: &str, out: &'a str) -> &'a str {
    let starts: &[&str] = match renderer {
        "replay text" => &["run.mcap: ", "/"],
        "replay markdown" | "nightly report.md" => &["## ", "### "],
        "nightly page" => &["<summary>"],
        _ => return "",
    };
    out.lines()
        .find(|l| l.contains("run.mcap") && starts.iter().any(|s| l.starts_with(s)))
        .unwrap_or_else(|| panic!("{renderer}: no title line\n{out}"))
}

#[test]
fn every_renderer_names_the_stage_the_instruments_and_a_twin_run() {
    let mut failures = Vec::new();
    for case in &CASES {
        let dir = tempfile::tempdir().unwrap();
        write_run(&dir.path().join("run.mcap"), case.edit);
        for (renderer, render) in RENDERERS {
            let out = render(dir.path());
            let mut fail =
                |why: String| failures.push(format!("{renderer} × {}: {why}", case.name));
            if renderer.ends_with("json") {
                let v: serde_json::Value = serde_json::from_str(&out).unwrap();
                let id = &v["runs"][0]["identity"];
                if id.is_null() {
                    fail("no runs[0].identity".into());
                    continue;
                }
                let want = if case.simulated {
                    serde_json::json!(true)
                } else if case.name == "bare" {
                    serde_json::Value::Null
                } else {
                    serde_json::json!(false)
                };
                if id["simulated"] != want {
                    fail(format!(
                        "identity.simulated {} (want {want})",
                        id["simulated"]
                    ));
                }
                for (key, want) in [("stage_id", case.stage), ("daq_serial", case.serial)] {
                    if id[key].as_str() != want {
                        fail(format!("identity.{key} {} (want {want:?})", id[key]));
                    }
                }
                if id["sensors"].as_array().map(Vec::len) != Some(4) {
                    fail(format!("identity.sensors {}", id["sensors"]));
                }
                continue;
            }
            for s in case.shows {
                if !out.contains(s) {
                    fail(format!("lacks {s:?}"));
                }
            }
            let title = title_line(renderer, &out);
            if case.simulated != title.contains(TWIN) {
                fail(format!("title line {title:?}"));
            }
            if !case.simulated && out.contains("SIMULATED") {
                fail("says SIMULATED".into());
            }
            if renderer == "nightly page" {
                let tagged = out.contains("<span class=\"tag twin\"");
                if tagged != case.simulated {
                    fail(format!("twin tag {tagged}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
