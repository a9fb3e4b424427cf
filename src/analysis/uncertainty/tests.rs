//! The GUM arithmetic against hand-computed budgets, and the run budget's rows.

use super::*;
use crate::analysis::instruments::default_instruments;
use crate::analysis::run::analyze_run;
use crate::model::Direction;

/// A budget of three rows, by hand:
///
/// | row | type | distribution | value | divisor | u | c | u_i(y) = abs(c)·u | ν |
/// |---|---|---|---|---|---|---|---|---|
/// | 1 | A | normal | 0.004 | 1 | 0.004 | 1 | 0.004 | 8 |
/// | 2 | B | rectangular | 0.006 | √3 = 1.7320508 | 0.0034641016 | 1 | 0.0034641016 | ∞ |
/// | 3 | B | rectangular | 0.003 | √3 | 0.0017320508 | 2 | 0.0034641016 | ∞ |
///
/// - u_c² = 0.004² + 0.0034641016² + 0.0034641016² = 16e-6 + 12e-6 + 12e-6 = 40e-6,
///   u_c = √40e-6 = 0.0063245553.
/// - ν_eff = u_c⁴ / (0.004⁴ / 8) = (40e-6)² / (2.56e-10 / 8) = 1.6e-9 / 3.2e-11 = 50
///   (the two ∞ rows add nothing to the denominator).
/// - k = t(0.975, 50) = 2.009 (Student's t table, two-sided 95 %, 50 degrees of freedom).
/// - U = k · u_c = 2.009 × 0.0063245553 = 0.012706 (0.012703 with k = 2.00856).
fn three_rows(nu_a: f64) -> Vec<Row> {
    vec![
        Row::new(
            "a",
            Kind::A,
            Distribution::Normal,
            0.004,
            "1",
            1.0,
            Some(nu_a),
        ),
        Row::rectangular("b1", 0.006, "1", 1.0),
        Row::rectangular("b2", 0.003, "1", 2.0),
    ]
}

#[test]
fn three_row_budget_by_hand() {
    let b = budget(1.0, "1", three_rows(8.0)).unwrap();
    let close = |got: f64, want: f64, tol: f64| {
        assert!((got - want).abs() <= tol, "got {got}, want {want} ± {tol}")
    };
    close(b.rows[1].divisor, 1.732_050_8, 1e-7);
    close(b.rows[1].standard_uncertainty, 0.003_464_101_6, 1e-10);
    close(b.rows[2].standard_uncertainty, 0.001_732_050_8, 1e-10);
    close(b.rows[2].contribution, 0.003_464_101_6, 1e-10);
    close(b.combined, 0.006_324_555_3, 1e-10);
    close(b.effective_dof.unwrap(), 50.0, 1e-9);
    close(b.coverage_factor, 2.009, 5e-4);
    close(b.expanded, 0.012_703, 2e-6);
    close(b.interval[0], 1.0 - 0.012_703, 2e-6);
    close(b.interval[1], 1.0 + 0.012_703, 2e-6);
}

#[test]
fn non_integer_dof_is_truncated() {
    // ν_A = 9: ν_eff = 1.6e-9 / (2.56e-10 / 9) = 56.25, truncated to 56:
    // t(0.975, 56) ≈ 2.003 (between the table's 2.000 at 60 and 2.009 at 50).
    let b = budget(1.0, "1", three_rows(9.0)).unwrap();
    assert!((b.effective_dof.unwrap() - 56.25).abs() < 1e-9);
    assert_eq!(Some(b.coverage_factor), coverage_factor(Some(56.0)));
    assert!(b.coverage_factor > 2.000 && b.coverage_factor < 2.009);
}

#[test]
fn only_type_b_rows_give_infinite_dof_and_k_1_96() {
    let b = budget(2.0, "um", three_rows(8.0).split_off(1)).unwrap();
    assert_eq!(b.effective_dof, None);
    assert!((b.coverage_factor - 1.959_964).abs() < 1e-6);
    // u_c = √(12e-6 + 12e-6) = 0.0048989795.
    assert!((b.combined - 0.004_898_979_5).abs() < 1e-10);
    assert_eq!(coverage_factor(Some(0.5)), None);
    // The table's values: df 4 → 2.776, 10 → 2.228.
    assert!((coverage_factor(Some(4.9)).unwrap() - 2.776).abs() < 5e-4);
    assert!((coverage_factor(Some(10.0)).unwrap() - 2.228).abs() < 5e-4);
}

