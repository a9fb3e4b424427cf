//! Physical bounds of the set-up, in one place: what the sensors can measure, how far
//! the stage can be driven, and how long a program may run. Every entry point that takes
//! a target (the twin's `--config`, `acquire`, the daemon's session and command requests)
//! checks it here, before any simulation is planned or any file written, and an error
//! names the field, the value and the bound.
//!
//! The bounds are data of the sensor and stage description ([`SimConfig`]), not
//! constants: a lab with another stand-off or another sensor range gets its own.
//!
//! - **Input**: the input sensor reads `stand-off + input` and measures
//!   `offset ± range/2` (ECL202: 0–500 µm), so the input may go from
//!   `offset − range/2 − standoff_input` to `offset + range/2 − standoff_input`
//!   (−60 to 440 µm with the defaults).
//! - **Output**: the platform sensors read `standoff_platform + ratio × input`; the
//!   input span is narrowed so that the predicted output of the axis under test stays in
//!   the platform sensors' range too (not binding with the defaults: 440 µm × 0.32 is
//!   about 141 µm, within −150 to 350 µm).
//! - **Screw**: an angle is `input / pitch × 360°`, so the same span in degrees
//!   (−108° to 792° for the 200 µm pitch).
//! - **Program**: at most [`MAX_TARGETS`] targets a pass, [`MAX_CYCLES`] cycles, a hold of
//!   [`HOLD_S`], and at most [`MAX_PROGRAM_S`] of simulated time in all.

use super::config::{ConfigError, SimConfig};
use crate::model::{Axis, ScrewCommand};

/// Most input targets in one pass of a program.
pub const MAX_TARGETS: usize = 1000;
/// Most cycles of a program.
pub const MAX_CYCLES: u32 = 100;
/// The operator's hold between the end of a move and the next command, s.
pub const HOLD_S: (f64, f64) = (0.05, 600.0);
/// Longest program, seconds of simulated time (a day).
pub const MAX_PROGRAM_S: f64 = 86_400.0;
/// The twin's nominal sample rate, S/s: up to the USB-4432's 102.4 kS/s, and from 2048
/// S/s, the lowest rate that samples the twin's stage modes (501 and 709 Hz) above
/// Nyquist with a margin. One range for `simulate`, `acquire`, `[daq] sample_rate_hz`
/// and the daemon's `source.sample_rate_hz`.
pub const SAMPLE_RATE_HZ: (f64, f64) = (2048.0, 102_400.0);

/// What [`SAMPLE_RATE_HZ`] is, for the errors that refuse a rate.
pub const SAMPLE_RATE_WHY: &str =
    "the USB-4432 samples at up to 102.4 kS/s; the twin needs more than twice its stage's highest mode, 709 Hz";

/// The span the input may be driven over, µm, and its screw angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lowest input, µm.
    pub input_min_um: f64,
    /// Highest input, µm.
    pub input_max_um: f64,
    /// Screw pitch, µm per turn.
    pub pitch_um: f64,
}

impl Bounds {
    /// The bounds of `config`'s sensors and stage for its program's axis.
    pub fn of(config: &SimConfig) -> Bounds {
        Self::for_axis(config, config.program.axis)
    }

    /// The bounds of `config`'s sensors and stage when `axis` is driven.
    pub fn for_axis(config: &SimConfig, axis: Axis) -> Bounds {
        let s = &config.sensors;
        let (lo, hi) = (
            s.offset_um - s.range_um / 2.0,
            s.offset_um + s.range_um / 2.0,
        );
        let mut input_min_um = lo - s.standoff_input_um;
        let mut input_max_um = hi - s.standoff_input_um;
        // The output of the driven axis must stay in the platform sensors' range too.
        let ratio = config.stage.axis(axis).ratio;
        if ratio.is_finite() && ratio != 0.0 {
            let a = (lo - s.standoff_platform_um) / ratio;
            let b = (hi - s.standoff_platform_um) / ratio;
            input_min_um = input_min_um.max(a.min(b));
            input_max_um = input_max_um.min(a.max(b));
        }
        Bounds {
            input_min_um,
            input_max_um,
            pitch_um: config.session.pitch_um,
        }
    }

    /// Whether an input target is within the span.
    pub fn contains_um(&self, um: f64) -> bool {
        um.is_finite() && um >= self.input_min_um && um <= self.input_max_um
    }

