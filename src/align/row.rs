//! The row loop of the [`Aligner`]: one sample of every channel at a time. A row's
//! values and its first bad sample ([`Aligner::read_row`]), the commands whose time has
//! come ([`Aligner::start_due_commands`]), the active command's settle
//! (`settle::settle_row`) or capture ([`Aligner::capture_row`]), and the gap and
//! over-range notes.

use super::buffers::Buffers;
use super::settle::{self, restart_settle, smooth_push};
use super::{slot, Active, Aligner, BadSample, Fault, Phase, Spoiled, GAP};
use crate::model::{fmt_time_ns, EventCode, Level, ScrewCommand};

impl Aligner {
    /// Row `k` (one sample of every channel): commands whose time has come start,
    /// a bad sample is told, and the active command settles or captures.
    pub(super) fn row(&mut self, k: u64) {
        let (vals, bad) = self.read_row(k);
        let Some(t) = self.clock.host_time(k) else {
            return;
        };
        self.start_due_commands(k, t);
        if let Some(b) = bad {
            self.note_bad(k, t, b);
        }
        let Some(mut a) = self.active.take() else {
            return;
        };
        let raw = vals[a.role_slot];
        if raw.is_finite() {
            a.transient.push_back((k, raw));
            if a.transient.len() > self.transient_n + 2 * self.window_n as usize {
                a.transient.pop_front();
            }
        }
        let keep = match a.phase {
            Phase::Settling => self.settle_row(&mut a, k, t, vals, bad.is_some()),
            Phase::Capturing { start_k, .. } => self.capture_row(&mut a, k, t, start_k, vals, bad),
        };
        if keep {
            self.active = Some(a);
        } else {
            if matches!(a.phase, Phase::Capturing { .. }) {
                a.rows.truncate(self.window_n as usize);
                a.row_ns.truncate(self.window_n as usize);
                self.emit(&mut a);
            }
            self.spare = Some(Buffers::take(&mut a));
        }
    }

    /// Row `k`'s values by role slot (NaN where absent, [`GAP`] where missing) and its
    /// first bad sample, if any.
    fn read_row(&self, k: u64) -> ([f64; 4], Option<BadSample>) {
        let mut vals = [f64::NAN; 4];
        let mut bad = None;
        for (i, c) in self.channels.iter().enumerate() {
            // Every queue holds row `k` (`process` goes no further than the shortest).
            let v = c
                .queue
                .get((k - c.queue_start) as usize)
                .copied()
                .unwrap_or(GAP);
            if v == GAP {
                bad.get_or_insert(BadSample {
                    index: i,
                    fault: Fault::Gap,
                });
            } else if !(c.lo..=c.hi).contains(&v) {
                bad.get_or_insert(BadSample {
                    index: i,
                    fault: Fault::OverRange,
                });
            }
            if let Some(s) = c.slot {
                vals[s] = v;
            }
        }
        (vals, bad)
    }

    /// Starts every pending command whose time `t` has come (at row `k`), closing the
    /// one before it.
    fn start_due_commands(&mut self, k: u64, t: f64) {
        while self
            .pending
            .front()
            .is_some_and(|(tc, _)| (*tc as f64) <= t)
        {
            let Some((tc, cmd)) = self.pending.pop_front() else {
                break;
            };
            if let Some(mut a) = self.active.take() {
                self.close(&mut a, Some(tc), tc);
                self.spare = Some(Buffers::take(&mut a));
            }
            let commanded = cmd.commanded_input_um(self.session.screw.pitch_um);
            let change = commanded - self.prev_commanded_um;
            self.prev_commanded_um = commanded;
            let Some(role_slot) = slot(cmd.axis.role()).filter(|s| self.present[*s]) else {
                continue; // already reported as no_sensor
            };
            self.start_command(k, tc, cmd, role_slot, change);
        }
    }

