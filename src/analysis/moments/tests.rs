//! Unit tests of the accumulators, each value derived by hand in its comment.

use super::*;
use proptest::prelude::*;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn t_quantiles_match_tables() {
    // Tabulated two-sided 95 % factors (src/analysis/metrology.md).
    for (df, t) in [
        (1, 12.706),
        (2, 4.303),
        (4, 2.776),
        (10, 2.228),
        (30, 2.042),
    ] {
        let got = t_975(df).unwrap();
        assert!(close(got, t, 5e-4), "df {df}: {got} vs {t}");
    }
    assert_eq!(t_975(0), None);
}

#[test]
fn moments_of_a_textbook_sample() {
    // x = [2, 4, 4, 4, 5, 5, 7, 9]: Σx = 40, mean = 40/8 = 5.
    // Deviations -3,-1,-1,-1,0,0,2,4 → M2 = 9+1+1+1+0+0+4+16 = 32.
    // sd = sqrt(32/7) = sqrt(4.571428…) = 2.138089935…
    // se = 2.138089935 / sqrt(8) = 2.138089935 / 2.828427125 = 0.755928946…
    // min 2, max 9, range 7.
    let m: Moments = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]
        .into_iter()
        .collect();
    assert_eq!(m.n(), 8);
    assert!(close(m.mean().unwrap(), 5.0, 1e-12));
    assert!(close(m.m2().unwrap(), 32.0, 1e-12));
    assert!(close(m.variance().unwrap(), 32.0 / 7.0, 1e-12));
    assert!(close(m.sd().unwrap(), 2.138_089_935_299_395, 1e-12));
    assert!(close(m.se().unwrap(), 0.755_928_946_018_454_5, 1e-12));
    assert_eq!(m.min(), Some(2.0));
    assert_eq!(m.max(), Some(9.0));
    assert_eq!(m.range(), Some(7.0));
}

#[test]
fn moments_undefined_cases_are_none() {
    let empty = Moments::new();
    assert_eq!(empty.mean(), None);
    assert_eq!(empty.sd(), None);
    assert_eq!(empty.min(), None);
    assert_eq!(empty.range(), None);
    // One value: mean 3, range 0, but no sample SD (n − 1 = 0).
    let one: Moments = [3.0].into_iter().collect();
    assert_eq!(one.mean(), Some(3.0));
    assert_eq!(one.range(), Some(0.0));
    assert_eq!(one.sd(), None);
    assert_eq!(one.se(), None);
    // A NaN poisons the statistics into None rather than NaN.
    let bad: Moments = [1.0, f64::NAN, 2.0].into_iter().collect();
    assert_eq!(bad.mean(), None);
    assert_eq!(bad.sd(), None);
    assert_eq!(bad.min(), None);
    assert_eq!(bad.max(), None);
    assert_eq!(bad.range(), None);
    // The NaN first or last poisons them too (NaN-sticky on either side of min/max).
    for v in [[f64::NAN, 1.0, 2.0], [1.0, 2.0, f64::NAN]] {
        let bad: Moments = v.into_iter().collect();
        assert_eq!((bad.min(), bad.max()), (None, None), "{v:?}");
    }
}

#[test]
fn regression_of_a_small_line() {
    // x = [0, 1, 2, 3], y = [0.1, 0.9, 2.1, 2.9].
    // x̄ = 1.5, ȳ = 6.0/4 = 1.5.
    // dx = [-1.5, -0.5, 0.5, 1.5], dy = [-1.4, -0.6, 0.6, 1.4].
    // Sxx = 2.25+0.25+0.25+2.25 = 5; Sxy = 2.1+0.3+0.3+2.1 = 4.8;
    // Syy = 1.96+0.36+0.36+1.96 = 4.64.
    // b = 4.8/5 = 0.96; a = 1.5 − 0.96·1.5 = 0.06.
    // Fitted 0.06, 1.02, 1.98, 2.94 → residuals 0.04, −0.12, 0.12, −0.04;
    // SSE = 0.0016+0.0144+0.0144+0.0016 = 0.032 (= 4.64 − 4.8²/5 = 4.64 − 4.608).
    // R² = 1 − 0.032/4.64 = 0.993103448…
    // s_e = sqrt(0.032/2) = sqrt(0.016) = 0.126491106…
    // SE(b) = s_e/sqrt(5) = sqrt(0.0032) = 0.056568542…
    // t(0.975, 2) = 0.95/sqrt(2·0.975·0.025) = 0.95/sqrt(0.04875) = 4.302652730
    // (closed form for df 2); half = 4.302652730·0.056568542 = 0.243394794…
    // CI = [0.96 − 0.243394794, 0.96 + 0.243394794] = [0.716605206, 1.203394794].
    let r: Regression = [(0.0, 0.1), (1.0, 0.9), (2.0, 2.1), (3.0, 2.9)]
        .into_iter()
        .collect();
    assert_eq!(r.n(), 4);
    assert!(close(r.sxx().unwrap(), 5.0, 1e-12));
    assert!(close(r.sxy().unwrap(), 4.8, 1e-12));
    assert!(close(r.syy().unwrap(), 4.64, 1e-12));
    assert!(close(r.slope().unwrap(), 0.96, 1e-12));
    assert!(close(r.intercept().unwrap(), 0.06, 1e-12));
    assert!(close(r.sse().unwrap(), 0.032, 1e-12));
    assert!(close(r.r_squared().unwrap(), 0.993_103_448_275_862, 1e-12));
    assert!(close(r.s_e().unwrap(), 0.126_491_106_406_735_2, 1e-12));
    assert!(close(r.se_slope().unwrap(), 0.056_568_542_494_923_8, 1e-12));
    let [lo, hi] = r.slope_ci95().unwrap();
    assert!(close(lo, 0.716_605_206, 1e-8), "{lo}");
    assert!(close(hi, 1.203_394_794, 1e-8), "{hi}");
    assert!(close(r.predict(2.0).unwrap(), 1.98, 1e-12));
    assert!(close(r.residual(1.0, 0.9).unwrap(), -0.12, 1e-12));
}

