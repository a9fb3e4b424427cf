//! The bodies of the commands that work on files: `simulate`, `info`, `replay`,
//! `acquire`, `recover`. Each returns an [`Outcome`] (or an error `main` maps to exit
//! 2 or 1); the clap definitions and the dispatch are in the parent module.

use super::{AcquireArgs, ReplayArgs, SimulateArgs};
use crate::clock::now_ns;
use crate::datadir::outputs::Plan;
use crate::format::{self, info, RecorderConfig};
use crate::outcome::{Outcome, Unusable};
use crate::pipeline::simulate::simulate_to;
use crate::render::{Format, Render};
use crate::source::sim::{SimConfig, Simulation};
use anyhow::Context;
use std::path::{Path, PathBuf};

pub(super) fn acquire_cmd(args: &AcquireArgs) -> anyhow::Result<Outcome> {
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
        config.daq.sample_rate_hz = sample_rate_flag(r)?;
    }
    people(&mut config, &args.operator, &args.notes)?;
    config.session.started_ns = now_ns();
    // SIGHUP, SIGINT and SIGTERM stop the session from here on (a terminal closed, a
    // Ctrl-C, a service manager): the recording is finalized either way, never left
    // without its footer.
    crate::outcome::watch_signals();
    let out = match (&args.out, &args.to) {
        (_, Some(url)) => {
            // The daemon runs a stream session's capture with its own `[capture]`: a
            // capture flag or --config here would be silently ignored.
            let mut ignored = args.capture.given();
            if args.config.is_some() {
                ignored.insert(0, "--config");
            }
            if !ignored.is_empty() {
                return Err(Unusable::new(
                    ignored.join(", "),
                    std::io::Error::other(format!(
                        "not used with --to: the daemon at {url} captures the points of a stream session with its own [capture] parameters (set them in its configuration, or record with --out and replay with these flags)"
                    )),
                )
                .into());
            }
            return super::acquire::acquire_to(args, url, config);
        }
        (Some(out), None) => out,
        (None, None) => anyhow::bail!("acquire needs --out FILE or --to URL"),
    };
    let mut plan = Plan::new();
    inputs(&mut plan, &[("--config", &args.config)]);
    check(plan.force(args.force).output("--out", out))?;
    let capture = args.capture.resolve(args.config.as_deref())?;
    let sim = Simulation::new(config)?;
    let planned = sim.commands().count() as u64;
    let total_s = sim.total_samples() as f64 / sim.session().daq.sample_rate_hz;
    let shared = live::Shared::new(Some(planned));
    let name = out.display().to_string();
    let handle = live::spawn(
        name,
        Box::new(crate::source::twin::Twin::new(sim, args.speed)),
        live::LiveOptions {
            record: Some(out.clone()),
            capture,
            recorder: RecorderConfig::default(),
        },
        shared.clone(),
    )?;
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
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .tick_chars(crate::outcome::progress_chars().0)
        .progress_chars(crate::outcome::progress_chars().1),
    );
    rt.block_on(async {
        // The signal is a flag the watch sets (it is never lost between two looks);
        // looked at every tick, so the stop comes within one.
        let mut tick = tokio::time::interval(std::time::Duration::from_millis(100));
        loop {
            tick.tick().await;
            if crate::outcome::interrupted().is_err() {
                let _ = control.send_async(crate::source::live::Control::Stop).await;
                break;
            }
            let s = shared.snapshot();
            bar.set_position(s.progress.points);
            bar.set_message(format!("{:.1}/{:.1} s", s.progress.elapsed_s, total_s));
            if s.state != live::SessionState::Running {
                break;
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
    crate::outln!(
        "{} {}: {} of {} points, {} samples, {:.1} s of data; recording {} bytes",
        res.state.as_str(),
        out.display(),
        snap.progress.points,
        planned,
        snap.progress.samples,
        snap.progress.elapsed_s,
        snap.recorder_bytes
    )?;
    let mut outcome = Outcome::Ok;
    if res.state == live::SessionState::Stopped && snap.progress.points < planned {
        // A session cut short is a result with a warning: the recording is final (and
        // `replay` reads it as a partial run), but it lacks part of its program.
        crate::outcome::warn(&format!(
            "warning: interrupted: {} of {} points captured; {} is finalized and holds a partial run",
            snap.progress.points,
            planned,
            out.display()
        ));
        outcome = Outcome::Warnings;
    }
    if let Some(r) = &res.report {
        crate::out!(
            "{}",
            crate::outcome::for_people(&crate::report::text::render(r))
        )?;
        if r.has_warnings() {
            outcome = Outcome::Warnings;
        }
    }
    Ok(outcome)
}

pub(super) fn replay_cmd(args: &ReplayArgs) -> anyhow::Result<Outcome> {
    // Every output distinct from the others and from every input, before any work.
    let mut plan = Plan::new();
    plan.force(args.force);
    for f in &args.files {
        plan.input("", f);
    }
    inputs(
        &mut plan,
        &[
            ("--config", &args.config),
            ("--stage", &args.finishing.stage),
            ("--instruments", &args.finishing.instruments),
            ("--assets", &args.finishing.assets),
        ],
    );
    // A stream (a device, a FIFO, /dev/stdout) has no file beside it: it gets the
    // whole document, as standard output does; a file gets each part beside it.
    let out_is_stream = args.out.as_deref().is_some_and(|p| {
        matches!(
            crate::datadir::outputs::target(p),
            Ok(crate::datadir::outputs::Target::Stream(_))
        )
    });
    if let Some(out) = &args.out {
        plan.output("--out", out);
        if !out_is_stream {
            for &part in crate::report::Report::parts(args.format) {
                plan.output(&format!("--out ({})", part.what()), &sibling(out, part));
            }
        }
    }
    if let Some(c) = &args.compensation {
        plan.output("--compensation", c);
    }
    check(&plan)?;
    // A signal stops the replays at their next step, and nothing is written.
    crate::outcome::watch_signals();
    let capture = args.capture.resolve(args.config.as_deref())?;
    // A bad stage or instruments file is refused before the replays, not after.
    let finishing = crate::run::Finishing::load(
        args.finishing.stage.as_deref(),
        args.finishing.instruments.as_deref(),
    )?
    .assets(args.finishing.assets.as_deref())?
    .allow_partial(args.finishing.allow_partial)
    .nominal_iso_reference(args.iso_reference == crate::cli::IsoReference::Nominal);
    let Some((report, _fetched)) =
        replay_report(&args.files, &capture, args.threads, &finishing, None)?
    else {
        return Ok(Outcome::Unusable);
    };
    if let Some(path) = &args.compensation {
        let written = chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true);
        // A table asked for that cannot be made is an unusable input (exit 2), before
        // any output: the report alone would pass for the whole job.
        let table = crate::report::compensation::csv(&report, &written).map_err(|e| {
            crate::outcome::Unusable::new(format!("--compensation {}", path.display()), e)
        })?;
        write_out("--compensation", path, &table)?;
    }
    let detail = match args.budget {
        crate::cli::BudgetDetail::Summary => crate::render::Detail::Summary,
        crate::cli::BudgetDetail::Full => crate::render::Detail::Full,
    };
    let mut doc = report.render(args.format, &crate::render::Options { detail })?;
    if args.format == Format::Text {
        doc.main = crate::outcome::for_people(&doc.main);
    }
    match &args.out {
        Some(path) if !out_is_stream => {
            write_out("--out", path, &doc.main)?;
            for &part in crate::report::Report::parts(args.format) {
                let at = sibling(path, part);
                match doc.part(part) {
                    Some(text) => write_out("--out", &at, text)?,
                    // `--force` replaces the whole output: a part this run has not (no
                    // ISO 230-2 figures) must not stay from an earlier one and pass for
                    // this run's. The plan refused an existing one without --force.
                    None => crate::datadir::outputs::remove_earlier(&at)
                        .map_err(|e| Unusable::new(format!("--out {}", at.display()), e))?,
                }
            }
        }
        Some(path) => write_out("--out", path, &doc.whole())?,
        None => crate::out!("{}", doc.whole())?,
    }
    Ok(if report.has_warnings() {
        Outcome::Warnings
    } else {
        Outcome::Ok
    })
}

/// Builds the twin's configuration from a preset, a TOML file and flags.
/// The recordings at `files` replayed with `capture` and finished the one way: the
/// report, and the copies of the URLs among them (kept until the caller is done with
/// the files). `None`: no file could be used (each said why on stderr). Every
/// warning is on stderr, each run's named by its recording: by `names[i]` for the
/// i-th file when `names` are given (one per file, none given twice), else as given.
pub(super) fn replay_report(
    files: &[PathBuf],
    capture: &crate::align::CaptureConfig,
    threads: usize,
    finishing: &crate::run::Finishing,
    names: Option<&[String]>,
) -> anyhow::Result<Option<(crate::report::Report, crate::archive::fetch::Fetched)>> {
    // `s3://` objects copied to a temporary directory that lives until the report is
    // written; `file://` URLs as their paths.
    let fetched = fetch_inputs(files)?;
    let (files, twice) = distinct(&fetched.paths);
    let total: u64 = files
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
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .tick_chars(crate::outcome::progress_chars().0)
        .progress_chars(crate::outcome::progress_chars().1),
    );
    let results =
        crate::pipeline::replay::replay_each(&files, capture, threads, &|b| bar.set_position(b));
    bar.finish_and_clear();
    crate::outcome::interrupted().context("replay stopped; nothing was written")?;
    let mut runs = Vec::new();
    let mut bad = Vec::new();
    let names = names.filter(|n| n.len() == files.len() && twice.is_empty());
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(mut run) => {
                run.recording = match names {
                    Some(n) => n[i].clone(),
                    None => fetched.shown(&run.recording),
                };
                runs.push(run)
            }
            Err(e) => bad.push(fetched.relabel(&e.to_string())),
        }
    }
    if runs.is_empty() {
        // Nothing usable: each file's error, then exit 2.
        for e in &bad {
            crate::outcome::say(tracing::Level::ERROR, &format!("stagecal: error: {e}"));
        }
        return Ok(None);
    }
    let mut warnings = twice;
    warnings.extend(bad.iter().map(|e| format!("not used: {e}")));
    bar.finish_and_clear();
    let mut report = crate::run::assemble(runs, warnings, finishing.allow_partial);
    // Finished first: the asset register adds a run's warnings (an overdue instrument).
    finishing.finish(&mut report)?;
    // Every warning on stderr (exit 3 says they are there), each run's named by its
    // recording, wherever the report goes: a text report on a terminal starts with
    // them too, but a script that keeps stderr must find them there.
    for w in &report.warnings {
        crate::outcome::warn(&format!("warning: {w}"));
    }
    for run in &report.runs {
        for w in &run.stats.warnings {
            crate::outcome::warn(&format!("warning: {}", about(&run.recording, w)));
        }
    }
    Ok(Some((report, fetched)))
}

