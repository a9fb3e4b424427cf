//! The capture parameters (`[capture]` in the config file, and `replay`'s flags) and
//! their validation, once, at construction: [`CaptureConfig::validate`] names the field,
//! the value and the bound it breaks.

use serde::{Deserialize, Serialize};

/// Capture parameters (`[capture]` in the config, and `replay` flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureConfig {
    /// Moving-average window applied to the output before the stability test, s.
    pub smoothing_s: f64,
    /// Stability band: the smoothed output's max − min over the dwell, µm.
    pub band_um: f64,
    /// The band is at least this many times the smoothed output's noise.
    pub band_noise_factor: f64,
    /// Time the smoothed output must stay inside the band, s.
    pub dwell_s: f64,
    /// Capture (averaging) window, s.
    pub window_s: f64,
    /// Shortest acceptable window when the next command cuts it short, s.
    pub min_window_s: f64,
    /// The window ends at least this long before the next command, s.
    pub guard_s: f64,
    /// Give up on a command that has not settled this long after it, s.
    pub timeout_s: f64,
    /// Raw output kept before the settle point for the ring-down fit (dynamics), s.
    pub transient_s: f64,
}

impl Default for CaptureConfig {
    fn default() -> Self {
        CaptureConfig {
            smoothing_s: 0.01,
            band_um: 0.05,
            band_noise_factor: 8.0,
            dwell_s: 0.15,
            window_s: 0.3,
            min_window_s: 0.1,
            guard_s: 0.02,
            timeout_s: 10.0,
            transient_s: 0.4,
        }
    }
}

/// Why a capture configuration cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("capture.{field} = {value}: {why}")]
pub struct CaptureConfigError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// The rule.
    pub why: &'static str,
}

impl CaptureConfig {
    /// Checks the ranges once.
    pub fn validate(&self) -> Result<(), CaptureConfigError> {
        let pos = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(CaptureConfigError {
                    field,
                    value,
                    why: "must be a positive number",
                })
            }
        };
        pos("smoothing_s", self.smoothing_s)?;
        pos("band_um", self.band_um)?;
        pos("dwell_s", self.dwell_s)?;
        pos("window_s", self.window_s)?;
        pos("min_window_s", self.min_window_s)?;
        pos("timeout_s", self.timeout_s)?;
        pos("transient_s", self.transient_s)?;
        if !(self.band_noise_factor.is_finite() && self.band_noise_factor >= 0.0) {
            return Err(CaptureConfigError {
                field: "band_noise_factor",
                value: self.band_noise_factor,
                why: "must be ≥ 0",
            });
        }
        if !(self.guard_s.is_finite() && self.guard_s >= 0.0) {
            return Err(CaptureConfigError {
                field: "guard_s",
                value: self.guard_s,
                why: "must be ≥ 0",
            });
        }
        if self.min_window_s > self.window_s {
            return Err(CaptureConfigError {
                field: "min_window_s",
                value: self.min_window_s,
                why: "must not exceed window_s",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default with one field set by `f`: the field the error names, if any.
    fn error_of(f: impl Fn(&mut CaptureConfig)) -> Option<(&'static str, &'static str)> {
        let mut c = CaptureConfig::default();
        f(&mut c);
        c.validate().err().map(|e| (e.field, e.why))
    }

    #[test]
    fn every_bound_at_and_beyond_its_edge() {
        assert_eq!(error_of(|_| {}), None);
        // Positive: zero is out, the smallest positive number in.
        assert_eq!(
            error_of(|c| c.band_um = 0.0),
            Some(("band_um", "must be a positive number"))
        );
        assert_eq!(error_of(|c| c.band_um = f64::MIN_POSITIVE), None);
        assert_eq!(
            error_of(|c| c.window_s = f64::INFINITY),
            Some(("window_s", "must be a positive number"))
        );
        // ≥ 0: zero is in; a negative number, infinity and NaN are out.
        for (field, set) in [
            (
                "band_noise_factor",
                (|c: &mut CaptureConfig, v| c.band_noise_factor = v) as fn(&mut CaptureConfig, f64),
            ),
            ("guard_s", |c: &mut CaptureConfig, v| c.guard_s = v),
        ] {
            assert_eq!(error_of(|c| set(c, 0.0)), None, "{field} = 0");
            for v in [-1e-9, f64::INFINITY, f64::NAN] {
                assert_eq!(
                    error_of(|c| set(c, v)),
                    Some((field, "must be ≥ 0")),
                    "{field} = {v}"
                );
            }
        }
        // min_window_s may equal window_s, not exceed it.
        assert_eq!(error_of(|c| c.min_window_s = c.window_s), None);
        assert_eq!(
            error_of(|c| c.min_window_s = c.window_s * 1.5),
            Some(("min_window_s", "must not exceed window_s"))
        );
    }
}
