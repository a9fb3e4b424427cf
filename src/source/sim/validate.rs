//! The check of a twin configuration, once, at construction ([`SimConfig::validate`]):
//! each refused value is a [`ConfigError`] naming the field, the value and the bound;
//! the physical bounds of the stage and the program are [`super::bounds`]'.

use super::config::*;
use crate::model::Role;

impl SimConfig {
    /// Checks every range once, so the generator can trust the numbers.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn check(
            ok: bool,
            field: &'static str,
            value: f64,
            why: &'static str,
        ) -> Result<(), ConfigError> {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::Invalid {
                    field,
                    value: crate::model::Shown(value).to_string(),
                    why,
                })
            }
        }
        if let Some((field, value, why)) = self.instruments.invalid() {
            return Err(ConfigError::Invalid {
                field,
                value: crate::model::Shown(value).to_string(),
                why,
            });
        }
        // The set-up's names go into the header, and from there onto certificates.
        let names = std::iter::once(("session.stage_id", &self.session.stage_id)).chain(
            self.session
                .sensor_serials
                .values()
                .map(|s| ("session.sensor_serials", s)),
        );
        for (field, v) in names {
            if v.trim().is_empty() || v.chars().count() > 64 || v.chars().any(char::is_control) {
                return Err(ConfigError::Invalid {
                    field,
                    value: format!("{v:?}"),
                    why: "must be 1 to 64 characters, none of them a control character",
                });
            }
        }
        let serials: Vec<&String> = self.session.sensor_serials.values().collect();
        if let Some(s) = serials
            .iter()
            .find(|s| serials.iter().filter(|t| t == s).count() > 1)
        {
            return Err(ConfigError::Invalid {
                field: "session.sensor_serials",
                value: format!("{s:?}"),
                why: "is named for two channels; one sensor measures one channel",
            });
        }
        for role in self.session.sensor_serials.keys() {
            if !self.daq.channels.contains(role) {
                return Err(ConfigError::Invalid {
                    field: "session.sensor_serials",
                    value: role.to_string(),
                    why: "names a role the DAQ's channels (daq.channels) do not have",
                });
            }
        }
        let d = &self.daq;
        let (lo, hi) = super::bounds::SAMPLE_RATE_HZ;
        if !(d.sample_rate_hz.is_finite() && (lo..=hi).contains(&d.sample_rate_hz)) {
            return Err(ConfigError::OutOfBounds {
                field: "daq.sample_rate_hz",
                value: crate::model::Shown(d.sample_rate_hz).to_string(),
                bound: format!("from {lo} to {hi} S/s ({})", super::bounds::SAMPLE_RATE_WHY),
            });
        }
        check(
            d.clock_ppm.abs() <= 1000.0,
            "daq.clock_ppm",
            d.clock_ppm,
            "must be within ±1000 ppm",
        )?;
        check(
            d.latency_ms >= 0.0,
            "daq.latency_ms",
            d.latency_ms,
            "must be ≥ 0",
        )?;
        check(
            d.jitter_ms >= 0.0,
            "daq.jitter_ms",
            d.jitter_ms,
            "must be ≥ 0",
        )?;
        check(
            d.jitter_max_ms >= 0.0,
            "daq.jitter_max_ms",
            d.jitter_max_ms,
            "must be ≥ 0",
        )?;
        check(
            (0.0..1.0).contains(&d.drop_probability),
            "daq.drop_probability",
            d.drop_probability,
            "must be in [0, 1)",
        )?;
        if d.channels.is_empty() || d.channels.len() > 5 {
            return Err(ConfigError::Invalid {
                field: "daq.channels",
                value: format!("{:?}", d.channels),
                why: "the USB-4432 has 1 to 5 inputs",
            });
        }
        for (i, r) in d.channels.iter().enumerate() {
            if *r != Role::Aux && d.channels[..i].contains(r) {
                return Err(ConfigError::Invalid {
                    field: "daq.channels",
                    value: format!("{:?}", d.channels),
                    why: "a role other than aux appears twice",
                });
            }
        }
        let s = &self.sensors;
        check(
            s.um_per_volt > 0.0,
            "sensors.um_per_volt",
            s.um_per_volt,
            "must be > 0",
        )?;
        check(
            s.range_um > 0.0,
            "sensors.range_um",
            s.range_um,
            "must be > 0",
        )?;
        check(
            s.clip_v > 0.0 && s.clip_v < 40.0,
            "sensors.clip_v",
            s.clip_v,
            "must be in (0, 40) V",
        )?;
        check(
            s.noise_um >= 0.0,
            "sensors.noise_um",
            s.noise_um,
            "must be ≥ 0",
        )?;
        check(
            s.drift_sd_um_per_s >= 0.0,
            "sensors.drift_sd_um_per_s",
            s.drift_sd_um_per_s,
            "must be ≥ 0",
        )?;
        check(
            s.offset_um.is_finite(),
            "sensors.offset_um",
            s.offset_um,
            "must be finite",
        )?;
        check(
            s.standoff_input_um.is_finite(),
            "sensors.standoff_input_um",
            s.standoff_input_um,
            "must be finite",
        )?;
        check(
            s.standoff_platform_um.is_finite(),
            "sensors.standoff_platform_um",
            s.standoff_platform_um,
            "must be finite",
        )?;
        let o = &self.operator;
        check(o.lead_s >= 0.0, "operator.lead_s", o.lead_s, "must be ≥ 0")?;
        check(o.tail_s >= 0.0, "operator.tail_s", o.tail_s, "must be ≥ 0")?;
        check(
            o.min_move_s > 0.0,
            "operator.min_move_s",
            o.min_move_s,
            "must be > 0",
        )?;
        check(
            o.knob_speed_deg_per_s > 0.0,
            "operator.knob_speed_deg_per_s",
            o.knob_speed_deg_per_s,
            "must be > 0",
        )?;
        check(o.hold_s > 0.0, "operator.hold_s", o.hold_s, "must be > 0")?;
        check(
            o.reading_sd_deg >= 0.0,
            "operator.reading_sd_deg",
            o.reading_sd_deg,
            "must be ≥ 0",
        )?;
        check(
            o.backlash_deg >= 0.0,
            "operator.backlash_deg",
            o.backlash_deg,
            "must be ≥ 0",
        )?;
        check(
            (0.0..1.0).contains(&o.release_fraction),
            "operator.release_fraction",
            o.release_fraction,
            "must be in [0, 1)",
        )?;
        check(
            o.release_max_um >= 0.0,
            "operator.release_max_um",
            o.release_max_um,
            "must be ≥ 0",
        )?;
        for a in [&self.stage.x, &self.stage.y] {
            check(
                a.ratio.abs() < 10.0,
                "stage.*.ratio",
                a.ratio,
                "must be below 10 in magnitude",
            )?;
            check(
                a.bow_span_um > 0.0,
                "stage.*.bow_span_um",
                a.bow_span_um,
                "must be > 0",
            )?;
            check(
                a.natural_hz > 0.0,
                "stage.*.natural_hz",
                a.natural_hz,
                "must be > 0",
            )?;
            check(
                a.natural_hz < self.daq.sample_rate_hz / 2.0,
                "stage.*.natural_hz",
                a.natural_hz,
                "must be below the Nyquist frequency",
            )?;
            check(
                a.damping > 0.0 && a.damping < 1.0,
                "stage.*.damping",
                a.damping,
                "must be in (0, 1)",
            )?;
            check(
                a.repeat_full_move_um > 0.0,
                "stage.*.repeat_full_move_um",
                a.repeat_full_move_um,
                "must be > 0",
            )?;
            for (f, v) in [
                ("stage.*.repeat_sd_um", a.repeat_sd_um),
                ("stage.*.repeat_other_sd_um", a.repeat_other_sd_um),
                ("stage.*.repeat_z_sd_um", a.repeat_z_sd_um),
            ] {
                check(v >= 0.0, f, v, "must be ≥ 0")?;
            }
        }
        let p = &self.program;
        if p.targets().iter().any(|t| !t.is_finite()) {
            return Err(ConfigError::Invalid {
                field: "program.targets_um",
                value: format!("{:?}", p.targets()),
                why: "must be finite",
            });
        }
        if p.cycles == 0 {
            return Err(ConfigError::Invalid {
                field: "program.cycles",
                value: "0".into(),
                why: "must be ≥ 1",
            });
        }
        check(
            p.overrun_um >= 0.0,
            "program.overrun_um",
            p.overrun_um,
            "must be ≥ 0",
        )?;
        check(
            self.session.pitch_um > 0.0,
            "session.pitch_um",
            self.session.pitch_um,
            "must be > 0",
        )?;
        for o in &d.over_range {
            check(
                o.at_s >= 0.0 && o.duration_s > 0.0,
                "daq.over_range",
                o.at_s,
                "needs at_s ≥ 0 and duration_s > 0",
            )?;
        }
        super::bounds::check_program(self)
    }
}
