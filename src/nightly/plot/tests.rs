//! The unit tests of [`super`] (`nightly/plot.rs`), in a file of their own so the code reads
//! in one sitting.

use super::*;

#[test]
fn ranges_pad_and_handle_equal_and_missing_values() {
    // 0 to 100: 8 % of 100 on each side.
    assert_eq!(padded([0.0, 100.0]), Some((-8.0, 108.0)));
    // A single value 2: ±5 % of 2 = ±0.1.
    let (lo, hi) = padded([2.0]).unwrap();
    assert!((lo - 1.9).abs() < 1e-12 && (hi - 2.1).abs() < 1e-12);
    assert_eq!(padded([f64::NAN]), None);
    assert_eq!(padded(Vec::<f64>::new()), None);
    // Ticks a tenth of 0.3 apart (0.03) need 2 decimals; of 350, none.
    assert_eq!(tick_digits(0.0, 0.3), 2);
    assert_eq!(tick_digits(0.0, 350.0), 0);
}

#[test]
fn the_legend_goes_where_the_points_are_not() {
    // A line from lower left to upper right: the upper-left corner is free.
    let diag = (0..10).map(|i| (f64::from(i), f64::from(i)));
    assert!(matches!(
        legend_corner(diag, (0.0, 9.0), (0.0, 9.0)),
        SeriesLabelPosition::UpperLeft
    ));
    // Points in the upper left and the lower right: upper right is free.
    let pts = [(0.0, 9.0), (1.0, 8.0), (9.0, 0.0), (8.0, 1.0), (0.0, 0.0)];
    assert!(matches!(
        legend_corner(pts, (0.0, 9.0), (0.0, 9.0)),
        SeriesLabelPosition::UpperRight
    ));
}

#[test]
fn text_alternatives_are_added_and_escaped() {
    let s = accessible(
        "<svg width=\"1\" height=\"1\" xmlns=\"http://www.w3.org/2000/svg\">\n<rect/>\n</svg>\n",
        "f1",
        "a < b",
        "c & d",
    );
    assert!(
        s.starts_with(
            "<svg id=\"f1\" role=\"img\" aria-labelledby=\"f1-title f1-desc\" width=\"1\""
        ),
        "{s}"
    );
    assert!(s.contains("<title id=\"f1-title\">a &lt; b</title>"), "{s}");
    assert!(
        s.contains("<desc id=\"f1-desc\">c &amp; d</desc>\n<rect/>"),
        "{s}"
    );
}
