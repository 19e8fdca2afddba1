//! The peers strip of pareto.png: fvp against PySPH ([`super::peers`]), the filtered wall pressure and
//! the front against the wall time of the time loop, both logarithmic like the sweep's panels, each code
//! its own colour and marker, every run drawn (the ABBA repeats too) and labelled with its code and D.

use super::peers::{PeerMeasure, PeerPoint, Peers, PEERS_TITLE, PEER_MEASURES};
use super::plot::{decades, lg, log_chart, note_empty, place_labels, LogAxes, LABEL_SIZE};
use crate::plot::style::{
    draw_legend, legend_corner, titled, Area, DrawResult, FONT, GATE, PANEL_TITLE_SIZE,
};
use plotters::prelude::*;

/// The codes peers/run.py runs, in legend order: each keeps its colour and marker whichever are present.
const KNOWN_CODES: [&str; 5] = [
    "fvp",
    "fvp-paper",
    "PySPH EDAC",
    "PySPH WCSPH",
    "PySPH IISPH",
];

/// Colours of the codes by their style number (fvp's blues first, then the peers').
const CODE_COLOURS: [RGBColor; 6] = [
    RGBColor(0, 70, 190),
    RGBColor(0, 160, 185),
    RGBColor(205, 30, 30),
    RGBColor(225, 125, 0),
    RGBColor(150, 0, 150),
    RGBColor(0, 140, 70),
];

/// The style number (colour and marker) of `code`: its place among the known codes, or after them in
/// the order of `codes`.
fn style_of(code: &str, codes: &[&str]) -> usize {
    KNOWN_CODES
        .iter()
        .position(|c| *c == code)
        .unwrap_or_else(|| {
            let unknown = codes.iter().filter(|c| !KNOWN_CODES.contains(c));
            KNOWN_CODES.len() + unknown.take_while(|c| **c != code).count()
        })
}

/// Marker outlines in pixels around a point (a circle where `None`), one per code in turn.
fn outline(shape: usize) -> Option<Vec<(i32, i32)>> {
    match shape % 5 {
        0 => Some(vec![(-6, -6), (6, -6), (6, 6), (-6, 6)]),
        1 => None,
        2 => Some(vec![(0, -8), (7, 5), (-7, 5)]),
        3 => Some(vec![(0, -8), (8, 0), (0, 8), (-8, 0)]),
        _ => Some(vec![(0, 8), (7, -5), (-7, -5)]),
    }
}

/// The marker of code number `shape`: filled for a run that reached its end, hollow for one that did
/// not (its errors are over what it ran).
fn code_marker<DB: DrawingBackend>(
    shape: usize,
    c: RGBColor,
    filled: bool,
) -> DynElement<'static, DB, (i32, i32)> {
    match (outline(shape), filled) {
        (None, true) => Circle::new((0, 0), 7, c.filled()).into_dyn(),
        (None, false) => Circle::new((0, 0), 7, c.stroke_width(2)).into_dyn(),
        (Some(p), true) => Polygon::new(p, c.filled()).into_dyn(),
        (Some(mut p), false) => {
            p.push(p[0]);
            PathElement::new(p, c.stroke_width(2)).into_dyn()
        }
    }
}

/// The legend's marker of a note: a grey hollow circle, or none.
fn note_marker<DB: DrawingBackend>(hollow: bool) -> DynElement<'static, DB, (i32, i32)> {
    if hollow {
        Circle::new((0, 0), 7, GATE.stroke_width(2)).into_dyn()
    } else {
        Circle::new((0, 0), 0, WHITE.stroke_width(0)).into_dyn()
    }
}

/// Draws the peers strip: its title and one panel per [`PEER_MEASURES`].
pub(super) fn draw_peers(area: &Area, peers: &Peers) -> DrawResult {
    // A rule between the sweep's panels and these, which are not comparable with them.
    area.draw(&PathElement::new(
        vec![(20, 2), (area.dim_in_pixel().0 as i32 - 20, 2)],
        GATE.stroke_width(2),
    ))?;
    let body = titled(&area.margin(10, 0, 0, 0), PEERS_TITLE, 26.0)?;
    let codes = peers.codes();
    for (panel, m) in body.split_evenly((1, 2)).iter().zip(&PEER_MEASURES) {
        draw_peer_measure(panel, m, peers, &codes)?;
    }
    Ok(())
}

/// The axes around the points drawn: whole decades.
fn peer_axes(at: &[(f64, f64)]) -> LogAxes {
    let span = |v: &mut dyn Iterator<Item = f64>| {
        v.fold((f64::MAX, 0.0f64), |(a, b), x| (a.min(x), b.max(x)))
    };
    let (w0, w1) = span(&mut at.iter().map(|p| p.0));
    let (e0, e1) = span(&mut at.iter().map(|p| p.1));
    let (y0, y1) = decades(e0, e1);
    LogAxes {
        x: decades(w0, w1),
        y0,
        y_data: y1,
        y1,
        y_failed: f64::NAN,
    }
}

/// The label of each marker: its code and D, once for the repeats of a run that lie within a few
/// markers' widths of each other (the ABBA repeats differ by little; "" for the others).
fn cluster_labels(
    m: &PeerMeasure,
    shown: &[(&PeerPoint, (f64, f64))],
    pixels: &[(i32, i32)],
) -> Vec<String> {
    const NEAR: i32 = 40;
    let labels: Vec<String> = shown.iter().map(|s| m.label(s.0)).collect();
    (0..labels.len())
        .map(|k| {
            let (x, y) = pixels[k];
            let repeat = (0..k).any(|j| {
                labels[j] == labels[k]
                    && (pixels[j].0 - x).abs() < NEAR
                    && (pixels[j].1 - y).abs() < NEAR
            });
            if repeat {
                String::new()
            } else {
                labels[k].clone()
            }
        })
        .collect()
}

