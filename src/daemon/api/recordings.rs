//! The routes of recordings, `/api/v1/recordings/...` and `/api/v1/compare`: the
//! list, a file as it is, its run's report and two runs side by side. A name is
//! checked before any path is made of it, and a recording still being written is
//! refused (409) until its session ended.

use super::error::{ApiError, ApiResult};
use crate::daemon::app::App;
use crate::run::stored::{self, FileStamp};
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;
use std::sync::Arc;

/// A recording name is a bare file name ending in `.mcap` (no separators, no `..`), of
/// a regular file directly in the recordings directory: a symbolic link there is not
/// one (it could name a file anywhere), nor is a directory.
pub(super) fn recording_path(app: &App, name: &str) -> ApiResult<std::path::PathBuf> {
    check_name(name)?;
    let path = app.config.daemon.recordings_dir.join(name);
    if !crate::datadir::inputs::is_own_regular(&path) {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no recording {name:?}"),
        ));
    }
    Ok(path)
}

/// A recording's name: a bare file name ending in `.mcap` (400 otherwise).
fn check_name(name: &str) -> ApiResult<()> {
    let ok = name.ends_with(".mcap")
        && name.len() <= 255
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'-' | b'_'));
    if !ok {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("{name:?} is not a recording name (a file name of letters, digits, '.', '-', '_' ending in .mcap)"),
        ));
    }
    Ok(())
}

/// The recordings, newest first (`daemon::recordings`).
pub(super) async fn list_recordings(
    State(app): State<Arc<App>>,
) -> ApiResult<Json<serde_json::Value>> {
    let a = app.clone();
    let list = tokio::task::spawn_blocking(move || {
        crate::daemon::recordings::list(&a.config.daemon.recordings_dir, &a.headers)
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
    .map_err(|e| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("listing recordings: {e}"),
        )
    })?;
    Ok(Json(json!({ "recordings": list })))
}

/// The recording file itself, streamed as it is read: its `Content-Length`, as
/// `application/octet-stream` with a `Content-Disposition` naming it. Only what
/// `recording_path` accepts; one still being written is a 409, as for its report.
pub(super) async fn recording_file(
    State(app): State<Arc<App>>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    const PIECE: usize = 256 * 1024;
    let path = recording_path(&app, &name)?;
    refuse_while_written(&app, &name)?;
    let shown = name.clone();
    let (file, len) = tokio::task::spawn_blocking(move || -> std::io::Result<_> {
        let f = crate::datadir::inputs::open_regular(&path)?;
        let len = f.metadata()?.len();
        Ok((f, len))
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
    .map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => {
            ApiError::new(StatusCode::NOT_FOUND, format!("no recording {shown:?}"))
        }
        _ => ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("reading {shown}: {e}"),
        ),
    })?;
    // Read on a blocking thread, a piece at a time, at the pace the client takes them;
    // exactly `len` bytes (the Content-Length), whatever the file does meanwhile.
    let (tx, rx) = tokio::sync::mpsc::channel::<std::io::Result<Bytes>>(4);
    tokio::task::spawn_blocking(move || {
        use std::io::Read;
        let mut f = file.take(len);
        loop {
            let mut buf = vec![0u8; PIECE];
            match f.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    buf.truncate(n);
                    if tx.blocking_send(Ok(Bytes::from(buf))).is_err() {
                        break; // the client went away
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    let _ = tx.blocking_send(Err(e));
                    break;
                }
            }
        }
    });
    let body = futures_util::stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|piece| (piece, rx))
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_LENGTH, len.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        axum::body::Body::from_stream(body),
    )
        .into_response())
}

/// A running session of this daemon writes `<id>.mcap`: nothing final to read yet, 409.
/// (Its recorder is finished before its state leaves `running`, so a session seen
/// ended here has a complete file.) So is any name of a file a writer holds (a hard
/// link to a running session's recording: the lock is the file's, not the name's).
pub(super) fn refuse_while_written(app: &App, name: &str) -> ApiResult<()> {
    let path = app.config.daemon.recordings_dir.join(name);
    if crate::datadir::held_by_writer(&path) {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!("{name:?} is still being written (a recorder holds it): ask again when its session ended"),
        ));
    }
    if let Some(entry) = name.strip_suffix(".mcap").and_then(|id| app.entry(id)) {
        let running = entry.shared.snapshot().state == crate::pipeline::live::SessionState::Running;
        if running && entry.recording.as_deref() == Some(name) {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!(
                    "{name:?} is still being written by session {:?} (running): ask again when it ended",
                    entry.id
                ),
            ));
        }
    }
    Ok(())
}

