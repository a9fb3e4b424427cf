//! `index.html`: one self-contained page (inline CSS, inline SVG, no script, no
//! external asset), readable on screen and on paper (`@media print`).
//!
//! From the top, the night at a glance: what needs attention (out-of-control trend
//! values, store problems, unusable recordings, partial runs, warnings), the summary
//! of all runs, the workspace (or why there is none), Table 3, and the trends as
//! control charts. Then every run in the order it was made, each a `<details>` (closed
//! on screen, open and on a page of its own in print) with its tables in the paper's
//! layout (as `report.md` has them, via [`super::mdhtml`]) and its figures; last an
//! appendix of the runs' uncertainty budgets.
//!
//! The page is also well-formed XML (void elements are self-closed, every attribute is
//! quoted, text is escaped), which the tests check.
//!
//! A little over 600 lines: the page is one document read from top to bottom, and its
//! sections are written in that order here, so that a change to what the page says is
//! found where it appears.

use super::data::{NightlyReport, RunSource};
use super::mdhtml::{esc, inline, to_html};
use super::plot::{self, Figure};
use super::NightlyFile;
use crate::report::{num, Report, RunReport};
use std::collections::BTreeMap;
use std::fmt::Write;

/// The style sheet (no `<` or `&` in it, so the page stays well-formed XML;
/// the well-formedness check of `tests/nightly/page.rs` catches one).
const CSS: &str = include_str!("page.css");

/// The run's part of `report::markdown`, from its heading to the workspace line,
/// without its heading (the page's `<summary>` says it) nor its uncertainty budgets
/// (the appendix has them: [`budget_markdown`]).
fn run_markdown(run: &RunReport) -> String {
    let single = crate::run::assemble(vec![run.clone()], Vec::new(), false);
    let md = crate::report::markdown::render(&single);
    let start = md.find("\n## ").map_or(0, |i| i + 1);
    let end = md.find("**Workspace**").unwrap_or(md.len()).max(start);
    let body = &md[start..end];
    let body = body.split_once('\n').map_or("", |(_, rest)| rest);
    body.replacen(&budget_markdown(run), "", 1)
}

/// The run's uncertainty budgets as `report::markdown` renders them.
fn budget_markdown(run: &RunReport) -> String {
    let mut b = String::new();
    crate::report::budget::markdown(&mut b, run);
    b
}

/// The appendix: every run's uncertainty budgets, in the runs' order.
fn budgets(s: &mut String, report: &Report) {
    s.push_str("<section id=\"budgets\" class=\"appendix\">\n<h2>Appendix: uncertainty budgets</h2>\n<p class=\"meta\">The GUM budget of each run's ratio and strokes: every row with its source, distribution, divisor, sensitivity coefficient and contribution.</p>\n<p class=\"print-only\">Printed: each budget's result (u_c, ν_eff, k, U); its rows are on this page on screen and in report.md.</p>\n");
    for (i, run) in report.runs.iter().enumerate() {
        let md = budget_markdown(run);
        if md.trim().is_empty() {
            continue;
        }
        let _ = writeln!(
            s,
            "<details class=\"budget\" id=\"budget-{}\">\n<summary><h3>Run {}: <a href=\"#run-{}\">{}</a> ({} run){}</h3></summary>",
            i + 1,
            i + 1,
            i + 1,
            esc(&run.recording),
            run.axis,
            twin_tag(run)
        );
        s.push_str(&to_html(&md, 2));
        s.push_str("</details>\n");
    }
    s.push_str("</section>\n");
}

/// Table 3 as `report::markdown` renders it, from its caption on.
fn table3_markdown(report: &Report) -> Option<String> {
    let only = Report {
        format: report.format.clone(),
        runs: Vec::new(),
        workspace_um: None,
        table3: Some(report.table3.clone()?),
        warnings: Vec::new(),
        partial: None,
        workspace_uncertainty: None,
    };
    let md = crate::report::markdown::render(&only);
    md.find("**Table 3.**").map(|i| md[i..].to_string())
}

