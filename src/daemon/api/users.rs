//! The daemon's users over the API, for an admin (as `stagecal users` on the daemon's
//! machine): `POST /api/v1/users` adds one and answers their token (the only time it
//! is shown), `DELETE /api/v1/users/{name}` removes one (the last user of a daemon
//! without `auth_token` is refused: it would take every request from anyone), and
//! `GET /api/v1/users` lists them (name, role, when added; never a credential).

use super::error::{parse_body, ApiError, ApiResult};
use super::middleware::Caller;
use crate::daemon::app::App;
use crate::store::UserError;
use axum::body::Bytes;
use axum::extract::{Extension, Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use std::sync::Arc;

/// `POST /api/v1/users` body.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CreateUser {
    /// Their name (printed as the signer of what they sign).
    name: String,
    /// Their role: `viewer`, `operator`, `approver` or `admin`.
    role: String,
}

fn refused(e: UserError) -> ApiError {
    match e {
        UserError::Exists(_) => ApiError::new(StatusCode::CONFLICT, e.to_string()),
        UserError::Unknown(_) => ApiError::new(StatusCode::NOT_FOUND, e.to_string()),
        UserError::Name(_) => ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e.to_string())
            .with_field(Some("name".into())),
        UserError::Store(s) => ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            crate::outcome::sentence(&s),
        ),
        UserError::Random(r) => ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, r.to_string()),
    }
}

fn unavailable(e: crate::store::StoreError) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        crate::outcome::sentence(&e),
    )
}

/// The user's change is its own entry of the audit log, written with it
/// (`Store::add_user`), beside the request's.
pub(super) async fn create_user(
    State(app): State<Arc<App>>,
    Extension(caller): Extension<Caller>,
    body: Bytes,
) -> ApiResult<Response> {
    let req: CreateUser = parse_body(&body)?;
    let Some(role) = crate::users::Role::parse(&req.role) else {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!(
                "role {:?}: one of {}",
                req.role,
                crate::users::Role::ALL
                    .map(crate::users::Role::as_str)
                    .join(", ")
            ),
        )
        .with_field(Some("role".into())));
    };
    let token = app
        .store
        .add_user(
            &req.name,
            role,
            crate::clock::now_ns(),
            &caller.label(),
            "POST /api/v1/users",
        )
        .map_err(refused)?;
    let body = serde_json::json!({
        "name": req.name.trim(),
        "role": role.as_str(),
        "token": token.expose(),
    });
    Ok((StatusCode::CREATED, Json(body)).into_response())
}

pub(super) async fn delete_user(
    State(app): State<Arc<App>>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let users = app.store.users().map_err(unavailable)?;
    if !users.iter().any(|u| u.name == name.trim()) {
        return Err(refused(UserError::Unknown(name.trim().to_string())));
    }
    if users.len() == 1 && app.config.daemon.auth_token.is_none() {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!(
                "{} is the last user, and this daemon has no auth_token: without users it takes every request from anyone; add another user first (or stagecal users remove --force on its machine)",
                name.trim()
            ),
        ));
    }
    let action = format!("DELETE /api/v1/users/{}", name.trim());
    app.store
        .remove_user(&name, crate::clock::now_ns(), &caller.label(), &action)
        .map_err(refused)?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

pub(super) async fn list_users(State(app): State<Arc<App>>) -> ApiResult<Json<serde_json::Value>> {
    let users = app.store.users().map_err(unavailable)?;
    let list: Vec<serde_json::Value> = users
        .iter()
        .map(|u| serde_json::json!({"name": u.name, "role": u.role.as_str(), "created_ns": u.created_ns}))
        .collect();
    Ok(Json(serde_json::json!({ "users": list })))
}
