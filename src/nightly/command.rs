//! `stagecal report`: the nightly report of a period, written to `OUT/YYYY-MM-DD/`
//! (`index.html`, `report.md`, `report.json`, `points.csv`, `compensation.csv`).
//!
//! [`generate`] is the one entry point of the CLI ([`run`]) and the daemon's scheduler:
//! list the period's recordings, take each run from the store or replay and store it,
//! attach Table 3, build the trends from the store, render and write. [`build`] and
//! [`render`] are its halves, for tests and for callers that write elsewhere. The file
//! is a little over 600 lines: the command's options, its one entry point and the
//! safety checks of the directory it writes change together.

use super::collect::{self, full};
use super::control::BASELINE_NIGHTS;
use super::data::{
    Nightly, NightlyReport, PeriodInfo, RunSource, Trends, GROUPED_BY, LIMITS_RULE, NIGHTLY_FORMAT,
    SELECTED_BY,
};
use super::period::Period;
use super::trend::{build_series, out_of_control};
use super::{ns_of, NightlyError};
use crate::align::CaptureConfig;
use crate::model::Axis;
use crate::render::{Document, Format, Options, Render, RenderError};
use crate::report::Report;
use crate::run::{Finishing, FinishingError};
use crate::store::Store;
use chrono::{DateTime, Days, Local, NaiveDate, SecondsFormat};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A file of the night's report, each one document in one [`Format`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NightlyFile {
    /// `index.html`: the page.
    Html,
    /// `report.md`.
    Md,
    /// `report.json`: report v1 plus `nightly`.
    Json,
    /// `points.csv`: the points of every run.
    Csv,
    /// `compensation.csv`: the compensation table of the latest complete run of each axis.
    Compensation,
}

impl NightlyFile {
    /// Every file.
    pub const ALL: [NightlyFile; 5] = [
        NightlyFile::Html,
        NightlyFile::Md,
        NightlyFile::Json,
        NightlyFile::Csv,
        NightlyFile::Compensation,
    ];

    /// Its name in `stagecal report --format`.
    pub fn name(self) -> &'static str {
        match self {
            NightlyFile::Html => "html",
            NightlyFile::Md => "md",
            NightlyFile::Json => "json",
            NightlyFile::Csv => "csv",
            NightlyFile::Compensation => "compensation",
        }
    }

    /// Other names accepted for it: the format's own name (`markdown`, as `replay
    /// --format` spells it).
    pub fn aliases(self) -> &'static [&'static str] {
        match self {
            NightlyFile::Md => &["markdown"],
            NightlyFile::Html
            | NightlyFile::Json
            | NightlyFile::Csv
            | NightlyFile::Compensation => &[],
        }
    }

    /// The file named `name` or one of its aliases.
    pub fn from_name(name: &str) -> Option<NightlyFile> {
        NightlyFile::ALL
            .into_iter()
            .find(|f| f.name() == name || f.aliases().contains(&name))
    }

    /// What the file holds, for `--help`.
    pub fn about(self) -> &'static str {
        match self {
            NightlyFile::Html => "index.html: the page",
            NightlyFile::Md => "report.md",
            NightlyFile::Json => "report.json: report v1 plus `nightly`",
            NightlyFile::Csv => "points.csv: the points of every run",
            NightlyFile::Compensation => {
                "compensation.csv: the compensation table of the latest complete run of each axis"
            }
        }
    }

    /// Its format.
    pub fn format(self) -> Format {
        match self {
            NightlyFile::Html => Format::Html,
            NightlyFile::Md => Format::Markdown,
            NightlyFile::Json => Format::Json,
            NightlyFile::Csv | NightlyFile::Compensation => Format::Csv,
        }
    }

    /// The file it is written to.
    pub fn file_name(self) -> &'static str {
        match self {
            NightlyFile::Html => "index.html",
            NightlyFile::Md => "report.md",
            NightlyFile::Json => "report.json",
            NightlyFile::Csv => "points.csv",
            NightlyFile::Compensation => "compensation.csv",
        }
    }

    /// Its media type (for the daemon's `GET /api/v1/reports/{date}/{file}`).
    pub fn content_type(self) -> &'static str {
        self.format().content_type()
    }

    /// The file written to `name`, if any.
    pub fn from_file_name(name: &str) -> Option<NightlyFile> {
        NightlyFile::ALL.into_iter().find(|f| f.file_name() == name)
    }
}

