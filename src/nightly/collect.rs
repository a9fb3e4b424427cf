//! The shell of the nightly report: which recordings are in the period, their runs
//! (from the store's cache or replayed now and stored), and the runs of the trend
//! window from the store.
//!
//! The store is a cache and a history, never a reason to stop: a store that cannot be
//! opened, a damaged row or a failed write becomes one sentence of `problems`, and the
//! report goes on (replaying what it cannot take from the store).

use super::data::{Considered, RunSource};
use super::period::Period;
use super::trend::TrendRun;
use super::{local_ns, ns_of};
use crate::align::CaptureConfig;
use crate::report::RunReport;
use crate::run::stored::{self, FileStamp, StoredError};
use crate::store::Store;
use chrono::NaiveDate;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A recording file of the period.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// File name (the store's key).
    pub name: String,
    /// Its path.
    pub path: PathBuf,
    /// Size, bytes.
    pub bytes: u64,
    /// Modification time, ns since the Unix epoch.
    pub mtime_ns: u64,
}

impl Recording {
    /// What the store keys the file's run by.
    pub fn stamp(&self) -> FileStamp {
        FileStamp {
            size: self.bytes,
            mtime_ns: self.mtime_ns,
        }
    }
}

/// An error and its causes, `: `-separated, each once ([`crate::outcome::sentence`]).
pub(crate) fn full(e: &(dyn std::error::Error + 'static)) -> String {
    crate::outcome::sentence(e)
}

/// The `*.mcap` files of `dir` whose modification time is in the period, by name. A
/// file under several names (a hard link, a symlink to a recording in `dir`) is one
/// recording, taken under its first name, the others named in `problems`: counted
/// twice, it would weigh double in the trends.
pub fn list_recordings(
    dir: &Path,
    period: &Period,
    problems: &mut Vec<String>,
) -> std::io::Result<Vec<Recording>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let Ok(entry) = entry else { continue };
        let path = entry.path();
        // Only regular files: a FIFO named *.mcap is no recording and would block.
        if path.extension().is_none_or(|e| e != "mcap")
            || !crate::datadir::inputs::is_regular(&path)
        {
            continue;
        }
        // Follows a symlink: a linked recording counts by its target's time.
        let Ok(meta) = std::fs::metadata(&path) else {
            continue;
        };
        if !meta.is_file() {
            continue;
        }
        let mtime = crate::datadir::inputs::mtime_ns(&meta);
        if !period.contains_ns(mtime) {
            continue;
        }
        // A session still recording it: not a truncated run, a run not over yet.
        if crate::datadir::held_by_writer(&path) {
            problems.push(format!(
                "{} is still being recorded (a live session writes it): left out of this report until its session ends",
                entry.file_name().to_string_lossy()
            ));
            continue;
        }
        use std::os::unix::fs::MetadataExt;
        out.push((
            (meta.dev(), meta.ino()),
            Recording {
                name: entry.file_name().to_string_lossy().into_owned(),
                path,
                bytes: meta.len(),
                mtime_ns: mtime,
            },
        ));
    }
    out.sort_by(|a, b| a.1.name.cmp(&b.1.name));
    let mut first: std::collections::HashMap<(u64, u64), String> = Default::default();
    Ok(out
        .into_iter()
        .filter_map(|(id, rec)| match first.get(&id) {
            Some(name) => {
                problems.push(format!(
                    "{} is the same file as {name} (a link): it is counted once, as {name}",
                    rec.name
                ));
                None
            }
            None => {
                first.insert(id, rec.name.clone());
                Some(rec)
            }
        })
        .collect())
}

/// The runs of the period's recordings.
#[derive(Debug, Clone, Default)]
pub struct Runs {
    /// The usable runs in the order they were made (their sessions' starts; a tie
    /// by recording name); `recording` is the file name.
    pub runs: Vec<RunReport>,
    /// Every recording, with where its run came from.
    pub considered: Vec<Considered>,
    /// Report-level warnings (recordings that could not be used).
    pub warnings: Vec<String>,
}

/// The stored run of `rec` when it stands for the file (`run::stored`); a damaged row
/// is a problem (and the recording is replayed).
fn cached(store: &Store, rec: &Recording, problems: &mut Vec<String>) -> Option<RunReport> {
    match stored::lookup(store, &rec.name, rec.stamp()) {
        Ok(run) => run,
        Err(StoredError::Store(e)) => {
            problems.push(format!(
                "{}: the stored run cannot be read ({}); the recording was analyzed again",
                rec.name,
                full(&e)
            ));
            None
        }
        Err(StoredError::NotARun(e)) => {
            problems.push(format!(
                "{}: the stored run is not a run report ({e}); the recording was analyzed again",
                rec.name
            ));
            None
        }
    }
}

