//! The clock: when the next report is due ([`next_run`], pure) and where the time
//! comes from ([`Clock`]: now, and sleeping; [`MAX_NAP`], the longest sleep).

use super::super::period::local_at;
use chrono::{DateTime, Local, NaiveDate, NaiveTime, TimeZone};
use futures_util::future::BoxFuture;
use std::time::Duration;

/// Longest single sleep of the scheduler: it re-reads the wall clock this often.
pub const MAX_NAP: Duration = Duration::from_secs(60);

/// When the next report is due and its date, at `now`, for reports at `at` each day,
/// the last one made for `last_run` (`None`: never).
///
/// The most recent due date is today once `at` has passed, else yesterday. If the last
/// report is older than that, it is due now (a catch-up: `when == now`); otherwise
/// the next is the day after the most recent due date, at `at`.
pub fn next_run<Tz: TimeZone>(
    now: &DateTime<Tz>,
    at: NaiveTime,
    last_run: Option<NaiveDate>,
) -> (DateTime<Tz>, NaiveDate) {
    let tz = now.timezone();
    let today = now.date_naive();
    let due = if *now >= local_at(&tz, today, at) {
        today
    } else {
        today.pred_opt().unwrap_or(today)
    };
    match last_run {
        Some(last) if last < due => (now.clone(), due),
        _ => {
            let next = due.succ_opt().unwrap_or(due);
            (local_at(&tz, next, at), next)
        }
    }
}

/// Where the time comes from: now, and sleeping.
pub trait Clock: Send + Sync + 'static {
    /// The local time now.
    fn now(&self) -> DateTime<Local>;
    /// Resolves after `d` (by this clock).
    fn sleep(&self, d: Duration) -> BoxFuture<'static, ()> {
        Box::pin(tokio::time::sleep(d))
    }
}

impl<F> Clock for F
where
    F: Fn() -> DateTime<Local> + Send + Sync + 'static,
{
    fn now(&self) -> DateTime<Local> {
        self()
    }
}
