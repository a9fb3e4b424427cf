//! The fleet view on a daemon whose store is central (`[store] url = "postgres://…"`):
//! `GET /api/v1/fleet` (the JSON `stagecal fleet` writes as `fleet.json`) and the
//! console's `/fleet` page (its `index.html`), made from the central store's latest
//! revisions when asked. A daemon without a central store has no fleet to show: 404.

use super::error::{ApiError, ApiResult};
use crate::daemon::app::App;
use axum::extract::{RawQuery, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// The longest window and overdue age accepted, days (a century).
const MAX_DAYS: f64 = 36_525.0;

/// The query: `since_days` (unset: every run) and `overdue_days` (default 7).
fn query(q: Option<&str>) -> ApiResult<(Option<f64>, f64)> {
    let bad = |field: &str, message: String| {
        ApiError::new(StatusCode::BAD_REQUEST, message).with_field(Some(field.to_string()))
    };
    let (mut since, mut overdue) = (None, None);
    for pair in q.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let slot = match k {
            "since_days" => &mut since,
            "overdue_days" => &mut overdue,
            other => {
                return Err(bad(
                    other,
                    format!(
                        "{other:?} is not a parameter of the fleet view (since_days, overdue_days)"
                    ),
                ))
            }
        };
        let days = v
            .parse::<f64>()
            .ok()
            .filter(|d| d.is_finite() && *d > 0.0 && *d <= MAX_DAYS)
            .ok_or_else(|| {
                bad(
                    k,
                    format!("{k} {v:?} is not a number of days above 0 and at most {MAX_DAYS}"),
                )
            })?;
        if slot.replace(days).is_some() {
            return Err(bad(k, format!("{k} is given twice")));
        }
    }
    Ok((since, overdue.unwrap_or(7.0)))
}

/// The fleet view from the central store ([`read_central`]).
async fn fleet(app: &Arc<App>, q: Option<&str>) -> ApiResult<crate::fleet::Fleet> {
    let (since_days, overdue_days) = query(q)?;
    let Ok(crate::store::StoreTarget::Postgres(url)) = app.config.store.target() else {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "this daemon's store is not central: the fleet view needs [store] url = \"postgres://…\"",
        ));
    };
    // Each run's report JSON is read into its small view as it arrives: a store of
    // years holds far more JSON than the daemon should.
    let gathered = read_central(url, |c| {
        let mut g = crate::fleet::Gather::default();
        c.each_latest_run(None, &mut |st, rec, rev, started, json| {
            g.add(&st, &rec, rev, started, json)
        })?;
        Ok(g)
    })
    .await?;
    let now = crate::clock::now_ns();
    let since_ns = since_days.map(|d| now.saturating_sub((d * 86_400e9) as u64));
    Ok(gathered.finish(since_ns, now, overdue_days))
}

/// `read` on a read-only connection to the central store at `url`, on the blocking
/// pool (a connection given up after `store::forward::CONNECT_LIMIT`); 503 naming why
/// when the store cannot be read.
pub(super) async fn read_central<T: Send + 'static>(
    url: String,
    read: impl FnOnce(
            &mut crate::store::central::Central,
        ) -> Result<T, crate::store::central::CentralError>
        + Send
        + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(move || {
        let mut c = crate::store::central::Central::connect_within(
            &url,
            crate::store::forward::CONNECT_LIMIT,
            true,
        )?;
        read(&mut c)
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
    .map_err(|e| {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the central store cannot be read: {}",
                crate::outcome::sentence(&e)
            ),
        )
    })
}

/// `GET /api/v1/fleet`: the fleet view's JSON.
pub(super) async fn fleet_json(
    State(app): State<Arc<App>>,
    RawQuery(q): RawQuery,
) -> ApiResult<Response> {
    let f = fleet(&app, q.as_deref()).await?;
    Ok((
        [(header::CONTENT_TYPE, "application/json")],
        crate::fleet::page::json(&f),
    )
        .into_response())
}

/// `GET /fleet`: the fleet view's page (self-contained: its style inline, its charts
/// SVG, no script, which its policy forbids).
pub(super) async fn fleet_page(
    State(app): State<Arc<App>>,
    RawQuery(q): RawQuery,
) -> ApiResult<Response> {
    let f = fleet(&app, q.as_deref()).await?;
    let mut res = (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        crate::fleet::page::html(&f),
    )
        .into_response();
    for (k, v) in [
        (
            "content-security-policy",
            "default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
        ),
        ("x-content-type-options", "nosniff"),
        ("cache-control", "no-cache"),
    ] {
        res.headers_mut().insert(k, HeaderValue::from_static(v));
    }
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::query;

    #[test]
    fn the_query_takes_days_in_range_once_each() {
        assert_eq!(query(None).unwrap(), (None, 7.0));
        assert_eq!(
            query(Some("since_days=30&overdue_days=2.5")).unwrap(),
            (Some(30.0), 2.5)
        );
        for (q, field) in [
            ("since_days=0", "since_days"),
            ("since_days=-1", "since_days"),
            ("since_days=NaN", "since_days"),
            ("since_days=inf", "since_days"),
            ("overdue_days=40000", "overdue_days"),
            ("since_days=1&since_days=2", "since_days"),
            ("station=a", "station"),
        ] {
            let e = query(Some(q)).unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{q}");
        }
    }
}
