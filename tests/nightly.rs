//! The nightly report end to end, on copies of the shipped recordings in a temporary
//! directory (their modification times set to fixed local times of 2026-12-13, so the
//! period `--date 2026-12-13` holds them wherever and whenever the test runs):
//!
//! - golden Markdown and JSON (`tests/golden/nightly-report.{md,json}`; the volatile
//!   fields — generation time, the period's instants with their zone offset, the
//!   directories, the files' times — are replaced by `<volatile>`).
//!   `UPDATE_GOLDEN=1 cargo test --test nightly` rewrites them;
//! - the page is well-formed XML (a strict checker below: tags nest, attributes are
//!   quoted, `&` starts an entity, one root), every SVG too, and each figure and table
//!   is there with its text alternative;
//! - the second report of the same files comes from the store;
//! - a night with no recording, a night with only an x run;
//! - a damaged store row: reported on the page and in `nightly.problems`, the report
//!   goes on;
//! - control-chart limits over a history of nights against hand-computed values, and
//!   an out-of-control night listed at the top of the page;
//! - `report.json` without `nightly` is valid report v1;
//! - `Reports::run_now` with `generate`, and `list_reports`.

use chrono::{Local, NaiveDate, NaiveTime};
use serde_json::Value;
use stagecal::nightly::period::local_at;
use stagecal::nightly::{generate, NightlyOptions, NightlySummary, Period};
use stagecal::store::{RunRow, Store};
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

const NIGHT: (i32, u32, u32) = (2026, 12, 13);

fn night() -> NaiveDate {
    NaiveDate::from_ymd_opt(NIGHT.0, NIGHT.1, NIGHT.2).unwrap()
}

/// The local time `h:m` of `date`.
fn local(date: NaiveDate, h: u32, m: u32) -> chrono::DateTime<Local> {
    local_at(&Local, date, NaiveTime::from_hms_opt(h, m, 0).unwrap())
}

/// A temporary recordings, data and reports directory.
struct Fixture {
    _dir: tempfile::TempDir,
    recordings: PathBuf,
    data: PathBuf,
    out: PathBuf,
}

/// The shipped recordings `names` copied into a fresh fixture, modified at 01:10,
/// 01:20, ... local time on the night (in the order given).
fn fixture(names: &[&str]) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let recordings = dir.path().join("recordings");
    std::fs::create_dir_all(&recordings).unwrap();
    for (i, name) in names.iter().enumerate() {
        let dst = recordings.join(name);
        std::fs::copy(root().join("recordings").join(name), &dst).unwrap();
        set_mtime(&dst, local(night(), 1, 10 * (i as u32 + 1)));
    }
    Fixture {
        recordings,
        data: dir.path().join("var"),
        out: dir.path().join("reports"),
        _dir: dir,
    }
}

fn set_mtime(path: &Path, t: chrono::DateTime<Local>) {
    let f = std::fs::File::options().write(true).open(path).unwrap();
    f.set_modified(SystemTime::from(t)).unwrap();
}

fn options(fx: &Fixture) -> NightlyOptions {
    NightlyOptions::new(
        Period::day(&Local, night()),
        &fx.recordings,
        &fx.data,
        &fx.out,
    )
}

fn make(fx: &Fixture) -> NightlySummary {
    generate(&options(fx), None, &local(night(), 9, 0)).unwrap()
}

