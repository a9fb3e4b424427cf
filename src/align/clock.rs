//! Clock mapping: host time of a sample index, from the blocks' arrival times.
//!
//! A block's `log_time` is when it *arrived*: the host time of its last sample plus a
//! transfer latency that is never negative and jitters by tens of ms. The true
//! relation `t(k) = a + b·k` therefore lies on or below every point
//! `(k_last, log_time)`. The estimate is the line below all points that is as high as
//! possible at the mean index (the linear program `max a + b·k̄` subject to
//! `a + b·k_j ≤ L_j`), whose solution is the edge of the points' lower convex hull that
//! spans `k̄`. It ignores the jitter entirely (it is the lower envelope, not the mean),
//! tracks a device clock off nominal by any amount, and is biased only by the
//! smallest latency seen, which no host-side method can observe.

/// Streaming lower-envelope clock estimate.
#[derive(Debug, Clone)]
pub struct ClockModel {
    nominal_ns_per_sample: f64,
    /// Origin of the coordinates, to keep f64 precision: (k0, L0).
    origin: Option<(u64, u64)>,
    /// Lower convex hull of (k − k0, L − L0) in increasing k.
    hull: Vec<(f64, f64)>,
    sum_k: f64,
    n: u64,
    last_k: Option<u64>,
    /// Cached line (a, b) in origin coordinates, and whether it is current.
    line: (f64, f64),
    dirty: bool,
}

/// Largest departure of the fitted slope from nominal that is believed, ppm. A device
/// clock is off by tens of ppm; beyond this the arrival data are not a clock.
pub const MAX_PPM: f64 = 2000.0;

impl ClockModel {
    /// A model for a device whose nominal rate is `sample_rate_hz`.
    pub fn new(sample_rate_hz: f64) -> Self {
        ClockModel {
            nominal_ns_per_sample: 1e9 / sample_rate_hz,
            origin: None,
            hull: Vec::new(),
            sum_k: 0.0,
            n: 0,
            last_k: None,
            line: (0.0, 1e9 / sample_rate_hz),
            dirty: true,
        }
    }

    /// Adds one arrival: the block's last sample index and its log time.
    pub fn push(&mut self, last_sample: u64, log_time: u64) {
        // Blocks of several channels share an arrival: one point per index, the earliest.
        if self.last_k == Some(last_sample) {
            let (k0, l0) = self.origin.unwrap_or((last_sample, log_time));
            let y = log_time as f64 - l0 as f64;
            match self.hull.last() {
                Some(p) if (last_sample as f64 - k0 as f64) == p.0 && y < p.1 => {
                    // The rightmost point is always on the hull: replace it.
                    let p = self.hull.pop().unwrap_or_default();
                    self.sum_k -= p.0;
                    self.n -= 1;
                }
                _ => return,
            }
        } else if let Some(prev) = self.last_k {
            if last_sample < prev {
                // Out-of-order indices (another channel's earlier block): the hull needs
                // increasing k; such a point adds no new information about the slope.
                return;
            }
        }
        self.last_k = Some(last_sample);
        let (k0, l0) = *self.origin.get_or_insert((last_sample, log_time));
        let p = (last_sample as f64 - k0 as f64, log_time as f64 - l0 as f64);
        while self.hull.len() >= 2 {
            let a = self.hull[self.hull.len() - 2];
            let b = self.hull[self.hull.len() - 1];
            // Keep only a lower hull: drop b when it lies on or above segment a–p.
            let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
            if cross <= 0.0 {
                self.hull.pop();
            } else {
                break;
            }
        }
        self.hull.push(p);
        self.sum_k += p.0;
        self.n += 1;
        self.dirty = true;
    }

    /// Number of distinct arrivals seen.
    pub fn points(&self) -> u64 {
        self.n
    }

    fn refit(&mut self) {
        self.dirty = false;
        let nominal = self.nominal_ns_per_sample;
        let h = &self.hull;
        let fallback = |h: &[(f64, f64)]| {
            // Nominal slope through the point that keeps the line below all of them.
            let a = h
                .iter()
                .map(|(k, l)| l - nominal * k)
                .fold(f64::INFINITY, f64::min);
            (a, nominal)
        };
        if h.len() < 2 {
            self.line = fallback(h);
            return;
        }
        let kbar = self.sum_k / self.n as f64;
        // The hull edge spanning k̄ (the first edge that ends at or beyond it).
        let i = h.partition_point(|p| p.0 < kbar).clamp(1, h.len() - 1);
        let (p, q) = (h[i - 1], h[i]);
        let b = (q.1 - p.1) / (q.0 - p.0);
        if !b.is_finite() || ((b / nominal) - 1.0).abs() * 1e6 > MAX_PPM {
            self.line = fallback(h);
        } else {
            self.line = (p.1 - b * p.0, b);
        }
    }

