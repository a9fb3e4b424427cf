//! Run completeness (issue 11, findings 5 and 6) end to end:
//!
//! - a truncated y run beside the whole shipped x run: no workspace, Table 3 without a
//!   measured y row, the text and JSON say which run was left out and why; with
//!   `--allow-partial` the workspace is back and marked; the JSON validates against
//!   `schemas/report.schema.json`;
//! - the nightly report of the same pair: the page and Markdown name the partial run,
//!   the trends (control charts) do not get it unless `allow_partial`;
//! - a truncated twin run's coverage against the twin's truth (the simulator knows the
//!   planned program);
//! - a live session stopped early writes `session_stopped`, and its replay says so;
//! - a whole file that ends before its program (what a recovered `kill -9` leaves):
//!   partial with a warning, counted in the nightly summary, and `mark_recovered`
//!   says how much was lost.
//!
//! The hand-derived coverage figures are in `src/analysis/coverage.rs`
//! (`truncated_run_by_hand`).

use chrono::{Local, NaiveDate, NaiveTime};
use serde_json::Value;
use stagecal::align::CaptureConfig;
use stagecal::analysis::coverage::ShortfallCode;
use stagecal::format::{RecorderConfig, RecordingWriter};
use stagecal::model::Frame;
use stagecal::nightly::period::local_at;
use stagecal::nightly::{generate, NightlyOptions, Period};
use stagecal::pipeline::replay::{replay, replay_file};
use stagecal::report::RunReport;
use stagecal::source::sim::{SimConfig, Simulation};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::SystemTime;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The first `percent` % of the bytes of the shipped `paper-y.mcap`, as `dir/name`.
fn cut_y(dir: &Path, name: &str, percent: usize) -> PathBuf {
    let bytes = std::fs::read(root().join("recordings/paper-y.mcap")).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, &bytes[..bytes.len() * percent / 100]).unwrap();
    path
}

fn validate(v: &Value) {
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("schemas/report.schema.json")).unwrap(),
    )
    .unwrap();
    let validator = jsonschema::draft202012::new(&schema).unwrap();
    let errs: Vec<String> = validator
        .iter_errors(v)
        .map(|e| format!("at {}: {e}", e.instance_path))
        .collect();
    assert!(errs.is_empty(), "{}", errs.join("\n"));
}

fn codes(run: &RunReport) -> Vec<ShortfallCode> {
    let c = run.coverage.as_ref().expect("every run has a coverage");
    c.reasons.iter().map(|r| r.code).collect()
}

