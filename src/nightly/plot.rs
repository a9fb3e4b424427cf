//! The page's figures, drawn with plotters' SVG backend into strings: per run (a) the
//! output displacement against the input with the least-squares line (the paper's
//! Figs. 7a/8a) and (b) the positioning errors in x, y, z against the input (Figs.
//! 7b/8b); per trend metric an individuals control chart; per bidirectional run the
//! ISO 230-2 figure ([`iso230`], in `plot/iso.rs`).
//!
//! Each SVG gets `role="img"`, a `<title>` and a `<desc>` (a sentence with the
//! figure's numbers) referenced by `aria-labelledby`. Series differ by marker shape as
//! well as colour (Okabe–Ito palette), so the figures read in grey and for people
//! with a colour-vision deficiency. A figure that cannot be drawn (no data) is an
//! `Err` ([`FigureError`]) with the reason, which the page prints instead; nothing
//! here panics.

mod iso;
pub use iso::iso230;

use super::mdhtml::esc;
use super::trend::Series;
use crate::analysis::residuals;
use crate::model::Role;
use crate::report::{num, RunReport};
use chrono::{Days, NaiveDate};
use plotters::chart::MeshStyle;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;

/// Width and height of every figure, px (two fit side by side on a wide page).
pub const SIZE: (u32, u32) = (560, 380);

/// Okabe–Ito blue.
const BLUE_: RGBColor = RGBColor(0, 114, 178);
/// Okabe–Ito orange.
const ORANGE: RGBColor = RGBColor(230, 159, 0);
/// Okabe–Ito bluish green.
const GREEN_: RGBColor = RGBColor(0, 158, 115);
/// Okabe–Ito vermillion.
const VERMILLION: RGBColor = RGBColor(213, 94, 0);
/// Grey of the centre line and the grid.
const GREY: RGBColor = RGBColor(90, 90, 90);
/// Light grid lines.
const LIGHT: RGBColor = RGBColor(232, 232, 232);

/// The font of every text (the page's CSS does not reach into the figures' text
/// metrics: plotters estimates the layout without font files).
const FONT: &str = "sans-serif";

/// A figure: its SVG (or why there is none) and its text alternatives.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The id of the `<svg>` (its title and desc are `{id}-title`, `{id}-desc`).
    pub id: String,
    /// The short title (the SVG's `<title>`).
    pub title: String,
    /// What it shows, with its numbers (the SVG's `<desc>`).
    pub desc: String,
    /// The SVG document, or why it could not be drawn.
    pub svg: Result<String, FigureError>,
}

/// Why a figure has no SVG; the page prints it where the figure would be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FigureError {
    /// Nothing to draw (no finite value); the sentence is also the figure's `<desc>`.
    #[error("{0}")]
    NoData(String),
    /// plotters failed to draw it. Its error is kept as text: plotters' error types
    /// are generic over the backend and neither `Clone` nor `PartialEq`, as a
    /// [`Figure`] is.
    #[error("the figure could not be drawn: {0}")]
    Drawing(String),
}

fn err<E: std::fmt::Display>(e: E) -> FigureError {
    FigureError::Drawing(e.to_string())
}

/// `(lo, hi)` of the finite values, widened by 8 % of the span on each side (by a
/// small absolute amount when all are equal), `None` without values.
fn padded(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        span * 0.08
    } else {
        (lo.abs() * 0.05).max(1e-3)
    };
    Some((lo - pad, hi + pad))
}

/// Decimals for tick labels of a range: enough to tell ticks a tenth of it apart.
fn tick_digits(lo: f64, hi: f64) -> usize {
    let step = (hi - lo) / 10.0;
    if !(step.is_finite() && step > 0.0) {
        return 2;
    }
    (-step.log10()).ceil().clamp(0.0, 6.0) as usize
}