/// A figure with its caption.
fn figure_html(s: &mut String, f: &Figure, caption: &str) {
    s.push_str("<figure>\n");
    match &f.svg {
        Ok(svg) => s.push_str(svg),
        Err(why) => {
            let _ = writeln!(
                s,
                "<p class=\"nofig\">No figure: {}</p>",
                esc(&why.to_string())
            );
        }
    }
    let _ = writeln!(s, "<figcaption>{caption}</figcaption>\n</figure>");
}

/// Renders the page.
/// `written` are the files of the night this run writes: the page links those only.
pub fn render(r: &NightlyReport, period_text: &str, written: &[NightlyFile]) -> String {
    let n = &r.nightly;
    let report = &r.report;
    let sources: BTreeMap<&str, RunSource> = n
        .recordings
        .iter()
        .map(|c| (c.name.as_str(), c.source))
        .collect();
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\"/>\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"/>\n<meta name=\"generator\" content=\"stagecal {}\"/>\n<title>stagecal nightly report {}</title>\n<style>{CSS}</style>\n</head>\n<body>\n",
        env!("CARGO_PKG_VERSION"),
        esc(&n.period.date)
    );
    // Header.
    let _ = writeln!(
        s,
        "<header>\n<h1>Nightly calibration report, {}</h1>",
        esc(&n.period.date)
    );
    let _ = writeln!(
        s,
        "<p class=\"meta\">Period: {}. A recording belongs to the period by its file modification time (when it was last written).</p>",
        esc(period_text)
    );
    let _ = writeln!(
        s,
        "<p class=\"meta\">Generated {}. Recordings in <code>{}</code>: {} in the period, {} from the store, {} analyzed, {} not usable.</p>\n</header>",
        esc(&n.generated_at),
        esc(&n.recordings_dir),
        n.recordings.len(),
        n.from_store,
        n.analyzed,
        n.failed
    );
    attention(&mut s, r);
    if n.recordings.is_empty() {
        let _ = writeln!(
            s,
            "<p class=\"nothing\" id=\"nothing\">Nothing to report: no recording in <code>{}</code> was modified in the period.</p>",
            esc(&n.recordings_dir)
        );
    }
    // The night's overview first (summary, workspace, Table 3, trends), the detail of
    // each run after it, and the budgets last: a reader sees the night on one screen,
    // and the printout is a few pages of overview, then a page per run.
    s.push_str("<nav aria-label=\"Contents\">\n<ol>\n");
    if !report.runs.is_empty() {
        s.push_str("<li><a href=\"#summary\">Summary of the runs</a></li>\n<li><a href=\"#workspace\">Workspace</a></li>\n");
        if report.table3.is_some() {
            s.push_str("<li><a href=\"#table3\">Table 3: model and measurement</a></li>\n");
        }
    }
    s.push_str("<li><a href=\"#trends\">Trends</a></li>\n");
    if !report.runs.is_empty() {
        s.push_str("<li><a href=\"#runs\">The runs</a>\n<ol>\n");
        for (i, run) in report.runs.iter().enumerate() {
            let _ = writeln!(
                s,
                "<li><a href=\"#run-{}\">{} ({} run)</a>{}</li>",
                i + 1,
                esc(&run.recording),
                run.axis,
                twin_tag(run)
            );
        }
        s.push_str(
            "</ol>\n</li>\n<li><a href=\"#budgets\">Appendix: uncertainty budgets</a></li>\n",
        );
    }
    s.push_str("</ol>\n</nav>\n");
    if !report.runs.is_empty() {
        summary(&mut s, report, &sources);
        workspace(&mut s, r);
        if let Some(md) = table3_markdown(report) {
            s.push_str("<section id=\"table3\">\n<h2>Table 3: model and measurement</h2>\n<div class=\"scroll\">\n");
            s.push_str(&to_html(&md, 1));
            s.push_str("</div>\n</section>\n");
        }
    }
    trends(&mut s, r);
    if !report.runs.is_empty() {
        s.push_str("<section id=\"runs\">\n<h2>The runs, in the order they were made</h2>\n<p class=\"meta\">Each run's tables and figures; open a run to read it (printed, every run is open, one to a page). Its uncertainty budgets are in the appendix.</p>\n");
        for (i, run) in report.runs.iter().enumerate() {
            run_section(&mut s, i + 1, run);
        }
        s.push_str("</section>\n");
        budgets(&mut s, report);
    }
    let _ = writeln!(
        s,
        "<footer>\n<p>Made by stagecal {} (<code>stagecal report</code>). Positioning errors are the residuals of each axis's displacement from its own least-squares line on the input; the ratio is the least-squares slope of the axis under test; a value ± U is the GUM expanded uncertainty U = k·u_c of its budget (about 95 %), and the regression 95 % CI of the slope, a secondary figure, is the scatter about the line only.{}</p>\n</footer>\n</body>\n</html>",
        env!("CARGO_PKG_VERSION"),
        data_links(written)
    );
    s
}

