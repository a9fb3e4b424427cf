//! Every pass/fail verdict the reports carry, tested just either side of its boundary
//! (issue 18, item 2): the resolution t test, the hinge stress check, the control-chart
//! limits and the run-completeness flags. The critical values are hand-computed (or
//! taken from a printed t table) in the comments, so a verdict that uses the wrong
//! degrees of freedom, the SD for the SE, or `<` for `≤` fails here.

use stagecal::analysis::coverage::{assess, Observed, ShortfallCode};
use stagecal::analysis::{analyze_resolution, t_975};
use stagecal::model::{Axis, Direction, PlannedProgram, Point, RoleSd, Session};
use stagecal::nightly::control::{classify, xmr_limits, Signal, D2};
use stagecal::stage::command::model_report;
use stagecal::stage::default_stage;

// ---------------------------------------------------------------- resolution -----

/// Five points 0.5 µm apart (four steps) with x outputs `x`.
fn resolution_run(x: &[f64; 5]) -> Vec<Point> {
    x.iter()
        .enumerate()
        .map(|(i, &x)| Point {
            command_id: i as u64,
            direction: Direction::Up,
            cycle: 0,
            commanded_input_um: 0.5 * i as f64,
            input_um: 0.5 * i as f64,
            x_um: Some(x),
            y_um: Some(0.0),
            z_um: None,
            samples: 300,
            settle_s: 0.2,
            noise_sd_um: Some(RoleSd {
                x: Some(0.01),
                ..RoleSd::default()
            }),
        })
        .collect()
}

/// Outputs whose signed steps are m + d, m − d, m + d, m − d.
fn steps(m: f64, d: f64) -> [f64; 5] {
    [0.0, m + d, 2.0 * m, 3.0 * m + d, 4.0 * m]
}

#[test]
fn t_quantiles_match_a_printed_table() {
    // Student's t, two-sided 95 % (one-sided 0.975), from any printed table:
    // df 1 12.706, 2 4.303, 3 3.182, 4 2.776, 10 2.228, 30 2.042.
    for (df, t) in [
        (1, 12.706),
        (2, 4.303),
        (3, 3.182),
        (4, 2.776),
        (10, 2.228),
        (30, 2.042),
    ] {
        assert!((t_975(df).unwrap() - t).abs() < 5e-4, "df {df}");
    }
    assert_eq!(t_975(0), None);
}

#[test]
fn resolution_is_detectable_just_above_the_critical_t_and_not_just_below() {
    // Four signed steps m ± d (alternating): mean m, deviations ±d, SS = 4d²,
    // SD (n − 1 = 3) = √(4d²/3) = 2d/√3, SE = SD/√4 = d/√3, so t = m/SE = √3·m/d.
    // df = n − 1 = 3, critical t(0.975, 3) = 3.182446.
    // d = 0.01 µm:
    //   m = 0.0185 → t = √3·1.85 = 3.2043 > 3.1824: detectable;
    //   m = 0.0183 → t = √3·1.83 = 3.1696 < 3.1824: not detectable.
    // Mutants: t(0.975, n = 4) = 2.776 makes the second detectable; the SD in place of
    // the SE (t = 1.60) makes the first not detectable; SD with n instead of n − 1
    // (SD = d, t = 2m/d = 3.66) makes the second detectable; df = n − 2 = 2 (4.303)
    // makes the first not detectable.
    let d = 0.01;
    let above = analyze_resolution(Axis::X, &resolution_run(&steps(0.0185, d))).unwrap();
    assert_eq!(above.n_steps, 4);
    assert!((above.output_step_um - 0.0185).abs() < 1e-12);
    // Absolute steps are the signed ones here (all positive): SD = 2d/√3 = 0.011547.
    assert!((above.output_step_sd_um.unwrap() - 2.0 * d / 3f64.sqrt()).abs() < 1e-12);
    assert!(above.detectable, "t = 3.204 > 3.182");
    assert!(above.warnings.is_empty(), "{:?}", above.warnings);
    let below = analyze_resolution(Axis::X, &resolution_run(&steps(0.0183, d))).unwrap();
    assert!(!below.detectable, "t = 3.170 < 3.182");
    assert!(below.warnings.is_empty(), "{:?}", below.warnings);
}