    /// Host time of sample `k`, ns. Before any arrival it is `None`.
    pub fn host_time(&mut self, k: u64) -> Option<f64> {
        let (k0, l0) = self.origin?;
        if self.dirty {
            self.refit();
        }
        let (a, b) = self.line;
        Some(l0 as f64 + a + b * (k as f64 - k0 as f64))
    }

    /// The fitted sample period, ns (nominal before two arrivals).
    pub fn ns_per_sample(&mut self) -> f64 {
        if self.dirty {
            self.refit();
        }
        self.line.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn exact_line_is_recovered() {
        // t(k) = 1e18 + 100_000 ns/sample · k + 2 ms latency, blocks of 100.
        let mut c = ClockModel::new(10_000.0);
        for j in 1..50u64 {
            c.push(
                j * 100 - 1,
                1_000_000_000_000_000_000 + (j * 100 - 1) * 100_000 + 2_000_000,
            );
        }
        let t = c.host_time(1234).unwrap();
        assert!((t - (1e18 + 1234.0 * 1e5 + 2e6)).abs() < 1e3, "{t}");
    }

    #[test]
    fn lower_envelope_ignores_jitter_and_tracks_500_ppm() {
        for ppm in [-500.0, 0.0, 500.0] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            let period = 1e9 / (10_240.0 * (1.0 + ppm * 1e-6));
            let mut c = ClockModel::new(10_240.0);
            let t0 = 1.797e18;
            for j in 1..600u64 {
                let k = j * 1024 - 1;
                // latency 2 ms + exponential jitter, mean 20 ms (tens of ms)
                let u: f64 = rng.random();
                let jitter = -(1.0 - u).ln() * 20e6;
                c.push(k, (t0 + k as f64 * period + 2e6 + jitter) as u64);
            }
            // 60 s in: the estimate is within 1 ms of truth + the 2 ms floor latency.
            for k in [0u64, 300_000, 600_000] {
                let t = c.host_time(k).unwrap();
                let truth = t0 + k as f64 * period + 2e6;
                assert!(
                    (t - truth).abs() < 1e6,
                    "ppm {ppm} k {k}: off by {} ns",
                    t - truth
                );
            }
            let b = c.ns_per_sample();
            assert!(((b / period) - 1.0).abs() < 20e-6, "ppm {ppm}: slope {b}");
        }
    }

    #[test]
    fn a_single_arrival_uses_the_nominal_rate() {
        let mut c = ClockModel::new(1000.0);
        assert_eq!(c.host_time(0), None);
        c.push(99, 1_000_000_000);
        // sample 99 arrived at 1 s; sample 0 was 99 ms earlier at nominal rate.
        assert_eq!(c.host_time(0).unwrap(), 901_000_000.0);
    }

    #[test]
    fn the_earliest_of_arrivals_sharing_an_index_is_kept() {
        // 1000 Hz (1 ms a sample). Channels 0 and 1 deliver blocks ending at sample 99 at
        // 1.005 s and 1.000 s, then at 199 at 1.100 s and 1.1001 s. The hull keeps the
        // earlier of each pair: (99, 1.000 s) and (199, 1.100 s), slope exactly 1 ms.
        // (Keeping the later 1.1001 s would give 1.001 ms, +1000 ppm: within MAX_PPM, so
        // the slope shows it rather than falling back to nominal.)
        let mut c = ClockModel::new(1000.0);
        c.push(99, 1_005_000_000);
        c.push(99, 1_000_000_000);
        assert_eq!(c.points(), 1);
        // One point: nominal slope through it, t(0) = 1.000 s − 99 ms.
        assert_eq!(c.host_time(0), Some(901_000_000.0));
        c.push(199, 1_100_000_000);
        c.push(199, 1_100_100_000);
        assert_eq!(c.points(), 2);
        assert_eq!(c.ns_per_sample(), 1_000_000.0);
        assert_eq!(c.host_time(149), Some(1_050_000_000.0));
        assert_eq!(c.host_time(0), Some(901_000_000.0));
    }

    /// 1 MHz (1000 ns a sample), arrivals `(k, 1000·k + d)` ns for (k, d) in `pushes`, k
    /// from 1000 (the origin): the fitted period.
    fn period_after(pushes: &[(u64, i64)]) -> f64 {
        let mut c = ClockModel::new(1e6);
        for &(k, d) in pushes {
            c.push(1000 + k, (5_000_000_000 + 1000 * k as i64 + d) as u64);
        }
        c.ns_per_sample()
    }

