//! pareto.png: error against wall time (both logarithmic), one panel per error measure, every point
//! marked by its time policy (colour), its dimension (disc 3D, square 2D) and labelled with D in mm;
//! the Pareto front of each dimension joined by a line; points stopped early drawn as crosses in a
//! band above the data at the wall time they ran. A sweep with peers gets their strip below
//! (`peers_plot`).

use super::pareto::{fronts, ErrorMeasure, MEASURES};
use super::peers::Peers;
use super::run::Row;
use crate::plot::style::{
    draw_legend, init_fonts, legend_corner, tick_text, titled, with_png, Area, DrawResult,
    AXIS_LABEL_SIZE, BAND, EXPERIMENT, FONT, GATE, MARGIN, MARGIN_RIGHT, PANEL_TITLE_SIZE,
    REFERENCE, SIM_FILTERED, TICK_SIZE, TITLE_SIZE, X_LABEL_AREA, Y_LABEL_AREA,
};
use crate::plot::PlotError;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::Path;

pub(super) const LABEL_SIZE: f64 = 14.0;
const FRONT: RGBColor = RGBColor(70, 70, 70);
const FAILED_BAND: RGBColor = RGBColor(246, 238, 238);

/// Colours of the time policies, fixed steps first (dark), then Courant numbers in increasing order.
fn policy_colours(rows: &[Row]) -> Vec<(String, RGBColor)> {
    let mut fixed: Vec<f64> = rows.iter().filter_map(|r| r.dt_s).collect();
    let mut courant: Vec<f64> = rows.iter().filter_map(|r| r.courant).collect();
    for v in [&mut fixed, &mut courant] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    let dark = [EXPERIMENT[0], GATE, RGBColor(90, 60, 30)];
    let bright = [
        SIM_FILTERED,
        EXPERIMENT[2],
        BAND,
        EXPERIMENT[3],
        REFERENCE,
        RGBColor(0, 170, 190),
        RGBColor(170, 140, 0),
    ];
    let mut out: Vec<(String, RGBColor)> = fixed
        .iter()
        .enumerate()
        .map(|(k, dt)| {
            let paper = if (*dt - 1e-4).abs() < 1e-12 {
                " (paper)"
            } else {
                ""
            };
            (format!("dt = {dt:e} s{paper}"), dark[k % dark.len()])
        })
        .collect();
    out.extend(
        courant
            .iter()
            .enumerate()
            .map(|(k, c)| (format!("C = {c}"), bright[k % bright.len()])),
    );
    out
}

fn colour_of(colours: &[(String, RGBColor)], r: &Row) -> RGBColor {
    let label = r.policy_text();
    colours
        .iter()
        .find(|(l, _)| l.starts_with(&label))
        .map(|c| c.1)
        .unwrap_or(BLACK)
}

/// The whole decades around `lo..hi` (both > 0), widened by a hair so that the axis keeps its end
/// ticks under rounding.
pub(super) fn decades(lo: f64, hi: f64) -> (f64, f64) {
    let a = 10f64.powi(lo.log10().floor() as i32);
    let mut b = 10f64.powi(hi.log10().ceil() as i32);
    if b <= a * 1.000001 {
        b = 10.0 * a;
    }
    (a * (1.0 - 1e-6), b * (1.0 + 1e-6))
}

/// Tick text on a log axis spanning `span` decades: the decades, and 2 and 5 times them on short
/// axes ("" elsewhere: the grid has a line at every multiple).
fn log_tick(v: f64, span: f64) -> String {
    if v.is_nan() || v <= 0.0 {
        return String::new();
    }
    let m = v / 10f64.powi((v.log10() + 1e-9).floor() as i32);
    let shown = (m - 1.0).abs() < 1e-6
        || (span <= 2.5 && ((m - 2.0).abs() < 1e-6 || (m - 5.0).abs() < 1e-6));
    if shown {
        tick_text(v, v)
    } else {
        String::new()
    }
}

