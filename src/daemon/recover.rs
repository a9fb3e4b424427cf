//! Crash recovery at start: a recording without an end (the daemon was killed) is
//! rewritten in place as a valid file ([`recover_in_place`]: a temporary copy, verified,
//! then renamed over it); its session is marked `interrupted` and the recording analyzed.
//!
//! It only touches files no live writer holds (a recorder holds its file's writer lock
//! until the file is final), and runs once the daemon owns its directories
//! ([`crate::datadir::DirLocks`]), so it never rewrites another process's live
//! recording. A file it cannot recover (empty, not MCAP, no complete message) is left
//! untouched, and the log and its session's error say so.

use crate::align::CaptureConfig;
use crate::config::Config;
use crate::daemon::DaemonError;
use crate::format::recover::{recover_in_place, InPlace};
use crate::model::SessionState;
use crate::run::stored::{self, FileStamp};
use crate::store::{RunRow, SessionUpdate, Store};
use std::path::Path;

/// Recovers every incomplete recording in the recordings directory; returns their names.
///
/// A file that cannot be recovered (empty, not MCAP, no complete message: what a kill
/// in the first instants of a session leaves) is left untouched, logged, and its
/// session marked `interrupted` with the reason: one bad file must not keep the daemon
/// from starting. A file a live writer holds is skipped (and logged).
pub fn at_start(config: &Config, store: &Store) -> Result<Vec<String>, DaemonError> {
    let dir = &config.daemon.recordings_dir;
    let mut recovered = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        // A FIFO (or any other special file) named *.mcap is no recording, and opening
        // one would block the start for ever. A symbolic link is not rewritten either:
        // recovery writes in place, and through a link it would write outside the
        // recordings directory.
        .filter(|p| {
            let own = crate::datadir::inputs::is_own_regular(p);
            if !own && crate::datadir::inputs::is_regular(p) {
                tracing::warn!(recording = %p.display(), "a symbolic link is not one of the daemon's recordings; recovery leaves it alone");
            }
            own
        })
        .collect();
    names.sort();
    for path in names {
        let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            continue;
        };
        let now = crate::clock::now_ns();
        let (report, error) = match recover_in_place(&path) {
            Ok(InPlace::Complete) => {
                // A complete recording whose session is still `running`: the daemon
                // stopped (or its last write failed) after the recording's end and
                // before the session's result was stored. The recording is whole, so
                // the session gets its run, not only the word `interrupted`.
                let orphaned = store
                    .sessions_in_state(SessionState::Running.as_str())?
                    .iter()
                    .any(|s| s.recording.as_deref() == Some(name.as_str()));
                if !orphaned {
                    continue;
                }
                let run = match store.get_run(&name)? {
                    Some(r) => Some(r),
                    None => analyze_into_store(store, &config.capture, &path, &name, now, false)?,
                };
                (
                    run.map(|r| r.report_json),
                    "the daemon stopped before the session's result was stored; its recording is complete and was analyzed"
                        .to_string(),
                )
            }
            Ok(InPlace::Held) => {
                tracing::warn!(recording = %name, "a live writer holds the recording; recovery leaves it alone");
                continue;
            }
            Ok(InPlace::Recovered(_)) => {
                recovered.push(name.clone());
                analyze_into_store(store, &config.capture, &path, &name, now, true)?;
                (
                    store.get_run(&name)?.map(|r| r.report_json),
                    "the daemon stopped while the session ran; the recording was recovered"
                        .to_string(),
                )
            }
            Err(e) => {
                tracing::error!(recording = %name, error = %crate::outcome::sentence(&e), "cannot recover the recording; it is left untouched");
                (
                    None,
                    format!("the daemon stopped while the session ran; the recording could not be recovered and was left untouched: {}", crate::outcome::sentence(&e)),
                )
            }
        };
        // Sessions that were running when the daemon died, recorded to this file.
        for s in store.sessions_in_state(SessionState::Running.as_str())? {
            if s.recording.as_deref() == Some(name.as_str()) {
                store.update_session(&SessionUpdate {
                    id: s.id.clone(),
                    state: SessionState::Interrupted.as_str().into(),
                    updated_ns: now,
                    recording: None,
                    report_json: report.as_ref().map(|r| format!("{{\"format\":\"stagecal-report/1\",\"runs\":[{r}],\"workspace_um\":null}}")),
                    error: Some(error.clone()),
                })?;
            }
        }
    }
    // Any other session left running (no recording) was interrupted too.
    for s in store.sessions_in_state(SessionState::Running.as_str())? {
        store.update_session(&SessionUpdate {
            id: s.id,
            state: SessionState::Interrupted.as_str().into(),
            updated_ns: crate::clock::now_ns(),
            recording: None,
            report_json: None,
            error: Some("the daemon stopped while the session ran".into()),
        })?;
    }
    Ok(recovered)
}

/// Replays a recording with the daemon's capture parameters (those of its live
/// sessions) and stores its run (the cache of `/recordings/{name}/report`).
pub fn analyze_into_store(
    store: &Store,
    capture: &CaptureConfig,
    path: &Path,
    name: &str,
    now: u64,
    recovered: bool,
) -> Result<Option<RunRow>, DaemonError> {
    let stamp = FileStamp::read(path)?;
    let mut run = match crate::pipeline::replay::replay_file(path, capture, &|_| {}) {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(recording = %name, error = %e, "cannot analyze the recording");
            return Ok(None);
        }
    };
    if recovered {
        // The rewritten file reads as whole: say that it is what a crash left.
        run.mark_recovered();
    }
    store_run(store, capture, stamp, name, now, &run).map(Some)
}

/// Stores `run` as the run of the recording `name` whose file `stamp` describes,
/// analysed with `capture` (a revision of its own when it differs from the newest).
pub fn store_run(
    store: &Store,
    capture: &CaptureConfig,
    stamp: FileStamp,
    name: &str,
    now: u64,
    run: &crate::report::RunReport,
) -> Result<RunRow, DaemonError> {
    let row = stored::row(name, stamp, now, run);
    store.put_run(&row, capture)?;
    Ok(row)
}
