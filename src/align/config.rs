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

/// The upper bound of each parameter and the rule it states. The spans bound the
/// aligner's buffers too: at the reader's fastest rate (204.8 kHz) a 10 s window and a
/// 10 s transient keep (10 + 2 × 10) s × 204 800 samples × 16 B = 98 MB at most.
struct Maxima {
    smoothing_s: (f64, &'static str),
    band_um: (f64, &'static str),
    band_noise_factor: (f64, &'static str),
    dwell_s: (f64, &'static str),
    window_s: (f64, &'static str),
    guard_s: (f64, &'static str),
    timeout_s: (f64, &'static str),
    transient_s: (f64, &'static str),
}

const MAX: Maxima = Maxima {
    smoothing_s: (1.0, "must be at most 1 s"),
    band_um: (
        100.0,
        "must be at most 100 µm (the stage's whole output stroke is about 115 µm)",
    ),
    band_noise_factor: (1000.0, "must be at most 1000"),
    dwell_s: (60.0, "must be at most 60 s"),
    window_s: (10.0, "must be at most 10 s"),
    guard_s: (10.0, "must be at most 10 s"),
    timeout_s: (3600.0, "must be at most 3600 s"),
    transient_s: (10.0, "must be at most 10 s"),
};

/// Why a capture configuration cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("capture.{field} = {}: {why}", crate::model::Shown(*.value))]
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
        // The largest values that mean something (MAX): a longer span is a typing error,
        // and it would also ask the aligner for buffers of that many samples.
        for (field, value, (max, why)) in [
            ("smoothing_s", self.smoothing_s, MAX.smoothing_s),
            ("band_um", self.band_um, MAX.band_um),
            (
                "band_noise_factor",
                self.band_noise_factor,
                MAX.band_noise_factor,
            ),
            ("dwell_s", self.dwell_s, MAX.dwell_s),
            ("window_s", self.window_s, MAX.window_s),
            ("guard_s", self.guard_s, MAX.guard_s),
            ("timeout_s", self.timeout_s, MAX.timeout_s),
            ("transient_s", self.transient_s, MAX.transient_s),
        ] {
            if value > max {
                return Err(CaptureConfigError { field, value, why });
            }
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
        // Upper bounds: the bound itself is in, the next number above it out (with the
        // rule's sentence), and an absurd but finite value out (1e300 s once overflowed
        // the aligner's sample counts: a panic in a debug build).
        type Set = fn(&mut CaptureConfig, f64);
        for (field, max, set) in [
            (
                "smoothing_s",
                1.0,
                (|c: &mut CaptureConfig, v| c.smoothing_s = v) as Set,
            ),
            ("band_um", 100.0, |c, v| c.band_um = v),
            ("band_noise_factor", 1000.0, |c, v| c.band_noise_factor = v),
            ("dwell_s", 60.0, |c, v| c.dwell_s = v),
            ("window_s", 10.0, |c, v| c.window_s = v),
            ("guard_s", 10.0, |c, v| c.guard_s = v),
            ("timeout_s", 3600.0, |c, v| c.timeout_s = v),
            ("transient_s", 10.0, |c, v| c.transient_s = v),
        ] {
            assert_eq!(error_of(|c| set(c, max)), None, "{field} = {max}");
            for v in [max * (1.0 + f64::EPSILON), 1e300] {
                let (f, why) = error_of(|c| set(c, v)).unwrap();
                assert_eq!(f, field, "{field} = {v}");
                assert!(why.starts_with("must be at most "), "{field}: {why}");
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
