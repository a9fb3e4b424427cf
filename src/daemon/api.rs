//! The HTTP API (axum, JSON, under `/api/v1`). Every error is a JSON object
//! `{"error": {"status": N, "message": "..."}}` with the right status: 400 malformed
//! request, 401 missing or wrong token, 403 a cross-site request, 404 unknown resource,
//! 409 wrong state, 413 body too large, 415 a body not of the route's media type, 421 a
//! `Host` the daemon does not serve (`super::guard`), 422 a well-formed request that
//! cannot be done. A 400 or 422 caused by one field of the request body names it in
//! `error.field` (a dotted path, `source.speed`, `source.targets_um[3]`), so that a
//! form can show the message next to that field. Paths never leave the recordings directory: a recording name is a
//! bare file name ending in `.mcap`.

use super::app::App;
use super::sessions::{CreateSession, PostCommand, SessionError};
use crate::run::stored::{self, FileStamp};
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, MatchedPath, Path, Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::json;
use std::sync::Arc;

/// An API error.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    message: String,
    field: Option<String>,
}

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError {
            status,
            message: message.into(),
            field: None,
        }
    }

    /// The field the error is about. An empty name (a body's `""` key, a query's
    /// `=value`) names no field a page could place: the message says it instead.
    fn with_field(mut self, field: Option<String>) -> Self {
        self.field = field.filter(|f| !f.is_empty());
        self
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut error = json!({ "status": self.status.as_u16(), "message": self.message });
        if let Some(f) = self.field {
            error["field"] = json!(f);
        }
        (self.status, Json(json!({ "error": error }))).into_response()
    }
}

impl From<SessionError> for ApiError {
    fn from(e: SessionError) -> Self {
        let (status, field) = match &e {
            SessionError::NotFound(_) => (StatusCode::NOT_FOUND, None),
            SessionError::Conflict(_) => (StatusCode::CONFLICT, None),
            SessionError::Invalid { field, .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, field.clone())
            }
            SessionError::Internal(_) => (StatusCode::INTERNAL_SERVER_ERROR, None),
        };
        ApiError::new(status, e.to_string()).with_field(field)
    }
}

type ApiResult<T> = Result<T, ApiError>;

/// The router of the daemon; `guard` says which requests it answers at all.
pub fn router(app: Arc<App>, guard: super::guard::Guard) -> Router {
    let limit = app.config.daemon.max_body_bytes;
    let timeout = std::time::Duration::from_secs_f64(app.config.daemon.request_timeout_s);
    // On the mutating method routers only (`route_layer` of a `MethodRouter` wraps its
    // handlers, not its 405 fallback): an undeclared method is 405, token or not.
    let auth = middleware::from_fn_with_state(app.clone(), auth);
    let stream_auth = auth.clone();
    Router::new()
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .route(
            "/api/v1/sessions",
            get(list_sessions)
                .post(create_session)
                .route_layer(auth.clone()),
        )
        .route("/api/v1/sessions/{id}", get(get_session))
        .route("/api/v1/sessions/{id}/events", get(events))
        .route(
            "/api/v1/sessions/{id}/commands",
            post(post_command).route_layer(auth.clone()),
        )
        .route(
            "/api/v1/sessions/{id}/stop",
            post(stop_session).route_layer(auth.clone()),
        )
        .route("/api/v1/recordings", get(list_recordings))
        .route("/api/v1/recordings/{name}", get(recording_file))
        .route("/api/v1/recordings/{name}/report", get(recording_report))
        .route("/api/v1/compare", get(compare_runs))
        .route(
            "/api/v1/reports",
            get(list_reports).post(make_report).route_layer(auth),
        )
        .route("/api/v1/reports/{date}", get(report_page_redirect))
        .route("/api/v1/reports/{date}/", get(report_page))
        .route("/api/v1/reports/{date}/{file}", get(report_file))
        // The operator console (`super::console`): pages and their assets, embedded.
        .route("/", get(console_index))
        .route("/console/{file}", get(console_file))
        .fallback(fallback)
        .layer(DefaultBodyLimit::max(limit))
        // Bounds the time one request takes, reading its body included (a client that
        // never finishes its body holds nothing past it). Event streams are not cut:
        // their response starts at once and streams after.
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(
            StatusCode::SERVICE_UNAVAILABLE,
            timeout,
        ))
        // After the two layers above, so neither applies: a producer's stream is one
        // request as long as its session (`super::stream` says what bounds it).
        .route(
            "/api/v1/sessions/{id}/stream",
            post(post_stream).route_layer(stream_auth),
        )
        // On every route and the fallback, present and future: the Host, Origin and
        // Content-Type checks come before anything else runs (inside `count`, so the
        // refusals are counted).
        .layer(middleware::from_fn_with_state(Arc::new(guard), guarded))
        .layer(middleware::from_fn_with_state(app.clone(), count))
        .with_state(app)
}

