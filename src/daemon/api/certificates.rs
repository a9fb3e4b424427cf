//! The daemon's calibration certificates, from recordings it holds and its asset
//! register, made as `stagecal certificate` makes one (`certificate::build`,
//! `certificate::pdf`), each recording analysed again with the daemon's capture
//! settings (the analysis stored as the recording's run, a new revision when it gives
//! another report, and named by the certificate):
//! - `POST /api/v1/certificates` (operator): a draft, stored and returned; a draft of
//!   the same number replaces it;
//! - `POST /api/v1/certificates/{number}/sign` (approver, a named user): made again
//!   with the signer and the day of signing as the date of issue, from the recordings
//!   the draft was made of (refused when one has changed since), and stored as issued;
//!   an issued certificate never changes (`store::certificates`);
//! - `GET /api/v1/certificates`, `GET /api/v1/certificates/{number}`: the list and
//!   each one's PDF.

use super::error::{parse_body, ApiError, ApiResult};
use super::middleware::{AuditNote, Caller};
use super::recordings::{recording_path, refuse_while_written};
use crate::daemon::app::App;
use crate::render::Render;
use crate::store::{CertificateRow, CertificateStoreError, Signature};
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use std::sync::Arc;

/// `POST /api/v1/certificates` body (and what a draft keeps of it, to be made again
/// when signed).
#[derive(Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CreateCertificate {
    /// The recordings (names in the recordings directory) it rests on, 1 to 64.
    recordings: Vec<String>,
    /// The certificate's unique number.
    number: String,
    /// The draft's date of issue, YYYY-MM-DD (default: today, the daemon's local
    /// date); signing issues it on the day of signing.
    #[serde(default)]
    issued: Option<String>,
    /// The number of the certificate this one corrects (an issued one of this daemon).
    #[serde(default)]
    replaces: Option<String>,
    /// Issue even though an instrument was past its due date on a run's day.
    #[serde(default)]
    allow_overdue: bool,
}

/// `POST /api/v1/certificates/{number}/sign` body (optional).
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SignCertificate {
    /// The role printed beside the signer's name (default `Approver`).
    #[serde(default)]
    signer_role: Option<String>,
    /// The SHA-256 of the draft's PDF the signer read (`GET /api/v1/certificates`):
    /// a draft drafted again since is not signed (409).
    #[serde(default)]
    draft_sha256: Option<String>,
}

fn unprocessable(field: &str, message: impl Into<String>) -> ApiError {
    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message).with_field(Some(field.to_string()))
}

fn internal(e: impl std::fmt::Display) -> ApiError {
    ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
}

fn stored(e: CertificateStoreError) -> ApiError {
    match e {
        CertificateStoreError::Issued(_)
        | CertificateStoreError::Taken { .. }
        | CertificateStoreError::DraftChanged(_) => {
            ApiError::new(StatusCode::CONFLICT, e.to_string())
        }
        CertificateStoreError::Unknown(_) => ApiError::new(StatusCode::NOT_FOUND, e.to_string()),
        CertificateStoreError::Store(s) => ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            crate::outcome::sentence(&s),
        ),
    }
}

fn unavailable(e: crate::store::StoreError) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        crate::outcome::sentence(&e),
    )
}

fn pdf_response(status: StatusCode, number: &str, pdf: Vec<u8>) -> Response {
    let file = number.replace('/', "_");
    (
        status,
        [
            (header::CONTENT_TYPE, "application/pdf".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file}.pdf\""),
            ),
        ],
        pdf,
    )
        .into_response()
}

/// A certificate made: its PDF and the recordings it rests on, as hashed now.
struct Made {
    pdf: Vec<u8>,
    recordings: Vec<crate::certificate::Hashed>,
}

fn hashed_json(h: &[crate::certificate::Hashed]) -> String {
    serde_json::Value::Array(
        h.iter()
            .map(|r| {
                let mut v =
                    serde_json::json!({"name": r.name, "sha256": r.sha256, "bytes": r.bytes});
                if let Some(k) = r.revision {
                    v["revision"] = k.into();
                }
                v
            })
            .collect(),
    )
    .to_string()
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    crate::certificate::hex(&sha2::Sha256::digest(bytes))
}