    /// The span in degrees of the screw.
    pub fn deg_span(&self) -> (f64, f64) {
        // The round numbers the API documents (−108°, 792°): see `deg_for_input_um`.
        (
            ScrewCommand::deg_for_input_um(self.input_min_um, self.pitch_um),
            ScrewCommand::deg_for_input_um(self.input_max_um, self.pitch_um),
        )
    }

    /// Checks one screw angle (an interactive command), degrees.
    pub fn check_deg(&self, field: &'static str, deg: f64) -> Result<(), ConfigError> {
        let (lo, hi) = self.deg_span();
        // The span exactly, ends included and nothing beyond: the API documents
        // −108 ..= 792 and a client (or schemathesis) may send 792.0000000000001.
        if deg.is_finite() && deg >= lo && deg <= hi {
            return Ok(());
        }
        Err(ConfigError::OutOfBounds {
            field,
            value: crate::model::Shown(deg).to_string(),
            bound: format!(
                "a screw angle from {} to {}° ({} to {} µm of input: {})",
                fmt(lo),
                fmt(hi),
                fmt(self.input_min_um),
                fmt(self.input_max_um),
                SENSOR_SPAN
            ),
        })
    }

    /// Checks input targets, µm.
    pub fn check_targets(&self, field: &'static str, targets: &[f64]) -> Result<(), ConfigError> {
        if targets.len() > MAX_TARGETS {
            return Err(ConfigError::OutOfBounds {
                field,
                value: format!("{} targets", targets.len()),
                bound: format!("at most {MAX_TARGETS} targets a pass"),
            });
        }
        match targets.iter().position(|t| !self.contains_um(*t)) {
            None => Ok(()),
            Some(i) => Err(ConfigError::OutOfBounds {
                field,
                value: format!("[{i}] = {}", crate::model::Shown(targets[i])),
                bound: format!(
                    "an input from {} to {} µm ({})",
                    fmt(self.input_min_um),
                    fmt(self.input_max_um),
                    SENSOR_SPAN
                ),
            }),
        }
    }
}

const SENSOR_SPAN: &str = "the span the input and platform sensors can measure";

fn fmt(v: f64) -> String {
    // Short and exact for the round numbers the defaults give.
    let r = (v * 1e6).round() / 1e6;
    format!("{r}")
}

/// Checks the size of `config`'s program before it is planned: targets within the
/// sensors' span, their count, the cycles and the hold.
pub fn check_program(config: &SimConfig) -> Result<(), ConfigError> {
    let p = &config.program;
    if p.targets_um.is_empty() && p.sweep.count as usize > MAX_TARGETS {
        return Err(ConfigError::OutOfBounds {
            field: "program.sweep.count",
            value: p.sweep.count.to_string(),
            bound: format!("at most {MAX_TARGETS} targets a pass"),
        });
    }
    let field = if p.targets_um.is_empty() {
        "program.sweep"
    } else {
        "program.targets_um"
    };
    Bounds::of(config).check_targets(field, &p.targets())?;
    if p.cycles > MAX_CYCLES {
        return Err(ConfigError::OutOfBounds {
            field: "program.cycles",
            value: p.cycles.to_string(),
            bound: format!("at most {MAX_CYCLES}"),
        });
    }
    let h = config.operator.hold_s;
    if !(h >= HOLD_S.0 && h <= HOLD_S.1) {
        return Err(ConfigError::OutOfBounds {
            field: "operator.hold_s",
            value: crate::model::Shown(h).to_string(),
            bound: format!("from {} to {} s", HOLD_S.0, HOLD_S.1),
        });
    }
    Ok(())
}