fn point(i: u64, input: f64, x: f64) -> Point {
    Point {
        command_id: i,
        direction: Direction::Up,
        cycle: 0,
        commanded_input_um: input,
        input_um: input,
        x_um: Some(x),
        y_um: Some(0.0),
        z_um: Some(0.0),
        samples: 100,
        settle_s: 0.1,
        noise_sd_um: None,
    }
}

fn span(lo: f64, hi: f64) -> SensorSpan {
    SensorSpan {
        offset_um: 250.0,
        range_um: 500.0,
        lo_um: lo,
        hi_um: hi,
        um_per_volt: 25.0,
    }
}

#[test]
fn run_budget_rows_enter_as_the_model_says() {
    // x = 0.3·input + a zig-zag of ±0.1 µm, 11 points over 100 µm of input.
    let points = ramp(11);
    let stats = analyze_run(Axis::X, &points);
    let inst = default_instruments();
    let inp = inputs(&points);
    let u = run_uncertainty(&inp, &stats, &inst, "test");
    let r = u.ratio.unwrap();
    let b = stats.ratio.slope.unwrap();
    let ci = stats.ratio.slope_ci95.unwrap();
    // Type A = the CI's half-width / t(0.975, 9).
    let se = (ci[1] - ci[0]) / 2.0 / crate::analysis::t_975(9).unwrap();
    assert!((r.rows[0].standard_uncertainty - se).abs() < 1e-12 * b);
    assert_eq!(r.rows[0].dof, Some(9.0));
    let find = |s: &str| {
        r.rows
            .iter()
            .find(|row| row.quantity.starts_with(s))
            .unwrap()
    };
    // Sensitivities: −b for the output scale, +b for the input's, 0 for offsets.
    assert_eq!(find("output sensor sensitivity").sensitivity, -b);
    assert_eq!(find("input sensor sensitivity").sensitivity, b);
    assert_eq!(find("output channel offset").contribution, 0.0);
    // Output nonlinearity: max|u| = |150 − 250| / 250 = 0.4; a = 4 · 0.001 · 0.4.
    assert!((find("output sensor nonlinearity").value - 0.0016).abs() < 1e-15);
    // Drift: a = 0.0015 · 20 = 0.03 µm, c = −1/s_in = −1/100.
    let d = find("output sensor drift");
    assert!((d.value - 0.03).abs() < 1e-15 && (d.sensitivity + 0.01).abs() < 1e-15);
    assert!(r.expanded > r.coverage_factor * se);
    let s = u.stroke_um.output.unwrap();
    assert!((s.value - stats.stroke_um.output.unwrap()).abs() < 1e-12);
    assert_eq!(s.rows.len(), 7);
    assert!(u.stroke_um.input.is_some());
    // Commanded input: no input rows, and a note says so.
    let u2 = run_uncertainty(&RunInputs { input: None, ..inp }, &stats, &inst, "test");
    assert_eq!(u2.ratio.unwrap().rows.len(), 7);
    assert!(u2.stroke_um.input.is_none());
    assert!(u2.notes[0].contains("commanded"), "{:?}", u2.notes);
    assert_eq!(u2.inputs.input, None);
    assert_eq!(u.inputs.duration_s, Some(20.0));
}

#[test]
fn workspace_area_combines_the_strokes() {
    let sx = budget(
        100.0,
        "um",
        vec![Row::rectangular("x", 3f64.sqrt(), "um", 1.0)],
    )
    .unwrap();
    let sy = budget(
        50.0,
        "um",
        vec![Row::rectangular("y", 2.0 * 3f64.sqrt(), "um", 1.0)],
    )
    .unwrap();
    // u(A)² = (50 · 1)² + (100 · 2)² = 2500 + 40000 → u = 206.155.
    let w = workspace_budget(("x.mcap", &sx), ("y.mcap", &sy)).unwrap();
    assert_eq!(w.value, 5000.0);
    assert!((w.combined - 42_500f64.sqrt()).abs() < 1e-9);
    assert_eq!(w.effective_dof, None);
}