pub(super) async fn recording_report(
    State(app): State<Arc<App>>,
    Path(name): Path<String>,
    axum::extract::RawQuery(query): axum::extract::RawQuery,
) -> ApiResult<Response> {
    let run = match revision_asked(query.as_deref())? {
        None => recording_run(&app, &name).await?,
        Some(k) => revision_run(&app, &name, k).await?,
    };
    // The embedded stage description: pure arithmetic, no file to wait on.
    let report = app
        .finishing()
        .map_err(|e| crate::outcome::sentence(&e))
        .and_then(|f| {
            f.report(vec![run], Vec::new())
                .map_err(|e| crate::outcome::sentence(&e))
        })
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
    Ok(Json(report).into_response())
}

/// `?revision=K`: the revision asked for (`None`: the latest); a repeated, unknown or
/// bad parameter is a 400 naming it.
fn revision_asked(query: Option<&str>) -> ApiResult<Option<u64>> {
    let mut asked = None;
    for pair in query.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let bad = |message: String| {
            ApiError::new(StatusCode::BAD_REQUEST, message).with_field(Some(k.to_string()))
        };
        if k != "revision" {
            return Err(bad(format!(
                "{k:?} is not a parameter of a recording's report (revision)"
            )));
        }
        let n = Some(v)
            .filter(|v| !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|v| v.parse::<u64>().ok())
            .filter(|n| i64::try_from(*n).is_ok())
            .ok_or_else(|| {
                bad(format!(
                    "revision {v:?} is not a revision number (an integer of 0 or more)"
                ))
            })?;
        if asked.replace(n).is_some() {
            return Err(bad("revision is given twice".into()));
        }
    }
    Ok(asked)
}

/// Revision `k` (an analysis's `analyzed_ns`) of a recording's run: the station's own
/// latest or one of its kept revisions (`store::revisions`) when it is that one, else
/// the central store's.
async fn revision_run(app: &Arc<App>, name: &str, k: u64) -> ApiResult<crate::report::RunReport> {
    check_name(name)?;
    let store = app.store.clone();
    let n = name.to_string();
    let internal = |e: String| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e);
    let (own, kept) = tokio::task::spawn_blocking(move || {
        Ok::<_, crate::store::StoreError>((store.get_run(&n)?, store.run_revisions(&n)?))
    })
    .await
    .map_err(|e| internal(e.to_string()))?
    .map_err(|e| internal(e.to_string()))?;
    let found = own
        .filter(|r| r.analyzed_ns == k)
        .map(|r| r.report_json)
        .or_else(|| {
            kept.iter()
                .find(|r| r.analyzed_ns == k)
                .map(|r| r.report_json.clone())
        });
    if let Some(json) = found {
        return serde_json::from_str(&json).map_err(|e| internal(e.to_string()));
    }
    let (Ok(crate::store::StoreTarget::Postgres(url)), Some(station)) =
        (app.config.store.target(), app.store.station().cloned())
    else {
        let known: Vec<String> = kept
            .iter()
            .map(|r| format!("{} (revision {})", r.analyzed_ns, r.revision))
            .collect();
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            if known.is_empty() {
                format!("{name} has no revision {k} here: it has no analysis kept")
            } else {
                format!(
                    "{name} has no revision {k} here; its analyses kept (analyzed_ns): {}",
                    known.join(", ")
                )
            },
        ));
    };
    let n = name.to_string();
    let revisions =
        super::fleet::read_central(url, move |c| c.revisions(station.as_str(), &n)).await?;
    let wanted = i64::try_from(k).unwrap_or(i64::MAX);
    match revisions.iter().find(|(r, _)| *r == wanted) {
        Some((_, json)) => serde_json::from_str(json).map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("revision {k} of {name} is not a report v1 run: {e}"),
            )
        }),
        None => {
            let known: Vec<String> = revisions.iter().map(|(r, _)| r.to_string()).collect();
            Err(ApiError::new(
                StatusCode::NOT_FOUND,
                if known.is_empty() {
                    format!("{name} has no revision in the central store")
                } else {
                    format!(
                        "{name} has no revision {k}; its revisions: {}",
                        known.join(", ")
                    )
                },
            ))
        }
    }
}