#[test]
fn regression_undefined_cases_are_none() {
    // One pair: no line.
    let one: Regression = [(1.0, 2.0)].into_iter().collect();
    assert_eq!(one.slope(), None);
    assert_eq!(one.intercept(), None);
    assert_eq!(one.sse(), None);
    assert_eq!(one.slope_ci95(), None);
    // Two pairs: the line through them (b = (5−1)/(2−0) = 2, a = 1, SSE = 0), but no
    // residual degree of freedom for s_e or the CI.
    let two: Regression = [(0.0, 1.0), (2.0, 5.0)].into_iter().collect();
    assert!(close(two.slope().unwrap(), 2.0, 1e-12));
    assert!(close(two.intercept().unwrap(), 1.0, 1e-12));
    assert!(close(two.sse().unwrap(), 0.0, 1e-12));
    assert_eq!(two.s_e(), None);
    assert_eq!(two.se_slope(), None);
    assert_eq!(two.slope_ci95(), None);
    // Zero x range: Sxx = 0, no slope.
    let flat_x: Regression = [(1.0, 0.0), (1.0, 1.0), (1.0, 2.0)].into_iter().collect();
    assert_eq!(flat_x.sxx(), Some(0.0));
    assert_eq!(flat_x.slope(), None);
    assert_eq!(flat_x.r_squared(), None);
    // Constant y: slope 0, SSE 0, but R² = 1 − 0/0 is undefined.
    let flat_y: Regression = [(0.0, 1.0), (1.0, 1.0), (2.0, 1.0)].into_iter().collect();
    assert_eq!(flat_y.slope(), Some(0.0));
    assert_eq!(flat_y.r_squared(), None);
    // A NaN never escapes.
    let bad: Regression = [(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)]
        .into_iter()
        .collect();
    assert_eq!(bad.slope(), None);
    assert_eq!(bad.intercept(), None);
    assert_eq!(bad.slope_ci95(), None);
}

#[test]
fn merging_with_empty_is_identity() {
    let m: Moments = [1.0, 2.0, 4.0].into_iter().collect();
    let mut a = Moments::new();
    a.merge(&m);
    assert_eq!(a, m);
    let mut b = m;
    b.merge(&Moments::new());
    assert_eq!(b, m);
    let r: Regression = [(0.0, 1.0), (1.0, 3.0)].into_iter().collect();
    let mut c = Regression::new();
    c.merge(&r);
    assert_eq!(c, r);
}

/// `|a − b| ≤ 1e-9 · max(|a|, |b|, scale)`: relative, with a floor at the data's
/// own magnitude for statistics that are near zero by cancellation.
fn rel(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(scale)
}