/// The footer's links to the other files of the night, those written with the page only
/// (a link to a file this run did not write would open a stale one, or none).
fn data_links(written: &[NightlyFile]) -> String {
    let has = |f: NightlyFile| written.contains(&f);
    let data: Vec<&str> = [
        (NightlyFile::Json, "<a href=\"report.json\"><code>report.json</code></a> (report v1 with a <code>nightly</code> object)"),
        (NightlyFile::Md, "<a href=\"report.md\"><code>report.md</code></a>"),
        (NightlyFile::Csv, "<a href=\"points.csv\"><code>points.csv</code></a>"),
    ]
    .into_iter()
    .filter(|(f, _)| has(*f))
    .map(|(_, link)| link)
    .collect();
    let compensation = "the compensation table of the latest complete run of each axis: <a href=\"compensation.csv\"><code>compensation.csv</code></a> (what to command, per direction, for the output wanted)";
    match (data.is_empty(), has(NightlyFile::Compensation)) {
        (false, true) => format!(" Report data: {}; {compensation}.", data.join(", ")),
        (false, false) => format!(" Report data: {}.", data.join(", ")),
        (true, true) => format!(" The {}.", &compensation["the ".len()..]),
        (true, false) => String::new(),
    }
}

/// The box at the top: out-of-control values, store problems, unusable recordings,
/// runs with warnings.
fn attention(s: &mut String, r: &NightlyReport) {
    let n = &r.nightly;
    let warned: Vec<(usize, &RunReport)> = r
        .report
        .runs
        .iter()
        .enumerate()
        .filter(|(_, run)| !run.stats.warnings.is_empty())
        .collect();
    let failed: Vec<_> = n.recordings.iter().filter(|c| c.error.is_some()).collect();
    let partial: Vec<(usize, &RunReport, String)> = r
        .report
        .runs
        .iter()
        .enumerate()
        .filter_map(|(i, run)| Some((i, run, run.partial_why()?)))
        .collect();
    let none = n.out_of_control.is_empty()
        && n.problems.is_empty()
        && failed.is_empty()
        && warned.is_empty()
        && partial.is_empty();
    let _ = writeln!(
        s,
        "<section id=\"attention\" class=\"attention{}\" aria-labelledby=\"attention-h\">\n<h2 id=\"attention-h\">Needs attention</h2>",
        if none { " ok" } else { "" }
    );
    if none {
        s.push_str("<p>Nothing: every trend is within its control limits, the store had no problem, every recording was usable and no run has a warning.</p>\n</section>\n");
        return;
    }
    if !n.out_of_control.is_empty() {
        let _ = writeln!(
            s,
            "<h3>Out of control ({})</h3>\n<ul>",
            n.out_of_control.len()
        );
        for o in &n.out_of_control {
            let d = o.metric.digits();
            let _ = writeln!(
                s,
                "<li><span class=\"tag bad\">out of control</span> <a href=\"#trend-{}\">{}</a> on {}: {} {}, {} ({})</li>",
                o.metric.key(),
                esc(o.title),
                o.night,
                num(Some(o.value), d),
                esc(o.metric.unit()),
                o.signal.describe(),
                num(Some(o.limit), d)
            );
        }
        s.push_str("</ul>\n");
    }
    if !n.problems.is_empty() {
        let _ = writeln!(
            s,
            "<h3>Results store ({})</h3>\n<p>The report went on without these rows.</p>\n<ul>",
            n.problems.len()
        );
        for p in &n.problems {
            let _ = writeln!(s, "<li>{}</li>", esc(p));
        }
        s.push_str("</ul>\n");
    }
    if !failed.is_empty() {
        let _ = writeln!(s, "<h3>Recordings not usable ({})</h3>\n<ul>", failed.len());
        for c in failed {
            let _ = writeln!(
                s,
                "<li><code>{}</code>: {}</li>",
                esc(&c.name),
                esc(c.error.as_deref().unwrap_or(""))
            );
        }
        s.push_str("</ul>\n");
    }
    if !partial.is_empty() {
        let _ = writeln!(
            s,
            "<h3>Partial runs ({})</h3>\n<p>{}</p>\n<ul>",
            partial.len(),
            if r.report.partial_allowed() {
                "Used in the workspace, Table 3 and the trends because --allow-partial was given."
            } else {
                "Their own tables are below; they are left out of the workspace, Table 3's measured rows and the trends (--allow-partial uses them)."
            }
        );
        for (i, run, why) in partial {
            let _ = writeln!(
                s,
                "<li><span class=\"tag bad\">partial</span> <a href=\"#run-{}\">{}</a> ({}-axis): {}</li>",
                i + 1,
                esc(&run.recording),
                run.axis,
                esc(&why)
            );
        }
        s.push_str("</ul>\n");
    }
    if !warned.is_empty() {
        let _ = writeln!(s, "<h3>Runs with warnings ({})</h3>\n<ul>", warned.len());
        for (i, run) in warned {
            let _ = writeln!(
                s,
                "<li><a href=\"#run-{}\">{}</a>: {} warning(s), first: {}</li>",
                i + 1,
                esc(&run.recording),
                run.stats.warnings.len(),
                esc(&run.stats.warnings[0])
            );
        }
        s.push_str("</ul>\n");
    }
    s.push_str("</section>\n");
}

