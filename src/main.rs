//! The `stagecal` binary: parse, set up tracing, run, map the outcome to an exit code.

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
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_env("STAGECAL_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match cli.log_format {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
    let outcome = stagecal::cli::run(cli);
    if std::env::var_os("STAGECAL_PEAK_RSS").is_some() {
        if let Some(kib) = stagecal::bench::peak_rss_kib() {
            eprintln!("peak_rss_kib={kib}");
        }
    }
    match outcome {
        Ok(Outcome::Ok) => ExitCode::SUCCESS,
        Ok(Outcome::Warnings) => ExitCode::from(3),
        Ok(Outcome::Unusable) => ExitCode::from(2),
        Err(e) => {
            eprintln!("stagecal: error: {e:#}");
            ExitCode::from(stagecal::cli::exit_code(&e))
        }
    }
}
