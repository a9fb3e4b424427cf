//! The API's error object and the reading of a JSON request body: every refusal is an
//! [`ApiError`] (`{"error": {"status", "message", "field"}}`), and a body is parsed in
//! two steps so that what is not JSON is a 400 and JSON of the wrong shape a 422 naming
//! its field in the words of the API's documentation.

use crate::daemon::sessions::SessionError;
use axum::body::Bytes;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

/// An API error.
#[derive(Debug)]
pub struct ApiError {
    pub(super) status: StatusCode,
    pub(super) message: String,
    pub(super) field: Option<String>,
}

impl ApiError {
    pub(super) fn new(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError {
            status,
            message: message.into(),
            field: None,
        }
    }

    /// The field the error is about. An empty name (a body's `""` key, a query's
    /// `=value`) names no field a page could place: the message says it instead.
    pub(super) fn with_field(mut self, field: Option<String>) -> Self {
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
            SessionError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, None),
        };
        ApiError::new(status, e.to_string()).with_field(field)
    }
}

pub(super) type ApiResult<T> = Result<T, ApiError>;

/// Parses a JSON body: 400 when it is not JSON, 422 when it is JSON of the wrong shape.
pub(super) fn parse_body<T: serde::de::DeserializeOwned>(body: &Bytes) -> ApiResult<T> {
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
    // Every body of the API is an object: an array or a scalar is said so in the API's
    // words, not as serde's struct with its number of fields.
    let kind = match &value {
        serde_json::Value::Object(_) => None,
        serde_json::Value::Array(_) => Some("an array"),
        serde_json::Value::String(_) => Some("a string"),
        serde_json::Value::Number(_) => Some("a number"),
        serde_json::Value::Bool(_) => Some("a boolean"),
        serde_json::Value::Null => Some("null"),
    };
    if let Some(kind) = kind {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("request body: a JSON object is expected, not {kind}"),
        ));
    }
    // A key given twice in one object: serde_json keeps the last without a word, so
    // `{"kind": "sim", "kind": "stream"}` would start a session of a kind its sender
    // may not have meant. Refused, naming the key.
    if let Some(key) = crate::daemon::body::duplicate_key(body) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("{key}: given twice in one object; give it once"),
        )
        .with_field(Some(key)));
    }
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
