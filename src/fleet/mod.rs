//! The fleet view: every station of a central store on one page (`stagecal fleet`).
//!
//! FUNCTIONAL CORE ([`build`]): from the runs the central store holds (the latest
//! revision of each recording), per station and axis the latest complete run; control
//! charts of the ratio and the error SD with every station on one chart and XmR limits
//! per station (`nightly::control`); the stations whose latest complete run is older
//! than `overdue_days`; and, for each pair of stations that measured the same stage type
//! on the same axis, the difference of their ratios with its combined uncertainty and
//! the normalised error E_n = (r₁ − r₂) / √(U₁² + U₂²) (|E_n| ≤ 1: they agree), the
//! criterion of interlaboratory comparisons (ISO/IEC 17043, ISO 13528).
//!
//! [`page`] renders it: `fleet.json`, `fleet.csv`, `index.html`. Reading the store is
//! the shell's (`cli`): this room takes rows, reads no clock (`now_ns` is given).

pub mod page;

use crate::nightly::control::{xmr_limits, Limits, BASELINE_NIGHTS};
use crate::report::RunReport;
use serde::Serialize;
use std::collections::BTreeMap;

/// One run as the fleet sees it (the latest revision of its recording).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FleetRun {
    /// The station.
    pub station: String,
    /// The recording.
    pub recording: String,
    /// Its analysis's revision (`analyzed_ns`).
    pub revision: i64,
    /// Start of the recording, ns since the Unix epoch.
    pub started_ns: u64,
    /// `x` or `y`.
    pub axis: String,
    /// The stage the header names (`None`: none).
    pub stage_id: Option<String>,
    /// Whether the run holds its whole program (`coverage.complete`).
    pub complete: bool,
    /// Reduction ratio (least-squares slope).
    pub ratio: Option<f64>,
    /// Its expanded uncertainty U (coverage factor `ratio_k`).
    pub ratio_u: Option<f64>,
    /// The coverage factor of `ratio_u`.
    pub ratio_k: Option<f64>,
    /// Input stroke, µm.
    pub stroke_input_um: Option<f64>,
    /// Output stroke of the axis under test, µm.
    pub stroke_output_um: Option<f64>,
    /// SD of the error of the axis under test (Table 2), µm.
    pub error_sd_um: Option<f64>,
    /// ISO 230-2 bidirectional accuracy A, µm, when the run has the figures.
    pub iso_accuracy_um: Option<f64>,
    /// Warnings of the run.
    pub warnings: usize,
}

impl FleetRun {
    /// The fleet's view of `report`, stored for `station`'s `recording` at `revision`.
    /// An expanded uncertainty that is not a finite number of zero or more (which no
    /// budget makes) is taken as absent: the run is shown, never compared.
    pub fn of(
        station: &str,
        recording: &str,
        revision: i64,
        started_ns: u64,
        report: &RunReport,
    ) -> FleetRun {
        let s = &report.stats;
        let budget = report.uncertainty.as_ref().and_then(|u| u.ratio.as_ref());
        let axis = report.axis;
        let error = match axis.as_str() {
            "x" => s.errors.x,
            _ => s.errors.y,
        };
        FleetRun {
            station: station.to_string(),
            recording: recording.to_string(),
            revision,
            started_ns,
            axis: axis.as_str().to_string(),
            stage_id: report.identity.as_ref().and_then(|i| i.stage_id.clone()),
            complete: report.coverage.as_ref().is_some_and(|c| c.complete),
            ratio: s.ratio.slope,
            ratio_u: budget
                .map(|b| b.expanded)
                .filter(|u| u.is_finite() && *u >= 0.0),
            ratio_k: budget.map(|b| b.coverage_factor),
            stroke_input_um: s.stroke_um.input,
            stroke_output_um: s.stroke_um.output,
            error_sd_um: error.map(|e| e.sd_um),
            iso_accuracy_um: report.iso230_2.as_ref().map(|p| p.iso.accuracy_um),
            warnings: s.warnings.len(),
        }
    }
}

/// One chart: a metric of one axis, a series and XmR limits per station.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Chart {
    /// `ratio` or `error_sd_um`.
    pub metric: &'static str,
    /// The axis.
    pub axis: String,
    /// Per station, oldest first.
    pub stations: Vec<ChartStation>,
}

/// One station's series on a [`Chart`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChartStation {
    /// The station.
    pub station: String,
    /// (started_ns, value) of its complete runs, oldest first.
    pub points: Vec<(u64, f64)>,
    /// Its XmR limits from its first runs (`None`: fewer than two).
    pub limits: Option<Limits>,
    /// The points outside its limits.
    pub outside: Vec<(u64, f64)>,
}