fn read(fx: &Fixture, file: &str) -> String {
    let p = fx.out.join("2026-12-13").join(file);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// With `NIGHTLY_PAGE_DIR` set, keeps a copy of the page as `$NIGHTLY_PAGE_DIR/NAME.html`
/// (to look at the pages of the special cases).
fn keep(fx: &Fixture, name: &str) {
    if let Some(dir) = std::env::var_os("NIGHTLY_PAGE_DIR") {
        let dst = PathBuf::from(dir).join(format!("{name}.html"));
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::write(dst, read(fx, "index.html")).unwrap();
    }
}

fn json(fx: &Fixture) -> Value {
    serde_json::from_str(&read(fx, "report.json")).unwrap()
}

const SHIPPED: [&str; 3] = ["paper-x.mcap", "paper-y.mcap", "paper-resolution-x.mcap"];

// -------------------------------------------------------------------------------------
// A strict XML well-formedness checker (no XML crate is available).

/// Checks that `doc` is one well-formed XML element (after an optional `<!DOCTYPE>`):
/// every start tag is closed in order, attribute values are quoted and unique, `<`
/// never appears in text or values, and `&` starts `&name;` (amp, lt, gt, quot, apos)
/// or a character reference. Returns the number of elements.
fn check_xml(doc: &str) -> Result<usize, String> {
    let b = doc.as_bytes();
    let mut i = 0;
    let mut stack: Vec<&str> = Vec::new();
    let mut elements = 0;
    let mut roots = 0;
    let line = |i: usize| doc[..i].matches('\n').count() + 1;
    let check_text = |s: &str, at: usize| -> Result<(), String> {
        let mut rest = s;
        while let Some(k) = rest.find('&') {
            let tail = &rest[k + 1..];
            let end = tail
                .find(';')
                .ok_or_else(|| format!("line {}: '&' without ';'", line(at)))?;
            let name = &tail[..end];
            let ok = matches!(name, "amp" | "lt" | "gt" | "quot" | "apos")
                || (name.starts_with("#x")
                    && name.len() > 2
                    && name[2..].bytes().all(|c| c.is_ascii_hexdigit()))
                || (name.starts_with('#')
                    && name.len() > 1
                    && name[1..].bytes().all(|c| c.is_ascii_digit()));
            if !ok {
                return Err(format!("line {}: bad entity &{name};", line(at)));
            }
            rest = &tail[end + 1..];
        }
        Ok(())
    };
    let is_name = |c: u8| c.is_ascii_alphanumeric() || matches!(c, b'-' | b'_' | b':' | b'.');
    while i < b.len() {
        if b[i] != b'<' {
            let next = doc[i..].find('<').map_or(b.len(), |k| i + k);
            let text = &doc[i..next];
            if stack.is_empty() && !text.trim().is_empty() {
                return Err(format!("line {}: text outside the root", line(i)));
            }
            check_text(text, i)?;
            i = next;
            continue;
        }
        let rest = &doc[i..];
        if rest.starts_with("<!--") {
            let end = rest
                .find("-->")
                .ok_or_else(|| format!("line {}: unclosed comment", line(i)))?;
            i += end + 3;
            continue;
        }
        if rest.starts_with("<!DOCTYPE") {
            if elements > 0 {
                return Err(format!("line {}: DOCTYPE after the root", line(i)));
            }
            let end = rest.find('>').ok_or("unclosed DOCTYPE")?;
            i += end + 1;
            continue;
        }
        if rest.starts_with("<?") {
            let end = rest.find("?>").ok_or("unclosed processing instruction")?;
            i += end + 2;
            continue;
        }
        if let Some(close) = rest.strip_prefix("</") {
            let end = close
                .find('>')
                .ok_or_else(|| format!("line {}: unclosed end tag", line(i)))?;
            let name = close[..end].trim_end();
            match stack.pop() {
                Some(open) if open == name => {}
                Some(open) => return Err(format!("line {}: </{name}> closes <{open}>", line(i))),
                None => return Err(format!("line {}: </{name}> without a start tag", line(i))),
            }
            i += 2 + end + 1;
            continue;
        }
        // A start tag.
        let mut j = i + 1;
        while j < b.len() && is_name(b[j]) {
            j += 1;
        }
        let name = &doc[i + 1..j];
        if name.is_empty() {
            return Err(format!("line {}: '<' not starting a tag", line(i)));
        }
        let mut attrs: Vec<&str> = Vec::new();
        let self_closing;
        loop {
            while j < b.len() && b[j].is_ascii_whitespace() {
                j += 1;
            }
            if j >= b.len() {
                return Err(format!("line {}: unclosed <{name}", line(i)));
            }
            if b[j] == b'>' {
                self_closing = false;
                j += 1;
                break;
            }
            if doc[j..].starts_with("/>") {
                self_closing = true;
                j += 2;
                break;
            }
            let a0 = j;
            while j < b.len() && is_name(b[j]) {
                j += 1;
            }
            let attr = &doc[a0..j];
            if attr.is_empty() {
                return Err(format!("line {}: junk in <{name}>", line(j)));
            }
            if attrs.contains(&attr) {
                return Err(format!(
                    "line {}: duplicate attribute {attr} in <{name}>",
                    line(j)
                ));
            }
            attrs.push(attr);
            if b.get(j) != Some(&b'=') {
                return Err(format!(
                    "line {}: attribute {attr} of <{name}> has no value",
                    line(j)
                ));
            }
            j += 1;
            let q = *b.get(j).ok_or("end in an attribute")?;
            if q != b'"' && q != b'\'' {
                return Err(format!(
                    "line {}: unquoted value of {attr} in <{name}>",
                    line(j)
                ));
            }
            let end = doc[j + 1..]
                .find(q as char)
                .ok_or_else(|| format!("line {}: unterminated value of {attr}", line(j)))?;
            let value = &doc[j + 1..j + 1 + end];
            if value.contains('<') {
                return Err(format!("line {}: '<' in the value of {attr}", line(j)));
            }
            check_text(value, j)?;
            j += 1 + end + 1;
        }
        if stack.is_empty() {
            roots += 1;
            if roots > 1 {
                return Err(format!("line {}: a second root <{name}>", line(i)));
            }
        }
        elements += 1;
        if !self_closing {
            stack.push(name);
        }
        i = j;
    }
    if let Some(open) = stack.last() {
        return Err(format!("<{open}> is never closed"));
    }
    if roots != 1 {
        return Err("no root element".into());
    }
    Ok(elements)
}

#[test]
fn the_xml_checker_catches_what_it_should() {
    assert!(check_xml("<a><b x=\"1\"/>t &amp; &#955; &#x3bb;</a>").is_ok());
    assert!(check_xml("<!DOCTYPE html>\n<html><meta charset=\"utf-8\"/></html>").is_ok());
    for bad in [
        "<a><b></a></b>",
        "<a>",
        "<a x=1></a>",
        "<a x=\"1\" x=\"2\"></a>",
        "<a>&nbsp;</a>",
        "<a>x & y</a>",
        "<a x=\"<\"></a>",
        "<a></a><b></b>",
        "<a>< b</a>",
        "</a>",
        "<a><meta charset=\"utf-8\"></a>",
    ] {
        assert!(check_xml(bad).is_err(), "{bad:?} passed");
    }
}

/// Every `<svg …>…</svg>` of a page.
fn svgs(page: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = page;
    while let Some(a) = rest.find("<svg") {
        let Some(b) = rest[a..].find("</svg>") else {
            break;
        };
        out.push(&rest[a..a + b + "</svg>".len()]);
        rest = &rest[a + b + 6..];
    }
    out
}

// -------------------------------------------------------------------------------------
// Golden files.

fn volatile(v: &mut Value, path: &[&str]) {
    let mut cur = v;
    for (k, key) in path.iter().enumerate() {
        if k + 1 == path.len() {
            if cur.get(*key).is_some() {
                cur[*key] = Value::String("<volatile>".into());
            }
            return;
        }
        cur = &mut cur[*key];
    }
}

/// The JSON with its volatile fields replaced.
fn stable_json(mut v: Value) -> String {
    for p in [
        &["nightly", "generated_at"][..],
        &["nightly", "period", "start"],
        &["nightly", "period", "end"],
        &["nightly", "recordings_dir"],
        &["nightly", "data_dir"],
    ] {
        volatile(&mut v, p);
    }
    if let Some(recs) = v["nightly"]["recordings"].as_array_mut() {
        for r in recs {
            r["modified"] = Value::String("<volatile>".into());
        }
    }
    serde_json::to_string_pretty(&v).unwrap() + "\n"
}

/// The Markdown with its volatile line replaced.
fn stable_md(md: &str) -> String {
    md.lines()
        .map(|l| {
            if l.starts_with("Generated: ") {
                "Generated: <volatile>".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

fn golden(name: &str, got: &str) {
    let path = root().join("tests/golden").join(name);
    if std::env::var_os("UPDATE_GOLDEN").is_some_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, got).unwrap();
        eprintln!("updated {}", path.display());
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; run `UPDATE_GOLDEN=1 cargo test --test nightly` to create it",
            path.display()
        )
    });
    if want != got {
        let (w, g): (Vec<_>, Vec<_>) = (want.lines().collect(), got.lines().collect());
        let first = w
            .iter()
            .zip(&g)
            .position(|(a, b)| a != b)
            .unwrap_or(w.len().min(g.len()));
        panic!(
            "{} differs from the output at line {}:\n  golden: {:?}\n  output: {:?}\n(UPDATE_GOLDEN=1 rewrites it if the change is intended)",
            path.display(),
            first + 1,
            w.get(first),
            g.get(first)
        );
    }
}

#[test]
fn golden_report_of_the_shipped_recordings_and_the_store_cache() {
    let fx = fixture(&SHIPPED);
    let t = Instant::now();
    let first = make(&fx);
    let t_first = t.elapsed();
    assert_eq!(
        (
            first.recordings,
            first.analyzed,
            first.from_store,
            first.failed
        ),
        (3, 3, 0, 0)
    );
    assert_eq!(
        first.files,
        ["index.html", "report.md", "report.json", "points.csv"]
    );
    assert_eq!(first.problems, 0);
    let md = read(&fx, "report.md");
    let js = json(&fx);
    golden("nightly-report.md", &stable_md(&md));
    golden("nightly-report.json", &stable_json(js.clone()));

    // The second report of the same files takes every run from the store, and says
    // the same.
    let t = Instant::now();
    let second = make(&fx);
    let t_second = t.elapsed();
    assert_eq!((second.analyzed, second.from_store), (0, 3));
    let mut js2 = json(&fx);
    for r in js2["nightly"]["recordings"].as_array_mut().unwrap() {
        assert_eq!(r["source"], "store");
        r["source"] = Value::String("analyzed".into());
    }
    js2["nightly"]["from_store"] = 0.into();
    js2["nightly"]["analyzed"] = 3.into();
    assert_eq!(stable_json(js2), stable_json(js));
    eprintln!(
        "nightly report of the 3 shipped recordings: {:.2} s analyzing ({:.2} s inside generate), {:.2} s from the store",
        t_first.as_secs_f64(),
        first.elapsed_s,
        t_second.as_secs_f64()
    );
    // A touched file is analyzed again.
    set_mtime(&fx.recordings.join("paper-y.mcap"), local(night(), 5, 0));
    let third = make(&fx);
    assert_eq!((third.analyzed, third.from_store), (1, 2));
}

#[test]
fn the_page_is_well_formed_and_has_every_figure_and_table() {
    let fx = fixture(&SHIPPED);
    make(&fx);
    let page = read(&fx, "index.html");
    let n = check_xml(&page).unwrap_or_else(|e| panic!("index.html is not well-formed: {e}"));
    assert!(n > 500, "{n} elements");
    let svg = svgs(&page);
    // 2 figures per run and 5 control charts.
    assert_eq!(svg.len(), 3 * 2 + 5);
    for s in &svg {
        check_xml(s).unwrap_or_else(|e| panic!("an SVG is not well-formed: {e}\n{s:.300}"));
        assert!(
            s.contains("role=\"img\"") && s.contains("aria-labelledby="),
            "{s:.300}"
        );
        assert!(
            s.contains("<title id=") && s.contains("<desc id="),
            "{s:.300}"
        );
        assert!(s.contains("xmlns=\"http://www.w3.org/2000/svg\""));
    }
    // Plotters drew them: text of the axes with units.
    assert!(page.contains("input displacement (µm)"));
    assert!(page.contains("positioning error (µm)"));
    assert!(page.contains("reduction ratio (µm/µm)"));
    for i in 1..=3 {
        for f in ["a", "b"] {
            assert!(
                page.contains(&format!("<strong>Figure {i}{f}.</strong>")),
                "figure {i}{f}"
            );
            assert!(
                page.contains(&format!("id=\"fig-{i}-{f}\"")),
                "svg fig-{i}-{f}"
            );
        }
    }
    for key in ["ratio_x", "ratio_y", "sd_x", "sd_y", "workspace"] {
        assert!(
            page.contains(&format!("id=\"trend-{key}-svg\"")),
            "chart {key}"
        );
    }
    assert_eq!(page.matches("<figure>").count(), 11);
    assert_eq!(page.matches("<figcaption>").count(), 11);
    // The paper's tables, the summary, Table 3, the trends' limits.
    assert!(
        page.contains("<caption><strong>Table 1.</strong> Measured results in direction of x-axis")
    );
    assert!(
        page.contains("<caption><strong>Table 2.</strong> Measured results in direction of y-axis")
    );
    assert!(page.contains("<caption><strong>Table 3.</strong>"));
    assert!(page.contains("<h2>Summary of the runs</h2>"));
    assert!(page.contains("<caption>Control limits of the trends"));
    assert!(page.contains("<th scope=\"col\">") && page.contains("<th scope=\"row\">"));
    assert!(page.contains("95 % CI of the ratio"));
    assert!(page.contains("Resolution: output step (µm)"));
    // The workspace of the x and y runs: 109.4 × 112.x µm.
    assert!(
        page.contains("<h2>Workspace</h2>\n<p>Maximum inscribed rectangle"),
        "workspace"
    );
    // Self-contained and printable.
    assert!(page.contains("@media print"));
    for external in ["<script", "<link", " src=", "href=\"http", "url("] {
        assert!(!page.contains(external), "the page has {external}");
    }
    // Attention first: before the summary.
    let att = page.find("id=\"attention\"").unwrap();
    assert!(att < page.find("id=\"summary\"").unwrap());
    // points.csv is the points of the 3 runs: 21 + 32 + 32 rows and a header.
    assert_eq!(read(&fx, "points.csv").lines().count(), 1 + 21 + 32 + 32);
}

#[test]
fn a_night_without_recordings_says_so() {
    let fx = fixture(&["paper-x.mcap"]);
    // The only recording was modified the day before: not in the period.
    set_mtime(
        &fx.recordings.join("paper-x.mcap"),
        local(night().pred_opt().unwrap(), 23, 0),
    );
    let s = make(&fx);
    assert!(s.nothing_to_report);
    assert_eq!(s.recordings, 0);
    assert!(
        s.to_text().starts_with("nothing to report"),
        "{}",
        s.to_text()
    );
    keep(&fx, "nothing");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(page.contains("Nothing to report: no recording in"), "page");
    assert!(read(&fx, "report.md").contains("Nothing to report"));
    let js = json(&fx);
    assert_eq!(js["runs"].as_array().unwrap().len(), 0);
    assert_eq!(js["nightly"]["recordings"].as_array().unwrap().len(), 0);
    assert_eq!(js["workspace_um"], Value::Null);
    // A missing recordings directory is a problem, not a failure.
    let mut o = options(&fx);
    o.recordings_dir = fx.recordings.join("missing");
    let s = generate(&o, None, &local(night(), 9, 0)).unwrap();
    assert!(s.nothing_to_report && s.problems == 1);
}

#[test]
fn a_night_with_only_an_x_run_has_no_workspace_and_says_why() {
    let fx = fixture(&["paper-x.mcap"]);
    make(&fx);
    let js = json(&fx);
    assert_eq!(js["workspace_um"], Value::Null);
    assert_eq!(js["nightly"]["workspace_note"], "only an x run, no y run");
    keep(&fx, "only-x");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(
        page.contains("<strong>Not computed:</strong> only an x run, no y run."),
        "page"
    );
    assert!(read(&fx, "report.md").contains("Workspace not computed: only an x run, no y run."));
    // One x run: the workspace chart has no night and says so.
    let ws = &js["nightly"]["trends"]["series"][4];
    assert_eq!(ws["metric"], "workspace");
    assert_eq!(ws["points"].as_array().unwrap().len(), 0);
    assert!(page.contains("No figure: no night between"));
}

#[test]
fn a_damaged_store_row_is_reported_and_the_rest_goes_on() {
    let fx = fixture(&SHIPPED);
    make(&fx);
    // A row of an older recording, outside the period but in the trend window.
    let store = Store::open(&fx.data).unwrap();
    let mut old = store.get_run("paper-x.mcap").unwrap().unwrap();
    old.recording = "old.mcap".into();
    old.file_mtime_ns = ns(local(night().pred_opt().unwrap(), 1, 0));
    store.put_run(&old).unwrap();
    drop(store);
    let conn = rusqlite::Connection::open(fx.data.join("stagecal.sqlite")).unwrap();
    let n = conn
        .execute(
            "UPDATE runs SET report_json = 'not json' WHERE recording IN ('paper-y.mcap', 'old.mcap')",
            [],
        )
        .unwrap();
    assert_eq!(n, 2);
    drop(conn);
    let s = make(&fx);
    // paper-y is analyzed again (and its row repaired); the others come from the store.
    assert_eq!((s.from_store, s.analyzed, s.failed), (2, 1, 0));
    assert_eq!(s.problems, 2, "{s:?}");
    let js = json(&fx);
    let problems: Vec<&str> = js["nightly"]["problems"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    assert!(
        problems.iter().any(
            |p| p.starts_with("paper-y.mcap: the stored run cannot be read")
                && p.contains("report_json")
        ),
        "{problems:?}"
    );
    assert!(
        problems
            .iter()
            .any(|p| p.contains("'old.mcap'") && p.contains("left out of the trends")),
        "{problems:?}"
    );
    assert_eq!(js["runs"].as_array().unwrap().len(), 3);
    assert!(js["workspace_um"]["area_um2"].as_f64().unwrap() > 12000.0);
    keep(&fx, "damaged-row");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(page.contains("<h3>Results store (2)</h3>"), "page");
    assert!(page.contains("paper-y.mcap: the stored run cannot be read"));
    assert_eq!(s.outcome(), stagecal::cli::Outcome::Warnings);
    // The repaired row serves the next report; the old row is still damaged.
    let s = make(&fx);
    assert_eq!((s.from_store, s.problems), (3, 1));
}

fn ns(t: chrono::DateTime<Local>) -> u64 {
    t.timestamp_nanos_opt().unwrap() as u64
}

#[test]
fn control_limits_over_a_history_and_an_out_of_control_night() {
    let fx = fixture(&["paper-x.mcap"]);
    // 20 earlier nights of an x run whose ratio alternates 0.3000, 0.3002:
    // baseline = those 20 nights (the first 20 of the window with a value);
    // centre = 0.3001, moving ranges all 0.0002 so MR̄ = 0.0002,
    // σ̂ = 0.0002 / 1.128 = 0.000177305, UCL = 0.3001 + 3 · 0.000177305 = 0.300631915,
    // LCL = 0.299568085. Tonight's real run (ratio 0.31247) is above the UCL.
    let run = stagecal::pipeline::replay::replay_file(
        &fx.recordings.join("paper-x.mcap"),
        &Default::default(),
        &|_| {},
    )
    .unwrap();
    let store = Store::open(&fx.data).unwrap();
    for k in 1..=20u64 {
        let date = night().checked_sub_days(chrono::Days::new(k)).unwrap();
        let mut r = run.clone();
        r.stats.ratio.slope = Some(if k % 2 == 0 { 0.3000 } else { 0.3002 });
        let row = RunRow::from_run(&format!("h{k:02}.mcap"), 0, 1, ns(local(date, 1, 0)), 0, &r);
        store.put_run(&row).unwrap();
    }
    // One more night just outside the 30-night window does not count.
    let mut r = run.clone();
    r.stats.ratio.slope = Some(9.0);
    let out = night().checked_sub_days(chrono::Days::new(30)).unwrap();
    store
        .put_run(&RunRow::from_run(
            "outside.mcap",
            0,
            1,
            ns(local(out, 1, 0)),
            0,
            &r,
        ))
        .unwrap();
    drop(store);
    let s = make(&fx);
    assert_eq!(s.out_of_control, 1, "{s:?}");
    let js = json(&fx);
    let ratio = &js["nightly"]["trends"]["series"][0];
    assert_eq!(ratio["metric"], "ratio_x");
    assert_eq!(ratio["points"].as_array().unwrap().len(), 21);
    assert_eq!(js["nightly"]["trends"]["first_night"], "2026-11-14");
    let l = &ratio["limits"];
    let close = |key: &str, want: f64| {
        let got = l[key].as_f64().unwrap();
        assert!((got - want).abs() < 1e-9, "{key}: {got} vs {want}");
    };
    close("centre", 0.3001);
    close("mr_bar", 0.0002);
    close("sigma", 0.000177305);
    close("ucl", 0.300631915);
    close("lcl", 0.299568085);
    assert_eq!(l["baseline_points"], 20);
    let ooc = &js["nightly"]["out_of_control"][0];
    assert_eq!(ooc["metric"], "ratio_x");
    assert_eq!(ooc["night"], "2026-12-13");
    assert_eq!(ooc["signal"], "above_ucl");
    // Listed at the top of the page, and marked in the chart.
    keep(&fx, "out-of-control");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    let top = page.find("<h3>Out of control (1)</h3>").expect("listed");
    assert!(top < page.find("id=\"summary\"").unwrap());
    assert!(page[top..].contains("Reduction ratio, x runs</a> on 2026-12-13: 0.31247"));
    assert!(page.contains("out of control: 2026-12-13 (0.31247)"));
    assert!(
        read(&fx, "report.md").contains("- Out of control: Reduction ratio, x runs on 2026-12-13")
    );
}

#[test]
fn report_json_without_nightly_is_report_v1() {
    let fx = fixture(&SHIPPED);
    make(&fx);
    let mut v = json(&fx);
    assert_eq!(v["nightly"]["format"], "stagecal-nightly/1");
    v.as_object_mut().unwrap().remove("nightly");
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("schemas/report.schema.json")).unwrap(),
    )
    .unwrap();
    let validator = jsonschema::draft202012::new(&schema).unwrap();
    let errors: Vec<String> = validator.iter_errors(&v).map(|e| format!("{e}")).collect();
    assert!(errors.is_empty(), "{errors:?}");
    // The runs are named by file name (the store's key), not by a temporary path.
    let names: Vec<&str> = v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["recording"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["paper-resolution-x.mcap", "paper-x.mcap", "paper-y.mcap"]
    );
}

