//! `stagecal report`: its flags, and the report of the files they name.

use crate::nightly::command::{DEFAULT_NIGHTS, MAX_NIGHTS};
use crate::nightly::period::{parse_date, parse_span, Period, Span};
use crate::nightly::{NightlyFile, NightlyOptions, NightlySummary};
use chrono::{DateTime, Local, NaiveDate};
use std::path::PathBuf;

/// `stagecal report`.
///
/// A recording belongs to the period by its file modification time (when it was last
/// written: for a live session, its end), so a fresh clone's shipped recordings fall
/// in `--since 24h`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// The local calendar day to report, YYYY-MM-DD (recordings modified on that day).
    #[arg(long, value_parser = parse_date, conflicts_with = "since")]
    pub date: Option<NaiveDate>,
    /// Report the recordings modified in this span ending now: 24h, 12h, 7d (the default
    /// when --date is not given is 24h).
    #[arg(long, value_parser = parse_span)]
    pub since: Option<Span>,
    /// The recordings directory (every *.mcap in it is considered).
    #[arg(long, default_value = "recordings")]
    pub recordings: PathBuf,
    /// The data directory (the results store, which caches the analyses and holds the
    /// history of the trends).
    #[arg(long, default_value = "var")]
    pub data: PathBuf,
    /// Where to write the report: OUT/YYYY-MM-DD/ (the period's last local day).
    #[arg(long, default_value = "reports")]
    pub out: PathBuf,
    /// Files to write, comma-separated: html (index.html), md (report.md), json
    /// (report.json), csv (points.csv), compensation (compensation.csv).
    #[arg(long, value_parser = super::formats::nightly_files(), value_delimiter = ',', default_values_t = NightlyFile::ALL.to_vec())]
    pub format: Vec<NightlyFile>,
    /// Nights of the trends (control charts), ending with the report's date.
    #[arg(long, default_value_t = DEFAULT_NIGHTS, value_parser = clap::value_parser!(u32).range(1..=MAX_NIGHTS as i64))]
    pub nights: u32,
    /// The stage, the instrument figures, partial runs.
    #[command(flatten)]
    pub finishing: super::FinishingArgs,
}

/// The options of the command line at `now`.
pub fn options(args: &ReportArgs, now: &DateTime<Local>) -> NightlyOptions {
    let period = match (&args.date, &args.since) {
        (Some(d), _) => Period::day(&Local, *d),
        (None, Some(span)) => Period::since(now, span),
        (None, None) => Period::since(now, &Span::day()),
    };
    let mut formats = args.format.clone();
    formats.sort();
    formats.dedup();
    NightlyOptions {
        formats,
        nights: args.nights.clamp(1, MAX_NIGHTS),
        stage: args.finishing.stage.clone(),
        instruments: args.finishing.instruments.clone(),
        assets: args.finishing.assets.clone(),
        allow_partial: args.finishing.allow_partial,
        ..NightlyOptions::new(
            period,
            args.recordings.clone(),
            args.data.clone(),
            args.out.clone(),
        )
    }
}

