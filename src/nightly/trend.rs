//! FUNCTIONAL CORE: the trends of the last nights, one XmR chart per metric.
//!
//! A run's night is the local date of its recording's modification time (see the
//! module page of [`super`]); the caller computes it. Per night and metric the value
//! is:
//!
//! - `ratio_x`, `ratio_y`: the mean reduction ratio (least-squares slope) of the
//!   night's *sweep* runs of that axis. Resolution runs (small equal steps) are left
//!   out: their ratio over a few µm has a confidence interval twenty times wider and
//!   would swamp the chart.
//! - `sd_x`, `sd_y`: the mean standard deviation of the axis-under-test residuals of
//!   the same runs (the paper's Tables 1–2, first row).
//! - `workspace`: the area of the night's workspace (largest x output stroke × largest
//!   y output stroke of the night's runs, as [`crate::analysis::workspace()`]); no value
//!   for a night without both axes.
//!
//! Nights without a value are skipped (a chart's points are the nights that have one).

use super::control::{classify, xmr_limits, Limits, Signal};
use crate::analysis::{workspace, Moments};
use crate::model::Axis;
use crate::report::RunReport;
use chrono::NaiveDate;
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;

/// What the trends need of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrendRun {
    /// The recording's file name.
    pub recording: String,
    /// The run's night.
    pub night: NaiveDate,
    /// The axis under test.
    pub axis: Axis,
    /// Whether it is a resolution run.
    pub resolution: bool,
    /// The least-squares ratio.
    pub ratio: Option<f64>,
    /// SD of the axis-under-test residuals, µm.
    pub sd_um: Option<f64>,
    /// Output stroke, µm.
    pub stroke_output_um: Option<f64>,
}

impl TrendRun {
    /// The trend figures of a run report.
    pub fn from_run(recording: &str, night: NaiveDate, run: &RunReport) -> TrendRun {
        TrendRun {
            recording: recording.to_string(),
            night,
            axis: run.axis,
            resolution: run.resolution.is_some(),
            ratio: run.stats.ratio.slope,
            // None for a 2-point run (undefined, not 0): it does not feed the SD trend.
            sd_um: run
                .stats
                .errors
                .get(run.axis.role())
                .and_then(crate::report::spread)
                .map(|s| s.0),
            stroke_output_um: run.stats.stroke_um.output,
        }
    }
}

/// A charted metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Metric {
    /// Reduction ratio of the x sweep runs.
    RatioX,
    /// Reduction ratio of the y sweep runs.
    RatioY,
    /// SD of the x residuals of the x sweep runs.
    SdX,
    /// SD of the y residuals of the y sweep runs.
    SdY,
    /// Workspace area.
    Workspace,
}

impl Metric {
    /// Every metric, in the page's order.
    pub const ALL: [Metric; 5] = [
        Metric::RatioX,
        Metric::RatioY,
        Metric::SdX,
        Metric::SdY,
        Metric::Workspace,
    ];

    /// The key in the JSON.
    pub fn key(self) -> &'static str {
        match self {
            Metric::RatioX => "ratio_x",
            Metric::RatioY => "ratio_y",
            Metric::SdX => "sd_x",
            Metric::SdY => "sd_y",
            Metric::Workspace => "workspace",
        }
    }

    /// The chart's title.
    pub fn title(self) -> &'static str {
        match self {
            Metric::RatioX => "Reduction ratio, x runs",
            Metric::RatioY => "Reduction ratio, y runs",
            Metric::SdX => "Positioning-error SD, x runs (x residuals)",
            Metric::SdY => "Positioning-error SD, y runs (y residuals)",
            Metric::Workspace => "Workspace area (maximum inscribed rectangle)",
        }
    }

    /// The value axis label, with its unit.
    pub fn axis_label(self) -> &'static str {
        match self {
            Metric::RatioX | Metric::RatioY => "reduction ratio (µm/µm)",
            Metric::SdX | Metric::SdY => "error SD (µm)",
            Metric::Workspace => "area (µm²)",
        }
    }

    /// The unit of a value.
    pub fn unit(self) -> &'static str {
        match self {
            Metric::RatioX | Metric::RatioY => "µm/µm",
            Metric::SdX | Metric::SdY => "µm",
            Metric::Workspace => "µm²",
        }
    }

    /// Decimals to print a value with.
    pub fn digits(self) -> usize {
        match self {
            Metric::RatioX | Metric::RatioY => 5,
            Metric::SdX | Metric::SdY => 4,
            Metric::Workspace => 1,
        }
    }
}