#[tokio::test]
async fn reports_run_now_writes_a_report_and_lists_it() {
    use stagecal::nightly::scheduler::{list_reports, report_file, Job, Reports};
    use stagecal::nightly::NightlyConfig;
    let fx = fixture(&["paper-x.mcap"]);
    // Modified now: in the 24 h ending now.
    set_mtime(&fx.recordings.join("paper-x.mcap"), Local::now());
    let config = NightlyConfig {
        out_dir: fx.out.clone(),
        ..Default::default()
    };
    let (rec, data, out) = (fx.recordings.clone(), fx.data.clone(), fx.out.clone());
    let reports = Reports::new(config, Local::now, move |job: Job| {
        let o = NightlyOptions::new(job.period, rec.clone(), data.clone(), out.clone());
        async move {
            tokio::task::spawn_blocking(move || generate(&o, None, &Local::now()))
                .await?
                .map_err(anyhow::Error::from)
        }
    });
    let s = reports.run_now().await.unwrap();
    assert_eq!((s.recordings, s.analyzed), (1, 1));
    let today = Local::now().date_naive().format("%Y-%m-%d").to_string();
    let list = list_reports(&fx.out);
    assert_eq!(list.len(), 1);
    assert_eq!(list[0].date, today);
    assert_eq!(list[0].files.len(), 4);
    let (path, ct) = report_file(&fx.out, &today, Some("index.html")).unwrap();
    assert_eq!(ct, "text/html; charset=utf-8");
    assert!(std::fs::read_to_string(path)
        .unwrap()
        .contains("paper-x.mcap"));
    assert_eq!(reports.last().unwrap().summary.unwrap().date, today);
}

