//! The page: well-formed, with every figure and table and its text alternative; and the
//! page the screenshot script looks at.

use super::*;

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
    assert!(page.contains("Regression 95 % CI of the slope"));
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
