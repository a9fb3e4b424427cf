//! `schemas/report.schema.json` describes exactly what `serde_json::to_string(&Report)`
//! produces: the shipped recordings' report and degenerate runs validate against it,
//! and a report that breaks the contract does not.

use serde_json::{json, Value};
use stagecal::align::CaptureConfig;
use stagecal::model::Role;
use stagecal::pipeline::replay::replay;
use stagecal::report::{InputSource, Report};
use stagecal::source::sim::SimConfig;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn load(rel: &str) -> Value {
    let path = root().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn validator(rel: &str) -> jsonschema::Validator {
    let schema = load(rel);
    jsonschema::draft202012::new(&schema).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Every validation error of `instance`, one line each (empty when it is valid).
fn errors(v: &jsonschema::Validator, instance: &Value) -> Vec<String> {
    v.iter_errors(instance)
        .map(|e| format!("at {}: {e}", e.instance_path))
        .collect()
}

/// The report as the CLI writes it (`to_string`, then parsed back as a JSON value).
fn report_json(r: &Report) -> Value {
    let text = serde_json::to_string(r).unwrap();
    // The JSON round-trips to the same report: a NaN would have become `null` and come
    // back as `None`, and a renamed key would be lost.
    let back: Report = serde_json::from_str(&text).unwrap();
    assert_eq!(&back, r, "report JSON does not round-trip");
    serde_json::from_str(&text).unwrap()
}

/// Asserts the report validates against the report schema, and each of its points
/// against `schemas/point.schema.json` (the `/calibration/point` message).
fn assert_valid(r: &Report) -> Value {
    let v = report_json(r);
    let errs = errors(&validator("schemas/report.schema.json"), &v);
    assert!(
        errs.is_empty(),
        "{}\n{}",
        errs.join("\n"),
        serde_json::to_string_pretty(&v).unwrap()
    );
    let point = validator("schemas/point.schema.json");
    for run in v["runs"].as_array().unwrap() {
        for p in run["points"].as_array().unwrap() {
            let errs = errors(&point, p);
            assert!(errs.is_empty(), "{}\n{p}", errs.join("\n"));
        }
    }
    v
}

fn replay_all(paths: &[PathBuf]) -> Report {
    replay(paths, &CaptureConfig::default(), 0, &|_| {}).unwrap()
}

/// A short run at a low rate: the point of these tests is the shape, not the numbers.
fn small(preset: &str, count: u32) -> SimConfig {
    let mut c = SimConfig::preset(preset).unwrap();
    c.program.sweep.count = count;
    c.daq.sample_rate_hz = 2048.0;
    c
}

fn simulate(dir: &Path, name: &str, c: SimConfig) -> PathBuf {
    let path = dir.join(format!("{name}.mcap"));
    stagecal::pipeline::simulate::simulate_to(c, &path, false).unwrap();
    path
}

/// Every `$ref` in `v`, recursively.
fn refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                if k == "$ref" {
                    out.push(x.as_str().unwrap_or("(not a string)").to_string());
                }
                refs(x, out);
            }
        }
        Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
        _ => {}
    }
}

#[test]
fn schema_is_draft_2020_12_an_object_and_self_contained() {
    let schema = load("schemas/report.schema.json");
    assert!(
        jsonschema::draft202012::meta::is_valid(&schema),
        "{:?}",
        jsonschema::draft202012::meta::validate(&schema).err()
    );
    assert_eq!(
        schema["$schema"],
        "https://json-schema.org/draft/2020-12/schema"
    );
    // The Foxglove app needs `"type": "object"` at the top and no external `$ref`.
    assert_eq!(schema["type"], "object");
    let mut all = Vec::new();
    refs(&schema, &mut all);
    assert!(!all.is_empty());
    for r in &all {
        assert!(r.starts_with("#/$defs/"), "external or odd $ref {r}");
        let name = &r["#/$defs/".len()..];
        assert!(schema["$defs"].get(name).is_some(), "dangling $ref {r}");
    }
}

