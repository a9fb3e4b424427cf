//! The twin's configuration: every model parameter, with documented defaults, and the
//! presets. A TOML file given with `--config` is layered over the preset (fields it
//! leaves out keep the preset's values).

use crate::model::{Axis, Role};
use serde::{Deserialize, Serialize};

/// Everything the twin needs to produce one recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed of every random stream (reading errors, repeatability, noise, jitter, drops).
    pub seed: u64,
    /// Session header facts.
    pub session: SessionConfig,
    /// The target program the operator follows.
    pub program: ProgramConfig,
    /// The operator turning the knob and the screw it turns.
    pub operator: OperatorConfig,
    /// Stage statics and dynamics, per axis.
    pub stage: StageConfig,
    /// The ECL202 eddy-current sensors.
    pub sensors: SensorConfig,
    /// The NI USB-4432 acquisition device.
    pub daq: DaqConfig,
}

/// Session header facts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionConfig {
    /// Host time of sample 0, ns since the Unix epoch. Default 2026-12-13T01:00:00Z, so
    /// that a recording made twice with the same seed is the same message for message.
    pub started_ns: u64,
    /// Stage identifier written to `session.stage.id`.
    pub stage_id: String,
    /// Session id; empty means `<start time>-<program name>`.
    pub session_id: String,
    /// Screw pitch, µm per revolution (the paper's S-867 screws: 200 µm).
    pub pitch_um: f64,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            started_ns: 1_797_123_600_000_000_000,
            stage_id: "FPS-01".into(),
            session_id: String::new(),
            pitch_um: 200.0,
        }
    }
}

/// A target program: absolute input targets, swept up (and down) over cycles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProgramConfig {
    /// Program name written to `session.program.name`.
    pub name: String,
    /// The axis whose screw turns.
    pub axis: Axis,
    /// Input targets, µm of screw travel from the session's zero, in upward order.
    /// Empty means `sweep`.
    pub targets_um: Vec<f64>,
    /// An evenly spaced sweep, used when `targets_um` is empty.
    pub sweep: Sweep,
    /// Passes over the targets.
    pub cycles: u32,
    /// Each cycle goes up then comes back down (ISO 230-2 bidirectional).
    pub bidirectional: bool,
    /// Overrun past the end target before each reversal, µm of input (ISO 230-2).
    pub overrun_um: f64,
}

/// An evenly spaced sweep of input targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sweep {
    /// First target, µm of input.
    pub from_um: f64,
    /// Last target, µm of input.
    pub to_um: f64,
    /// Number of targets (≥ 1).
    pub count: u32,
}

impl Default for Sweep {
    fn default() -> Self {
        Sweep {
            from_um: 0.0,
            to_um: 350.0,
            count: 32,
        }
    }
}

impl Default for ProgramConfig {
    fn default() -> Self {
        ProgramConfig {
            name: "paper-x".into(),
            axis: Axis::X,
            targets_um: Vec::new(),
            sweep: Sweep::default(),
            cycles: 1,
            bidirectional: false,
            overrun_um: 5.0,
        }
    }
}

impl ProgramConfig {
    /// The targets of one upward pass, µm of input.
    pub fn targets(&self) -> Vec<f64> {
        if !self.targets_um.is_empty() {
            return self.targets_um.clone();
        }
        let n = self.sweep.count.max(1);
        if n == 1 {
            return vec![self.sweep.from_um];
        }
        (0..n)
            .map(|i| {
                self.sweep.from_um
                    + (self.sweep.to_um - self.sweep.from_um) * i as f64 / (n - 1) as f64
            })
            .collect()
    }
}