impl Serialize for Metric {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.key())
    }
}

/// A date as `YYYY-MM-DD` in the JSON.
pub(crate) fn ser_date<S: Serializer>(d: &NaiveDate, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&d.format("%Y-%m-%d"))
}

/// One night's value of a metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NightPoint {
    /// The night.
    #[serde(serialize_with = "ser_date")]
    pub night: NaiveDate,
    /// The value.
    pub value: f64,
    /// How many runs it comes from.
    pub runs: usize,
    /// Set when the value is out of control.
    pub signal: Option<Signal>,
}

/// One chart: a metric's nightly values and limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Series {
    /// The metric.
    pub metric: Metric,
    /// Its title.
    pub title: &'static str,
    /// The unit of its values.
    pub unit: &'static str,
    /// The nights with a value, oldest first.
    pub points: Vec<NightPoint>,
    /// The limits, when there are at least two baseline nights.
    pub limits: Option<Limits>,
    /// Why there are no limits.
    pub no_limits: Option<String>,
}

/// An out-of-control value, for the list at the top of the page.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutOfControl {
    /// The metric.
    pub metric: Metric,
    /// Its title.
    pub title: &'static str,
    /// The night.
    #[serde(serialize_with = "ser_date")]
    pub night: NaiveDate,
    /// The value.
    pub value: f64,
    /// Which side.
    pub signal: Signal,
    /// The limit it crossed.
    pub limit: f64,
}

/// The value of `metric` for one night's runs, and how many runs it comes from.
fn night_value(metric: Metric, runs: &[&TrendRun]) -> Option<(f64, usize)> {
    let mean_of = |axis: Axis, pick: fn(&TrendRun) -> Option<f64>| {
        let mut m = Moments::new();
        runs.iter()
            .filter(|r| r.axis == axis && !r.resolution)
            .filter_map(|r| pick(r).filter(|v| v.is_finite()))
            .for_each(|v| m.push(v));
        m.mean().map(|v| (v, m.n() as usize))
    };
    match metric {
        Metric::RatioX => mean_of(Axis::X, |r| r.ratio),
        Metric::RatioY => mean_of(Axis::Y, |r| r.ratio),
        Metric::SdX => mean_of(Axis::X, |r| r.sd_um),
        Metric::SdY => mean_of(Axis::Y, |r| r.sd_um),
        Metric::Workspace => {
            workspace(runs.iter().map(|r| (r.axis, r.stroke_output_um))).map(|w| {
                let n = runs
                    .iter()
                    .filter(|r| r.stroke_output_um.is_some_and(f64::is_finite))
                    .count();
                (w.area_um2, n)
            })
        }
    }
}

/// The charts of the runs whose night is in `[first, last]`, with limits from the
/// first `baseline` nights that have a value.
pub fn build_series(
    runs: &[TrendRun],
    first: NaiveDate,
    last: NaiveDate,
    baseline: usize,
) -> Vec<Series> {
    let mut nights: BTreeMap<NaiveDate, Vec<&TrendRun>> = BTreeMap::new();
    for r in runs.iter().filter(|r| first <= r.night && r.night <= last) {
        nights.entry(r.night).or_default().push(r);
    }
    Metric::ALL
        .iter()
        .map(|&metric| {
            let mut points: Vec<NightPoint> = nights
                .iter()
                .filter_map(|(night, rs)| {
                    night_value(metric, rs).map(|(value, n)| NightPoint {
                        night: *night,
                        value,
                        runs: n,
                        signal: None,
                    })
                })
                .collect();
            let values: Vec<f64> = points.iter().map(|p| p.value).collect();
            let (limits, no_limits) = match xmr_limits(&values, baseline) {
                Ok(l) => (Some(l), None),
                Err(e) => (None, Some(e.to_string())),
            };
            if let Some(l) = &limits {
                for p in &mut points {
                    p.signal = classify(p.value, l);
                }
            }
            Series {
                metric,
                title: metric.title(),
                unit: metric.unit(),
                points,
                limits,
                no_limits,
            }
        })
        .collect()
}

