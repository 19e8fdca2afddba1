//! The sections of report.md, one function each, in the order the report gives them. Each returns its
//! Markdown ("" when the folder holds nothing for it).

use super::checks::MetricCheck;
use super::inputs::Inputs;
use super::markdown::{figures, pct, sci, sig, table};
use crate::analysis::compare::Analysis;
use crate::analysis::gum::BudgetResult;
use crate::case::{Metric, TimePolicy, TimeSpec};
use crate::format::sig as format_sig;
use crate::plot::PlotFile;
use crate::stages::relax::RelaxSummary;
use crate::stages::simulate::SimulateSummary;
use std::fmt::Write as _;
use std::path::Path;

/// The title and where the numbers come from.
pub(super) fn title(inp: &Inputs) -> String {
    let regenerate = match &inp.pipeline {
        Some(p) => format!("`fvp pipeline {}`", p.case_file),
        None => format!("`fvp report {}`", inp.dir.display()),
    };
    format!(
        "# Validation report: {}\n\nWritten by fvp {} from the files in `{}`; regenerate with {regenerate}. \
         Every number below is read from those files.\n\n",
        inp.case.name,
        env!("CARGO_PKG_VERSION"),
        inp.dir.display()
    )
}

/// (fitted - expected) / expected bottom pressure of the relaxation.
fn signed_bottom_error(r: &RelaxSummary) -> f64 {
    r.hydrostatic.fit_bottom_pa / r.hydrostatic.expected_bottom_pa - 1.0
}

/// The model, the still water, the dam break and the tolerances met, a line each.
pub(super) fn summary(inp: &Inputs, checks: &[MetricCheck]) -> String {
    let mut md = String::from("## Summary\n\n");
    let dim: u8 = inp.case.dimension.into();
    let counts = match (&inp.simulate, &inp.relax) {
        (Some(s), _) => Some(s.run.particles),
        (None, Some(r)) => Some(r.run.particles),
        (None, None) => None,
    };
    let _ = writeln!(
        md,
        "- **Model:** {dim}D, particle spacing D = {} mm{}.",
        format_sig(1e3 * inp.spacing_m(), 4),
        counts
            .map(|c| format!(", {} fluid and {} wall particles", c.fluid, c.wall))
            .unwrap_or_default()
    );
    if let Some(r) = &inp.relax {
        let _ = writeln!(
            md,
            "- **Still water:** {} at t = {} s; fitted bottom pressure {} against rho g h, slope {} rho g.",
            if r.settled {
                "settled"
            } else {
                "**not settled** by the stop rule"
            },
            sig(r.run.sim_time_s, 4),
            pct(signed_bottom_error(r)),
            sig(r.hydrostatic.slope_rel, 4)
        );
    }
    if let Some(s) = &inp.simulate {
        let _ = writeln!(
            md,
            "- **Dam break:** {} s simulated in {} s of wall time ({} particle-steps/s, {} CG iterations per step).",
            sig(s.run.sim_time_s, 4),
            sig(s.run.wall_time_s, 4),
            sci(s.run.particle_steps_per_s),
            sig(s.solver.mean_iterations, 3)
        );
    }
    if !checks.is_empty() {
        let passed = checks.iter().filter(|c| c.pass).count();
        let _ = writeln!(
            md,
            "- **Against the experiment:** {passed} of {} tolerances met.",
            checks.len()
        );
    }
    md.push('\n');
    md
}

/// The case in a table, and the case file itself.
pub(super) fn case(inp: &Inputs) -> String {
    let case = &inp.case;
    let mut md = String::from("## Case\n\n");
    let gate = match (&case.gate, &inp.simulate) {
        (Some(g), Some(s)) => format!("at x = {} m; {}", g.x_m, s.gate),
        (Some(g), None) => format!("at x = {} m", g.x_m),
        (None, _) => "none".into(),
    };
    let dim: u8 = case.dimension.into();
    let t = &case.time;
    let mut rows = vec![
        ("dimension", format!("{dim}D")),
        (
            "tank (length x height)",
            format!("{} x {} m", case.tank.length_m, case.tank.height_m),
        ),
        ("water blocks", format!("{}", case.water.len())),
        ("gate", gate),
        ("time step", step_in_words(t)),
        (
            "end time (relax, dam break)",
            format!(
                "{} s, {} s",
                case.relax.end_time_s, case.simulate.end_time_s
            ),
        ),
        (
            "method",
            case.method.in_words(|k, v| format!("`{k} = {v}`")),
        ),
    ];
    if let Some(r) = &case.relax.time {
        rows.insert(5, ("time step of the relaxation", step_in_words(r)));
    }
    if let Some(e) = inp.analysis.as_ref().and_then(|a| a.experiment.as_ref()) {
        rows.push(("experiment", e.clone()));
    }
    md.push_str(&figures(["", ""], &rows));
    let c = &inp.contents;
    let _ = writeln!(
        md,
        "<details><summary>Case file (SHA-256 {})</summary>\n\n```toml\n{}\n```\n</details>\n",
        &c.case_sha256[..c.case_sha256.len().min(12)],
        c.case_text.trim_end()
    );
    md
}