#[test]
fn resolution_uses_the_signed_steps_in_both_directions() {
    // The same steps downwards (outputs negated): the mean signed step is −m and |t| is
    // the same, so the verdicts are the same.
    let neg = |x: [f64; 5]| x.map(|v| -v);
    let above = analyze_resolution(Axis::X, &resolution_run(&neg(steps(0.0185, 0.01)))).unwrap();
    assert!(above.detectable);
    let below = analyze_resolution(Axis::X, &resolution_run(&neg(steps(0.0183, 0.01)))).unwrap();
    assert!(!below.detectable);
}

// ------------------------------------------------------------------- stress -----

#[test]
fn the_stress_check_passes_with_the_stress_on_the_limit_and_fails_one_ulp_over_it() {
    // The shipped stage: 454.5 MPa at the maximum input, 90.4 % of the 503 MPa yield,
    // above its 90 % limit (452.7 MPa): it fails (deploy/stage.toml says so).
    let stage = default_stage().unwrap();
    let r = model_report(&stage, "default").unwrap();
    assert!((r.stress.max_stress_mpa - 454.5).abs() < 0.05);
    assert!((r.stress.limit_mpa - 452.7).abs() < 0.05);
    assert!(!r.stress.pass);
    // Move the limit onto the stress: the largest limit whose `limit · yield` is not
    // above the maximum stress, found by stepping one ulp at a time. A stress equal to
    // the limit passes ("within the limit" is ≤), one ulp less of limit fails.
    let stress_pa = stage.hinge.max_stress_pa(r.stress.rotation_rad).unwrap();
    assert_eq!(stress_pa * 1e-6, r.stress.max_stress_mpa);
    let mut at = stress_pa / stage.yield_pa;
    while at * stage.yield_pa > stress_pa {
        at = at.next_down();
    }
    while (at.next_up() * stage.yield_pa) <= stress_pa {
        at = at.next_up();
    }
    assert!(at <= 1.0, "the limit is a fraction of yield: {at}");
    let verdict = |limit: f64| {
        let mut s = stage.clone();
        s.stress_limit = limit;
        let r = model_report(&s, "test").unwrap();
        (r.stress.pass, r.stress.limit_mpa * 1e6)
    };
    // For this stage some limit puts `limit · yield` exactly on the stress.
    assert_eq!(
        at * stage.yield_pa,
        stress_pa,
        "no limit lands exactly on the stress"
    );
    let (pass, limit_pa) = verdict(at);
    assert!(pass, "stress {stress_pa} Pa against limit {limit_pa} Pa");
    let (pass, _) = verdict(at.next_down());
    assert!(!pass, "one ulp of limit below the stress fails");
}

// ---------------------------------------------------------- control charts -----

#[test]
fn control_limits_by_hand_and_a_value_on_the_limit_is_in_control() {
    // Baseline 0, 1 (the first two of three nights): centre 0.5, one moving range 1,
    // σ̂ = 1/1.128 = 0.886525, UCL = 0.5 + 3·0.886525 = 3.159574, LCL = −2.159574.
    let l = xmr_limits(&[0.0, 1.0, 7.0], 2).unwrap();
    assert_eq!(D2, 1.128);
    assert_eq!((l.centre, l.mr_bar, l.baseline_points), (0.5, 1.0, 2));
    assert!((l.sigma - 0.886_524_822_695_035_5).abs() < 1e-15);
    assert!((l.ucl - 3.159_574_468_085_106).abs() < 1e-12, "{}", l.ucl);
    assert!((l.lcl + 2.159_574_468_085_106).abs() < 1e-12, "{}", l.lcl);
    // On a limit: in control ("strictly outside" is out of control).
    assert_eq!(classify(l.ucl, &l), None);
    assert_eq!(classify(l.lcl, &l), None);
    // One ulp outside: out.
    assert_eq!(classify(l.ucl.next_up(), &l), Some(Signal::AboveUcl));
    assert_eq!(classify(l.lcl.next_down(), &l), Some(Signal::BelowLcl));
    // And the third night (7.0, not in the baseline) is above.
    assert_eq!(classify(7.0, &l), Some(Signal::AboveUcl));
    // The baseline is the first `baseline` nights only: with all three the centre is
    // 8/3 and the mean moving range (1 + 6)/2 = 3.5.
    let all = xmr_limits(&[0.0, 1.0, 7.0], 20).unwrap();
    assert!((all.centre - 8.0 / 3.0).abs() < 1e-15);
    assert_eq!(all.mr_bar, 3.5);
}