impl std::fmt::Display for NightlyFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Default number of nights of the trends.
pub const DEFAULT_NIGHTS: u32 = 30;

/// Most nights `--nights` accepts (ten years).
pub const MAX_NIGHTS: u32 = 3660;

/// What [`generate`] needs.
#[derive(Debug, Clone)]
pub struct NightlyOptions {
    /// The period.
    pub period: Period,
    /// The recordings directory.
    pub recordings_dir: PathBuf,
    /// The data directory (results store), used when [`generate`] gets no store.
    pub data_dir: PathBuf,
    /// The reports directory (the report goes to `out_dir/YYYY-MM-DD/`).
    pub out_dir: PathBuf,
    /// The files to write.
    pub formats: Vec<NightlyFile>,
    /// Nights of the trends.
    pub nights: u32,
    /// Stage description for Table 3 (`None`: the embedded default).
    pub stage: Option<PathBuf>,
    /// Instrument figures for the uncertainty budgets (`None`: the embedded
    /// deploy/instruments.toml). Read first: a bad file is refused before any replay.
    pub instruments: Option<PathBuf>,
    /// The lab's asset register (`None`: none): runs that name their instruments by
    /// serial are budgeted with their certificates' figures. Read first, as above.
    pub assets: Option<PathBuf>,
    /// Capture parameters of the replays.
    pub capture: CaptureConfig,
    /// Partial runs feed the workspace, Table 3 and the trends (`--allow-partial`).
    pub allow_partial: bool,
    /// How the report names the recordings directory (`None`: its path), for one read
    /// from a copy (`--recordings s3://…`).
    pub recordings_shown: Option<String>,
}

impl NightlyOptions {
    /// Options with every format, [`DEFAULT_NIGHTS`], the embedded stage and the
    /// default capture parameters.
    pub fn new(
        period: Period,
        recordings_dir: impl Into<PathBuf>,
        data_dir: impl Into<PathBuf>,
        out_dir: impl Into<PathBuf>,
    ) -> NightlyOptions {
        NightlyOptions {
            period,
            recordings_dir: recordings_dir.into(),
            data_dir: data_dir.into(),
            out_dir: out_dir.into(),
            formats: NightlyFile::ALL.to_vec(),
            nights: DEFAULT_NIGHTS,
            stage: None,
            instruments: None,
            assets: None,
            capture: CaptureConfig::default(),
            allow_partial: false,
            recordings_shown: None,
        }
    }
}

/// What a report run did (printed by the CLI, returned by the daemon's API).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct NightlySummary {
    /// The report's date.
    pub date: String,
    /// The period, for people.
    pub period: String,
    /// The directory written.
    pub dir: PathBuf,
    /// The files written, by name.
    pub files: Vec<String>,
    /// Recordings of the period.
    pub recordings: usize,
    /// Runs taken from the store.
    pub from_store: usize,
    /// Recordings replayed now.
    pub analyzed: usize,
    /// Recordings that could not be used.
    pub failed: usize,
    /// Store problems.
    pub problems: usize,
    /// Out-of-control trend values.
    pub out_of_control: usize,
    /// Warnings of the runs.
    pub run_warnings: usize,
    /// No recording in the period.
    pub nothing_to_report: bool,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// What needs attention, one sentence each (the recordings not usable, the store's
    /// problems, each run's warnings, the out-of-control values): what the command says
    /// on stderr beside its exit status 3. The files and the API say them their own way.
    #[serde(skip)]
    pub warnings: Vec<String>,
}

impl NightlySummary {
    /// The exit status policy: [`crate::outcome::Outcome::Warnings`] when anything needs
    /// attention (a store problem, an unusable recording, a run warning, an
    /// out-of-control value), else `Ok` (also when there was nothing to report).
    pub fn outcome(&self) -> crate::outcome::Outcome {
        if self.problems + self.failed + self.run_warnings + self.out_of_control > 0 {
            crate::outcome::Outcome::Warnings
        } else {
            crate::outcome::Outcome::Ok
        }
    }

