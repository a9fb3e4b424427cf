//! The layers of the router's own checks, before or after a handler: every request
//! counted by route and status (and axum's plain-text rejections turned into the
//! API's JSON errors), `daemon::guard`'s refusals, and who a mutating request is from
//! and whether their role may make it.

use super::error::ApiError;
use crate::daemon::app::App;
use crate::users::Role;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// Counts requests by route and status; turns axum's plain-text rejections into JSON.
pub(super) async fn count(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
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

/// Refuses what `daemon::guard` refuses: a `Host` not served (421), a foreign `Origin`
/// (403), a body of another media type (415).
pub(super) async fn guarded(
    State(guard): State<Arc<crate::daemon::guard::Guard>>,
    req: Request,
    next: Next,
) -> Response {
    let route = req.extensions().get::<MatchedPath>().map(|m| m.as_str());
    if let Err((status, message)) = guard.check(req.method(), route, req.uri(), req.headers()) {
        return ApiError::new(status, message).into_response();
    }
    next.run(req).await
}

/// Who made a request, as the auth layer found it (in the request's extensions for the
/// handlers of mutating routes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Caller {
    /// A daemon with neither users nor `auth_token`: anyone on the listener, unnamed.
    Open,
    /// The holder of the shared `auth_token`: the single-admin mode, unnamed.
    SharedToken,
    /// A user of the store.
    User(crate::store::User),
}

impl Caller {
    /// Who, as the audit log names them: `user NAME`, `auth_token` or `anyone`.
    pub fn label(&self) -> String {
        match self {
            Caller::User(u) => format!("user {}", u.name),
            Caller::SharedToken => "auth_token".into(),
            Caller::Open => "anyone".into(),
        }
    }

    /// The person's name, when the caller is one.
    pub fn name(&self) -> Option<&str> {
        match self {
            Caller::User(u) => Some(&u.name),
            Caller::Open | Caller::SharedToken => None,
        }
    }
}

/// The role a mutating route needs, given where the route is declared, and how its
/// body is read.
pub(super) type Needs = (Arc<App>, Role, Body);

/// How [`auth`] hands a mutating request's body to its handler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Body {
    /// Read whole first (up to `daemon.max_body_bytes`), under the request's timeout:
    /// a client that never finishes its body holds nothing once the timeout answers.
    Whole,
    /// Handed on as it comes: a producer's stream lasts as long as its session.
    Streamed,
}

/// A mutating request needs a token of a role at least `needed`, once the daemon has
/// users or an `auth_token`: missing or unknown is 401, too low a role is 403 naming
/// the role needed. The shared `auth_token` acts as an admin (the single-admin mode).
/// A daemon with neither lets every request through, as [`Caller::Open`].
///
/// Once a request may change state, its handler and its audit entry run to their end
/// in a task of their own: a client that disconnects, or the timeout layer answering
/// first, drops this future, and what the handler did must still be logged with the
/// outcome it had (a certificate drafted, a report made after the 503).
pub(super) async fn auth(
    State((app, needed, body)): State<Needs>,
    req: Request,
    next: Next,
) -> Response {
    // A route's reads share its method router (`GET` and `POST /api/v1/sessions`):
    // reads need no token.
    if matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS) {
        return next.run(req).await;
    }
    let action = format!("{} {}", req.method(), req.uri().path());
    // From here on the request is on record whatever happens to this future: the
    // caller's lookup (the users are in the store, which may wait for another
    // process's lock), the body, the handler and the entry run in a task of their own.
    let done = tokio::spawn(async move {
        let (who, res) = checked(&app, needed, body, req, next, &action).await;
        audit(&app, who, action, outcome(&res)).await;
        res
    });
    done.await.unwrap_or_else(|_| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "the request could not be completed (the daemon's log says why)",
        )
        .into_response()
    })
}

/// Who the request is from (as the audit log names them) and its answer: refused by
/// its token or role, or its handler's, once its body is read.
async fn checked(
    app: &Arc<App>,
    needed: Role,
    body: Body,
    mut req: Request,
    next: Next,
    action: &str,
) -> (String, Response) {
    // On the blocking pool, never on a runtime worker.
    let (a, headers) = (app.clone(), req.headers().clone());
    let found = tokio::task::spawn_blocking(move || caller(&a, &headers))
        .await
        .unwrap_or_else(|e| {
            Err(ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("the caller could not be looked up: {e}"),
            ))
        });
    match found {
        Err(e) => {
            let who = if req.headers().contains_key(header::AUTHORIZATION) {
                "refused: unknown token"
            } else {
                "refused: no token"
            };
            (who.to_string(), e.into_response())
        }
        Ok(Caller::User(u)) if !u.role.allows(needed) => {
            let res = ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "this request needs the {needed} role or higher; {} has the {} role",
                    u.name, u.role
                ),
            )
            .into_response();
            (format!("refused: user {}", u.name), res)
        }
        Ok(caller) => {
            let who = caller.label();
            req.extensions_mut().insert(caller);
            let streamed = body == Body::Streamed;
            let res = match whole_body(app, body, req).await {
                Ok(req) if streamed => settled(tokio::spawn(next.run(req)).await, action),
                Ok(req) => settled(on_blocking_pool(next.run(req)).await, action),
                Err(refused) => refused,
            };
            (who, res)
        }
    }
}

/// A handler's answer, or the 500 of a handler that panicked (said in the log).
fn settled(joined: Result<Response, tokio::task::JoinError>, action: &str) -> Response {
    joined.unwrap_or_else(|e| {
        tracing::error!(error = %e, %action, "a request's handler failed");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "the request's handler failed (a bug: the daemon's log says where)",
        )
        .into_response()
    })
}