/// The operator and the screw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorConfig {
    /// Time from session start to the first command, s.
    pub lead_s: f64,
    /// Time after the last move before the acquisition stops, s.
    pub tail_s: f64,
    /// Shortest move, s (a nudge of the knob).
    pub min_move_s: f64,
    /// Knob speed during a move, degrees per second (added to `min_move_s`).
    pub knob_speed_deg_per_s: f64,
    /// Time from the end of a move to the next command, s.
    pub hold_s: f64,
    /// SD of the operator's reading error on the knob, degrees (0.5°–1° class knobs:
    /// 0.25° SD puts 95 % of settings within ±0.5°).
    pub reading_sd_deg: f64,
    /// Backlash of the screw (lost motion on reversal), degrees of knob.
    pub backlash_deg: f64,
    /// Stick-slip at the end of a move: this fraction of the move happens as a jump
    /// when the knob is released, which excites the stage's resonance (ring-down).
    pub release_fraction: f64,
    /// Largest stick-slip jump, µm of input.
    pub release_max_um: f64,
}

impl Default for OperatorConfig {
    fn default() -> Self {
        OperatorConfig {
            lead_s: 0.5,
            tail_s: 0.5,
            min_move_s: 0.1,
            knob_speed_deg_per_s: 60.0,
            hold_s: 0.9,
            reading_sd_deg: 0.25,
            backlash_deg: 1.5,
            release_fraction: 0.1,
            release_max_um: 1.5,
        }
    }
}

/// Statics and dynamics of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AxisModel {
    /// Reduction ratio: output µm per input µm.
    pub ratio: f64,
    /// Smooth nonlinearity: a parabolic bow of this height (µm of output) over
    /// `bow_span_um` of input, zero at both ends.
    pub bow_um: f64,
    /// Input span of the bow, µm.
    pub bow_span_um: f64,
    /// Cross-coupling into the other in-plane axis, output µm per input µm.
    pub coupling_other: f64,
    /// Cross-coupling into z, output µm per input µm.
    pub coupling_z: f64,
    /// Point-to-point repeatability (SD, µm) of this axis's output and, below, of the
    /// other axis and z, for a full-size move (≥ `repeat_full_move_um`); smaller moves
    /// scale it down in proportion (fine steps land closer to where they started).
    pub repeat_sd_um: f64,
    /// Repeatability of the other in-plane axis, µm.
    pub repeat_other_sd_um: f64,
    /// Repeatability of z, µm.
    pub repeat_z_sd_um: f64,
    /// Move size at which the repeatability reaches its full SD, µm of input.
    pub repeat_full_move_um: f64,
    /// Natural frequency of the axis's dominant mode, Hz.
    pub natural_hz: f64,
    /// Damping ratio of that mode.
    pub damping: f64,
}

impl AxisModel {
    /// Defaults for the x axis (tuned to the paper's Table 1 magnitudes).
    pub fn paper_x() -> Self {
        AxisModel {
            ratio: 0.3126,
            bow_um: 0.25,
            bow_span_um: 350.0,
            coupling_other: 0.0012,
            coupling_z: 0.0019,
            repeat_sd_um: 0.33,
            repeat_other_sd_um: 0.24,
            repeat_z_sd_um: 0.36,
            repeat_full_move_um: 5.0,
            natural_hz: 501.0,
            damping: 0.03,
        }
    }
    /// Defaults for the y axis (tuned to the paper's Table 2 magnitudes).
    pub fn paper_y() -> Self {
        AxisModel {
            ratio: 0.3206,
            bow_um: 0.2,
            bow_span_um: 350.0,
            coupling_other: 0.0010,
            coupling_z: 0.0014,
            repeat_sd_um: 0.24,
            repeat_other_sd_um: 0.28,
            repeat_z_sd_um: 0.24,
            repeat_full_move_um: 5.0,
            natural_hz: 709.0,
            damping: 0.03,
        }
    }
}

impl Default for AxisModel {
    fn default() -> Self {
        AxisModel::paper_x()
    }
}

/// The stage: one model per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StageConfig {
    /// x axis (screw 1).
    pub x: AxisModel,
    /// y axis (screw 2).
    pub y: AxisModel,
}

impl Default for StageConfig {
    fn default() -> Self {
        StageConfig {
            x: AxisModel::paper_x(),
            y: AxisModel::paper_y(),
        }
    }
}

