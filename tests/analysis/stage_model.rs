//! `stagecal model` end to end through `stagecal::cli::model::run`: text and JSON
//! for the embedded default stage, the same file read with `--stage`, the `hinge`
//! subcommand, and a bad description.

use stagecal::cli::model::{run, HingeArgs, ModelArgs, ModelCommand};
use stagecal::render::Format;
use std::io::Write;
use std::path::PathBuf;

fn args(format: Format) -> ModelArgs {
    ModelArgs {
        stage: None,
        format,
        hinge: None,
    }
}

#[test]
fn model_text_and_json_for_the_default_stage() {
    let text = run(&args(Format::Text)).unwrap();
    println!("{text}");
    assert!(text.contains("k_phi  9.61815"), "{text}");
    assert!(text.contains("reduction ratio |x3C/eta1|  0.3294"));
    assert!(text.contains("input boundary held"));
    assert!(text.contains("x axis, free"));
    assert!(text.contains("y axis, held"));
    assert!(
        text.contains("FAIL"),
        "454.5 MPa exceeds the 90 % limit of 452.7 MPa"
    );

    let json = run(&args(Format::Json)).unwrap();
    println!("{json}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    // Reference hinge (r 1, t 0.5, w 10 mm, E 72 GPa): k_phi = 9.61815 N·m/rad.
    let k_phi = v["hinge"]["k_phi_nm_per_rad"].as_f64().unwrap();
    assert!((k_phi - 9.61815).abs() < 1e-4);
    assert_eq!(v["static"]["boundary"], "held");
    let ratio = v["static"]["ratio"].as_f64().unwrap();
    assert!((ratio - 0.3294).abs() < 5e-5, "{ratio}");
    // output = ratio · input: 0.3294 · 350 = 115.29 µm, 0.3294 · 0.5 = 0.1647 µm.
    let out_max = v["static"]["output_at_max_um"].as_f64().unwrap();
    let out_min = v["static"]["output_at_min_um"].as_f64().unwrap();
    assert!((out_max - 115.29).abs() < 0.02, "{out_max}");
    assert!((out_min - 0.1647).abs() < 1e-4, "{out_min}");

    let freqs = v["frequencies"].as_array().unwrap();
    assert_eq!(freqs.len(), 4);
    let mut seen = Vec::new();
    for f in freqs {
        let hz: Vec<f64> = f["frequencies_hz"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(hz.len(), 6);
        assert!(hz.windows(2).all(|w| w[0] <= w[1]));
        seen.push((
            f["axis"].as_str().unwrap().to_string(),
            f["boundary"].as_str().unwrap().to_string(),
            hz[0],
        ));
    }
    let first = |axis: &str, b: &str| {
        seen.iter()
            .find(|(a, bb, _)| a == axis && bb == b)
            .map(|s| s.2)
            .unwrap()
    };
    // Removing the input spring can only lower the frequencies.
    assert!(first("x", "free") < first("x", "held"));
    assert!(first("y", "free") < first("y", "held"));
    // The heavier x platform (it carries the y stage) has the lower modes.
    assert!(first("x", "free") < first("y", "free"));

    let st = &v["stress"];
    assert_eq!(st["boundary"], "held");
    assert_eq!(st["rotation"], "phi1");
    let mpa = st["max_stress_mpa"].as_f64().unwrap();
    assert!((mpa - 454.5).abs() < 0.05, "{mpa}");
    let pct = st["percent_of_yield"].as_f64().unwrap();
    // 454.5 / 503 = 90.36 %.
    assert!((pct - 90.36).abs() < 0.01, "{pct}");
    assert_eq!(st["pass"], false);

    let rows = v["table3"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["method"], "analytical");
    assert_eq!(rows[1]["output_at_max_um"], 111.53);
}

#[test]
fn stage_file_gives_the_same_numbers_as_the_embedded_default() {
    // The embedded default *is* deploy/stage.toml (include_str!), so reading that file
    // again proves nothing. Instead: the same description rewritten (every comment and
    // blank line dropped, the sections in reverse order) must give the same numbers,
    // and the same description with one hinge dimension changed must not — so `--stage`
    // really reads the file and the numbers come from it.
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("deploy/stage.toml"),
    )
    .unwrap();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    // Top-level keys first, then the [sections] in reverse order.
    let first = lines.iter().position(|l| l.starts_with('[')).unwrap();
    let mut sections: Vec<Vec<&str>> = Vec::new();
    for l in &lines[first..] {
        if l.starts_with('[') {
            sections.push(Vec::new());
        }
        sections.last_mut().unwrap().push(l);
    }
    sections.reverse();
    let mut rewritten = lines[..first].join("\n") + "\n";
    for s in &sections {
        rewritten += &(s.join("\n") + "\n");
    }
    assert!(rewritten.contains("t_mm = 0.5"), "{rewritten}");
    let thicker = rewritten.replace("t_mm = 0.5", "t_mm = 0.6");
    let dir = tempfile::tempdir().unwrap();
    let model = |name: &str, body: &str| -> serde_json::Value {
        let path = dir.path().join(name);
        std::fs::write(&path, body).unwrap();
        let a = ModelArgs {
            stage: Some(path),
            ..args(Format::Json)
        };
        serde_json::from_str(&run(&a).unwrap()).unwrap()
    };
    let a = model("rewritten.toml", &rewritten);
    let b: serde_json::Value = serde_json::from_str(&run(&args(Format::Json)).unwrap()).unwrap();
    for key in ["hinge", "static", "frequencies", "stress", "table3"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    assert_ne!(a["stage_source"], b["stage_source"]);
    // t 0.5 → 0.6 mm: a stiffer hinge (k_phi grows with t^2.5 to first order:
    // (0.6/0.5)^2.5 = 1.58), so the numbers differ.
    let c = model("thicker.toml", &thicker);
    let k = |v: &serde_json::Value| v["hinge"]["k_phi_nm_per_rad"].as_f64().unwrap();
    let growth = k(&c) / k(&b);
    assert!((1.4..1.8).contains(&growth), "k_phi grew by {growth}");
    assert_ne!(c["static"], b["static"]);
}

#[test]
fn hinge_subcommand_json_and_text() {
    let hinge = |format| ModelArgs {
        hinge: Some(ModelCommand::Hinge(HingeArgs {
            r_mm: Some(1.0),
            t_mm: Some(0.5),
            w_mm: Some(10.0),
            e_gpa: Some(72.0),
            format,
        })),
        ..args(Format::Text)
    };
    let v: serde_json::Value =
        serde_json::from_str(&run(&hinge(Some(Format::Json))).unwrap()).unwrap();
    // flexure-model.md: k_x = 2.77704e8 N/m, k_y = 8.70444e6 N/m.
    let kx = v["k_x_n_per_m"].as_f64().unwrap();
    let ky = v["k_y_n_per_m"].as_f64().unwrap();
    assert!((kx / 2.77704e8 - 1.0).abs() < 2e-6, "{kx}");
    assert!((ky / 8.70444e6 - 1.0).abs() < 2e-6, "{ky}");
    for key in ["c_thm_rad_per_nm", "c_x_m_per_n", "c_y_m_per_n"] {
        assert!(v[key].as_f64().unwrap() > 0.0, "{key}");
    }
    let text = run(&hinge(None)).unwrap();
    assert!(text.contains("k_x    2.77704e8"), "{text}");
}

#[test]
fn bad_description_is_an_error_with_context() {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    let bad = stagecal::stage::DEFAULT_STAGE_TOML.replace("t_mm = 0.5", "t_mm = 0.5\nneck = 1");
    f.write_all(bad.as_bytes()).unwrap();
    let a = ModelArgs {
        stage: Some(f.path().to_path_buf()),
        ..args(Format::Text)
    };
    let e = run(&a).unwrap_err();
    let msg = format!("{e:#}");
    // The error names the file (issue 14), and its exit status is 2 (an unusable input).
    let want = format!("stage description {}: ", f.path().display());
    assert!(msg.starts_with(&want), "{msg}");
    assert!(msg.contains("neck"), "{msg}");
    assert_eq!(stagecal::cli::exit_code(&e), 2, "{msg}");
}
