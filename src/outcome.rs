//! How a command ended, for the exit status: the policy `main` maps to exit codes
//! (0, 3, 2), here below every room so that a room's summary (the nightly report's)
//! can say which it was without importing the command line.

/// How a command ended, for the exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Everything worked (exit 0).
    Ok,
    /// The result was produced, with warnings (exit 3).
    Warnings,
    /// The input could not be used (exit 2).
    Unusable,
}
