//! The fleet view's files: `fleet.json` (the [`Fleet`] as it is), `fleet.csv` (the
//! latest complete run per station and axis, one row each) and `index.html` (a
//! self-contained page in the nightly report's style: the latest runs, the stations
//! overdue, the comparisons, and one SVG control chart per metric and axis with every
//! station on it).

use super::{Chart, Fleet};
use crate::nightly::mdhtml::esc;
use std::fmt::Write;

/// The page's style: the nightly report's.
const CSS: &str = include_str!("../nightly/page.css");

/// Colours of the stations on a chart (Okabe–Ito, distinguishable with colour-blind
/// vision), in station order; more stations reuse them with their names in the legend.
const COLOURS: &[&str] = &[
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#000000",
];

fn num(v: Option<f64>, digits: usize) -> String {
    v.filter(|v| v.is_finite())
        .map_or_else(String::new, |v| format!("{v:.digits$}"))
}

fn date(ns: u64) -> String {
    chrono::DateTime::from_timestamp_nanos(i64::try_from(ns).unwrap_or(i64::MAX))
        .format("%Y-%m-%d %H:%M UTC")
        .to_string()
}

/// `fleet.json`.
pub fn json(f: &Fleet) -> String {
    // A Fleet holds no map with non-string keys: serialising cannot fail.
    let mut s = serde_json::to_string_pretty(f).unwrap_or_else(|_| "{}".into());
    s.push('\n');
    s
}

/// `fleet.csv`: the latest complete run per station and axis.
pub fn csv(f: &Fleet) -> String {
    let mut s = String::from(
        "station,axis,recording,started,stage_id,ratio,ratio_U,ratio_k,stroke_input_um,stroke_output_um,error_sd_um,iso230_accuracy_um,warnings\n",
    );
    for r in &f.latest {
        let field = |v: &str| {
            if v.contains([',', '"', '\n']) {
                format!("\"{}\"", v.replace('"', "\"\""))
            } else {
                v.to_string()
            }
        };
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            field(&r.station),
            r.axis,
            field(&r.recording),
            date(r.started_ns),
            field(r.stage_id.as_deref().unwrap_or("")),
            num(r.ratio, 6),
            num(r.ratio_u, 6),
            num(r.ratio_k, 3),
            num(r.stroke_input_um, 3),
            num(r.stroke_output_um, 3),
            num(r.error_sd_um, 4),
            num(r.iso_accuracy_um, 4),
            r.warnings
        );
    }
    s
}

