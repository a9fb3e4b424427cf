//! The period of a nightly report and local-time arithmetic (pure: every function takes
//! the time it needs; nothing here reads the clock).
//!
//! A period is half open, `[start, end)`, in local time:
//!
//! - `--date D`: the local calendar day D, from D 00:00 to D+1 00:00 (23 or 25 hours on
//!   the days clocks change); the report's date is D.
//! - `--since 24h` (`12h`, `7d`, ...): the span ending now; the report's date is the
//!   local date of now.
//! - a scheduled night (the daemon, at `at` each day): from yesterday's `at` to today's
//!   `at`, so consecutive nights cover every moment exactly once; the report's date is
//!   the day it runs.

use super::NightlyError;
use chrono::{DateTime, Days, LocalResult, NaiveDate, NaiveTime, TimeDelta, TimeZone};

/// How a period was asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeriodKind {
    /// A local calendar day (`--date`).
    Day,
    /// A span ending at a given time (`--since`).
    Since,
    /// A night of the scheduler (yesterday's `at` to today's `at`).
    Scheduled,
}

impl PeriodKind {
    /// Lower-case name, as in the JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            PeriodKind::Day => "day",
            PeriodKind::Since => "since",
            PeriodKind::Scheduled => "scheduled",
        }
    }
}

/// A span of hours or days as given to `--since` (`24h`, `7d`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Span {
    /// As written (normalized: `24h`).
    pub text: String,
    /// Its length.
    pub delta: TimeDelta,
}

impl Span {
    /// `24h`: the default period of `stagecal report`, the daemon's on-demand report
    /// and the bench's.
    pub fn day() -> Span {
        Span {
            text: "24h".into(),
            delta: TimeDelta::hours(24),
        }
    }
}

/// Longest span `--since` accepts: ten years of days (a longer one is a typo).
pub const MAX_SPAN_DAYS: i64 = 3660;

/// Parses `--since`: a whole number followed by `h` (hours) or `d` (days).
pub fn parse_span(s: &str) -> Result<Span, NightlyError> {
    let bad = |why| NightlyError::BadSpan {
        value: s.to_string(),
        why,
    };
    let t = s.trim();
    // Split off the last character (on a character boundary: `24µ` must not panic).
    let cut = t.char_indices().last().map_or(0, |(i, _)| i);
    let (digits, unit) = t.split_at(cut);
    let n: i64 = if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad("not a whole number followed by h or d"));
    } else {
        digits.parse().map_err(|_| bad("the number is too large"))?
    };
    if n == 0 {
        return Err(bad("the span is empty"));
    }
    let hours = match unit {
        "h" => n,
        "d" => n.checked_mul(24).ok_or(bad("the number is too large"))?,
        _ => return Err(bad("the unit is neither h nor d")),
    };
    if hours > MAX_SPAN_DAYS * 24 {
        return Err(bad("longer than ten years"));
    }
    Ok(Span {
        text: format!("{n}{unit}"),
        delta: TimeDelta::hours(hours),
    })
}

/// The dates a report may be for: those whose whole local day, in any time zone (UTC
/// -12 to +14), lies within the instants a recording's log time can hold as signed
/// 64-bit nanoseconds since 1970-01-01 (1970-01-01 to 2262-04-11): a day more inside
/// each end. A date beyond them would turn into nanoseconds that overflow, and select
/// every recording or none whatever their times.
pub fn date_range() -> (NaiveDate, NaiveDate) {
    (
        NaiveDate::from_ymd_opt(1970, 1, 2).unwrap_or(NaiveDate::MIN),
        NaiveDate::from_ymd_opt(2262, 4, 10).unwrap_or(NaiveDate::MAX),
    )
}

/// Parses a date `YYYY-MM-DD` (exactly: four-digit year, two-digit month and day, no
/// space around it: a quoted `" 2026-12-13"` is a mistake to say, and a directory of that
/// name is no night's), within [`date_range`].
pub fn parse_date(s: &str) -> Result<NaiveDate, NightlyError> {
    let bad = || NightlyError::BadDate {
        value: s.to_string(),
    };
    let d = NaiveDate::parse_from_str(s, "%Y-%m-%d").map_err(|_| bad())?;
    // chrono accepts `2026-1-3` and spaces around; the report directories are named in
    // the long form.
    if d.format("%Y-%m-%d").to_string() != s {
        return Err(bad());
    }
    let (first, last) = date_range();
    if d < first || d > last {
        return Err(NightlyError::DateOutOfRange {
            value: s.to_string(),
            first,
            last,
        });
    }
    Ok(d)
}

