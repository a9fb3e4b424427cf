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

/// Liveness and the store's health: 200 `ok`, or 503 `degraded` naming what is wrong
/// with the results store (sessions and recordings go on either way).
pub(super) async fn healthz(State(app): State<Arc<App>>) -> Response {
    let a = app.clone();
    let problem = tokio::task::spawn_blocking(move || a.store_problem())
        .await
        .unwrap_or_else(|e| Some(e.to_string()));
    match problem {
        None => {
            Json(json!({ "status": "ok", "version": env!("CARGO_PKG_VERSION") })).into_response()
        }
        Some(p) => {
            if !app
                .store_fault_logged
                .swap(true, std::sync::atomic::Ordering::Relaxed)
            {
                tracing::error!(problem = %p, "the results store is unusable");
            }
            (
                StatusCode::SERVICE_UNAVAILABLE,
                Json(json!({
                    "status": "degraded",
                    "version": env!("CARGO_PKG_VERSION"),
                    "store": p,
                })),
            )
                .into_response()
        }
    }
}

pub(super) async fn metrics(State(app): State<Arc<App>>) -> Response {
    let live = app.live_figures();
    let foxglove = app.foxglove.get().map(|f| f.figures());
    let text = app.metrics.render(&live, foxglove.as_ref());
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
