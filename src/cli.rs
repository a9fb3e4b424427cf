//! The command line: clap definitions and the dispatch of each subcommand. Each
//! command returns an [`Outcome`]; `main` maps it (and errors) to the exit status.

use crate::clock::now_ns;
use crate::format::{self, info, RecorderConfig};
use crate::pipeline::simulate::simulate_to;
use crate::report::attach_stage_model;
use crate::source::sim::{SimConfig, Simulation};
use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use std::io::Write;
use std::path::PathBuf;

pub use crate::outcome::Outcome;

/// stagecal: calibration of a dual-axis flexure positioning stage.
#[derive(Debug, Parser)]
#[command(name = "stagecal", version, about, long_about = None)]
pub struct Cli {
    /// Log format on stderr.
    #[arg(long, global = true, value_enum, default_value = "text")]
    pub log_format: LogFormat,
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

/// Output format of `info`.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum InfoFormat {
    /// Human-readable.
    Text,
    /// JSON.
    Json,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the simulated NI USB-4432 twin and write a recording.
    Simulate(SimulateArgs),
    /// Describe a recording: duration, topics, schemas, compression, gaps, completeness.
    Info {
        /// Recordings to describe.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: InfoFormat,
    },
    /// Analyze recordings: points, the paper's Tables 1-2, ratio, strokes, workspace, resolution.
    Replay(ReplayArgs),
    /// The stage model: hinge stiffness, predicted ratio and outputs, natural frequencies, stress.
    Model(crate::stage::command::ModelArgs),
    /// The daemon: live sessions over HTTP, results store, metrics (Ctrl-C/SIGTERM stop it).
    Serve {
        /// Configuration file (default: embedded defaults; recordings in ./recordings, data in ./var).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Listen address, overriding the config (default 127.0.0.1:8750).
        #[arg(long)]
        bind: Option<std::net::SocketAddr>,
    },
    /// Nightly report of a period: page, Markdown, JSON, CSV, control-chart trends. A
    /// recording belongs to the period by its file modification time.
    Report(crate::nightly::ReportArgs),
    /// A live acquisition session without the daemon (Ctrl-C finalizes the file).
    Acquire(AcquireArgs),
    /// Print the performance figures (throughput, memory, scaling).
    #[command(subcommand)]
    Bench(crate::bench::BenchCommand),
    /// Rewrite a truncated recording as a valid indexed file.
    Recover {
        /// The damaged recording.
        input: PathBuf,
        /// Where to write the recovered one.
        output: PathBuf,
    },
}

/// Output format of `replay`.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum ReportFormat {
    /// The paper's layout as text.
    Text,
    /// Markdown tables.
    Markdown,
    /// Report JSON v1.
    Json,
    /// CSV: the points, then the tables.
    Csv,
}

/// `stagecal replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Recordings to analyze (one run each).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: ReportFormat,
    /// Write the report here instead of standard output (csv: FILE gets the points and
    /// FILE with `-tables` before the extension gets the tables).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A TOML file whose `[capture]` section sets the capture parameters.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Stage description for Table 3 (default: the embedded deploy/stage.toml).
    #[arg(long)]
    pub stage: Option<PathBuf>,
    /// Let partial runs (truncated, stopped, recovered, with dropped points) feed the
    /// workspace and Table 3's measured rows; they are marked wherever used. Without
    /// it they keep their own tables and are left out, and the report says why.
    #[arg(long)]
    pub allow_partial: bool,
    /// Capture parameters, overriding the config file.
    #[command(flatten)]
    pub capture: CaptureFlags,
}