    /// Makes `cmd` (logged at `tc`, moving the input by `change` µm) the active
    /// command from row `k`, settling its output in `role_slot`.
    fn start_command(&mut self, k: u64, tc: u64, cmd: ScrewCommand, role_slot: usize, change: f64) {
        // A long move must be seen on the input before its end can be a settle.
        let motion = (self.has_input() && change.abs() >= settle::MOTION_CHECK_UM).then_some(
            settle::Motion {
                from: None,
                need: change.abs() * settle::MOTION_FRACTION,
            },
        );
        let b = self.spare.take().unwrap_or_else(|| {
            let guard_n = (self.config.guard_s * self.session.daq.sample_rate_hz).ceil();
            Buffers::sized(
                self.smooth_n,
                self.dwell_n as usize,
                self.window_n as usize,
                guard_n as usize,
                self.transient_n,
            )
        });
        self.active = Some(Box::new(Active {
            motion,
            command: cmd,
            command_ns: tc,
            role_slot,
            phase: Phase::Settling,
            smooth: b.smooth,
            smooth_sum: 0.0,
            dwell_max: b.dwell_max,
            dwell_min: b.dwell_min,
            diffs: b.diffs,
            diff_sum: 0.0,
            last_raw: None,
            dwell_from: k + self.dwell_n + self.smooth_n as u64,
            rows: b.rows,
            row_ns: b.row_ns,
            spoiled: None,
            transient: b.transient,
            band: 0.0,
            cap_max: f64::NEG_INFINITY,
            cap_min: f64::INFINITY,
        }));
        self.gap_reported.iter_mut().for_each(|g| *g = false);
    }

    /// True when the session has an input sensor (role slot 0).
    fn has_input(&self) -> bool {
        self.present[0]
    }

    /// Row `k` of a capture that began at row `start_k`: false once its window is
    /// final (the caller emits it).
    fn capture_row(
        &mut self,
        a: &mut Active,
        k: u64,
        t: f64,
        start_k: u64,
        vals: [f64; 4],
        bad: Option<BadSample>,
    ) -> bool {
        let in_window = ((k - start_k) as usize) < self.window_n as usize;
        if let Some(b) = bad {
            if a.spoiled.is_none() && in_window {
                a.spoiled = Some(Spoiled {
                    channel: self.channels[b.index].channel,
                    k,
                    t,
                    fault: b.fault,
                });
            }
        }
        let v = vals[a.role_slot];
        if in_window && v.is_finite() {
            if let Some(sm) = smooth_push(a, v, self.smooth_n) {
                a.cap_max = a.cap_max.max(sm);
                a.cap_min = a.cap_min.min(sm);
            }
        }
        if a.spoiled.is_none() && a.cap_max - a.cap_min > a.band {
            // Still moving (a slow start or a creeping tail): not settled after all.
            restart_settle(a, k, self.dwell_n, self.smooth_n);
            return true;
        }
        a.rows.push(vals);
        a.row_ns.push(t);
        let n = k - start_k + 1;
        // The window is final once `guard_s` more has passed with no new command.
        // (The guard in samples is worked out only once the window is full.)
        if n < self.window_n
            || n < self.window_n
                + (self.config.guard_s * 1e9 / self.clock.ns_per_sample().max(1.0)).round() as u64
        {
            true
        } else if a.spoiled.is_none() && self.unsteady(&a.rows).is_some() {
            // Another channel stepped inside the window although the output under test
            // stayed in its band (a slow creep passed the dwell, then the stick-slip
            // release moved the input and the other axes while the output's own jump
            // happened to cancel): settle again.
            a.smooth.clear();
            a.smooth_sum = 0.0;
            restart_settle(a, k + 1, self.dwell_n, self.smooth_n);
            true
        } else {
            false
        }
    }

    fn note_bad(&mut self, k: u64, t: f64, bad: BadSample) {
        let ci = bad.index;
        let c = &self.channels[ci];
        let channel = c.channel;
        if bad.fault == Fault::Gap {
            if !self.gap_reported[ci] {
                self.gap_reported[ci] = true;
                let msg = format!(
                    "/daq/ai{channel}: samples missing from sample {k} at {}",
                    fmt_time_ns(t as u64)
                );
                self.event(
                    Level::Warn,
                    EventCode::Gap,
                    msg,
                    self.active.as_ref().map(|a| a.command.command_id),
                    Some(channel),
                    t as u64,
                );
            }
        } else if self.over_reported[ci].is_none_or(|prev| k > prev + 1) {
            let msg = format!(
                "/daq/ai{channel} ({}): reading outside its range [{}, {}] µm at sample {k}, {}",
                c.role,
                c.lo,
                c.hi,
                fmt_time_ns(t as u64)
            );
            self.over_reported[ci] = Some(k);
            self.event(
                Level::Warn,
                EventCode::OverRange,
                msg,
                self.active.as_ref().map(|a| a.command.command_id),
                Some(channel),
                t as u64,
            );
        } else {
            self.over_reported[ci] = Some(k);
        }
    }
}