/// Makes the certificate `req` asks for, issued on `issued`, signed by `authorised`.
async fn make(
    app: &Arc<App>,
    req: &CreateCertificate,
    issued: chrono::NaiveDate,
    authorised: Option<crate::certificate::Signer>,
) -> ApiResult<Made> {
    let Some(assets) = app.assets.clone() else {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "this daemon has no asset register ([assets] file): it makes no certificates",
        ));
    };
    let mut paths = Vec::new();
    for name in &req.recordings {
        paths.push(recording_path(app, name)?);
        refuse_while_written(app, name)?;
    }
    let issue = crate::certificate::Issue {
        number: req.number.clone(),
        issued,
        authorised,
        replaces: req.replaces.clone(),
        allow_overdue: req.allow_overdue,
    };
    let app2 = app.clone();
    let names = req.recordings.clone();
    tokio::task::spawn_blocking(move || -> Result<Made, ApiError> {
        // Each recording analysed now, with the capture settings the certificate
        // prints (a stored run may be of other settings, from before a restart), and
        // named by its file name, as `stagecal certificate` names it: the same
        // recordings and register give the same figures either way (the daemon's
        // certificate names the store's revision too).
        // Hashed before and after the analysis: a file that changes in between would
        // give a certificate whose figures and hashes are of different bytes.
        let hash = |path: &std::path::Path, name: &str| {
            crate::datadir::inputs::sha256_file(path)
                .map_err(|e| internal(format!("reading {name}: {e}")))
        };
        let before = paths
            .iter()
            .zip(&names)
            .map(|(p, n)| hash(p, n))
            .collect::<Result<Vec<_>, _>>()?;
        let mut runs = Vec::new();
        let mut revisions = Vec::new();
        for (path, name) in paths.iter().zip(&names) {
            let stamp = crate::run::stored::FileStamp::read(path)
                .map_err(|e| internal(format!("reading {name}: {e}")))?;
            let mut run = crate::pipeline::replay::replay_file(path, &app2.config.capture, &|_| {})
                .map_err(|e| unprocessable("recordings", format!("{name}: {e}")))?;
            revisions.push(record_revision(&app2, name, stamp, &run)?);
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
        for (((run, path), was), revision) in
            report.runs.iter().zip(&paths).zip(&before).zip(&revisions)
        {
            let (sha256, bytes) = hash(path, &run.recording)?;
            if (&sha256, bytes) != (&was.0, was.1) {
                return Err(ApiError::new(
                    StatusCode::CONFLICT,
                    format!(
                        "{} changed while it was analysed for the certificate; ask again once nothing writes it",
                        run.recording
                    ),
                ));
            }
            recordings.push(crate::certificate::Hashed {
                name: run.recording.clone(),
                sha256,
                bytes,
                revision: Some(*revision),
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
        Ok(Made {
            pdf: crate::certificate::pdf::render(&doc).0,
            recordings,
        })
    })
    .await
    .map_err(internal)?
}
/// The revision of `name`'s analysis that `run` (just made, as the daemon stores a
/// recording's run) is: the stored one when the analysis gives it again, else a new
/// one (`store::revisions`). A run recovery marked keeps its mark: analysed again, the
/// rewritten file reads as whole.
fn record_revision(
    app: &App,
    name: &str,
    stamp: crate::run::stored::FileStamp,
    run: &crate::report::RunReport,
) -> Result<u64, ApiError> {
    let newest = app.store.run_revisions(name).map_err(unavailable)?.pop();
    let recovered = newest
        .and_then(|r| serde_json::from_str::<crate::report::RunReport>(&r.report_json).ok())
        .and_then(|r| r.coverage)
        .is_some_and(|c| c.recovered);
    let mut stored = run.clone();
    if recovered {
        stored.mark_recovered();
    }
    let row = crate::run::stored::row(name, stamp, crate::clock::now_ns(), &stored);
    app.store
        .put_run(&row, &app.config.capture)
        .map_err(unavailable)
}

pub(super) async fn create_certificate(
    State(app): State<Arc<App>>,
    Extension(caller): Extension<Caller>,
    body: Bytes,
) -> ApiResult<Response> {
    let req: CreateCertificate = parse_body(&body)?;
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
    let today = chrono::Local::now().date_naive();
    let issued = match &req.issued {
        Some(d) => chrono::NaiveDate::parse_from_str(d, "%Y-%m-%d")
            .ok()
            .filter(|p| p.format("%Y-%m-%d").to_string() == *d)
            .ok_or_else(|| unprocessable("issued", format!("issued {d:?}: a date, YYYY-MM-DD")))?,
        None => today,
    };
    if issued > today {
        return Err(unprocessable(
            "issued",
            format!("issued {issued} is after today: a certificate is issued on or before the day it is made"),
        ));
    }
    if let Some(r) = &req.replaces {
        if r.trim().is_empty() || r.chars().count() > 64 || r.chars().any(char::is_control) {
            return Err(unprocessable(
                "replaces",
                "replaces: 1 to 64 characters, none of them a control character",
            ));
        }
        if *r == req.number {
            return Err(unprocessable(
                "replaces",
                format!("replaces {r:?}: a certificate does not replace itself"),
            ));
        }
        let old = app.store.certificate(r).map_err(unavailable)?;
        if old.is_none_or(|c| c.signed.is_none()) {
            return Err(unprocessable(
                "replaces",
                format!("replaces {r:?}: no issued certificate of this daemon has that number (a draft is drafted again, not replaced)"),
            ));
        }
    }
    if let Some(c) = app.store.certificate(&req.number).map_err(unavailable)? {
        if c.signed.is_some() {
            return Err(stored(CertificateStoreError::Issued(req.number.clone())));
        }
    }
    let made = make(&app, &req, issued, None).await?;
    let row = CertificateRow {
        number: req.number.clone(),
        request: serde_json::to_string(&req).map_err(internal)?,
        recordings: hashed_json(&made.recordings),
        replaces: req.replaces.clone(),
        drafted_by: caller.name().map(str::to_string),
        drafted_ns: crate::clock::now_ns(),
        signed: None,
        pdf_sha256: sha256_hex(&made.pdf),
        pdf: made.pdf,
    };
    app.store.put_draft(&row).map_err(stored)?;
    let note = format!(
        "draft certificate {}, PDF sha256 {}",
        row.number, row.pdf_sha256
    );
    let mut res = pdf_response(StatusCode::CREATED, &row.number, row.pdf);
    res.extensions_mut().insert(AuditNote(note));
    Ok(res)
}

/// The longest signer's role, in characters.
const SIGNER_ROLE_MAX: usize = 100;

pub(super) async fn sign_certificate(
    State(app): State<Arc<App>>,
    Extension(caller): Extension<Caller>,
    Path(number): Path<String>,
    body: Bytes,
) -> ApiResult<Response> {
    // No body at all signs as an Approver; a body of blanks is no JSON, and refused.
    let sign: SignCertificate = if body.is_empty() {
        SignCertificate::default()
    } else {
        parse_body(&body)?
    };
    let role = sign
        .signer_role
        .as_deref()
        .map(str::trim)
        .unwrap_or("Approver");
    if role.is_empty()
        || role.chars().count() > SIGNER_ROLE_MAX
        || role.chars().any(char::is_control)
    {
        return Err(unprocessable(
            "signer_role",
            format!(
                "signer_role: 1 to {SIGNER_ROLE_MAX} characters, none of them a control character"
            ),
        ));
    }
    let Caller::User(user) = &caller else {
        return Err(ApiError::new(
            StatusCode::FORBIDDEN,
            "signing needs a named user of the approver role (stagecal users add NAME --role approver): a signature names a person, and the shared auth_token (or a daemon without users) names no person",
        ));
    };
    let Some(draft) = app.store.certificate(&number).map_err(unavailable)? else {
        return Err(stored(CertificateStoreError::Unknown(number)));
    };
    if draft.signed.is_some() {
        return Err(stored(CertificateStoreError::Issued(number)));
    }
    if sign
        .draft_sha256
        .as_ref()
        .is_some_and(|s| *s != draft.pdf_sha256)
    {
        return Err(stored(CertificateStoreError::DraftChanged(number)));
    }
    let req: CreateCertificate = serde_json::from_str(&draft.request).map_err(|e| {
        internal(format!(
            "certificate {number}: its stored request cannot be read: {e}"
        ))
    })?;
    let signer = crate::certificate::Signer {
        name: user.name.clone(),
        role: role.to_string(),
    };
    let today = chrono::Local::now().date_naive();
    let made = make(&app, &req, today, Some(signer)).await?;
    let now = hashed_json(&made.recordings);
    if now != draft.recordings {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!("certificate {number}: a recording it rests on has changed since it was drafted (drafted of {}, now {now}); draft it again", draft.recordings),
        ));
    }
    let signature = Signature {
        by: user.name.clone(),
        role: role.to_string(),
        at_ns: crate::clock::now_ns(),
    };
    let sha = sha256_hex(&made.pdf);
    let action = format!("POST /api/v1/certificates/{number}/sign");
    app.store
        .issue(
            &number,
            &draft.pdf_sha256,
            &signature,
            &made.pdf,
            &sha,
            &action,
        )
        .map_err(stored)?;
    Ok(pdf_response(StatusCode::OK, &number, made.pdf))
}

pub(super) async fn certificate_file(
    State(app): State<Arc<App>>,
    Path(number): Path<String>,
) -> ApiResult<Response> {
    match app.store.certificate(&number).map_err(unavailable)? {
        // A PDF that is not the one stored with it was changed in the store: never
        // served as the certificate.
        Some(c) if sha256_hex(&c.pdf) != c.pdf_sha256 => Err(internal(format!(
            "certificate {number}: its stored PDF does not have the SHA-256 stored with it (the store was changed outside the daemon; stagecal verify --store says what)"
        ))),
        Some(c) => Ok(pdf_response(StatusCode::OK, &c.number, c.pdf)),
        None => Err(stored(CertificateStoreError::Unknown(number))),
    }
}

pub(super) async fn list_certificates(
    State(app): State<Arc<App>>,
) -> ApiResult<Json<serde_json::Value>> {
    let rows = app.store.certificates().map_err(unavailable)?;
    let list: Vec<serde_json::Value> = rows
        .iter()
        .map(|c| {
            let recordings: serde_json::Value =
                serde_json::from_str(&c.recordings).unwrap_or(serde_json::Value::Null);
            serde_json::json!({
                "number": c.number,
                "state": if c.signed.is_some() { "issued" } else { "draft" },
                "replaces": c.replaces,
                "drafted_by": c.drafted_by,
                "drafted_ns": c.drafted_ns,
                "signed_by": c.signed.as_ref().map(|s| &s.by),
                "signer_role": c.signed.as_ref().map(|s| &s.role),
                "signed_ns": c.signed.as_ref().map(|s| s.at_ns),
                "pdf_sha256": c.pdf_sha256,
                "recordings": recordings,
            })
        })
        .collect();
    Ok(Json(serde_json::json!({ "certificates": list })))
}