/// Checks a planned program's length (simulated seconds).
pub fn check_duration(duration_s: f64, commands: usize) -> Result<(), ConfigError> {
    if duration_s.is_finite() && duration_s <= MAX_PROGRAM_S {
        return Ok(());
    }
    Err(ConfigError::OutOfBounds {
        field: "program",
        value: if duration_s.is_finite() {
            format!("{commands} commands lasting {:.1} h", duration_s / 3600.0)
        } else {
            format!("{commands} commands lasting without end")
        },
        bound: format!(
            "a program of at most {} h of acquisition (targets × cycles × (move + hold))",
            MAX_PROGRAM_S / 3600.0
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_span_is_the_input_sensors_range_less_its_stand_off() {
        // offset 250 ± 250 µm = 0..500 µm read; stand-off 60 µm: −60..440 µm of input.
        // Output check: (0 − 150)/0.3126 = −479.8, (500 − 150)/0.3126 = 1119.6: wider.
        let b = Bounds::of(&SimConfig::default());
        assert_eq!((b.input_min_um, b.input_max_um), (-60.0, 440.0));
        // 440 µm / 200 µm × 360° = 792°; −60 → −108°.
        assert_eq!(b.deg_span(), (-108.0, 792.0));
        assert!(b.check_deg("target_deg", 792.0).is_ok());
        assert!(b.check_deg("target_deg", -108.0).is_ok());
        // The next float past either end is out (the API's bounds are inclusive, and
        // CI's schemathesis found 792.0000000000001 accepted with a tolerance here).
        for past in [792.0f64.next_up(), (-108.0f64).next_down()] {
            let e = b.check_deg("target_deg", past).unwrap_err().to_string();
            assert!(e.contains("-108 to 792°"), "{past}: {e}");
        }
        let e = b.check_deg("target_deg", 792.01).unwrap_err().to_string();
        assert!(
            e.contains("target_deg = 792.01") && e.contains("-108 to 792°"),
            "{e}"
        );
        assert!(b.check_deg("target_deg", f64::NAN).is_err());
    }

    #[test]
    fn a_steep_stage_narrows_the_span_to_what_the_platform_sensor_reads() {
        // ratio 1: output = input, platform reads 150 + input within 0..500, so the input
        // must be within −150..350; with the input sensor's −60..440: −60..350.
        let mut c = SimConfig::default();
        c.stage.x.ratio = 1.0;
        let b = Bounds::of(&c);
        assert_eq!((b.input_min_um, b.input_max_um), (-60.0, 350.0));
        // A negative ratio flips the output's span: −(0 − 150) = 150 .. −350.
        c.stage.x.ratio = -1.0;
        let b = Bounds::of(&c);
        assert_eq!((b.input_min_um, b.input_max_um), (-60.0, 150.0));
    }

    #[test]
    fn targets_out_of_the_span_are_named_by_index_value_and_bound() {
        let b = Bounds::of(&SimConfig::default());
        assert!(b.check_targets("t", &[-60.0, 0.0, 440.0]).is_ok());
        let e = b
            .check_targets("source.targets_um", &[0.0, 1e9])
            .unwrap_err();
        let e = e.to_string();
        assert!(
            e.contains("source.targets_um = [1] = 1000000000") && e.contains("-60 to 440 µm"),
            "{e}"
        );
        let many = vec![1.0; MAX_TARGETS + 1];
        assert!(b
            .check_targets("t", &many)
            .unwrap_err()
            .to_string()
            .contains("1001 targets"));
    }

    #[test]
    fn a_program_longer_than_a_day_is_refused() {
        assert!(check_duration(MAX_PROGRAM_S, 1).is_ok());
        let e = check_duration(MAX_PROGRAM_S + 1.0, 32)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("32 commands lasting 24.0 h") && e.contains("24 h"),
            "{e}"
        );
        assert!(check_duration(f64::INFINITY, 2).is_err());
        assert!(check_duration(f64::NAN, 2).is_err());
    }

    #[test]
    fn hold_cycles_and_sweep_count_are_bounded() {
        let mut c = SimConfig::default();
        assert!(check_program(&c).is_ok());
        c.operator.hold_s = 3.4e16;
        assert!(check_program(&c)
            .unwrap_err()
            .to_string()
            .contains("operator.hold_s"));
        c.operator.hold_s = 0.04;
        assert!(check_program(&c).is_err());
        c.operator.hold_s = 0.9;
        c.program.cycles = MAX_CYCLES + 1;
        assert!(check_program(&c)
            .unwrap_err()
            .to_string()
            .contains("program.cycles"));
        c.program.cycles = 1;
        c.program.sweep.count = 5000;
        assert!(check_program(&c)
            .unwrap_err()
            .to_string()
            .contains("sweep.count"));
        c.program.sweep.count = 32;
        c.program.sweep.to_um = 500.0;
        assert!(check_program(&c)
            .unwrap_err()
            .to_string()
            .contains("program.sweep"));
    }
}
