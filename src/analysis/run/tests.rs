//! The unit tests of [`super`] (`analysis/run.rs`), in a file of their own so the code reads
//! in one sitting.

use super::*;
use crate::model::{Direction, RoleSd};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9
}

pub(crate) fn point(i: u64, input: f64, x: Option<f64>, y: Option<f64>, z: Option<f64>) -> Point {
    Point {
        command_id: i,
        direction: Direction::Up,
        cycle: 0,
        commanded_input_um: input,
        input_um: input,
        x_um: x,
        y_um: y,
        z_um: z,
        samples: 5120,
        settle_s: 0.1,
        noise_sd_um: Some(RoleSd::default()),
    }
}

/// input = [0, 1, 2, 3], x = [0.1, 0.9, 2.1, 2.9] (the hand-worked line of
/// `moments.rs`), y = 0.01·input, z = −0.02·input.
fn small_x_run() -> Vec<Point> {
    let xs = [0.1, 0.9, 2.1, 2.9];
    (0..4)
        .map(|i| {
            let u = i as f64;
            point(i, u, Some(xs[i as usize]), Some(0.01 * u), Some(-0.02 * u))
        })
        .collect()
}

#[test]
fn small_x_run_by_hand() {
    let s = analyze_run(Axis::X, &small_x_run());
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    // Ratio: b = 0.96, a = 0.06, R² = 1 − 0.032/4.64 = 0.993103448…,
    // CI = 0.96 ± 4.302652730·0.056568542 = [0.716605206, 1.203394794].
    assert!(close(s.ratio.slope.unwrap(), 0.96));
    assert!(close(s.ratio.intercept_um.unwrap(), 0.06));
    assert!(close(s.ratio.r_squared.unwrap(), 0.993_103_448_275_862));
    let [lo, hi] = s.ratio.slope_ci95.unwrap();
    assert!((lo - 0.716_605_206).abs() < 1e-8 && (hi - 1.203_394_794).abs() < 1e-8);
    // Strokes: input 3 − 0 = 3; output 2.9 − 0.1 = 2.8; endpoint 2.8/3 = 0.933333…
    assert!(close(s.stroke_um.input.unwrap(), 3.0));
    assert!(close(s.stroke_um.output.unwrap(), 2.8));
    assert!(close(s.ratio.endpoint.unwrap(), 2.8 / 3.0));
    // errors.x: residuals [0.04, −0.12, 0.12, −0.04]: mean 0,
    // sd = sqrt((0.0016+0.0144+0.0144+0.0016)/3) = sqrt(0.032/3) = 0.103279556…,
    // se = 0.103279556/sqrt(4) = 0.051639778…, min −0.12, max 0.12, range 0.24.
    let ex = s.errors.x.unwrap();
    assert_eq!(ex.n, 4);
    assert!(close(ex.mean_um, 0.0));
    assert!(close(ex.sd_um, 0.103_279_555_898_864_4));
    assert!(close(ex.se_um, 0.051_639_777_949_432_2));
    assert!(close(ex.min_um, -0.12));
    assert!(close(ex.max_um, 0.12));
    assert!(close(ex.range_um, 0.24));
    // y and z are exact lines: residuals 0 (to rounding).
    assert!(s.errors.y.unwrap().range_um.abs() < 1e-12);
    assert!(s.errors.z.unwrap().sd_um.abs() < 1e-12);
    // Cross-coupling: y: 100·0.01/0.96 = 1.0416667 %; z: 100·|−0.02|/0.96 = 2.0833333 %.
    assert_eq!(
        s.cross_coupling_percent.keys().copied().collect::<Vec<_>>(),
        vec![Role::Y, Role::Z]
    );
    assert!(close(
        s.cross_coupling_percent[&Role::Y].unwrap(),
        1.0 / 0.96
    ));
    assert!(close(
        s.cross_coupling_percent[&Role::Z].unwrap(),
        2.0 / 0.96
    ));
}

