//! The routes of the nightly reports, `/api/v1/reports/...`: the list, a report made
//! now (`daemon::reports` parses its request), and a night's page and files, found
//! only by a date of the documented shape.

use super::error::{ApiError, ApiResult};
use crate::daemon::app::App;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;
use std::sync::Arc;

fn reports(app: &App) -> ApiResult<&crate::nightly::Reports> {
    app.reports.get().ok_or_else(|| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "the nightly reports are not set up",
        )
    })
}

pub(super) async fn list_reports(
    State(app): State<Arc<App>>,
) -> ApiResult<Json<serde_json::Value>> {
    let r = reports(&app)?;
    Ok(Json(
        json!({ "reports": r.list(), "running": r.is_running() }),
    ))
}

/// Makes a report now: no body (or `{}`) the 24 hours ending now, else the `date` and
/// `period` asked for (`daemon::reports`).
pub(super) async fn make_report(State(app): State<Arc<App>>, body: Bytes) -> ApiResult<Response> {
    use crate::daemon::reports::{ReportRequest, RequestError};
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
pub(super) async fn report_page_redirect(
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
pub(super) async fn report_page(
    State(app): State<Arc<App>>,
    Path(date): Path<String>,
) -> ApiResult<Response> {
    serve_report(&app, &date, Some("index.html"))
}

/// One file of a night's report: `index.html`, `report.md`, `report.json`, `points.csv`.
pub(super) async fn report_file(
    State(app): State<Arc<App>>,
    Path((date, file)): Path<(String, String)>,
) -> ApiResult<Response> {
    serve_report(&app, &date, Some(&file))
}
