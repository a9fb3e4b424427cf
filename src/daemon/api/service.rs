//! What the daemon serves of itself: `/healthz` (liveness and the store's health),
//! `/metrics` (the Prometheus text: the daemon's counters, the sessions' figures and,
//! when it is on, the Foxglove live view's) and the operator console's pages
//! (`daemon::console`).

use super::error::{ApiError, ApiResult};
use crate::daemon::app::App;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;
use std::sync::Arc;

/// Liveness and the store's health: 200 `ok`; 200 `degraded` while the central store is
/// unreachable (the station works on, its rows wait in the outbox); 503 `degraded`
/// naming what is wrong with the station's own results store (sessions and recordings
/// go on either way, but a result could be lost). With a central store, `central` says
/// where it stands; with an archive, `archive` (200 `degraded` while an upload fails).
pub(super) async fn healthz(State(app): State<Arc<App>>) -> Response {
    let a = app.clone();
    let (problem, central, archive) = tokio::task::spawn_blocking(move || {
        (a.store_problem(), a.central_figures(), a.archive_figures())
    })
    .await
    .unwrap_or_else(|e| (Some(e.to_string()), None, None));
    let central_json = central.as_ref().map(central_health);
    let archive_json = archive.as_ref().map(archive_health);
    match problem {
        None => {
            let unreachable = central
                .as_ref()
                .is_some_and(|c| c.status.problem().is_some() || c.backlog.is_none())
                || archive
                    .as_ref()
                    .is_some_and(|a| a.status.problem().is_some() || a.backlog.is_none());
            let mut body = json!({
                "status": if unreachable { "degraded" } else { "ok" },
                "version": env!("CARGO_PKG_VERSION"),
            });
            if let Some(c) = central_json {
                body["central"] = c;
            }
            if let Some(a) = archive_json {
                body["archive"] = a;
            }
            Json(body).into_response()
        }
        Some(p) => {
            if !app
                .store_fault_logged
                .swap(true, std::sync::atomic::Ordering::Relaxed)
            {
                tracing::error!(problem = %p, "the results store is unusable");
            }
            let mut body = json!({
                "status": "degraded",
                "version": env!("CARGO_PKG_VERSION"),
                "store": p,
            });
            if let Some(c) = central_json {
                body["central"] = c;
            }
            if let Some(a) = archive_json {
                body["archive"] = a;
            }
            (StatusCode::SERVICE_UNAVAILABLE, Json(body)).into_response()
        }
    }
}

/// `/healthz`'s `central` object.
fn central_health(c: &crate::daemon::app::CentralFigures) -> serde_json::Value {
    json!({
        "target": c.status.target,
        "connected": c.status.connected,
        "error": c.status.problem(),
        "outbox_depth": c.backlog.map(|b| b.depth),
        "outbox_oldest_age_s": c.oldest_age_s,
        "forwarded": c.status.forwarded,
    })
}

/// `/healthz`'s `archive` object.
fn archive_health(a: &crate::daemon::app::ArchiveFigures) -> serde_json::Value {
    json!({
        "target": a.status.target,
        "connected": a.status.connected && !a.status.stalled(),
        "error": a.status.problem(),
        "pending": a.backlog.map(|b| b.depth),
        "oldest_pending_age_s": a.oldest_age_s,
        "uploaded": a.status.uploaded,
        "removed_local": a.status.removed,
        "gone": a.status.gone,
    })
}

pub(super) async fn metrics(State(app): State<Arc<App>>) -> Response {
    let live = app.live_figures();
    let foxglove = app.foxglove.get().map(|f| f.figures());
    let a = app.clone();
    let (central, archive) =
        tokio::task::spawn_blocking(move || (a.central_figures(), a.archive_figures()))
            .await
            .unwrap_or((None, None));
    let text = app
        .metrics
        .render(&live, foxglove.as_ref(), central.as_ref(), archive.as_ref());
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
        .into_response()
}

/// The operator console's first page (`daemon::console`).
pub(super) async fn console_index() -> Response {
    crate::daemon::console::index()
}

/// One file of the operator console (`daemon::console`).
pub(super) async fn console_file(
    State(app): State<Arc<App>>,
    Path(file): Path<String>,
) -> ApiResult<Response> {
    crate::daemon::console::file(&app.config, &file).ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            format!("the console has no file {file:?}"),
        )
    })
}
