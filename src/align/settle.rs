//! Settle detection (step 2 of the [module docs](super)): the moving average of the
//! output under test, the dwell's running max/min by monotone deques, the noise
//! estimate from first differences, the band, the timeout, and the return to settling
//! when a capture finds the stage still moving; and, for a long move, that the input
//! has been seen to move before a settle counts (a slow-starting move otherwise looks
//! settled at the position it has not left yet).

use super::{Active, Aligner, Phase};
use crate::model::{fmt_time_ns, EventCode, Level};

/// A commanded input change of at least this much, µm, is a long move: its settle is
/// accepted only once the input has moved by [`MOTION_FRACTION`] of it. Smaller steps
/// (resolution runs, steps lost in the screw's backlash of about 1 µm) are not checked.
pub(super) const MOTION_CHECK_UM: f64 = 10.0;

/// The part of a long move's commanded input change the input sensor must show before
/// the output can be settled: a quarter, far above backlash (≈ 1 µm) and sensor noise,
/// and low enough that a move whose previous command was lost (a malformed message the
/// reader skipped, so the change is counted from the command before) still passes.
pub(super) const MOTION_FRACTION: f64 = 0.25;

/// The motion a long move must show on the input (see [`MOTION_CHECK_UM`]).
pub(super) struct Motion {
    /// The input when the command became active (its first finite reading).
    pub(super) from: Option<f64>,
    /// How far it must move, µm.
    pub(super) need: f64,
}

impl Aligner {
    /// One row while settling; returns false when the command is resolved. The steps:
    /// the timeout, the noise estimate, the smoothed value's dwell extrema, the motion a
    /// long move must show, then the band test that starts the capture.
    pub(super) fn settle_row(
        &mut self,
        a: &mut Active,
        k: u64,
        t: f64,
        vals: [f64; 4],
        bad: bool,
    ) -> bool {
        if (t - a.command_ns as f64) > self.config.timeout_s * 1e9 {
            self.not_settled(a);
            return false;
        }
        let v = vals[a.role_slot];
        if bad || !v.is_finite() {
            // Restart the search after a gap or an over-range sample.
            a.smooth.clear();
            a.smooth_sum = 0.0;
            restart_settle(a, k + 1, self.dwell_n, self.smooth_n);
            return true;
        }
        push_difference(a, v, self.dwell_n);
        let Some(s) = smooth_push(a, v, self.smooth_n) else {
            return true;
        };
        push_dwell(a, k, s, self.dwell_n);
        if !self.moved(a, k, vals[0]) || k < a.dwell_from {
            return true;
        }
        self.try_capture(a, k, t);
        true
    }

    /// The warning of a command that timed out while settling: no point.
    fn not_settled(&mut self, a: &Active) {
        let msg = match &a.motion {
            Some(m) => format!(
                "command {} at {}: the input did not move by {:.3} µm (a quarter of the commanded change) within {} s: no point",
                a.command.number(),
                fmt_time_ns(a.command_ns),
                m.need,
                self.config.timeout_s
            ),
            None => format!(
                "command {} at {}: the {} output did not settle within {} s (band {} µm over {} s): no point",
                a.command.number(),
                fmt_time_ns(a.command_ns),
                a.command.axis,
                self.config.timeout_s,
                self.config.band_um,
                self.config.dwell_s
            ),
        };
        self.event(
            Level::Warn,
            EventCode::NotSettled,
            msg,
            Some(a.command.command_id),
            None,
            a.command_ns,
        );
    }

    /// Whether a long move's input has moved far enough for a settle to count (always,
    /// for a step that is not checked); the dwell counts from the row it is seen.
    fn moved(&self, a: &mut Active, k: u64, input: f64) -> bool {
        let Some(m) = a.motion.as_mut() else {
            return true;
        };
        if input.is_finite() {
            let from = *m.from.get_or_insert(input);
            if (input - from).abs() >= m.need {
                a.motion = None;
                a.dwell_from = a.dwell_from.max(k + self.dwell_n);
            }
        }
        a.motion.is_none()
    }

    /// The band test over the dwell: within it, the capture starts at the next row.
    /// The band is the configured one, or the noise's when that is wider.
    fn try_capture(&self, a: &mut Active, k: u64, t: f64) {
        let range =
            a.dwell_max.front().map_or(0.0, |m| m.1) - a.dwell_min.front().map_or(0.0, |m| m.1);
        let sigma_raw = (a.diff_sum / a.diffs.len().max(1) as f64 / 2.0).sqrt();
        let band = self
            .config
            .band_um
            .max(self.config.band_noise_factor * sigma_raw / (self.smooth_n as f64).sqrt());
        if range <= band {
            a.phase = Phase::Capturing {
                start_k: k + 1,
                start_ns: t,
            };
            a.band = band;
            a.cap_max = f64::NEG_INFINITY;
            a.cap_min = f64::INFINITY;
        }
    }
}

/// The noise estimate's window: the squared first differences of the raw output over
/// the last `dwell_n` rows.
fn push_difference(a: &mut Active, v: f64, dwell_n: u64) {
    if let Some(prev) = a.last_raw {
        let d = (v - prev) * (v - prev);
        a.diffs.push_back(d);
        a.diff_sum += d;
        if a.diffs.len() as u64 > dwell_n {
            a.diff_sum -= a.diffs.pop_front().unwrap_or(0.0);
        }
    }
    a.last_raw = Some(v);
}

/// The running max and min of the smoothed output over the last `dwell_n` rows
/// (monotone deques: each value enters and leaves once).
fn push_dwell(a: &mut Active, k: u64, s: f64, dwell_n: u64) {
    while a.dwell_max.back().is_some_and(|(_, x)| *x <= s) {
        a.dwell_max.pop_back();
    }
    a.dwell_max.push_back((k, s));
    while a.dwell_min.back().is_some_and(|(_, x)| *x >= s) {
        a.dwell_min.pop_back();
    }
    a.dwell_min.push_back((k, s));
    let oldest = k.saturating_sub(dwell_n - 1);
    while a.dwell_max.front().is_some_and(|(i, _)| *i < oldest) {
        a.dwell_max.pop_front();
    }
    while a.dwell_min.front().is_some_and(|(i, _)| *i < oldest) {
        a.dwell_min.pop_front();
    }
}

/// Pushes a raw value into the smoothing ring; the moving average once it is full.
pub(super) fn smooth_push(a: &mut Active, v: f64, n: usize) -> Option<f64> {
    a.smooth.push_back(v);
    a.smooth_sum += v;
    if a.smooth.len() > n {
        a.smooth_sum -= a.smooth.pop_front().unwrap_or(0.0);
    }
    (a.smooth.len() >= n).then(|| a.smooth_sum / n as f64)
}

/// Back to settling: the dwell starts again at sample `k`.
pub(super) fn restart_settle(a: &mut Active, k: u64, dwell_n: u64, smooth_n: usize) {
    a.phase = Phase::Settling;
    a.dwell_max.clear();
    a.dwell_min.clear();
    a.diffs.clear();
    a.diff_sum = 0.0;
    a.last_raw = None;
    a.rows.clear();
    a.row_ns.clear();
    a.spoiled = None;
    a.dwell_from = k
        + dwell_n
        + if a.smooth.len() >= smooth_n {
            0
        } else {
            smooth_n as u64
        };
}