#[test]
fn shipped_recordings_validate() {
    let paths: Vec<PathBuf> = ["paper-x", "paper-y", "paper-resolution-x"]
        .iter()
        .map(|n| root().join(format!("recordings/{n}.mcap")))
        .collect();
    let r = replay_all(&paths);
    assert_eq!(r.runs.len(), 3);
    let v = assert_valid(&r);
    // The optional parts are exercised: a workspace (x and y runs), a resolution block.
    assert!(v["workspace_um"].is_object());
    assert!(v["runs"][2]["resolution"].is_object());
    assert!(v["runs"][0].get("resolution").is_none());
    assert!(v.get("warnings").is_none(), "no report warnings: omitted");
    assert!(v.get("table3").is_none(), "no stage model: omitted");
    // With the stage model's Table 3, as `stagecal replay` writes it.
    let mut r = r;
    stagecal::run::Finishing::load(None, None)
        .unwrap()
        .finish(&mut r)
        .unwrap();
    let v = assert_valid(&r);
    assert!(v["table3"]["rows"].as_array().is_some_and(|a| a.len() == 5));
}

/// What the command line prints is what the schema describes.
#[test]
fn cli_json_output_validates() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stagecal"))
        .args(["replay", "--format", "json"])
        .args(
            ["paper-x", "paper-y", "paper-resolution-x"]
                .map(|n| root().join(format!("recordings/{n}.mcap"))),
        )
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let errs = errors(&validator("schemas/report.schema.json"), &v);
    assert!(errs.is_empty(), "{}", errs.join("\n"));
    assert!(v["table3"].is_object());
}

#[test]
fn degenerate_runs_validate() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    // No input sensor: input_um is the commanded input.
    let mut c = small("paper-x", 4);
    c.daq.channels = vec![Role::X, Role::Y, Role::Z];
    let no_input = simulate(d, "no-input", c);
    let r = replay_all(std::slice::from_ref(&no_input));
    assert_valid(&r);
    let run = &r.runs[0];
    assert_eq!(run.input_source, InputSource::Commanded);
    assert_eq!(run.points.len(), 4);
    for p in &run.points {
        assert_eq!(p.input_um, p.commanded_input_um);
        assert_eq!(p.noise_sd_um.unwrap().input, None);
    }
    assert!(r.workspace_um.is_none());

    // One point: every line-based statistic is null, with warnings.
    let one = simulate(d, "one-point", small("paper-x", 1));
    let r = replay_all(std::slice::from_ref(&one));
    let v = assert_valid(&r);
    assert_eq!(r.runs[0].points.len(), 1);
    assert!(v["runs"][0]["ratio"]["slope"].is_null());
    assert!(v["runs"][0]["ratio"]["slope_ci95"].is_null());
    assert!(v["runs"][0]["errors"]["x"].is_null());
    assert!(v["runs"][0]["cross_coupling_percent"]["y"].is_null());
    assert!(!r.runs[0].stats.warnings.is_empty());

    // No z channel, on a y run: errors.z and cross_coupling_percent.z are null; z_um is
    // null at every point.
    let mut c = small("paper-y", 4);
    c.daq.channels = vec![Role::Input, Role::X, Role::Y];
    let no_z = simulate(d, "no-z", c);
    let r = replay_all(std::slice::from_ref(&no_z));
    let v = assert_valid(&r);
    assert!(v["runs"][0]["errors"]["z"].is_null());
    assert!(v["runs"][0]["errors"]["x"].is_object());
    assert!(v["runs"][0]["cross_coupling_percent"]["z"].is_null());
    assert!(v["runs"][0]["points"][1]["z_um"].is_null());
    assert!(v["runs"][0]["points"][1]["noise_sd_um"].get("z").is_none());

    // All together, with a file that cannot be used: report-level warnings, and an x and
    // a y run give a workspace.
    let empty = d.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let r = replay_all(&[no_input, one, no_z, empty]);
    let v = assert_valid(&r);
    assert_eq!(r.runs.len(), 3);
    assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
    assert!(v["warnings"].is_array());
    assert!(v["workspace_um"].is_object());
}