/// `index.html`.
pub fn html(f: &Fleet) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>stagecal fleet</title><style>{CSS}</style></head><body>\n<h1>stagecal fleet</h1>\n"
    );
    let since = f.since_ns.map_or_else(
        || "all runs".to_string(),
        |n| format!("runs since {}", date(n)),
    );
    let _ = writeln!(
        s,
        "<p class=\"meta\">{} station(s), {} run(s) ({since}); made {}.</p>",
        f.stations.len(),
        f.runs,
        date(f.generated_ns)
    );
    for p in &f.problems {
        let _ = writeln!(s, "<p class=\"nofig\">{}</p>", esc(p));
    }

    s.push_str("<h2>Latest complete run per station and axis</h2>\n<div class=\"scroll\"><table><thead><tr><th>Station</th><th>Axis</th><th>Recording</th><th>Started</th><th>Stage</th><th class=\"num\">Ratio</th><th class=\"num\">U (k)</th><th class=\"num\">Input stroke, µm</th><th class=\"num\">Output stroke, µm</th><th class=\"num\">Error SD, µm</th><th class=\"num\">ISO 230-2 A, µm</th></tr></thead><tbody>\n");
    for r in &f.latest {
        let u = match (r.ratio_u, r.ratio_k) {
            (Some(u), Some(k)) => format!("{u:.6} ({k:.2})"),
            _ => String::new(),
        };
        let _ = writeln!(
            s,
            "<tr><th>{}</th><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{u}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            esc(&r.station),
            esc(&r.axis),
            esc(&r.recording),
            date(r.started_ns),
            esc(r.stage_id.as_deref().unwrap_or("")),
            num(r.ratio, 6),
            num(r.stroke_input_um, 3),
            num(r.stroke_output_um, 3),
            num(r.error_sd_um, 4),
            num(r.iso_accuracy_um, 4),
        );
    }
    s.push_str("</tbody></table></div>\n");

    let _ = writeln!(
        s,
        "<h2>Overdue (no complete run in the last {} days)</h2>",
        f.overdue_days
    );
    if f.overdue.is_empty() {
        s.push_str("<p class=\"nothing\">No station is overdue.</p>\n");
    } else {
        s.push_str("<table><thead><tr><th>Station</th><th>Latest complete run</th><th class=\"num\">Days since</th></tr></thead><tbody>\n");
        for o in &f.overdue {
            let _ = writeln!(
                s,
                "<tr><th>{}</th><td>{}</td><td class=\"num\">{}</td></tr>",
                esc(&o.station),
                o.latest_ns
                    .map_or_else(|| "none in the window".into(), date),
                num(o.age_days, 1)
            );
        }
        s.push_str("</tbody></table>\n");
    }

    s.push_str("<h2>Station to station: the normalised error</h2>\n<p>E<sub>n</sub> = (r<sub>a</sub> − r<sub>b</sub>) / √(U<sub>a</sub>² + U<sub>b</sub>²) of the latest complete runs of one stage type and axis; |E<sub>n</sub>| ≤ 1: the stations agree (ISO/IEC 17043, ISO 13528; it assumes the two results are uncorrelated).</p>\n");
    if f.comparisons.is_empty() {
        s.push_str("<p class=\"nothing\">No two stations measured the same stage type on the same axis with an uncertainty budget.</p>\n");
    } else {
        s.push_str("<table><thead><tr><th>Stage</th><th>Axis</th><th>Stations</th><th class=\"num\">r<sub>a</sub> − r<sub>b</sub></th><th class=\"num\">√(U<sub>a</sub>² + U<sub>b</sub>²)</th><th class=\"num\">E<sub>n</sub></th><th>Verdict</th></tr></thead><tbody>\n");
        for c in &f.comparisons {
            let verdict = if c.agree {
                "agree".to_string()
            } else {
                "<span class=\"tag bad\">disagree</span>".to_string()
            };
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td>{}</td><th>{} − {}</th><td class=\"num\">{:.6}</td><td class=\"num\">{:.6}</td><td class=\"num\">{:.2}</td><td>{verdict}</td></tr>",
                esc(&c.stage_id),
                esc(&c.axis),
                esc(&c.a),
                esc(&c.b),
                c.difference,
                c.combined_u,
                c.en
            );
        }
        s.push_str("</tbody></table>\n");
    }

    s.push_str("<h2>Control charts</h2>\n<p>Individuals (XmR) charts, one per station on each: centre = mean of the station's first up to 20 complete runs, σ = mean moving range / 1.128, limits = centre ± 3σ (dashed, in the station's colour).</p>\n<div class=\"figures\">\n");
    for c in &f.charts {
        s.push_str(&chart(c));
    }
    s.push_str("</div>\n</body></html>\n");
    s
}

