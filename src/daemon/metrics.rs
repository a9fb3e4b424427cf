//! Prometheus text-format metrics: the daemon's counters kept as atomics, rendered on
//! demand with the figures their owners read at that time (the sessions', the Foxglove
//! live view's).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// Counters of the daemon.
#[derive(Default)]
pub struct Metrics {
    /// HTTP requests by (route, status).
    pub http: Mutex<BTreeMap<(String, u16), u64>>,
    /// Recorder bytes of sessions that have ended.
    pub recorder_bytes: AtomicU64,
}

/// The figures of this run's sessions (running and ended), read at render time.
#[derive(Default)]
pub struct LiveFigures {
    /// Sessions by state.
    pub by_state: BTreeMap<&'static str, u64>,
    /// Samples of this run's sessions.
    pub samples: u64,
    /// Points of this run's sessions.
    pub points: u64,
    /// Samples lost in gaps of this run's sessions.
    pub dropped: u64,
    /// Viewer drops of this run's sessions.
    pub viewer_drops: u64,
    /// Chunk flushes by the recorders of this run's sessions, so far.
    pub flushes: u64,
}

impl Metrics {
    /// Counts one HTTP request.
    pub fn http(&self, route: &str, status: u16) {
        *crate::sync::lock(&self.http, "http metrics")
            .entry((route.to_string(), status))
            .or_insert(0) += 1;
    }

    /// Renders the exposition text: these counters, the sessions' `live` figures and,
    /// when the Foxglove live view is on, its figures (its owner reads them: the
    /// counters here are the daemon's own).
    pub fn render(
        &self,
        live: &LiveFigures,
        foxglove: Option<&super::foxglove::Figures>,
        central: Option<&super::app::CentralFigures>,
        archive: Option<&super::app::ArchiveFigures>,
    ) -> String {
        let mut s = String::new();
        let c = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let _ = writeln!(s, "# HELP stagecal_sessions Sessions by state.");
        let _ = writeln!(s, "# TYPE stagecal_sessions gauge");
        for state in crate::model::SessionState::ALL.map(|s| s.as_str()) {
            let _ = writeln!(
                s,
                "stagecal_sessions{{state=\"{state}\"}} {}",
                live.by_state.get(state).copied().unwrap_or(0)
            );
        }
        let counter = |s: &mut String, name: &str, help: &str, v: u64| {
            let _ = writeln!(s, "# HELP {name} {help}");
            let _ = writeln!(s, "# TYPE {name} counter");
            let _ = writeln!(s, "{name} {v}");
        };
        counter(
            &mut s,
            "stagecal_samples_ingested_total",
            "DAQ samples ingested (all channels).",
            live.samples,
        );
        counter(
            &mut s,
            "stagecal_samples_dropped_total",
            "DAQ samples lost in gaps.",
            live.dropped,
        );
        counter(
            &mut s,
            "stagecal_points_captured_total",
            "Calibration points captured.",
            live.points,
        );
        counter(
            &mut s,
            "stagecal_viewer_events_dropped_total",
            "Events dropped for slow viewers.",
            live.viewer_drops,
        );
        counter(
            &mut s,
            "stagecal_recorder_bytes_total",
            "Bytes written by recorders of ended sessions.",
            c(&self.recorder_bytes),
        );
        counter(
            &mut s,
            "stagecal_recorder_flushes_total",
            "Chunk flushes by the recorders of this run's sessions.",
            live.flushes,
        );
        if let Some(f) = foxglove {
            render_foxglove(&mut s, f);
        }
        if let Some(c) = central {
            render_central(&mut s, c);
        }
        if let Some(a) = archive {
            render_archive(&mut s, a);
        }
        let _ = writeln!(
            s,
            "# HELP stagecal_http_requests_total HTTP requests by route and status."
        );
        let _ = writeln!(s, "# TYPE stagecal_http_requests_total counter");
        {
            let m = crate::sync::lock(&self.http, "http metrics");
            for ((route, status), n) in m.iter() {
                let _ = writeln!(
                    s,
                    "stagecal_http_requests_total{{route=\"{route}\",status=\"{status}\"}} {n}"
                );
            }
        }
        s
    }
}

/// One metric with a single value: its HELP, TYPE and value lines.
fn metric_line(s: &mut String, name: &str, kind: &str, help: &str, value: &str) {
    let _ = writeln!(s, "# HELP {name} {help}");
    let _ = writeln!(s, "# TYPE {name} {kind}");
    let _ = writeln!(s, "{name} {value}");
}