/// Offsets (pixels, from each marker to the top left of its label) for the labels `texts` of markers
/// at `markers` (pixels): the first of a few places beside the marker where the label covers no
/// marker (nor its ring) and no label placed before; `None` where none is free, or where the same text
/// sits at the same place already (coinciding points are labelled once).
pub(crate) fn place_labels(markers: &[(i32, i32)], texts: &[String]) -> Vec<Option<(i32, i32)>> {
    const H: i32 = 15;
    const RING: i32 = 12;
    let width = |t: &str| 9 * t.chars().count() as i32;
    let mut boxes: Vec<(i32, i32, i32, i32)> = Vec::new();
    let mut out = Vec::new();
    for (k, (&(x, y), text)) in markers.iter().zip(texts).enumerate() {
        let twin = (0..k).any(|j| {
            texts[j] == *text && (markers[j].0 - x).abs() < 8 && (markers[j].1 - y).abs() < 8
        });
        if twin {
            out.push(None);
            continue;
        }
        let w = width(text);
        let free = |b: (i32, i32, i32, i32)| {
            let overlaps =
                |c: &(i32, i32, i32, i32)| b.0 < c.2 && c.0 < b.2 && b.1 < c.3 && c.1 < b.3;
            !boxes.iter().any(overlaps)
                && !markers
                    .iter()
                    .any(|&(mx, my)| overlaps(&(mx - RING, my - RING, mx + RING, my + RING)))
        };
        let offsets = [
            (RING, -RING - H + 4),
            (RING, RING - 4),
            (-RING - w, -RING - H + 4),
            (-RING - w, RING - 4),
            (RING + 2, -H / 2),
            (-RING - w - 2, -H / 2),
            (-w / 2, -RING - H - 2),
            (-w / 2, RING + 2),
        ];
        let chosen = offsets
            .into_iter()
            .find(|&(dx, dy)| free((x + dx, y + dy, x + dx + w, y + dy + H)));
        if let Some((dx, dy)) = chosen {
            boxes.push((x + dx, y + dy, x + dx + w, y + dy + H));
        }
        out.push(chosen);
    }
    out
}

/// Height of the strip of the peers panels below the sweep's, pixels.
const PEERS_HEIGHT: u32 = 820;

/// Draws pareto.png of `rows` at `path`; with `peers`, their panels in a strip below the sweep's.
pub fn draw_pareto(
    path: &Path,
    title: &str,
    rows: &[Row],
    peers: Option<&Peers>,
) -> Result<(), PlotError> {
    init_fonts();
    let measures: Vec<(usize, &ErrorMeasure)> = MEASURES
        .iter()
        .enumerate()
        .filter(|(_, m)| rows.iter().any(|r| r.benchmark == m.benchmark))
        .collect();
    let (layout, mut size) = match measures.len() {
        0 | 1 => ((1, 1), (1200, 850)),
        2 => ((1, 2), (1800, 850)),
        _ => ((2, 2), (1800, 1400)),
    };
    let sweep_height = size.1;
    if peers.is_some() {
        // Two panels side by side need the width of two.
        size = (size.0.max(1800), size.1 + PEERS_HEIGHT);
    }
    with_png(path, size, |root| {
        let sweep_area = match peers {
            Some(p) => {
                let (upper, lower) = root.split_vertically(sweep_height);
                super::peers_plot::draw_peers(&lower, p)?;
                upper
            }
            None => root.clone(),
        };
        draw_sweep(&sweep_area, title, rows, &measures, layout)
    })
}

/// The sweep's panels: one per error measure of its benchmarks.
fn draw_sweep(
    root: &Area,
    title: &str,
    rows: &[Row],
    measures: &[(usize, &ErrorMeasure)],
    layout: (usize, usize),
) -> DrawResult {
    let colours = policy_colours(rows);
    let all_fronts = fronts(rows);
    let body = titled(root, title, TITLE_SIZE)?;
    if measures.is_empty() {
        let style = (FONT, AXIS_LABEL_SIZE).into_text_style(&body);
        body.draw_text("no points to draw", &style, (40, 40))?;
    }
    for (area, (m, measure)) in body.split_evenly(layout).iter().zip(measures) {
        let fr: Vec<(u8, &Vec<usize>)> = all_fronts
            .iter()
            .filter(|f| f.0 == *m)
            .map(|f| (f.1, &f.2))
            .collect();
        draw_measure(area, measure, rows, &fr, &colours)?;
    }
    Ok(())
}

/// A marker of a point: a disc (3D) or a square (2D) in pixel offsets around its position.
fn marker<DB: DrawingBackend>(dim: u8, style: ShapeStyle) -> DynElement<'static, DB, (i32, i32)> {
    if dim == 3 {
        Circle::new((0, 0), 6, style).into_dyn()
    } else {
        Rectangle::new([(-5, -5), (5, 5)], style).into_dyn()
    }
}

