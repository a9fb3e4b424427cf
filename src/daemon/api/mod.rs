//! The HTTP API (axum, JSON, under `/api/v1`). Every error is a JSON object
//! `{"error": {"status": N, "message": "..."}}` with the right status: 400 malformed
//! request, 401 missing or wrong token, 403 a cross-site request, 404 unknown resource,
//! 409 wrong state, 413 body too large, 415 a body not of the route's media type, 421 a
//! `Host` the daemon does not serve (`super::guard`), 422 a well-formed request that
//! cannot be done. A 400 or 422 caused by one field of the request body names it in
//! `error.field` (a dotted path, `source.speed`, `source.targets_um[3]`), so that a
//! form can show the message next to that field. Paths never leave the recordings
//! directory: a recording name is a bare file name ending in `.mcap`.
//!
//! This file is the router, every route of the API in one place, with the layers
//! around them. The handlers are in the room of their subject: `sessions`,
//! `recordings`, `reports`, `fleet` (the central store's fleet view), and `service`
//! (health, metrics, the operator console); the
//! error object and the JSON body's parsing are `error`'s, the layers' own checks
//! (counting, the guard, the token) `middleware`'s.

mod certificates;
mod error;
mod fleet;
mod middleware;
mod recordings;
mod reports;
mod service;
mod sessions;
mod users;

use super::app::App;
use crate::users::Role;
use axum::extract::DefaultBodyLimit;
use axum::http::{Method, StatusCode};
use axum::middleware::from_fn_with_state;
use axum::routing::{delete, get, post};
use axum::Router;
use certificates::{certificate_file, create_certificate, list_certificates, sign_certificate};
pub use error::ApiError;
use fleet::{fleet_json, fleet_page};
pub use middleware::Caller;
use middleware::{auth, count, guarded, off_the_workers, Body};
use recordings::{compare_runs, list_recordings, recording_file, recording_report};
use reports::{list_reports, make_report, report_file, report_page, report_page_redirect};
use service::{console_file, console_index, healthz, metrics};
use sessions::{
    create_session, events, get_session, list_sessions, post_command, post_stream, stop_session,
};
use std::sync::Arc;
use users::{create_user, delete_user, list_users};

/// The router of the daemon; `guard` says which requests it answers at all.
pub fn router(app: Arc<App>, guard: super::guard::Guard) -> Router {
    let limit = app.config.daemon.max_body_bytes;
    let timeout = std::time::Duration::from_secs_f64(app.config.daemon.request_timeout_s);
    // On the mutating method routers only (`route_layer` of a `MethodRouter` wraps its
    // handlers, not its 405 fallback): an undeclared method is 405, token or not. Each
    // names the role its route needs (`deploy/openapi.json` states it as each
    // operation's `x-stagecal-role`).
    let needs = |role: Role| from_fn_with_state((app.clone(), role, Body::Whole), auth);
    Router::new()
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .route(
            "/api/v1/sessions",
            get(list_sessions)
                .post(create_session)
                .route_layer(needs(Role::Operator)),
        )
        .route("/api/v1/sessions/{id}", get(get_session))
        .route("/api/v1/sessions/{id}/events", get(events))
        .route(
            "/api/v1/sessions/{id}/commands",
            post(post_command).route_layer(needs(Role::Operator)),
        )
        .route(
            "/api/v1/sessions/{id}/stop",
            post(stop_session).route_layer(needs(Role::Operator)),
        )
        .route("/api/v1/recordings", get(list_recordings))
        .route("/api/v1/recordings/{name}", get(recording_file))
        .route("/api/v1/recordings/{name}/report", get(recording_report))
        .route("/api/v1/compare", get(compare_runs))
        .route(
            "/api/v1/certificates",
            get(list_certificates)
                .post(create_certificate)
                .route_layer(needs(Role::Operator)),
        )
        .route("/api/v1/certificates/{number}", get(certificate_file))
        .route(
            "/api/v1/certificates/{number}/sign",
            post(sign_certificate).route_layer(needs(Role::Approver)),
        )
        .route(
            "/api/v1/users",
            get(list_users)
                .post(create_user)
                .route_layer(needs(Role::Admin)),
        )
        .route(
            "/api/v1/users/{name}",
            delete(delete_user).route_layer(needs(Role::Admin)),
        )
        .route("/api/v1/fleet", get(fleet_json))
        .route("/fleet", get(fleet_page))
        .route(
            "/api/v1/reports",
            get(list_reports)
                .post(make_report)
                .route_layer(needs(Role::Operator)),
        )
        .route("/api/v1/reports/{date}", get(report_page_redirect))
        .route("/api/v1/reports/{date}/", get(report_page))
        .route("/api/v1/reports/{date}/{file}", get(report_file))
        // The operator console (`super::console`): pages and their assets, embedded.
        .route("/", get(console_index))
        .route("/console/{file}", get(console_file))
        // Around each route above, inside its own `auth`: handlers off the runtime's
        // workers (the store they use may wait for a lock).
        .route_layer(axum::middleware::from_fn(off_the_workers))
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
            post(post_stream).route_layer(from_fn_with_state(
                (app.clone(), Role::Operator, Body::Streamed),
                auth,
            )),
        )
        // On every route and the fallback, present and future: the Host, Origin and
        // Content-Type checks come before anything else runs (inside `count`, so the
        // refusals are counted).
        .layer(from_fn_with_state(Arc::new(guard), guarded))
        .layer(from_fn_with_state(app.clone(), count))
        .with_state(app)
}

async fn fallback(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no route for {method} {}", uri.path()),
    )
}