/// The summary table of every run.
fn summary(s: &mut String, report: &Report, sources: &BTreeMap<&str, RunSource>) {
    s.push_str("<section id=\"summary\">\n<h2>Summary of the runs</h2>\n<div class=\"scroll\">\n<table>\n<caption>Every run of the period: ratio (least-squares slope) and strokes, each ± its GUM expanded uncertainty U (k as given, 95 %), the regression 95 % CI of the slope (type A only), the standard deviation of the axis-under-test positioning errors, the resolution where measured.</caption>\n<thead><tr>");
    for (h, numeric) in [
        ("Recording", false),
        ("Axis", false),
        ("Points", true),
        ("Ratio ± U (GUM, 95 %)", true),
        ("Regression 95 % CI of the slope", true),
        ("Input stroke ± U (µm)", true),
        ("Output stroke ± U (µm)", true),
        ("Error SD, axis under test (µm)", true),
        ("Resolution: output step (µm)", true),
        ("Warnings", true),
        ("Run from", false),
    ] {
        let _ = write!(
            s,
            "<th scope=\"col\"{}>{h}</th>",
            if numeric { " class=\"num\"" } else { "" }
        );
    }
    s.push_str("</tr></thead>\n<tbody>\n");
    for (i, run) in report.runs.iter().enumerate() {
        let st = &run.stats;
        let q = crate::report::tables::quantities(run);
        let pm = |v: &str, u: Option<&crate::report::tables::Expanded>| match u {
            Some(e) if v != "-" => format!("{v} ± {} (k = {}, 95 %)", e.u, e.k),
            _ => v.to_string(),
        };
        let ci = st
            .ratio
            .slope_ci95
            .map_or("-".into(), |[a, b]| format!("{a:.5} to {b:.5}"));
        let res = run.resolution.as_ref().map_or("-".into(), |r| {
            format!(
                "{} per {} input{}",
                num(Some(r.output_step_um), 4),
                num(Some(r.input_step_um), 4),
                if r.detectable {
                    ""
                } else {
                    " (not detectable)"
                }
            )
        });
        let _ = writeln!(
            s,
            "<tr><th scope=\"row\"><a href=\"#run-{}\">{}</a>{}</th><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td></tr>",
            i + 1,
            esc(&run.recording),
            twin_tag(run),
            run.axis,
            match &run.coverage {
                Some(c) if !c.complete => format!(
                    "{}{} <span class=\"tag bad\">partial</span>",
                    run.points.len(),
                    c.planned.map_or(String::new(), |p| format!(" of {}", p.commands))
                ),
                _ => run.points.len().to_string(),
            },
            esc(&pm(&q.ratio, q.ratio_u.as_ref())),
            ci,
            esc(&pm(&q.stroke_input_um, q.stroke_input_u.as_ref())),
            esc(&pm(&q.stroke_output_um, q.stroke_output_u.as_ref())),
            // Undefined (-) for a 2-point run, as in its tables.
            num(
                st.errors
                    .get(run.axis.role())
                    .and_then(crate::report::spread)
                    .map(|s| s.0),
                5
            ),
            res,
            st.warnings.len(),
            sources
                .get(run.recording.as_str())
                .map_or("-", |src| src.as_str())
        );
    }
    s.push_str("</tbody>\n</table>\n</div>\n</section>\n");
}

