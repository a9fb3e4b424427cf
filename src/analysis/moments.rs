//! Mergeable accumulators: [`Moments`] (count, mean, variance, extremes) and
//! [`Regression`] (ordinary least squares `y = a + b x`), plus the Student-t quantile
//! [`t_975`] that the confidence intervals use.
//!
//! Both accumulators follow statrs' `OnlineMoments`: `push` one value (Welford's
//! update), `merge` two accumulators (Chan, Golub and LeVeque's pairwise update), so a
//! capture window, a run, a night and a parallel split are the same operation. Every
//! statistic is an `Option`: `None` when it is undefined for the data pushed so far (too
//! few values, zero spread) or when it would not be finite (a non-finite value was
//! pushed, or the arithmetic overflowed). No accessor ever returns NaN.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// `Some(v)` when `v` is finite.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A stored statistic `v`: `Some(v)` once anything was pushed (`n > 0`), if finite.
fn when_pushed(n: u64, v: f64) -> Option<f64> {
    (n > 0).then_some(v).and_then(finite)
}

/// Chan, Golub and LeVeque's pairwise update, the part both accumulators share: an
/// empty side is nothing or a copy; else `combine` (each accumulator's own arithmetic)
/// gets the counts `na`, `nb` and `n = na + nb` as floats.
trait Pairwise: Copy {
    fn count(&self) -> u64;
    fn combine(&mut self, other: &Self, na: f64, nb: f64, n: f64);
    fn merge_pairwise(&mut self, other: &Self) {
        if other.count() == 0 {
            return;
        }
        if self.count() == 0 {
            *self = *other;
            return;
        }
        let (na, nb) = (self.count() as f64, other.count() as f64);
        self.combine(other, na, nb, na + nb);
    }
}

/// `min(a, b)`, except that a NaN on either side wins and stays: `f64::min` would
/// drop it and hide the bad value.
fn sticky_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

/// `max(a, b)`, NaN-sticky like [`sticky_min`].
fn sticky_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// `v`, with a negative rounding residue clamped to 0 (a NaN stays NaN, unlike
/// `v.max(0.0)`).
fn non_negative(v: f64) -> f64 {
    if v < 0.0 {
        0.0
    } else {
        v
    }
}

/// The 97.5 % quantile of Student's t distribution with `df` degrees of freedom, the
/// factor of a two-sided 95 % interval. `None` for `df == 0`.
///
/// Reference values: df 1 → 12.706, 4 → 2.776, 10 → 2.228, 30 → 2.042.
pub fn t_975(df: u64) -> Option<f64> {
    if df == 0 {
        return None;
    }
    let t = StudentsT::new(0.0, 1.0, df as f64).ok()?;
    finite(t.inverse_cdf(0.975))
}

/// Count, mean, sum of squared deviations (M2), minimum and maximum of a stream of
/// values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Default for Moments {
    fn default() -> Self {
        Self::new()
    }
}

impl Moments {
    /// An empty accumulator.
    pub const fn new() -> Self {
        Moments {
            n: 0,
            mean: 0.0,
            m2: 0.0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }

    /// Adds one value (Welford's update).
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        let delta = x - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta * (x - self.mean);
        self.min = sticky_min(self.min, x);
        self.max = sticky_max(self.max, x);
    }

    /// Adds every value pushed into `other` (Chan's pairwise update).
    pub fn merge(&mut self, other: &Moments) {
        self.merge_pairwise(other);
    }

    /// Number of values pushed.
    pub fn n(&self) -> u64 {
        self.n
    }

    /// Arithmetic mean; `None` when empty.
    pub fn mean(&self) -> Option<f64> {
        when_pushed(self.n, self.mean)
    }

    /// Sum of squared deviations from the mean; `None` when empty.
    pub fn m2(&self) -> Option<f64> {
        when_pushed(self.n, self.m2)
    }

    /// Sample variance, `M2 / (n − 1)`; `None` when `n < 2`.
    pub fn variance(&self) -> Option<f64> {
        (self.n > 1)
            .then(|| non_negative(self.m2) / (self.n - 1) as f64)
            .and_then(finite)
    }

