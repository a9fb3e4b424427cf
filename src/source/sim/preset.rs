//! The twin's presets by name ([`PRESETS`], [`SimConfig::preset`]) and the layering of
//! a TOML file over one ([`SimConfig::merge_toml`]: fields the file leaves out keep the
//! preset's values; unknown keys are errors naming the file and the key).

use super::config::*;
use crate::model::{Axis, Role};

/// The preset names.
pub const PRESETS: [&str; 7] = [
    "paper-x",
    "paper-y",
    "paper-resolution-x",
    "bidirectional-x",
    "iso230-x",
    "iso230-y",
    "throughput",
];

/// The input targets of the `iso230-x`/`iso230-y` test cycle, µm of screw travel.
///
/// ISO 230-2 asks for at least 5 target positions over the travel at non-uniform
/// spacing, so that periodic errors (here the screw's, which repeats every 200 µm
/// revolution) are not sampled at the same phase at every target. These 11 targets
/// cover 20–330 µm of input: a nominal interval of 31 µm plus irregular offsets
/// (steps from 27.3 to 34.2 µm), the standard's `P_i = (i − 1)·p + r_i`.
pub const ISO230_TARGETS_UM: [f64; 11] = [
    20.0, 47.3, 81.1, 109.6, 143.8, 171.2, 204.9, 235.3, 266.7, 298.4, 330.0,
];

impl SimConfig {
    /// A preset by name:
    /// - `paper-x`, `paper-y`: 32 targets from 0 to 350 µm of input, one upward sweep;
    /// - `paper-resolution-x`: 21 targets in 0.5 µm steps of input (the resolution test);
    /// - `bidirectional-x`: 8 targets approached up and down over 5 cycles with overrun;
    /// - `iso230-x`, `iso230-y`: the ISO 230-2 test cycle, linear: the 11
    ///   non-uniformly spaced [`ISO230_TARGETS_UM`] up then down, 5 cycles, an overrun
    ///   of 5 µm of input before each reversal;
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
            "iso230-x" | "iso230-y" => {
                c.program.name = name.into();
                if name == "iso230-y" {
                    c.program.axis = Axis::Y;
                }
                c.program.targets_um = ISO230_TARGETS_UM.to_vec();
                c.program.cycles = 5;
                c.program.bidirectional = true;
                c.program.overrun_um = 5.0;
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