pub fn sim_config(args: &SimulateArgs) -> anyhow::Result<SimConfig> {
    let mut config = SimConfig::preset(&args.preset)?;
    // The twin's clock starts now, as a device's would: the id is the UTC start, as for
    // `acquire` and the daemon. `--start` (or the config's `[session] started_ns`) fixes
    // it, for bytes that are the same on every run.
    config.session.started_ns = now_ns();
    if let Some(path) = &args.config {
        let text = crate::datadir::inputs::read_config(path)
            .map_err(|e| Unusable::new(format!("--config {}", path.display()), e))?;
        // Layered over "now": a `[session] started_ns` of the file replaces it.
        config = config.merge_toml(&path.display().to_string(), &text)?;
    }
    if let Some(start) = args.start {
        config.session.started_ns = start;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(rate) = args.sample_rate {
        config.daq.sample_rate_hz = sample_rate_flag(rate)?;
    }
    people(&mut config, &args.operator, &args.notes)?;
    config.validate()?;
    Ok(config)
}

/// `--sample-rate` within the twin's one range ([`crate::source::sim::bounds`]), named
/// as the flag it came from.
fn sample_rate_flag(rate: f64) -> Result<f64, crate::source::sim::ConfigError> {
    use crate::source::sim::bounds::{SAMPLE_RATE_HZ, SAMPLE_RATE_WHY};
    let (lo, hi) = SAMPLE_RATE_HZ;
    if rate.is_finite() && (lo..=hi).contains(&rate) {
        Ok(rate)
    } else {
        Err(crate::source::sim::ConfigError::OutOfBounds {
            field: "--sample-rate",
            value: crate::model::Shown(rate).to_string(),
            bound: format!("from {lo} to {hi} S/s ({SAMPLE_RATE_WHY})"),
        })
    }
}

/// `--operator` and `--notes` into the header the twin writes, checked as the
/// daemon checks a session request's (exit 2 naming the flag).
fn people(
    config: &mut SimConfig,
    operator: &Option<String>,
    notes: &Option<String>,
) -> Result<(), Unusable> {
    use crate::model::{check_free_text, NOTES_MAX, OPERATOR_MAX};
    let check = |flag: &str, v: &Option<String>, max, newlines| match v {
        None => Ok(None),
        Some(v) => check_free_text(flag, v, max, newlines).map_err(|e| Unusable::new(flag, e)),
    };
    if operator.is_some() {
        config.session.operator = check("--operator", operator, OPERATOR_MAX, false)?;
    }
    if notes.is_some() {
        config.session.notes = check("--notes", notes, NOTES_MAX, true)?;
    }
    Ok(())
}

pub(super) fn simulate(args: &SimulateArgs) -> anyhow::Result<Outcome> {
    let mut plan = Plan::new();
    plan.force(args.force);
    inputs(&mut plan, &[("--config", &args.config)]);
    plan.output("--out", &args.out);
    if let Some(t) = &args.truth {
        plan.output("--truth", t);
    }
    check(&plan)?;
    // A signal stops the run and removes its temporary file (`simulate_to`).
    crate::outcome::watch_signals();
    let config = sim_config(args)?;
    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (r, sim) = simulate_to(config, &args.out, progress)?;
    if let Some(path) = &args.truth {
        let text = serde_json::to_vec_pretty(sim.truth())?;
        crate::datadir::write_atomic(path, &text)
            .map_err(|e| Unusable::new(format!("--truth {}", path.display()), e))?;
    }
    let rate = r.samples as f64 / r.wall_seconds;
    crate::outln!(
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
    )?;
    Ok(Outcome::Ok)
}

pub(super) fn info_cmd(files: &[PathBuf], format: Format) -> anyhow::Result<Outcome> {
    let fetched = fetch_inputs(files)?;
    let (files, twice) = distinct(&fetched.paths);
    let mut outcome = Outcome::Ok;
    let mut all = Vec::new();
    let mut bad = Vec::new();
    for w in &twice {
        crate::outcome::warn(&format!("warning: {w}"));
        outcome = Outcome::Warnings;
    }
    for f in &files {
        // Every file is read: one that cannot be is named, and the others go on.
        let mut i = match info::info(f) {
            Ok(i) => i,
            Err(e) => {
                bad.push(fetched.relabel(&e.to_string()));
                continue;
            }
        };
        i.path = fetched.shown(&i.path);
        i.problem = i.problem.map(|p| fetched.relabel(&p));
        let f = &PathBuf::from(&i.path);
        if !i.complete {
            outcome = Outcome::Warnings;
            // Said where every exit 3 says why, as well as in the description.
            let why = i.problem.as_deref().unwrap_or("it is not complete");
            crate::outcome::warn(&format!(
                "warning: {}",
                about(&f.display().to_string(), why)
            ));
        }
        // The text of each file as it is read; the JSON of all of them, one array.
        if format == Format::Json {
            all.push(i);
            continue;
        }
        let text = i.render(format, &crate::render::Options::default())?.main;
        crate::out!("{}", crate::outcome::for_people(&text))?;
        if files.len() > 1 {
            crate::outln!()?;
        }
    }
    if format == Format::Json && bad.len() < files.len() {
        crate::out!("{}", crate::render::json(&all)?)?;
    }
    if bad.len() == files.len() {
        for e in &bad {
            crate::outcome::say(tracing::Level::ERROR, &format!("stagecal: error: {e}"));
        }
        return Ok(Outcome::Unusable);
    }
    for e in &bad {
        crate::outcome::warn(&format!("warning: not used: {e}"));
        outcome = Outcome::Warnings;
    }
    Ok(outcome)
}

/// The recordings named by paths and URLs, as local files; an object that cannot be
/// read is an unusable input (exit 2), before any work.
fn fetch_inputs(files: &[PathBuf]) -> anyhow::Result<crate::archive::fetch::Fetched> {
    crate::archive::fetch::inputs(files)
        .map_err(|e| Unusable::new("cannot read a recording from the archive", e).into())
}

/// `files` without repeats (one file by its device and inode: a symbolic or hard link,
/// `./x` and `x` are one; as written when it does not exist), and a warning for each
/// repeat naming it.
fn distinct(files: &[PathBuf]) -> (Vec<PathBuf>, Vec<String>) {
    let mut seen: Vec<(crate::datadir::outputs::Identity, &PathBuf)> = Vec::new();
    let mut out = Vec::new();
    let mut warnings = Vec::new();
    for f in files {
        let key = crate::datadir::outputs::identity(f);
        match seen.iter().find(|(k, _)| *k == key) {
            Some((_, first)) => warnings.push(if *first == f {
                format!("{} is given twice; it is used once", f.display())
            } else {
                format!(
                    "{} is given twice (as {} and as {}); it is used once",
                    std::fs::canonicalize(f)
                        .unwrap_or_else(|_| f.clone())
                        .display(),
                    first.display(),
                    f.display()
                )
            }),
            None => {
                seen.push((key, f));
                out.push(f.clone());
            }
        }
    }
    (out, warnings)
}

/// The file a part of a document goes to beside `--out NAME.csv`: `NAME-tables.csv`,
/// `NAME-iso230.csv`.
fn sibling(path: &Path, part: crate::render::Part) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    path.with_file_name(format!("{stem}{}{ext}", part.suffix()))
}

