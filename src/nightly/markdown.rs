//! `report.md`: the night's header (period, recordings, what needs attention), the
//! runs as [`crate::report::markdown`] renders them (headings one level down), and the
//! trends' control limits.
//!
//! Times are local, without an offset (the generation line says which zone), so the
//! file reads the same wherever it is made, apart from that line.

use super::data::NightlyReport;
use super::trend::Series;
use crate::report::num;
use std::fmt::Write;

/// A value with the metric's decimals.
fn value(s: &Series, v: f64) -> String {
    num(Some(v), s.metric.digits())
}

/// The local time of an RFC 3339 string as `YYYY-MM-DD HH:MM:SS` (as given when it
/// does not parse).
pub(crate) fn local_text(rfc3339: &str) -> String {
    chrono::DateTime::parse_from_rfc3339(rfc3339)
        .map(|t| t.format("%Y-%m-%d %H:%M:%S").to_string())
        .unwrap_or_else(|_| rfc3339.to_string())
}

/// Renders `report.md`.
pub fn render(r: &NightlyReport, period_text: &str) -> String {
    let n = &r.nightly;
    let mut s = String::new();
    let _ = writeln!(s, "# stagecal nightly report {}\n", n.period.date);
    let _ = writeln!(
        s,
        "Period: {period_text}. A recording belongs to the period by its file modification time.\n"
    );
    let _ = writeln!(s, "Generated: {}\n", n.generated_at);
    let _ = writeln!(
        s,
        "Recordings: {} in the period: {} from the store, {} analyzed, {} not usable.\n",
        n.recordings.len(),
        n.from_store,
        n.analyzed,
        n.failed
    );
    let _ = writeln!(s, "## Needs attention\n");
    let mut any = false;
    for o in &n.out_of_control {
        any = true;
        let _ = writeln!(
            s,
            "- Out of control: {} on {}: {} {}, {} ({})",
            o.title,
            o.night,
            num(Some(o.value), o.metric.digits()),
            o.metric.unit(),
            o.signal.describe(),
            num(Some(o.limit), o.metric.digits())
        );
    }
    for p in &n.problems {
        any = true;
        let _ = writeln!(s, "- Store: {p}");
    }
    for run in &r.report.runs {
        if let Some(why) = run.partial_why() {
            any = true;
            let _ = writeln!(
                s,
                "- Partial run: {} ({}-axis): {why}{}",
                run.recording,
                run.axis,
                if r.report.partial_allowed() {
                    " (used: --allow-partial)"
                } else {
                    " (left out of the workspace, Table 3 and the trends)"
                }
            );
        }
    }
    for c in n.recordings.iter().filter(|c| c.error.is_some()) {
        any = true;
        let _ = writeln!(
            s,
            "- Not usable: {}: {}",
            c.name,
            c.error.as_deref().unwrap_or("")
        );
    }
    if !any {
        let _ = writeln!(
            s,
            "Nothing: every trend is within its control limits, the store had no problem and every recording was usable."
        );
    }
    s.push('\n');
    if n.recordings.is_empty() {
        let _ = writeln!(
            s,
            "Nothing to report: no recording in `{}` was modified in the period.\n",
            n.recordings_dir
        );
    } else {
        let _ = writeln!(s, "## Recordings\n");
        let _ = writeln!(
            s,
            "| Recording | Modified (local) | Size (bytes) | Run from |"
        );
        let _ = writeln!(s, "|---|---|---:|---|");
        for c in &n.recordings {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                c.name,
                local_text(&c.modified),
                c.bytes,
                c.source.as_str()
            );
        }
        s.push('\n');
        // The runs as `replay --format markdown` renders them, one heading level down.
        for line in crate::report::markdown::render(&r.report).lines() {
            if line.starts_with('#') {
                s.push('#');
            }
            s.push_str(line);
            s.push('\n');
        }
        if let Some(note) = &n.workspace_note {
            let _ = writeln!(s, "\nWorkspace not computed: {note}.");
        }
        s.push('\n');
    }
    let t = &n.trends;
    let _ = writeln!(
        s,
        "## Trends, {} nights ({} to {})\n",
        t.nights, t.first_night, t.last_night
    );
    let _ = writeln!(s, "Each night is {}. Limits: {}.\n", t.grouped_by, t.limits);
    for l in &t.left_out {
        let _ = writeln!(s, "- Left out of the trends (partial run): {l}");
    }
    if !t.left_out.is_empty() {
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "| Metric | Nights | Latest | Centre | Sigma | LCL | UCL | Out of control |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|");
    for series in &t.series {
        let latest = series.points.last().map(|p| value(series, p.value));
        let l = series.limits;
        let ooc = series.points.iter().filter(|p| p.signal.is_some()).count();
        let _ = writeln!(
            s,
            "| {} ({}) | {} | {} | {} | {} | {} | {} | {} |",
            series.title,
            series.unit,
            series.points.len(),
            latest.unwrap_or_else(|| "-".into()),
            l.map_or("-".into(), |l| value(series, l.centre)),
            l.map_or("-".into(), |l| value(series, l.sigma)),
            l.map_or("-".into(), |l| value(series, l.lcl)),
            l.map_or("-".into(), |l| value(series, l.ucl)),
            if l.is_some() {
                ooc.to_string()
            } else {
                "-".into()
            }
        );
    }
    for series in t.series.iter().filter(|s| s.no_limits.is_some()) {
        let _ = writeln!(
            s,
            "\n- {}: {}",
            series.title,
            series.no_limits.as_deref().unwrap_or("")
        );
    }
    s
}
