//! How a command ended, for the exit status: the policy `main` maps to exit codes
//! (0, 3, 2), here below every room so that a room's summary (the nightly report's)
//! can say which it was without importing the command line. Also what every command
//! shares on the way to that status: [`Unusable`], the error of an input no room's own
//! error names (exit 2); [`say`], the one way a line for the user reaches stderr
//! (plain, or a JSON log event with `--log-format json`); [`out`] (and the [`out!`] and
//! [`outln!`] macros), the one way a command's output reaches stdout, whose failure is
//! a [`StdoutError`]; and the watch on SIGHUP, SIGINT and SIGTERM of the commands that
//! stop cleanly on them ([`watch_signals`], [`interrupted`], [`Interrupted`]).
//!
//! Why one writer for stdout: `println!` panics when stdout cannot be written (a
//! closed pipe, a full disk), which is exit 101 and a backtrace. Through [`out`] a
//! failed write is an error the command returns, and `main` ends quietly as killed by
//! SIGPIPE for a closed pipe (what `| head` expects) or with exit 1 and one sentence
//! for any other failure. The crate denies `clippy::print_stdout` so that no command
//! prints past it.

/// How a command ended, for the exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Everything worked (exit 0).
    Ok,
    /// The result was produced, with warnings (exit 3).
    Warnings,
    /// The input could not be used (exit 2).
    Unusable,
    /// A check found what it checks not to hold: `stagecal verify` (exit 4).
    Mismatch,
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
        // Stderr is where a failure would be told: one that cannot be written has no
        // one to tell (and must not panic the command).
        use std::io::Write;
        let _ = writeln!(std::io::stderr().lock(), "{}", for_people(line));
    }
}

/// An error and its causes on one line, `outer: cause: root`, each cause once: the
/// errors of the crate name their cause in their own message (`{path}: {source}`) and
/// also return it as their `source()`, so anyhow's `{:#}` would print it twice. A
/// cause whose text the line already holds is left out. Every error a user reads (the
/// command's last line, a log event, an API answer) is written so.
pub fn sentence(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = String::new();
    let mut cur = Some(e);
    while let Some(cause) = cur {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
        cur = cause.source();
    }
    line
}

/// [`say`] at the warning level.
pub fn warn(line: &str) {
    say(tracing::Level::WARN, line);
}

/// Stdout could not be written: a closed pipe ([`StdoutError::closed_pipe`]) or any
/// other failure (a full disk, a revoked terminal).
#[derive(Debug, thiserror::Error)]
#[error("writing to stdout: {source}")]
pub struct StdoutError {
    /// The write's error.
    #[source]
    pub source: std::io::Error,
}

impl StdoutError {
    /// True when the reader went away (EPIPE): the user's `| head` has what it wanted.
    pub fn closed_pipe(&self) -> bool {
        self.source.kind() == std::io::ErrorKind::BrokenPipe
    }
}

/// The first failure of stdout, kept for `main` ([`stdout_failure`]): a command that
/// goes on after it (the daemon, which keeps serving) is still reported. Once stdout
/// failed, nothing more is written to it, so no output resumes after a gap.
static STDOUT_FAILED: std::sync::OnceLock<(std::io::ErrorKind, Option<i32>, String)> =
    std::sync::OnceLock::new();

fn stdout_error() -> Option<StdoutError> {
    STDOUT_FAILED.get().map(|(kind, os, text)| StdoutError {
        source: match os {
            Some(code) => std::io::Error::from_raw_os_error(*code),
            None => std::io::Error::new(*kind, text.clone()),
        },
    })
}