/// A station whose latest complete run is older than the overdue age.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Overdue {
    /// The station.
    pub station: String,
    /// Its latest complete run's start (`None`: it has none in the window).
    pub latest_ns: Option<u64>,
    /// Days since then (`None`: no complete run).
    pub age_days: Option<f64>,
}

/// Two stations' latest complete runs of one stage type and axis, compared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The stage type (`stage_id`).
    pub stage_id: String,
    /// The axis.
    pub axis: String,
    /// The first station (in name order) and its run.
    pub a: String,
    /// The second station.
    pub b: String,
    /// `ratio_a − ratio_b`.
    pub difference: f64,
    /// √(U_a² + U_b²).
    pub combined_u: f64,
    /// `difference / combined_u`.
    pub en: f64,
    /// |E_n| ≤ 1.
    pub agree: bool,
}

/// The whole fleet view.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fleet {
    /// The runs considered: since this start, ns (`None`: all).
    pub since_ns: Option<u64>,
    /// When the view was made, ns.
    pub generated_ns: u64,
    /// The overdue age, days.
    pub overdue_days: f64,
    /// Every station with a run in the window, in name order.
    pub stations: Vec<String>,
    /// Per station and axis, the latest complete run.
    pub latest: Vec<FleetRun>,
    /// The control charts.
    pub charts: Vec<Chart>,
    /// Stations overdue.
    pub overdue: Vec<Overdue>,
    /// Station-to-station comparisons.
    pub comparisons: Vec<Comparison>,
    /// Runs in the window, complete or not.
    pub runs: usize,
    /// Rows that could not be read (a report that is not report v1), one sentence each.
    pub problems: Vec<String>,
}

/// The normalised error of two results with expanded uncertainties `ua`, `ub` (same
/// coverage probability): `(None)` when both are zero or a value is not finite.
pub fn normalised_error(a: f64, ua: f64, b: f64, ub: f64) -> Option<(f64, f64, f64)> {
    let combined = ua.hypot(ub);
    if !(combined > 0.0 && combined.is_finite() && a.is_finite() && b.is_finite()) {
        return None;
    }
    let d = a - b;
    Some((d, combined, d / combined))
}

/// The central store's latest revisions gathered for the fleet view, one row at a time
/// (`store::central::Central::each_latest_run`): each kept as its [`FleetRun`], a row
/// that is not a report v1 run as a problem naming it. Only the small view of each run
/// is kept, never its report JSON.
#[derive(Debug, Default)]
pub struct Gather {
    runs: Vec<FleetRun>,
    problems: Vec<String>,
}

impl Gather {
    /// One row: station, recording, revision, start (ns), report JSON.
    pub fn add(
        &mut self,
        station: &str,
        recording: &str,
        revision: i64,
        started_ns: u64,
        json: &str,
    ) {
        match serde_json::from_str::<crate::report::RunReport>(json) {
            Ok(r) => self
                .runs
                .push(FleetRun::of(station, recording, revision, started_ns, &r)),
            Err(e) => self.problems.push(format!(
                "station {station}, recording {recording} (revision {revision}): the stored run is not a report v1 run: {e}"
            )),
        }
    }

    /// The view ([`build`]) of the rows gathered.
    pub fn finish(self, since_ns: Option<u64>, now_ns: u64, overdue_days: f64) -> Fleet {
        build(&self.runs, since_ns, now_ns, overdue_days, self.problems)
    }
}