/// The corner of the plot with the fewest points, for the legend (a box of about
/// half the width and a third of the height), preferring the upper left on ties.
fn legend_corner(
    pts: impl IntoIterator<Item = (f64, f64)>,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> SeriesLabelPosition {
    use SeriesLabelPosition::{LowerLeft, LowerRight, UpperLeft, UpperRight};
    let mut counts = [0usize; 4];
    for (x, y) in pts {
        let nx = (x - x0) / (x1 - x0);
        let ny = (y - y0) / (y1 - y0);
        if !(nx.is_finite() && ny.is_finite()) {
            continue;
        }
        let (left, right, top, bottom) = (nx < 0.55, nx > 0.45, ny > 0.62, ny < 0.38);
        for (k, inside) in [left && top, right && top, right && bottom, left && bottom]
            .into_iter()
            .enumerate()
        {
            counts[k] += usize::from(inside);
        }
    }
    let best = (0..4).min_by_key(|&k| (counts[k], k)).unwrap_or(0);
    [UpperLeft, UpperRight, LowerRight, LowerLeft][best].clone()
}

/// Adds `role="img"`, `aria-labelledby`, `<title>` and `<desc>` to plotters' SVG.
fn accessible(svg: &str, id: &str, title: &str, desc: &str) -> String {
    let head = format!("<svg id=\"{id}\" role=\"img\" aria-labelledby=\"{id}-title {id}-desc\" ");
    let body = svg.strip_prefix("<svg ").unwrap_or(svg);
    let mut out = String::with_capacity(svg.len() + 256);
    out.push_str(&head);
    match body.find('>') {
        Some(i) => {
            out.push_str(&body[..=i]);
            out.push_str(&format!(
                "\n<title id=\"{id}-title\">{}</title>\n<desc id=\"{id}-desc\">{}</desc>",
                esc(title),
                esc(desc)
            ));
            out.push_str(&body[i + 1..]);
        }
        None => out.push_str(body),
    }
    out
}

/// Draws a chart of `(x, y)` series into an SVG string.
type Draw<'a> = dyn FnOnce(&DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<(), FigureError>
    + 'a;

fn svg_of(draw: Box<Draw<'_>>) -> Result<String, FigureError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
    }
    Ok(buf)
}

/// The legend box in the house style, in the corner the data leave free.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    corner: SeriesLabelPosition,
) -> Result<(), FigureError> {
    chart
        .configure_series_labels()
        .position(corner)
        .background_style(WHITE.mix(0.9))
        .border_style(GREY)
        .label_font((FONT, 14))
        .draw()
        .map_err(err)
}

/// A chart of µm against µm with the house style: caption, margins, labelled mesh.
fn xy_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    x: (f64, f64),
    y: (f64, f64),
    x_desc: &str,
    y_desc: &str,
) -> Result<
    ChartContext<
        'a,
        SVGBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    FigureError,
> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FONT, 19))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(err)?;
    let (dx, dy) = (tick_digits(x.0, x.1), tick_digits(y.0, y.1));
    let fx = move |v: &f64| num(Some(*v), dx);
    let fy = move |v: &f64| num(Some(*v), dy);
    draw_mesh(
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_labels(8)
            .y_labels(8)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy),
    )?;
    Ok(chart)
}

/// Draws a chart's mesh in the page's style: light grid lines, the label and
/// axis-title fonts.
fn draw_mesh<X, Y, XT, YT>(
    mesh: &mut MeshStyle<'_, '_, X, Y, SVGBackend<'_>>,
) -> Result<(), FigureError>
where
    X: Ranged<ValueType = XT> + ValueFormatter<XT>,
    Y: Ranged<ValueType = YT> + ValueFormatter<YT>,
{
    mesh.light_line_style(LIGHT)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(err)
}

fn figure(id: &str, title: String, desc: String, svg: Result<String, FigureError>) -> Figure {
    let svg = svg.map(|s| accessible(&s, id, &title, &desc));
    Figure {
        id: id.to_string(),
        title,
        desc,
        svg,
    }
}

/// (a): the axis-under-test output against the input, with the least-squares line.
pub fn displacement(run: &RunReport, id: &str) -> Figure {
    let axis = run.axis;
    let out = axis.role();
    let title = format!("{}: {axis} output against input", run.recording);
    let pts: Vec<(f64, f64)> = run
        .points
        .iter()
        .filter_map(|p| Some((p.input_um, p.get(out)?)))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let r = &run.stats.ratio;
    let line_text = match (r.slope, r.intercept_um) {
        (Some(b), Some(a)) => format!(
            "least squares: slope {}, intercept {} µm",
            num(Some(b), 5),
            num(Some(a), 3)
        ),
        _ => "no least-squares line (see the warnings)".to_string(),
    };
    let (Some((x0, x1)), Some((y0, y1))) = (
        padded(pts.iter().map(|p| p.0)),
        padded(pts.iter().map(|p| p.1)),
    ) else {
        let why = format!("no point has both an input and a finite {axis} output");
        return figure(id, title, why.clone(), Err(FigureError::NoData(why)));
    };
    let (xmin, xmax) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let (ymin, ymax) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let desc = format!(
        "Scatter plot of {} points: {axis} output from {} to {} µm against input from {} to {} µm; {line_text}.",
        pts.len(),
        num(Some(ymin), 2),
        num(Some(ymax), 2),
        num(Some(xmin), 2),
        num(Some(xmax), 2),
    );
    let line: Vec<(f64, f64)> = match (r.slope, r.intercept_um) {
        (Some(b), Some(a)) => vec![(xmin, a + b * xmin), (xmax, a + b * xmax)],
        _ => Vec::new(),
    };
    let corner = legend_corner(
        pts.iter().copied().chain(line.iter().copied()),
        (x0, x1),
        (y0, y1),
    );
    let caption = format!("{} ({axis} run)", run.recording);
    let x_desc = "input displacement (µm)".to_string();
    let y_desc = format!("output displacement {axis} (µm)");
    let svg = svg_of(Box::new(move |root| {
        let mut chart = xy_chart(root, &caption, (x0, x1), (y0, y1), &x_desc, &y_desc)?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, BLUE_.filled())))
            .map_err(err)?
            .label("measured points")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, BLUE_.filled()));
        if !line.is_empty() {
            chart
                .draw_series(LineSeries::new(line, ORANGE.stroke_width(2)))
                .map_err(err)?
                .label(line_text)
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], ORANGE.stroke_width(2))
                });
        }
        legend(&mut chart, corner)
    }));
    figure(id, title, desc, svg)
}