async fn fallback(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no route for {method} {}", uri.path()),
    )
}

/// Counts requests by route and status; turns axum's plain-text rejections into JSON.
async fn count(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "(unmatched)".to_string(), |m| m.as_str().to_string());
    let res = next.run(req).await;
    let status = res.status();
    app.metrics.http(&route, status.as_u16());
    let is_json = res
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.starts_with("application/json")
                || v.starts_with("text/event-stream")
                || v.starts_with("text/plain; version=0.0.4")
        });
    if (status.is_client_error() || status.is_server_error()) && !is_json {
        let body = axum::body::to_bytes(res.into_body(), 64 * 1024)
            .await
            .unwrap_or_default();
        let msg = String::from_utf8_lossy(&body).trim().to_string();
        let msg = match (msg.is_empty(), status) {
            // axum's text says only "length limit exceeded": state the limit.
            (_, StatusCode::PAYLOAD_TOO_LARGE) => format!(
                "the request body is larger than daemon.max_body_bytes = {} bytes",
                app.config.daemon.max_body_bytes
            ),
            (false, _) => msg,
            // The timeout layer answers with an empty 503.
            (true, StatusCode::SERVICE_UNAVAILABLE) => format!(
                "the request did not complete within daemon.request_timeout_s = {} s",
                app.config.daemon.request_timeout_s
            ),
            (true, _) => status.to_string(),
        };
        return ApiError::new(status, msg).into_response();
    }
    res
}

/// Refuses what `super::guard` refuses: a `Host` not served (421), a foreign `Origin`
/// (403), a body of another media type (415).
async fn guarded(
    State(guard): State<Arc<super::guard::Guard>>,
    req: Request,
    next: Next,
) -> Response {
    let route = req.extensions().get::<MatchedPath>().map(|m| m.as_str());
    if let Err((status, message)) = guard.check(req.method(), route, req.uri(), req.headers()) {
        return ApiError::new(status, message).into_response();
    }
    next.run(req).await
}

/// With `auth_token` set, every mutating request needs `Authorization: Bearer <token>`.
async fn auth(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    if let Some(token) = &app.config.daemon.auth_token {
        let mutating = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
        if mutating {
            // The scheme is case-insensitive (RFC 7235 section 2.1); the token is not.
            let given = req
                .headers()
                .get(header::AUTHORIZATION)
                .map(|v| v.to_str().ok().and_then(bearer_token));
            let why = match given {
                None => Some("this request changes state: send Authorization: Bearer <token>"),
                Some(None) => Some(
                    "the Authorization header is not `Bearer <token>`: this request changes state and needs the daemon's token",
                ),
                Some(Some(t)) if !constant_time_eq(t.as_bytes(), token.as_bytes()) => {
                    Some("the token in Authorization: Bearer is not the daemon's auth_token")
                }
                Some(Some(_)) => None,
            };
            if let Some(why) = why {
                return ApiError::new(StatusCode::UNAUTHORIZED, why).into_response();
            }
        }
    }
    next.run(req).await
}

/// The token of an `Authorization: Bearer <token>` value, the scheme in any case.
fn bearer_token(v: &str) -> Option<&str> {
    let (scheme, token) = v.split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then_some(token)
}

/// Equal, in a time that says nothing of the token: the SHA-256 digests of both are
/// compared whole (32 bytes whatever the lengths), so neither where a guess differs nor
/// how long the token is shows in the answer's time.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    use sha2::Digest;
    let (da, db) = (sha2::Sha256::digest(a), sha2::Sha256::digest(b));
    da.iter()
        .zip(db.iter())
        .fold(0u8, |acc, (x, y)| acc | (x ^ y))
        == 0
}

