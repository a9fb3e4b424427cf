//! The live trace for viewers ([`crate::pipeline::live::LiveEvent::Preview`]): the
//! means of input and x/y/z over short windows of data, paced in wall time, so a
//! browser gets a trace at about `[console] preview_hz` whatever the session's speed,
//! and never the raw blocks.
//!
//! Each read (the blocks of all channels that share their first sample) is split into
//! `round(read duration · hz)` equal windows (at least one); at speed 1 that is `hz`
//! windows a second of data (the default 0.1 s reads at 20 Hz: two windows of 50 ms).
//! A token bucket filled at `hz` a second of wall time (holding two reads' worth, so
//! the transfer's jitter loses nothing) bounds the events: a read that
//! finds fewer tokens than windows is split into as many windows as there are tokens
//! (coarser means over the same data), and a read that finds none gives no event. So
//! at speed 1 the events are `hz` a second of data and of wall time; at speed 20, still
//! `hz` a second of wall time, each the mean of one whole read. Nothing is computed for
//! a read that gives no event.

use crate::model::{Preview, Role, SampleBlock, Session};
use std::time::Instant;

/// One preview: the start of its window (s since the session's start), its length (s)
/// and the means.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// Data time of the window's first sample, s since the session's start.
    pub t_s: f64,
    /// The window's length, s of data.
    pub window_s: f64,
    /// The means, µm.
    pub preview: Preview,
}

struct Read {
    first_sample: u64,
    windows: usize,
    len: usize,
    /// Per channel of the read so far: its role and its window means.
    means: Vec<(Option<Role>, Vec<f64>)>,
}

/// Splits reads into windows and paces them (see the module docs).
pub struct Pacer {
    hz: f64,
    tokens: f64,
    last: Option<Instant>,
    read: Option<Read>,
}

impl Pacer {
    /// A pacer of `hz` events a second of wall time (a non-finite or non-positive rate
    /// is taken as 1).
    pub fn new(hz: f64) -> Pacer {
        let mut p = Pacer {
            hz: 1.0,
            tokens: 0.0,
            last: None,
            read: None,
        };
        p.set_hz(hz);
        p
    }

    /// Changes the rate.
    pub fn set_hz(&mut self, hz: f64) {
        self.hz = if hz.is_finite() && hz > 0.0 { hz } else { 1.0 };
    }

    /// The rate, events a second.
    pub fn hz(&self) -> f64 {
        self.hz
    }