/// `replay` and `acquire` flags for each `[capture]` parameter.
#[derive(Debug, Default, clap::Args)]
pub struct CaptureFlags {
    /// Moving-average window before the stability test, s (default 0.01).
    #[arg(long)]
    pub smoothing_s: Option<f64>,
    /// Stability band (max - min of the smoothed output over the dwell), um (default 0.05).
    #[arg(long)]
    pub band_um: Option<f64>,
    /// The band is at least this many times the smoothed output's noise (default 8).
    #[arg(long)]
    pub band_noise_factor: Option<f64>,
    /// Time the output must stay in the band, s (default 0.15).
    #[arg(long)]
    pub dwell_s: Option<f64>,
    /// Averaging window, s (default 0.3).
    #[arg(long)]
    pub window_s: Option<f64>,
    /// Shortest window accepted when the next command cuts it, s (default 0.1).
    #[arg(long)]
    pub min_window_s: Option<f64>,
    /// The window ends this long before the next command, s (default 0.02).
    #[arg(long)]
    pub guard_s: Option<f64>,
    /// Give up on a command not settled this long after it, s (default 10).
    #[arg(long)]
    pub timeout_s: Option<f64>,
}

impl CaptureFlags {
    /// The capture parameters: the `[capture]` section of `config` (the defaults
    /// without one), the flags given over it, validated.
    pub fn resolve(
        &self,
        config: Option<&std::path::Path>,
    ) -> anyhow::Result<crate::align::CaptureConfig> {
        let mut capture = match config {
            Some(p) => crate::config::Config::load(p)?.capture,
            None => crate::config::Config::default().capture,
        };
        self.apply(&mut capture);
        capture.validate()?;
        Ok(capture)
    }

    /// Applies the flags given over `c`.
    pub fn apply(&self, c: &mut crate::align::CaptureConfig) {
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut c.smoothing_s, self.smoothing_s);
        set(&mut c.band_um, self.band_um);
        set(&mut c.band_noise_factor, self.band_noise_factor);
        set(&mut c.dwell_s, self.dwell_s);
        set(&mut c.window_s, self.window_s);
        set(&mut c.min_window_s, self.min_window_s);
        set(&mut c.guard_s, self.guard_s);
        set(&mut c.timeout_s, self.timeout_s);
    }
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
    /// Nominal sample rate, Hz.
    #[arg(long)]
    pub sample_rate: Option<f64>,
    /// Pace: 1 is real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// The recording to write.
    #[arg(long)]
    pub out: PathBuf,
    /// A TOML file with a `[capture]` section.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Capture parameters, overriding the config file.
    #[command(flatten)]
    pub capture: CaptureFlags,
}

/// `stagecal simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Preset: paper-x, paper-y, paper-resolution-x, bidirectional-x, throughput.
    #[arg(long, default_value = "paper-x")]
    pub preset: String,
    /// Seed of every random stream.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Nominal sample rate, Hz (1000 to 102400).
    #[arg(long)]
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
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<Outcome> {
    match cli.command {
        Command::Simulate(args) => simulate(&args),
        Command::Info { files, format } => info_cmd(&files, format),
        Command::Recover { input, output } => recover_cmd(&input, &output),
        Command::Replay(args) => replay_cmd(&args),
        Command::Acquire(args) => acquire_cmd(&args),
        Command::Report(a) => Ok(crate::nightly::command::run(&a)?.outcome()),
        Command::Serve { config, bind } => {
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
                        eprintln!(
                            "stagecal serve: no --config, inside the git work tree {}: writing recordings to ./{} and the store to ./{} (give --config with [daemon] recordings_dir and data_dir to write elsewhere)",
                            tree.display(),
                            c.daemon.recordings_dir.display(),
                            c.daemon.data_dir.display()
                        );
                    }
                    c
                }
            };
            crate::daemon::serve(config, bind)?;
            Ok(Outcome::Ok)
        }
        Command::Bench(b) => {
            crate::bench::run(&b)?;
            Ok(Outcome::Ok)
        }
        Command::Model(args) => {
            println!("{}", crate::stage::command::run(&args)?);
            Ok(Outcome::Ok)
        }
    }
}

/// The git work tree `dir` is in (the nearest ancestor holding `.git`), if any.
fn git_work_tree(dir: &std::path::Path) -> Option<&std::path::Path> {
    dir.ancestors().find(|d| d.join(".git").exists())
}