/// Every out-of-control value of the charts, by metric then night.
pub fn out_of_control(series: &[Series]) -> Vec<OutOfControl> {
    series
        .iter()
        .flat_map(|s| {
            s.points.iter().filter_map(move |p| {
                let (signal, l) = (p.signal?, s.limits?);
                Some(OutOfControl {
                    metric: s.metric,
                    title: s.title,
                    night: p.night,
                    value: p.value,
                    signal,
                    limit: match signal {
                        Signal::AboveUcl => l.ucl,
                        Signal::BelowLcl => l.lcl,
                    },
                })
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn day(d: u32) -> NaiveDate {
        NaiveDate::from_ymd_opt(2026, 12, d).unwrap()
    }

    fn run(night: u32, axis: Axis, ratio: f64, stroke: f64) -> TrendRun {
        TrendRun {
            recording: format!("{axis}-{night}.mcap"),
            night: day(night),
            axis,
            resolution: false,
            ratio: Some(ratio),
            sd_um: Some(0.3),
            stroke_output_um: Some(stroke),
        }
    }

    #[test]
    fn nights_average_their_sweep_runs_and_skip_resolution_runs() {
        let mut res = run(1, Axis::X, 0.9, 3.0);
        res.resolution = true;
        let runs = vec![
            run(1, Axis::X, 0.30, 100.0),
            run(1, Axis::X, 0.32, 110.0),
            res,
            run(1, Axis::Y, 0.31, 112.0),
            run(2, Axis::X, 0.31, 109.0),
        ];
        let s = build_series(&runs, day(1), day(2), 20);
        let ratio_x = &s[0];
        assert_eq!(ratio_x.metric, Metric::RatioX);
        // Night 1: (0.30 + 0.32) / 2 = 0.31 from 2 runs (the resolution run is out).
        assert!((ratio_x.points[0].value - 0.31).abs() < 1e-12);
        assert_eq!(ratio_x.points[0].runs, 2);
        assert_eq!(ratio_x.points.len(), 2);
        // Workspace: night 1 has both axes, 110 · 112 = 12320 µm²; night 2 only x.
        let ws = &s[4];
        assert_eq!(ws.points.len(), 1);
        assert!((ws.points[0].value - 12320.0).abs() < 1e-9);
        assert!(ws.limits.is_none());
        assert!(ws.no_limits.as_deref().unwrap().contains("1 night"));
    }

    #[test]
    fn a_jump_after_the_baseline_is_out_of_control() {
        // Ratios 1, 2, 3, 2, 1 over nights 1..5 (the hand-computed limits of the
        // control module: UCL 4.459574), then 5 on night 6: above the UCL.
        let vals = [1.0, 2.0, 3.0, 2.0, 1.0, 5.0];
        let runs: Vec<_> = vals
            .iter()
            .enumerate()
            .map(|(i, &v)| run(i as u32 + 1, Axis::X, v, 100.0))
            .collect();
        let s = build_series(&runs, day(1), day(31), 5);
        let ooc = out_of_control(&s);
        assert_eq!(ooc.len(), 1, "{ooc:?}");
        assert_eq!(ooc[0].night, day(6));
        assert_eq!(ooc[0].signal, Signal::AboveUcl);
        assert!((ooc[0].limit - 4.459574).abs() < 1e-6);
        // Runs outside the window are not charted.
        assert_eq!(build_series(&runs, day(2), day(3), 20)[0].points.len(), 2);
    }
}