#[test]
fn coverage_factor_of_a_huge_dof_is_the_normal_quantile_and_returns() {
    // ν_eff of 1e12 came from a stream whose stage was nearly ideal: statrs' Student
    // quantile never returned for it (a session thread hung in its report).
    let k = coverage_factor(Some(1.3e12)).unwrap();
    assert!((k - 1.959964).abs() < 1e-6, "{k}");
    let just_below = coverage_factor(Some(NORMAL_DOF - 1.0)).unwrap();
    // statrs' own t quantile there is 1.959931 (the exact one 1.959966).
    assert!((just_below - k).abs() < 5e-5, "{just_below} vs {k}");
}

#[test]
fn coverage_factor_refuses_what_is_not_a_degree_of_freedom() {
    // Below 1, not a number, or an infinite Some (the infinite ν is None): no k.
    assert_eq!(coverage_factor(Some(0.999)), None);
    assert_eq!(coverage_factor(Some(f64::NAN)), None);
    assert_eq!(coverage_factor(Some(f64::INFINITY)), None);
    assert_eq!(coverage_factor(Some(-3.0)), None);
    // From 1 up: t(0.975, 1) = 12.706 (the table's first row).
    assert!((coverage_factor(Some(1.0)).unwrap() - 12.706).abs() < 5e-4);
}

#[test]
fn a_budget_with_a_figure_that_is_not_finite_is_refused() {
    // The estimate itself not finite, every row fine.
    assert_eq!(budget(f64::NAN, "1", three_rows(8.0)), None);
    assert_eq!(budget(f64::INFINITY, "1", three_rows(8.0)), None);
    // A row (built by hand, as a budget read back might be) whose contribution is
    // finite but whose sensitivity is not.
    let mut rows = three_rows(8.0);
    rows[2].sensitivity = f64::NAN;
    assert_eq!(budget(1.0, "1", rows), None);
    // A contribution that is not finite with a finite sensitivity: U is not finite.
    let mut rows = three_rows(8.0);
    rows[1].contribution = f64::INFINITY;
    assert_eq!(budget(1.0, "1", rows), None);
    assert!(budget(1.0, "1", three_rows(8.0)).is_some());
}

fn ramp(n: u64) -> Vec<Point> {
    // x = 0.3·input + a zig-zag of ±0.1 µm, n points 10 µm apart.
    (0..n)
        .map(|i| {
            let inp = 10.0 * i as f64;
            point(i, inp, 0.3 * inp + if i % 2 == 0 { 0.1 } else { -0.1 })
        })
        .collect()
}

/// The x run's inputs: output readings 150..180 µm and input readings 60..160 µm of
/// the 500 µm sensors (mid-range 250), over 20 s.
fn inputs(points: &[Point]) -> RunInputs<'_> {
    RunInputs {
        axis: Axis::X,
        points,
        output: Some(span(150.0, 180.0)),
        input: Some(span(60.0, 160.0)),
        duration_s: Some(20.0),
    }
}

fn row<'a>(b: &'a Budget, prefix: &str) -> &'a Row {
    b.rows
        .iter()
        .find(|r| r.quantity.starts_with(prefix))
        .unwrap_or_else(|| panic!("no row {prefix:?} in {:?}", b.rows))
}

#[test]
fn nonlinearity_takes_the_reading_farthest_from_mid_range_on_either_side() {
    let points = ramp(11);
    let stats = analyze_run(Axis::X, &points);
    let inst = default_instruments();
    // The high end farther: max(|150 − 250|, |380 − 250|) / 250 = 130 / 250 = 0.52,
    // a = 4 · 0.001 · 0.52 = 0.00208.
    let inp = RunInputs {
        output: Some(span(150.0, 380.0)),
        ..inputs(&points)
    };
    let u = run_uncertainty(&inp, &stats, &inst, "test");
    let r = u.ratio.unwrap();
    assert!((row(&r, "output sensor nonlinearity").value - 0.00208).abs() < 1e-15);
    // The input's low end farther: max(|60 − 250|, |160 − 250|) / 250 = 0.76 → 0.00304.
    assert!((row(&r, "input sensor nonlinearity").value - 0.00304).abs() < 1e-15);
}

