//! The command line: clap definitions and the dispatch of each subcommand. Each
//! command returns an [`Outcome`]; `main` maps it (and errors) to the exit status
//! ([`EXIT_STATUS`], printed by `--help`). The bodies of the file commands are in
//! [`commands`], the capture flags in [`capture`].

mod acquire;
pub mod bench;
mod capture;
mod certificate;
mod commands;
mod fleet;
mod formats;
pub mod model;
mod reanalyze;
pub mod report;
mod users;
mod verify;
mod verify_store;

pub use capture::CaptureFlags;
pub use commands::sim_config;

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

pub use crate::outcome::Outcome;

/// The exit status rule, as `--help` prints it.
pub const EXIT_STATUS: &str =
    "Exit status: 0 done; 3 done with warnings (printed on stderr: a partial or \
interrupted run, a failed model check, a bad recording among several); 2 an input cannot be \
used (a file, a flag value, a config value, a directory or listen address, an output that exists \
without --force, a daemon URL, connection or token); 1 an internal error \
or stdout that cannot be written. A closed stdout pipe ends quietly as killed by SIGPIPE (141). \
SIGHUP, SIGINT, SIGTERM: serve stops gracefully (0), acquire finalizes a partial run (3), the \
other long commands write nothing half-done and end as killed by the signal (129, 130, 143).";

/// stagecal: calibration of a dual-axis flexure positioning stage.
#[derive(Debug, Parser)]
#[command(name = "stagecal", version, about, long_about = None, after_help = EXIT_STATUS)]
pub struct Cli {
    /// Log format on stderr: text (coloured only on a terminal, never with NO_COLOR set)
    /// or json (one JSON object per line, and nothing else on stderr).
    #[arg(long, global = true, value_enum, default_value = "text")]
    pub log_format: LogFormat,
    /// Text output in ASCII only (um, ^2, nu, +/-) for a terminal that cannot show
    /// µm; also chosen by a locale that is not UTF-8 (LANG=C).
    #[arg(long, global = true)]
    pub ascii: bool,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Log output format.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the simulated NI USB-4432 twin and write a recording.
    Simulate(SimulateArgs),
    /// Describe a recording: duration, topics, schemas, compression, gaps, completeness.
    #[command(after_help = MANY_FILES)]
    Info {
        /// Recordings to describe (each once; see below for several).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Output format.
        #[arg(long, value_parser = formats::of::<crate::format::info::Info>(), default_value = "text")]
        format: crate::render::Format,
    },
    /// Analyze recordings: points, the paper's Tables 1-2, ratio, strokes, workspace, resolution.
    Replay(ReplayArgs),
    /// The stage model: hinge stiffness, predicted ratio and outputs, natural frequencies, stress.
    Model(crate::cli::model::ModelArgs),
    /// The daemon: live sessions over HTTP, results store, metrics (Ctrl-C, SIGTERM or
    /// SIGHUP stop it gracefully).
    /// It prints `listening on …` and, at the end, the sessions stopped and the time from
    /// the signal to the exit on stdout; stderr carries the log.
    Serve {
        /// Configuration file (default: embedded defaults; recordings in ./recordings, data in ./var).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Listen address, overriding the config (default 127.0.0.1:8750).
        #[arg(long)]
        bind: Option<std::net::SocketAddr>,
        /// The Foxglove live view's address, overriding `[foxglove]` and turning it on
        /// (default 127.0.0.1:8765, on when loopback; port 0: any free port, printed).
        #[arg(long, value_name = "ADDR")]
        foxglove: Option<std::net::SocketAddr>,
    },
    /// Nightly report of a period: page, Markdown, JSON, CSV, control-chart trends. A
    /// recording belongs to the period by its file modification time.
    Report(report::ReportArgs),
    /// A live acquisition session without the daemon (Ctrl-C, SIGTERM or SIGHUP
    /// finalize the file as a partial run).
    Acquire(AcquireArgs),
    /// The fleet view of a central store: per station and axis the latest complete run,
    /// control charts with every station, stations overdue, station-to-station
    /// comparisons (E_n). Writes DIR/index.html, DIR/fleet.json and DIR/fleet.csv.
    Fleet(fleet::FleetArgs),
    /// Analyse a share of the archive (<station>/<name>.mcap) again into the central
    /// store, as runs of this analysis version (code version and capture settings);
    /// what is done already is skipped, so a killed shard run again finishes the rest.
    Reanalyze(reanalyze::ReanalyzeArgs),
    /// A calibration certificate (PDF, A4) of complete runs of one stage, from the
    /// lab's asset register: the item, the method, the results with their expanded
    /// uncertainties, the instruments' traceability, the SHA-256 of each recording and
    /// of the report it rests on. A draft unless --authorised-by says who signs it.
    Certificate(certificate::CertificateArgs),
    /// Check a certificate (PDF) or a report (JSON) against the recordings it rests
    /// on: their SHA-256s as stated, and the report recomputed from them byte for
    /// byte (exit 0 when all holds, 4 naming what does not).
    Verify(verify::VerifyArgs),
    /// The daemon's users and their roles (viewer, operator, approver, admin), in
    /// its results store: add (prints the token once), list, remove.
    #[command(subcommand)]
    Users(users::UsersCommand),
    /// Print the performance figures (throughput, memory, scaling).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Rewrite a truncated recording as a valid indexed file.
    Recover {
        /// The damaged recording.
        input: PathBuf,
        /// Where to write the recovered one.
        output: PathBuf,
        /// Replace OUT when it already exists as a file (without it, exit 2 and
        /// nothing written).
        #[arg(long)]
        force: bool,
    },
}

