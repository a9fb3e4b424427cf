//! The twin as a live source: a [`Simulation`] paced at a speed times real time, as a
//! device delivers its reads, answering an interactive session's commands between
//! frames.

use super::live::{Control, Ending, LiveSource, Pace, Step};
use super::sim::Simulation;
use crate::model::{Frame, Session};
use std::time::{Duration, Instant};

/// The twin, paced at `speed` times real time. It never loses a sample: it stands for
/// the device, but has no FIFO to overflow, so a machine too slow for the asked pace
/// makes it run as fast as it can, and [`LiveSource::pace`] says how fast
/// that was (the session view's `progress.achieved_speed`, and the log).
pub struct Twin {
    sim: Simulation,
    speed: f64,
    wall0: Option<Instant>,
    pending: Option<Frame>,
    /// Data time of the last frame given out, s since sample 0.
    data_s: f64,
    /// Log time of the last frame given out, ns.
    last_log_time: u64,
}

impl Twin {
    /// The twin `sim` at `speed` (1.0 is real time).
    pub fn new(sim: Simulation, speed: f64) -> Twin {
        Twin {
            sim,
            speed,
            wall0: None,
            pending: None,
            data_s: 0.0,
            last_log_time: 0,
        }
    }
}

impl LiveSource for Twin {
    fn next(&mut self, control: &flume::Receiver<Control>) -> Step {
        let started = self.sim.session().started_ns;
        let wall0 = *self.wall0.get_or_insert_with(Instant::now);
        loop {
            let Some(frame) = self.pending.take().or_else(|| self.sim.next()) else {
                return Step::End {
                    ending: Ending::Finished,
                    reason: None,
                };
            };
            let since = frame.log_time().saturating_sub(started) as f64 * 1e-9 / self.speed;
            let at = wall0 + Duration::from_secs_f64(since);
            // The header goes out before any control is taken: a session stopped at
            // once still leaves a valid recording (not an empty file).
            let control_msg = if matches!(frame, Frame::Session { .. }) {
                Err(flume::RecvTimeoutError::Timeout)
            } else {
                control.recv_deadline(at)
            };
            match control_msg {
                Ok(Control::Stop) | Err(flume::RecvTimeoutError::Disconnected) => {
                    return Step::Stop
                }
                Ok(Control::Command {
                    target_deg,
                    direction,
                    reply,
                }) => {
                    // The move starts after the samples already generated (this frame's).
                    let (_, command) = self.sim.push_command(target_deg, direction);
                    let _ = reply.send(command);
                    self.pending = Some(frame);
                }
                Err(flume::RecvTimeoutError::Timeout) => {
                    self.data_s = self.data_s.max(since * self.speed);
                    self.last_log_time = self.last_log_time.max(frame.log_time());
                    return Step::Frame(frame);
                }
            }
        }
    }

    fn session(&self) -> Option<&Session> {
        Some(self.sim.session())
    }

    fn generated(&self) -> u64 {
        self.sim.generated()
    }

    fn pace(&self) -> Option<Pace> {
        let wall = self.wall0?.elapsed().as_secs_f64();
        // On schedule it is the asked pace by construction; behind it, data over wall.
        Some(Pace {
            asked: self.speed,
            achieved: achieved(self.data_s, wall, self.speed),
        })
    }

    fn not_carried_out(&self) -> usize {
        let last = self.last_log_time;
        self.sim.commands().filter(|(t, _)| *t > last).count()
    }

    fn open_ended(&self) -> bool {
        self.sim.is_interactive()
    }
}

/// The pace achieved after `data_s` of data in `wall_s` of wall time when `speed` was
/// asked: `speed` while the source keeps up (it waits for each frame's time), else
/// `data_s / wall_s`.
pub fn achieved(data_s: f64, wall_s: f64, speed: f64) -> f64 {
    if data_s <= 0.0 || wall_s * speed <= data_s {
        speed
    } else {
        data_s / wall_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pace: the asked one while the twin keeps up (10 s of data in 1 s of wall at
    /// 10x, or in less: it waited), data over wall behind it (10 s in 4 s at 10x is
    /// 2.5x); nothing yet is the asked pace.
    #[test]
    fn achieved_pace_by_hand() {
        assert_eq!(achieved(10.0, 1.0, 10.0), 10.0);
        assert_eq!(achieved(10.0, 0.5, 10.0), 10.0);
        assert_eq!(achieved(10.0, 4.0, 10.0), 2.5);
        assert_eq!(achieved(0.0, 3.0, 10.0), 10.0);
        assert_eq!(achieved(43.0, 86.0, 1000.0), 0.5);
    }
}