impl StageConfig {
    /// The model of `axis`.
    pub fn axis(&self, axis: Axis) -> &AxisModel {
        match axis {
            Axis::X => &self.x,
            Axis::Y => &self.y,
        }
    }
}

/// The ECL202 sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Sensitivity, µm per volt (ECL202: ±10 V over 500 µm, 25 µm/V).
    pub um_per_volt: f64,
    /// Reading at 0 V, µm (mid-range).
    pub offset_um: f64,
    /// Measuring range, µm.
    pub range_um: f64,
    /// The sensor's output saturates at ±this many volts (slightly past the range ends,
    /// so a clipped reading is over range).
    pub clip_v: f64,
    /// White noise SD per sample, µm (30 nm resolution at the sensor bandwidth).
    pub noise_um: f64,
    /// SD of each sensor's slow offset drift rate, µm per second (drawn per sensor).
    pub drift_sd_um_per_s: f64,
    /// Reading of the input sensor at zero input, µm (its stand-off).
    pub standoff_input_um: f64,
    /// Reading of the platform sensors at zero displacement, µm.
    pub standoff_platform_um: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            um_per_volt: 25.0,
            offset_um: 250.0,
            range_um: 500.0,
            clip_v: 10.5,
            noise_um: 0.03,
            drift_sd_um_per_s: 0.0005,
            standoff_input_um: 60.0,
            standoff_platform_um: 150.0,
        }
    }
}

/// An injected over-range burst on one sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverRange {
    /// The sensor.
    pub role: Role,
    /// Start, s after the session start.
    pub at_s: f64,
    /// Length, s.
    pub duration_s: f64,
}

/// The NI USB-4432.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaqConfig {
    /// Nominal sample rate per channel, Hz (1 kS/s … 102.4 kS/s).
    pub sample_rate_hz: f64,
    /// Sensor roles on ai0, ai1, … in order.
    pub channels: Vec<Role>,
    /// Samples per block (one USB read); 0 means a tenth of a second.
    pub block_size: u32,
    /// Device clock error, ppm (positive: the device runs fast).
    pub clock_ppm: f64,
    /// Fixed transfer latency of a block, ms.
    pub latency_ms: f64,
    /// Mean of the exponential arrival jitter added to the latency, ms.
    pub jitter_ms: f64,
    /// Cap on one block's jitter, ms.
    pub jitter_max_ms: f64,
    /// Reads lost to buffer overwrite, by block index (all channels of the read).
    pub drop_blocks: Vec<u64>,
    /// Probability that any read is lost.
    pub drop_probability: f64,
    /// Injected over-range bursts.
    pub over_range: Vec<OverRange>,
}

/// Volts per ADC code of the USB-4432: 80 V over 2^24 codes.
pub const VOLTS_PER_COUNT: f64 = 80.0 / 16_777_216.0;

impl Default for DaqConfig {
    fn default() -> Self {
        DaqConfig {
            sample_rate_hz: 10_240.0,
            channels: vec![Role::Input, Role::X, Role::Y, Role::Z],
            block_size: 0,
            clock_ppm: 25.0,
            latency_ms: 2.0,
            jitter_ms: 3.0,
            jitter_max_ms: 40.0,
            drop_blocks: Vec::new(),
            drop_probability: 0.0,
            over_range: Vec::new(),
        }
    }
}

impl DaqConfig {
    /// Samples per block after applying the default.
    pub fn block_len(&self) -> u32 {
        if self.block_size == 0 {
            ((self.sample_rate_hz / 10.0).round() as u32).max(1)
        } else {
            self.block_size
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            session: SessionConfig::default(),
            program: ProgramConfig::default(),
            operator: OperatorConfig::default(),
            stage: StageConfig::default(),
            sensors: SensorConfig::default(),
            daq: DaqConfig::default(),
        }
    }
}