/// A valid report, then one mutation at a time: each must be rejected.
#[test]
fn mutated_reports_fail() {
    let paths: Vec<PathBuf> = ["paper-x", "paper-resolution-x"]
        .iter()
        .map(|n| root().join(format!("recordings/{n}.mcap")))
        .collect();
    let mut report = replay_all(&paths);
    stagecal::run::Finishing::load(None, None)
        .unwrap()
        .finish(&mut report)
        .unwrap();
    let good = report_json(&report);
    let v = validator("schemas/report.schema.json");
    assert!(errors(&v, &good).is_empty());

    type Mutation = (&'static str, fn(&mut Value));
    let mutations: &[Mutation] = &[
        ("wrong format", |r| r["format"] = json!("stagecal-report/2")),
        ("no format", |r| {
            r.as_object_mut().unwrap().remove("format");
        }),
        ("no workspace_um key", |r| {
            r.as_object_mut().unwrap().remove("workspace_um");
        }),
        ("unknown top-level key", |r| r["extra"] = json!(1)),
        ("report warnings not strings", |r| {
            r["warnings"] = json!([1])
        }),
        ("unknown run key", |r| r["runs"][0]["slope"] = json!(0.31)),
        ("axis z", |r| r["runs"][0]["axis"] = json!("z")),
        ("input_source other", |r| {
            r["runs"][0]["input_source"] = json!("guessed")
        }),
        ("no dynamics", |r| {
            r["runs"][0].as_object_mut().unwrap().remove("dynamics");
        }),
        ("dynamics transients negative", |r| {
            r["runs"][0]["dynamics"]["transients"] = json!(-1)
        }),
        ("slope is a string", |r| {
            r["runs"][0]["ratio"]["slope"] = json!("0.31")
        }),
        ("slope_ci95 of one number", |r| {
            r["runs"][0]["ratio"]["slope_ci95"] = json!([0.31])
        }),
        ("ratio without endpoint", |r| {
            r["runs"][0]["ratio"]
                .as_object_mut()
                .unwrap()
                .remove("endpoint");
        }),
        ("negative stroke", |r| {
            r["runs"][0]["stroke_um"]["output"] = json!(-1.0)
        }),
        ("errors.x empty object", |r| {
            r["runs"][0]["errors"]["x"] = json!({})
        }),
        ("errors without z", |r| {
            r["runs"][0]["errors"].as_object_mut().unwrap().remove("z");
        }),
        ("errors.y with n = 1", |r| {
            r["runs"][0]["errors"]["y"]["n"] = json!(1)
        }),
        ("cross-coupling of the axis under test", |r| {
            r["runs"][0]["cross_coupling_percent"]["x"] = json!(100.0)
        }),
        ("cross-coupling missing z", |r| {
            r["runs"][0]["cross_coupling_percent"]
                .as_object_mut()
                .unwrap()
                .remove("z");
        }),
        ("cross-coupling a string", |r| {
            r["runs"][0]["cross_coupling_percent"]["y"] = json!("0.6")
        }),
        ("run warnings missing", |r| {
            r["runs"][0].as_object_mut().unwrap().remove("warnings");
        }),
        ("point with zero samples", |r| {
            r["runs"][0]["points"][3]["samples"] = json!(0)
        }),
        ("point input_um null (a NaN)", |r| {
            r["runs"][0]["points"][3]["input_um"] = Value::Null
        }),
        ("point without z_um", |r| {
            r["runs"][0]["points"][3]
                .as_object_mut()
                .unwrap()
                .remove("z_um");
        }),
        ("point direction sideways", |r| {
            r["runs"][0]["points"][3]["direction"] = json!("sideways")
        }),
        ("point unknown key", |r| {
            r["runs"][0]["points"][3]["t_ns"] = json!(5)
        }),
        ("point noise of an aux role", |r| {
            r["runs"][0]["points"][3]["noise_sd_um"]["aux"] = json!(0.03)
        }),
        ("resolution detectable a string", |r| {
            r["runs"][1]["resolution"]["detectable"] = json!("yes")
        }),
        ("resolution unknown key", |r| {
            r["runs"][1]["resolution"]["steps"] = json!([])
        }),
        ("table3 method unknown", |r| {
            r["table3"]["rows"][0]["method"] = json!("guess")
        }),
        ("table3 comparison without errors", |r| {
            r["table3"]["comparisons"][0]
                .as_object_mut()
                .unwrap()
                .remove("errors");
        }),
        ("workspace without area", |r| {
            r["workspace_um"] = json!({"x": 109.4, "y": 112.2})
        }),
    ];
    for (what, mutate) in mutations {
        let mut bad = good.clone();
        mutate(&mut bad);
        assert_ne!(bad, good, "{what}: the mutation changed nothing");
        assert!(!v.is_valid(&bad), "{what}: accepted");
    }
    // Additional keys inside `dynamics` are allowed (the estimator may add some).
    let mut more = good.clone();
    more["runs"][0]["dynamics"]["ringdowns"] = json!([{"f_hz": 501.0}]);
    assert!(errors(&v, &more).is_empty());
}