/// The reference ratio of `replay`'s ISO 230-2 figures.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum IsoReference {
    /// The run's least-squares slope of the output on the input.
    Ls,
    /// The stage description's analytical ratio.
    Nominal,
}

/// How much of each uncertainty budget `replay`'s text shows.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum BudgetDetail {
    /// u_c, ν_eff, k and U of each budget.
    Summary,
    /// Every row of each budget too.
    Full,
}

/// How `info` and `replay` treat several files, as their `--help` says.
pub const MANY_FILES: &str = "Several files: every file is read; a file that cannot be used is \
named with its reason (on stderr, or at the top of a text report on stdout) and the others go \
on. Exit status: 2 when no file could be used; else 3 when one could not, or one is given \
twice (it is used once, with a warning), or a result has warnings; else 0.";

/// The flags by which a report of runs is finished (`replay`, `report`): they feed
/// `run::Finishing`.
#[derive(Debug, Clone, clap::Args)]
pub struct FinishingArgs {
    /// Stage description for Table 3 (default: the embedded deploy/stage.toml).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Instrument figures for the uncertainty budgets (default: the embedded
    /// deploy/instruments.toml; a key the file leaves out keeps its embedded value).
    /// Every run is budgeted with them, a run from the results store included.
    #[arg(long)]
    pub instruments: Option<PathBuf>,
    /// The lab's asset register (deploy/assets.toml): a run that names its DAQ and
    /// sensors by serial is budgeted with the figures of their calibration
    /// certificates, and warned about when one was past its due date on the run's day.
    #[arg(long, value_name = "FILE")]
    pub assets: Option<PathBuf>,
    /// Let partial runs (truncated, stopped, recovered, with dropped points) feed the
    /// workspace, Table 3's measured rows and the nightly trends; they are marked
    /// wherever used. Without it they keep their own tables and are left out, and the
    /// report says which and why.
    #[arg(long)]
    pub allow_partial: bool,
}