/// Why a configuration cannot run.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A value is out of its range.
    #[error("sim config: {field} = {value}: {why}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// Its value, printed.
        value: String,
        /// The rule.
        why: &'static str,
    },
    /// A value is outside the set-up's physical bounds (see `bounds`).
    #[error("{field} = {value}: must be {bound}")]
    OutOfBounds {
        /// The field.
        field: &'static str,
        /// Its value, printed.
        value: String,
        /// The bound, in words.
        bound: String,
    },
    /// An unknown preset name.
    #[error("unknown preset {name:?}; presets: {}", PRESETS.join(", "))]
    UnknownPreset {
        /// The name given.
        name: String,
    },
    /// The TOML could not be parsed.
    #[error("sim config {path}: {source}")]
    Toml {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: toml::de::Error,
    },
    /// The file could not be read.
    #[error("sim config {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// The preset names.
pub const PRESETS: [&str; 5] = [
    "paper-x",
    "paper-y",
    "paper-resolution-x",
    "bidirectional-x",
    "throughput",
];

impl SimConfig {
    /// A preset by name:
    /// - `paper-x`, `paper-y`: 32 targets from 0 to 350 µm of input, one upward sweep;
    /// - `paper-resolution-x`: 21 targets in 0.5 µm steps of input (the resolution test);
    /// - `bidirectional-x`: 8 targets approached up and down over 5 cycles with overrun;
    /// - `throughput`: paper-x at 102.4 kS/s with 5 channels (benchmarks).
    pub fn preset(name: &str) -> Result<SimConfig, ConfigError> {
        let mut c = SimConfig::default();
        match name {
            "paper-x" => {}
            "paper-y" => {
                c.program.name = "paper-y".into();
                c.program.axis = Axis::Y;
            }
            "paper-resolution-x" => {
                c.program.name = "paper-resolution-x".into();
                c.program.sweep = Sweep {
                    from_um: 100.0,
                    to_um: 110.0,
                    count: 21,
                };
            }
            "bidirectional-x" => {
                c.program.name = "bidirectional-x".into();
                c.program.sweep = Sweep {
                    from_um: 20.0,
                    to_um: 330.0,
                    count: 8,
                };
                c.program.cycles = 5;
                c.program.bidirectional = true;
            }
            "throughput" => {
                c.program.name = "throughput".into();
                c.daq.sample_rate_hz = 102_400.0;
                c.daq.channels = vec![Role::Input, Role::X, Role::Y, Role::Z, Role::Aux];
            }
            other => {
                return Err(ConfigError::UnknownPreset {
                    name: other.to_string(),
                })
            }
        }
        Ok(c)
    }

    /// Layers a TOML document over this configuration (fields it names replace ours).
    pub fn merge_toml(&self, path: &str, text: &str) -> Result<SimConfig, ConfigError> {
        let toml_err = |source| ConfigError::Toml {
            path: path.to_string(),
            source,
        };
        let base = toml::Value::try_from(self).map_err(|e| ConfigError::Invalid {
            field: "(config)",
            value: e.to_string(),
            why: "cannot be represented as TOML",
        })?;
        let over: toml::Value = toml::from_str(text).map_err(toml_err)?;
        let merged = merge(base, over);
        merged.try_into().map_err(toml_err)
    }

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
                    value: value.to_string(),
                    why,
                })
            }
        }
        let d = &self.daq;
        check(
            (1000.0..=102_400.0).contains(&d.sample_rate_hz),
            "daq.sample_rate_hz",
            d.sample_rate_hz,
            "the USB-4432 samples at 1 kS/s to 102.4 kS/s",
        )?;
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

fn merge(base: toml::Value, over: toml::Value) -> toml::Value {
    match (base, over) {
        (toml::Value::Table(mut b), toml::Value::Table(o)) => {
            for (k, v) in o {
                let merged = match b.remove(&k) {
                    Some(bv) => merge(bv, v),
                    None => v,
                };
                b.insert(k, merged);
            }
            toml::Value::Table(b)
        }
        (_, o) => o,
    }
}
