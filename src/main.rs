//! The `stagecal` binary: parse, set up tracing, run, map the outcome to an exit code.

use clap::Parser;
use stagecal::cli::{Cli, LogFormat, Outcome};
use std::process::ExitCode;

fn main() -> ExitCode {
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
