//! The operator and the screw: turns a target program into timed commands and the
//! knob's path, and models the screw's backlash.
//!
//! - Each command starts a move at its log time. The knob follows a minimum-jerk
//!   profile over `min_move_s + |Δ angle| / knob_speed`. When the approach direction
//!   differs from the way the knob must turn, it first overruns past the target by
//!   `overrun_um` and comes back (ISO 230-2).
//! - The operator sets the knob with a reading error (Gaussian, `reading_sd_deg`).
//! - The last `release_fraction` of a move (at most `release_max_um`) happens as a jump
//!   when the knob is released (stick-slip), which rings the stage.
//! - The screw's nut follows the knob through a dead band of `backlash_deg` (a play
//!   operator), so lost motion appears on every reversal.

use super::config::SimConfig;
use crate::model::{Direction, ScrewCommand};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// One smooth stretch of the knob's path, in µm of screw travel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start, s after the session start.
    pub t0: f64,
    /// End, s after the session start.
    pub t1: f64,
    /// Knob position at `t0`.
    pub a0: f64,
    /// Knob position the smooth part reaches at `t1`.
    pub a_smooth: f64,
    /// Knob position from `t1` on (differs from `a_smooth` by the stick-slip jump).
    pub a1: f64,
}

impl Segment {
    /// Knob position at `t` within or after the segment.
    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        if t >= self.t1 {
            return self.a1;
        }
        if t <= self.t0 {
            return self.a0;
        }
        let tau = (t - self.t0) / (self.t1 - self.t0);
        // Minimum jerk: 10τ³ − 15τ⁴ + 6τ⁵.
        let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        self.a0 + (self.a_smooth - self.a0) * s
    }
}

/// One planned command and what the operator actually did.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedCommand {
    /// The message.
    pub command: ScrewCommand,
    /// Move start, s after the session start (the command's log time).
    pub t_start: f64,
    /// End of the move (the knob is released), s.
    pub t_end: f64,
    /// Where the operator actually left the knob, µm of travel.
    pub knob_um: f64,
    /// Size of the final approach, µm of input (scales the repeatability).
    pub move_um: f64,
}

/// The whole program: commands and the knob path.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Commands in time order.
    pub commands: Vec<PlannedCommand>,
    /// Knob path segments in time order.
    pub segments: Vec<Segment>,
    /// End of the acquisition, s.
    pub duration_s: f64,
}

/// The operator at the knob: turns each command into timed knob segments. Holds the
/// state between commands, so a program (all at once) and an interactive session (one
/// posted command at a time) share the same model.
#[derive(Debug, Clone)]
pub struct Operator {
    /// Time at which the next move may start, s after the session start.
    pub t: f64,
    /// Knob position, µm of travel.
    pub knob: f64,
    previous: Option<Direction>,
    next_id: u64,
    um_per_deg: f64,
    o: super::config::OperatorConfig,
    overrun_um: f64,
    axis: crate::model::Axis,
    pitch_um: f64,
}

impl Operator {
    /// An operator at rest at the screw's zero, ready at `lead_s`.
    pub fn new(config: &SimConfig) -> Operator {
        Operator {
            t: config.operator.lead_s,
            knob: 0.0,
            previous: None,
            next_id: 0,
            um_per_deg: config.session.pitch_um / 360.0,
            o: config.operator.clone(),
            overrun_um: config.program.overrun_um,
            axis: config.program.axis,
            pitch_um: config.session.pitch_um,
        }
    }

    /// Plans one command to `target_um` of input, starting no earlier than `not_before`
    /// (s); appends its segments and returns it. `rng` is the operator's stream.
    pub fn command(
        &mut self,
        target_um: f64,
        direction: Direction,
        cycle: u32,
        not_before: f64,
        rng: &mut ChaCha8Rng,
        segments: &mut Vec<Segment>,
    ) -> PlannedCommand {
        let o = &self.o;
        let um_per_deg = self.um_per_deg;
        let err: f64 = rng.sample::<f64, _>(StandardNormal) * o.reading_sd_deg * um_per_deg;
        let aim = target_um + err;
        let sign = match direction {
            Direction::Up => 1.0,
            Direction::Down => -1.0,
        };
        let mut t = self.t.max(not_before);
        let t_start = t;
        let duration =
            |d_um: f64| o.min_move_s + (d_um.abs() / um_per_deg) / o.knob_speed_deg_per_s;
        // Overrun before each reversal, and whenever the knob would otherwise turn
        // against the approach direction to reach the aim.
        let reversal = self.previous.is_some_and(|d| d != direction);
        self.previous = Some(direction);
        let mut knob = self.knob;
        if reversal || (aim - knob) * sign < 0.0 {
            let over = aim - sign * self.overrun_um;
            let d = duration(over - knob);
            segments.push(Segment {
                t0: t,
                t1: t + d,
                a0: knob,
                a_smooth: over,
                a1: over,
            });
            t += d;
            knob = over;
        }
        let delta = aim - knob;
        let release = (delta.abs() * o.release_fraction).min(o.release_max_um) * delta.signum();
        let d = duration(delta);
        segments.push(Segment {
            t0: t,
            t1: t + d,
            a0: knob,
            a_smooth: aim - release,
            a1: aim,
        });
        t += d;
        self.knob = aim;
        self.t = t + o.hold_s;
        let id = self.next_id;
        self.next_id += 1;
        PlannedCommand {
            command: ScrewCommand {
                command_id: id,
                axis: self.axis,
                target_deg: ScrewCommand::deg_for_input_um(target_um, self.pitch_um),
                direction,
                cycle,
            },
            t_start,
            t_end: t,
            knob_um: aim,
            move_um: delta.abs(),
        }
    }
}