/// The tag of a twin run (empty for any other), beside its name wherever the page
/// names it, so that a simulated run is never read as a measurement.
fn twin_tag(run: &RunReport) -> String {
    crate::report::simulated_mark(run).map_or(String::new(), |m| {
        format!(
            " <span class=\"tag twin\" title=\"{}\">SIMULATED</span>",
            esc(m)
        )
    })
}

/// The workspace, or why there is none.
fn workspace(s: &mut String, r: &NightlyReport) {
    s.push_str("<section id=\"workspace\">\n<h2>Workspace</h2>\n");
    match (&r.report.workspace_um, &r.nightly.workspace_note) {
        (Some(w), _) => {
            let _ = writeln!(
                s,
                "<p>Maximum inscribed rectangle from the largest output strokes of the x and y runs: <strong>{:.1} × {:.1} µm = {}</strong>{}.</p>",
                w.x,
                w.y,
                esc(&crate::report::tables::headline(
                    &format!("{:.1}", w.area_um2),
                    "µm²",
                    crate::report::tables::workspace_u(&r.report).as_ref()
                )),
                if r.report.partial_allowed() {
                    " <span class=\"tag bad\">partial</span> (includes partial runs: --allow-partial)"
                } else {
                    ""
                }
            );
        }
        (None, note) => {
            let _ = writeln!(
                s,
                "<p><strong>Not computed:</strong> {}. The workspace needs at least one x run and one y run with an output stroke.</p>",
                esc(note.as_deref().unwrap_or("no x run and y run"))
            );
        }
    }
    s.push_str("</section>\n");
}

/// One run: its tables in the paper's layout and its two figures (three with the ISO
/// 230-2 figure of a bidirectional run).
fn run_section(s: &mut String, i: usize, run: &RunReport) {
    let fig = if run.axis == crate::model::Axis::X {
        7
    } else {
        8
    };
    let (label, _) = crate::report::run_title(run);
    let q = crate::report::tables::quantities(run);
    let _ = writeln!(
        s,
        "<details id=\"run-{i}\" class=\"run\">\n<summary><h3>Run {i}: {} ({} run){}{}</h3><span class=\"meta\">{}; ratio {}{}</span></summary>",
        esc(&run.recording),
        run.axis,
        crate::report::simulated_mark(run).map_or(String::new(), |m| format!(": {}", esc(m))),
        twin_tag(run),
        esc(&label),
        esc(&crate::report::tables::headline(&q.ratio, "", q.ratio_u.as_ref())),
        if run.is_partial() {
            " <span class=\"tag bad\">partial</span>"
        } else {
            ""
        }
    );
    s.push_str(&to_html(&run_markdown(run), 2));
    let a = plot::displacement(run, &format!("fig-{i}-a"));
    let b = plot::errors(run, &format!("fig-{i}-b"));
    s.push_str("<div class=\"figures\">\n");
    figure_html(
        s,
        &a,
        &format!(
            "<strong>Figure {i}a.</strong> {}: output displacement in {} against the input displacement, with the least-squares line (as the paper's Fig. {fig}a).",
            inline(&run.recording),
            run.axis
        ),
    );
    figure_html(
        s,
        &b,
        &format!(
            "<strong>Figure {i}b.</strong> {}: positioning errors in x, y and z (residuals from each axis's least-squares line) against the input displacement (as the paper's Fig. {fig}b).",
            inline(&run.recording)
        ),
    );
    if let Some(c) = plot::iso230(run, &format!("fig-{i}-c")) {
        figure_html(
            s,
            &c,
            &format!(
                "<strong>Figure {i}c.</strong> {}: ISO 230-2 mean positioning deviation of each approach direction against the target, with the ±2s bands.",
                inline(&run.recording)
            ),
        );
    }
    s.push_str("</div>\n</details>\n");
}