/// A time policy as the report's case table gives it.
fn step_in_words(t: &TimeSpec) -> String {
    match t.policy {
        TimePolicy::Fixed => format!("fixed, dt = {} s", t.dt_s),
        TimePolicy::Courant => format!(
            "Courant number {}, dt in [{}, {}] s",
            t.courant, t.dt_min_s, t.dt_max_s
        ),
    }
}

/// `/provenance` attributes of an archive, in file order of interest.
fn archive_provenance(h5: &Path) -> Vec<(String, String)> {
    use crate::io::archive::attr_text;
    crate::io::archive::init_hdf5();
    let Ok(f) = hdf5::File::open(crate::io::backup::readable(h5)) else {
        return Vec::new();
    };
    let mut out: Vec<(String, String)> = [("created", "created"), ("fvp_version", "fvp version")]
        .into_iter()
        .filter_map(|(attr, label)| Some((label.to_string(), attr_text(&f, attr)?)))
        .collect();
    if let Ok(g) = f.group("provenance") {
        for name in [
            "git_commit",
            "host",
            "threads",
            "command_line",
            "parent_file",
            "parent_sha256",
        ] {
            if let Some(v) = attr_text(&g, name).filter(|v| !v.is_empty()) {
                out.push((name.replace('_', " "), v));
            }
        }
    }
    out
}

/// Where the archive came from, and the stages of the last pipeline call.
pub(super) fn provenance(inp: &Inputs) -> String {
    let mut md = String::from("## Provenance\n\n");
    let mut rows: Vec<Vec<String>> = archive_provenance(&inp.source)
        .into_iter()
        .map(|(k, v)| vec![k, format!("`{v}`")])
        .collect();
    let Some(p) = &inp.pipeline else {
        md.push_str(&table(&["", ""], &rows));
        return md;
    };
    rows.push(vec![
        "pipeline built from".into(),
        format!("`{}`", p.git_commit),
    ]);
    if let Some(d) = &p.data_dir {
        rows.push(vec!["experiment data".into(), format!("`{d}`")]);
    }
    md.push_str(&table(&["", ""], &rows));
    let rows: Vec<Vec<String>> = p
        .stages
        .iter()
        .map(|s| {
            vec![
                s.stage.name().into(),
                s.status.clone(),
                format!("{:.1}", s.wall_time_s),
                s.finished.clone(),
                s.detail.clone(),
            ]
        })
        .collect();
    md.push_str("Stages of the last `fvp pipeline` call (a reused stage's inputs and code were unchanged; its wall time is from when it ran):\n\n");
    md.push_str(&table(
        &["stage", "status", "wall time (s)", "finished", "outcome"],
        &rows,
    ));
    md
}

/// The still-water relaxation's figures (relax.json).
pub(super) fn relaxation(r: &RelaxSummary) -> String {
    let mut md = String::from("## Still-water relaxation\n\n");
    let h = &r.hydrostatic;
    md.push_str(&figures(
        ["figure", "value"],
        &[
            ("steps", sig(r.run.steps as f64, 6)),
            ("simulated time (s)", sig(r.run.sim_time_s, 4)),
            ("wall time (s)", sig(r.run.wall_time_s, 4)),
            ("particle-steps per second", sci(r.run.particle_steps_per_s)),
            (
                "expected bottom pressure rho g h (Pa)",
                sig(h.expected_bottom_pa, 5),
            ),
            ("fitted bottom pressure (Pa)", sig(h.fit_bottom_pa, 5)),
            ("fit against rho g h", pct(signed_bottom_error(r))),
            ("fitted slope / rho g", sig(h.slope_rel, 4)),
            ("residual RMS (Pa)", sig(h.residual_rms_pa, 3)),
            ("max speed (m/s)", sig(r.max_speed_mps, 3)),
            ("escaped particles", sig(r.escaped as f64, 3)),
        ],
    ));
    let _ = writeln!(md, "Stop: {}.\n", r.stop_reason);
    md
}

/// The dam break's figures (simulate.json).
pub(super) fn dam_break(s: &SimulateSummary) -> String {
    let mut md = String::from("## Dam break\n\n");
    md.push_str(&figures(
        ["figure", "value"],
        &[
            ("steps", sig(s.run.steps as f64, 6)),
            ("simulated time (s)", sig(s.run.sim_time_s, 4)),
            ("wall time (s)", sig(s.run.wall_time_s, 4)),
            (
                "particle-steps per second (fluid + active walls)",
                sig(s.run.particle_steps_per_s, 3),
            ),
            (
                "CG iterations per step, mean",
                sig(s.solver.mean_iterations, 3),
            ),
            (
                "CG iterations per step, max",
                sig(s.solver.max_iterations as f64, 4),
            ),
            ("dt min (s)", sig(s.dt.min_s, 3)),
            ("dt max (s)", sig(s.dt.max_s, 3)),
            ("escaped particles", sig(s.escaped as f64, 3)),
            ("front at the far wall (s)", sig(s.front, 4)),
        ],
    ));
    let _ = writeln!(md, "Initial layout: {}.\n", s.initial_layout);
    md
}

