//! The unit tests of [`super`] (`cli/model.rs`) and of the model it prints
//! (`stage::command`), in a file of their own so the code reads in one sitting.

use super::*;
use crate::stage::command::*;
use crate::stage::lumped::{InputBoundary, Rotation};
use clap::Parser;

#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    model: ModelArgs,
}

fn parse(args: &[&str]) -> ModelArgs {
    Cli::try_parse_from(std::iter::once("model").chain(args.iter().copied()))
        .unwrap()
        .model
}

#[test]
fn clap_definitions_are_consistent() {
    use clap::CommandFactory;
    Cli::command().debug_assert();
    let a = parse(&["--format", "json", "hinge", "--t-mm", "0.3"]);
    assert_eq!(a.format, Format::Json);
    match a.hinge {
        Some(ModelCommand::Hinge(h)) => {
            assert_eq!(h.t_mm, Some(0.3));
            assert_eq!(h.r_mm, None);
            assert_eq!(h.format, None);
        }
        None => panic!("hinge subcommand not parsed"),
    }
}

#[test]
fn hinge_json_keys() {
    // The reference hinge r = 1, t = 0.5, w = 10 mm, E = 72 GPa:
    // k_phi = 9.61815 N·m/rad (flexure-model.md).
    let a = parse(&[
        "hinge", "--r-mm", "1", "--t-mm", "0.5", "--w-mm", "10", "--e-gpa", "72", "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&run(&a).unwrap()).unwrap();
    for key in [
        "k_phi_nm_per_rad",
        "k_x_n_per_m",
        "k_y_n_per_m",
        "c_thm_rad_per_nm",
        "c_x_m_per_n",
        "c_y_m_per_n",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    let k_phi = v["k_phi_nm_per_rad"].as_f64().unwrap();
    assert!((k_phi - 9.61815).abs() < 1e-4);
    let c = v["c_thm_rad_per_nm"].as_f64().unwrap();
    assert!((c * k_phi - 1.0).abs() < 1e-14);
}

#[test]
fn bad_hinge_is_an_error() {
    let a = parse(&["hinge", "--t-mm=-1"]);
    assert!(run(&a).is_err());
}

#[test]
fn sig_formats() {
    assert_eq!(sig(9.618150572, 6), "9.61815");
    assert_eq!(sig(277703896.8, 6), "2.77704e8");
    assert_eq!(sig(0.32940, 4), "0.3294");
    assert_eq!(sig(115.2934, 5), "115.29");
    assert_eq!(num(0.9 * 100.0, 6), "90");
    assert_eq!(num(0.5, 6), "0.5");
    assert_eq!(num(350.0, 6), "350");
    // Zero and the non-finite are printed as they are, not through log10.
    assert_eq!(sig(0.0, 3), "0");
    assert_eq!(sig(f64::NAN, 3), "NaN");
    assert_eq!(sig(f64::INFINITY, 3), "inf");
    // Only fixed notation loses its trailing zeros: 1.5e10's exponent keeps its 0.
    assert_eq!(num(1.5e10, 2), "1.5e10");
    assert_eq!(num(2e-5, 3), "2.00e-5");
}

#[test]
fn hinge_text_gives_every_figure_in_its_unit() {
    // The reference hinge (flexure-model.md): k_φ = 9.61815 N·m/rad, C_θM = 1/k_φ.
    let a = parse(&[
        "hinge", "--r-mm", "1", "--t-mm", "0.5", "--w-mm", "10", "--e-gpa", "72",
    ]);
    let text = run(&a).unwrap();
    let first = text.lines().next().unwrap();
    assert!(
        first.starts_with("Circular flexure hinge: r 1 mm, t 0.5 mm, w 10 mm, E 72 GPa (K_t "),
        "{text}"
    );
    assert!(text.contains("k_phi  9.61815 "), "{text}");
    assert!(text.contains("C_thM  0.103970 rad/(N·m)"), "{text}");
    for unit in ["N/m       C_xF", "N/m       C_yF", " m/N"] {
        assert!(text.contains(unit), "{unit}: {text}");
    }
}

#[test]
fn default_stage_matches_the_tuned_targets() {
    // deploy/stage.toml was tuned for ratio 0.3294 (held) and 454.5 MPa at 350 µm;
    // output at 350 µm = 0.3294 · 350 = 115.29 µm.
    let stage = description::default_stage().unwrap();
    let r = model_report(&stage, "test").unwrap();
    assert_eq!(r.static_response.boundary, InputBoundary::Held);
    assert_eq!(format!("{:.4}", r.static_response.ratio), "0.3294");
    assert!((r.static_response.output_at_max_um - 115.29).abs() < 0.01);
    assert!((r.stress.max_stress_mpa - 454.5).abs() < 0.05);
    assert_eq!(r.stress.rotation, Rotation::Phi1);
    // 454.5 > 0.9 · 503 = 452.7 MPa: the paper's own number fails its own limit.
    assert!(!r.stress.pass);
    assert_eq!(r.frequencies.len(), 4);
    for m in &r.frequencies {
        assert_eq!(m.frequencies_hz.len(), 6);
    }
}

#[test]
// A test's own output, for `--nocapture`: the harness captures it, no user reads it.
#[allow(clippy::print_stdout)]
fn print_default_model() {
    // Visible with `cargo test --lib stage::command -- --nocapture`.
    let text = run(&parse(&[])).unwrap();
    println!("{text}");
    // The verdict line of the default stage, exactly: 454.5 MPa is 90.4 % of the
    // 503 MPa yield, above the 90 % limit (452.7 MPa), so FAIL — and no PASS
    // anywhere (the only verdict in the text).
    let line = "  max stress 454.5 MPa = 90.4 % of yield 503 MPa; limit 90 % = 452.7 MPa  FAIL";
    assert!(text.lines().any(|l| l == line), "{text}");
    assert!(!text.contains("PASS"), "{text}");
    // Table 3's comparisons name both rows (the paper's FEM figures against the model).
    for line in [
        "  FEM x vs analytical: 3.26 % at max input, 5.89 % at min input, 6.59 % on ratio",
        "  FEM y vs analytical: 1.95 % at max input, 4.68 % at min input, 6.44 % on ratio",
    ] {
        assert!(text.lines().any(|l| l == line), "{line:?} not in\n{text}");
    }
}

/// `model hinge --help` states the defaults a flag not given takes: they must be the
/// embedded stage's values (a change to deploy/stage.toml without the help fails here).
#[test]
fn hinge_help_states_the_embedded_stages_values() {
    use clap::CommandFactory;
    let stage = description::default_stage().unwrap();
    let h = &stage.hinge;
    let cmd = Cli::command();
    let hinge = cmd.find_subcommand("hinge").unwrap();
    for (flag, value, unit) in [
        ("r-mm", h.r_m() * 1e3, "mm"),
        ("t-mm", h.t_m() * 1e3, "mm"),
        ("w-mm", h.w_m() * 1e3, "mm"),
        ("e-gpa", h.e_pa() * 1e-9, "GPa"),
    ] {
        let arg = hinge
            .get_arguments()
            .find(|a| a.get_long() == Some(flag))
            .unwrap();
        let help = arg.get_help().unwrap().to_string();
        let want = format!("{} {unit} in the embedded deploy/stage.toml", num(value, 6));
        assert!(help.contains(&want), "--{flag}: {help:?} lacks {want:?}");
    }
}

/// The stress FAIL is explained (what, why for the default stage, what to change) and
/// warned; a pass has neither.
#[test]
fn a_failed_stress_check_is_explained_and_warned_a_pass_is_not() {
    let out = run_checked(&parse(&[])).unwrap();
    assert_eq!(out.warnings.len(), 1, "{:?}", out.warnings);
    assert!(out.warnings[0].starts_with("stress check FAIL: 454.5 MPa"));
    assert!(out.text.contains("  FAIL means: "), "{}", out.text);
    assert!(out.text.contains("ASSUMED"), "{}", out.text);
    let mut stage = description::default_stage().unwrap();
    stage.stress_limit = 1.0;
    let r = model_report(&stage, "a file").unwrap();
    assert!(r.stress.pass);
    assert!(stress_fail_explanation(&r).is_empty());
    assert_eq!(stress_warning(&r), None);
    let text = render_model_text(&r);
    assert!(!text.contains("FAIL"), "{text}");
    // Another stage that fails is explained without the default stage's paragraph.
    stage.stress_limit = 0.5;
    let r = model_report(&stage, "my-stage.toml").unwrap();
    let lines = stress_fail_explanation(&r);
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(!lines.join(" ").contains("ASSUMED"));
}

#[test]
fn hinge_flags_are_checked_in_the_unit_typed() {
    for (args, want) in [
        (
            &["hinge", "--r-mm", "0"][..],
            "--r-mm 0: the notch radius must be a positive number of millimetres",
        ),
        (
            &["hinge", "--t-mm", "-0.5"][..],
            "--t-mm -0.5: the neck thickness must be a positive number of millimetres",
        ),
        (
            &["hinge", "--w-mm", "nan"][..],
            "--w-mm NaN: the width must be a positive number of millimetres",
        ),
    ] {
        let e = run(&parse(args)).unwrap_err();
        assert_eq!(e.to_string(), want);
        assert!(
            e.chain().any(|c| c.is::<crate::outcome::Unusable>()),
            "{e:#}"
        );
    }
}

/// `model hinge` echoes the hinge in the units the user typed: r = 1 mm, t = 0.5 mm,
/// w = 10 mm, E = 72 GPa come back as typed (metres × 1e3, pascals × 1e-9). The
/// stiffness alone cannot tell a wrong unit scale: k_φ ∝ E·w·t²·√(t/r) is unchanged
/// when every length is scaled by s and E by 1/s³ (here s = 1e6, had the flags divided
/// by their scale instead of multiplying), so the echo is what pins the
/// flags' scale (mm → m, GPa → Pa) and the report's (m → mm, Pa → GPa).
#[test]
fn hinge_report_echoes_the_hinge_in_the_units_typed() {
    let a = parse(&[
        "hinge", "--r-mm", "1", "--t-mm", "0.5", "--w-mm", "10", "--e-gpa", "72", "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&run(&a).unwrap()).unwrap();
    for (key, want) in [
        ("r_mm", 1.0),
        ("t_mm", 0.5),
        ("w_mm", 10.0),
        ("e_gpa", 72.0),
    ] {
        let got = v[key].as_f64().unwrap();
        assert!((got - want).abs() < 1e-12 * want, "{key}: {got} != {want}");
    }
}

/// An absurd but well-formed hinge (t = 1e-297 mm = 1e-300 m: C_θM overflows) is named
/// by the compliance that has no finite value, not by a generic "stiffness".
#[test]
fn a_degenerate_hinge_names_the_compliance() {
    let e = run(&parse(&["hinge", "--t-mm", "1e-297"])).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("it has no finite C_thM"), "{msg}");
}

/// The `model` report's figures in their units, and the relations that hold between
/// them, for the embedded stage (deploy/stage.toml: input 350 µm max, 0.5 µm min; yield
/// 503 MPa; limit 0.9):
/// - the inputs echo the file: 350 µm and 0.5 µm;
/// - the static response is linear: output at an input = ratio × input (115.294 µm at
///   350 µm, 0.164706 µm at 0.5 µm), and opposite to the input (x3c < 0);
/// - the stress is linear in the input, so the input at the limit is
///   350 µm × 90 % / 90.3577 % = 348.614 µm, which must also equal
///   350 µm × φ_allow / φ(350 µm).
#[test]
fn model_report_units_and_relations() {
    let stage = description::default_stage().unwrap();
    let r = model_report(&stage, "test").unwrap();
    let s = &r.static_response;
    assert_eq!(s.max_input_um, 350.0);
    assert!((s.min_input_um - 0.5).abs() < 1e-12);
    assert!(s.output_opposite_to_input);
    assert!((s.output_at_max_um - s.ratio * 350.0).abs() < 1e-9);
    assert!((s.output_at_min_um - s.ratio * 0.5).abs() < 1e-12);
    let st = &r.stress;
    assert_eq!(st.input_um, 350.0);
    assert!((st.yield_mpa - 503.0).abs() < 1e-9);
    assert!((st.limit_mpa - 452.7).abs() < 1e-9);
    assert!((st.percent_of_yield - st.max_stress_mpa / 503.0 * 100.0).abs() < 1e-9);
    let by_stress = 350.0 * st.limit_percent_of_yield / st.percent_of_yield;
    let by_rotation = 350.0 * st.allowable_rotation_rad / st.rotation_rad;
    assert!((st.input_at_limit_um - by_stress).abs() < 1e-6, "{st:?}");
    assert!((st.input_at_limit_um - by_rotation).abs() < 1e-9, "{st:?}");
    assert!((st.input_at_limit_um - 348.614).abs() < 1e-3, "{st:?}");
}