#[test]
fn truncated_y_beside_whole_x_is_left_out_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let x = root().join("recordings/paper-x.mcap");
    let y = cut_y(dir.path(), "y-cut.mcap", 25);
    let mut report = replay(
        &[x.clone(), y.clone()],
        &CaptureConfig::default(),
        2,
        &|_| {},
    )
    .unwrap();
    let (rx, ry) = (&report.runs[0], &report.runs[1]);
    assert!(!rx.is_partial(), "{:?}", rx.coverage);
    assert!(ry.is_partial());
    assert_eq!(codes(ry)[0], ShortfallCode::Truncated);
    let cy = ry.coverage.as_ref().unwrap();
    // The figures: 78.7 of 350 µm of input.
    assert_eq!(cy.planned.unwrap().commands, 32);
    assert!((cy.input_span_um.unwrap() - 78.7).abs() < 0.05, "{cy:?}");
    assert!(
        cy.summary().contains("78.7 of 350.0 um of input"),
        "{}",
        cy.summary()
    );
    // No workspace from the partial y run, and the report says which and why.
    assert_eq!(report.workspace_um, None);
    let partial = report.partial.as_ref().unwrap();
    assert!(!partial.allowed);
    assert_eq!(partial.runs.len(), 1);
    assert_eq!(partial.runs[0].recording, y.display().to_string());
    assert!(partial.runs[0].why.contains("truncated"));
    stagecal::run::Finishing::load(None, None)
        .unwrap()
        .finish(&mut report)
        .unwrap();
    let t3 = report.table3.as_ref().unwrap();
    let labels: Vec<&str> = t3.table.rows.iter().map(|r| r.method.label()).collect();
    assert!(
        labels.iter().any(|l| l.starts_with("Measured, x")),
        "{labels:?}"
    );
    assert!(
        !labels.iter().any(|l| l.starts_with("Measured, y")),
        "{labels:?}"
    );
    let text = stagecal::report::text::render(&report);
    assert!(
        text.contains("Workspace: not computed from complete runs"),
        "{text}"
    );
    assert!(
        text.contains("partial runs left out of the workspace"),
        "{text}"
    );
    assert!(
        text.contains("Coverage: PARTIAL (8 of 32 points, 78.7 of 350.0 um"),
        "{text}"
    );
    assert!(
        text.contains("Coverage: complete (32 of 32 points"),
        "{text}"
    );
    let md = stagecal::report::markdown::render(&report);
    assert!(
        md.contains("**Partial runs:**") && md.contains("**Coverage:** **PARTIAL"),
        "{md}"
    );
    let csv = stagecal::report::csv::tables(&report);
    assert!(csv.lines().next().unwrap().contains(",complete,coverage,"));
    assert!(
        csv.lines()
            .any(|l| l.contains("y-cut.mcap") && l.contains(",no,")),
        "{csv}"
    );
    validate(&serde_json::to_value(&report).unwrap());

    // --allow-partial: the workspace is the x stroke times the partial y stroke, marked.
    let mut allowed = stagecal::run::assemble(report.runs.clone(), report.warnings.clone(), true);
    let w = allowed
        .workspace_um
        .expect("workspace with --allow-partial");
    let (sx, sy) = (
        allowed.runs[0].stats.stroke_um.output.unwrap(),
        allowed.runs[1].stats.stroke_um.output.unwrap(),
    );
    assert_eq!((w.x, w.y, w.area_um2), (sx, sy, sx * sy));
    stagecal::run::Finishing::load(None, None)
        .unwrap()
        .finish(&mut allowed)
        .unwrap();
    let text = stagecal::report::text::render(&allowed);
    assert!(
        text.contains("(PARTIAL: includes partial runs, --allow-partial)"),
        "{text}"
    );
    assert!(text.contains("(PARTIAL run)"), "{text}");
    let labels: Vec<&str> = allowed
        .table3
        .as_ref()
        .unwrap()
        .table
        .rows
        .iter()
        .map(|r| r.method.label())
        .collect();
    assert!(
        labels.iter().any(|l| l.starts_with("Measured, y")),
        "{labels:?}"
    );
    validate(&serde_json::to_value(&allowed).unwrap());

    // The command line: the flag exists and does the same; exit 3 (warnings) both ways.
    let run = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_stagecal"))
            .arg("replay")
            .args(extra)
            .arg(&x)
            .arg(&y)
            .output()
            .unwrap();
        (
            out.status.code().unwrap(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (code, text) = run(&[]);
    assert_eq!(code, 3);
    assert!(
        text.contains("Workspace: not computed from complete runs"),
        "{text}"
    );
    let (code, text) = run(&["--allow-partial"]);
    assert_eq!(code, 3);
    assert!(
        text.lines().any(|l| l.starts_with("Workspace (maximum")
            && l.ends_with("(PARTIAL: includes partial runs, --allow-partial)")),
        "{text}"
    );
    let (_, json) = run(&["--format", "json"]);
    let v: Value = serde_json::from_str(&json).unwrap();
    validate(&v);
    assert_eq!(v["runs"][1]["coverage"]["complete"], false);
    assert_eq!(v["runs"][1]["coverage"]["reasons"][0]["code"], "truncated");
    assert_eq!(v["partial"]["allowed"], false);
    assert!(v["workspace_um"].is_null());
}

// -------------------------------------------------------------------------------------
// The nightly report.

fn night() -> NaiveDate {
    NaiveDate::from_ymd_opt(2026, 12, 13).unwrap()
}

fn local(h: u32, m: u32) -> chrono::DateTime<Local> {
    local_at(&Local, night(), NaiveTime::from_hms_opt(h, m, 0).unwrap())
}

fn set_mtime(path: &Path, t: chrono::DateTime<Local>) {
    let f = std::fs::File::options().write(true).open(path).unwrap();
    f.set_modified(SystemTime::from(t)).unwrap();
}

/// The trend series `key` of a nightly `report.json`: its (night, runs) points.
fn series(v: &Value, key: &str) -> Vec<Value> {
    v["nightly"]["trends"]["series"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["metric"] == key)
        .map(|s| s["points"].as_array().unwrap().clone())
        .unwrap_or_default()
}

#[test]
fn nightly_leaves_the_partial_run_out_of_workspace_and_trends() {
    let dir = tempfile::tempdir().unwrap();
    let recs = dir.path().join("recordings");
    std::fs::create_dir_all(&recs).unwrap();
    let x = recs.join("paper-x.mcap");
    std::fs::copy(root().join("recordings/paper-x.mcap"), &x).unwrap();
    let y = cut_y(&recs, "paper-y-cut.mcap", 25);
    set_mtime(&x, local(1, 10));
    set_mtime(&y, local(1, 20));
    let make = |allow: bool, out: &str| {
        let mut o = NightlyOptions::new(
            Period::day(&Local, night()),
            &recs,
            dir.path().join(format!("var-{out}")),
            dir.path().join(out),
        );
        o.allow_partial = allow;
        let summary = generate(&o, None, &local(9, 0)).unwrap();
        let read = |f: &str| {
            std::fs::read_to_string(dir.path().join(out).join("2026-12-13").join(f)).unwrap()
        };
        let v: Value = serde_json::from_str(&read("report.json")).unwrap();
        (summary, read("index.html"), read("report.md"), v)
    };

    let (summary, page, md, v) = make(false, "strict");
    assert!(summary.run_warnings > 0);
    assert!(v["workspace_um"].is_null());
    let note = v["nightly"]["workspace_note"].as_str().unwrap();
    assert!(
        note.contains("the y run paper-y-cut.mcap is partial and left out"),
        "{note}"
    );
    assert!(note.contains("78.7 of 350.0 um of input"), "{note}");
    assert!(
        page.contains("<h3>Partial runs (1)</h3>"),
        "page lacks the partial runs"
    );
    assert!(page.contains("is partial and left out"));
    assert!(page.contains("Partial runs left out of the trends"));
    assert!(
        md.contains("- Partial run: paper-y-cut.mcap (y-axis): the file is truncated"),
        "{md}"
    );
    assert!(
        md.contains("- Left out of the trends (partial run): paper-y-cut.mcap"),
        "{md}"
    );
    // The control charts: the x ratio from the whole run, nothing from the partial y run.
    assert_eq!(series(&v, "ratio_x").len(), 1);
    assert!(
        series(&v, "ratio_y").is_empty(),
        "{:?}",
        series(&v, "ratio_y")
    );
    assert!(series(&v, "workspace").is_empty());
    let left: Vec<&str> = v["nightly"]["trends"]["left_out"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect();
    assert_eq!(left.len(), 1);
    assert!(
        left[0].starts_with("paper-y-cut.mcap: the file is truncated"),
        "{left:?}"
    );
    // report.json without `nightly` is report v1.
    let mut bare = v.clone();
    bare.as_object_mut().unwrap().remove("nightly");
    validate(&bare);

    // A second report comes from the store: the partial run is still left out.
    let (_, _, _, again) = make(false, "strict");
    assert!(again["nightly"]["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["source"] == "store"));
    assert!(series(&again, "ratio_y").is_empty());
    assert!(again["workspace_um"].is_null());

    // With allow_partial: the workspace and the trends take it, marked.
    let (_, page, _, v) = make(true, "allowed");
    assert!(v["workspace_um"]["area_um2"].as_f64().unwrap() > 0.0);
    assert_eq!(v["partial"]["allowed"], true);
    assert!(page.contains("(includes partial runs: --allow-partial)"));
    assert_eq!(series(&v, "ratio_y").len(), 1);
    assert_eq!(series(&v, "workspace").len(), 1);
    assert!(v["nightly"]["trends"].get("left_out").is_none());
}

// -------------------------------------------------------------------------------------
// Against the twin's truth, stopped and recovered sessions.

/// A short y run at a low rate: 8 targets 0 … 350 µm.
fn small() -> SimConfig {
    let mut c = SimConfig::preset("paper-y").unwrap();
    c.seed = 7;
    c.program.sweep.count = 8;
    c.daq.sample_rate_hz = 2048.0;
    c
}

fn write(path: &Path, frames: impl IntoIterator<Item = Frame>) {
    let f = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = RecordingWriter::new(path.display().to_string(), f).unwrap();
    for f in frames {
        w.write_frame(&f).unwrap();
    }
    w.finish().unwrap().1.flush().unwrap();
}

fn replay_one(path: &Path) -> RunReport {
    replay_file(path, &CaptureConfig::default(), &|_| {}).unwrap()
}

#[test]
fn coverage_of_a_truncated_twin_run_matches_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let c = small();
    let sim = Simulation::new(c.clone()).unwrap();
    let truth = sim.truth().clone();
    let fs = c.daq.sample_rate_hz;
    let started = sim.session().started_ns;
    let whole = dir.path().join("whole.mcap");
    stagecal::pipeline::simulate::simulate_to(c, &whole, false).unwrap();
    let planned_in: Vec<f64> = truth.points.iter().map(|p| p.commanded_input_um).collect();

    // The whole run: complete, every planned figure as the twin planned it.
    let r = replay_one(&whole);
    let cov = r.coverage.clone().unwrap();
    assert!(cov.complete, "{cov:?}");
    let p = cov.planned.unwrap();
    assert_eq!(p.commands, truth.points.len() as u64);
    assert_eq!(
        p.input_from_um,
        planned_in.iter().copied().fold(f64::INFINITY, f64::min)
    );
    assert_eq!(
        p.input_to_um,
        planned_in.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    );
    assert_eq!(p.duration_s, truth.samples_per_channel as f64 / fs);
    assert_eq!(cov.duration_s, Some(p.duration_s));
    assert_eq!(cov.points, 8);

    // Cut at 40 %: what was read is what the truth says happened before the cut.
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 4 / 10]).unwrap();
    let r = replay_one(&cut);
    let cov = r.coverage.clone().unwrap();
    assert!(!cov.complete);
    assert_eq!(codes(&r)[0], ShortfallCode::Truncated);
    let end_s = cov.duration_s.unwrap();
    assert!(end_s > 1.0 && end_s < p.duration_s, "{end_s}");
    // Commands are in the file up to about the last block read (blocks arrive 2 to
    // 45 ms after their samples): between the truth's count before end − 50 ms and
    // before end + 50 ms.
    let before = |s: f64| {
        truth
            .points
            .iter()
            .filter(|t| (t.log_time_ns.saturating_sub(started) as f64) * 1e-9 < s)
            .count() as u64
    };
    let commands = cov.commands.unwrap();
    assert!(
        before(end_s - 0.05) <= commands && commands <= before(end_s + 0.05),
        "{commands} commands read, truth {} to {}",
        before(end_s - 0.05),
        before(end_s + 0.05)
    );
    assert!((2..8).contains(&commands), "{commands}");
    assert_eq!(cov.points, r.points.len() as u64);
    assert_eq!(
        codes(&r).contains(&ShortfallCode::DroppedPoints),
        cov.points < commands
    );
    // The measured input span against the truth's settled inputs of the captured
    // commands (sensor noise, reading and drift: well under 0.5 µm).
    let ids: Vec<u64> = r.points.iter().map(|p| p.command_id).collect();
    let t_in: Vec<f64> = truth
        .points
        .iter()
        .filter(|t| ids.contains(&t.command_id))
        .map(|t| t.input_um)
        .collect();
    let t_span = t_in.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - t_in.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        (cov.input_span_um.unwrap() - t_span).abs() < 0.5,
        "{:?} vs truth {t_span}",
        cov.input_span_um
    );
}

