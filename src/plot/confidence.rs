//! Confidence intervals of repeated trials (Figs. 6-8 of Hibi et al.): per probe, each trial's eq. (11)
//! time average over the comparison window, their mean with the 95 % interval of eq. (10) as an error
//! bar, and the simulation's time average.

use super::history::{short, si_scale};
use super::style::{draw_figure, Curve, Mark, Panel, EXPERIMENT, REFERENCE};
use super::{Folder, Output, PlotError};
use crate::analysis::time_average;
use plotters::style::Color;

const FILE: &str = "confidence_intervals.png";
const TITLE: &str = "Time averages of the trials with their confidence interval";

/// Half-width of the error bar's caps, in category units.
const CAP: f64 = 0.12;

/// Error-bar paths at `x` from `lo` to `hi`.
fn error_bar(x: f64, lo: f64, hi: f64) -> Vec<Vec<(f64, f64)>> {
    vec![
        vec![(x, lo), (x, hi)],
        vec![(x - CAP, lo), (x + CAP, lo)],
        vec![(x - CAP, hi), (x + CAP, hi)],
    ]
}

pub(crate) fn plot(f: &Folder, out: &mut Output) -> Result<(), PlotError> {
    let Some(a) = &f.analysis else {
        return Ok(());
    };
    let mut panels = Vec::new();
    let mut names = Vec::new();
    let mut level = 0.95;
    for (name, p) in &a.probes {
        let (Some(c), Some(m)) = (&p.experiment, f.measured.get(name)) else {
            continue;
        };
        let Some(ci) = &c.confidence_interval else {
            continue;
        };
        let [w0, w1] = c.window_s;
        let averages: Result<Vec<f64>, _> = m
            .trials
            .iter()
            .map(|s| time_average(&s.t, &s.p, w0, w1))
            .collect();
        let averages = match averages {
            Ok(v) if v.len() >= 2 => v,
            Ok(_) => continue,
            Err(e) => {
                out.skip(&format!("confidence interval of {name}"), e);
                continue;
            }
        };
        level = ci.level;
        let n = averages.len();
        let scale = si_scale(
            &format!(
                "time average of {}",
                if p.units == "Pa" { "p" } else { "h" }
            ),
            &p.units,
            ci.upper.abs().max(ci.lower.abs()),
        );
        let k = scale.factor;
        let (x_mean, x_sim) = (n as f64 + 1.0, n as f64 + 2.0);
        let mut panel = Panel::new("", scale.label.clone());
        panel.title = Some(format!("{name}: window {}-{} s", short(w0), short(w1)));
        // Room on the right for the legend.
        let x_end = x_sim + 2.6;
        panel.x_range = Some((0.4, x_end));
        panel.x_ticks = (1..=n)
            .map(|j| (j as f64, format!("trial {j}")))
            .chain([(x_mean, "mean".into()), (x_sim, "simulation".into())])
            .collect();
        let pts: Vec<(f64, f64)> = averages
            .iter()
            .enumerate()
            .map(|(j, v)| ((j + 1) as f64, v * k))
            .collect();
        panel.curves.push(Curve::new(
            "trials (eq. 11 time average)",
            EXPERIMENT[0],
            Mark::Dots(6),
            pts,
        ));
        panel.curves.push(Curve {
            label: Some(format!(
                "mean with {} % CI (eq. 10)",
                short(100.0 * ci.level)
            )),
            colour: EXPERIMENT[1].to_rgba(),
            mark: Mark::Line(3),
            paths: error_bar(x_mean, ci.lower * k, ci.upper * k),
        });
        panel.curves.push(Curve {
            label: None,
            colour: EXPERIMENT[1].to_rgba(),
            mark: Mark::Dots(6),
            paths: vec![vec![(x_mean, ci.mean * k)]],
        });
        panel.curves.push(Curve::level(
            "simulation (filtered, eq. 11)",
            REFERENCE,
            Mark::Dashed(2),
            c.time_average_pa * k,
            (0.4, x_end),
        ));
        panel.curves.push(Curve {
            label: None,
            colour: REFERENCE.to_rgba(),
            mark: Mark::Dots(7),
            paths: vec![vec![(x_sim, c.time_average_pa * k)]],
        });
        panels.push(panel);
        names.push(format!(
            "{name} (simulation {}, interval {} to {})",
            scale.show(c.time_average_pa),
            scale.show(ci.lower),
            scale.show(ci.upper)
        ));
    }
    if panels.is_empty() {
        return Ok(());
    }
    let layout = if panels.len() <= 4 {
        (panels.len(), 1)
    } else {
        (panels.len().div_ceil(2), 2)
    };
    draw_figure(&out.path(FILE), out.size(), TITLE, layout, &panels)?;
    let caption = format!(
        "For each probe with repeated trials of {}: the eq. (11) time average of every trial over the comparison window (black dots), their mean with its {} % confidence interval of eq. (10) (orange error bar) and the simulation's time average of the filtered series (red dashed line); the simulation agrees with the experiment where the red line crosses the error bar ({}).",
        f.experiment_name(),
        short(100.0 * level),
        names.join("; ")
    );
    out.add(FILE, TITLE, caption, "confidence");
    Ok(())
}
