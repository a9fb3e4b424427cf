//! How a number from the user is shown back in an error message: as they would type it,
//! short. Rust's `{}` writes an `f64` without an exponent, so `1e300` came back as a
//! 301-digit number; [`Shown`] writes it as `1e300`.

use std::fmt;

/// An `f64` for an error message: plain (`{}`) between 1e-4 and 1e15 in magnitude (and
/// zero), scientific (`{:e}`) outside, `inf`, `-inf` and `NaN` as Rust writes them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shown(pub f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        let a = v.abs();
        if !v.is_finite() || v == 0.0 || (1e-4..1e15).contains(&a) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Shown;

    #[test]
    fn short_at_every_magnitude() {
        for (v, want) in [
            (0.0, "0"),
            (10.5, "10.5"),
            (-0.25, "-0.25"),
            (1e-4, "0.0001"),
            (9.9e-5, "9.9e-5"),
            (1e15, "1e15"),
            (999_999_999_999_999.0, "999999999999999"),
            (1e300, "1e300"),
            (-1e-300, "-1e-300"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
            (f64::NAN, "NaN"),
        ] {
            assert_eq!(Shown(v).to_string(), want, "{v:?}");
        }
    }
}
