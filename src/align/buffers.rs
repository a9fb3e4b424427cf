//! The buffers one command's state ([`Active`]) hands to the next.

use super::Active;
use std::collections::VecDeque;

/// The buffers of an [`Active`], handed from one command to the next: at full rate a
/// window and its ring-down are megabytes, and growing them anew for every command
/// cost reallocations, copies and page faults on the aligner's thread.
#[derive(Default)]
pub(super) struct Buffers {
    pub(super) smooth: VecDeque<f64>,
    pub(super) dwell_max: VecDeque<(u64, f64)>,
    pub(super) dwell_min: VecDeque<(u64, f64)>,
    pub(super) diffs: VecDeque<f64>,
    pub(super) rows: Vec<[f64; 4]>,
    pub(super) row_ns: Vec<f64>,
    pub(super) transient: VecDeque<(u64, f64)>,
}

impl Buffers {
    /// New buffers, each sized for its most (`window_n + guard_n` rows).
    pub(super) fn sized(
        smooth_n: usize,
        dwell_n: usize,
        window_n: usize,
        guard_n: usize,
        transient_n: usize,
    ) -> Buffers {
        Buffers {
            smooth: VecDeque::with_capacity(smooth_n + 1),
            diffs: VecDeque::with_capacity(dwell_n + 1),
            rows: Vec::with_capacity(window_n + guard_n + 1),
            row_ns: Vec::with_capacity(window_n + guard_n + 1),
            transient: VecDeque::with_capacity(transient_n + 2 * window_n + 1),
            ..Buffers::default()
        }
    }

    /// The buffers of `a`, emptied (`a` keeps empty ones).
    pub(super) fn take(a: &mut Active) -> Buffers {
        let mut b = Buffers {
            smooth: std::mem::take(&mut a.smooth),
            dwell_max: std::mem::take(&mut a.dwell_max),
            dwell_min: std::mem::take(&mut a.dwell_min),
            diffs: std::mem::take(&mut a.diffs),
            rows: std::mem::take(&mut a.rows),
            row_ns: std::mem::take(&mut a.row_ns),
            transient: std::mem::take(&mut a.transient),
        };
        b.smooth.clear();
        b.dwell_max.clear();
        b.dwell_min.clear();
        b.diffs.clear();
        b.rows.clear();
        b.row_ns.clear();
        b.transient.clear();
        b
    }
}
