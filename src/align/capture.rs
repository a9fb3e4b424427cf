//! Point capture (step 3 of the [module docs](super)): resolving a command when the
//! next one starts or the data ends ([`Aligner::close`]: the guard before the next
//! command, the shortest window), the window checks on every channel
//! ([`Aligner::unsteady`]), and the averaging of a clean window into a [`Captured`]
//! point with its ring-down fit ([`Aligner::emit`]); a window that touches a gap or an
//! over-range sample gives an event, never a mean.

use super::{Active, Aligner, Captured, Fault, Output, PendingFit, Phase, Spoiled, ROLE_SLOTS};
use crate::model::{fmt_time_ns, EventCode, Level};

impl Aligner {
    /// Resolves the active command because the next one started at `next_ns`
    /// (`None`: end of data), keeping what fits before it.
    pub(super) fn close(&mut self, a: &mut Active, next_ns: Option<u64>, t: u64) {
        match a.phase {
            Phase::Settling => {
                let why = match next_ns {
                    Some(n) => format!("before the next command at {}", fmt_time_ns(n)),
                    None => "before the end of the data".to_string(),
                };
                let msg = format!(
                    "command {} at {}: the {} output did not settle {why}: no point",
                    a.command.number(),
                    fmt_time_ns(a.command_ns),
                    a.command.axis
                );
                self.event(
                    Level::Warn,
                    EventCode::NotSettled,
                    msg,
                    Some(a.command.command_id),
                    None,
                    t,
                );
            }
            Phase::Capturing { .. } => {
                let limit = match next_ns {
                    Some(n) => n as f64 - self.config.guard_s * 1e9,
                    None => f64::INFINITY,
                };
                let keep = a
                    .row_ns
                    .partition_point(|x| *x <= limit)
                    .min(self.window_n as usize);
                a.rows.truncate(keep);
                a.row_ns.truncate(keep);
                let unsteady = if a.spoiled.is_none() && keep as u64 >= self.min_window_n {
                    self.unsteady(&a.rows)
                } else {
                    None
                };
                if let Some((s, span, band)) = unsteady {
                    let msg = format!(
                        "command {} at {}: the {} reading moved by {span:.3} µm within the capture window from {} (band {band:.3} µm) before {}: no point",
                        a.command.number(),
                        fmt_time_ns(a.command_ns),
                        ROLE_SLOTS[s],
                        fmt_time_ns(a.row_ns.first().copied().unwrap_or(0.0) as u64),
                        if next_ns.is_some() { "the next command" } else { "the end of the data" },
                    );
                    self.event(
                        Level::Warn,
                        EventCode::NotSettled,
                        msg,
                        Some(a.command.command_id),
                        None,
                        t,
                    );
                } else if (keep as u64) < self.min_window_n {
                    let msg = format!(
                        "command {} at {}: only {:.3} s of stable data before {}: no point (capture.min_window_s = {})",
                        a.command.number(),
                        fmt_time_ns(a.command_ns),
                        keep as f64 / self.session.daq.sample_rate_hz,
                        if next_ns.is_some() { "the next command" } else { "the end of the data" },
                        self.config.min_window_s
                    );
                    self.event(
                        Level::Warn,
                        EventCode::WindowShort,
                        msg,
                        Some(a.command.command_id),
                        None,
                        t,
                    );
                } else {
                    self.emit(a);
                }
            }
        }
    }

    /// The first role whose reading is not steady over the capture window `rows` (at
    /// most `window_s`): the means of consecutive `smoothing_s` chunks span more than
    /// that role's band (`band_um`, or `band_noise_factor` times the chunk mean's noise,
    /// estimated as for the dwell from the RMS of first differences). Settle detection
    /// watches only the output under test; this keeps a window from averaging across a
    /// step of any other channel. Returns (role slot, span, band).
    pub(super) fn unsteady(&self, rows: &[[f64; 4]]) -> Option<(usize, f64, f64)> {
        let rows = &rows[..rows.len().min(self.window_n as usize)];
        let m = self.smooth_n.max(1);
        if rows.len() / m < 2 {
            return None;
        }
        (0..4).filter(|s| self.present[*s]).find_map(|s| {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for c in rows.chunks_exact(m) {
                let mean = c.iter().map(|r| r[s]).sum::<f64>() / m as f64;
                lo = lo.min(mean);
                hi = hi.max(mean);
            }
            let d2: f64 = rows.windows(2).map(|w| (w[1][s] - w[0][s]).powi(2)).sum();
            let sigma = (d2 / (2.0 * (rows.len() - 1) as f64)).sqrt();
            let band = self
                .config
                .band_um
                .max(self.config.band_noise_factor * sigma / (m as f64).sqrt());
            (hi - lo > band).then_some((s, hi - lo, band))
        })
    }

    pub(super) fn emit(&mut self, a: &mut Active) {
        let Phase::Capturing { start_k, start_ns } = a.phase else {
            return;
        };
        let n = a.rows.len();
        if let Some(Spoiled {
            channel,
            k,
            t,
            fault,
        }) = a.spoiled
        {
            let is_gap = fault == Fault::Gap;
            let what = if is_gap {
                "a gap (missing samples)"
            } else {
                "an over-range sample"
            };
            let msg = format!(
                "command {} at {}: the capture window from {} touches {what} on /daq/ai{channel} at sample {k}, {}: no point",
                a.command.number(),
                fmt_time_ns(a.command_ns),
                fmt_time_ns(start_ns as u64),
                fmt_time_ns(t as u64)
            );
            let code = if is_gap {
                EventCode::Gap
            } else {
                EventCode::OverRange
            };
            self.event(
                Level::Warn,
                code,
                msg,
                Some(a.command.command_id),
                Some(channel),
                t as u64,
            );
            return;
        }
        let mut mean = [None; 4];
        let mut sd = [None; 4];
        for s in 0..4 {
            if !self.present[s] {
                continue;
            }
            // Two-pass mean and SD over the window (exact, independent of block splits).
            let m = a.rows.iter().map(|r| r[s]).sum::<f64>() / n as f64;
            let ss = a.rows.iter().map(|r| (r[s] - m) * (r[s] - m)).sum::<f64>();
            mean[s] = Some(m);
            sd[s] = if n > 1 {
                Some((ss / (n - 1) as f64).sqrt())
            } else {
                None
            };
        }
        let window_start_ns = a.row_ns.first().copied().unwrap_or(start_ns);
        let settled = mean[a.role_slot].unwrap_or(0.0);
        // The `transient_s` of raw output that ends where the window starts.
        let mut samples: Vec<f64> = a
            .transient
            .iter()
            .filter(|(k, _)| *k < start_k)
            .map(|(_, v)| *v)
            .collect();
        samples.drain(..samples.len().saturating_sub(self.transient_n));
        let pending = PendingFit {
            samples,
            sample_rate_hz: self.session.daq.sample_rate_hz,
            settled_um: settled,
        };
        let (ringdown, pending_fit) = if self.defer_fits {
            (None, Some(pending))
        } else {
            (pending.fit(), None)
        };
        self.out.push(Output::Point(Captured {
            settle_s: ((window_start_ns - a.command_ns as f64) * 1e-9).max(0.0),
            command: a.command.clone(),
            command_ns: a.command_ns,
            window_start_ns: window_start_ns.max(0.0) as u64,
            first_sample: start_k,
            samples: n as u64,
            mean,
            sd,
            ringdown,
            pending_fit,
        }));
    }
}