/// Set when an output of the command is its own stdout (`--out /dev/stdout`): stdout
/// carries that output's bytes, and the command's lines go to stderr.
static STDOUT_TAKEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// From now on [`out`] writes to stderr: stdout is an output's (see
/// `datadir::outputs::Plan::check`), and a line among its bytes would corrupt it.
pub fn stdout_taken() {
    STDOUT_TAKEN.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Writes `args` to stdout and flushes it, so that a failure is seen at the write that
/// failed (and not lost at the exit's flush). The one writer of the commands' output:
/// use it through [`out!`] and [`outln!`]. Once [`stdout_taken`], to stderr instead.
pub fn out(args: std::fmt::Arguments<'_>) -> Result<(), StdoutError> {
    use std::io::Write;
    if STDOUT_TAKEN.load(std::sync::atomic::Ordering::SeqCst) {
        // With JSON logs, stderr holds JSON lines only: the line is an event there.
        if JSON_LOGS.load(std::sync::atomic::Ordering::Relaxed) {
            let text = args.to_string();
            for line in text.lines().filter(|l| !l.is_empty()) {
                say(tracing::Level::INFO, line);
            }
        } else {
            let mut stderr = std::io::stderr().lock();
            let _ = stderr.write_fmt(args).and_then(|()| stderr.flush());
        }
        return Ok(());
    }
    if let Some(e) = stdout_error() {
        return Err(e);
    }
    // The one sanctioned use: every other output goes through here.
    #[allow(clippy::disallowed_methods)]
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_fmt(args)
        .and_then(|()| stdout.flush())
        .map_err(|source| {
            let _ = STDOUT_FAILED.set((source.kind(), source.raw_os_error(), source.to_string()));
            StdoutError { source }
        })
}

/// The first failure of stdout, if any: for `main`, at the end, after flushing stdout.
pub fn stdout_failure() -> Option<StdoutError> {
    if STDOUT_FAILED.get().is_none() {
        // Whatever a library wrote past [`out`] is flushed here, where a failure is seen.
        let _ = out(format_args!(""));
    }
    stdout_error()
}

/// `print!` through [`out`]: `Result<(), StdoutError>`.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::outcome::out(format_args!($($arg)*))
    };
}

/// `println!` through [`out`]: `Result<(), StdoutError>`.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::outcome::out(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::outcome::out(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// A command stopped by SIGHUP, SIGINT or SIGTERM before its end, having written
/// nothing half-done. `main` says so in one line and ends the process as killed by
/// that signal (status 128 + its number in a shell, and a shell script stops as it
/// would for any program killed so).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("interrupted by {}", signal_name(*.signal))]
pub struct Interrupted {
    /// The signal's number.
    pub signal: i32,
}

/// `SIGHUP`, `SIGINT`, `SIGTERM` (else `signal N`).
pub fn signal_name(signal: i32) -> String {
    match signal {
        #[cfg(unix)]
        libc::SIGHUP => "SIGHUP".into(),
        #[cfg(unix)]
        libc::SIGINT => "SIGINT".into(),
        #[cfg(unix)]
        libc::SIGTERM => "SIGTERM".into(),
        #[cfg(unix)]
        libc::SIGPIPE => "SIGPIPE".into(),
        n => format!("signal {n}"),
    }
}

/// The first of SIGHUP, SIGINT, SIGTERM received since [`watch_signals`] (0: none).
static SIGNALLED: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

/// From now on SIGHUP, SIGINT and SIGTERM no longer kill the process: each is noted, and
/// the command sees it with [`interrupted`] at its next step and stops cleanly
/// (finalizing a recording, removing a temporary file, writing nothing half-done).
/// For the commands that write or run long (`simulate`, `replay`, `report`, `acquire`,
/// `bench`, `recover`); called before they create anything, so that no signal finds a
/// file half-written. The others keep the default (a signal ends them at once: they
/// write nothing). `serve` has its own graceful stop (`daemon::shutdown_signal`), which
/// this does not change. Idempotent.
pub fn watch_signals() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    #[cfg(unix)]
    ONCE.call_once(|| {
        for signal in [libc::SIGHUP, libc::SIGINT, libc::SIGTERM] {
            // SAFETY: the action only does an atomic compare-and-swap, which is
            // async-signal-safe; the registry keeps any other action (tokio's) as well.
            let r = unsafe {
                signal_hook_registry::register(signal, move || {
                    let _ = SIGNALLED.compare_exchange(
                        0,
                        signal,
                        std::sync::atomic::Ordering::SeqCst,
                        std::sync::atomic::Ordering::SeqCst,
                    );
                })
            };
            if let Err(e) = r {
                warn(&format!(
                    "warning: cannot watch {}: {e}; it ends the process at once",
                    signal_name(signal)
                ));
            }
        }
    });
    #[cfg(not(unix))]
    ONCE.call_once(|| {});
}

/// `Err(Interrupted)` once a watched signal came ([`watch_signals`]); a loop of a
/// long-running command asks at each step.
pub fn interrupted() -> Result<(), Interrupted> {
    match SIGNALLED.load(std::sync::atomic::Ordering::SeqCst) {
        0 => Ok(()),
        signal => Err(Interrupted { signal }),
    }
}