/// The trends: the limits table and one control chart per metric.
fn trends(s: &mut String, r: &NightlyReport) {
    let t = &r.nightly.trends;
    let _ = writeln!(
        s,
        "<section id=\"trends\">\n<h2>Trends over the last {} nights</h2>\n<p>From {} to {}. Each run counts in the night of {}. Each chart is an {}. Nights without a value are left out.</p>",
        t.nights,
        esc(&t.first_night),
        esc(&t.last_night),
        esc(t.grouped_by),
        esc(t.limits)
    );
    if !t.left_out.is_empty() {
        s.push_str(
            "<p>Partial runs left out of the trends (--allow-partial uses them):</p>\n<ul>\n",
        );
        for l in &t.left_out {
            let _ = writeln!(s, "<li>{}</li>", esc(l));
        }
        s.push_str("</ul>\n");
    }
    s.push_str("<div class=\"scroll\">\n<table>\n<caption>Control limits of the trends (values in the unit of each metric).</caption>\n<thead><tr><th scope=\"col\">Metric</th><th scope=\"col\" class=\"num\">Nights</th><th scope=\"col\" class=\"num\">Latest</th><th scope=\"col\" class=\"num\">Centre</th><th scope=\"col\" class=\"num\">Sigma</th><th scope=\"col\" class=\"num\">LCL</th><th scope=\"col\" class=\"num\">UCL</th><th scope=\"col\" class=\"num\">Baseline nights</th><th scope=\"col\" class=\"num\">Out of control</th></tr></thead>\n<tbody>\n");
    for series in &t.series {
        let d = series.metric.digits();
        let l = series.limits;
        let cell = |v: Option<f64>| num(v, d);
        let _ = writeln!(
            s,
            "<tr><th scope=\"row\"><a href=\"#trend-{}\">{}</a> ({})</th><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            series.metric.key(),
            esc(series.title),
            esc(series.unit),
            series.points.len(),
            cell(series.points.last().map(|p| p.value)),
            cell(l.map(|l| l.centre)),
            cell(l.map(|l| l.sigma)),
            cell(l.map(|l| l.lcl)),
            cell(l.map(|l| l.ucl)),
            l.map_or("-".into(), |l| l.baseline_points.to_string()),
            l.map_or("-".into(), |_| {
                series
                    .points
                    .iter()
                    .filter(|p| p.signal.is_some())
                    .count()
                    .to_string()
            })
        );
    }
    s.push_str("</tbody>\n</table>\n</div>\n");
    let (first, last) = match (
        super::period::parse_date(&t.first_night),
        super::period::parse_date(&t.last_night),
    ) {
        (Ok(a), Ok(b)) => (a, b),
        _ => {
            s.push_str("</section>\n");
            return;
        }
    };
    s.push_str("<div class=\"figures\">\n");
    for series in &t.series {
        let f = plot::control_chart(
            series,
            first,
            last,
            &format!("trend-{}-svg", series.metric.key()),
        );
        let _ = writeln!(s, "<div id=\"trend-{}\">", series.metric.key());
        let note = series
            .no_limits
            .as_deref()
            .map(|w| {
                let mut c = w.chars();
                let first: String = c
                    .next()
                    .map(|f| f.to_uppercase().collect())
                    .unwrap_or_default();
                format!(" {}.", inline(&(first + c.as_str())))
            })
            .unwrap_or_default();
        figure_html(
            s,
            &f,
            &format!(
                "<strong>{}</strong> ({}), one value per night; centre line and ±3σ limits from the baseline; out-of-control values as triangles.{note}",
                esc(series.title),
                esc(series.unit)
            ),
        );
        s.push_str("</div>\n");
    }
    s.push_str("</div>\n</section>\n");
}