fn acquire_cmd(args: &AcquireArgs) -> anyhow::Result<Outcome> {
    use crate::pipeline::live;
    let (lo, hi) = live::SPEED;
    if !(args.speed.is_finite() && args.speed >= lo && args.speed <= hi) {
        return Err(crate::source::sim::ConfigError::OutOfBounds {
            field: "--speed",
            value: args.speed.to_string(),
            bound: format!("from {lo} to {hi} (times real time)"),
        }
        .into());
    }
    let mut config = SimConfig::preset(&args.preset)?;
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(r) = args.sample_rate {
        config.daq.sample_rate_hz = r;
    }
    config.session.started_ns = now_ns();
    let capture = args.capture.resolve(args.config.as_deref())?;
    let sim = Simulation::new(config)?;
    let planned = sim.commands().count() as u64;
    let total_s = sim.total_samples() as f64 / sim.session().daq.sample_rate_hz;
    let shared = live::Shared::new(Some(planned));
    let name = args.out.display().to_string();
    let handle = live::spawn(
        name,
        sim,
        live::LiveOptions {
            speed: args.speed,
            record: Some(args.out.clone()),
            capture,
            recorder: RecorderConfig::default(),
        },
        shared.clone(),
    )?;
    // Ctrl-C (and SIGTERM) stop the session; the file is finalized either way.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let control = handle.control.clone();
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(planned)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} acquiring [{bar:40}] {pos}/{len} points {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    rt.block_on(async {
        let mut tick = tokio::time::interval(std::time::Duration::from_millis(200));
        loop {
            tokio::select! {
                _ = crate::daemon::shutdown_signal() => {
                    let _ = control.send_async(live::Control::Stop).await;
                    break;
                }
                _ = tick.tick() => {
                    let s = shared.snapshot();
                    bar.set_position(s.progress.points);
                    bar.set_message(format!("{:.1}/{:.1} s", s.progress.elapsed_s, total_s));
                    if s.state != live::SessionState::Running {
                        break;
                    }
                }
            }
        }
    });
    let res = handle
        .thread
        .join()
        .map_err(|_| anyhow::anyhow!("the session thread panicked"))?;
    bar.finish_and_clear();
    let snap = shared.snapshot();
    if let Some(e) = &res.error {
        anyhow::bail!("session failed: {e}");
    }
    println!(
        "{} {}: {} of {} points, {} samples, {:.1} s of data; recording {} bytes",
        res.state.as_str(),
        args.out.display(),
        snap.progress.points,
        planned,
        snap.progress.samples,
        snap.progress.elapsed_s,
        snap.recorder_bytes
    );
    if let Some(r) = &res.report {
        print!("{}", crate::report::text::render(r));
    }
    Ok(Outcome::Ok)
}