#[test]
fn every_sensitivity_has_the_sign_of_the_model() {
    let points = ramp(11);
    let stats = analyze_run(Axis::X, &points);
    let inst = default_instruments();
    let inp = inputs(&points);
    let u = run_uncertainty(&inp, &stats, &inst, "test");
    let r = u.ratio.unwrap();
    let b = stats.ratio.slope.unwrap();
    let s_in = stats.stroke_um.input.unwrap();
    let s_out = stats.stroke_um.output.unwrap();
    assert_eq!(s_in, 100.0);
    // δ = 1 − cos 1° = 1 − cos(0.0174533 rad) = θ²/2 − θ⁴/24 + … = 1.5230484e-4.
    let delta = row(&r, "output sensor alignment");
    assert!(
        (delta.value - 1.523_048_4e-4).abs() < 1e-11,
        "{}",
        delta.value
    );
    // ∂R/∂δ_out = +b, ∂R/∂δ_in = −b; ∂R/∂D_in = +b / s_in.
    assert_eq!(delta.sensitivity, b);
    assert_eq!(row(&r, "input sensor alignment").sensitivity, -b);
    let d_in = row(&r, "input sensor drift");
    assert!(
        (d_in.sensitivity - b / 100.0).abs() < 1e-15,
        "{}",
        d_in.sensitivity
    );
    assert!((d_in.value - 0.03).abs() < 1e-15);
    // A stroke S = S_m / [(1+ε)…] − D: ∂S/∂ε = −S_m, ∂S/∂δ = +S_m, ∂S/∂D = −1.
    let s = u.stroke_um.output.unwrap();
    assert_eq!(row(&s, "output sensor sensitivity").sensitivity, -s_out);
    assert_eq!(row(&s, "output sensor alignment").sensitivity, s_out);
    assert_eq!(row(&s, "output sensor drift").sensitivity, -1.0);
    let si = u.stroke_um.input.unwrap();
    assert_eq!(row(&si, "input sensor sensitivity").sensitivity, -s_in);
    assert_eq!(row(&si, "input sensor drift").sensitivity, -1.0);
}

#[test]
fn drift_of_an_unknown_or_impossible_duration_is_a_note_once_per_sensor() {
    let points = ramp(11);
    let stats = analyze_run(Axis::X, &points);
    let inst = default_instruments();
    for d in [None, Some(-1.0), Some(f64::NAN), Some(f64::INFINITY)] {
        let inp = RunInputs {
            duration_s: d,
            ..inputs(&points)
        };
        let u = run_uncertainty(&inp, &stats, &inst, "test");
        let r = u.ratio.as_ref().unwrap();
        assert!(
            r.rows.iter().all(|r| !r.quantity.contains("drift")),
            "{d:?}"
        );
        // The ratio and both strokes each meet the missing duration; each sensor's
        // note is said once.
        for name in ["output", "input"] {
            let said = u
                .notes
                .iter()
                .filter(|n| n.starts_with(&format!("{name} sensor drift not budgeted")))
                .count();
            assert_eq!(said, 1, "{d:?}: {:?}", u.notes);
        }
    }
    // A run of no duration at all (0 s) budgets a drift of 0.
    let inp = RunInputs {
        input: None,
        duration_s: Some(0.0),
        ..inputs(&points)
    };
    let u = run_uncertainty(&inp, &stats, &inst, "test");
    assert_eq!(
        row(u.ratio.as_ref().unwrap(), "output sensor drift").value,
        0.0
    );
}

#[test]
fn a_ratio_without_an_input_stroke_has_no_budget_and_says_why() {
    let points = ramp(11);
    let inst = default_instruments();
    for s_in in [0.0, -5.0] {
        let mut stats = analyze_run(Axis::X, &points);
        stats.stroke_um.input = Some(s_in);
        let inp = RunInputs {
            input: None,
            ..inputs(&points)
        };
        let u = run_uncertainty(&inp, &stats, &inst, "test");
        assert_eq!(u.ratio, None, "s_in {s_in}");
        assert!(
            u.notes.iter().any(|n| n.starts_with("ratio: no budget")),
            "s_in {s_in}: {:?}",
            u.notes
        );
    }
}
