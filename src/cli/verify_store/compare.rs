//! How `verify --store` compares what a store holds with what it should: a stored
//! report with its recording analysed again (as JSON values, so that a key no report
//! has differs), a run's figure columns with its report, and whether a revision this
//! version analyses otherwise is another version's by what it names.

use super::{verify, RunRevision, Said};

/// `run` as the text of its JSON value (keys in order), the form [`as_named`] gives a
/// stored report, so that the two compare by their values.
pub(super) fn as_value_text(run: &crate::report::RunReport) -> String {
    serde_json::to_value(run)
        .map(|v| v.to_string())
        .unwrap_or_default()
}

/// A stored run report's JSON value with its recording named `name`, as text, and
/// whether recovery marked it (`None`: not a run report). The stored value itself, not
/// a report read from it: a key no report has stays, and differs.
pub(super) fn as_named(json: &str, name: &str) -> Option<(String, bool)> {
    let run: crate::report::RunReport = serde_json::from_str(json).ok()?;
    let recovered = run.coverage.as_ref().is_some_and(|c| c.recovered);
    let mut v: serde_json::Value = serde_json::from_str(json).ok()?;
    *v.get_mut("recording")? = name.into();
    Some((v.to_string(), recovered))
}

/// Whether revision `r` of a recording (its revisions `revs`), which this code analyses
/// otherwise, is another stagecal's by what it names: `None` when it names none or
/// this one (its difference stands), `Some(Ok(why))` for a `not checked` line,
/// `Some(Err(why))` when what it names cannot be (no version, one older than the first
/// that names its version, or older than an earlier revision's: a downgrade or a
/// revision written by hand).
pub(super) fn another_version(
    r: &RunRevision,
    revs: &[&RunRevision],
) -> Option<Result<String, String>> {
    use crate::store::revisions::{shorten, version_of, FIRST_NAMING_SOFTWARE};
    let named = r.software.as_deref()?;
    let this = crate::store::revisions::software();
    let Some(v) = version_of(named) else {
        return Some(Err(format!(
            "it names its software {:?}, which is no stagecal version",
            shorten(named)
        )));
    };
    if named == this {
        return None;
    }
    if version_of(&this).is_some_and(|t| t == v) {
        return Some(Err(format!(
            "it names {named}, this version's number written otherwise (stagecal writes {this})"
        )));
    }
    let (a, b, c) = FIRST_NAMING_SOFTWARE;
    if v < FIRST_NAMING_SOFTWARE {
        return Some(Err(format!(
            "it names {named}, older than stagecal {a}.{b}.{c}, the first whose revisions name their version"
        )));
    }
    if let Some(earlier) = revs.iter().find(|e| {
        e.revision < r.revision
            && e.software
                .as_deref()
                .and_then(version_of)
                .is_some_and(|w| w > v)
    }) {
        return Some(Err(format!(
            "it names {named}, older than revision {}'s {}",
            earlier.revision,
            earlier.software.as_deref().unwrap_or_default()
        )));
    }
    if version_of(&this).is_some_and(|t| v > t) {
        return Some(Ok(format!(
            "it was made by {named}, newer than this {this}"
        )));
    }
    Some(Ok(format!("it was made by {named}")))
}

/// Where two JSON texts first differ, as `at PATH the A says X, the B gives Y`.
pub(super) fn json_difference(a: &str, b: &str, a_is: &str, b_is: &str) -> String {
    let (Ok(x), Ok(y)) = (
        serde_json::from_str::<serde_json::Value>(a),
        serde_json::from_str::<serde_json::Value>(b),
    ) else {
        return format!("the {a_is} or the {b_is} is not JSON");
    };
    verify::first_difference(&x, &y).map_or_else(
        || "they differ in their bytes only (the same values)".to_string(),
        |(path, x, y)| format!("at {path} the {a_is} says {x}, the {b_is} gives {y}"),
    )
}

/// A stored run's figure columns (what the fleet's dashboards and the night read)
/// against its report, as the store writes them from it.
pub(super) fn columns(row: &crate::store::RunRow, said: &mut Said) {
    let Ok(run) = serde_json::from_str::<crate::report::RunReport>(&row.report_json) else {
        said.differs(format!(
            "{}: its stored run is not a run report",
            row.recording
        ));
        return;
    };
    let started = run.identity.as_ref().map_or(0, |i| i.started_ns);
    let want = crate::store::RunRow::from_run(
        &row.recording,
        started,
        row.file_size,
        row.file_mtime_ns,
        row.analyzed_ns,
        &run,
    );
    let shown = |v: Option<f64>| v.map_or_else(|| "none".to_string(), |x| x.to_string());
    let columns = |r: &crate::store::RunRow| -> Vec<(&'static str, String)> {
        vec![
            ("axis", r.axis.clone()),
            ("session_id", format!("{:?}", r.session_id)),
            ("started_ns", r.started_ns.to_string()),
            ("ratio", shown(r.ratio)),
            ("ratio_ci_lo", shown(r.ratio_ci_lo)),
            ("ratio_ci_hi", shown(r.ratio_ci_hi)),
            ("stroke_input_um", shown(r.stroke_input_um)),
            ("stroke_output_um", shown(r.stroke_output_um)),
            ("sd_x_um", shown(r.sd_x_um)),
            ("sd_y_um", shown(r.sd_y_um)),
            ("sd_z_um", shown(r.sd_z_um)),
            ("natural_frequency_hz", shown(r.natural_frequency_hz)),
            ("warnings", r.warnings.to_string()),
        ]
    };
    // Each figure printed as Rust prints an f64, the shortest text that reads back
    // as the same number: two that print alike are the same bits.
    let parted: Vec<String> = columns(row)
        .into_iter()
        .zip(columns(&want))
        .filter(|((_, a), (_, b))| a != b)
        .map(|((c, a), (_, b))| format!("{c} stored {a}, the report gives {b}"))
        .collect();
    if parted.is_empty() {
        said.holds(format!(
            "{}: its stored figures are its report's",
            row.recording
        ));
    } else {
        said.differs(format!(
            "{}: its stored figures are not its report's: {}",
            row.recording,
            parted.join("; ")
        ));
    }
}