fn replay_cmd(args: &ReplayArgs) -> anyhow::Result<Outcome> {
    let capture = args.capture.resolve(args.config.as_deref())?;
    let total: u64 = args
        .files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} replaying [{bar:40}] {bytes}/{total_bytes} ({eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let report = match crate::pipeline::replay::replay(&args.files, &capture, args.threads, &|b| {
        bar.set_position(b)
    }) {
        Ok(r) => r,
        Err(e) => {
            bar.finish_and_clear();
            eprintln!("stagecal: error: {e}");
            return Ok(Outcome::Unusable);
        }
    };
    bar.finish_and_clear();
    let mut report = if args.allow_partial {
        crate::report::Report::assemble(report.runs, report.warnings, true)
    } else {
        report
    };
    attach_stage_model(&mut report, args.stage.as_deref())?;
    let (main, extra) = match args.format {
        ReportFormat::Text => (crate::report::text::render(&report), None),
        ReportFormat::Markdown => (crate::report::markdown::render(&report), None),
        ReportFormat::Json => (serde_json::to_string_pretty(&report)? + "\n", None),
        ReportFormat::Csv => (
            crate::report::csv::points(&report),
            Some(crate::report::csv::tables(&report)),
        ),
    };
    match &args.out {
        Some(path) => {
            std::fs::write(path, &main).with_context(|| format!("writing {}", path.display()))?;
            if let Some(t) = extra {
                let stem = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let ext = path
                    .extension()
                    .map(|e| format!(".{}", e.to_string_lossy()))
                    .unwrap_or_default();
                let tpath = path.with_file_name(format!("{stem}-tables{ext}"));
                std::fs::write(&tpath, t)
                    .with_context(|| format!("writing {}", tpath.display()))?;
            }
        }
        None => {
            let mut out = std::io::stdout().lock();
            out.write_all(main.as_bytes())?;
            if let Some(t) = extra {
                out.write_all(b"\n")?;
                out.write_all(t.as_bytes())?;
            }
        }
    }
    Ok(if report.has_warnings() {
        Outcome::Warnings
    } else {
        Outcome::Ok
    })
}

/// Builds the twin's configuration from a preset, a TOML file and flags.
pub fn sim_config(args: &SimulateArgs) -> anyhow::Result<SimConfig> {
    let mut config = SimConfig::preset(&args.preset)?;
    if let Some(path) = &args.config {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        config = config.merge_toml(&path.display().to_string(), &text)?;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(rate) = args.sample_rate {
        config.daq.sample_rate_hz = rate;
    }
    config.validate()?;
    Ok(config)
}

fn simulate(args: &SimulateArgs) -> anyhow::Result<Outcome> {
    let config = sim_config(args)?;
    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (r, sim) = simulate_to(config, &args.out, progress)?;
    if let Some(path) = &args.truth {
        let f =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = std::io::BufWriter::new(f);
        serde_json::to_writer_pretty(&mut w, sim.truth())?;
        w.flush()?;
    }
    let rate = r.samples as f64 / r.wall_seconds;
    println!(
        "wrote {}: {} commands, {} channels x {} samples ({:.1} s at {} S/s) in {:.2} s: {:.2} M samples/s, {:.0}x real time; {} bytes, {:.2} bytes/sample",
        args.out.display(),
        r.commands,
        r.channels,
        r.samples / r.channels.max(1) as u64,
        r.sim_seconds,
        sim.session().daq.sample_rate_hz,
        r.wall_seconds,
        rate / 1e6,
        r.sim_seconds / r.wall_seconds,
        r.bytes,
        r.bytes as f64 / r.samples.max(1) as f64
    );
    Ok(Outcome::Ok)
}

fn info_cmd(files: &[PathBuf], format: InfoFormat) -> anyhow::Result<Outcome> {
    let mut outcome = Outcome::Ok;
    let mut all = Vec::new();
    for f in files {
        let i = info::info(f)?;
        if !i.complete {
            outcome = Outcome::Warnings;
        }
        match format {
            InfoFormat::Text => {
                print!("{}", i.to_text());
                if files.len() > 1 {
                    println!();
                }
            }
            InfoFormat::Json => all.push(i),
        }
    }
    if format == InfoFormat::Json {
        println!("{}", serde_json::to_string_pretty(&all)?);
    }
    Ok(outcome)
}

fn recover_cmd(input: &std::path::Path, output: &std::path::Path) -> anyhow::Result<Outcome> {
    // Refused (exit 2, nothing written, the input untouched): an output that is the
    // input, an empty or non-MCAP input, one without a complete message.
    let r = format::info::recover(input, output).with_context(|| {
        format!(
            "cannot recover {}; {} was not written",
            input.display(),
            output.display()
        )
    })?;
    let last = r
        .last_log_time
        .map(crate::model::fmt_time_ns)
        .unwrap_or_else(|| "-".into());
    match &r.input_problem {
        Some(p) => println!(
            "recovered {}: kept {} messages (up to log time {last}); the input ended early: {p}",
            output.display(),
            r.kept
        ),
        None => println!(
            "recovered {}: kept {} messages (up to log time {last}); the input was already complete",
            output.display(),
            r.kept
        ),
    }
    Ok(Outcome::Ok)
}

/// The exit status of an error: 2 when the input (a recording, a config, a flag value)
/// cannot be used, 1 otherwise.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    let input = e.chain().any(|c| {
        c.is::<format::FormatError>()
            || c.is::<crate::source::sim::ConfigError>()
            || c.is::<crate::model::SessionError>()
            || c.is::<crate::config::ConfigFileError>()
            || c.is::<crate::align::CaptureConfigError>()
            || c.is::<crate::nightly::NightlyError>()
    });
    if input {
        2
    } else {
        1
    }
}
