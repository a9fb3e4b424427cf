//! The twin's configuration: every model parameter, with documented defaults, and the
//! presets. A TOML file given with `--config` is layered over the preset (fields it
//! leaves out keep the preset's values).

use crate::model::{Axis, Role};
use serde::{Deserialize, Serialize};

pub use super::instruments::InstrumentErrors;
pub use super::preset::PRESETS;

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
    /// Instrument errors drawn per run (off by default; see `sim::instruments`).
    #[serde(skip_serializing_if = "InstrumentErrors::is_off")]
    pub instruments: InstrumentErrors,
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
    /// Written to `session.operator` when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub operator: Option<String>,
    /// Written to `session.notes` when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
    /// Written to `session.channels[].sensor_serial`, by role (the serials of the
    /// asset register's sensors a lab names its set-up by); none by default.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub sensor_serials: std::collections::BTreeMap<crate::model::Role, String>,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            started_ns: 1_797_123_600_000_000_000,
            stage_id: "FPS-01".into(),
            session_id: String::new(),
            pitch_um: 200.0,
            operator: None,
            notes: None,
            sensor_serials: Default::default(),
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
            instruments: InstrumentErrors::default(),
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