    /// Sample standard deviation (n − 1); `None` when `n < 2`.
    pub fn sd(&self) -> Option<f64> {
        self.variance().map(f64::sqrt)
    }

    /// Standard error of the mean, `sd / sqrt(n)`; `None` when `n < 2`.
    pub fn se(&self) -> Option<f64> {
        self.sd().map(|s| s / (self.n as f64).sqrt())
    }

    /// Smallest value; `None` when empty.
    pub fn min(&self) -> Option<f64> {
        when_pushed(self.n, self.min)
    }

    /// Largest value; `None` when empty.
    pub fn max(&self) -> Option<f64> {
        when_pushed(self.n, self.max)
    }

    /// `max − min`; `None` when empty.
    pub fn range(&self) -> Option<f64> {
        finite(self.max()? - self.min()?)
    }
}

impl Pairwise for Moments {
    fn count(&self) -> u64 {
        self.n
    }

    fn combine(&mut self, other: &Moments, na: f64, nb: f64, n: f64) {
        let delta = other.mean - self.mean;
        self.mean += delta * nb / n;
        self.m2 += other.m2 + delta * delta * na * nb / n;
        self.n += other.n;
        self.min = sticky_min(self.min, other.min);
        self.max = sticky_max(self.max, other.max);
    }
}

impl Extend<f64> for Moments {
    fn extend<I: IntoIterator<Item = f64>>(&mut self, iter: I) {
        for x in iter {
            self.push(x);
        }
    }
}

impl FromIterator<f64> for Moments {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        let mut m = Moments::new();
        m.extend(iter);
        m
    }
}

/// Ordinary least squares `y = a + b x` over a stream of `(x, y)` pairs: the count, the
/// means and the centred sums `Sxx = Σ(x − x̄)²`, `Sxy = Σ(x − x̄)(y − ȳ)`,
/// `Syy = Σ(y − ȳ)²`.
///
/// The fit is defined when `n ≥ 2` and `Sxx > 0`; the standard error and the
/// confidence interval of the slope additionally need `n ≥ 3` (one residual degree of
/// freedom).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Regression {
    n: u64,
    mean_x: f64,
    mean_y: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
}

impl Regression {
    /// An empty accumulator.
    pub const fn new() -> Self {
        Regression {
            n: 0,
            mean_x: 0.0,
            mean_y: 0.0,
            sxx: 0.0,
            sxy: 0.0,
            syy: 0.0,
        }
    }

    /// Adds one pair (Welford's update, bivariate).
    pub fn push(&mut self, x: f64, y: f64) {
        self.n += 1;
        let n = self.n as f64;
        let dx = x - self.mean_x;
        let dy = y - self.mean_y;
        self.mean_x += dx / n;
        self.mean_y += dy / n;
        // dx is taken before the update, (x − new mean) after: their product is the
        // exact increment of Sxx; likewise for Sxy and Syy.
        self.sxx += dx * (x - self.mean_x);
        self.sxy += dx * (y - self.mean_y);
        self.syy += dy * (y - self.mean_y);
    }

    /// Adds every pair pushed into `other` (Chan's pairwise update).
    pub fn merge(&mut self, other: &Regression) {
        self.merge_pairwise(other);
    }

    /// Number of pairs pushed.
    pub fn n(&self) -> u64 {
        self.n
    }

    /// Mean of x; `None` when empty.
    pub fn mean_x(&self) -> Option<f64> {
        when_pushed(self.n, self.mean_x)
    }

    /// Mean of y; `None` when empty.
    pub fn mean_y(&self) -> Option<f64> {
        when_pushed(self.n, self.mean_y)
    }

    /// `Sxx = Σ(x − x̄)²`; `None` when empty.
    pub fn sxx(&self) -> Option<f64> {
        when_pushed(self.n, self.sxx)
    }

    /// `Sxy = Σ(x − x̄)(y − ȳ)`; `None` when empty.
    pub fn sxy(&self) -> Option<f64> {
        when_pushed(self.n, self.sxy)
    }

    /// `Syy = Σ(y − ȳ)²` (SST); `None` when empty.
    pub fn syy(&self) -> Option<f64> {
        when_pushed(self.n, self.syy)
    }