/// The optional inputs of a command, each under its flag.
fn inputs(plan: &mut Plan, flags: &[(&str, &Option<PathBuf>)]) {
    for (flag, path) in flags {
        if let Some(p) = path {
            plan.input(flag, p);
        }
    }
}

/// A command's outputs that clash with each other or with its inputs, or that are not
/// something an output may be (`datadir::outputs`): unusable (exit 2), nothing written.
pub(super) fn check(plan: &Plan) -> anyhow::Result<()> {
    plan.check()
        .map_err(|c| Unusable::new(c.subject, c.detail).into())
}

/// Writes an output file of `flag` whole or not at all: a crash, a full disk or a second
/// process writing the same file never leaves half a report that could pass for a whole
/// one. A path that cannot be written is an unusable input (exit 2).
fn write_out(flag: &str, path: &Path, text: &str) -> anyhow::Result<()> {
    crate::datadir::write_atomic(path, text.as_bytes())
        .map_err(|e| Unusable::new(format!("{flag} {}", path.display()), e).into())
}

pub(super) fn recover_cmd(
    input: &std::path::Path,
    output: &std::path::Path,
    force: bool,
) -> anyhow::Result<Outcome> {
    // A signal stops the copy and removes its temporary file: OUT is left as it was.
    crate::outcome::watch_signals();
    // Refused (exit 2, nothing written, the input untouched): an output that is the
    // input or not something an output may be, an empty or non-MCAP input, one without a
    // complete message.
    check(
        Plan::new()
            .force(force)
            .input("IN", input)
            .output("OUT", output),
    )?;
    let r = format::recover::recover(input, output).with_context(|| {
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
        Some(p) if r.damaged => {
            crate::outln!(
                "recovered {}: kept {} messages (up to log time {last}), those before the damage",
                output.display(),
                r.kept
            )?;
            // Damage is not a cut: what followed it was in the file and is not in the copy.
            crate::outcome::warn(&format!(
                "warning: {} is damaged ({p}); the messages after the damage were not recovered",
                input.display()
            ));
            return Ok(Outcome::Warnings);
        }
        Some(p) => crate::outln!(
            "recovered {}: kept {} messages (up to log time {last}); the input ended early: {p}",
            output.display(),
            r.kept
        )?,
        None => match &r.summary_damage {
            // The messages were all there; the index to them was not.
            Some(why) => {
                crate::outln!(
                    "recovered {}: kept {} messages (up to log time {last}); the input's summary section was damaged and the copy has a new one",
                    output.display(),
                    r.kept
                )?;
                crate::outcome::warn(&format!(
                    "warning: {}: its summary section is damaged: {why}",
                    input.display()
                ));
                return Ok(Outcome::Warnings);
            }
            None => crate::outln!(
                "recovered {}: kept {} messages (up to log time {last}); the input was already complete",
                output.display(),
                r.kept
            )?,
        },
    }
    Ok(Outcome::Ok)
}

/// A warning about `subject`: `subject: what`, unless `what` already names it first
/// (a reader's error names its file).
fn about(subject: &str, what: &str) -> String {
    if what.starts_with(&format!("{subject}: ")) {
        what.to_string()
    } else {
        format!("{subject}: {what}")
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_warning_names_its_subject_once() {
        assert_eq!(super::about("a.mcap", "truncated"), "a.mcap: truncated");
        assert_eq!(
            super::about("a.mcap", "a.mcap: truncated"),
            "a.mcap: truncated"
        );
        assert_eq!(
            super::about("a.mcap", "a.mcapx: cut"),
            "a.mcap: a.mcapx: cut"
        );
    }
}