#[test]
fn y_run_uses_y_and_couples_x_and_z() {
    // Swap the roles: y = [0.1, 0.9, 2.1, 2.9], x = 0.01·input.
    let pts: Vec<Point> = small_x_run()
        .into_iter()
        .map(|mut p| {
            std::mem::swap(&mut p.x_um, &mut p.y_um);
            p
        })
        .collect();
    let s = analyze_run(Axis::Y, &pts);
    assert!(close(s.ratio.slope.unwrap(), 0.96));
    assert!(close(s.stroke_um.output.unwrap(), 2.8));
    assert_eq!(
        s.cross_coupling_percent.keys().copied().collect::<Vec<_>>(),
        vec![Role::X, Role::Z]
    );
    assert!(close(
        s.cross_coupling_percent[&Role::X].unwrap(),
        1.0 / 0.96
    ));
}

#[test]
fn residuals_in_point_order() {
    // The hand-worked residuals 0.04, −0.12, 0.12, −0.04.
    let e = residuals(&small_x_run(), Role::X).unwrap();
    for (got, want) in e.iter().zip([0.04, -0.12, 0.12, -0.04]) {
        assert!(close(*got, want), "{got} vs {want}");
    }
    assert_eq!(residuals(&small_x_run()[..1], Role::X), None);
    assert_eq!(residuals(&small_x_run(), Role::Aux), None);
}

#[test]
fn one_point_is_null_with_warnings() {
    let s = analyze_run(Axis::X, &small_x_run()[..1]);
    assert_eq!(s.ratio.slope, None);
    assert_eq!(s.ratio.slope_ci95, None);
    assert_eq!(s.ratio.intercept_um, None);
    assert_eq!(s.ratio.r_squared, None);
    assert_eq!(s.ratio.endpoint, None);
    // One point: max − min = 0 is defined.
    assert_eq!(s.stroke_um.input, Some(0.0));
    assert_eq!(s.stroke_um.output, Some(0.0));
    assert_eq!(s.errors.x, None);
    assert_eq!(s.errors.y, None);
    assert_eq!(s.errors.z, None);
    assert_eq!(s.cross_coupling_percent[&Role::Y], None);
    assert_eq!(
        s.warnings,
        vec![
            "ratio.slope, ratio.slope_ci95, ratio.intercept_um, ratio.r_squared, \
             errors.x, errors.y, errors.z, cross_coupling_percent.y, \
             cross_coupling_percent.z: 1 point, need at least 2"
                .to_string(),
            "ratio.endpoint: input_um has zero range".to_string(),
        ]
    );
}

