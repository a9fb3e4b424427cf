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

    /// `Sxx` when the line is defined: `Sxx > 0`, which needs two distinct x (one
    /// pair's `Sxx` is exactly +0.0: `dx · (x − x)`).
    fn fit_sxx(&self) -> Option<f64> {
        self.sxx().filter(|&s| s > 0.0)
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
mod tests;