    /// What the CLI prints.
    pub fn to_text(&self) -> String {
        let dir = self.dir.display();
        let mut s = if self.nothing_to_report {
            format!(
                "nothing to report for {}: no recording was modified in the period; wrote {dir} saying so ({:.2} s)\n",
                self.period, self.elapsed_s
            )
        } else {
            format!(
                "report {} for {}: {} recording(s), {} from the store, {} analyzed, {} not usable; {:.2} s\n",
                self.date,
                self.period,
                self.recordings,
                self.from_store,
                self.analyzed,
                self.failed,
                self.elapsed_s
            )
        };
        if self.out_of_control + self.problems + self.run_warnings > 0 {
            s.push_str(&format!(
                "needs attention: {} out-of-control value(s), {} store problem(s), {} run warning(s)\n",
                self.out_of_control, self.problems, self.run_warnings
            ));
        }
        s.push_str(&format!("wrote {dir}: {}\n", self.files.join(", ")));
        s
    }
}

/// Why the report has no workspace, `None` when it has one.
pub fn workspace_note(report: &Report) -> Option<String> {
    if report.workspace_um.is_some() {
        return None;
    }
    // The runs the workspace was made from; partial runs left out are named.
    let left_out: Vec<String> = report
        .runs
        .iter()
        .filter(|r| r.is_partial() && !report.partial_allowed())
        .map(|r| {
            format!(
                "the {} run {} is partial and left out: {}",
                r.axis,
                r.recording,
                r.partial_why().unwrap_or_default()
            )
        })
        .collect();
    if !left_out.is_empty() {
        return Some(format!(
            "{} (--allow-partial uses partial runs)",
            left_out.join("; ")
        ));
    }
    let count = |axis: Axis| report.runs.iter().filter(|r| r.axis == axis).count();
    let only = |n: usize, one: &str, axis: &str, other: &str| {
        if n == 1 {
            format!("only {one} {axis} run, no {other} run")
        } else {
            format!("only {axis} runs ({n}), no {other} run")
        }
    };
    Some(match (count(Axis::X), count(Axis::Y)) {
        (0, 0) => "no run".to_string(),
        (nx, 0) => only(nx, "an", "x", "y"),
        (0, ny) => only(ny, "a", "y", "x"),
        _ => {
            let stroke = |axis: Axis| {
                report
                    .runs
                    .iter()
                    .any(|r| r.axis == axis && r.stats.stroke_um.output.is_some_and(f64::is_finite))
            };
            match (stroke(Axis::X), stroke(Axis::Y)) {
                (false, _) => "no x run has an output stroke".to_string(),
                _ => "no y run has an output stroke".to_string(),
            }
        }
    })
}