/// Two recordings' runs side by side (`analysis::compare`): `?a=NAME&b=NAME`, each as
/// `/recordings/{name}/report` has it (the store's cache, else a replay); the field of
/// a missing, repeated, unknown or bad parameter is named.
pub(super) async fn compare_runs(
    State(app): State<Arc<App>>,
    axum::extract::RawQuery(query): axum::extract::RawQuery,
) -> ApiResult<Json<serde_json::Value>> {
    let bad = |field: &str, message: String| {
        ApiError::new(StatusCode::BAD_REQUEST, message).with_field(Some(field.to_string()))
    };
    let (mut a, mut b) = (None, None);
    for pair in query
        .as_deref()
        .unwrap_or("")
        .split('&')
        .filter(|p| !p.is_empty())
    {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let slot = match k {
            "a" => &mut a,
            "b" => &mut b,
            other => {
                return Err(bad(
                    other,
                    format!("{other:?} is not a parameter of /compare (a, b: recording names)"),
                ))
            }
        };
        if slot.replace(v.to_string()).is_some() {
            return Err(bad(k, format!("{k} is given twice")));
        }
    }
    let mut runs = Vec::new();
    let mut files = Vec::new();
    for (field, name) in [("a", a), ("b", b)] {
        let name =
            name.ok_or_else(|| bad(field, format!("{field}: a recording name is required")))?;
        files.push(app.config.daemon.recordings_dir.join(&name));
        let run = recording_run(&app, &name).await.map_err(|e| {
            let message = format!("{field}: {}", e.message);
            ApiError::new(e.status, message).with_field(Some(field.to_string()))
        })?;
        runs.push(run);
    }
    fn side(r: &crate::report::RunReport) -> crate::analysis::compare::Side<'_> {
        let u = r.uncertainty.as_ref();
        crate::analysis::compare::Side {
            stats: &r.stats,
            ratio: u.and_then(|u| u.ratio.as_ref()),
            stroke_input: u.and_then(|u| u.stroke_um.input.as_ref()),
            stroke_output: u.and_then(|u| u.stroke_um.output.as_ref()),
        }
    }
    // One file under two names is one run: its "difference" would be zero with the
    // uncertainty of two independent runs.
    let same = {
        use std::os::unix::fs::MetadataExt;
        let id = |p: &std::path::Path| std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()));
        id(&files[0]).is_some() && id(&files[0]) == id(&files[1])
    };
    if same {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "b: a and b are the same recording (one file): a comparison needs two runs",
        )
        .with_field(Some("b".into())));
    }
    // What the figures do not say by themselves, said with them.
    let mut warnings = Vec::new();
    if runs[0].axis != runs[1].axis {
        warnings.push(format!(
            "a is a run of the {} axis and b of the {} axis: their difference compares two axes, not one axis twice",
            runs[0].axis, runs[1].axis
        ));
    }
    for (field, r) in [("a", &runs[0]), ("b", &runs[1])] {
        if let Some(why) = r.partial_why() {
            warnings.push(format!("{field} is a PARTIAL run: {why}"));
        }
    }
    let comparison = crate::analysis::compare::compare(side(&runs[0]), side(&runs[1]));
    Ok(Json(json!({
        "a": runs[0],
        "b": runs[1],
        "comparison": comparison,
        "warnings": warnings,
    })))
}

/// The run of one recording: the store's cached analysis of a file of its size and
/// time, else a replay (stored). 400/404 as `recording_path`, 409 while written, 422
/// when it cannot be analyzed.
pub(super) async fn recording_run(
    app: &Arc<App>,
    name: &str,
) -> ApiResult<crate::report::RunReport> {
    let path = recording_path(app, name)?;
    refuse_while_written(app, name)?;
    let app2 = app.clone();
    let name = name.to_string();
    tokio::task::spawn_blocking(
        move || -> Result<crate::report::RunReport, crate::daemon::DaemonError> {
            let stamp = FileStamp::read(&path)?;
            // The store's run stands for a file of this size and time (`run::stored`);
            // a row it cannot use is analysed again, and said.
            match stored::lookup(&app2.store, &name, stamp) {
                Ok(Some(run)) => return Ok(run),
                Ok(None) => {}
                Err(e) => tracing::warn!(
                    recording = %name,
                    error = %crate::outcome::sentence(&e),
                    "the stored run is not used; the recording is analyzed again"
                ),
            }
            let now = crate::clock::now_ns();
            let stored = if app2.store.write_lock_held_elsewhere() {
                Err(crate::daemon::DaemonError::Store(
                    crate::store::StoreError::Waiting { secs: 0.0 },
                ))
            } else {
                crate::daemon::recover::analyze_into_store(
                    &app2.store,
                    &app2.config.capture,
                    &path,
                    &name,
                    now,
                    false,
                )
            };
            match stored {
                Ok(Some(row)) => Ok(serde_json::from_str(&row.report_json)?),
                Ok(None) => Err(crate::daemon::DaemonError::NotAnalyzable(name)),
                // The store cannot take it now (another process holds its lock): the
                // analysis is served all the same, and its storing waits with the
                // daemon's other writes.
                Err(crate::daemon::DaemonError::Store(e)) if e.is_busy() => {
                    let run =
                        crate::pipeline::replay::replay_file(&path, &app2.config.capture, &|_| {})?;
                    app2.pending.keep(
                        crate::daemon::pending::Write::Analyze {
                            recording: name,
                            at_ns: now,
                        },
                        &e,
                    );
                    Ok(run)
                }
                Err(e) => Err(e),
            }
        },
    )
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
    .map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            crate::outcome::sentence(&e),
        )
    })
}
