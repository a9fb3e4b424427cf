//! What `POST /api/v1/reports` asks for: its optional JSON body ([`ReportRequest`]:
//! a `date` and a `period`), checked field by field (a 400 names the field and the
//! value), and the report job it makes ([`ReportRequest::job`]).
//!
//! - no body (or `{}`): the 24 hours ending now, filed under today (as before the body
//!   was read);
//! - `{"date": "2026-12-15"}`: the local calendar day, as `stagecal report --date`;
//! - `{"date": "2026-12-15", "period": "night"}`: the schedule's night of that date
//!   (from `[nightly] at` the day before to `at` on it), as the schedule makes it;
//! - `{"period": "day"}`, `{"period": "night"}`: the same, for today.

use crate::nightly::period::{parse_date, Period};
use crate::nightly::scheduler::{Job, Trigger};
use chrono::{DateTime, Local, NaiveDate, NaiveTime};

/// The fields a report request may have.
pub const FIELDS: [&str; 2] = ["date", "period"];

/// Which period of a date to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeriodChoice {
    /// The local calendar day.
    Day,
    /// The schedule's night: from `at` the day before to `at` on the date.
    Night,
}

/// The body of `POST /api/v1/reports`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReportRequest {
    /// The report's date (default: today).
    pub date: Option<NaiveDate>,
    /// The period (default: the 24 hours ending now without a date, else the day).
    pub period: Option<PeriodChoice>,
}

/// Why a report request cannot be done: the message of a 400 (malformed) or a 422 (a
/// date after today), and the body's field at fault when one is (`date`, `period`, an
/// unknown one).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// Not JSON, not an object, an unknown field, a field of the wrong type or value.
    #[error("{message}")]
    Malformed {
        /// What is wrong, for people.
        message: String,
        /// The field.
        field: Option<String>,
    },
    /// Well formed, but not a report that can be made.
    #[error("{message}")]
    Unprocessable {
        /// What is wrong, for people.
        message: String,
        /// The field.
        field: Option<String>,
    },
}

impl RequestError {
    fn malformed(field: Option<&str>, message: String) -> Self {
        RequestError::Malformed {
            message,
            field: field.map(str::to_string),
        }
    }

    fn unprocessable(field: &str, message: String) -> Self {
        RequestError::Unprocessable {
            message,
            field: Some(field.to_string()),
        }
    }
}

impl ReportRequest {
    /// Parses a body: none at all (zero bytes) is the default request.
    pub fn parse(body: &[u8]) -> Result<ReportRequest, RequestError> {
        let bad = |m: String| RequestError::malformed(None, m);
        // No body at all is the default request; anything else is a JSON document
        // or refused (a body of blanks is neither, as the API description says).
        if body.is_empty() {
            return Ok(ReportRequest::default());
        }
        let value: serde_json::Value = serde_json::from_slice(body)
            .map_err(|e| bad(format!("request body is not JSON: {e}")))?;
        if let Some(key) = super::body::duplicate_key(body) {
            let message = format!("{key}: given twice in one object; give it once");
            return Err(RequestError::malformed(Some(&key), message));
        }
        let serde_json::Value::Object(fields) = value else {
            return Err(bad(format!(
                "the request body is {value}: it must be a JSON object with the optional fields date and period, or empty"
            )));
        };
        let mut req = ReportRequest::default();
        for (key, v) in &fields {
            match key.as_str() {
                "date" => {
                    let bad = |m: String| RequestError::malformed(Some("date"), m);
                    let s = v.as_str().ok_or_else(|| {
                        bad(format!("date = {v}: must be a string, a date YYYY-MM-DD"))
                    })?;
                    let d = parse_date(s).map_err(|e| match e {
                        // A calendar date, but not one a report can be for.
                        crate::nightly::NightlyError::DateOutOfRange { .. } => {
                            RequestError::unprocessable("date", format!("date = {v}: {e}"))
                        }
                        _ => bad(format!(
                            "date = {v}: not a date YYYY-MM-DD (a calendar date, e.g. 2026-12-15)"
                        )),
                    })?;
                    req.date = Some(d);
                }
                "period" => {
                    req.period = Some(match v.as_str() {
                        Some("day") => PeriodChoice::Day,
                        Some("night") => PeriodChoice::Night,
                        _ => {
                            return Err(RequestError::malformed(Some("period"), format!(
                                "period = {v}: must be \"day\" (the local calendar day) or \"night\" (the schedule's night, from [nightly] at the day before)"
                            )))
                        }
                    })
                }
                other => {
                    return Err(RequestError::malformed(Some(other), format!(
                        "unknown field {other:?}: a report request has the optional fields {}",
                        FIELDS.join(" and ")
                    )))
                }
            }
        }
        Ok(req)
    }