/// One chart as an inline SVG figure.
fn chart(c: &Chart) -> String {
    let (w, h, left, right, top, bottom) = (560.0, 300.0, 70.0, 130.0, 20.0, 40.0);
    let all: Vec<(u64, f64)> = c
        .stations
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .collect();
    let mut values: Vec<f64> = all.iter().map(|p| p.1).collect();
    for s in &c.stations {
        if let Some(l) = s.limits {
            values.extend([l.ucl, l.lcl]);
        }
    }
    let title = match c.metric {
        "ratio" => format!("Reduction ratio, {} axis", c.axis),
        _ => format!("Error SD of the {} axis, µm", c.axis),
    };
    let (Some(t0), Some(t1)) = (all.iter().map(|p| p.0).min(), all.iter().map(|p| p.0).max())
    else {
        return format!(
            "<figure><p class=\"nofig\">{}: no complete run.</p></figure>\n",
            esc(&title)
        );
    };
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let pad = if hi > lo {
        (hi - lo) * 0.08
    } else {
        lo.abs().max(1e-9) * 0.01
    };
    let (lo, hi) = (lo - pad, hi + pad);
    let span_t = (t1 - t0).max(1) as f64;
    let x = |t: u64| left + (t - t0) as f64 / span_t * (w - left - right);
    let y = |v: f64| top + (hi - v) / (hi - lo) * (h - top - bottom);
    let mut s = String::new();
    let _ = write!(
        s,
        "<figure><svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {w} {h}\" role=\"img\" aria-label=\"{t}\"><rect x=\"{left}\" y=\"{top}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#c9d1d9\"/>",
        w - left - right,
        h - top - bottom,
        t = esc(&title)
    );
    for v in [lo + pad, hi - pad] {
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"end\">{}</text>",
            left - 4.0,
            y(v) + 4.0,
            format_value(v)
        );
    }
    let _ = write!(
        s,
        "<text x=\"{left}\" y=\"{}\" font-size=\"11\">{}</text><text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"end\">{}</text>",
        h - 18.0,
        &date(t0)[..10],
        w - right,
        h - 18.0,
        &date(t1)[..10]
    );
    for (i, st) in c.stations.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        if let Some(l) = st.limits {
            for v in [l.ucl, l.centre, l.lcl] {
                let dash = if v == l.centre { "2 3" } else { "6 4" };
                let _ = write!(
                    s,
                    "<line x1=\"{left}\" x2=\"{}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"{colour}\" stroke-dasharray=\"{dash}\" stroke-width=\"1\"/>",
                    w - right,
                    y(v),
                    y(v)
                );
            }
        }
        let path: Vec<String> = st
            .points
            .iter()
            .map(|&(t, v)| format!("{:.1},{:.1}", x(t), y(v)))
            .collect();
        let _ = write!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>",
            path.join(" ")
        );
        for &(t, v) in &st.points {
            let out = st.outside.contains(&(t, v));
            let _ = write!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{}\" fill=\"{}\" stroke=\"{colour}\"><title>{}: {} at {}</title></circle>",
                x(t),
                y(v),
                if out { 5 } else { 3 },
                if out { "#fff" } else { colour },
                esc(&st.station),
                format_value(v),
                date(t)
            );
        }
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"12\" fill=\"{colour}\">{}</text>",
            w - right + 8.0,
            top + 14.0 + 16.0 * i as f64,
            esc(&st.station)
        );
    }
    let _ = writeln!(s, "</svg><figcaption>{}</figcaption></figure>", esc(&title));
    s
}

fn format_value(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.3}")
    } else {
        format!("{v:.5}")
    }
}

#[cfg(test)]
mod tests {
    use super::super::{build, FleetRun};
    use super::*;

    fn run(station: &str, started_ns: u64, ratio: f64) -> FleetRun {
        FleetRun {
            station: station.into(),
            recording: format!("{station},{started_ns}.mcap"),
            revision: 1,
            started_ns,
            axis: "x".into(),
            stage_id: Some("s".into()),
            complete: true,
            ratio: Some(ratio),
            ratio_u: Some(0.0005),
            ratio_k: Some(2.0),
            stroke_input_um: Some(350.0),
            stroke_output_um: None,
            error_sd_um: Some(0.04),
            iso_accuracy_um: None,
            warnings: 1,
        }
    }

    #[test]
    fn the_csv_has_one_row_per_latest_run_with_its_fields_quoted_where_needed() {
        let f = build(
            &[run("a<b>", 1, 0.31), run("c", 2, 0.3102)],
            None,
            3,
            7.0,
            vec![],
        );
        let csv = csv(&f);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("station,axis,recording,started,"));
        assert!(lines[1].starts_with("a<b>,x,\"a<b>,1.mcap\",1970-01-01 00:00 UTC,s,0.310000,0.000500,2.000,350.000,,0.0400,,1"), "{}", lines[1]);
        let page = html(&f);
        assert!(page.contains("<th>a&lt;b&gt;</th>"), "names are escaped");
        assert!(!page.contains("<th>a<b></th>"));
        assert!(page.contains("E<sub>n</sub>"));
        // (0.31 − 0.3102) / √(2)·0.0005 = −0.28: they agree.
        assert!(
            page.contains("<td class=\"num\">-0.28</td><td>agree</td>"),
            "{page}"
        );
        let back: serde_json::Value = serde_json::from_str(&json(&f)).unwrap();
        assert_eq!(back["comparisons"][0]["agree"], true);
    }
}
