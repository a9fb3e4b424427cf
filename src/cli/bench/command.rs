//! `stagecal bench`: its subcommands and their flags; the figures are `bench`'s.

use std::path::PathBuf;

/// A day, in seconds: the longest any bench runs.
const DAY_S: f64 = 86_400.0;

/// A flag's finite number in `[min, max]` (seconds, minutes or S/s: the unit is the
/// flag's); anything else, `nan` and `inf` too, is a bad flag value (exit 2) before
/// anything runs.
fn seconds_in(min: f64, max: f64) -> impl Fn(&str) -> Result<f64, String> + Clone {
    move |v| match v.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && (min..=max).contains(&x) => Ok(x),
        _ => Err(format!("{v:?} is not a number from {min} to {max}")),
    }
}

/// A flag's count in `[min, max]`.
fn count_in(min: usize, max: usize) -> impl Fn(&str) -> Result<usize, String> + Clone {
    move |v| match v.trim().parse::<usize>() {
        Ok(n) if (min..=max).contains(&n) => Ok(n),
        _ => Err(format!("{v:?} is not a count from {min} to {max}")),
    }
}

/// `stagecal bench` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Twin + recorder throughput at 102.4 kS/s x 5 channels.
    Simulate {
        /// Simulated seconds.
        #[arg(long, default_value_t = 60.0, value_parser = seconds_in(0.001, DAY_S))]
        seconds: f64,
        /// Where to write the recording (default: a temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// The daemon under load: 4 live sessions at 102.4 kS/s x 5 channels with recording,
    /// 200 concurrent GETs, SIGTERM, kill -9 and recovery (a child `stagecal serve`).
    Daemon {
        /// Live sessions at once.
        #[arg(long, default_value_t = 4, value_parser = count_in(1, 64))]
        sessions: usize,
        /// Operator hold per point, s (32 points; 1.5 s gives about 62 s sessions).
        #[arg(long, default_value_t = 1.5, value_parser = seconds_in(0.05, 600.0))]
        hold_s: f64,
        /// Concurrent HTTP connections.
        #[arg(long, default_value_t = 200, value_parser = count_in(1, 10_000))]
        connections: usize,
        /// Length of the HTTP load, s.
        #[arg(long, default_value_t = 30.0, value_parser = seconds_in(0.1, DAY_S))]
        http_seconds: f64,
    },
    /// A long full-rate live session under HTTP polling and SSE viewers that come and
    /// go: the daemon's RSS slope, CPU, dropped samples and viewer drops.
    Soak {
        /// Length of the soak, minutes.
        #[arg(long, default_value_t = 60.0, value_parser = seconds_in(0.1, 24.0 * 60.0))]
        minutes: f64,
        /// SSE viewers connecting and dropping (the last one reads slowly).
        #[arg(long, default_value_t = 4, value_parser = count_in(1, 1_000))]
        viewers: usize,
    },
    /// Replay throughput against the bare decode loop, peak RSS, and the nightly report on
    /// one core and on all.
    Replay {
        /// Length of the big recording, s (600 = 10 minutes, about 300 M samples).
        #[arg(long, default_value_t = 600.0, value_parser = seconds_in(0.001, DAY_S))]
        seconds: f64,
        /// Length of the small recording for the memory comparison, s.
        #[arg(long, default_value_t = 10.0, value_parser = seconds_in(0.001, DAY_S))]
        short_seconds: f64,
        /// Recordings in the nightly report timed on one core and on all.
        #[arg(long, default_value_t = 20, value_parser = count_in(1, 10_000))]
        files: usize,
        /// Length asked of each of those, s (the throughput twin holds each of its
        /// commands at least 0.5 s, so short ones come out longer).
        #[arg(long, default_value_t = 15.0, value_parser = seconds_in(0.001, DAY_S))]
        scaling_seconds: f64,
        /// Where to write the recordings (default: a temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// What one PostgreSQL central store takes: K stations writing at once, and one
    /// station's outbox drained after an outage (rows under stagecal-bench-* stations,
    /// removed at the end; a database with other stations' rows is refused).
    Fleet {
        /// The central store: postgres://USER@HOST[:PORT]/DB (a scratch database).
        #[arg(long)]
        store: String,
        /// Stations writing at once, one figure each.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1, 4, 16], value_parser = count_in(1, 256))]
        stations: Vec<usize>,
        /// Length of each write figure, s.
        #[arg(long, default_value_t = 10.0, value_parser = seconds_in(0.1, DAY_S))]
        seconds: f64,
        /// The outage whose backlog is drained, minutes.
        #[arg(long, default_value_t = 10.0, value_parser = seconds_in(0.1, 24.0 * 60.0))]
        outage_minutes: f64,
    },
    /// How often the ratio's 95 % CI and GUM expanded interval contain the twin's true
    /// ratio over N seeds, without and with the twin's instrument errors.
    Coverage {
        /// Simulated runs (seeds 1..N) per twin set-up.
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        runs: u64,
        /// Twin preset.
        #[arg(long, default_value = "paper-x", value_parser = ["paper-x", "paper-y"])]
        preset: String,
        /// Sample rate, S/s.
        #[arg(long, default_value_t = 2048.0, value_parser = seconds_in(1.0, 1e6))]
        sample_rate: f64,
    },
}

/// Runs a bench subcommand.
pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Simulate { seconds, dir } => super::simulate(*seconds, dir),
        BenchCommand::Replay {
            seconds,
            short_seconds,
            files,
            scaling_seconds,
            dir,
        } => super::replay(*seconds, *short_seconds, *files, *scaling_seconds, dir),
        BenchCommand::Daemon {
            sessions,
            hold_s,
            connections,
            http_seconds,
        } => super::daemon(*sessions, *hold_s, *connections, *http_seconds),
        BenchCommand::Soak { minutes, viewers } => super::soak(*minutes, *viewers),
        BenchCommand::Fleet {
            store,
            stations,
            seconds,
            outage_minutes,
        } => super::fleet::fleet(store, stations, *seconds, *outage_minutes),
        BenchCommand::Coverage {
            runs,
            preset,
            sample_rate,
        } => super::coverage(*runs, preset, *sample_rate),
    }
}