proptest! {
    // Deterministic: a fixed seed (or PROPTEST_RNG_SEED), failures saved next to
    // this file (tests.regressions) and replayed first.
    #![proptest_config(ProptestConfig {
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: match ProptestConfig::default().rng_seed {
            proptest::test_runner::RngSeed::Random => proptest::test_runner::RngSeed::Fixed(18),
            fixed => fixed,
        },
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::WithSource("regressions"),
        )),
        ..ProptestConfig::default()
    })]

    #[test]
    fn moments_merge_equals_fold(
        xs in prop::collection::vec(-1e3f64..1e3, 0..60),
        split in 0usize..60,
    ) {
        let k = split.min(xs.len());
        let all: Moments = xs.iter().copied().collect();
        let mut a: Moments = xs[..k].iter().copied().collect();
        let b: Moments = xs[k..].iter().copied().collect();
        a.merge(&b);
        prop_assert_eq!(a.n(), all.n());
        let scale = xs.iter().fold(1.0f64, |s, x| s.max(x.abs()));
        let sq = scale * scale * xs.len().max(1) as f64;
        match (a.mean(), all.mean()) {
            (Some(p), Some(q)) => prop_assert!(rel(p, q, scale), "mean {} vs {}", p, q),
            (p, q) => prop_assert_eq!(p, q),
        }
        match (a.m2(), all.m2()) {
            (Some(p), Some(q)) => prop_assert!(rel(p, q, sq), "m2 {} vs {}", p, q),
            (p, q) => prop_assert_eq!(p, q),
        }
        prop_assert_eq!(a.min(), all.min());
        prop_assert_eq!(a.max(), all.max());
    }

    #[test]
    fn regression_merge_equals_fold(
        pts in prop::collection::vec((-1e3f64..1e3, -1e3f64..1e3), 0..60),
        split in 0usize..60,
    ) {
        let k = split.min(pts.len());
        let all: Regression = pts.iter().copied().collect();
        let mut a: Regression = pts[..k].iter().copied().collect();
        let b: Regression = pts[k..].iter().copied().collect();
        a.merge(&b);
        prop_assert_eq!(a.n(), all.n());
        let scale = pts.iter().fold(1.0f64, |s, (x, y)| s.max(x.abs()).max(y.abs()));
        let sq = scale * scale * pts.len().max(1) as f64;
        let pairs = [
            (a.mean_x(), all.mean_x(), scale),
            (a.mean_y(), all.mean_y(), scale),
            (a.sxx(), all.sxx(), sq),
            (a.sxy(), all.sxy(), sq),
            (a.syy(), all.syy(), sq),
        ];
        for (p, q, s) in pairs {
            match (p, q) {
                (Some(p), Some(q)) => prop_assert!(rel(p, q, s), "{} vs {}", p, q),
                (p, q) => prop_assert_eq!(p, q),
            }
        }
        // The derived slope agrees too whenever the x spread is not degenerate.
        if let (Some(p), Some(q), Some(sxx)) = (a.slope(), all.slope(), all.sxx()) {
            if sxx > 1e-6 * sq {
                prop_assert!(rel(p, q, 1.0), "slope {} vs {}", p, q);
            }
        }
    }
}

#[test]
fn a_perfect_line_has_zero_sse_not_a_negative_rounding_residue() {
    // y = 0.3·x at x = 0, 1, 2, 3: the streaming sums give Syy − Sxy²/Sxx = −1.1e-16
    // (rounding; checked with the same operations in Python), which must read as an
    // exact fit: SSE 0, s_e 0, R² 1, never a negative sum of squares.
    let r: Regression = (0..4).map(|i| (i as f64, i as f64 * 0.3)).collect();
    let raw = r.syy().unwrap() - r.sxy().unwrap().powi(2) / r.sxx().unwrap();
    assert!(raw < 0.0, "the case needs a negative residue: {raw:e}");
    assert_eq!(r.sse(), Some(0.0));
    assert_eq!(r.s_e(), Some(0.0));
    assert_eq!(r.r_squared(), Some(1.0));
}

#[test]
fn residual_standard_error_on_n_minus_2_by_hand() {
    // n = 3: (0, 0), (1, 1), (2, 3). x̄ = 1, ȳ = 4/3; Sxx = 2, Sxy = 4/3 + 5/3 = 3,
    // Syy = 16/9 + 1/9 + 25/9 = 14/3; SSE = 14/3 − 9/2 = 1/6; s_e = √(1/6 / 1) = 0.408248…
    let r: Regression = [(0.0, 0.0), (1.0, 1.0), (2.0, 3.0)].into_iter().collect();
    assert!((r.sse().unwrap() - 1.0 / 6.0).abs() < 1e-12);
    assert!((r.s_e().unwrap() - (1.0_f64 / 6.0).sqrt()).abs() < 1e-12);
    // n = 5: x = 0 … 4, y = 0, 1, 1, 3, 4. ȳ = 1.8; Sxx = 10, Sxy = 10 (b = 1),
    // Syy = 10.8; SSE = 10.8 − 100/10 = 0.8; s_e = √(0.8 / 3) = 0.516398… (on n − 2 = 3,
    // not n/2 = 2: 0.632).
    let r: Regression = [0.0, 1.0, 1.0, 3.0, 4.0]
        .iter()
        .enumerate()
        .map(|(i, &y)| (i as f64, y))
        .collect();
    assert!((r.slope().unwrap() - 1.0).abs() < 1e-12);
    assert!((r.s_e().unwrap() - (0.8_f64 / 3.0).sqrt()).abs() < 1e-12);
    // Two points: no residual degree of freedom.
    let r: Regression = [(0.0, 0.0), (1.0, 1.0)].into_iter().collect();
    assert_eq!(r.s_e(), None);
}