/// Parses a JSON body: 400 when it is not JSON, 422 when it is JSON of the wrong shape.
fn parse_body<T: serde::de::DeserializeOwned>(body: &Bytes) -> ApiResult<T> {
    if body.is_empty() {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            "the request needs a JSON body",
        ));
    }
    // Two steps: serde_json's error category alone is not the line between the two
    // (a number where an enum is expected, `{"kind": 1}`, is classified as a syntax
    // error), so JSON is parsed first (400) and its shape checked second (422).
    let value: serde_json::Value = serde_json::from_slice(body).map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("request body is not JSON: {e}"),
        )
    })?;
    serde_path_to_error::deserialize(value).map_err(|e| {
        let field = field_of(&e);
        let why = plain_expectation(&e.inner().to_string());
        let message = match &field {
            Some(f) => format!("{f}: {why}"),
            None => format!("request body: {why}"),
        };
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message).with_field(field)
    })
}

/// The request field a shape error is about, as a dotted path (`source.seed`,
/// `source.targets_um[2]`); `None` for the body as a whole (`[1, 2]`, whose elements
/// are no fields). A missing field is reported at its parent, and so is an unknown one
/// when the object decides by its tag which fields it has (`SourceSpec`, by `kind`), so
/// their name is taken from serde's message; an unknown key a struct refuses as it
/// reads it is in the path already.
fn field_of(e: &serde_path_to_error::Error<serde_json::Error>) -> Option<String> {
    let path = e.path().to_string();
    if path.starts_with('[') {
        return None;
    }
    let parent = if path == "." { "" } else { path.as_str() };
    let message = e.inner().to_string();
    let named = ["missing field `", "unknown field `"]
        .iter()
        .find_map(|p| message.strip_prefix(p))
        .and_then(|rest| rest.split('`').next());
    match (parent, named) {
        (p, Some(m)) if p == m || p.ends_with(&format!(".{m}")) => Some(p.to_string()),
        ("", Some(m)) => Some(m.to_string()),
        (p, Some(m)) => Some(format!("{p}.{m}")),
        ("", None) => None,
        (p, None) => Some(p.to_string()),
    }
}

/// serde's type names in an error, in the words of the API's documentation: "expected
/// u64" says nothing to a lab engineer who typed a seed of -3.
fn plain_expectation(message: &str) -> String {
    const WORDS: [(&str, &str); 4] = [
        (
            "expected u64",
            "expected a whole number from 0 to 18446744073709551615",
        ),
        (
            "expected u32",
            "expected a whole number from 0 to 4294967295",
        ),
        ("expected f64", "expected a number"),
        ("expected a boolean", "expected true or false"),
    ];
    WORDS
        .iter()
        .fold(message.to_string(), |m, (from, to)| m.replace(from, to))
}