#[test]
fn a_file_that_ends_before_its_program_is_partial_and_recovery_says_how_much() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Simulation::new(small()).unwrap();
    let truth = sim.truth().clone();
    // Everything before the 4th command's log time: 3 commands, then the file ends
    // cleanly (what `stagecal recover` leaves of a session killed there).
    let t4 = truth.points[3].log_time_ns;
    let frames: Vec<Frame> = sim.take_while(|f| f.log_time() < t4).collect();
    let path = dir.path().join("killed.mcap");
    write(&path, frames.clone());
    let mut r = replay_one(&path);
    assert_eq!(codes(&r), [ShortfallCode::EndedEarly]);
    assert_eq!(r.points.len(), 3);
    assert!(
        r.stats.warnings.iter().any(|w| w.starts_with("partial run: the recording ends after 3 of 8 planned commands")),
        "{:?}",
        r.stats.warnings
    );
    let warnings = r.stats.warnings.len();
    r.mark_recovered();
    r.mark_recovered();
    assert_eq!(r.stats.warnings.len(), warnings + 1);
    let cov = r.coverage.as_ref().unwrap();
    assert!(cov.recovered && !cov.complete);
    assert_eq!(codes(&r), [ShortfallCode::Interrupted]);
    let planned_s = cov.planned.unwrap().duration_s;
    assert_eq!(
        cov.reasons[0].message,
        format!(
            "recovered after the daemon stopped: 3 of 8 points, {:.1} of {planned_s:.1} s planned",
            cov.duration_s.unwrap()
        )
    );

    // The nightly summary counts it (finding 6: it showed 0 warnings) and the page
    // lists it as partial, not as a normal run.
    let recs = dir.path().join("recordings");
    std::fs::create_dir_all(&recs).unwrap();
    let copy = recs.join("killed.mcap");
    std::fs::copy(&path, &copy).unwrap();
    set_mtime(&copy, local(2, 0));
    let o = NightlyOptions::new(
        Period::day(&Local, night()),
        &recs,
        dir.path().join("var"),
        dir.path().join("out"),
    );
    let summary = generate(&o, None, &local(9, 0)).unwrap();
    assert!(summary.run_warnings >= 1, "{summary:?}");
    let page = std::fs::read_to_string(dir.path().join("out/2026-12-13/index.html")).unwrap();
    assert!(page.contains("<h3>Partial runs (1)</h3>"));
    assert!(page.contains("3 of 8 <span class=\"tag bad\">partial</span>"));

    // The same file with a stop event: stopped, not unexplained.
    let mut stopped = frames;
    stopped.push(Frame::Event {
        log_time: t4 - 1,
        event: stagecal::model::Event {
            level: stagecal::model::Level::Warn,
            code: stagecal::model::EventCode::SessionStopped.as_str().into(),
            message: "stopped on request after 9.9 s".into(),
            channel: None,
        },
    });
    let path = dir.path().join("stopped.mcap");
    write(&path, stopped);
    let r = replay_one(&path);
    assert_eq!(codes(&r), [ShortfallCode::Stopped]);
    assert!(r
        .coverage
        .unwrap()
        .why()
        .contains("stopped on request after 9.9 s"));
}