/// `stagecal replay`.
#[derive(Debug, clap::Args)]
#[command(after_help = MANY_FILES)]
pub struct ReplayArgs {
    /// Recordings to analyze (one run each; see below for several).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output format.
    #[arg(long, value_parser = formats::of::<crate::report::Report>(), default_value = "text")]
    pub format: crate::render::Format,
    /// Write the report here instead of standard output (csv: FILE gets the points,
    /// FILE with `-tables` before the extension the tables, and with `-iso230` the
    /// ISO 230-2 figures when a run has them, an earlier run's removed when not; a
    /// stream such as a FIFO or /dev/stdout gets all three, as standard output does).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A TOML file whose `[capture]` section sets the capture parameters.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// The stage, the instrument figures, partial runs.
    #[command(flatten)]
    pub finishing: FinishingArgs,
    /// The ratio of the ISO 230-2 deviations (output − ratio × commanded input):
    /// `ls`, the run's least-squares slope, or `nominal`, the stage description's
    /// analytical ratio (Table 3), with the sign of the run's slope.
    #[arg(long, value_enum, default_value = "ls")]
    pub iso_reference: IsoReference,
    /// The text report's uncertainty budgets: `summary`, each budget's u_c, ν_eff, k
    /// and U; `full`, every row too (Markdown and JSON always have the rows).
    #[arg(long, value_enum, default_value = "summary")]
    pub budget: BudgetDetail,
    /// Also write the compensation table here (CSV: per axis and approach direction,
    /// the deviation at each target and the input and screw angle to command for the
    /// output wanted; one run per axis; README: Compensation tables).
    #[arg(long, value_name = "FILE")]
    pub compensation: Option<PathBuf>,
    /// Replace an output that already exists as a file (without it, exit 2 and
    /// nothing written).
    #[arg(long)]
    pub force: bool,
    /// Capture parameters, overriding the config file.
    #[command(flatten)]
    pub capture: CaptureFlags,
}

/// `stagecal acquire`.
#[derive(Debug, clap::Args)]
pub struct AcquireArgs {
    /// Preset of the twin.
    #[arg(long, default_value = "paper-x")]
    pub preset: String,
    /// Seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Nominal sample rate, Hz (2048 to 102400).
    #[arg(long, allow_negative_numbers = true)]
    pub sample_rate: Option<f64>,
    /// Pace: 1 is real time.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub speed: f64,
    /// Who runs the session, written to the recording's header (at most 100
    /// characters).
    #[arg(long)]
    pub operator: Option<String>,
    /// Notes about the session, written to the recording's header (at most 2000
    /// characters; line breaks allowed).
    #[arg(long)]
    pub notes: Option<String>,
    /// The recording to write.
    #[arg(long, required_unless_present = "to", conflicts_with = "to")]
    pub out: Option<PathBuf>,
    /// Stream the twin's recording into a daemon instead, as an external acquisition
    /// process: `http://HOST:PORT` of `stagecal serve` (a stream session is created
    /// there, and the daemon's capture parameters apply).
    #[arg(long, value_name = "URL")]
    pub to: Option<String>,
    /// With --to: the daemon's auth_token (else the STAGECAL_TOKEN environment variable).
    #[arg(long, requires = "to")]
    pub token: Option<String>,
    /// A TOML file with a `[capture]` section (not with --to: the daemon's apply).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Replace --out when it already exists as a file (without it, exit 2 and nothing
    /// written).
    #[arg(long, conflicts_with = "to")]
    pub force: bool,
    /// Capture parameters, overriding the config file (not with --to: the daemon's
    /// apply).
    #[command(flatten)]
    pub capture: CaptureFlags,
}