/// A chart on logarithmic axes, wall time against error.
pub(super) type LogChart<'a> =
    ChartContext<'a, BitMapBackend<'a>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// The runs of one error measure: those that gave a value, and those stopped early (no value).
struct MeasurePoints {
    /// Every run of the measure's benchmark that ran (row indices).
    ours: Vec<usize>,
    /// (row, error) of the runs with a value.
    good: Vec<(usize, f64)>,
    /// The runs without a value: stopped early.
    failed: Vec<usize>,
}

impl MeasurePoints {
    fn of(m: &ErrorMeasure, rows: &[Row]) -> MeasurePoints {
        let ours: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].benchmark == m.benchmark && rows[i].wall_time_s > 0.0)
            .collect();
        let good: Vec<(usize, f64)> = ours
            .iter()
            .filter_map(|&i| m.of(&rows[i]).map(|v| (i, v)))
            .collect();
        let failed: Vec<usize> = ours
            .iter()
            .copied()
            .filter(|i| !good.iter().any(|g| g.0 == *i))
            .collect();
        MeasurePoints { ours, good, failed }
    }
}

/// The panel's axes: whole decades around the data, and above them the band of the runs stopped early.
pub(super) struct LogAxes {
    pub x: (f64, f64),
    /// The lowest decade, the top of the data's decades, the top of the axis.
    pub y0: f64,
    pub y_data: f64,
    pub y1: f64,
    /// Where the runs stopped early are drawn (NaN when there are none).
    pub y_failed: f64,
}

impl LogAxes {
    fn of(points: &MeasurePoints, rows: &[Row]) -> LogAxes {
        let walls = points.ours.iter().map(|&i| rows[i].wall_time_s);
        let (w0, w1) = walls.fold((f64::MAX, 0.0f64), |(a, b), w| (a.min(w), b.max(w)));
        let positive: Vec<f64> = points
            .good
            .iter()
            .map(|g| g.1)
            .filter(|v| *v > 0.0)
            .collect();
        let (e0, e1) = positive
            .iter()
            .fold((f64::MAX, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        let (y0, y_data) = if positive.is_empty() {
            (0.01, 1.0)
        } else {
            decades(e0, e1)
        };
        // The band of the points stopped early sits above the data.
        let (y1, y_failed) = if points.failed.is_empty() {
            (y_data, f64::NAN)
        } else {
            (5.0 * y_data, y_data * 5f64.sqrt())
        };
        LogAxes {
            x: decades(w0, w1),
            y0,
            y_data,
            y1,
            y_failed,
        }
    }
}

/// Log axes: the legend placement counts points in the axes' own (logarithmic) units.
pub(super) fn lg((x, y): (f64, f64)) -> (f64, f64) {
    (x.log10(), y.log10())
}

/// One panel of pareto.png: the error measure `m` of every run against its wall time.
fn draw_measure(
    area: &Area,
    m: &ErrorMeasure,
    rows: &[Row],
    fronts: &[(u8, &Vec<usize>)],
    colours: &[(String, RGBColor)],
) -> DrawResult {
    let area = titled(area, m.title, PANEL_TITLE_SIZE)?;
    let points = MeasurePoints::of(m, rows);
    if points.ours.is_empty() {
        return note_empty(&area, "no point ran");
    }
    let axes = LogAxes::of(&points, rows);
    let (x0, x1) = axes.x;
    let mut chart = log_chart(&area, &axes, "wall time of the run (s)", m.axis)?;
    // What was drawn where, for the legend's placement.
    let mut drawn: Vec<Vec<(f64, f64)>> = Vec::new();
    if !points.failed.is_empty() {
        draw_failed_band(&mut chart, &axes, &mut drawn)?;
    }
    draw_fronts(&mut chart, m, rows, fronts, axes.y0, &mut drawn)?;
    draw_runs(&mut chart, &points, rows, colours, &axes, &mut drawn)?;
    let entries = draw_legend_entries(&mut chart, &points, rows, colours)?;
    let refs: Vec<&[(f64, f64)]> = drawn.iter().map(|v| v.as_slice()).collect();
    let (lx, ly) = ((x0.log10(), x1.log10()), (axes.y0.log10(), axes.y1.log10()));
    draw_legend(&mut chart, legend_corner(&refs, lx, ly, entries))
}

/// A panel with nothing to draw says so in one line.
pub(super) fn note_empty(area: &Area, text: &str) -> DrawResult {
    let style = (FONT, AXIS_LABEL_SIZE).into_text_style(area);
    area.draw_text(text, &style, (40, 40))?;
    Ok(())
}

/// A chart of wall time against error on `axes`, both logarithmic, with its grid and ticks.
pub(super) fn log_chart<'a>(
    area: &Area<'a>,
    axes: &LogAxes,
    x_desc: &str,
    y_desc: &str,
) -> Result<LogChart<'a>, Box<dyn std::error::Error>> {
    let (x0, x1) = axes.x;
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d((x0..x1).log_scale(), (axes.y0..axes.y1).log_scale())?;
    draw_log_mesh(&mut chart, x_desc, y_desc, axes)?;
    Ok(chart)
}