    /// `Sxx` when the line is defined (`n ≥ 2`, `Sxx > 0`).
    fn fit_sxx(&self) -> Option<f64> {
        self.sxx().filter(|&s| self.n >= 2 && s > 0.0)
    }

    /// Slope `b = Sxy / Sxx`; `None` when `n < 2` or `Sxx == 0`.
    pub fn slope(&self) -> Option<f64> {
        finite(self.sxy()? / self.fit_sxx()?)
    }

    /// Intercept `a = ȳ − b x̄`; `None` when the slope is.
    pub fn intercept(&self) -> Option<f64> {
        finite(self.mean_y()? - self.slope()? * self.mean_x()?)
    }

    /// The fitted value `a + b x`; `None` when the slope is.
    pub fn predict(&self, x: f64) -> Option<f64> {
        finite(self.mean_y()? + self.slope()? * (x - self.mean_x()?))
    }

    /// The residual `y − (a + b x)`, computed as `(y − ȳ) − b (x − x̄)` to avoid the
    /// cancellation of a large intercept; `None` when the slope is.
    pub fn residual(&self, x: f64, y: f64) -> Option<f64> {
        finite((y - self.mean_y()?) - self.slope()? * (x - self.mean_x()?))
    }

    /// Sum of squared residuals `SSE = Syy − Sxy² / Sxx` (clamped at 0 against
    /// rounding); `None` when the slope is.
    pub fn sse(&self) -> Option<f64> {
        let sxx = self.fit_sxx()?;
        let sxy = self.sxy()?;
        finite(non_negative(self.syy()? - sxy * sxy / sxx))
    }

    /// Coefficient of determination `1 − SSE / SST`; `None` when the slope is, or when
    /// `SST == 0` (y constant).
    pub fn r_squared(&self) -> Option<f64> {
        let sst = self.syy().filter(|&s| s > 0.0)?;
        finite(1.0 - self.sse()? / sst)
    }

    /// Residual standard error `s_e = sqrt(SSE / (n − 2))`; `None` when `n < 3` or the
    /// slope is undefined.
    pub fn s_e(&self) -> Option<f64> {
        if self.n < 3 {
            return None;
        }
        finite((self.sse()? / (self.n - 2) as f64).sqrt())
    }

    /// Standard error of the slope `s_e / sqrt(Sxx)`; `None` when `s_e` is.
    pub fn se_slope(&self) -> Option<f64> {
        finite(self.s_e()? / self.fit_sxx()?.sqrt())
    }

    /// Two-sided 95 % confidence interval of the slope,
    /// `[b − t(0.975, n−2)·SE(b), b + t(0.975, n−2)·SE(b)]`; `None` when `n < 3` or the
    /// slope is undefined.
    pub fn slope_ci95(&self) -> Option<[f64; 2]> {
        let half = t_975(self.n.checked_sub(2)?)? * self.se_slope()?;
        let b = self.slope()?;
        Some([finite(b - half)?, finite(b + half)?])
    }
}

impl Pairwise for Regression {
    fn count(&self) -> u64 {
        self.n
    }

    fn combine(&mut self, other: &Regression, na: f64, nb: f64, n: f64) {
        let dx = other.mean_x - self.mean_x;
        let dy = other.mean_y - self.mean_y;
        let w = na * nb / n;
        self.mean_x += dx * nb / n;
        self.mean_y += dy * nb / n;
        self.sxx += other.sxx + dx * dx * w;
        self.sxy += other.sxy + dx * dy * w;
        self.syy += other.syy + dy * dy * w;
        self.n += other.n;
    }
}

impl Extend<(f64, f64)> for Regression {
    fn extend<I: IntoIterator<Item = (f64, f64)>>(&mut self, iter: I) {
        for (x, y) in iter {
            self.push(x, y);
        }
    }
}

impl FromIterator<(f64, f64)> for Regression {
    fn from_iter<I: IntoIterator<Item = (f64, f64)>>(iter: I) -> Self {
        let mut r = Regression::new();
        r.extend(iter);
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn t_quantiles_match_tables() {
        // Tabulated two-sided 95 % factors (metrology.md).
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
        assert_eq!(bad.range(), None);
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
        // this file (moments.regressions) and replayed first.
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
}