/// `stagecal simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Preset: paper-x, paper-y, paper-resolution-x, bidirectional-x, iso230-x, iso230-y,
    /// throughput.
    #[arg(long, default_value = "paper-x")]
    pub preset: String,
    /// Seed of every random stream.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Nominal sample rate, Hz (2048 to 102400).
    #[arg(long, allow_negative_numbers = true)]
    pub sample_rate: Option<f64>,
    /// A TOML file layered over the preset (see README: twin configuration).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The recording to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the truth (settled displacements, parameters) as JSON here.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Who runs the session, written to the recording's header (at most 100
    /// characters).
    #[arg(long)]
    pub operator: Option<String>,
    /// Notes about the session, written to the recording's header (at most 2000
    /// characters; line breaks allowed).
    #[arg(long)]
    pub notes: Option<String>,
    /// The twin's clock at sample 0, a UTC time (2026-12-13T01:00:00Z): the session id,
    /// the log times and the bytes are then the same on every run (default: now, or
    /// the `[session] started_ns` of --config).
    #[arg(long, value_name = "UTC", value_parser = parse_start)]
    pub start: Option<u64>,
    /// Replace an output that already exists as a file (without it, exit 2 and
    /// nothing written).
    #[arg(long)]
    pub force: bool,
}

/// `--start`: an RFC 3339 time (`2026-12-13T01:00:00Z`, or with an offset), as ns since
/// the Unix epoch; before the epoch or past 2262 (what a u64 of ns holds) is refused.
fn parse_start(s: &str) -> Result<u64, String> {
    let t = chrono::DateTime::parse_from_rfc3339(s)
        .map_err(|e| format!("{s:?} is not a UTC time such as 2026-12-13T01:00:00Z: {e}"))?;
    t.timestamp_nanos_opt()
        .and_then(|ns| u64::try_from(ns).ok())
        .ok_or_else(|| format!("{s:?} is outside 1970-01-01 to 2262-04-11"))
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<Outcome> {
    match cli.command {
        Command::Simulate(args) => commands::simulate(&args),
        Command::Info { files, format } => commands::info_cmd(&files, format),
        Command::Recover {
            input,
            output,
            force,
        } => commands::recover_cmd(&input, &output, force),
        Command::Replay(args) => commands::replay_cmd(&args),
        Command::Certificate(args) => certificate::run(&args),
        Command::Verify(args) => verify::run(&args),
        Command::Users(c) => users::run(&c),
        Command::Acquire(args) => commands::acquire_cmd(&args),
        Command::Report(a) => Ok(report::run(&a)?.outcome()),
        Command::Serve {
            config,
            bind,
            foxglove,
        } => {
            let config = match config {
                Some(p) => crate::config::Config::load(&p)?,
                None => {
                    let c = crate::config::Config::default();
                    if let Some(tree) = std::env::current_dir()
                        .ok()
                        .as_deref()
                        .and_then(git_work_tree)
                    {
                        // The defaults are relative directories: inside a checkout they
                        // would mix session files with tracked ones. Say so, once.
                        crate::outcome::warn(
                            &format!(
                                "stagecal serve: no --config, inside the git work tree {}: writing recordings to ./{} and the store to ./{} (give --config with [daemon] recordings_dir and data_dir to write elsewhere)",
                                tree.display(),
                                c.daemon.recordings_dir.display(),
                                c.daemon.data_dir.display()
                            ),
                        );
                    }
                    c
                }
            };
            crate::daemon::serve(config, bind, foxglove)?;
            Ok(Outcome::Ok)
        }
        Command::Fleet(a) => fleet::run(&a),
        Command::Reanalyze(a) => reanalyze::run(&a),
        Command::Bench(b) => {
            bench::run(&b)?;
            Ok(Outcome::Ok)
        }
        Command::Model(args) => {
            let out = crate::cli::model::run_checked(&args)?;
            let text_format = match &args.hinge {
                Some(crate::cli::model::ModelCommand::Hinge(h)) => h.format.unwrap_or(args.format),
                None => args.format,
            } == crate::render::Format::Text;
            if text_format {
                crate::outln!("{}", crate::outcome::for_people(&out.text))?;
            } else {
                crate::outln!("{}", out.text)?;
            }
            for w in &out.warnings {
                crate::outcome::warn(&format!("warning: {w}"));
            }
            Ok(if out.warnings.is_empty() {
                Outcome::Ok
            } else {
                Outcome::Warnings
            })
        }
    }
}

/// The git work tree `dir` is in (the nearest ancestor holding `.git`), if any.
fn git_work_tree(dir: &std::path::Path) -> Option<&std::path::Path> {
    dir.ancestors().find(|d| d.join(".git").exists())
}

/// The exit status of an error: 2 when the input (a recording, a config, a flag value,
/// a stage description, a directory, a listen address) cannot be used, 1 otherwise.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    let input = e.chain().any(|c| {
        c.is::<crate::format::FormatError>()
            || c.is::<crate::outcome::Unusable>()
            || c.is::<crate::stage::DescriptionError>()
            || c.is::<crate::analysis::instruments::InstrumentsError>()
            || c.is::<crate::assets::AssetsError>()
            || c.is::<crate::run::FinishingError>()
            || c.is::<crate::stage::hinge::HingeError>()
            || c.is::<crate::stage::command::ModelError>()
            || c.is::<crate::stage::lumped::LumpedError>()
            || c.is::<crate::datadir::LockError>()
            || c.is::<crate::source::sim::ConfigError>()
            || c.is::<crate::model::SessionError>()
            || c.is::<crate::config::ConfigFileError>()
            || c.is::<crate::align::CaptureConfigError>()
            || c.is::<crate::nightly::NightlyError>()
            || c.downcast_ref::<crate::store::UserError>()
                .is_some_and(crate::store::UserError::is_input)
            || c.downcast_ref::<crate::store::StoreError>()
                .is_some_and(crate::store::StoreError::is_input)
            || c.downcast_ref::<crate::daemon::DaemonError>()
                .is_some_and(crate::daemon::DaemonError::is_input)
    });
    if input {
        2
    } else {
        1
    }
}