/// Liveness and the store's health: 200 `ok`, or 503 `degraded` naming what is wrong
/// with the results store (sessions and recordings go on either way).
async fn healthz(State(app): State<Arc<App>>) -> Response {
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

async fn metrics(State(app): State<Arc<App>>) -> Response {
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

async fn list_sessions(State(app): State<Arc<App>>) -> ApiResult<Json<serde_json::Value>> {
    Ok(Json(json!({ "sessions": app.list()? })))
}

async fn create_session(State(app): State<Arc<App>>, body: Bytes) -> ApiResult<Response> {
    let req: CreateSession = parse_body(&body)?;
    // Planning a simulation is CPU work: never on a runtime worker.
    let view = tokio::task::spawn_blocking(move || app.create(req))
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    Ok((StatusCode::CREATED, Json(view)).into_response())
}

async fn get_session(State(app): State<Arc<App>>, Path(id): Path<String>) -> ApiResult<Response> {
    Ok(Json(app.get(&id)?).into_response())
}

async fn post_command(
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

async fn stop_session(State(app): State<Arc<App>>, Path(id): Path<String>) -> ApiResult<Response> {
    Ok(Json(app.stop(&id).await?).into_response())
}

async fn events(State(app): State<Arc<App>>, Path(id): Path<String>) -> ApiResult<Response> {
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
    let rx = entry.shared.events.subscribe();
    // Subscribed after the session ended: its `state` event went out before this
    // viewer came, and nothing else will. Send the state now and end the stream
    // (the state is set before the event is sent, so none is missed or doubled).
    let ended = Some(entry.shared.snapshot().state)
        .filter(|s| *s != crate::pipeline::live::SessionState::Running);
    let first = serde_json::to_string(&app.view_entry(&entry)).unwrap_or_default();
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
    Ok(Sse::new(initial.chain(last).chain(stream))
        .keep_alive(KeepAlive::default())
        .into_response())
}

/// A producer's MCAP stream into a stream session: the body is read piece by piece
/// as the pipeline takes it (`super::stream`), never whole.
async fn post_stream(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    body: axum::body::Body,
) -> ApiResult<Response> {
    super::stream::serve(State(app), Path(id), body).await
}

/// A recording name is a bare file name ending in `.mcap` (no separators, no `..`), of
/// a regular file directly in the recordings directory: a symbolic link there is not
/// one (it could name a file anywhere), nor is a directory.
fn recording_path(app: &App, name: &str) -> ApiResult<std::path::PathBuf> {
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
    let path = app.config.daemon.recordings_dir.join(name);
    if !crate::datadir::inputs::is_own_regular(&path) {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no recording {name:?}"),
        ));
    }
    Ok(path)
}

/// The recordings, newest first (`super::recordings`).
async fn list_recordings(State(app): State<Arc<App>>) -> ApiResult<Json<serde_json::Value>> {
    let a = app.clone();
    let list = tokio::task::spawn_blocking(move || {
        super::recordings::list(&a.config.daemon.recordings_dir, &a.headers)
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
async fn recording_file(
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
fn refuse_while_written(app: &App, name: &str) -> ApiResult<()> {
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

async fn recording_report(
    State(app): State<Arc<App>>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let run = recording_run(&app, &name).await?;
    // The embedded stage description: pure arithmetic, no file to wait on.
    let report = crate::run::Finishing::load(None, None)
        .map_err(|e| crate::outcome::sentence(&e))
        .and_then(|f| {
            f.report(vec![run], Vec::new())
                .map_err(|e| crate::outcome::sentence(&e))
        })
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
    Ok(Json(report).into_response())
}

/// Two recordings' runs side by side (`analysis::compare`): `?a=NAME&b=NAME`, each as
/// `/recordings/{name}/report` has it (the store's cache, else a replay); the field of
/// a missing, repeated, unknown or bad parameter is named.
async fn compare_runs(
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
async fn recording_run(app: &Arc<App>, name: &str) -> ApiResult<crate::report::RunReport> {
    let path = recording_path(app, name)?;
    refuse_while_written(app, name)?;
    let app2 = app.clone();
    let name = name.to_string();
    tokio::task::spawn_blocking(move || -> anyhow::Result<crate::report::RunReport> {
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
        let row = super::recover::analyze_into_store(
            &app2.store,
            &app2.config.capture,
            &path,
            &name,
            crate::clock::now_ns(),
            false,
        )?
        .ok_or_else(|| anyhow::anyhow!("{name}: the recording cannot be analyzed"))?;
        Ok(serde_json::from_str(&row.report_json)?)
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
    .map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            crate::outcome::sentence(&*e),
        )
    })
}

fn reports(app: &App) -> ApiResult<&crate::nightly::Reports> {
    app.reports.get().ok_or_else(|| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "the nightly reports are not set up",
        )
    })
}

async fn list_reports(State(app): State<Arc<App>>) -> ApiResult<Json<serde_json::Value>> {
    let r = reports(&app)?;
    Ok(Json(
        json!({ "reports": r.list(), "running": r.is_running() }),
    ))
}

/// Makes a report now: no body (or `{}`) the 24 hours ending now, else the `date` and
/// `period` asked for (`super::reports`).
async fn make_report(State(app): State<Arc<App>>, body: Bytes) -> ApiResult<Response> {
    use super::reports::{ReportRequest, RequestError};
    use crate::nightly::scheduler::RunNowError;
    let r = reports(&app)?;
    let job = ReportRequest::parse(&body)
        .and_then(|req| req.job(&r.now(), r.config().at.time()))
        .map_err(|e| match e {
            RequestError::Malformed { message, field } => {
                ApiError::new(StatusCode::BAD_REQUEST, message).with_field(field)
            }
            RequestError::Unprocessable { message, field } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message).with_field(field)
            }
        })?;
    match r.run_job_now(job).await {
        Ok(summary) => Ok((StatusCode::CREATED, Json(summary)).into_response()),
        Err(e @ RunNowError::Busy { .. }) => {
            Err(ApiError::new(StatusCode::CONFLICT, e.to_string()))
        }
        Err(e) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            e.to_string(),
        )),
    }
}