/// The log axes' grid and ticks, with no tick labels in the band above the data.
fn draw_log_mesh(chart: &mut LogChart, x_desc: &str, y_desc: &str, axes: &LogAxes) -> DrawResult {
    let (x0, x1) = axes.x;
    let y_span = (axes.y_data / axes.y0).log10();
    let x_span = (x1 / x0).log10();
    let y_fmt = |v: &f64| {
        if *v > axes.y_data * 1.0001 {
            String::new()
        } else {
            log_tick(*v, y_span)
        }
    };
    let x_fmt = |v: &f64| log_tick(*v, x_span);
    chart
        .configure_mesh()
        // Many key points: a grid line at every multiple of a decade, labelled by `log_tick`.
        .x_labels(60)
        .y_labels(60)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style((FONT, AXIS_LABEL_SIZE))
        .label_style((FONT, TICK_SIZE))
        .max_light_lines(0)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .draw()?;
    Ok(())
}

/// The band above the data where the runs stopped early are drawn, with its caption.
fn draw_failed_band(
    chart: &mut LogChart,
    axes: &LogAxes,
    drawn: &mut Vec<Vec<(f64, f64)>>,
) -> DrawResult {
    let (x0, x1) = axes.x;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(x0, axes.y_data), (x1, axes.y1)],
        FAILED_BAND.filled(),
    )))?;
    chart.draw_series(std::iter::once(
        EmptyElement::at((x0, axes.y1))
            + Text::new(
                "stopped early (unstable or solver failed)",
                (8, 6),
                (FONT, LABEL_SIZE).into_font().color(&REFERENCE),
            ),
    ))?;
    drawn.push(vec![lg((x0, axes.y1)), lg((x0 * 4.0, axes.y1))]);
    Ok(())
}

/// The Pareto front of each dimension: its points ringed and joined (solid in 3D, dashed in 2D).
fn draw_fronts(
    chart: &mut LogChart,
    m: &ErrorMeasure,
    rows: &[Row],
    fronts: &[(u8, &Vec<usize>)],
    y0: f64,
    drawn: &mut Vec<Vec<(f64, f64)>>,
) -> DrawResult {
    for (dim, front) in fronts {
        let pts: Vec<(f64, f64)> = front
            .iter()
            .filter_map(|&i| m.of(&rows[i]).map(|v| (rows[i].wall_time_s, v.max(y0))))
            .collect();
        let style = FRONT.stroke_width(2);
        chart.draw_series(
            pts.iter()
                .map(|&q| EmptyElement::at(q) + Circle::new((0, 0), 11, style)),
        )?;
        if pts.is_empty() {
            continue;
        }
        drawn.push(pts.iter().copied().map(lg).collect());
        let solid = *dim == 3;
        if pts.len() >= 2 {
            if solid {
                chart.draw_series(std::iter::once(PathElement::new(pts, style)))?;
            } else {
                chart.draw_series(std::iter::once(DashedPathElement::new(pts, 8, 5, style)))?;
            }
        }
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(format!("Pareto front, {dim}D (ringed, joined)"))
            .legend(move |(x, y)| {
                let line: DynElement<_, (i32, i32)> = if solid {
                    PathElement::new(vec![(0, 0), (24, 0)], style).into_dyn()
                } else {
                    DashedPathElement::new(vec![(0, 0), (24, 0)], 6, 4, style).into_dyn()
                };
                EmptyElement::at((x, y)) + line + Circle::new((12, 0), 8, style)
            });
    }
    Ok(())
}