/// Whether the command line asks for JSON logs (read before it parses, so that a usage
/// error is a JSON event too).
pub fn json_asked(args: impl Iterator<Item = std::ffi::OsString>) -> bool {
    let args: Vec<_> = args.collect();
    args.iter().any(|a| a == "--log-format=json")
        || args
            .windows(2)
            .any(|w| w[0] == "--log-format" && w[1] == "json")
}

/// Whether text logs are coloured: only on a terminal, and never when `NO_COLOR` is
/// set to anything but the empty string (<https://no-color.org>).
pub fn log_colour(stderr_is_terminal: bool, no_color: Option<&std::ffi::OsStr>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::{json_asked, log_colour};
    use std::ffi::{OsStr, OsString};

    #[test]
    fn logs_are_coloured_only_on_a_terminal_without_no_color() {
        assert!(log_colour(true, None));
        assert!(log_colour(true, Some(OsStr::new(""))));
        assert!(!log_colour(true, Some(OsStr::new("1"))));
        assert!(!log_colour(false, None));
        assert!(!log_colour(false, Some(OsStr::new("1"))));
    }

    #[test]
    fn json_logs_are_asked_in_either_spelling_of_the_flag() {
        let asked = |a: &[&str]| json_asked(a.iter().map(OsString::from));
        assert!(asked(&["stagecal", "--log-format=json", "replay"]));
        assert!(asked(&["stagecal", "replay", "--log-format", "json"]));
        assert!(!asked(&["stagecal", "--log-format", "text"]));
        assert!(!asked(&["stagecal", "--log-format"]));
        assert!(!asked(&["stagecal", "json"]));
    }

    #[test]
    fn each_cause_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = crate::format::FormatError::Io {
            path: "/nonexistent.toml".into(),
            source: io,
        };
        let e = anyhow::Error::new(e).context("reading the capture config");
        assert_eq!(
            crate::outcome::sentence(&*e),
            "reading the capture config: /nonexistent.toml: No such file or directory"
        );
        // A cause the message does not hold is kept.
        let e = anyhow::anyhow!("disk full").context("writing out.mcap");
        assert_eq!(crate::outcome::sentence(&*e), "writing out.mcap: disk full");
    }
}