/// The documented shape of a report date, `^[0-9]{4}-[0-9]{2}-[0-9]{2}$`.
fn date_shaped(date: &str) -> bool {
    let b = date.as_bytes();
    b.len() == 10
        && b.iter().enumerate().all(|(i, c)| {
            if i == 4 || i == 7 {
                *c == b'-'
            } else {
                c.is_ascii_digit()
            }
        })
}

fn serve_report(app: &App, date: &str, file: Option<&str>) -> ApiResult<Response> {
    let (path, media) = locate_report(app, date, file)?;
    let body = crate::datadir::inputs::open_regular(&path)
        .and_then(|mut f| {
            let mut b = Vec::new();
            std::io::Read::read_to_end(&mut f, &mut b).map(|_| b)
        })
        .map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("reading {}: {e}", path.display()),
            )
        })?;
    Ok(([(header::CONTENT_TYPE, media)], body).into_response())
}

/// The path and media type of a night's file: 400 for a date not of the shape, 404
/// for one without that report or file.
fn locate_report(
    app: &App,
    date: &str,
    file: Option<&str>,
) -> ApiResult<(std::path::PathBuf, &'static str)> {
    use crate::nightly::scheduler::ReportFileError;
    // Not of the shape: 400. Of the shape but not a calendar date (2026-02-30): it
    // names no report, 404, like a calendar date without a report.
    if !date_shaped(date) {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("{date:?} is not a date YYYY-MM-DD"),
        ));
    }
    let out = &app.config.nightly.out_dir;
    let (path, media) = crate::nightly::scheduler::report_file(out, date, file).map_err(|e| {
        let message = match e {
            // The reason `parse_date` gives: not a calendar date, or out of the range.
            ReportFileError::BadDate(_) => match crate::nightly::period::parse_date(date) {
                Err(why) => format!("no report for {date:?}: {why}"),
                Ok(_) => format!("no report for {date:?}: it is not a calendar date"),
            },
            e => e.to_string(),
        };
        ApiError::new(StatusCode::NOT_FOUND, message)
    })?;
    Ok((path, media))
}

/// The page's address without its slash: 308 to `/api/v1/reports/{date}/`, where the
/// page's relative links (`report.json`, `report.md`, the CSV files) resolve to the
/// night's files; served here, they would resolve to `/api/v1/reports/report.json`.
/// A date that names no report is answered as the page's route answers it.
async fn report_page_redirect(
    State(app): State<Arc<App>>,
    Path(date): Path<String>,
) -> ApiResult<Response> {
    locate_report(&app, &date, Some("index.html"))?;
    Ok((
        StatusCode::PERMANENT_REDIRECT,
        [(header::LOCATION, format!("/api/v1/reports/{date}/"))],
    )
        .into_response())
}

/// The page of a night (`index.html`).
async fn report_page(State(app): State<Arc<App>>, Path(date): Path<String>) -> ApiResult<Response> {
    serve_report(&app, &date, Some("index.html"))
}

/// One file of a night's report: `index.html`, `report.md`, `report.json`, `points.csv`.
async fn report_file(
    State(app): State<Arc<App>>,
    Path((date, file)): Path<(String, String)>,
) -> ApiResult<Response> {
    serve_report(&app, &date, Some(&file))
}

/// The operator console's first page (`super::console`).
async fn console_index() -> Response {
    super::console::index()
}

/// One file of the operator console (`super::console`).
async fn console_file(
    State(app): State<Arc<App>>,
    Path(file): Path<String>,
) -> ApiResult<Response> {
    super::console::file(&app.config, &file).ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            format!("the console has no file {file:?}"),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::constant_time_eq;

    /// Equal tokens match; a token that differs anywhere, is a prefix of it or is longer
    /// does not (the digests differ whatever the lengths).
    #[test]
    fn tokens_compare_by_digest() {
        assert!(constant_time_eq(b"s3cret-token", b"s3cret-token"));
        assert!(!constant_time_eq(b"s3cret-token", b"s3cret-tokeN"));
        assert!(!constant_time_eq(b"s3cret", b"s3cret-token"));
        assert!(!constant_time_eq(b"s3cret-token-and-more", b"s3cret-token"));
        assert!(!constant_time_eq(b"", b"x"));
    }
}
