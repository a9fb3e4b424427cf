//! The ISO 230-2 figure of a run with `iso230_2`: the mean deviation `x̄_i↑`, `x̄_i↓`
//! of each direction against the target `P_i` (µm of commanded input), each with its
//! ±2s band (`x̄ ± 2s`, dashed), as the standard draws it. Drawn with the page's
//! house style (the helpers of [`super`]).

use super::{
    err, figure, legend, padded, svg_of, xy_chart, Figure, FigureError, BLUE_, GREY, ORANGE,
};
use crate::report::{num, RunReport};
use plotters::prelude::*;

/// The figure, or `None` for a run without ISO 230-2 figures.
pub fn iso230(run: &RunReport, id: &str) -> Option<Figure> {
    let p = run.iso230_2.as_ref()?;
    let title = format!(
        "{}: ISO 230-2 mean deviation per direction with ±2s bands",
        run.recording
    );
    let ts = &p.iso.targets;
    let line = |f: &dyn Fn(&crate::analysis::TargetStats) -> f64| -> Vec<(f64, f64)> {
        ts.iter().map(|t| (t.target_um, f(t))).collect()
    };
    let up = line(&|t| t.mean_up_um);
    let down = line(&|t| t.mean_down_um);
    let up_hi = line(&|t| t.mean_up_um + 2.0 * t.sd_up_um);
    let up_lo = line(&|t| t.mean_up_um - 2.0 * t.sd_up_um);
    let down_hi = line(&|t| t.mean_down_um + 2.0 * t.sd_down_um);
    let down_lo = line(&|t| t.mean_down_um - 2.0 * t.sd_down_um);
    let all: Vec<(f64, f64)> = [&up, &down, &up_hi, &up_lo, &down_hi, &down_lo]
        .into_iter()
        .flatten()
        .copied()
        .collect();
    let (Some((x0, x1)), Some((y0, y1))) = (
        padded(all.iter().map(|q| q.0)),
        padded(all.iter().map(|q| q.1).chain([0.0])),
    ) else {
        let why = "no finite ISO 230-2 value".to_string();
        return Some(figure(
            id,
            title,
            why.clone(),
            Err(FigureError::NoData(why)),
        ));
    };
    let s = &p.iso;
    let desc = format!(
        "Mean deviation ({} − {} × commanded input) of the up and down approaches at {} targets from {} to {} µm of input, {} cycles, each with its ±2s band: E = {} µm, B = {} µm, R = {} µm, A = {} µm.",
        p.output,
        num(Some(p.ratio), 5),
        ts.len(),
        num(ts.first().map(|t| t.target_um), 1),
        num(ts.last().map(|t| t.target_um), 1),
        p.cycles,
        num(Some(s.systematic_um), 3),
        num(Some(s.reversal_um), 3),
        num(Some(s.repeatability_um), 3),
        num(Some(s.accuracy_um), 3),
    );
    // The bands span the whole width, so no corner of the data is free of them: the
    // legend gets headroom of its own above the data (the top 40 % of the plot).
    let y1 = y1 + (y1 - y0) * 2.0 / 3.0;
    let corner = SeriesLabelPosition::UpperRight;
    let caption = format!("{} ({} run): ISO 230-2", run.recording, run.axis);
    let y_desc = format!("deviation in {} (µm)", p.output);
    let svg = svg_of(Box::new(move |root| {
        let mut chart = xy_chart(
            root,
            &caption,
            (x0, x1),
            (y0, y1),
            "target, commanded input (µm)",
            &y_desc,
        )?;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, 0.0), (x1, 0.0)],
                5,
                4,
                GREY.stroke_width(1),
            ))
            .map_err(err)?;
        for (colour, mean, hi, lo, name, is_up) in [
            (BLUE_, up, up_hi, up_lo, "↑ mean", true),
            (ORANGE, down, down_hi, down_lo, "↓ mean", false),
        ] {
            for band in [hi, lo] {
                chart
                    .draw_series(DashedLineSeries::new(band, 6, 3, colour.stroke_width(1)))
                    .map_err(err)?;
            }
            chart
                .draw_series(LineSeries::new(mean.clone(), colour.stroke_width(2)))
                .map_err(err)?;
            let style = colour.filled();
            let anno = if is_up {
                chart
                    .draw_series(mean.iter().map(|&q| Circle::new(q, 3, style)))
                    .map_err(err)?
            } else {
                chart
                    .draw_series(mean.iter().map(|&q| TriangleMarker::new(q, 4, style)))
                    .map_err(err)?
            };
            anno.label(format!("{name} (dashed: ±2s)"))
                .legend(move |(x, y)| {
                    if is_up {
                        Circle::new((x + 10, y), 3, style).into_dyn()
                    } else {
                        TriangleMarker::new((x + 10, y), 4, style).into_dyn()
                    }
                });
        }
        legend(&mut chart, corner)
    }));
    Some(figure(id, title, desc, svg))
}