#[test]
fn a_live_session_stopped_early_records_session_stopped() {
    use stagecal::pipeline::live::{self, LiveOptions};
    use stagecal::source::{live::Control, twin::Twin};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let sim = Simulation::new(small()).unwrap();
    let shared = live::Shared::new(Some(8));
    let handle = live::spawn(
        "live".into(),
        Box::new(Twin::new(sim, 20.0)),
        LiveOptions {
            record: Some(path.clone()),
            capture: CaptureConfig::default(),
            recorder: RecorderConfig::default(),
        },
        shared.clone(),
    )
    .unwrap();
    // Until 2 points are in (about 8 s of session time, 0.4 s at 20×), then stop.
    let t0 = std::time::Instant::now();
    while shared.snapshot().progress.points < 2 {
        assert!(t0.elapsed().as_secs() < 60, "no points");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    handle.control.send(Control::Stop).unwrap();
    let res = handle.thread.join().unwrap();
    assert_eq!(res.state, live::SessionState::Stopped);
    let r = replay_one(&path);
    assert!(
        codes(&r).contains(&ShortfallCode::Stopped),
        "{:?}",
        r.coverage
    );
    assert!(r.points.len() < 8);
}

#[test]
fn shipped_session_headers_carry_a_plan_that_validates_against_the_session_schema() {
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("schemas/session.schema.json")).unwrap(),
    )
    .unwrap();
    let v = jsonschema::draft202012::new(&schema).unwrap();
    for (name, commands) in [("paper-x", 32), ("paper-y", 32), ("paper-resolution-x", 21)] {
        let path = root().join(format!("recordings/{name}.mcap"));
        let mut r = stagecal::format::FrameReader::open(&path).unwrap();
        let Some(Ok(Frame::Session { session, .. })) = r.next() else {
            panic!("{name}: no /session first");
        };
        let planned = session.program.as_ref().unwrap().planned.unwrap();
        assert_eq!(planned.commands, commands, "{name}");
        let json = serde_json::to_value(&session).unwrap();
        assert!(v.is_valid(&json), "{name}: {json}");
        // Without the plan (an older file) it is valid too; a plan without its
        // duration is not.
        let mut old = json.clone();
        old["program"].as_object_mut().unwrap().remove("planned");
        assert!(v.is_valid(&old));
        let mut bad = json.clone();
        bad["program"]["planned"]
            .as_object_mut()
            .unwrap()
            .remove("duration_s");
        assert!(!v.is_valid(&bad));
    }
}
