//! The run's `iso230_2` object in the report, rendered as text, Markdown and CSV
//! (computed by `run::iso`).
//!
//! Layout (text and Markdown): one row per target and direction (`n`, `x̄`, `s`, the
//! 2s band `x̄ ± 2s`, `R↑`/`R↓ = 4s`), then one row per target (`x̄_i`, `B_i`, `R_i`,
//! VDI `Ps_j`), then the axis figures with the standard's symbols.

use super::{num, Report, RunReport};
use crate::analysis::{Positioning, Reference};
use crate::model::Direction;
use std::fmt::Write;

/// The caption: what the deviations are.
pub fn caption(p: &Positioning) -> String {
    format!(
        "deviation = {out} - {ratio} * commanded input ({which}), um of {out} relative to the first point; {m} targets, {c} cycles; SDs with n - 1",
        out = p.output,
        ratio = num(Some(p.ratio), 5),
        which = match p.reference {
            Reference::LsSlope => "the run's least-squares ratio",
            Reference::Nominal => "the nominal ratio",
        },
        m = p.iso.targets.len(),
        c = p.cycles,
    )
}

/// One row per target and direction: P_i (µm of input), direction, n, x̄, s, x̄ − 2s,
/// x̄ + 2s, 4s.
pub fn direction_rows(p: &Positioning) -> Vec<[String; 8]> {
    let mut rows = Vec::new();
    for t in &p.iso.targets {
        for d in [Direction::Up, Direction::Down] {
            let (n, mean, sd) = match d {
                Direction::Up => (t.n_up, t.mean_up_um, t.sd_up_um),
                Direction::Down => (t.n_down, t.mean_down_um, t.sd_down_um),
            };
            rows.push([
                num(Some(t.target_um), 3),
                arrow(d).to_string(),
                n.to_string(),
                num(Some(mean), 4),
                num(Some(sd), 4),
                num(Some(mean - 2.0 * sd), 4),
                num(Some(mean + 2.0 * sd), 4),
                num(Some(4.0 * sd), 4),
            ]);
        }
    }
    rows
}

/// One row per target: P_i, x̄_i, B_i, R_i, VDI Ps_j.
pub fn target_rows(p: &Positioning) -> Vec<[String; 5]> {
    p.iso
        .targets
        .iter()
        .zip(&p.vdi3441.targets)
        .map(|(t, v)| {
            [
                num(Some(t.target_um), 3),
                num(Some(t.mean_um), 4),
                num(Some(t.reversal_um), 4),
                num(Some(t.repeatability_um), 4),
                num(Some(v.scatter_um), 4),
            ]
        })
        .collect()
}

/// The axis figures, (symbol, name, value) in µm.
pub fn axis_figures(p: &Positioning) -> Vec<(&'static str, &'static str, String)> {
    let s = &p.iso;
    let v = &p.vdi3441;
    let f = |x: f64| num(Some(x), 4);
    vec![
        (
            "E↑",
            "systematic positioning error, up",
            f(s.systematic_up_um),
        ),
        (
            "E↓",
            "systematic positioning error, down",
            f(s.systematic_down_um),
        ),
        (
            "E",
            "bidirectional systematic positioning error",
            f(s.systematic_um),
        ),
        (
            "M",
            "mean bidirectional positioning error",
            f(s.mean_bidirectional_um),
        ),
        ("B", "reversal value (max of abs(B_i))", f(s.reversal_um)),
        ("B̄", "mean reversal value", f(s.mean_reversal_um)),
        ("R↑", "repeatability, up", f(s.repeatability_up_um)),
        ("R↓", "repeatability, down", f(s.repeatability_down_um)),
        ("R", "bidirectional repeatability", f(s.repeatability_um)),
        ("A↑", "accuracy, up", f(s.accuracy_up_um)),
        ("A↓", "accuracy, down", f(s.accuracy_down_um)),
        ("A", "bidirectional accuracy", f(s.accuracy_um)),
        (
            "Ps",
            "VDI/VDE 3441 positional scatter (max 6 s̄_j)",
            f(v.positional_scatter_um),
        ),
        (
            "U",
            "VDI/VDE 3441 reversal span (max of abs(U_j))",
            f(v.reversal_span_um),
        ),
        (
            "Ū",
            "VDI/VDE 3441 mean reversal span",
            f(v.mean_reversal_span_um),
        ),
        (
            "Pa",
            "VDI/VDE 3441 positional deviation",
            f(v.positional_deviation_um),
        ),
        (
            "P",
            "VDI/VDE 3441 positional uncertainty",
            f(v.positional_uncertainty_um),
        ),
    ]
}

fn arrow(d: Direction) -> &'static str {
    match d {
        Direction::Up => "↑",
        Direction::Down => "↓",
    }
}