    #[test]
    fn an_earlier_arrival_at_the_same_index_replaces_the_point_and_its_weight() {
        // Hull points (k, d) = (0, 0), (1000, −500), (2000, 0): edges of 999.5 and
        // 1000.5 ns a sample (∓500 ppm). The refit takes the edge spanning k̄, the mean
        // index of the arrivals kept: (0 + 1000 + 2000)/3 = 1000, where the first edge
        // ends (partition_point(k < 1000) = 1): 999.5. The last index arrives twice,
        // +300 ns then 0: the second replaces the first, and the mean counts it once
        // (counting it twice, k̄ = 7000/3, would take the second edge: 1000.5).
        assert_eq!(
            period_after(&[(0, 0), (1000, -500), (2000, 300), (2000, 0)]),
            999.5
        );
        // With a point at 1500 that the hull dropped but the mean keeps (k̄ = 4500/4 =
        // 1125: the second edge, 1000.5); the replaced point's weight must be taken off,
        // not divided away (k̄ = (4500/2000 + 2000)/4 ≈ 500 would take the first edge).
        assert_eq!(
            period_after(&[(0, 0), (1000, -500), (1500, 1000), (2000, 300), (2000, 0)]),
            1000.5
        );
        // A later arrival at the same index changes nothing (k̄ and the hull as before).
        assert_eq!(
            period_after(&[(0, 0), (1000, -500), (2000, 0), (2000, 300)]),
            999.5
        );
    }

    #[test]
    fn an_earlier_index_after_a_later_one_adds_nothing() {
        // Blocks ending at 199 (1.1 s) then at 99 (another channel's older block, 0.9 s:
        // it would tilt the line): ignored, the model keeps one point and the nominal
        // slope through it.
        let mut c = ClockModel::new(1000.0);
        c.push(199, 1_100_000_000);
        c.push(99, 900_000_000);
        assert_eq!(c.points(), 1);
        assert_eq!(c.host_time(0), Some(901_000_000.0));
        assert_eq!(c.ns_per_sample(), 1_000_000.0);
    }

    #[test]
    fn a_point_above_the_lower_hull_leaves_it() {
        // (0, 0), (100, 150 ms), (200, 200 ms) relative to the first: the middle point
        // lies above the segment from the first to the last (which passes 100 ms at
        // sample 100), so the hull is the two ends and the slope 1 ms exactly; k̄ = 100.
        let mut c = ClockModel::new(1000.0);
        let t0 = 5_000_000_000u64;
        c.push(0, t0);
        c.push(100, t0 + 150_000_000);
        c.push(200, t0 + 200_000_000);
        assert_eq!(c.points(), 3);
        assert_eq!(c.ns_per_sample(), 1_000_000.0);
        assert_eq!(c.host_time(100), Some((t0 + 100_000_000) as f64));
        // Sample 300 at +250 ms joins the hull (0, 0), (200, 200 ms), (300, 250 ms); the
        // mean index is now (0 + 100 + 200 + 300)/4 = 150, inside the first edge, whose
        // slope is 1 ms (the second edge's 0.5 ms begins past it).
        c.push(300, t0 + 250_000_000);
        assert_eq!(c.points(), 4);
        assert_eq!(c.ns_per_sample(), 1_000_000.0);
    }

    #[test]
    fn a_slope_beyond_max_ppm_falls_back_to_the_nominal_rate() {
        // Two arrivals 1000 samples apart, 1.003 s apart at 1000 Hz: 3000 ppm > MAX_PPM,
        // not a clock: the nominal 1 ms slope, through the first point (l − 1 ms·k is 0
        // there and +3 ms at the second), so it stays below both.
        let mut c = ClockModel::new(1000.0);
        let t0 = 7_000_000_000u64;
        c.push(999, t0);
        c.push(1999, t0 + 1_003_000_000);
        assert_eq!(c.ns_per_sample(), 1_000_000.0);
        assert_eq!(c.host_time(999), Some(t0 as f64));
        // 1000 ppm (1.001 s) is believed: slope 1.001 ms.
        let mut c = ClockModel::new(1000.0);
        c.push(999, t0);
        c.push(1999, t0 + 1_001_000_000);
        assert_eq!(c.ns_per_sample(), 1_001_000.0);
        // And a device slow by 3000 ppm (0.997 s) falls back too.
        let mut c = ClockModel::new(1000.0);
        c.push(999, t0);
        c.push(1999, t0 + 997_000_000);
        assert_eq!(c.ns_per_sample(), 1_000_000.0);
        // The nominal line below both points passes through the later one (l − 1 ms·k is
        // 0 at the first, 997 ms − 1000 ms = −3 ms at the second: the smaller): sample 1999
        // at t0 + 997 ms, sample 999 at t0 − 3 ms.
        assert_eq!(c.host_time(1999), Some((t0 + 997_000_000) as f64));
        assert_eq!(c.host_time(999), Some((t0 - 3_000_000) as f64));
    }
}