/// Runs a handler on the blocking pool, driven there by the runtime's handle. The
/// store is synchronous and may wait up to its busy timeout for another process's
/// lock (a backup, the `sqlite3` shell): a handler that reads or writes it must never
/// hold one of the runtime's few workers meanwhile, or `/healthz`, the event streams
/// and every other request would wait with it. Its own awaits (timers, other tasks,
/// the blocking pool) work as on a worker.
pub(super) async fn on_blocking_pool<F>(handler: F) -> Result<Response, tokio::task::JoinError>
where
    F: std::future::Future<Output = Response> + Send + 'static,
{
    let rt = tokio::runtime::Handle::current();
    tokio::task::spawn_blocking(move || rt.block_on(handler)).await
}

/// Every read route's handler on the blocking pool ([`on_blocking_pool`]); a request
/// that may change state goes through [`auth`], which runs its handler so once its
/// body is read (a body still arriving holds no thread of the pool).
pub(super) async fn off_the_workers(req: Request, next: Next) -> Response {
    if matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS) {
        let action = format!("{} {}", req.method(), req.uri().path());
        settled(on_blocking_pool(next.run(req)).await, &action)
    } else {
        next.run(req).await
    }
}

/// `req` with its body read whole when `body` says so, under `request_timeout_s` of its
/// own (inside the task that logs it, so a body that never comes is logged as the 503
/// the timeout layer answers), or the answer that refuses it: 413 when its length,
/// declared or read, is past `max_body_bytes` (`count` states the limit), 400 when it
/// cannot be read.
async fn whole_body(app: &App, body: Body, req: Request) -> Result<Request, Response> {
    if body == Body::Streamed {
        return Ok(req);
    }
    let limit = app.config.daemon.max_body_bytes;
    let declared = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(StatusCode::PAYLOAD_TOO_LARGE.into_response());
    }
    let (parts, b) = req.into_parts();
    let within = std::time::Duration::from_secs_f64(app.config.daemon.request_timeout_s);
    match tokio::time::timeout(within, axum::body::to_bytes(b, limit)).await {
        Ok(Ok(bytes)) => Ok(Request::from_parts(parts, axum::body::Body::from(bytes))),
        Ok(Err(e)) => {
            let too_large = std::error::Error::source(&e)
                .is_some_and(|s| s.is::<http_body_util::LengthLimitError>());
            Err(if too_large {
                StatusCode::PAYLOAD_TOO_LARGE.into_response()
            } else {
                ApiError::new(
                    StatusCode::BAD_REQUEST,
                    format!("the request body could not be read: {e}"),
                )
                .into_response()
            })
        }
        Err(_) => Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the request body did not arrive within daemon.request_timeout_s = {} s",
                app.config.daemon.request_timeout_s
            ),
        )
        .into_response()),
    }
}

/// What a handler adds to its request's audit entry (an issued result: what, and its
/// hash), in its response's extensions.
#[derive(Debug, Clone)]
pub struct AuditNote(pub String);

/// What the audit log says of an answer: its status, and what it issued.
fn outcome(res: &Response) -> String {
    let status = res.status().as_u16().to_string();
    match res.extensions().get::<AuditNote>() {
        Some(AuditNote(note)) => format!("{status}: {note}"),
        None => status,
    }
}

/// Appends the request to the audit log, on the blocking pool (the store may wait for
/// another process's lock). An entry the store cannot take now waits for it
/// (`daemon::pending`, said on `/healthz`); the answer is already made.
async fn audit(app: &Arc<App>, who: String, action: String, outcome: String) {
    let w = crate::daemon::pending::Write::Audit {
        at_ns: crate::clock::now_ns(),
        who,
        action,
        outcome,
    };
    let app = app.clone();
    if let Err(e) = tokio::task::spawn_blocking(move || app.write_or_wait(w)).await {
        tracing::error!(error = %e, "the audit log's write did not finish");
    }
}

fn caller(app: &App, headers: &axum::http::HeaderMap) -> Result<Caller, ApiError> {
    let unreadable = |e: crate::store::StoreError| {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the users cannot be read from the results store: {}",
                crate::outcome::sentence(&e)
            ),
        )
    };
    let unauthorized = |why: &str| ApiError::new(StatusCode::UNAUTHORIZED, why.to_string());
    let shared = app.config.daemon.auth_token.as_deref();
    // The scheme is case-insensitive (RFC 7235 section 2.1); the token is not.
    let given = headers
        .get(header::AUTHORIZATION)
        .map(|v| v.to_str().ok().and_then(bearer_token));
    match given {
        None => {
            if shared.is_none() && !app.store.has_users().map_err(unreadable)? {
                return Ok(Caller::Open);
            }
            Err(unauthorized(
                "this request changes state: send Authorization: Bearer <token>",
            ))
        }
        Some(None) => Err(unauthorized(
            "the Authorization header is not `Bearer <token>`: this request changes state and needs a token",
        )),
        Some(Some(t)) => {
            if let Some(token) = crate::users::Token::parse(t) {
                if let Some(user) = app.store.user_of(&token).map_err(unreadable)? {
                    return Ok(Caller::User(user));
                }
            }
            if shared.is_some_and(|s| constant_time_eq(t.as_bytes(), s.as_bytes())) {
                return Ok(Caller::SharedToken);
            }
            if shared.is_none() && !app.store.has_users().map_err(unreadable)? {
                // Nothing to check a token against: as open as without one.
                return Ok(Caller::Open);
            }
            Err(unauthorized(
                "the token in Authorization: Bearer is neither a user's (stagecal users add) nor the daemon's auth_token",
            ))
        }
    }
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
    crate::users::same_digest(&sha2::Sha256::digest(a), &sha2::Sha256::digest(b))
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