/// One peers panel: measure `m` of every run that has it, against the wall time of its time loop.
fn draw_peer_measure(area: &Area, m: &PeerMeasure, peers: &Peers, codes: &[&str]) -> DrawResult {
    let area = titled(area, m.title, PANEL_TITLE_SIZE)?;
    let shown: Vec<(&PeerPoint, (f64, f64))> = peers
        .points
        .iter()
        .filter_map(|p| m.of(p).map(|at| (p, at)))
        .collect();
    if shown.is_empty() {
        return note_empty(&area, "no run of the peers file has this figure");
    }
    let at: Vec<(f64, f64)> = shown.iter().map(|s| s.1).collect();
    let axes = peer_axes(&at);
    let (x0, x1) = axes.x;
    let x_desc = "wall time of the time loop (s), one thread";
    let mut chart = log_chart(&area, &axes, x_desc, m.axis)?;
    let code_of = |p: &PeerPoint| style_of(&p.code, codes);
    let colour = |k: usize| CODE_COLOURS[k % CODE_COLOURS.len()];
    let mut pixels = Vec::new();
    for (p, q) in &shown {
        let k = code_of(p);
        chart.draw_series(std::iter::once(
            EmptyElement::at(*q) + code_marker(k, colour(k), p.completed),
        ))?;
        pixels.push(chart.backend_coord(q));
    }
    let texts = cluster_labels(m, &shown, &pixels);
    for (k, off) in place_labels(&pixels, &texts).into_iter().enumerate() {
        let Some(off) = off.filter(|_| !texts[k].is_empty()) else {
            continue;
        };
        let c = colour(code_of(shown[k].0));
        let font = (FONT, LABEL_SIZE).into_font().color(&c);
        chart.draw_series(std::iter::once(
            EmptyElement::at(shown[k].1) + Text::new(texts[k].clone(), off, font),
        ))?;
    }
    let missing = peers.points.len() - shown.len();
    let entries = peer_legend(&mut chart, &shown, codes, missing)?;
    let drawn: Vec<Vec<(f64, f64)>> = at.iter().map(|&q| vec![lg(q)]).collect();
    let refs: Vec<&[(f64, f64)]> = drawn.iter().map(|v| v.as_slice()).collect();
    let (lx, ly) = ((x0.log10(), x1.log10()), (axes.y0.log10(), axes.y1.log10()));
    draw_legend(&mut chart, legend_corner(&refs, lx, ly, entries))
}

/// The legend of a peers panel: the codes drawn, the hollow marker when a run stopped early, and the
/// runs left out for want of the figure. Returns its number of lines.
fn peer_legend(
    chart: &mut super::plot::LogChart,
    shown: &[(&PeerPoint, (f64, f64))],
    codes: &[&str],
    missing: usize,
) -> Result<usize, Box<dyn std::error::Error>> {
    let mut lines = 0;
    let mut present: Vec<&str> = codes
        .iter()
        .copied()
        .filter(|c| shown.iter().any(|s| s.0.code == *c))
        .collect();
    present.sort_by_key(|c| style_of(c, codes));
    for code in present {
        let k = style_of(code, codes);
        let c = CODE_COLOURS[k % CODE_COLOURS.len()];
        let label = format!("{code}, labelled with D (mm)");
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(label)
            .legend(move |(x, y)| EmptyElement::at((x + 12, y)) + code_marker(k, c, true));
        lines += 1;
    }
    // (text, hollow marker beside it)
    let mut notes: Vec<(String, bool)> =
        vec![("every run drawn; repeats labelled once".into(), false)];
    if shown.iter().any(|s| !s.0.completed) {
        notes.push(("hollow: stopped before its end".into(), true));
    }
    if missing > 0 {
        notes.push((
            format!("{missing} run(s) without this figure: not drawn"),
            false,
        ));
    }
    for (text, hollow) in notes {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(text)
            .legend(move |(x, y)| EmptyElement::at((x + 12, y)) + note_marker(hollow));
        lines += 1;
    }
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_keep_their_style_and_the_strip_draws() {
        // A known code keeps its colour whichever others are there; unknown ones follow in turn.
        let codes = ["PySPH EDAC", "SPHysics", "fvp", "DualSPHysics"];
        assert_eq!(style_of("fvp", &codes), 0);
        assert_eq!(style_of("PySPH EDAC", &codes), 2);
        assert_eq!(style_of("SPHysics", &codes), 5);
        assert_eq!(style_of("DualSPHysics", &codes), 6);
        let run = |code: &str, run: &str, wall: f64, done: bool| {
            format!(
                r#"{{"code": "{code}", "spacing_m": 0.01, "run": "{run}", "wall_time_s": {wall},
                "completed": {done}, "h_m": 0.3, "rho_g_h_pa": 2943.0, "front_rms_m": 0.02,
                "sensors": {{"sensorN": {{"filtered_rms_mean_pa": 500.0}}}}}}"#
            )
        };
        let text = format!(
            r#"{{"runs": [{}, {}, {}]}}"#,
            run("fvp", "fvp-1", 90.0, true),
            run("fvp", "fvp-2", 95.0, true),
            run("PySPH IISPH", "iisph-1", 300.0, false)
        );
        let peers = Peers::parse(&text, "peers.json").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("pareto.png");
        super::super::plot::draw_pareto(&png, "t", &[], Some(&peers)).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    }
}
