//! The routes of sessions, `/api/v1/sessions/...`: list, create, one session, its
//! commands, its stop, its event stream (SSE, from the session's live state) and a
//! producer's stream into it. Each asks the session manager (`daemon::sessions`) and
//! answers with what it says.

use super::error::{parse_body, ApiError, ApiResult};
use crate::daemon::app::App;
use crate::daemon::sessions::{CreateSession, PostCommand};
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;
use std::sync::Arc;

pub(super) async fn list_sessions(
    State(app): State<Arc<App>>,
) -> ApiResult<Json<serde_json::Value>> {
    Ok(Json(json!({ "sessions": app.list()? })))
}

pub(super) async fn create_session(
    State(app): State<Arc<App>>,
    body: Bytes,
) -> ApiResult<Response> {
    let req: CreateSession = parse_body(&body)?;
    // Planning a simulation is CPU work: never on a runtime worker.
    let view = tokio::task::spawn_blocking(move || app.create(req))
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    Ok((StatusCode::CREATED, Json(view)).into_response())
}

pub(super) async fn get_session(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    Ok(Json(app.get(&id)?).into_response())
}

pub(super) async fn post_command(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    body: Bytes,
) -> ApiResult<Response> {
    // 404 before 400/422: an unknown session is the first thing wrong.
    app.get(&id)?;
    let cmd: PostCommand = parse_body(&body)?;
    let c = app.command(&id, cmd).await?;
    Ok((StatusCode::ACCEPTED, Json(json!({ "command": c }))).into_response())
}

pub(super) async fn stop_session(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    Ok(Json(app.stop(&id).await?).into_response())
}

pub(super) async fn events(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let entry = match app.entry(&id) {
        Some(e) => e,
        None => {
            app.get(&id)?; // 404 for unknown ids
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!("session {id:?} is not running in this daemon: nothing to follow"),
            ));
        }
    };
    let slot = StreamSlot::take(&app)?;
    let rx = entry.shared.events.subscribe();
    // Subscribed after the session ended: its `state` event went out before this
    // viewer came, and nothing else will. Send the state now and end the stream
    // (the state is set before the event is sent, so none is missed or doubled).
    let ended = Some(entry.shared.snapshot().state)
        .filter(|s| *s != crate::pipeline::live::SessionState::Running);
    let first = serde_json::to_string(&app.view_entry(&entry)).unwrap_or_default();
    // An overdue instrument the request allowed: said to every viewer as it comes,
    // not only inside the report once there is one.
    let overdue: Vec<_> = app
        .overdue_warnings(&entry)
        .into_iter()
        .map(|message| {
            let ev = crate::pipeline::live::LiveEvent::Warning { message };
            Ok::<_, std::convert::Infallible>(
                Event::default()
                    .event("warning")
                    .data(serde_json::to_string(&ev).unwrap_or_default()),
            )
        })
        .collect();
    let shutdown = app.shutdown.clone();
    let shared = entry.shared.clone();
    let initial = futures_util::stream::once(async move {
        Ok::<_, std::convert::Infallible>(Event::default().event("session").data(first))
    });
    let last = futures_util::stream::iter(ended.map(|state| {
        let ev = crate::pipeline::live::LiveEvent::State { state };
        Ok(Event::default()
            .event("state")
            .data(serde_json::to_string(&ev).unwrap_or_default()))
    }));
    let stream = futures_util::stream::unfold(
        (rx, shutdown, shared, ended.is_some()),
        |(mut rx, mut shutdown, shared, ended)| async move {
            use tokio::sync::broadcast::error::RecvError;
            if ended {
                return None;
            }
            loop {
                let r = tokio::select! {
                    r = rx.recv() => Some(r),
                    _ = shutdown.wait_for(|v| *v) => None,
                };
                match r {
                    None | Some(Err(RecvError::Closed)) => return None,
                    // A slow viewer: the oldest events were dropped; count them, go on.
                    Some(Err(RecvError::Lagged(n))) => {
                        shared
                            .viewer_drops
                            .fetch_add(n, std::sync::atomic::Ordering::Relaxed);
                        continue;
                    }
                    Some(Ok(ev)) => {
                        let end = matches!(ev, crate::pipeline::live::LiveEvent::State { .. });
                        let name = match &ev {
                            crate::pipeline::live::LiveEvent::Point { .. } => "point",
                            crate::pipeline::live::LiveEvent::Progress { .. } => "progress",
                            crate::pipeline::live::LiveEvent::Warning { .. } => "warning",
                            crate::pipeline::live::LiveEvent::State { .. } => "state",
                            crate::pipeline::live::LiveEvent::Preview { .. } => "preview",
                        };
                        let data = serde_json::to_string(&ev).unwrap_or_default();
                        return Some((
                            Ok(Event::default().event(name).data(data)),
                            (rx, shutdown, shared, end),
                        ));
                    }
                }
            }
        },
    );
    use futures_util::StreamExt;
    Ok(Sse::new(
        initial
            .chain(futures_util::stream::iter(overdue))
            .chain(last)
            .chain(stream)
            // The slot goes with the stream, however it ends.
            .map(move |e| {
                let _ = &slot;
                e
            }),
    )
    .keep_alive(KeepAlive::default())
    .into_response())
}

/// One of the daemon's [`App::max_event_streams`], held by an open event stream.
struct StreamSlot(Arc<App>);

impl StreamSlot {
    /// A slot, or 503 when every one is taken.
    fn take(app: &Arc<App>) -> Result<StreamSlot, ApiError> {
        use std::sync::atomic::Ordering;
        let most = app.max_event_streams();
        app.event_streams
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < most).then_some(n + 1)
            })
            .map_err(|n| {
                ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    format!("{n} event streams are open, the most this daemon serves at once (half of daemon.max_connections, so that the other requests keep the rest): close one, and follow the session from one page"),
                )
            })?;
        Ok(StreamSlot(app.clone()))
    }
}

impl Drop for StreamSlot {
    fn drop(&mut self) {
        self.0
            .event_streams
            .fetch_sub(1, std::sync::atomic::Ordering::AcqRel);
    }
}

/// A producer's MCAP stream into a stream session: the body is read piece by piece
/// as the pipeline takes it (`daemon::stream`), never whole.
pub(super) async fn post_stream(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    body: axum::body::Body,
) -> ApiResult<Response> {
    crate::daemon::stream::serve(State(app), Path(id), body).await
}