    /// The on-demand job of this request at `now`, for the schedule's time of day
    /// `at`. A date after today is refused: its report would be empty, and filed as the
    /// newest it would make the schedule skip the nights before it.
    pub fn job(&self, now: &DateTime<Local>, at: NaiveTime) -> Result<Job, RequestError> {
        let today = now.date_naive();
        if let Some(d) = self.date.filter(|d| *d > today) {
            return Err(RequestError::unprocessable(
                "date",
                format!("date = \"{d}\" is after today ({today}): nothing to report yet"),
            ));
        }
        let job = |period: Period| Job {
            date: period.date,
            period,
            trigger: Trigger::Manual,
        };
        Ok(match (self.date, self.period) {
            (None, None) => Job::manual(now),
            (d, Some(PeriodChoice::Night)) => {
                job(Period::scheduled(&Local, d.unwrap_or(today), at))
            }
            (d, _) => job(Period::day(&Local, d.unwrap_or(today))),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nightly::period::PeriodKind;
    use chrono::TimeZone;

    fn malformed(body: &str) -> (String, Option<String>) {
        match ReportRequest::parse(body.as_bytes()) {
            Err(RequestError::Malformed { message, field }) => (message, field),
            other => panic!("{body}: {other:?}"),
        }
    }

    #[test]
    fn a_field_given_twice_is_malformed_and_named() {
        let (message, field) = malformed(r#"{"date": "2026-01-01", "date": "2026-01-02"}"#);
        assert_eq!(field.as_deref(), Some("date"));
        assert!(message.contains("twice"), "{message}");
    }

    #[test]
    fn no_body_and_an_empty_object_are_the_last_24_hours_and_blanks_are_refused() {
        let now = Local.with_ymd_and_hms(2026, 12, 16, 14, 0, 0).unwrap();
        let at = NaiveTime::from_hms_opt(2, 0, 0).unwrap();
        for body in ["", "{}", " {} \n"] {
            let job = ReportRequest::parse(body.as_bytes())
                .unwrap()
                .job(&now, at)
                .unwrap();
            assert_eq!(job.period.kind, PeriodKind::Since, "{body:?}");
            assert_eq!(job.date.to_string(), "2026-12-16");
            assert_eq!(job.trigger, Trigger::Manual);
        }
        // Blanks alone are no JSON document: refused, not taken for no body.
        for body in [" \n", "\t", "\r\n"] {
            assert!(
                matches!(
                    ReportRequest::parse(body.as_bytes()),
                    Err(RequestError::Malformed { .. })
                ),
                "{body:?}"
            );
        }
    }

    #[test]
    fn a_date_is_that_day_or_its_night() {
        let now = Local.with_ymd_and_hms(2026, 12, 16, 14, 0, 0).unwrap();
        let at = NaiveTime::from_hms_opt(2, 0, 0).unwrap();
        let job = |b: &str| ReportRequest::parse(b.as_bytes()).unwrap().job(&now, at);
        let day = job(r#"{"date":"2026-12-15"}"#).unwrap();
        assert_eq!(
            (day.period.kind, day.date.to_string()),
            (PeriodKind::Day, "2026-12-15".into())
        );
        assert_eq!(
            day.period.start,
            Local.with_ymd_and_hms(2026, 12, 15, 0, 0, 0).unwrap()
        );
        let night = job(r#"{"date":"2026-12-15","period":"night"}"#).unwrap();
        assert_eq!(night.period.kind, PeriodKind::Scheduled);
        assert_eq!(
            night.period.start,
            Local.with_ymd_and_hms(2026, 12, 14, 2, 0, 0).unwrap()
        );
        assert_eq!(
            night.period.end,
            Local.with_ymd_and_hms(2026, 12, 15, 2, 0, 0).unwrap()
        );
        let today = job(r#"{"period":"day"}"#).unwrap();
        assert_eq!(
            (today.period.kind, today.date.to_string()),
            (PeriodKind::Day, "2026-12-16".into())
        );
        match job(r#"{"date":"2026-12-17"}"#) {
            Err(RequestError::Unprocessable { message: m, .. }) => {
                assert!(m.contains("2026-12-17") && m.contains("after today"), "{m}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn every_malformed_body_names_its_field() {
        for (body, names, field) in [
            (
                r#"{"date":"2026-12-32"}"#,
                "date = \"2026-12-32\"",
                Some("date"),
            ),
            (
                r#"{"date":"2026-2-3"}"#,
                "date = \"2026-2-3\"",
                Some("date"),
            ),
            (
                r#"{"date":"yesterday"}"#,
                "date = \"yesterday\"",
                Some("date"),
            ),
            (r#"{"date":20261215}"#, "date = 20261215", Some("date")),
            (r#"{"date":null}"#, "date = null", Some("date")),
            (r#"{"period":"week"}"#, "period = \"week\"", Some("period")),
            (r#"{"period":1}"#, "period = 1", Some("period")),
            (
                r#"{"dat":"2026-12-15"}"#,
                "unknown field \"dat\"",
                Some("dat"),
            ),
            (
                r#"{"since":"7d"}"#,
                "unknown field \"since\"",
                Some("since"),
            ),
            ("[1]", "[1]", None),
            ("\"2026-12-15\"", "\"2026-12-15\"", None),
            ("{\"date\":", "not JSON", None),
        ] {
            let (m, f) = malformed(body);
            assert!(m.contains(names), "{body}: {m}");
            assert_eq!(f.as_deref(), field, "{body}: the field of {m}");
        }
    }
}
