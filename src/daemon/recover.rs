//! Crash recovery at start: a recording without an end (the daemon was killed) is
//! rewritten in place as a valid file, keeping the original until the recovered copy
//! is verified; its session is marked `interrupted` and the recording analyzed.

use crate::config::Config;
use crate::format::info::{read_summary, recover};
use crate::store::{RunRow, SessionUpdate, Store};
use std::path::Path;

/// Recovers every incomplete recording in the recordings directory; returns their names.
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
        if read_summary(&path)?.is_some() {
            continue;
        }
        let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            continue;
        };
        let tmp = path.with_extension("mcap.recovering");
        let r = recover(&path, &tmp)?;
        // Verify before replacing: the copy must have a summary and hold what was kept.
        match read_summary(&tmp)? {
            Some(s) if s.stats.as_ref().map(|st| st.message_count) == Some(r.kept) => {
                std::fs::rename(&tmp, &path)?;
            }
            _ => {
                let _ = std::fs::remove_file(&tmp);
                anyhow::bail!(
                    "{}: the recovered copy did not verify; the original is kept",
                    path.display()
                );
            }
        }
        recovered.push(name.clone());
        let now = crate::cli::now_ns();
        analyze_into_store(store, &path, &name, now)?;
        // Sessions that were running when the daemon died, recorded to this file.
        for s in store.sessions_in_state("running")? {
            if s.recording.as_deref() == Some(name.as_str()) {
                let report = store.get_run(&name)?.map(|r| r.report_json);
                store.update_session(&SessionUpdate {
                    id: s.id.clone(),
                    state: "interrupted".into(),
                    updated_ns: now,
                    recording: None,
                    report_json: report.map(|r| format!("{{\"format\":\"stagecal-report/1\",\"runs\":[{r}],\"workspace_um\":null}}")),
                    error: Some("the daemon stopped while the session ran; the recording was recovered".into()),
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

/// Replays a recording and stores its run (the cache of `/recordings/{name}/report`).
pub fn analyze_into_store(
    store: &Store,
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
    let run = match crate::pipeline::replay::replay_file(path, &Default::default(), &|_| {}) {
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