/// `stagecal report`: makes the report and prints what it did. Map the result with
/// [`NightlySummary::outcome`].
pub fn run(args: &ReportArgs) -> anyhow::Result<NightlySummary> {
    // SIGHUP, SIGINT and SIGTERM stop the replays at their next step, and the report
    // is not written (`generate`).
    crate::outcome::watch_signals();
    let now = Local::now();
    // A day after today has nothing to report yet, as the daemon answers (422).
    if let Some(d) = args.date.filter(|d| *d > now.date_naive()) {
        return Err(crate::outcome::Unusable::new(
            format!("--date {d}"),
            std::io::Error::other(format!(
                "is after today ({}): nothing to report yet",
                now.date_naive()
            )),
        )
        .into());
    }
    let mut opts = options(args, &now);
    // `--recordings s3://BUCKET/PREFIX`: the period's objects copied to a temporary
    // directory (kept until the report is written); `file://` as its path.
    let period = opts.period.clone();
    let fetched =
        crate::archive::fetch::directory(&opts.recordings_dir, &|ns| period.contains_ns(ns))
            .map_err(|e| {
                crate::outcome::Unusable::new(
                    format!("--recordings {}", args.recordings.display()),
                    e,
                )
            })?;
    if crate::archive::fetch::is_url(&args.recordings) {
        opts.recordings_shown = Some(args.recordings.display().to_string());
    }
    opts.recordings_dir = fetched.path.clone();
    // A recordings directory that cannot be read is an unusable input (exit 2), not an
    // empty period: nothing is written. (The daemon's scheduled report, which has no
    // one to tell, writes a page naming the problem instead.)
    if let Err(e) = std::fs::read_dir(&opts.recordings_dir) {
        return Err(crate::outcome::Unusable::new(
            format!("--recordings {}", opts.recordings_dir.display()),
            e,
        )
        .into());
    }
    // A bad instruments file is refused before the data directory is touched (`build`
    // reads it again: the daemon's reports come that way).
    if let Some(p) = &opts.instruments {
        crate::run::inputs::instruments(p)
            .map_err(|source| crate::nightly::NightlyError::Instruments { source })?;
    }
    // A data directory that is some other file is a slip to say (a directory that
    // cannot be written is not: the report goes on without the store's cache).
    if std::fs::metadata(&opts.data_dir).is_ok_and(|m| !m.is_dir()) {
        return Err(crate::outcome::Unusable::new(
            format!("--data {}", opts.data_dir.display()),
            std::io::Error::other("is not a directory"),
        )
        .into());
    }
    // The store has one owner: refused while a daemon (or another report) holds it.
    let _owner = crate::datadir::DirLock::acquire_if_writable(&opts.data_dir, "stagecal report")?;
    let summary = crate::nightly::generate(&opts, None, &now)?;
    crate::out!("{}", fetched.relabel(&summary.to_text()))?;
    for w in &summary.warnings {
        crate::outcome::warn(&format!("warning: {}", fetched.relabel(w)));
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: ReportArgs,
    }

    fn parse(a: &[&str]) -> Result<ReportArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("report").chain(a.iter().copied())).map(|c| c.args)
    }

    #[test]
    fn flags_and_their_defaults() {
        let a = parse(&[]).unwrap();
        assert_eq!(a.format, NightlyFile::ALL.to_vec());
        assert_eq!(a.nights, 30);
        assert_eq!(a.recordings, PathBuf::from("recordings"));
        assert_eq!(a.data, PathBuf::from("var"));
        assert_eq!(a.out, PathBuf::from("reports"));
        let now = Local::now();
        let o = options(&a, &now);
        assert_eq!(o.period.kind, crate::nightly::period::PeriodKind::Since);
        assert_eq!(o.period.end, now);
        assert_eq!(o.period.spec, "24h");

        let a = parse(&[
            "--date",
            "2026-12-13",
            "--format",
            "md,json",
            "--nights",
            "7",
        ])
        .unwrap();
        assert_eq!(a.format, vec![NightlyFile::Md, NightlyFile::Json]);
        let o = options(&a, &now);
        assert_eq!(o.period.date.to_string(), "2026-12-13");
        assert_eq!(o.nights, 7);

        assert!(parse(&["--date", "2026-12-13", "--since", "24h"]).is_err());
        assert!(parse(&["--since", "24x"]).is_err());
        assert!(parse(&["--nights", "0"]).is_err());
        assert!(parse(&["--format", "pdf"]).is_err());
        // The file's name and the format's name are one value.
        assert_eq!(
            parse(&["--format", "markdown,md"]).unwrap().format,
            vec![NightlyFile::Md, NightlyFile::Md]
        );
        assert!(parse(&["--date", "13/12/2026"]).is_err());
        // A date quoted with a space is a slip to say, not to read past.
        assert!(parse(&["--date", " 2026-12-13"]).is_err());
    }
}