#[test]
fn three_points_have_an_interval() {
    // n = 3 is the fewest with a residual degree of freedom (t on n − 2 = 1).
    let s = analyze_run(Axis::X, &small_x_run()[..3]);
    let [lo, hi] = s.ratio.slope_ci95.expect("3 points give a slope interval");
    assert!(lo < s.ratio.slope.unwrap() && s.ratio.slope.unwrap() < hi);
    assert!(
        !s.warnings.iter().any(|w| w.starts_with("ratio.slope_ci95")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn two_points_have_a_line_but_no_interval() {
    let s = analyze_run(Axis::X, &small_x_run()[..2]);
    // Through (0, 0.1) and (1, 0.9): b = 0.8, a = 0.1.
    assert!(close(s.ratio.slope.unwrap(), 0.8));
    assert!(close(s.ratio.intercept_um.unwrap(), 0.1));
    assert_eq!(s.ratio.slope_ci95, None);
    assert_eq!(
        s.warnings,
        vec!["ratio.slope_ci95: 2 points, need at least 3".to_string()]
    );
}

#[test]
fn missing_role_is_null_with_warning() {
    let pts: Vec<Point> = small_x_run()
        .into_iter()
        .map(|mut p| {
            p.y_um = None;
            p
        })
        .collect();
    let s = analyze_run(Axis::X, &pts);
    assert!(s.ratio.slope.is_some());
    assert!(s.errors.x.is_some() && s.errors.z.is_some());
    assert_eq!(s.errors.y, None);
    assert_eq!(s.cross_coupling_percent[&Role::Y], None);
    assert!(s.cross_coupling_percent[&Role::Z].is_some());
    assert_eq!(
        s.warnings,
        vec![
            "errors.y, cross_coupling_percent.y: y_um missing or not finite at 4 of 4 points"
                .to_string()
        ]
    );
}

#[test]
fn missing_output_on_one_point_nulls_the_ratio() {
    let mut pts = small_x_run();
    pts[2].x_um = None;
    let s = analyze_run(Axis::X, &pts);
    assert_eq!(s.ratio.slope, None);
    assert_eq!(s.stroke_um.output, None);
    assert_eq!(s.ratio.endpoint, None);
    assert_eq!(s.errors.x, None);
    // Cross-coupling divides by the ratio: null for the same reason.
    assert_eq!(s.cross_coupling_percent[&Role::Y], None);
    assert_eq!(s.warnings.len(), 1);
    assert!(s.warnings[0].ends_with("x_um missing or not finite at 1 of 4 points"));
    assert!(s.warnings[0].contains("cross_coupling_percent.z"));
}

#[test]
fn zero_input_range() {
    let pts: Vec<Point> = (0..4)
        .map(|i| point(i, 5.0, Some(0.1 * i as f64), Some(0.0), Some(0.0)))
        .collect();
    let s = analyze_run(Axis::X, &pts);
    assert_eq!(s.ratio.slope, None);
    assert_eq!(s.ratio.endpoint, None);
    assert_eq!(s.stroke_um.input, Some(0.0));
    assert!(close(s.stroke_um.output.unwrap(), 0.3));
    assert_eq!(
        s.errors,
        Errors {
            x: None,
            y: None,
            z: None
        }
    );
    assert_eq!(s.warnings.len(), 1);
    assert!(s.warnings[0].ends_with(": input_um has zero range"));
    assert!(s.warnings[0].starts_with("ratio.slope, ratio.slope_ci95"));
}

#[test]
fn constant_output_has_no_r_squared_and_zero_slope_no_coupling() {
    let pts: Vec<Point> = (0..4)
        .map(|i| point(i, i as f64, Some(1.0), Some(0.01 * i as f64), Some(0.0)))
        .collect();
    let s = analyze_run(Axis::X, &pts);
    assert_eq!(s.ratio.slope, Some(0.0));
    assert_eq!(s.ratio.r_squared, None);
    assert_eq!(s.cross_coupling_percent[&Role::Y], None);
    assert_eq!(
        s.warnings,
        vec![
            "ratio.r_squared: x_um is constant (SST = 0)".to_string(),
            "cross_coupling_percent.y, cross_coupling_percent.z: ratio.slope is 0".to_string(),
        ]
    );
}

#[test]
fn non_finite_values_count_as_missing() {
    let mut pts = small_x_run();
    pts[1].input_um = f64::NAN;
    pts[3].z_um = Some(f64::INFINITY);
    let s = analyze_run(Axis::X, &pts);
    assert_eq!(s.ratio.slope, None);
    assert_eq!(s.stroke_um.input, None);
    assert!(s.stroke_um.output.is_some());
    assert!(s
        .warnings
        .iter()
        .any(|w| w.contains("input_um missing or not finite at 1 of 4 points")));
    assert!(s
        .warnings
        .iter()
        .any(|w| w.contains("errors.z") && w.contains("z_um missing or not finite at 1 of 4")));
    serde_json::to_string(&s).unwrap();
}

/// Every number that `s` holds.
fn all_numbers(s: &RunStats) -> Vec<f64> {
    let r = &s.ratio;
    let mut v: Vec<f64> = [r.slope, r.intercept_um, r.r_squared, r.endpoint]
        .into_iter()
        .chain(r.slope_ci95.into_iter().flatten().map(Some))
        .chain([s.stroke_um.input, s.stroke_um.output])
        .chain(s.cross_coupling_percent.values().copied())
        .flatten()
        .collect();
    for e in [s.errors.x, s.errors.y, s.errors.z].into_iter().flatten() {
        v.extend([e.mean_um, e.sd_um, e.se_um, e.min_um, e.max_um, e.range_um]);
    }
    v
}

#[test]
fn degenerate_runs_serialize_without_nan() {
    let nan_run: Vec<Point> = (0..3)
        .map(|i| point(i, f64::NAN, Some(f64::NAN), None, Some(f64::NEG_INFINITY)))
        .collect();
    let flat: Vec<Point> = (0..3)
        .map(|i| point(i, 0.0, Some(0.0), Some(0.0), Some(0.0)))
        .collect();
    let huge: Vec<Point> = (0..3)
        .map(|i| point(i, 1e300 * i as f64, Some(1e300 * i as f64), None, None))
        .collect();
    let runs: [&[Point]; 5] = [&[], &small_x_run()[..1], &nan_run, &flat, &huge];
    for pts in runs {
        for axis in [Axis::X, Axis::Y] {
            let s = analyze_run(axis, pts);
            // serde_json writes a NaN or an infinity as `null` without complaint,
            // so check the typed values: every number present is finite.
            assert!(all_numbers(&s).iter().all(|v| v.is_finite()), "{s:?}");
            let json = serde_json::to_string(&s).unwrap();
            // Every null has a reason.
            assert!(!json.contains("null") || !s.warnings.is_empty(), "{json}");
            // And the round trip is exact (a NaN would come back as None).
            let back: RunStats = serde_json::from_str(&json).unwrap();
            assert_eq!(back, s);
        }
    }
}

#[test]
fn json_shape_matches_report_v1() {
    let s = analyze_run(Axis::X, &small_x_run());
    let v = serde_json::to_value(&s).unwrap();
    let keys = |v: &serde_json::Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(
        keys(&v),
        [
            "cross_coupling_percent",
            "errors",
            "ratio",
            "stroke_um",
            "warnings"
        ]
    );
    assert_eq!(
        keys(&v["ratio"]),
        [
            "endpoint",
            "intercept_um",
            "r_squared",
            "slope",
            "slope_ci95"
        ]
    );
    assert_eq!(keys(&v["stroke_um"]), ["input", "output"]);
    assert_eq!(keys(&v["errors"]), ["x", "y", "z"]);
    assert_eq!(
        keys(&v["errors"]["x"]),
        ["max_um", "mean_um", "min_um", "n", "range_um", "sd_um", "se_um"]
    );
    assert_eq!(keys(&v["cross_coupling_percent"]), ["y", "z"]);
    assert!(v["ratio"]["slope_ci95"].as_array().unwrap().len() == 2);
}

#[test]
fn errors_get_returns_each_platform_role_s_entry() {
    let e = |n: u64| ErrorStats {
        n,
        mean_um: 0.0,
        sd_um: 1.0,
        se_um: 0.5,
        min_um: -1.0,
        max_um: 1.0,
        range_um: 2.0,
    };
    let errors = Errors {
        x: Some(e(3)),
        y: None,
        z: Some(e(5)),
    };
    assert_eq!(errors.get(Role::X).map(|s| s.n), Some(3));
    assert_eq!(errors.get(Role::Y), None);
    assert_eq!(errors.get(Role::Z).map(|s| s.n), Some(5));
    assert_eq!(errors.get(Role::Input), None);
    assert_eq!(errors.get(Role::Aux), None);
}

/// Five points commanded to one target: `input_um` differs by noise only (here 0, 1, 2,
/// 3, 4 nm), and the line through them (slope 0.7 by construction: x = 0.7·input) is
/// no ratio. Every statistic that needs the line is null with the reason; the strokes,
/// which are measurements, stay (4 nm of input, 2.8 nm of output).
#[test]
fn one_commanded_target_has_no_ratio() {
    let points: Vec<Point> = (0..5)
        .map(|i| {
            let noise = i as f64 * 1e-3;
            let mut p = point(i, 0.0, Some(0.7 * noise), Some(0.0), Some(0.0));
            p.input_um = noise;
            p
        })
        .collect();
    let s = analyze_run(Axis::X, &points);
    assert_eq!(s.ratio.slope, None);
    assert_eq!(s.ratio.slope_ci95, None);
    assert_eq!(s.ratio.endpoint, None);
    assert_eq!(s.errors.x, None);
    assert!(close(s.stroke_um.input.unwrap(), 0.004));
    assert!(close(s.stroke_um.output.unwrap(), 0.0028));
    let w = s.warnings.join("\n");
    assert!(
        w.contains("ratio.slope") && w.contains("a run without an input span has no ratio"),
        "{w}"
    );
    // One point commanded elsewhere is a span: the line is defined again.
    let mut two = points.clone();
    two[4].commanded_input_um = 1.0;
    two[4].input_um = 1.0;
    two[4].x_um = Some(0.7);
    assert!(analyze_run(Axis::X, &two).ratio.slope.is_some());
}