/// Builds the plan of `config`'s program (`rng`: the operator's stream).
pub fn plan(config: &SimConfig, rng: &mut ChaCha8Rng) -> Plan {
    let p = &config.program;
    let o = &config.operator;
    let up = p.targets();
    let mut sequence: Vec<(f64, Direction, u32)> = Vec::new();
    for cycle in 0..p.cycles {
        for t in &up {
            sequence.push((*t, Direction::Up, cycle));
        }
        if p.bidirectional {
            for t in up.iter().rev() {
                sequence.push((*t, Direction::Down, cycle));
            }
        }
    }
    let mut operator = Operator::new(config);
    let mut segments = Vec::new();
    let commands: Vec<PlannedCommand> = sequence
        .into_iter()
        .map(|(target_um, direction, cycle)| {
            operator.command(target_um, direction, cycle, 0.0, rng, &mut segments)
        })
        .collect();
    let t = operator.t;
    Plan {
        commands,
        segments,
        duration_s: t - o.hold_s + o.hold_s.max(o.tail_s),
    }
}

/// The screw's dead band: the nut moves only when the knob pushes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backlash {
    half: f64,
    nut: f64,
}

impl Backlash {
    /// A screw with `width_um` of lost motion whose nut rests against the knob's upward
    /// side at `knob_um` (as after an upward approach).
    pub fn new(width_um: f64, knob_um: f64) -> Self {
        let half = width_um / 2.0;
        Backlash {
            half,
            nut: knob_um - half,
        }
    }

    /// Moves the knob to `knob_um`; returns the nut (input) position.
    #[inline]
    pub fn update(&mut self, knob_um: f64) -> f64 {
        if knob_um - self.nut > self.half {
            self.nut = knob_um - self.half;
        } else if self.nut - knob_um > self.half {
            self.nut = knob_um + self.half;
        }
        self.nut
    }

    /// The nut position.
    pub fn nut(&self) -> f64 {
        self.nut
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn backlash_is_lost_motion_on_reversal() {
        let mut b = Backlash::new(2.0, 0.0);
        assert_eq!(b.nut(), -1.0);
        assert_eq!(b.update(5.0), 4.0); // pushed up: lags by half the band
        assert_eq!(b.update(4.0), 4.0); // reversal: nothing moves within the band
        assert_eq!(b.update(3.0), 4.0);
        assert_eq!(b.update(2.0), 3.0); // band taken up, now pushed down
    }

    #[test]
    fn min_jerk_segment_ends_with_the_release_jump() {
        let s = Segment {
            t0: 1.0,
            t1: 2.0,
            a0: 0.0,
            a_smooth: 9.0,
            a1: 10.0,
        };
        assert_eq!(s.at(0.5), 0.0);
        assert!((s.at(1.5) - 4.5).abs() < 1e-12); // symmetric profile: half way at τ = 1/2
        assert!(s.at(1.999_999) < 9.0 + 1e-6);
        assert_eq!(s.at(2.0), 10.0);
    }

    #[test]
    fn bidirectional_plan_overruns_before_reversal() {
        let mut c = SimConfig::preset("bidirectional-x").unwrap();
        c.operator.reading_sd_deg = 0.0;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let p = plan(&c, &mut rng);
        assert_eq!(p.commands.len(), 8 * 2 * 5);
        // The first down command approaches 330 from above: an overrun segment to 335 first.
        let first_down = p
            .commands
            .iter()
            .position(|c| c.command.direction == Direction::Down)
            .unwrap();
        assert_eq!(first_down, 8);
        let seg = p
            .segments
            .iter()
            .find(|s| s.t0 >= p.commands[8].t_start - 1e-12)
            .unwrap();
        assert!((seg.a1 - 335.0).abs() < 1e-9, "{seg:?}");
        // command ids count up from 0 and commands never overlap
        for (i, w) in p.commands.windows(2).enumerate() {
            assert_eq!(w[0].command.command_id, i as u64);
            assert!(w[1].t_start > w[0].t_end);
        }
    }
}