/// Ends the process as killed by `signal` (its default action restored and raised),
/// after `main` has done its part; `128 + signal` as an exit status where raising does
/// not end it.
pub fn die_by(signal: i32) -> ! {
    #[cfg(unix)]
    // SAFETY: restoring a signal's default action and raising it, on the way out.
    unsafe {
        libc::signal(signal, libc::SIG_DFL);
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, signal);
        libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
        libc::raise(signal);
    }
    std::process::exit(128 + signal)
}

/// How text meant for people is spelled: with the symbols of the measurement (µm, ²,
/// ν, ×10⁻³, −, ±), or in ASCII for a terminal that cannot show them (`--ascii`, or a
/// locale that is not UTF-8: `LC_ALL`, else `LC_CTYPE`, else `LANG`, such as `C`).
/// Applies to the text format of `replay`, `acquire`, `info` and `model`; JSON, CSV,
/// Markdown and HTML stay UTF-8 whatever the terminal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Charset {
    /// µm and the other symbols (the default).
    Unicode,
    /// 7-bit ASCII only: um, ^2, nu, x10^-3, -, +/-.
    Ascii,
}

static ASCII: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

impl Charset {
    /// From the `--ascii` flag and the locale variables as given (the first one set
    /// and non-empty of `LC_ALL`, `LC_CTYPE`, `LANG` decides; none set is UTF-8).
    pub fn choose(
        ascii_flag: bool,
        lc_all: Option<&str>,
        lc_ctype: Option<&str>,
        lang: Option<&str>,
    ) -> Charset {
        if ascii_flag {
            return Charset::Ascii;
        }
        let locale = [lc_all, lc_ctype, lang]
            .into_iter()
            .flatten()
            .find(|v| !v.is_empty());
        match locale {
            Some(l) => {
                let l = l.to_ascii_lowercase();
                if l.contains("utf-8") || l.contains("utf8") {
                    Charset::Unicode
                } else {
                    Charset::Ascii
                }
            }
            None => Charset::Unicode,
        }
    }

    /// Sets the process's charset (once, at the start of `main`).
    pub fn set(self) {
        ASCII.store(self == Charset::Ascii, std::sync::atomic::Ordering::Relaxed);
    }

    /// The process's charset.
    pub fn get() -> Charset {
        if ASCII.load(std::sync::atomic::Ordering::Relaxed) {
            Charset::Ascii
        } else {
            Charset::Unicode
        }
    }
}

/// `text` for people in the process's charset ([`Charset::get`]).
pub fn for_people(text: &str) -> String {
    spelled(text, Charset::get())
}

/// `text` spelled in `charset`: in Unicode the micrometre written `um` becomes `µm`
/// (`um^2` `µm²`, `R^2` `R²`) where it is a unit (after a number or a space, before a
/// space, a bracket or punctuation; never inside a word or a file name such as
/// `um.mcap`); in ASCII every character above 127 is spelled in ASCII (`µ` u, `²` ^2,
/// `ν` nu, `×10⁻³` x10^-3, `−` -, `±` +/-, `≤` <=, `°` deg, a no-break space a space,
/// anything else `?`).
pub fn spelled(text: &str, charset: Charset) -> String {
    match charset {
        Charset::Unicode => upgrade(text),
        Charset::Ascii => downgrade(text),
    }
}

fn upgrade(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len() + 16);
    let mut i = 0;
    while i < b.len() {
        let before = if i == 0 { b' ' } else { b[i - 1] };
        let unit_start = matches!(before, b' ' | b'(' | b'[' | b'0'..=b'9');
        if unit_start && b[i..].starts_with(b"um") {
            let rest = &b[i + 2..];
            let (squared, len) = if rest.starts_with(b"^2") {
                (true, 4)
            } else {
                (false, 2)
            };
            let after = b.get(i + len).copied();
            let next = b.get(i + len + 1).copied();
            let ends = match after {
                None => true,
                Some(b'.') => !next.is_some_and(|c| c.is_ascii_alphanumeric()),
                Some(c) => {
                    !(c.is_ascii_alphanumeric() || c == b'_' || c == b'-' || c == b'/' || c == b'^')
                }
            };
            if ends {
                out.push_str(if squared { "µm²" } else { "µm" });
                i += len;
                continue;
            }
        }
        if b[i..].starts_with(b"R^2") && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) {
            out.push_str("R²");
            i += 3;
            continue;
        }
        // Copy one whole character.
        let ch = text[i..]
            .chars()
            .next()
            .expect("i is on a character boundary");
        out.push(ch);
        i += ch.len_utf8();
    }
    out
}

