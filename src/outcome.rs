//! How a command ended, for the exit status: the policy `main` maps to exit codes
//! (0, 3, 2), here below every room so that a room's summary (the nightly report's)
//! can say which it was without importing the command line. Also the two things every
//! command shares on the way to that status: [`Unusable`], the error of an input no
//! room's own error names (exit 2), and [`say`], the one way a line for the user reaches
//! stderr (plain, or a JSON log event with `--log-format json`).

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

/// An input that cannot be used, where no room's own error type says so (an output
/// path that cannot be created, a listen address that cannot be bound): `main` maps it
/// to exit 2. The message names the subject (`{subject}: {why}`).
#[derive(Debug, thiserror::Error)]
#[error("{subject}: {source}")]
pub struct Unusable {
    /// What cannot be used: a path, an address, a flag and its value.
    pub subject: String,
    /// Why.
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl Unusable {
    /// `subject` cannot be used because of `source`.
    pub fn new(
        subject: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Unusable {
        Unusable {
            subject: subject.into(),
            source: source.into(),
        }
    }
}

static JSON_LOGS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Set by `main` with `--log-format json`: [`warn`] then logs instead of printing, so
/// stderr holds JSON lines only.
pub fn set_json_logs(on: bool) {
    JSON_LOGS.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// A line for the user on stderr (a warning, an error, a notice of the daemon): as it
/// is, or with `--log-format json` as a JSON log event at `level` (through `tracing`,
/// whose subscriber `main` set up in that format).
pub fn say(level: tracing::Level, line: &str) {
    if JSON_LOGS.load(std::sync::atomic::Ordering::Relaxed) {
        match level {
            tracing::Level::ERROR => tracing::error!("{line}"),
            tracing::Level::WARN => tracing::warn!("{line}"),
            _ => tracing::info!("{line}"),
        }
    } else {
        eprintln!("{line}");
    }
}

/// [`say`] at the warning level.
pub fn warn(line: &str) {
    say(tracing::Level::WARN, line);
}