/// The page of the shipped recordings, checked for what a reader looks for: every
/// table and figure present and non-empty in the HTML. With `NIGHTLY_PAGE_DIR` set
/// (`tests/nightly_page.sh` without a `stagecal report` command) the report goes to
/// `$NIGHTLY_PAGE_DIR/reports/<date>/`, else to a temporary directory; the test runs
/// and checks either way (it used to return early without the variable).
#[test]
fn page_for_the_screenshot_script() {
    let fx = fixture(&SHIPPED);
    let mut o = options(&fx);
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("NIGHTLY_PAGE_DIR").map_or(tmp.path().to_path_buf(), PathBuf::from);
    o.out_dir = dir.join("reports");
    let s = generate(&o, None, &Local::now()).unwrap();
    eprintln!("{}", s.to_text());
    let pages: Vec<PathBuf> = std::fs::read_dir(&o.out_dir)
        .unwrap()
        .map(|e| e.unwrap().path().join("index.html"))
        .filter(|p| p.exists())
        .collect();
    assert_eq!(
        pages.len(),
        1,
        "one index.html under {}",
        o.out_dir.display()
    );
    let html = std::fs::read_to_string(&pages[0]).unwrap();
    // Every table has a body row with a number in it; every figure an inline svg that
    // draws and a caption.
    let tables: Vec<&str> = html.split("<table").skip(1).collect();
    assert!(tables.len() >= 6, "{} tables", tables.len());
    for (i, t) in tables.iter().enumerate() {
        let t = &t[..t.find("</table>").expect("closed table")];
        let body = &t[t
            .find("<tbody>")
            .unwrap_or_else(|| panic!("table {i}: no tbody"))..];
        assert!(
            body.contains("<tr>") && body.contains("<td"),
            "table {i}: no body row"
        );
        assert!(
            body.chars().any(|c| c.is_ascii_digit()),
            "table {i}: no number"
        );
    }
    let figures: Vec<&str> = html.split("<figure").skip(1).collect();
    for (i, f) in figures.iter().enumerate() {
        let f = &f[..f.find("</figure>").expect("closed figure")];
        assert!(
            f.contains("<svg") && f.contains("</svg>"),
            "figure {i}: no svg"
        );
        assert!(
            f.contains("<path") || f.contains("<polyline") || f.contains("<circle"),
            "figure {i}: draws nothing"
        );
        assert!(f.contains("<figcaption>"), "figure {i}: no caption");
    }
    // Two figures per recording (output and errors) and five trend charts.
    assert_eq!(figures.len(), 2 * SHIPPED.len() + 5);
    for name in SHIPPED {
        for what in ["output displacement", "positioning errors"] {
            assert!(
                figures
                    .iter()
                    .any(|f| f.contains(&format!("{name}: {what}"))),
                "no figure of {name}: {what}"
            );
        }
    }
    for caption in [
        "<strong>Table 1.</strong>",
        "<strong>Table 2.</strong>",
        "<strong>Table 3.</strong>",
    ] {
        assert!(html.contains(caption), "no {caption}");
    }
}