/// The report of `opts.period` at `now`, reading (and updating) `store`; without a
/// store, the one in `opts.data_dir` is opened (a store that cannot be opened is a
/// problem of the report, which goes on without it). Nothing is written to the
/// reports directory.
pub fn build(
    opts: &NightlyOptions,
    store: Option<&Store>,
    now: &DateTime<Local>,
) -> Result<NightlyReport, NightlyError> {
    // A bad stage or instruments file is refused before anything is replayed or
    // stored.
    let finishing = Finishing::load(opts.stage.as_deref(), opts.instruments.as_deref())
        .map_err(|e| match e {
            FinishingError::Instruments(source) => NightlyError::Instruments { source },
            FinishingError::Stage(e) => NightlyError::Model { source: e.into() },
        })?
        .assets(opts.assets.as_deref())
        .map_err(|source| NightlyError::Assets { source })?
        .allow_partial(opts.allow_partial);
    let mut problems = Vec::new();
    let opened;
    let store = match store {
        Some(s) => Some(s),
        None => match Store::open(&opts.data_dir) {
            Ok(s) => {
                opened = s;
                Some(&opened)
            }
            Err(e) => {
                problems.push(format!(
                    "the results store in {} cannot be opened ({}); every recording was analyzed and the trends show this period only",
                    opts.data_dir.display(),
                    full(&e)
                ));
                None
            }
        },
    };
    let period = &opts.period;
    let recs = match collect::list_recordings(&opts.recordings_dir, period, &mut problems) {
        Ok(r) => r,
        Err(e) => {
            problems.push(format!(
                "the recordings directory {} cannot be read ({e})",
                opts.recordings_dir.display()
            ));
            Vec::new()
        }
    };
    let now_ns = ns_of(now);
    let got = collect::runs(&recs, store, &opts.capture, now_ns, &mut problems);
    let report = finishing
        .report(got.runs, got.warnings)
        .map_err(|e| NightlyError::Model { source: e.into() })?;
    let nights = opts.nights.clamp(1, MAX_NIGHTS);
    let last = period.date;
    let first = last
        .checked_sub_days(Days::new(u64::from(nights - 1)))
        .unwrap_or(NaiveDate::MIN);
    let mtimes: BTreeMap<String, u64> = recs.iter().map(|r| (r.name.clone(), r.mtime_ns)).collect();
    let mut left_out = Vec::new();
    let trend_runs = collect::trend_runs(
        store,
        &report.runs,
        &mtimes,
        (first, last),
        collect::end_ns(period),
        opts.allow_partial,
        &mut left_out,
        &mut problems,
    );
    let series = build_series(&trend_runs, first, last, BASELINE_NIGHTS);
    let ooc = out_of_control(&series);
    let mut seen = std::collections::BTreeSet::new();
    problems.retain(|p| seen.insert(p.clone()));
    let count = |src: RunSource| got.considered.iter().filter(|c| c.source == src).count();
    let fmt = |t: &DateTime<Local>| t.to_rfc3339_opts(SecondsFormat::Secs, false);
    let nightly = Nightly {
        format: NIGHTLY_FORMAT,
        period: PeriodInfo {
            kind: period.kind.as_str(),
            spec: period.spec.clone(),
            start: fmt(&period.start),
            end: fmt(&period.end),
            date: period.date.format("%Y-%m-%d").to_string(),
            selected_by: SELECTED_BY,
        },
        generated_at: fmt(now),
        recordings_dir: opts
            .recordings_shown
            .clone()
            .unwrap_or_else(|| opts.recordings_dir.display().to_string()),
        data_dir: opts.data_dir.display().to_string(),
        from_store: count(RunSource::Store),
        analyzed: count(RunSource::Analyzed),
        failed: count(RunSource::Failed),
        recordings: got.considered,
        problems,
        workspace_note: workspace_note(&report),
        trends: Trends {
            nights,
            first_night: first.format("%Y-%m-%d").to_string(),
            last_night: last.format("%Y-%m-%d").to_string(),
            grouped_by: GROUPED_BY,
            limits: LIMITS_RULE,
            series,
            left_out,
        },
        out_of_control: ooc,
    };
    Ok(NightlyReport { report, nightly })
}

/// The night's report with the period as people read it: the document of the page,
/// `report.md`, `report.json` and `points.csv`.
pub struct Night<'a> {
    /// The report.
    pub report: &'a NightlyReport,
    /// The period, for people.
    pub period_text: &'a str,
    /// The files of the night written with this one (the page links those).
    pub written: &'a [NightlyFile],
}

impl Render for Night<'_> {
    const FORMATS: &'static [Format] = &[Format::Html, Format::Markdown, Format::Json, Format::Csv];

    fn render(&self, format: Format, _: &Options) -> Result<Document, RenderError> {
        // The page and the Markdown are UTF-8 whatever the locale: the core's `um`
        // (coverage, Table 3's notes) is written `µm` there, as everywhere else in them.
        let unicode = |t: String| crate::outcome::spelled(&t, crate::outcome::Charset::Unicode);
        Ok(Document::one(match format {
            Format::Html => unicode(super::page::render(
                self.report,
                self.period_text,
                self.written,
            )),
            Format::Markdown => unicode(super::markdown::render(self.report, self.period_text)),
            Format::Json => crate::render::json(self.report)?,
            Format::Csv => crate::report::csv::points(&self.report.report),
            Format::Text => return Err(RenderError::NoSuchForm(format)),
        }))
    }
}