/// Every run as a marker of its policy's colour (a cross in the band when stopped early), labelled with
/// its D where the label covers no marker and no other label.
fn draw_runs(
    chart: &mut LogChart,
    points: &MeasurePoints,
    rows: &[Row],
    colours: &[(String, RGBColor)],
    axes: &LogAxes,
    drawn: &mut Vec<Vec<(f64, f64)>>,
) -> DrawResult {
    let mut marked = Vec::new();
    for &(i, v) in &points.good {
        marked.push((i, v.max(axes.y0), false));
    }
    for &i in &points.failed {
        marked.push((i, axes.y_failed, true));
    }
    let mut pixels = Vec::new();
    let mut texts = Vec::new();
    for &(i, y, is_failed) in &marked {
        let r = &rows[i];
        let c = colour_of(colours, r);
        let at = (r.wall_time_s, y);
        drawn.push(vec![lg(at)]);
        pixels.push(chart.backend_coord(&at));
        texts.push(super::sweep::spacing_mm(r.spacing_m));
        if is_failed {
            chart.draw_series(std::iter::once(
                EmptyElement::at(at) + Cross::new((0, 0), 7, c.stroke_width(3)),
            ))?;
        } else {
            chart.draw_series(std::iter::once(
                EmptyElement::at(at) + marker(r.dimension, c.filled()),
            ))?;
        }
    }
    for (k, off) in place_labels(&pixels, &texts).into_iter().enumerate() {
        let Some(off) = off else { continue };
        let (i, y, _) = marked[k];
        let c = colour_of(colours, &rows[i]);
        chart.draw_series(std::iter::once(
            EmptyElement::at((rows[i].wall_time_s, y))
                + Text::new(
                    texts[k].clone(),
                    off,
                    (FONT, LABEL_SIZE).into_font().color(&c),
                ),
        ))?;
    }
    Ok(())
}

/// The legend's entries: the time policies of this panel, the dimensions' markers, the failed marker.
/// Returns the number of lines the legend may need (for its placement).
fn draw_legend_entries(
    chart: &mut LogChart,
    points: &MeasurePoints,
    rows: &[Row],
    colours: &[(String, RGBColor)],
) -> Result<usize, Box<dyn std::error::Error>> {
    let ours = &points.ours;
    let present = |label: &str| {
        ours.iter()
            .any(|&i| label.starts_with(&rows[i].policy_text()))
    };
    for (label, c) in colours.iter().filter(|(l, _)| present(l)) {
        let c = *c;
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + 12, y), 6, c.filled()));
    }
    for dim in [3u8, 2] {
        if ours.iter().any(|&i| rows[i].dimension == dim) {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(format!(
                    "{dim}D ({}), labelled D (mm)",
                    if dim == 3 { "disc" } else { "square" }
                ))
                .legend(move |(x, y)| EmptyElement::at((x + 12, y)) + marker(dim, GATE.filled()));
        }
    }
    if !points.failed.is_empty() {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("stopped early: at its wall time")
            .legend(|(x, y)| {
                EmptyElement::at((x + 12, y)) + Cross::new((0, 0), 7, GATE.stroke_width(3))
            });
    }
    Ok(colours.iter().filter(|(l, _)| present(l)).count() + 4)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_avoid_markers_and_each_other() {
        let t = |s: &str| s.to_string();
        // Two markers close together: both labelled, the boxes apart and off both markers.
        let markers = [(100, 100), (110, 90), (400, 300), (401, 301)];
        let texts = [t("20"), t("38.1"), t("10"), t("10")];
        let offs = place_labels(&markers, &texts);
        assert!(offs[0].is_some() && offs[1].is_some());
        assert_eq!(offs[3], None, "a coinciding twin is labelled once");
        let boxes: Vec<(i32, i32, i32, i32)> = (0..2)
            .map(|k| {
                let (dx, dy) = offs[k].unwrap();
                let w = 9 * texts[k].len() as i32;
                let (x, y) = markers[k];
                (x + dx, y + dy, x + dx + w, y + dy + 15)
            })
            .collect();
        let apart = |a: &(i32, i32, i32, i32), b: &(i32, i32, i32, i32)| {
            a.2 <= b.0 || b.2 <= a.0 || a.3 <= b.1 || b.3 <= a.1
        };
        assert!(apart(&boxes[0], &boxes[1]));
        for b in &boxes {
            for &(x, y) in &markers[..2] {
                assert!(
                    apart(b, &(x - 12, y - 12, x + 12, y + 12)),
                    "{b:?} covers ({x}, {y})"
                );
            }
        }
    }
}
