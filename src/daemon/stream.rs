//! `POST /api/v1/sessions/{id}/stream`: the producer's MCAP byte stream (format v1)
//! into a stream session, as the body of one long request (chunked or not).
//!
//! The body is read only as fast as the session takes it: each piece goes into the
//! session's bounded chunk channel ([`crate::source::stream::Inlet`]) and the next is
//! read when there is room, so a producer faster than the pipeline is slowed down by
//! TCP, and nothing it sent is dropped. The route is exempt from `max_body_bytes` and
//! `request_timeout_s` (a session lasts hours); it is bounded otherwise: the bearer
//! token like every POST, one producer per session (409 for a second), and an idle
//! timeout ([`IDLE_S`]) after which a silent producer counts as gone.
//!
//! The answer comes when the session ended: 200 and the session's view when the
//! stream ended with its MCAP footer (`finished`); 422 and the reader's error when the
//! stream broke the format (`failed`) or ended without its footer (`interrupted`);
//! 409 when the session was stopped meanwhile (by `POST .../stop` or shutdown).
//! Whatever the end, the recording holds every message received before it, complete.

use super::api::ApiError;
use super::app::App;
use super::sessions::SessionError;
use crate::pipeline::live::SessionState;
use crate::source::stream::Chunk;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::StreamExt;
use std::sync::Arc;
use std::time::Duration;

/// How the answer to a producer whose session was stopped under it ends (409): a
/// producer (`acquire --to`) tells a partial run from a refusal by it.
pub const STOPPED_WHILE_STREAMING: &str = "everything received before the stop is recorded";

/// A producer that sends nothing for this long, s, is taken as gone: its session ends
/// `interrupted` (a DAQ sends a read every 100 ms; 30 s is a stalled host).
pub const IDLE_S: f64 = 30.0;

/// The handler (`api::sessions::post_stream` routes to it). See the module docs.
pub async fn serve(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    body: Body,
) -> Result<Response, ApiError> {
    let a = app.clone();
    let attach_id = id.clone();
    let (entry, producer) = tokio::task::spawn_blocking(move || a.attach_stream(&attach_id))
        .await
        .map_err(|e| SessionError::Internal(e.to_string()))??;
    let idle = Duration::from_secs_f64(IDLE_S);
    let mut data = body.into_data_stream();
    let mut shutdown = app.shutdown.clone();
    let mut bytes = 0u64;
    let tx = producer.chunks;
    loop {
        let next = tokio::select! {
            biased;
            _ = producer.stopped.recv_async() => None,
            _ = shutdown.wait_for(|v| *v) => break,
            n = tokio::time::timeout(idle, data.next()) => Some(n),
        };
        let Some(next) = next else {
            // The session stopped: the body is read no further, and the decoder, which
            // reads every chunk until this one, records all that was taken.
            let _ = tx
                .send_async(Chunk::Cut("the session was stopped".into()))
                .await;
            break;
        };
        let chunk = match next {
            Err(_) => Chunk::Cut(format!(
                "no bytes for {IDLE_S} s after {bytes} bytes: the producer is taken as gone"
            )),
            Ok(None) => Chunk::End,
            Ok(Some(Err(e))) => {
                Chunk::Cut(format!("the connection broke after {bytes} bytes: {e}"))
            }
            Ok(Some(Ok(b))) => Chunk::Data(Vec::from(b)),
        };
        let last = !matches!(chunk, Chunk::Data(_));
        let len = match &chunk {
            Chunk::Data(b) => b.len() as u64,
            Chunk::End | Chunk::Cut(_) => 0,
        };
        // The session stopped taking (it ended): the rest of the body is not read, and
        // the bytes counted are those handed to the decoder.
        if tx.send_async(chunk).await.is_err() || last {
            break;
        }
        bytes += len;
    }
    drop(tx);
    app.wait_done(&entry).await;
    let view = app.view_entry(&entry);
    let state = entry.shared.snapshot().state;
    let why = view.error.clone().unwrap_or_default();
    match state {
        SessionState::Finished => Ok(Json(view).into_response()),
        SessionState::Stopped => Err(SessionError::Conflict(format!(
            "session {id:?} was stopped while its producer streamed ({bytes} bytes read); {STOPPED_WHILE_STREAMING}"
        ))
        .into()),
        SessionState::Failed | SessionState::Interrupted => Err(SessionError::invalid(format!(
            "session {id:?} {}: {why}",
            state.as_str()
        ))
        .into()),
        SessionState::Running => Err(SessionError::Internal(format!(
            "session {id:?} is still running after its stream ended"
        ))
        .into()),
    }
}