/// The text block of a run's figures (empty when it has none).
pub fn text(run: &RunReport) -> String {
    let Some(p) = &run.iso230_2 else {
        return String::new();
    };
    let mut s = String::new();
    let _ = writeln!(s, "\nISO 230-2 positioning ({})", caption(p));
    let _ = writeln!(
        s,
        "{:>12}{:>5}{:>4}{:>11}{:>10}{:>11}{:>11}{:>10}",
        "P_i (um in)", "dir", "n", "mean (um)", "s (um)", "mean-2s", "mean+2s", "R_i = 4s"
    );
    for r in direction_rows(p) {
        let _ = writeln!(
            s,
            "{:>12}{:>5}{:>4}{:>11}{:>10}{:>11}{:>11}{:>10}",
            r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]
        );
    }
    let _ = writeln!(
        s,
        "{:>12}{:>11}{:>10}{:>10}{:>12}",
        "P_i (um in)", "x_i (um)", "B_i (um)", "R_i (um)", "VDI Ps_j"
    );
    for r in target_rows(p) {
        let _ = writeln!(
            s,
            "{:>12}{:>11}{:>10}{:>10}{:>12}",
            r[0], r[1], r[2], r[3], r[4]
        );
    }
    let figs = axis_figures(p);
    let line = |range: std::ops::Range<usize>| {
        figs[range]
            .iter()
            .map(|(sym, _, v)| format!("{sym} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(s, "ISO 230-2 (um): {}", line(0..12));
    let _ = writeln!(s, "VDI/VDE 3441 (um): {}", line(12..17));
    s
}

/// The Markdown block of a run's figures (empty when it has none).
pub fn markdown(run: &RunReport) -> String {
    let Some(p) = &run.iso230_2 else {
        return String::new();
    };
    let mut s = String::new();
    let _ = writeln!(s, "\n**ISO 230-2 positioning.** {}.\n", caption(p));
    let _ = writeln!(
        s,
        "| P_i (µm input) | Direction | n | x̄ (µm) | s (µm) | x̄ − 2s (µm) | x̄ + 2s (µm) | 4s (µm) |"
    );
    let _ = writeln!(s, "|---:|:---:|---:|---:|---:|---:|---:|---:|");
    for r in direction_rows(p) {
        let _ = writeln!(s, "| {} |", r.join(" | "));
    }
    let _ = writeln!(
        s,
        "\n| P_i (µm input) | x̄_i (µm) | B_i (µm) | R_i (µm) | VDI Ps_j (µm) |"
    );
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|");
    for r in target_rows(p) {
        let _ = writeln!(s, "| {} |", r.join(" | "));
    }
    let _ = writeln!(s, "\n| Symbol | Figure | Value (µm) |");
    let _ = writeln!(s, "|---|---|---:|");
    for (sym, name, v) in axis_figures(p) {
        let _ = writeln!(s, "| {sym} | {name} | {v} |");
    }
    s
}

/// CSV of every run's figures: one row per target and direction, then one row per
/// axis figure (`target_input_um` and `direction` empty, `figure` its symbol). Full
/// precision, empty cells for what a row does not have. `None` when no run has them.
pub fn csv(report: &Report) -> Option<String> {
    if report.runs.iter().all(|r| r.iso230_2.is_none()) {
        return None;
    }
    let mut s = String::from(
        "recording,axis,output,reference,ratio,target_input_um,direction,n,mean_um,sd_um,band_lo_um,band_hi_um,reversal_um,repeatability_um,figure,value_um\n",
    );
    for run in &report.runs {
        let Some(p) = &run.iso230_2 else { continue };
        let head = format!(
            "{},{},{},{},{}",
            super::csv::field(&run.recording),
            run.axis,
            p.output,
            p.reference.as_str(),
            p.ratio
        );
        for t in &p.iso.targets {
            for (d, n, mean, sd, rep) in [
                (
                    "up",
                    t.n_up,
                    t.mean_up_um,
                    t.sd_up_um,
                    t.repeatability_up_um,
                ),
                (
                    "down",
                    t.n_down,
                    t.mean_down_um,
                    t.sd_down_um,
                    t.repeatability_down_um,
                ),
            ] {
                let _ = writeln!(
                    s,
                    "{head},{},{d},{n},{mean},{sd},{},{},{},{rep},,",
                    t.target_um,
                    mean - 2.0 * sd,
                    mean + 2.0 * sd,
                    t.reversal_um,
                );
            }
        }
        let v = &p.vdi3441;
        let s_ = &p.iso;
        for (sym, value) in [
            ("E_up", s_.systematic_up_um),
            ("E_down", s_.systematic_down_um),
            ("E", s_.systematic_um),
            ("M", s_.mean_bidirectional_um),
            ("B", s_.reversal_um),
            ("B_mean", s_.mean_reversal_um),
            ("R_up", s_.repeatability_up_um),
            ("R_down", s_.repeatability_down_um),
            ("R", s_.repeatability_um),
            ("A_up", s_.accuracy_up_um),
            ("A_down", s_.accuracy_down_um),
            ("A", s_.accuracy_um),
            ("VDI_Ps", v.positional_scatter_um),
            ("VDI_U", v.reversal_span_um),
            ("VDI_U_mean", v.mean_reversal_span_um),
            ("VDI_Pa", v.positional_deviation_um),
            ("VDI_P", v.positional_uncertainty_um),
        ] {
            let _ = writeln!(s, "{head},,,,,,,,,,{sym},{value}");
        }
    }
    Some(s)
}