/// Parses a time of day `HH:MM` (24-hour clock).
pub fn parse_time(s: &str) -> Result<NaiveTime, NightlyError> {
    let bad = || NightlyError::BadTime {
        value: s.to_string(),
    };
    let t = NaiveTime::parse_from_str(s.trim(), "%H:%M").map_err(|_| bad())?;
    if t.format("%H:%M").to_string() != s.trim() {
        return Err(bad());
    }
    Ok(t)
}

/// The instant at which the clocks of `tz` show `time` on `date`.
///
/// On the day clocks go back, a time that occurs twice is its first occurrence; on the
/// day they go forward, a time that does not occur is the first one after the gap
/// (searched in 15-minute steps; gaps are at most a few hours).
pub fn local_at<Tz: TimeZone>(tz: &Tz, date: NaiveDate, time: NaiveTime) -> DateTime<Tz> {
    let naive = date.and_time(time);
    match tz.from_local_datetime(&naive) {
        LocalResult::Single(t) | LocalResult::Ambiguous(t, _) => t,
        LocalResult::None => (1..=96)
            .find_map(|step| {
                let later = naive.checked_add_signed(TimeDelta::minutes(15 * step))?;
                tz.from_local_datetime(&later).earliest()
            })
            .unwrap_or_else(|| tz.from_utc_datetime(&naive)),
    }
}

/// A period `[start, end)` and the date its report is filed under.
#[derive(Debug, Clone)]
pub struct Period<Tz: TimeZone = chrono::Local> {
    /// How it was asked for.
    pub kind: PeriodKind,
    /// `2026-12-13` for a day, `24h` for a span, `02:00` for a scheduled night.
    pub spec: String,
    /// First instant in the period.
    pub start: DateTime<Tz>,
    /// First instant after the period.
    pub end: DateTime<Tz>,
    /// The date of the report (its directory `OUT/YYYY-MM-DD`).
    pub date: NaiveDate,
}

impl<Tz: TimeZone> Period<Tz> {
    /// The local calendar day `date` of `tz`.
    pub fn day(tz: &Tz, date: NaiveDate) -> Period<Tz> {
        let midnight = NaiveTime::MIN;
        let next = date.checked_add_days(Days::new(1)).unwrap_or(date);
        Period {
            kind: PeriodKind::Day,
            spec: date.format("%Y-%m-%d").to_string(),
            start: local_at(tz, date, midnight),
            end: local_at(tz, next, midnight),
            date,
        }
    }

    /// The span ending at `now`, filed under the local date of `now`.
    pub fn since(now: &DateTime<Tz>, span: &Span) -> Period<Tz> {
        // A span of at most ten years from a clock within chrono's range; at its very
        // edge the span is cut rather than overflowing.
        let start = now
            .clone()
            .checked_sub_signed(span.delta)
            .unwrap_or_else(|| now.clone());
        Period {
            kind: PeriodKind::Since,
            spec: span.text.clone(),
            start,
            end: now.clone(),
            date: now.date_naive(),
        }
    }

    /// The scheduler's night of `date`: from `at` on the day before to `at` on `date`.
    pub fn scheduled(tz: &Tz, date: NaiveDate, at: NaiveTime) -> Period<Tz> {
        let before = date.checked_sub_days(Days::new(1)).unwrap_or(date);
        Period {
            kind: PeriodKind::Scheduled,
            spec: at.format("%H:%M").to_string(),
            start: local_at(tz, before, at),
            end: local_at(tz, date, at),
            date,
        }
    }

    /// Whether the instant `ns` (since the Unix epoch) is in the period.
    pub fn contains_ns(&self, ns: u64) -> bool {
        let ns = i128::from(ns);
        let start = self
            .start
            .timestamp_nanos_opt()
            .map_or(i128::MIN, i128::from);
        let end = self.end.timestamp_nanos_opt().map_or(i128::MAX, i128::from);
        start <= ns && ns < end
    }

