//! Crash recovery at start: a recording without an end (the daemon was killed) is
//! rewritten in place as a valid file, keeping the original until the recovered copy
//! is verified; its session is marked `interrupted` and the recording analyzed.

use crate::align::CaptureConfig;
use crate::config::Config;
use crate::format::info::{read_summary, recover};
use crate::store::{RunRow, SessionUpdate, Store};
use std::path::Path;

/// Recovers every incomplete recording in the recordings directory; returns their names.
///
/// A file that cannot be recovered (empty, not MCAP, no `/session`: what a kill in the
/// first instants of a session leaves) is left as it is, logged, and its session marked
/// `interrupted` with the reason: one bad file must not keep the daemon from starting.
pub fn at_start(config: &Config, store: &Store) -> anyhow::Result<Vec<String>> {
    let dir = &config.daemon.recordings_dir;
    let mut recovered = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    names.sort();
    for path in names {
        let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            continue;
        };
        let now = crate::cli::now_ns();
        let (report, error) = match recover_one(&path) {
            Ok(false) => continue,
            Ok(true) => {
                recovered.push(name.clone());
                analyze_into_store(store, &config.capture, &path, &name, now)?;
                (
                    store.get_run(&name)?.map(|r| r.report_json),
                    "the daemon stopped while the session ran; the recording was recovered"
                        .to_string(),
                )
            }
            Err(e) => {
                tracing::error!(recording = %name, error = %format!("{e:#}"), "cannot recover the recording; it is left as it was");
                (
                    None,
                    format!("the daemon stopped while the session ran; the recording could not be recovered: {e:#}"),
                )
            }
        };
        // Sessions that were running when the daemon died, recorded to this file.
        for s in store.sessions_in_state("running")? {
            if s.recording.as_deref() == Some(name.as_str()) {
                store.update_session(&SessionUpdate {
                    id: s.id.clone(),
                    state: "interrupted".into(),
                    updated_ns: now,
                    recording: None,
                    report_json: report.as_ref().map(|r| format!("{{\"format\":\"stagecal-report/1\",\"runs\":[{r}],\"workspace_um\":null}}")),
                    error: Some(error.clone()),
                })?;
            }
        }
    }
    // Any other session left running (no recording) was interrupted too.
    for s in store.sessions_in_state("running")? {
        store.update_session(&SessionUpdate {
            id: s.id,
            state: "interrupted".into(),
            updated_ns: crate::cli::now_ns(),
            recording: None,
            report_json: None,
            error: Some("the daemon stopped while the session ran".into()),
        })?;
    }
    Ok(recovered)
}

/// Recovers one file in place if it has no summary; false when it was complete.
fn recover_one(path: &Path) -> anyhow::Result<bool> {
    if read_summary(path)?.is_some() {
        return Ok(false);
    }
    let tmp = path.with_extension("mcap.recovering");
    let r = match recover(path, &tmp) {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e.into());
        }
    };
    // Verify before replacing: the copy must have a summary and hold what was kept.
    match read_summary(&tmp)? {
        Some(s) if s.stats.as_ref().map(|st| st.message_count) == Some(r.kept) => {
            std::fs::rename(&tmp, path)?;
        }
        _ => {
            let _ = std::fs::remove_file(&tmp);
            anyhow::bail!(
                "{}: the recovered copy did not verify; the original is kept",
                path.display()
            );
        }
    }
    Ok(true)
}

/// Replays a recording with the daemon's capture parameters (those of its live
/// sessions) and stores its run (the cache of `/recordings/{name}/report`).
pub fn analyze_into_store(
    store: &Store,
    capture: &CaptureConfig,
    path: &Path,
    name: &str,
    now: u64,
) -> anyhow::Result<Option<RunRow>> {
    let meta = std::fs::metadata(path)?;
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos() as u64);
    let run = match crate::pipeline::replay::replay_file(path, capture, &|_| {}) {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(recording = %name, error = %e, "cannot analyze the recording");
            return Ok(None);
        }
    };
    let started = session_started(path).unwrap_or(0);
    let row = RunRow::from_run(name, started, meta.len(), mtime, now, &run);
    store.put_run(&row)?;
    Ok(Some(row))
}

fn session_started(path: &Path) -> Option<u64> {
    let mut r = crate::format::FrameReader::open(path).ok()?;
    match r.next()? {
        Ok(crate::model::Frame::Session { session, .. }) => Some(session.started_ns),
        _ => None,
    }
}