// ---------------------------------------------------------------- coverage -----

fn session(planned: Option<PlannedProgram>) -> Session {
    let mut s: Session =
        serde_json::from_str(include_str!("../data/session_example.json")).unwrap();
    s.program
        .as_mut()
        .expect("the example has a program")
        .planned = planned;
    s
}

fn points(n: usize) -> Vec<Point> {
    (0..n)
        .map(|i| Point {
            command_id: i as u64,
            direction: Direction::Up,
            cycle: 0,
            commanded_input_um: 10.0 * i as f64,
            input_um: 10.0 * i as f64,
            x_um: Some(3.1 * i as f64),
            y_um: Some(0.0),
            z_um: Some(0.0),
            samples: 300,
            settle_s: 0.2,
            noise_sd_um: None,
        })
        .collect()
}

const PLAN: PlannedProgram = PlannedProgram {
    commands: 5,
    input_from_um: 0.0,
    input_to_um: 40.0,
    duration_s: 10.0,
};

fn observed(commands: u64) -> Observed {
    Observed {
        commands: Some(commands),
        duration_s: Some(10.0),
        ..Observed::default()
    }
}

#[test]
fn a_run_is_complete_exactly_when_every_planned_command_gave_a_point() {
    // 5 planned, 5 recorded, 5 points: complete, span 40 of 40 µm.
    let c = assess(&session(Some(PLAN)), &observed(5), &points(5));
    assert!(c.complete, "{c:?}");
    assert!(c.reasons.is_empty());
    assert_eq!(c.input_span_um, Some(40.0));
    // 5 recorded, 4 points: one dropped point, partial.
    let c = assess(&session(Some(PLAN)), &observed(5), &points(4));
    assert!(!c.complete);
    assert_eq!(c.reasons.len(), 1);
    assert_eq!(c.reasons[0].code, ShortfallCode::DroppedPoints);
    assert_eq!(
        c.reasons[0].message,
        "1 of 5 recorded commands gave no point"
    );
    // 4 recorded of 5 planned, 4 points, nothing says why: ended early, partial.
    let c = assess(&session(Some(PLAN)), &observed(4), &points(4));
    assert!(!c.complete);
    assert_eq!(
        c.reasons.iter().map(|r| r.code).collect::<Vec<_>>(),
        [ShortfallCode::EndedEarly]
    );
    assert_eq!(
        c.reasons[0].message,
        "the recording ends after 4 of 5 planned commands and does not say why"
    );
    // More recorded than planned (an operator's extra point) is not a shortfall.
    let c = assess(&session(Some(PLAN)), &observed(6), &points(6));
    assert!(c.complete, "{c:?}");
    // Without a plan: complete when every recorded command gave a point.
    let c = assess(&session(None), &observed(4), &points(4));
    assert!(c.complete);
    let c = assess(&session(None), &observed(4), &points(3));
    assert!(!c.complete);
    // A truncated file is partial even with every point, and then "ended early" is not
    // added: the truncation is the reason.
    let cut = Observed {
        truncated: Some("cut".into()),
        ..observed(4)
    };
    let c = assess(&session(Some(PLAN)), &cut, &points(4));
    assert_eq!(
        c.reasons.iter().map(|r| r.code).collect::<Vec<_>>(),
        [ShortfallCode::Truncated]
    );
    assert!(
        c.describe().starts_with("PARTIAL (4 of 5 points"),
        "{}",
        c.describe()
    );
}