/// The fleet view of `all` (every station's runs) at `now_ns`: the latest runs, the
/// charts and the comparisons of those that started at or after `since_ns`; the
/// stations overdue of them all, so that a station whose latest complete run is older
/// than the window is listed, not left out.
pub fn build(
    all: &[FleetRun],
    since_ns: Option<u64>,
    now_ns: u64,
    overdue_days: f64,
    problems: Vec<String>,
) -> Fleet {
    let mut stations: Vec<String> = all.iter().map(|r| r.station.clone()).collect();
    stations.sort();
    stations.dedup();
    let ever_complete: Vec<&FleetRun> = all.iter().filter(|r| r.complete).collect();
    let runs: Vec<&FleetRun> = all
        .iter()
        .filter(|r| since_ns.is_none_or(|s| r.started_ns >= s))
        .collect();
    let complete: Vec<&FleetRun> = runs.iter().copied().filter(|r| r.complete).collect();

    // Latest complete run per (station, axis): the latest start, then the latest
    // revision, then the recording's name, so the choice never depends on row order.
    let mut latest: BTreeMap<(&str, &str), &FleetRun> = BTreeMap::new();
    for r in &complete {
        let key = (r.station.as_str(), r.axis.as_str());
        let newer = |old: &&FleetRun| {
            (r.started_ns, r.revision, &r.recording)
                > (old.started_ns, old.revision, &old.recording)
        };
        if latest.get(&key).is_none_or(newer) {
            latest.insert(key, r);
        }
    }

    let mut charts = Vec::new();
    let mut axes: Vec<&str> = complete.iter().map(|r| r.axis.as_str()).collect();
    axes.sort();
    axes.dedup();
    for axis in &axes {
        for (metric, value) in [
            (
                "ratio",
                (|r: &FleetRun| r.ratio) as fn(&FleetRun) -> Option<f64>,
            ),
            ("error_sd_um", |r: &FleetRun| r.error_sd_um),
        ] {
            let mut series = Vec::new();
            for st in &stations {
                let mut points: Vec<(u64, f64)> = complete
                    .iter()
                    .filter(|r| r.station == *st && r.axis == *axis)
                    .filter_map(|r| {
                        value(r)
                            .filter(|v| v.is_finite())
                            .map(|v| (r.started_ns, v))
                    })
                    .collect();
                if points.is_empty() {
                    continue;
                }
                points.sort_by_key(|p| p.0);
                let values: Vec<f64> = points.iter().map(|p| p.1).collect();
                let limits = xmr_limits(&values, BASELINE_NIGHTS).ok();
                let outside = limits
                    .map(|l| {
                        points
                            .iter()
                            .copied()
                            .filter(|p| p.1 > l.ucl || p.1 < l.lcl)
                            .collect()
                    })
                    .unwrap_or_default();
                series.push(ChartStation {
                    station: st.clone(),
                    points,
                    limits,
                    outside,
                });
            }
            charts.push(Chart {
                metric,
                axis: axis.to_string(),
                stations: series,
            });
        }
    }

    let day_ns = 86_400e9;
    let overdue = stations
        .iter()
        .filter_map(|st| {
            let newest = ever_complete
                .iter()
                .filter(|r| r.station == *st)
                .map(|r| r.started_ns)
                .max();
            let age = newest.map(|n| now_ns.saturating_sub(n) as f64 / day_ns);
            let late = age.is_none_or(|a| a > overdue_days);
            late.then(|| Overdue {
                station: st.clone(),
                latest_ns: newest,
                age_days: age,
            })
        })
        .collect();

    let mut comparisons = Vec::new();
    let chosen: Vec<&FleetRun> = latest.values().copied().collect();
    for (i, a) in chosen.iter().enumerate() {
        for b in &chosen[i + 1..] {
            let (Some(stage), Some(stage_b)) = (&a.stage_id, &b.stage_id) else {
                continue;
            };
            if stage != stage_b || a.axis != b.axis || a.station == b.station {
                continue;
            }
            let (Some(ra), Some(ua), Some(rb), Some(ub)) = (a.ratio, a.ratio_u, b.ratio, b.ratio_u)
            else {
                continue;
            };
            if let Some((difference, combined_u, en)) = normalised_error(ra, ua, rb, ub) {
                comparisons.push(Comparison {
                    stage_id: stage.clone(),
                    axis: a.axis.clone(),
                    a: a.station.clone(),
                    b: b.station.clone(),
                    difference,
                    combined_u,
                    en,
                    agree: en.abs() <= 1.0,
                });
            }
        }
    }

    Fleet {
        since_ns,
        generated_ns: now_ns,
        overdue_days,
        stations,
        latest: chosen.into_iter().cloned().collect(),
        charts,
        overdue,
        comparisons,
        runs: runs.len(),
        problems,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_row_that_is_not_a_report_v1_run_is_a_problem_naming_it() {
        let mut g = Gather::default();
        g.add("bench-9", "r.mcap", 42, 7, "{\"not\": \"a run\"}");
        let f = g.finish(None, 10, 7.0);
        assert_eq!(f.runs, 0);
        assert!(f.stations.is_empty());
        assert_eq!(f.problems.len(), 1);
        assert!(
            f.problems[0].starts_with("station bench-9, recording r.mcap (revision 42): the stored run is not a report v1 run"),
            "{:?}",
            f.problems
        );
    }

    use super::*;

    fn run(station: &str, axis: &str, started_ns: u64, ratio: f64, u: f64) -> FleetRun {
        FleetRun {
            station: station.into(),
            recording: format!("{station}-{started_ns}.mcap"),
            revision: 1,
            started_ns,
            axis: axis.into(),
            stage_id: Some("flexure-a".into()),
            complete: true,
            ratio: Some(ratio),
            ratio_u: Some(u),
            ratio_k: Some(2.0),
            stroke_input_um: Some(350.0),
            stroke_output_um: Some(108.0),
            error_sd_um: Some(0.05),
            iso_accuracy_um: None,
            warnings: 0,
        }
    }

    #[test]
    fn the_normalised_error_by_hand() {
        // 0.3100 ± 0.0003 against 0.3096 ± 0.0004: d = 0.0004, √(9 + 16)·1e-4 = 5e-4,
        // E_n = 0.8: they agree.
        let (d, u, en) = normalised_error(0.3100, 0.0003, 0.3096, 0.0004).unwrap();
        assert!((d - 0.0004).abs() < 1e-15);
        assert!((u - 0.0005).abs() < 1e-15);
        assert!((en - 0.8).abs() < 1e-9);
        // 0.3110 against 0.3096 with the same U: 0.0014 / 0.0005 = 2.8: they do not.
        let (_, _, en) = normalised_error(0.3110, 0.0003, 0.3096, 0.0004).unwrap();
        assert!((en - 2.8).abs() < 1e-9);
        assert_eq!(normalised_error(1.0, 0.0, 1.0, 0.0), None);
        assert_eq!(normalised_error(f64::NAN, 1.0, 1.0, 1.0), None);
    }

    #[test]
    fn latest_complete_run_per_station_and_axis_overdue_and_comparisons() {
        let day = 86_400_000_000_000u64;
        let mut partial = run("b", "x", 9 * day, 0.2, 0.001);
        partial.complete = false;
        let runs = vec![
            run("a", "x", day, 0.3100, 0.0003),
            run("a", "x", 3 * day, 0.3102, 0.0003),
            run("b", "x", 2 * day, 0.3096, 0.0004),
            partial,
            run("c", "y", day, 0.31, 0.0003),
        ];
        let f = build(&runs, None, 10 * day, 7.0, vec![]);
        assert_eq!(f.stations, ["a", "b", "c"]);
        assert_eq!(f.runs, 5);
        let latest: Vec<_> = f
            .latest
            .iter()
            .map(|r| (r.station.as_str(), r.axis.as_str(), r.started_ns / day))
            .collect();
        // b's newer run is partial: its latest complete one stands.
        assert_eq!(latest, [("a", "x", 3), ("b", "x", 2), ("c", "y", 1)]);
        // a ran 7 days ago (not over 7), b 8 and c 9: those two are overdue.
        let late: Vec<_> = f
            .overdue
            .iter()
            .map(|o| (o.station.as_str(), o.age_days))
            .collect();
        assert_eq!(late, [("b", Some(8.0)), ("c", Some(9.0))]);
        // a against b on x: (0.3102 − 0.3096) / 0.0005 = 1.2: they do not agree; c is
        // on y, compared with no one.
        assert_eq!(f.comparisons.len(), 1);
        let c = &f.comparisons[0];
        assert_eq!(
            (c.a.as_str(), c.b.as_str(), c.axis.as_str()),
            ("a", "b", "x")
        );
        assert!((c.en - 1.2).abs() < 1e-9, "{}", c.en);
        assert!(!c.agree);
        // One chart per metric and axis; a has two points and limits, b one and none.
        assert_eq!(f.charts.len(), 4);
        let ratio_x = f
            .charts
            .iter()
            .find(|c| c.metric == "ratio" && c.axis == "x")
            .unwrap();
        assert_eq!(ratio_x.stations.len(), 2);
        assert_eq!(ratio_x.stations[0].points.len(), 2);
        let l = ratio_x.stations[0].limits.unwrap();
        // Centre 0.3101, MR 0.0002, σ = 0.0002 / 1.128.
        assert!((l.centre - 0.3101).abs() < 1e-12);
        assert!((l.sigma - 0.0002 / 1.128).abs() < 1e-12);
        assert!(ratio_x.stations[1].limits.is_none());
    }

    #[test]
    fn a_station_whose_runs_are_all_older_than_the_window_is_still_overdue() {
        let day = 86_400_000_000_000u64;
        let runs = [
            run("old", "x", day, 0.31, 0.0003),
            run("new", "x", 39 * day, 0.31, 0.0003),
        ];
        let f = build(&runs, Some(10 * day), 40 * day, 7.0, vec![]);
        assert_eq!(f.stations, ["new", "old"]);
        let late: Vec<_> = f
            .overdue
            .iter()
            .map(|o| (o.station.as_str(), o.age_days))
            .collect();
        assert_eq!(late, [("old", Some(39.0))]);
        // The window still bounds the latest runs and the counts.
        assert_eq!(f.latest.len(), 1);
        assert_eq!(f.runs, 1);
    }

    #[test]
    fn different_stage_types_are_not_compared() {
        let mut b = run("b", "x", 2, 0.3096, 0.0004);
        b.stage_id = Some("other".into());
        let f = build(&[run("a", "x", 1, 0.31, 0.0003), b], None, 3, 7.0, vec![]);
        assert!(f.comparisons.is_empty());
    }
}
