//! The `stagecal` binary: parse, set up tracing, run, map the outcome to an exit code.

// The commands' output goes through `stagecal::outcome::out` (README: exit status).
#![deny(clippy::print_stdout)]

use clap::Parser;
use stagecal::cli::{Cli, LogFormat, Outcome};
use std::process::ExitCode;

fn main() -> ExitCode {
    // A write past a file-size limit (`ulimit -f`) must fail that write with EFBIG, which
    // the recorder reports and the session fails with, not kill the whole process (and
    // every other session with it) by SIGXFSZ.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to "ignore" before any thread starts.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let filter = || {
        tracing_subscriber::EnvFilter::try_from_env("STAGECAL_LOG")
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"))
    };
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // A usage error with `--log-format json` is a JSON event too (stderr holds JSON
        // lines only); --help, --version and the text format print as clap does.
        Err(e) if e.use_stderr() && stagecal::cli::json_asked(std::env::args_os()) => {
            tracing_subscriber::fmt()
                .with_env_filter(filter())
                .with_writer(std::io::stderr)
                .json()
                .init();
            tracing::error!("stagecal: {}", e.to_string().trim_end());
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
        // --help and --version go through the one writer of stdout, so that a stdout
        // that fails them is seen (exit 1, or quiet on a closed pipe) as for a command.
        Err(e) if !e.use_stderr() => {
            // Styled on a terminal, as clap prints it itself; plain text elsewhere.
            #[allow(clippy::disallowed_methods)]
            let terminal = std::io::IsTerminal::is_terminal(&std::io::stdout());
            let text = if terminal {
                e.render().ansi().to_string()
            } else {
                e.render().to_string()
            };
            return match stagecal::outcome::out(format_args!("{text}")) {
                Ok(()) => ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(0)),
                Err(failed) => {
                    #[cfg(unix)]
                    if failed.closed_pipe() {
                        stagecal::outcome::die_by(libc::SIGPIPE);
                    }
                    stagecal::outcome::say(
                        tracing::Level::ERROR,
                        &format!("stagecal: error: {}", render(&anyhow::Error::new(failed))),
                    );
                    ExitCode::from(1)
                }
            };
        }
        Err(e) => e.exit(),
    };
    let var = |k: &str| std::env::var(k).ok();
    stagecal::outcome::Charset::choose(
        cli.ascii,
        var("LC_ALL").as_deref(),
        var("LC_CTYPE").as_deref(),
        var("LANG").as_deref(),
    )
    .set();
    let filter = filter();
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match cli.log_format {
        LogFormat::Text => builder
            .with_ansi(stagecal::cli::log_colour(
                std::io::IsTerminal::is_terminal(&std::io::stderr()),
                std::env::var_os("NO_COLOR").as_deref(),
            ))
            .init(),
        LogFormat::Json => {
            stagecal::outcome::set_json_logs(true);
            builder.json().with_ansi(false).init()
        }
    }
    let outcome = stagecal::cli::run(cli);
    if std::env::var_os("STAGECAL_PEAK_RSS").is_some() {
        if let Some(kib) = stagecal::cli::bench::peak_rss_kib() {
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "peak_rss_kib={kib}");
        }
    }
    // A command stopped by a signal it watches has left nothing half-done: say what it
    // left and end as killed by that signal, as a shell script expects of a program it
    // ran when that signal came.
    if let Err(e) = &outcome {
        if let Some(i) = e
            .chain()
            .find_map(|c| c.downcast_ref::<stagecal::outcome::Interrupted>())
        {
            stagecal::outcome::say(tracing::Level::ERROR, &format!("stagecal: {}", render(e)));
            stagecal::outcome::die_by(i.signal);
        }
    }
    // An output whose reader went away (`--out /dev/stdout | head`, a FIFO's reader
    // gone): the end a pipe's writer has, quietly, as for stdout below.
    #[cfg(unix)]
    if let Err(e) = &outcome {
        if e.chain().any(|c| {
            c.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
        }) {
            stagecal::outcome::die_by(libc::SIGPIPE);
        }
    }
    // Stdout that could not be written (the command's own error, or a failure it went
    // on after, as the daemon does): a closed pipe ends quietly as killed by SIGPIPE,
    // which `| head` expects; anything else is exit 1 and one sentence. A command's
    // other error is told instead.
    let stdout = match &outcome {
        Err(e) => e
            .chain()
            .any(|c| c.is::<stagecal::outcome::StdoutError>())
            .then(stagecal::outcome::stdout_failure)
            .flatten(),
        Ok(_) => stagecal::outcome::stdout_failure(),
    };
    if let Some(e) = stdout {
        #[cfg(unix)]
        if e.closed_pipe() {
            stagecal::outcome::die_by(libc::SIGPIPE);
        }
        let e = anyhow::Error::new(e);
        stagecal::outcome::say(
            tracing::Level::ERROR,
            &format!("stagecal: error: {}", render(&e)),
        );
        return ExitCode::from(1);
    }
    match outcome {
        Ok(Outcome::Ok) => ExitCode::SUCCESS,
        Ok(Outcome::Warnings) => ExitCode::from(3),
        Ok(Outcome::Unusable) => ExitCode::from(2),
        Ok(Outcome::Mismatch) => ExitCode::from(4),
        Err(e) => {
            stagecal::outcome::say(
                tracing::Level::ERROR,
                &format!("stagecal: error: {}", render(&e)),
            );
            ExitCode::from(stagecal::cli::exit_code(&e))
        }
    }
}

/// An error and its causes on one line, each once ([`stagecal::outcome::sentence`]).
fn render(e: &anyhow::Error) -> String {
    stagecal::outcome::sentence(&**e)
}