fn downgrade(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_sup = false;
    for c in text.chars() {
        let sup = match c {
            '⁰' => Some('0'),
            '¹' => Some('1'),
            '²' => Some('2'),
            '³' => Some('3'),
            '⁴' => Some('4'),
            '⁵' => Some('5'),
            '⁶' => Some('6'),
            '⁷' => Some('7'),
            '⁸' => Some('8'),
            '⁹' => Some('9'),
            '⁻' => Some('-'),
            _ => None,
        };
        if let Some(d) = sup {
            if !in_sup {
                out.push('^');
            }
            in_sup = true;
            out.push(d);
            continue;
        }
        in_sup = false;
        if c.is_ascii() {
            out.push(c);
            continue;
        }
        out.push_str(match c {
            'µ' | 'μ' => "u",
            'ν' => "nu",
            'θ' => "theta",
            'σ' => "sigma",
            'Δ' => "delta",
            '×' => "x",
            '·' => "*",
            '−' | '‐' | '‑' | '–' => "-",
            '—' => "--",
            '±' => "+/-",
            '≤' => "<=",
            '≥' => ">=",
            '≈' => "~",
            '°' => " deg",
            '√' => "sqrt",
            '…' => "...",
            '→' => "->",
            '↑' => "up",
            '↓' => "down",
            '\u{a0}' | '\u{202f}' | '\u{2009}' => " ",
            '‘' | '’' => "'",
            '“' | '”' => "\"",
            _ => "?",
        });
    }
    out
}

/// The tick and bar characters of a progress bar in the process's charset: indicatif's
/// braille spinner and blocks, or ASCII (`|/-\\`, `#>-`).
pub fn progress_chars() -> (&'static str, &'static str) {
    match Charset::get() {
        Charset::Unicode => ("⠁⠂⠄⡀⢀⠠⠐⠈ ", "█▉▊▋▌▍▎▏ "),
        Charset::Ascii => ("|/-\\ ", "#>-"),
    }
}

#[cfg(test)]
mod charset_tests {
    use super::*;

    #[test]
    fn the_locale_decides_unless_ascii_is_asked() {
        use Charset::*;
        assert_eq!(Charset::choose(false, None, None, None), Unicode);
        assert_eq!(
            Charset::choose(true, None, None, Some("en_US.UTF-8")),
            Ascii
        );
        assert_eq!(Charset::choose(false, None, None, Some("C")), Ascii);
        assert_eq!(Charset::choose(false, None, None, Some("POSIX")), Ascii);
        assert_eq!(
            Charset::choose(false, None, None, Some("de_DE.utf8")),
            Unicode
        );
        assert_eq!(Charset::choose(false, None, None, Some("C.UTF-8")), Unicode);
        // LC_ALL first, then LC_CTYPE; an empty one does not count.
        assert_eq!(
            Charset::choose(false, Some("C"), None, Some("en_US.UTF-8")),
            Ascii
        );
        assert_eq!(
            Charset::choose(false, Some(""), Some("C.UTF-8"), Some("C")),
            Unicode
        );
    }

    #[test]
    fn units_are_spelled_for_the_terminal() {
        let s = "Strokes: input 349.99 um, output 109.39 um (95 %); area 12276.9 um^2, R^2 0.999924; Mean (um); /tmp/um.mcap and 5um and umbrella";
        assert_eq!(
            spelled(s, Charset::Unicode),
            "Strokes: input 349.99 µm, output 109.39 µm (95 %); area 12276.9 µm², R² 0.999924; Mean (µm); /tmp/um.mcap and 5µm and umbrella"
        );
        let u = "u_c 1.530×10⁻³, ν_eff 2656.6, U 536.8\u{a0}nm; −0.31 ± 0.003 µm² at 81.3°, ≤ 1";
        let a = spelled(u, Charset::Ascii);
        assert_eq!(
            a,
            "u_c 1.530x10^-3, nu_eff 2656.6, U 536.8 nm; -0.31 +/- 0.003 um^2 at 81.3 deg, <= 1"
        );
        assert!(a.is_ascii());
        // Whatever else is above 127 still leaves ASCII only.
        assert!(spelled("naïve ✓ 测", Charset::Ascii).is_ascii());
        // Upgrading what is already Unicode changes nothing; so does downgrading ASCII.
        assert_eq!(spelled(u, Charset::Unicode), u);
        assert_eq!(spelled(&a, Charset::Ascii), a);
    }
}
