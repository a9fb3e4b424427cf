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

/// For `tests/nightly_page.sh` until `stagecal report` is wired into the CLI: with
/// `NIGHTLY_PAGE_DIR` set, writes the report of the shipped recordings to
/// `$NIGHTLY_PAGE_DIR/reports/2026-12-13/` (without it, does nothing).
#[test]
fn page_for_the_screenshot_script() {
    let Some(dir) = std::env::var_os("NIGHTLY_PAGE_DIR") else {
        return;
    };
    let fx = fixture(&SHIPPED);
    let mut o = options(&fx);
    o.out_dir = PathBuf::from(dir).join("reports");
    let s = generate(&o, None, &Local::now()).unwrap();
    eprintln!("{}", s.to_text());
}