    /// One phrase for people: "the local day 2026-12-13", "the 24h ending ...".
    pub fn describe(&self) -> String
    where
        Tz::Offset: std::fmt::Display,
    {
        let fmt = |t: &DateTime<Tz>| t.format("%Y-%m-%d %H:%M").to_string();
        match self.kind {
            PeriodKind::Day => format!(
                "the local day {} ({} to {}, local time)",
                self.spec,
                fmt(&self.start),
                fmt(&self.end)
            ),
            PeriodKind::Since => format!(
                "the {} ending {} local time (from {})",
                self.spec,
                fmt(&self.end),
                fmt(&self.start)
            ),
            PeriodKind::Scheduled => format!(
                "the night from {} to {}, local time (scheduled at {})",
                fmt(&self.start),
                fmt(&self.end),
                self.spec
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use chrono::{FixedOffset, Utc};

    fn date(s: &str) -> NaiveDate {
        parse_date(s).unwrap()
    }

    #[test]
    fn spans_are_hours_or_days() {
        assert_eq!(parse_span("24h").unwrap().delta, TimeDelta::hours(24));
        assert_eq!(parse_span("12h").unwrap().delta, TimeDelta::hours(12));
        // 7 d = 7 · 24 h = 168 h.
        assert_eq!(parse_span("7d").unwrap().delta, TimeDelta::hours(168));
        assert_eq!(parse_span(" 7d ").unwrap().text, "7d");
        for bad in [
            "",
            "h",
            "24",
            "24m",
            "-1h",
            "0h",
            "1.5h",
            "99999999999999999999h",
            "3661d",
        ] {
            assert!(parse_span(bad).is_err(), "{bad:?} accepted");
        }
        let e = parse_span("24m").unwrap_err().to_string();
        assert!(e.contains("24m") && e.contains("7d"), "{e}");
    }

    #[test]
    fn dates_and_times_are_strict() {
        assert_eq!(
            date("2026-12-13"),
            NaiveDate::from_ymd_opt(2026, 12, 13).unwrap()
        );
        for bad in [
            "2026-1-3",
            "2026-13-01",
            "13.12.2026",
            "",
            "2026-12-13x",
            "+262143-01-01",
            " 2026-12-13",
            "2026-12-13 ",
            "2026-12-13\n",
        ] {
            assert!(parse_date(bad).is_err(), "{bad:?} accepted");
        }
        assert_eq!(
            parse_time("02:00").unwrap(),
            NaiveTime::from_hms_opt(2, 0, 0).unwrap()
        );
        for bad in ["2:00", "24:00", "02:60", "02:00:00", "two"] {
            assert!(parse_time(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn a_day_is_midnight_to_midnight_in_the_zone() {
        // UTC+2: 2026-12-13 00:00 local is 2026-12-12 22:00 UTC.
        let tz = FixedOffset::east_opt(2 * 3600).unwrap();
        let p = Period::day(&tz, date("2026-12-13"));
        assert_eq!(p.start.to_rfc3339(), "2026-12-13T00:00:00+02:00");
        assert_eq!(p.end.to_rfc3339(), "2026-12-14T00:00:00+02:00");
        assert_eq!(p.date, date("2026-12-13"));
        // 2026-12-12 22:00 UTC = 1_797_112_800 s is the first instant in the day; one ns
        // before is not, and the next local midnight is out (half open).
        let start = 1_797_112_800u64 * 1_000_000_000;
        assert!(p.contains_ns(start));
        assert!(!p.contains_ns(start - 1));
        assert!(p.contains_ns(start + 86_400 * 1_000_000_000 - 1));
        assert!(!p.contains_ns(start + 86_400 * 1_000_000_000));
    }

    #[test]
    fn extreme_dates_do_not_panic() {
        let last = NaiveDate::MAX;
        let p = Period::day(&Utc, last);
        assert!(p.start <= p.end);
        let p = Period::day(&chrono::Local, NaiveDate::MIN);
        assert!(p.start <= p.end);
    }

    #[test]
    fn since_ends_now_and_is_filed_under_today() {
        let now = Utc.with_ymd_and_hms(2026, 12, 13, 11, 37, 0).unwrap();
        let p = Period::since(&now, &parse_span("24h").unwrap());
        assert_eq!(
            p.start,
            Utc.with_ymd_and_hms(2026, 12, 12, 11, 37, 0).unwrap()
        );
        assert_eq!(p.end, now);
        assert_eq!(p.date, date("2026-12-13"));
        assert!(p.describe().starts_with("the 24h ending 2026-12-13 11:37"));
    }

    #[test]
    fn a_scheduled_night_runs_from_yesterdays_slot_to_todays() {
        let at = parse_time("02:00").unwrap();
        let p = Period::scheduled(&Utc, date("2026-12-13"), at);
        assert_eq!(
            p.start,
            Utc.with_ymd_and_hms(2026, 12, 12, 2, 0, 0).unwrap()
        );
        assert_eq!(p.end, Utc.with_ymd_and_hms(2026, 12, 13, 2, 0, 0).unwrap());
        // The next night starts where this one ends.
        let q = Period::scheduled(&Utc, date("2026-12-14"), at);
        assert_eq!(q.start, p.end);
    }
}