    /// One channel's block; when it completes its read (every channel of the session
    /// arrived with the same first sample), the read's windows.
    pub fn block(&mut self, now: Instant, session: &Session, block: &SampleBlock) -> Vec<Window> {
        let n = block.counts.len();
        let Some(ch) = session.channel(block.channel) else {
            return Vec::new();
        };
        if n == 0 {
            return Vec::new();
        }
        let fs = session.daq.sample_rate_hz;
        if self
            .read
            .as_ref()
            .is_none_or(|r| r.first_sample != block.first_sample || r.len != n)
        {
            // A new read: refill the bucket for the wall time since the last one. It
            // holds two reads' worth, so a read that arrives a little early (the
            // transfer's jitter) takes what a late one left.
            let per_read = (n as f64 / fs * self.hz).round().max(1.0);
            // The first read gets its windows.
            let elapsed = self.last.map_or(per_read / self.hz, |t| {
                now.saturating_duration_since(t).as_secs_f64()
            });
            self.last = Some(now);
            self.tokens = (self.tokens + elapsed * self.hz).min(2.0 * per_read);
            let windows = self.tokens.floor().min(per_read) as usize;
            self.tokens -= windows as f64;
            self.read = Some(Read {
                first_sample: block.first_sample,
                windows,
                len: n,
                means: Vec::new(),
            });
        }
        let Some(read) = self.read.as_mut() else {
            return Vec::new();
        };
        let m = read.windows;
        let means: Vec<f64> = (0..m)
            .map(|w| {
                let (a, b) = (w * n / m, (w + 1) * n / m);
                block.counts[a..b]
                    .iter()
                    .map(|&c| session.scale(ch, c))
                    .sum::<f64>()
                    / (b - a).max(1) as f64
            })
            .collect();
        read.means.push((Some(ch.role), means));
        if read.means.len() < session.channels.len() {
            return Vec::new();
        }
        let Some(read) = self.read.take() else {
            return Vec::new();
        };
        (0..read.windows)
            .map(|w| {
                let (a, b) = (w * n / m, (w + 1) * n / m);
                let mut p = Preview::default();
                for (role, means) in &read.means {
                    let v = means.get(w).copied();
                    match role {
                        Some(Role::Input) => p.input_um = v,
                        Some(Role::X) => p.x_um = v,
                        Some(Role::Y) => p.y_um = v,
                        Some(Role::Z) => p.z_um = v,
                        _ => {}
                    }
                }
                let start = session.nominal_time_ns(read.first_sample + a as u64);
                Window {
                    t_s: start.saturating_sub(session.started_ns) as f64 * 1e-9,
                    window_s: (b - a) as f64 / fs,
                    preview: p,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::sim::{SimConfig, Simulation};
    use std::time::Duration;

    fn session() -> Session {
        let sim = Simulation::new(SimConfig::preset("paper-x").unwrap()).unwrap();
        sim.session().clone()
    }

    /// The blocks of read `k` (0.1 s at 10240 S/s), count `c` everywhere.
    fn read(s: &Session, k: u64, c: i32) -> Vec<SampleBlock> {
        s.channels
            .iter()
            .map(|ch| SampleBlock {
                channel: ch.channel,
                first_sample: k * 1024,
                sample_rate_hz: s.daq.sample_rate_hz,
                counts: vec![c; 1024],
            })
            .collect()
    }

    fn feed(p: &mut Pacer, now: Instant, s: &Session, k: u64, c: i32) -> Vec<Window> {
        let mut out = Vec::new();
        for b in read(s, k, c) {
            out.extend(p.block(now, s, &b));
        }
        out
    }

    #[test]
    fn at_speed_one_a_read_gives_hz_times_its_length_windows() {
        let s = session();
        let t0 = Instant::now();
        for (hz, per_read) in [(10.0, 1), (20.0, 2), (50.0, 5)] {
            let mut p = Pacer::new(hz);
            let mut total = 0;
            for k in 0..50u64 {
                let w = feed(&mut p, t0 + Duration::from_millis(100 * k), &s, k, 1000);
                assert_eq!(w.len(), per_read, "hz {hz} read {k}");
                total += w.len();
                // Consecutive windows, starting at the read's first sample.
                assert!((w[0].t_s - k as f64 * 0.1).abs() < 1e-9);
                for (i, x) in w.iter().enumerate() {
                    assert!((x.window_s - 0.1 / per_read as f64).abs() < 1e-3);
                    assert!((x.t_s - (k as f64 * 0.1 + i as f64 * x.window_s)).abs() < 1e-3);
                }
            }
            assert_eq!(total, 50 * per_read);
        }
    }

    #[test]
    fn faster_than_real_time_the_wall_rate_holds_and_windows_are_whole_reads() {
        let s = session();
        let t0 = Instant::now();
        let mut p = Pacer::new(20.0);
        let mut out = Vec::new();
        // Speed 20: a read every 5 ms of wall time, for 2 s.
        for k in 0..400u64 {
            out.extend(feed(&mut p, t0 + Duration::from_millis(5 * k), &s, k, 1000));
        }
        // 20 a second for 2 s, and the first read's two (it finds a full bucket).
        assert!((40..=44).contains(&out.len()), "{} events", out.len());
        assert!(out[2..].iter().all(|w| (w.window_s - 0.1).abs() < 1e-9));
    }

    #[test]
    fn the_means_are_of_the_window_in_micrometres() {
        let s = session();
        let mut p = Pacer::new(20.0);
        let mut blocks = read(&s, 0, 0);
        for b in &mut blocks {
            // First half 1000 counts, second half 3000.
            for (i, c) in b.counts.iter_mut().enumerate() {
                *c = if i < 512 { 1000 } else { 3000 };
            }
        }
        let mut out = Vec::new();
        for b in &blocks {
            out.extend(p.block(Instant::now(), &s, b));
        }
        assert_eq!(out.len(), 2);
        let ch = s.channels.iter().find(|c| c.role == Role::X).unwrap();
        let x0 = s.scale(ch, 1000);
        let x1 = s.scale(ch, 3000);
        assert!((out[0].preview.x_um.unwrap() - x0).abs() < 1e-9);
        assert!((out[1].preview.x_um.unwrap() - x1).abs() < 1e-9);
        assert!(out[0].preview.input_um.is_some() && out[0].preview.z_um.is_some());
        // A read missing a channel gives nothing; the next read starts afresh.
        let mut p = Pacer::new(20.0);
        let t0 = Instant::now();
        let r = read(&s, 0, 5);
        assert!(p.block(t0, &s, &r[0]).is_empty());
        let later = t0 + Duration::from_millis(100);
        assert_eq!(feed(&mut p, later, &s, 1, 5).len(), 2);
        // And a read at once after it finds the bucket empty: nothing.
        assert_eq!(feed(&mut p, later, &s, 2, 5).len(), 0);
    }
}