/// The case's tolerances, pass or fail.
fn tolerances(checks: &[MetricCheck]) -> String {
    let rows: Vec<Vec<String>> = checks
        .iter()
        .map(|c| {
            let show = |v: f64| match c.metric {
                Metric::PeakErrorRel | Metric::TimeAverageRel => pct(v),
                _ => format!("{} {}", format_sig(v, 4), c.unit)
                    .trim()
                    .to_string(),
            };
            vec![
                c.probe.clone(),
                format!("`{}`", c.metric.name()),
                c.value.map(show).unwrap_or_else(|| "no comparison".into()),
                format!("<= {}", show(c.max_abs).trim_start_matches('+')),
                if c.pass { "pass" } else { "**fail**" }.into(),
            ]
        })
        .collect();
    let mut md = String::from("Tolerances declared by the case (`[[validation.metric]]`):\n\n");
    md.push_str(&table(
        &["probe", "metric", "simulation", "tolerance", "result"],
        &rows,
    ));
    md
}

/// Every probe with measured data against the experiment ("" if none has).
fn comparisons(a: &Analysis) -> String {
    let rows: Vec<Vec<String>> = a
        .probes
        .iter()
        .filter_map(|(name, p)| {
            let c = p.experiment.as_ref()?;
            let ci = c
                .confidence_interval
                .as_ref()
                .map(|ci| {
                    format!(
                        "{} +- {}",
                        format_sig(ci.mean, 4),
                        format_sig(ci.half_width, 3)
                    )
                })
                .unwrap_or_else(|| "-".into());
            Some(vec![
                name.clone(),
                p.units.clone(),
                c.trials.to_string(),
                format!("{:.3}-{:.3}", c.window_s[0], c.window_s[1]),
                format_sig(c.rms_error_pa, 3),
                format_sig(c.measured_peak * (1.0 + c.peak_error_rel), 4),
                format_sig(c.measured_peak, 4),
                pct(c.peak_error_rel),
                sig(c.arrival_error_s, 3),
                format_sig(c.time_average_pa, 4),
                format_sig(c.experiment_time_average_pa, 4),
                ci,
            ])
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut md = String::from("Every probe with measured data (filtered simulation against the mean of the trials over the common window; time averages by eq. 11; the confidence interval is eq. 10 at 95 % over the trials' time averages):\n\n");
    md.push_str(&table(
        &[
            "probe",
            "unit",
            "trials",
            "window (s)",
            "RMS error",
            "peak, sim.",
            "peak, exp.",
            "peak error",
            "arrival error (s)",
            "time avg., sim.",
            "time avg., exp.",
            "95 % CI of exp.",
        ],
        &rows,
    ));
    md
}

/// Every probe of the run, raw and filtered.
fn probe_figures(a: &Analysis) -> String {
    let rows: Vec<Vec<String>> = a
        .probes
        .iter()
        .map(|(name, p)| {
            vec![
                name.clone(),
                p.units.clone(),
                format_sig(p.raw_peak, 4),
                format_sig(p.raw_peak_time_s, 4),
                format_sig(p.filtered_peak, 4),
                format_sig(p.filtered_peak_time_s, 4),
                sig(p.first_rise_time_s, 4),
                format_sig(p.time_average, 4),
            ]
        })
        .collect();
    let mut md = String::from(
        "Every probe of the run (filter: the paper's 500-step centred moving average):\n\n",
    );
    md.push_str(&table(
        &[
            "probe",
            "unit",
            "raw peak",
            "at (s)",
            "filtered peak",
            "at (s)",
            "first rise (s)",
            "time average",
        ],
        &rows,
    ));
    md
}

/// The analysis: the experiment, the tolerances, the comparisons and every probe's figures.
pub(super) fn against_experiment(a: &Analysis, checks: &[MetricCheck]) -> String {
    let mut md = String::from("## Against the experiment\n\n");
    match (&a.experiment, &a.citation) {
        (Some(e), Some(c)) => {
            let _ = writeln!(md, "**{e}.** {c}\n");
        }
        _ => md.push_str("The run was analysed without an experiment.\n\n"),
    }
    if !checks.is_empty() {
        md.push_str(&tolerances(checks));
    }
    md.push_str(&comparisons(a));
    md.push_str(&probe_figures(a));
    md
}

/// The GUM budget's table.
pub(super) fn uncertainty_budget(path: &Path, b: &BudgetResult) -> String {
    format!(
        "## Uncertainty budget (GUM)\n\nFrom `{}` (JCGM 100:2008).\n\n{}\n",
        path.display(),
        b.to_markdown()
    )
}

/// The plots of `fvp plot`, each with its caption ("" if there are none).
pub(super) fn plots(plots: &[PlotFile]) -> String {
    if plots.is_empty() {
        return String::new();
    }
    let mut md = String::from("## Plots\n\n");
    for p in plots {
        let _ = writeln!(
            md,
            "### {}\n\n![{}]({})\n\n{}\n",
            p.title, p.title, p.file, p.caption
        );
    }
    md
}