#[test]
fn an_unusable_recording_is_listed_and_the_rest_goes_on() {
    let fx = fixture(&["paper-y.mcap"]);
    let junk = fx.recordings.join("junk.mcap");
    std::fs::write(&junk, b"this is not an MCAP file <&>").unwrap();
    set_mtime(&junk, local(night(), 3, 0));
    // Not a recording by name: ignored.
    std::fs::write(fx.recordings.join("notes.txt"), "x").unwrap();
    let s = make(&fx);
    assert_eq!((s.recordings, s.analyzed, s.failed), (2, 1, 1));
    assert_eq!(s.outcome(), stagecal::cli::Outcome::Warnings);
    let js = json(&fx);
    let recs = js["nightly"]["recordings"].as_array().unwrap();
    assert_eq!(recs[0]["name"], "junk.mcap");
    assert_eq!(recs[0]["source"], "failed");
    assert!(recs[0]["error"].as_str().unwrap().len() > 10);
    assert_eq!(js["runs"].as_array().unwrap().len(), 1);
    assert_eq!(js["nightly"]["workspace_note"], "only a y run, no x run");
    let page = read(&fx, "index.html");
    check_xml(&page).unwrap();
    assert!(page.contains("<h3>Recordings not usable (1)</h3>"));
    assert!(page.contains("<code>junk.mcap</code>: "));
}
