//! Water levels at the gauges and the surge front over time against the experiment, in the
//! experiment's nondimensional units when it gives them: one file per kind of probe, one panel per
//! probe.

use super::history::{probe_place, History};
use super::style::{draw_figure, Mark};
use super::{Folder, Output, PlotError};

/// One figure of all probes of a kind.
struct Figure {
    kind: &'static str,
    file: &'static str,
    title: &'static str,
    group: &'static str,
    quantity: &'static str,
    symbol: &'static str,
    trial_mark: Mark,
    /// What the caption says the plot shows.
    shows: &'static str,
}

const LEVELS: Figure = Figure {
    kind: "level",
    file: "levels.png",
    title: "Water levels at the gauges",
    group: "level",
    quantity: "water level",
    symbol: "h",
    trial_mark: Mark::Line(2),
    shows: "Water level over time at each gauge, one panel per gauge: the simulation (blue)",
};

const FRONT: Figure = Figure {
    kind: "front",
    file: "front.png",
    title: "Surge front position",
    group: "front",
    quantity: "front position",
    symbol: "x",
    trial_mark: Mark::Dots(4),
    shows: "Position of the surge front on the floor over time: the simulation (blue line)",
};

pub(crate) fn plot_levels(f: &Folder, out: &mut Output) -> Result<(), PlotError> {
    plot_kind(f, out, &LEVELS)
}

pub(crate) fn plot_front(f: &Folder, out: &mut Output) -> Result<(), PlotError> {
    plot_kind(f, out, &FRONT)
}

/// Rows and columns for `n` panels: stacked up to three, then two columns.
fn grid(n: usize) -> (usize, usize) {
    if n <= 3 {
        (n.max(1), 1)
    } else {
        (n.div_ceil(2), 2)
    }
}

fn plot_kind(f: &Folder, out: &mut Output, fig: &Figure) -> Result<(), PlotError> {
    let records: Vec<_> = f
        .probes
        .iter()
        .filter(|r| r.kind == fig.kind && r.time.len() >= 2)
        .collect();
    if records.is_empty() {
        return Ok(());
    }
    let mut panels = Vec::new();
    let mut units: Option<String> = None;
    let mut with_experiment = 0;
    for r in &records {
        let measured = f.measured.get(&r.name);
        with_experiment += usize::from(measured.is_some());
        let mut h = History {
            record: r,
            measured,
            quantity: fig.quantity,
            symbol: fig.symbol,
            filtered: false,
            clip_raw: false,
            nondim: true,
            trial_mark: fig.trial_mark,
        }
        .panel();
        let place = probe_place(f.case(), &r.name)
            .map(|p| format!(" ({p})"))
            .unwrap_or_default();
        h.panel.title = Some(format!("{}{place}", r.name));
        units = units.or(h.nondim);
        panels.push(h.panel);
    }
    draw_figure(
        &out.path(fig.file),
        out.size(),
        fig.title,
        grid(panels.len()),
        &panels,
    )?;
    let against = if with_experiment > 0 {
        format!(
            " against {} (black and coloured {})",
            f.experiment_name(),
            if fig.trial_mark == Mark::Line(2) {
                "lines, one per trial"
            } else {
                "dots"
            }
        )
    } else {
        String::new()
    };
    let units = units
        .map(|u| format!(", in the experiment's units {u}"))
        .unwrap_or_default();
    let caption = format!("{}{against}{units}.", fig.shows);
    out.add(fig.file, fig.title, caption, fig.group);
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn panels_are_stacked_then_in_two_columns() {
        assert_eq!(super::grid(1), (1, 1));
        assert_eq!(super::grid(3), (3, 1));
        assert_eq!(super::grid(4), (2, 2));
        assert_eq!(super::grid(5), (3, 2));
    }
}