/// The run of every recording: from the store when it has the analysis of the same
/// file, else replayed and stored (`analyzed_ns = now_ns`).
pub fn runs(
    recs: &[Recording],
    store: Option<&Store>,
    capture: &CaptureConfig,
    now_ns: u64,
    problems: &mut Vec<String>,
) -> Runs {
    let mut out = Runs::default();
    let stored: Vec<Option<RunReport>> = recs
        .iter()
        .map(|rec| store.and_then(|s| cached(s, rec, problems)))
        .collect();
    // The recordings without a stored analysis are replayed in parallel, one per core
    // (each replay decodes and aligns on two threads of its own); results keep the
    // recordings' order.
    let todo: Vec<usize> = (0..recs.len()).filter(|i| stored[*i].is_none()).collect();
    let paths: Vec<&Path> = todo.iter().map(|&i| recs[i].path.as_path()).collect();
    let mut replayed: Vec<Option<Result<RunReport, crate::format::FormatError>>> =
        (0..recs.len()).map(|_| None).collect();
    for (i, r) in todo.into_iter().zip(crate::pipeline::replay::replay_each(
        &paths,
        capture,
        0,
        &|_| {},
    )) {
        replayed[i] = Some(r);
    }
    for ((rec, stored), replayed) in recs.iter().zip(stored).zip(replayed.iter_mut()) {
        let modified = local_ns(rec.mtime_ns).to_rfc3339();
        let considered = |source, error| Considered {
            name: rec.name.clone(),
            bytes: rec.bytes,
            modified: modified.clone(),
            source,
            error,
        };
        if let Some(mut run) = stored {
            run.recording = rec.name.clone();
            out.runs.push(run);
            out.considered.push(considered(RunSource::Store, None));
            continue;
        }
        let Some(result) = replayed.take() else {
            continue;
        };
        match result {
            Ok(mut run) => {
                run.recording = rec.name.clone();
                if let Some(store) = store {
                    let row = stored::row(&rec.name, rec.stamp(), now_ns, &run);
                    if let Err(e) = store.put_run(&row, capture) {
                        problems.push(format!(
                            "{}: the run could not be stored ({}); it is in this report but not in the history",
                            rec.name,
                            full(&e)
                        ));
                    }
                }
                out.runs.push(run);
                out.considered.push(considered(RunSource::Analyzed, None));
            }
            Err(e) => {
                let msg = full(&e);
                out.warnings.push(format!("not used: {}: {msg}", rec.name));
                out.considered
                    .push(considered(RunSource::Failed, Some(msg)));
            }
        }
    }
    // A night reads in the order it happened, whatever the files are called (the
    // recordings arrive by name; a stable sort keeps that order within a start).
    out.runs
        .sort_by_key(|r| r.identity.as_ref().map_or(u64::MAX, |i| i.started_ns));
    out
}

/// The runs of the trend window from the store: nights `first ..= last` (the local
/// date of each row's `file_mtime_ns`), modified before `until_ns`. `tonight`'s runs
/// replace the store's rows of the same recording (and stand in for them when the
/// store has none). Damaged rows are problems. Partial runs are left out, each named
/// with why in `left_out`, unless `allow_partial`.
#[allow(clippy::too_many_arguments)]
pub fn trend_runs(
    store: Option<&Store>,
    tonight: &[RunReport],
    tonight_mtimes: &BTreeMap<String, u64>,
    (first, last): (NaiveDate, NaiveDate),
    until_ns: u64,
    allow_partial: bool,
    left_out: &mut Vec<String>,
    problems: &mut Vec<String>,
) -> Vec<TrendRun> {
    let mut partial: BTreeMap<String, String> = BTreeMap::new();
    let mut by_name: BTreeMap<String, TrendRun> = BTreeMap::new();
    let in_window = |mtime: u64| {
        let night = local_ns(mtime).date_naive();
        (mtime < until_ns && first <= night && night <= last).then_some(night)
    };
    if let Some(store) = store {
        match store.list_runs(None, None) {
            Ok(list) => {
                for p in list.problems {
                    problems.push(format!("{p} (left out of the trends)"));
                }
                for row in list.rows {
                    let Some(night) = in_window(row.file_mtime_ns) else {
                        continue;
                    };
                    match serde_json::from_str::<RunReport>(&row.report_json) {
                        Ok(run) if run.is_partial() && !allow_partial => {
                            by_name.remove(&row.recording);
                            partial.insert(
                                row.recording.clone(),
                                run.partial_why().unwrap_or_default(),
                            );
                        }
                        Ok(run) => {
                            partial.remove(&row.recording);
                            by_name.insert(
                                row.recording.clone(),
                                TrendRun::from_run(&row.recording, night, &run),
                            );
                        }
                        Err(e) => problems.push(format!(
                            "run '{}': column report_json: not a run report ({e}) (left out of the trends)",
                            row.recording
                        )),
                    }
                }
            }
            Err(e) => problems.push(format!(
                "the history cannot be listed ({}); the trends show this period only",
                full(&e)
            )),
        }
    }
    for run in tonight {
        let Some(&mtime) = tonight_mtimes.get(&run.recording) else {
            continue;
        };
        if let Some(night) = in_window(mtime) {
            if run.is_partial() && !allow_partial {
                by_name.remove(&run.recording);
                partial.insert(run.recording.clone(), run.partial_why().unwrap_or_default());
                continue;
            }
            partial.remove(&run.recording);
            by_name.insert(
                run.recording.clone(),
                TrendRun::from_run(&run.recording, night, run),
            );
        }
    }
    left_out.extend(
        partial
            .into_iter()
            .map(|(name, why)| format!("{name}: {why}")),
    );
    by_name.into_values().collect()
}

/// The end of `period` in ns (for [`trend_runs`]'s `until_ns`).
pub fn end_ns(period: &Period) -> u64 {
    ns_of(&period.end)
}