/// The text of one file of the report; `written` are all the files written with it.
pub fn render(
    r: &NightlyReport,
    file: NightlyFile,
    period_text: &str,
    written: &[NightlyFile],
) -> String {
    let doc = match file {
        NightlyFile::Compensation => Ok(Document::one(crate::report::compensation::nightly_csv(
            &r.report,
            &r.nightly.generated_at,
        ))),
        f => Night {
            report: r,
            period_text,
            written,
        }
        .render(f.format(), &Options::default()),
    };
    // The JSON fails only for maps with non-string keys, which the report has none of
    // (its maps are keyed by roles, unit variants); the file then says so.
    doc.map(|d| d.main)
        .unwrap_or_else(|e| serde_json::json!({ "error": e.to_string() }).to_string() + "\n")
}

/// Writes `text` to `path` through a temporary file in the same directory, so a
/// reader (the daemon serving the file) never sees half a report.
fn write_atomic(path: &Path, text: &str) -> Result<(), NightlyError> {
    crate::datadir::write_atomic(path, text.as_bytes()).map_err(|source| NightlyError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Checks every file of the report before the first is written (the one policy of
/// `datadir::outputs`): none is a recording of the recordings directory, a file of the
/// data directory, `--stage` or `--instruments` (a link planted in the report's
/// directory must not turn a report into an overwrite of a recording), and each is
/// something an output may be. The streams among them (a FIFO a script reads) are
/// opened here, so one that nobody reads refuses the report with nothing written.
/// A night's directory and its files are the report's own: a symbolic link there (the
/// directory, or one of its files) would carry the report's writes elsewhere (for the
/// daemon, outside its `[nightly] out_dir`), so it is refused, naming it.
fn own_night(dir: &Path, formats: &[NightlyFile]) -> Result<(), NightlyError> {
    let linked = |p: &Path| std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_symlink());
    let refuse = |path: PathBuf| {
        NightlyError::Write {
        source: std::io::Error::other(
            "a symbolic link: the nightly report writes only its own files there, never through a link",
        ),
        path,
    }
    };
    if linked(dir) {
        return Err(refuse(dir.to_path_buf()));
    }
    match formats
        .iter()
        .map(|f| dir.join(f.file_name()))
        .find(|p| linked(p))
    {
        Some(p) => Err(refuse(p)),
        None => Ok(()),
    }
}

/// The day's report is remade whole: a file of the night this run does not write (an
/// earlier run's `report.md` when this one writes only the page) would pass for part
/// of it, so it goes. Only the night's own file names, and never through a link (a
/// link is removed itself, its target left alone); a directory of that name is left.
fn remove_stale(dir: &Path, written: &[NightlyFile]) -> Result<(), NightlyError> {
    for f in NightlyFile::ALL
        .into_iter()
        .filter(|f| !written.contains(f))
    {
        let path = dir.join(f.file_name());
        crate::datadir::outputs::remove_earlier(&path)
            .map_err(|source| NightlyError::Write { path, source })?;
    }
    Ok(())
}

fn prepare_outputs(
    opts: &NightlyOptions,
    dir: &Path,
) -> Result<BTreeMap<PathBuf, std::fs::File>, NightlyError> {
    use crate::datadir::outputs::{self, Plan, Target};
    let mut plan = Plan::new();
    // The day's files are the report's own: each run for a day (the schedule, a POST,
    // `report --date` again) remakes that day's report whole, with the runs it now has.
    plan.force(true);
    for d in [&opts.recordings_dir, &opts.data_dir] {
        for entry in std::fs::read_dir(d).into_iter().flatten().flatten() {
            plan.input("", &entry.path());
        }
    }
    for (flag, p) in [
        ("--stage", &opts.stage),
        ("--instruments", &opts.instruments),
        ("--assets", &opts.assets),
    ] {
        if let Some(p) = p {
            plan.input(flag, p);
        }
    }
    let paths: Vec<PathBuf> = opts
        .formats
        .iter()
        .map(|f| dir.join(f.file_name()))
        .collect();
    for p in &paths {
        plan.output("", p);
    }
    plan.check().map_err(|clash| {
        let path = paths
            .iter()
            .find(|p| clash.subject.trim() == p.display().to_string())
            .cloned()
            .unwrap_or_else(|| dir.to_path_buf());
        NightlyError::Write {
            path,
            source: std::io::Error::other(clash.detail),
        }
    })?;
    let mut streams = BTreeMap::new();
    for p in paths {
        let fail = |source| NightlyError::Write {
            path: p.clone(),
            source,
        };
        if let Target::Stream(s) = outputs::target(&p).map_err(|r| fail(r.into()))? {
            let f = outputs::open_stream(&s).map_err(fail)?;
            streams.insert(p, f);
        }
    }
    Ok(streams)
}

/// Makes the report of `opts.period` and writes it to `opts.out_dir/YYYY-MM-DD/`.
pub fn generate(
    opts: &NightlyOptions,
    store: Option<&Store>,
    now: &DateTime<Local>,
) -> Result<NightlySummary, NightlyError> {
    let t0 = Instant::now();
    let r = build(opts, store, now)?;
    // A signal `stagecal report` watches stops it here, with no file of the report
    // written (the daemon, which does not watch them, never stops here).
    crate::outcome::interrupted().map_err(|source| NightlyError::Interrupted { source })?;
    let period_text = opts.period.describe();
    let dir = opts.out_dir.join(&r.nightly.period.date);
    crate::datadir::create_shared_dir(&dir).map_err(|source| NightlyError::Write {
        path: dir.clone(),
        source,
    })?;
    // The plan's refusals first (a link onto an input names the clash), then a link
    // there at all.
    let mut streams = prepare_outputs(opts, &dir)?;
    own_night(&dir, &opts.formats)?;
    let mut files = Vec::new();
    for &format in &opts.formats {
        let path = dir.join(format.file_name());
        let text = render(&r, format, &period_text, &opts.formats);
        match streams.remove(&path) {
            Some(mut f) => {
                use std::io::Write;
                f.write_all(text.as_bytes())
                    .and_then(|()| f.flush())
                    .map_err(|source| NightlyError::Write {
                        path: path.clone(),
                        source,
                    })?
            }
            None => write_atomic(&path, &text)?,
        }
        files.push(format.file_name().to_string());
    }
    remove_stale(&dir, &opts.formats)?;
    let n = &r.nightly;
    let mut warnings: Vec<String> = n
        .recordings
        .iter()
        .filter_map(|c| {
            c.error
                .as_ref()
                .map(|e| format!("{}: not used: {e}", c.name))
        })
        .collect();
    warnings.extend(n.problems.iter().cloned());
    for run in &r.report.runs {
        let name = &run.recording;
        warnings.extend(run.stats.warnings.iter().map(|w| format!("{name}: {w}")));
    }
    warnings.extend(n.out_of_control.iter().map(|o| {
        format!(
            "{} of {} is out of control: {} beyond the limit {}",
            o.title, o.night, o.value, o.limit
        )
    }));
    Ok(NightlySummary {
        date: n.period.date.clone(),
        period: period_text,
        dir,
        files,
        recordings: n.recordings.len(),
        from_store: n.from_store,
        analyzed: n.analyzed,
        failed: n.failed,
        problems: n.problems.len(),
        out_of_control: n.out_of_control.len(),
        run_warnings: r.report.runs.iter().map(|r| r.stats.warnings.len()).sum(),
        nothing_to_report: n.recordings.is_empty(),
        elapsed_s: t0.elapsed().as_secs_f64(),
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_round_trip() {
        for f in NightlyFile::ALL {
            assert_eq!(NightlyFile::from_file_name(f.file_name()), Some(f));
            assert_eq!(NightlyFile::from_name(f.name()), Some(f));
            for a in f.aliases() {
                assert_eq!(NightlyFile::from_name(a), Some(f));
            }
        }
        assert_eq!(NightlyFile::from_file_name("../etc/passwd"), None);
        assert_eq!(NightlyFile::from_name("pdf"), None);
    }
}
