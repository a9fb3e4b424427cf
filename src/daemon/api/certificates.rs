//! `POST /api/v1/certificates`: a draft calibration certificate (PDF) of recordings
//! this daemon holds, each analysed again with its capture settings, and of the
//! daemon's asset register, made as `stagecal certificate` makes one (`certificate::build`, `certificate::pdf`).
//! A draft until a person with the authority signs it (`stagecal certificate
//! --authorised-by` names the signer).

use super::error::{parse_body, ApiError, ApiResult};
use super::recordings::{recording_path, refuse_while_written};
use crate::daemon::app::App;
use crate::render::Render;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// `POST /api/v1/certificates` body.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CreateCertificate {
    /// The recordings (names in the recordings directory) it rests on, 1 to 64.
    recordings: Vec<String>,
    /// The certificate's unique number.
    number: String,
    /// The date of issue, YYYY-MM-DD (default: today, the daemon's local date).
    #[serde(default)]
    issued: Option<String>,
    /// The number of the certificate this one corrects.
    #[serde(default)]
    replaces: Option<String>,
    /// Issue even though an instrument was past its due date on a run's day.
    #[serde(default)]
    allow_overdue: bool,
}

fn unprocessable(field: &str, message: impl Into<String>) -> ApiError {
    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message).with_field(Some(field.to_string()))
}

pub(super) async fn create_certificate(
    State(app): State<Arc<App>>,
    body: Bytes,
) -> ApiResult<Response> {
    let req: CreateCertificate = parse_body(&body)?;
    let Some(assets) = app.assets.clone() else {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "this daemon has no asset register ([assets] file): it makes no certificates",
        ));
    };
    if req.recordings.is_empty() || req.recordings.len() > 64 {
        return Err(unprocessable(
            "recordings",
            "recordings: 1 to 64 recording names",
        ));
    }
    for (i, name) in req.recordings.iter().enumerate() {
        if req.recordings[..i].contains(name) {
            return Err(unprocessable(
                &format!("recordings[{i}]"),
                format!("recordings[{i}] {name:?} is given twice"),
            ));
        }
    }
    let issued = match &req.issued {
        Some(d) => chrono::NaiveDate::parse_from_str(d, "%Y-%m-%d")
            .ok()
            .filter(|p| p.format("%Y-%m-%d").to_string() == *d)
            .ok_or_else(|| unprocessable("issued", format!("issued {d:?}: a date, YYYY-MM-DD")))?,
        None => chrono::Local::now().date_naive(),
    };
    if issued > chrono::Local::now().date_naive() {
        return Err(unprocessable(
            "issued",
            format!("issued {issued} is after today: a certificate is issued on or before the day it is made"),
        ));
    }
    let replaces = match &req.replaces {
        Some(r)
            if r.trim().is_empty() || r.chars().count() > 64 || r.chars().any(char::is_control) =>
        {
            return Err(unprocessable(
                "replaces",
                "replaces: 1 to 64 characters, none of them a control character",
            ))
        }
        r => r.clone(),
    };
    let mut paths = Vec::new();
    for name in &req.recordings {
        paths.push(recording_path(&app, name)?);
        refuse_while_written(&app, name)?;
    }
    let issue = crate::certificate::Issue {
        number: req.number.clone(),
        issued,
        authorised: None,
        replaces,
        allow_overdue: req.allow_overdue,
    };
    let app2 = app.clone();
    let names = req.recordings.clone();
    let made = tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
        let internal = |e: String| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e);
        // Each recording analysed now, with the capture settings the certificate
        // prints (a stored run may be of other settings, from before a restart), and
        // named by its file name, as `stagecal certificate` names it: the same
        // recordings and register make the same certificate either way.
        let mut runs = Vec::new();
        for (path, name) in paths.iter().zip(&names) {
            let mut run = crate::pipeline::replay::replay_file(path, &app2.config.capture, &|_| {})
                .map_err(|e| unprocessable("recordings", format!("{name}: {e}")))?;
            run.recording = name.clone();
            runs.push(run);
        }
        let report = app2
            .finishing()
            .map_err(|e| internal(crate::outcome::sentence(&e)))?
            .report(runs, Vec::new())
            .map_err(|e| internal(crate::outcome::sentence(&e)))?;
        let json = report
            .render(
                crate::render::Format::Json,
                &crate::render::Options::default(),
            )
            .map_err(|e| internal(crate::outcome::sentence(&e)))?
            .whole();
        let mut recordings = Vec::new();
        for (run, path) in report.runs.iter().zip(&paths) {
            let (sha256, bytes) = crate::datadir::inputs::sha256_file(path)
                .map_err(|e| internal(format!("reading {}: {e}", run.recording)))?;
            recordings.push(crate::certificate::Hashed {
                name: run.recording.clone(),
                sha256,
                bytes,
            });
        }
        let capture = &app2.config.capture;
        let method = crate::certificate::Method {
            software: crate::pipeline::reanalyze::software(capture),
            capture: crate::certificate::capture_settings(capture),
        };
        let doc = crate::certificate::build(
            &report,
            &assets,
            &issue,
            &method,
            &recordings,
            json.into_bytes(),
        )
        .map_err(|e| unprocessable(e.field(), format!("{}: {e}", e.field())))?;
        Ok(crate::certificate::pdf::render(&doc).0)
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    let file = req.number.replace('/', "_");
    Ok((
        StatusCode::CREATED,
        [
            (header::CONTENT_TYPE, "application/pdf".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file}.pdf\""),
            ),
        ],
        made,
    )
        .into_response())
}