/// One axis of the error figure: role, colour, name, `(input, residual)` points.
type ErrorSeries = (Role, RGBColor, &'static str, Vec<(f64, f64)>);

/// (b): the residuals of x, y and z against the input.
pub fn errors(run: &RunReport, id: &str) -> Figure {
    let title = format!("{}: positioning errors against input", run.recording);
    let inputs: Vec<f64> = run.points.iter().map(|p| p.input_um).collect();
    let styles = [
        (Role::X, BLUE_, "x"),
        (Role::Y, ORANGE, "y"),
        (Role::Z, GREEN_, "z"),
    ];
    let series: Vec<ErrorSeries> = styles
        .iter()
        .filter_map(|&(role, colour, name)| {
            let e = residuals(&run.points, role)?;
            let pts: Vec<(f64, f64)> = inputs
                .iter()
                .copied()
                .zip(e)
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            (!pts.is_empty()).then_some((role, colour, name, pts))
        })
        .collect();
    let all = || series.iter().flat_map(|s| s.3.iter());
    let (Some((x0, x1)), Some((y0, y1))) = (
        padded(all().map(|p| p.0)),
        padded(all().map(|p| p.1).chain([0.0])),
    ) else {
        let why = "no axis has residuals (no least-squares line; see the warnings)".to_string();
        return figure(id, title, why.clone(), Err(FigureError::NoData(why)));
    };
    let parts: Vec<String> = series
        .iter()
        .map(|(_, _, name, pts)| {
            let (lo, hi) = pts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            format!(
                "{name} from {} to {} µm",
                num(Some(lo), 2),
                num(Some(hi), 2)
            )
        })
        .collect();
    let desc = format!(
        "Positioning errors (residuals from each axis's least-squares line on the input) of {} points against input from {} to {} µm: {}.",
        run.points.len(),
        num(inputs.iter().copied().reduce(f64::min), 2),
        num(inputs.iter().copied().reduce(f64::max), 2),
        parts.join("; ")
    );
    let corner = legend_corner(all().copied(), (x0, x1), (y0, y1));
    let caption = format!("{} ({} run): errors", run.recording, run.axis);
    let svg = svg_of(Box::new(move |root| {
        let mut chart = xy_chart(
            root,
            &caption,
            (x0, x1),
            (y0, y1),
            "input displacement (µm)",
            "positioning error (µm)",
        )?;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, 0.0), (x1, 0.0)],
                5,
                4,
                GREY.stroke_width(1),
            ))
            .map_err(err)?;
        for (role, colour, name, pts) in series {
            chart
                .draw_series(LineSeries::new(
                    pts.clone(),
                    colour.mix(0.45).stroke_width(1),
                ))
                .map_err(err)?;
            let style = colour.filled();
            let anno = match role {
                Role::X => chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, style)))
                    .map_err(err)?,
                Role::Y => chart
                    .draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 4, style)))
                    .map_err(err)?,
                _ => chart
                    .draw_series(
                        pts.iter()
                            .map(|&p| Cross::new(p, 4, colour.stroke_width(2))),
                    )
                    .map_err(err)?,
            };
            anno.label(format!("{name} error")).legend(move |(x, y)| {
                let c = (x + 10, y);
                match role {
                    Role::X => Circle::new(c, 3, style).into_dyn(),
                    Role::Y => TriangleMarker::new(c, 4, style).into_dyn(),
                    _ => Cross::new(c, 4, colour.stroke_width(2)).into_dyn(),
                }
            });
        }
        legend(&mut chart, corner)
    }));
    figure(id, title, desc, svg)
}

