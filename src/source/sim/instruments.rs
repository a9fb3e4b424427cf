//! The twin's instrument errors ([`InstrumentErrors`], `[instruments]` of a twin
//! config): per run, each channel draws a sensitivity error of its ECL202, a bow
//! (nonlinearity), a gain and an offset error of its USB-4432 channel and a
//! sensor-to-motion angle, each uniform over `±` its figure (the budget's rectangular
//! distributions, `deploy/instruments.toml`). OFF by default, so the shipped
//! recordings and the goldens do not change; `stagecal bench coverage` turns it on.
//!
//! A channel's reading of a displacement `d` becomes, with `r = standoff + d·cos θ +
//! drift·t + noise` the reading of a perfect sensor and `m` the mid-range reading
//! (`sensors.offset_um`), `r' = m + (r − m)(1 + ε) + A·u²` with
//! `u = (r − m)/(range/2)`; its volts `((r' − m)/scale)(1 + g) + o`.

use super::stream;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// `[instruments]` of a twin config: the half-widths the errors are drawn from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InstrumentErrors {
    /// Draw and apply the errors (default off).
    pub enabled: bool,
    /// ECL202 sensitivity error, fraction of reading.
    pub sensitivity_tolerance: f64,
    /// Bow amplitude `A` at the range ends, fraction of the full-scale range.
    pub linearity_fs: f64,
    /// USB-4432 gain error, fraction of reading.
    pub gain_accuracy: f64,
    /// USB-4432 offset error, V.
    pub offset_accuracy_v: f64,
    /// Sensor-to-motion angle, degrees.
    pub max_angle_deg: f64,
}

impl InstrumentErrors {
    /// True when off (the twin then draws nothing and changes nothing).
    pub fn is_off(&self) -> bool {
        !self.enabled
    }

    /// The fields out of range, as (field, value, rule).
    pub(super) fn invalid(&self) -> Option<(&'static str, f64, &'static str)> {
        [
            ("instruments.sensitivity_tolerance", self.sensitivity_tolerance, 0.1),
            ("instruments.linearity_fs", self.linearity_fs, 0.05),
            ("instruments.gain_accuracy", self.gain_accuracy, 0.1),
            ("instruments.offset_accuracy_v", self.offset_accuracy_v, 1.0),
            ("instruments.max_angle_deg", self.max_angle_deg, 10.0),
        ]
        .into_iter()
        .find(|(_, v, max)| !(v.is_finite() && (0.0..=*max).contains(v)))
        .map(|(f, v, _)| {
            (
                f,
                v,
                "must be ≥ 0 and at most 0.1 (sensitivity, gain), 0.05 (linearity), 1 V (offset), 10° (angle)",
            )
        })
    }

    /// One draw per channel (from the twin's own stream, so no other draw changes).
    pub(super) fn draw(&self, seed: u64, channels: usize) -> Vec<Drawn> {
        if self.is_off() {
            return vec![Drawn::NONE; channels];
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream::INSTRUMENTS);
        let mut u = |a: f64| a * (2.0 * rng.random::<f64>() - 1.0);
        (0..channels)
            .map(|_| Drawn {
                sensitivity: u(self.sensitivity_tolerance),
                bow_fs: u(self.linearity_fs),
                gain: u(self.gain_accuracy),
                offset_v: u(self.offset_accuracy_v),
                angle_deg: u(self.max_angle_deg),
            })
            .collect()
    }
}

/// The errors one channel drew.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Drawn {
    /// ε, fraction of reading.
    pub sensitivity: f64,
    /// A, fraction of the full-scale range.
    pub bow_fs: f64,
    /// g, fraction of reading.
    pub gain: f64,
    /// o, V.
    pub offset_v: f64,
    /// θ, degrees.
    pub angle_deg: f64,
}

impl Drawn {
    /// No error.
    pub const NONE: Drawn = Drawn {
        sensitivity: 0.0,
        bow_fs: 0.0,
        gain: 0.0,
        offset_v: 0.0,
        angle_deg: 0.0,
    };

    /// `cos θ`.
    pub(super) fn cos(&self) -> f64 {
        self.angle_deg.to_radians().cos()
    }

    /// The channel's volts for a perfect sensor's reading `r` (module docs).
    #[inline]
    pub(super) fn volts(&self, r: f64, mid: f64, range: f64, um_per_volt: f64) -> f64 {
        let d = r - mid;
        let u = d / (range / 2.0);
        let out = d * (1.0 + self.sensitivity) + self.bow_fs * range * u * u;
        out / um_per_volt * (1.0 + self.gain) + self.offset_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_draws_nothing_and_on_stays_inside_the_bounds() {
        let off = InstrumentErrors::default();
        assert!(off.is_off());
        assert_eq!(off.draw(1, 4), vec![Drawn::NONE; 4]);
        let on = InstrumentErrors {
            enabled: true,
            sensitivity_tolerance: 0.005,
            linearity_fs: 0.001,
            gain_accuracy: 0.001,
            offset_accuracy_v: 0.001,
            max_angle_deg: 1.0,
        };
        let d = on.draw(7, 4);
        assert_eq!(d, on.draw(7, 4));
        assert_ne!(d[0], d[1]);
        assert!(d
            .iter()
            .all(|d| d.sensitivity.abs() <= 0.005 && d.angle_deg.abs() <= 1.0));
        // A perfect channel: (r − m)/scale volts.
        assert_eq!(Drawn::NONE.volts(275.0, 250.0, 500.0, 25.0), 1.0);
        // ε = 0.01 on 25 µm: 25.25 µm = 1.01 V; g = 0.01 on top: 1.0201 V.
        let e = Drawn {
            sensitivity: 0.01,
            gain: 0.01,
            ..Drawn::NONE
        };
        assert!((e.volts(275.0, 250.0, 500.0, 25.0) - 1.0201).abs() < 1e-12);
        assert_eq!(on.invalid(), None);
        let bad = InstrumentErrors {
            max_angle_deg: -1.0,
            ..on
        };
        assert_eq!(bad.invalid().unwrap().0, "instruments.max_angle_deg");
    }
}