/// The central store's lines (only when the station forwards to one).
fn render_central(s: &mut String, c: &super::app::CentralFigures) {
    let mut one = |name: &str, kind: &str, help: &str, value: String| {
        metric_line(s, name, kind, help, &value)
    };
    one(
        "stagecal_central_up",
        "gauge",
        "1 when the last attempt reached the central store, else 0.",
        u8::from(c.status.connected && c.status.problem().is_none()).to_string(),
    );
    // An outbox that cannot be read has no depth to show: the line is left out, and
    // `stagecal_central_up` says 0 through the forwarder's own error.
    if let Some(b) = c.backlog {
        one(
            "stagecal_outbox_depth",
            "gauge",
            "Outbox entries waiting for the central store (a row written twice while it waits is two entries; it is sent once).",
            b.depth.to_string(),
        );
    }
    one(
        "stagecal_outbox_oldest_age_seconds",
        "gauge",
        "Age of the oldest row waiting in the outbox (0 when none waits), s.",
        format!("{:.3}", c.oldest_age_s),
    );
    one(
        "stagecal_outbox_forwarded_total",
        "counter",
        "Outbox entries the central store has received since the start.",
        c.status.forwarded.to_string(),
    );
    one(
        "stagecal_central_failures_total",
        "counter",
        "Attempts to reach or write the central store that failed since the start.",
        c.status.failures.to_string(),
    );
}

/// The archive's lines (only when the station uploads to one).
fn render_archive(s: &mut String, a: &super::app::ArchiveFigures) {
    let mut one = |name: &str, kind: &str, help: &str, value: String| {
        metric_line(s, name, kind, help, &value)
    };
    one(
        "stagecal_archive_up",
        "gauge",
        "1 when the last upload to the archive succeeded (or none was needed), else 0.",
        u8::from(a.status.problem().is_none() && a.backlog.is_some()).to_string(),
    );
    if let Some(b) = a.backlog {
        one(
            "stagecal_archive_pending",
            "gauge",
            "Finished recordings waiting for their verified upload to the archive.",
            b.depth.to_string(),
        );
    }
    one(
        "stagecal_archive_oldest_pending_age_seconds",
        "gauge",
        "Age of the oldest recording waiting for the archive (0 when none waits), s.",
        format!("{:.3}", a.oldest_age_s),
    );
    one(
        "stagecal_archive_uploaded_total",
        "counter",
        "Recordings uploaded to the archive and verified since the start.",
        a.status.uploaded.to_string(),
    );
    one(
        "stagecal_archive_failures_total",
        "counter",
        "Upload attempts to the archive that failed since the start.",
        a.status.failures.to_string(),
    );
    one(
        "stagecal_archive_gone_total",
        "counter",
        "Recordings that left the recordings directory before their upload since the start (not in the archive).",
        a.status.gone.to_string(),
    );
    one(
        "stagecal_archive_local_removed_total",
        "counter",
        "Local copies removed since the start once their upload verified (keep_local_days).",
        a.status.removed.to_string(),
    );
}

/// The Foxglove live view's lines (only when it is on).
fn render_foxglove(s: &mut String, f: &super::foxglove::Figures) {
    // One metric's HELP and TYPE lines, and its value when it has a single one.
    let mut head = |name: &str, kind: &str, help: &str, value: Option<u64>| {
        let _ = writeln!(s, "# HELP {name} {help}");
        let _ = writeln!(s, "# TYPE {name} {kind}");
        if let Some(v) = value {
            let _ = writeln!(s, "{name} {v}");
        }
    };
    head(
        "stagecal_foxglove_clients",
        "gauge",
        "Foxglove clients connected.",
        Some(f.clients),
    );
    head(
        "stagecal_foxglove_messages_published_total",
        "counter",
        "Messages given to the Foxglove server for its subscribers.",
        Some(f.published),
    );
    head(
        "stagecal_foxglove_messages_dropped_total",
        "counter",
        "Messages dropped for the Foxglove view (a session's queue to it was full); the session loses nothing.",
        Some(f.dropped),
    );
    head(
        "stagecal_foxglove_session_messages_dropped_total",
        "counter",
        "The same, by session (running ones and the latest ended).",
        None,
    );
    for (id, n) in &f.dropped_by_session {
        let _ = writeln!(
            s,
            "stagecal_foxglove_session_messages_dropped_total{{session=\"{id}\"}} {n}"
        );
    }
}