/// A trend metric's individuals chart over the nights `first ..= last`: the nightly
/// values, the centre line and the ±3σ limits, out-of-control values marked.
pub fn control_chart(s: &Series, first: NaiveDate, last: NaiveDate, id: &str) -> Figure {
    let title = format!("{}: individuals control chart", s.title);
    let days = (last - first).num_days().max(0) as i32 + 1;
    let pts: Vec<(i32, f64, bool)> = s
        .points
        .iter()
        .map(|p| {
            (
                (p.night - first).num_days() as i32,
                p.value,
                p.signal.is_some(),
            )
        })
        .filter(|p| (0..days).contains(&p.0) && p.1.is_finite())
        .collect();
    let d = s.metric.digits();
    let limits_text = match &s.limits {
        Some(l) => format!(
            "centre line {} {u}, control limits {} to {} {u} (sigma {} from the mean moving range of {} baseline nights)",
            num(Some(l.centre), d),
            num(Some(l.lcl), d),
            num(Some(l.ucl), d),
            num(Some(l.sigma), d),
            l.baseline_points,
            u = s.unit
        ),
        None => s.no_limits.clone().unwrap_or_default(),
    };
    let ooc: Vec<String> = s
        .points
        .iter()
        .filter(|p| p.signal.is_some())
        .map(|p| format!("{} ({})", p.night, num(Some(p.value), d)))
        .collect();
    let desc = format!(
        "{} night(s) with a value between {first} and {last}{}; {limits_text}; {}.",
        pts.len(),
        s.points
            .last()
            .map(|p| format!(
                ", the latest {} {} on {}",
                num(Some(p.value), d),
                s.unit,
                p.night
            ))
            .unwrap_or_default(),
        if ooc.is_empty() {
            "no value out of control".to_string()
        } else {
            format!("out of control: {}", ooc.join(", "))
        }
    );
    let mut ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
    if let Some(l) = &s.limits {
        ys.extend([l.lcl, l.ucl, l.centre]);
    }
    let Some((y0, y1)) = padded(ys) else {
        let why = format!("no night between {first} and {last} has a value");
        return figure(id, title, why.clone(), Err(FigureError::NoData(why)));
    };
    let dy = tick_digits(y0, y1);
    let corner = legend_corner(
        pts.iter().map(|p| (f64::from(p.0), p.1)),
        (-1.0, f64::from(days)),
        (y0, y1),
    );
    let limits = s.limits;
    let caption = s.title.to_string();
    let y_desc = s.metric.axis_label().to_string();
    let svg = svg_of(Box::new(move |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(&caption, (FONT, 18))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(84)
            .build_cartesian_2d(-1..days, y0..y1)
            .map_err(err)?;
        let fx = move |v: &i32| {
            u64::try_from(*v)
                .ok()
                .filter(|&v| v < days as u64)
                .and_then(|v| first.checked_add_days(Days::new(v)))
                .map(|d| d.format("%m-%d").to_string())
                .unwrap_or_default()
        };
        let fy = move |v: &f64| num(Some(*v), dy);
        draw_mesh(
            chart
                .configure_mesh()
                .x_desc("night (local date, month-day)")
                .y_desc(y_desc)
                .x_labels(10)
                .y_labels(8)
                .x_label_formatter(&fx)
                .y_label_formatter(&fy),
        )?;
        if let Some(l) = limits {
            chart
                .draw_series(LineSeries::new(
                    vec![(-1, l.centre), (days, l.centre)],
                    GREY.stroke_width(2),
                ))
                .map_err(err)?
                .label("centre line (baseline mean)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY.stroke_width(2)));
            for (v, label) in [(l.ucl, "UCL / LCL (±3 sigma)"), (l.lcl, "")] {
                let a = chart
                    .draw_series(DashedLineSeries::new(
                        vec![(-1, v), (days, v)],
                        6,
                        4,
                        VERMILLION.stroke_width(2),
                    ))
                    .map_err(err)?;
                if !label.is_empty() {
                    a.label(label).legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], VERMILLION.stroke_width(2))
                    });
                }
            }
        }
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                BLUE_.stroke_width(1),
            ))
            .map_err(err)?;
        chart
            .draw_series(
                pts.iter()
                    .filter(|p| !p.2)
                    .map(|p| Circle::new((p.0, p.1), 4, BLUE_.filled())),
            )
            .map_err(err)?
            .label("nightly value")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLUE_.filled()));
        if pts.iter().any(|p| p.2) {
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.2)
                        .map(|p| TriangleMarker::new((p.0, p.1), 7, VERMILLION.filled())),
                )
                .map_err(err)?
                .label("out of control")
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, VERMILLION.filled()));
        }
        legend(&mut chart, corner)
    }));
    figure(id, title, desc, svg)
}

#[cfg(test)]
mod tests;
