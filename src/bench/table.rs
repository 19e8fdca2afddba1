//! bench.csv (every figure of every point) and bench.md (the same as Markdown tables, by benchmark).

use super::pareto::{fronts, MEASURES};
use super::peers::{Peers, PEERS_TITLE};
use super::run::{Row, Status};
use super::sweep::Benchmark;
use super::Results;
use crate::format::sig as format_sig;
use std::fmt::Write as _;

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(num).unwrap_or_default()
}

/// The keys of the fronts each row is on (`still`, `front`, `pressure`, `arrival`), joined by `|`.
fn on_fronts(rows: &[Row]) -> Vec<String> {
    let mut keys: Vec<Vec<&str>> = vec![Vec::new(); rows.len()];
    for (m, _, front) in fronts(rows) {
        for i in front {
            keys[i].push(MEASURES[m].key);
        }
    }
    keys.into_iter().map(|k| k.join("|")).collect()
}

/// Every column of a row, in order: (header, value).
fn columns(r: &Row, pareto: &str) -> Vec<(&'static str, String)> {
    let split = r.time_split;
    let sw = r.still_water;
    let db = r.dam_break.as_ref();
    let (fail_t, reason) = match &r.status {
        Status::Ok => (None, String::new()),
        Status::Stopped { time_s, reason, .. } => (Some(*time_s), reason.clone()),
        Status::Error { reason } => (None, reason.clone()),
    };
    vec![
        ("point", r.point.clone()),
        ("group", r.group.clone()),
        ("benchmark", r.benchmark.name().into()),
        ("case", r.case.clone()),
        ("dimension", r.dimension.to_string()),
        ("spacing_mm", num(r.spacing_mm())),
        ("policy", r.policy.clone()),
        ("dt_s", opt(r.dt_s)),
        ("courant", opt(r.courant)),
        ("dt_min_s", num(r.dt_min_s)),
        ("dt_max_s", num(r.dt_max_s)),
        ("fluid", r.fluid.to_string()),
        ("wall", r.wall.to_string()),
        ("steps", r.steps.to_string()),
        ("end_time_s", num(r.end_time_s)),
        ("sim_time_s", num(r.sim_time_s)),
        ("wall_time_s", num(r.wall_time_s)),
        ("particle_steps_per_s", num(r.particle_steps_per_s)),
        ("cg_mean", num(r.mean_iterations)),
        ("cg_max", r.max_iterations.to_string()),
        ("split_neighbours", opt(split.map(|s| s.neighbours))),
        ("split_pairs", opt(split.map(|s| s.pairs))),
        ("split_assembly", opt(split.map(|s| s.assembly))),
        ("split_solve", opt(split.map(|s| s.solve))),
        ("split_update", opt(split.map(|s| s.update))),
        ("still_bottom_rel_error", opt(sw.map(|s| s.rel_error))),
        (
            "still_bottom_rel_error_last_half",
            opt(sw.map(|s| s.rel_error_last_half)),
        ),
        ("still_slope_rel", opt(sw.map(|s| s.slope_rel))),
        ("still_max_speed_mps", opt(sw.map(|s| s.max_speed_mps))),
        ("front_rms_H", opt(db.and_then(|d| d.front_rms_h))),
        (
            "arrival_probe",
            db.map(|d| d.arrival_probe.clone()).unwrap_or_default(),
        ),
        ("first_rise_s", opt(db.and_then(|d| d.first_rise_s))),
        ("arrival_error_s", opt(db.and_then(|d| d.arrival_error_s))),
        (
            "pressure_rms_rhogH",
            opt(db.and_then(|d| d.pressure_rms_rho_g_h)),
        ),
        (
            "pressure_sensors",
            db.map(|d| d.pressure_sensors.to_string())
                .unwrap_or_default(),
        ),
        ("pareto", pareto.to_string()),
        ("status", r.status.word().to_string()),
        ("failure_time_s", opt(fail_t)),
        ("reason", reason),
    ]
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// bench.csv: one row per point, every figure.
pub fn csv(rows: &[Row]) -> String {
    let pareto = on_fronts(rows);
    let mut out = String::new();
    let header: Vec<&str> = match rows.first() {
        Some(r) => columns(r, "").into_iter().map(|c| c.0).collect(),
        None => return out,
    };
    out.push_str(&header.join(","));
    out.push('\n');
    for (r, p) in rows.iter().zip(&pareto) {
        let line: Vec<String> = columns(r, p).iter().map(|c| csv_field(&c.1)).collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}

fn sig(v: f64, n: usize) -> String {
    if v.is_finite() {
        format_sig(v, n)
    } else {
        "-".into()
    }
}

fn sig_opt(v: Option<f64>, n: usize) -> String {
    v.map(|x| sig(x, n)).unwrap_or_else(|| "-".into())
}

fn pct(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{} %", format_sig(100.0 * x, 3)))
        .unwrap_or_else(|| "-".into())
}

fn status_cell(r: &Row) -> String {
    match &r.status {
        Status::Ok => "ok".into(),
        Status::Stopped {
            why,
            time_s,
            reason,
        } => format!("**{why} at {time_s:.3} s** ({reason})"),
        Status::Error { reason } => format!("**error**: {}", reason.replace('|', "/")),
    }
}

fn dt_cell(r: &Row) -> String {
    if r.steps == 0 {
        "-".into()
    } else if (r.dt_max_s - r.dt_min_s).abs() <= 1e-9 * r.dt_max_s {
        format!("{:e}", r.dt_max_s)
    } else {
        format!("{} - {}", sig(r.dt_min_s, 2), sig(r.dt_max_s, 2))
    }
}

/// The columns every table shares.
fn common(r: &Row, pareto: &str) -> Vec<String> {
    vec![
        format!("{}{}", r.point, if pareto.is_empty() { "" } else { " ★" }),
        format!("{}D", r.dimension),
        super::sweep::spacing_mm(r.spacing_m),
        r.policy_text(),
        dt_cell(r),
        format!("{} + {}", r.fluid, r.wall),
        r.steps.to_string(),
        sig(r.wall_time_s, 3),
        if r.particle_steps_per_s > 0.0 {
            format!("{:.2e}", r.particle_steps_per_s)
        } else {
            "-".into()
        },
        format!("{} / {}", sig(r.mean_iterations, 3), r.max_iterations),
    ]
}

const COMMON_HEAD: [&str; 10] = [
    "point",
    "dim",
    "D (mm)",
    "time policy",
    "dt taken (s)",
    "particles fluid + wall",
    "steps",
    "wall time (s)",
    "particle-steps/s",
    "CG iterations mean / max",
];

fn table(out: &mut String, head: &[&str], body: &[Vec<String>]) {
    out.push_str(&crate::format::markdown_table(head, body));
}

/// bench.md: the tables, by benchmark, and the time split, with where the numbers come from; the peers'
/// table last, when there are peers.
pub fn markdown(res: &Results, peers: Option<&Peers>) -> String {
    let rows = &res.rows[..];
    let pareto = on_fronts(rows);
    let mut out = String::new();
    preamble(&mut out, res);
    let pick = |b: Benchmark| -> Vec<usize> {
        (0..rows.len())
            .filter(|&i| rows[i].benchmark == b)
            .collect()
    };
    let still = pick(Benchmark::StillWater);
    if !still.is_empty() {
        still_water_table(&mut out, rows, &still, &pareto);
    }
    let dam = pick(Benchmark::DamBreak);
    if !dam.is_empty() {
        dam_break_table(&mut out, rows, &dam, &pareto);
    }
    time_split_table(&mut out, rows);
    pareto_fronts(&mut out, rows);
    if let Some(p) = peers {
        peers_table(&mut out, p);
    }
    out
}

/// The title, the sweep's description, where the figures come from, and the plot.
fn preamble(out: &mut String, res: &Results) {
    let _ = writeln!(out, "# fvp bench: sweep `{}`\n", res.sweep);
    if !res.description.trim().is_empty() {
        let _ = writeln!(out, "{}\n", res.description.trim());
    }
    let _ = writeln!(
        out,
        "Generated by `{}` from `{}` on {} (commit {}, host {}, {} threads; {} points in {} s). \
         Do not edit: run the command again. Every figure is in `bench.csv`; the plot is `pareto.png`. \
         ★ marks a point on a Pareto front (no other point of its dimension is both faster and more \
         accurate by that panel's measure).\n",
        res.command_line,
        res.sweep_file,
        res.date,
        res.commit,
        res.host,
        res.threads,
        res.rows.len(),
        sig(res.sweep_wall_s, 3)
    );
    let _ = writeln!(out, "![error against wall time](pareto.png)\n");
}

/// The still-water points: the bottom-pressure error against ρgh.
fn still_water_table(out: &mut String, rows: &[Row], still: &[usize], pareto: &[String]) {
    let _ = writeln!(
        out,
        "## Still water\n\nThe water behind the closed gate from the lattice, for exactly the end time; the \
         error is that of the least-squares bottom pressure against ρgh (h the column's depth on the lattice), \
         at the end and averaged over the last half of the run.\n"
    );
    let mut head = COMMON_HEAD.to_vec();
    head.extend([
        "end (s)",
        "bottom-pressure error at the end",
        "mean error, last half",
        "slope / ρg",
        "max speed (m/s)",
        "status",
    ]);
    let body: Vec<Vec<String>> = still
        .iter()
        .map(|&i| {
            let r = &rows[i];
            let s = r.still_water;
            let mut c = common(r, &pareto[i]);
            c.extend([
                sig(r.end_time_s, 3),
                pct(s.map(|s| s.rel_error)),
                pct(s.map(|s| s.rel_error_last_half)),
                sig_opt(s.map(|s| s.slope_rel), 4),
                sig_opt(s.map(|s| s.max_speed_mps), 3),
                status_cell(r),
            ]);
            c
        })
        .collect();
    table(out, &head, &body);
}

/// The dam-break points: front, arrival and pressure errors against the case's experiment.
fn dam_break_table(out: &mut String, rows: &[Row], dam: &[usize], pareto: &[String]) {
    let _ = writeln!(
        out,
        "## Dam break\n\nFrom the lattice (no relaxation), the gate lifted by the case's law, to the end \
         time; against the experiment of the case: the RMS error of the filtered front over the window of \
         the measured front (in H), the first rise of the arrival sensor (10 % of its own peak) and its \
         arrival error against the experiment (at 10 % of the measured peak), and the RMS error of the \
         filtered pressure averaged over the sensors (in ρgH). A point stopped early has its errors over \
         what it ran.\n"
    );
    let mut head = COMMON_HEAD.to_vec();
    head.extend([
        "end (s)",
        "front RMS error (H)",
        "first rise (s)",
        "arrival error (s)",
        "pressure RMS error (ρgH)",
        "status",
    ]);
    let body: Vec<Vec<String>> = dam
        .iter()
        .map(|&i| {
            let r = &rows[i];
            let d = r.dam_break.as_ref();
            let mut c = common(r, &pareto[i]);
            c.extend([
                sig(r.end_time_s, 3),
                sig_opt(d.and_then(|d| d.front_rms_h), 3),
                sig_opt(d.and_then(|d| d.first_rise_s), 4),
                d.and_then(|d| d.arrival_error_s)
                    .map(|v| format!("{v:+.4}"))
                    .unwrap_or_else(|| "-".into()),
                sig_opt(d.and_then(|d| d.pressure_rms_rho_g_h), 3),
                status_cell(r),
            ]);
            c
        })
        .collect();
    table(out, &head, &body);
}

/// Every point's share of the loop's wall time in each phase.
fn time_split_table(out: &mut String, rows: &[Row]) {
    let _ = writeln!(
        out,
        "## Where the time goes\n\nShare of the time-step loop's wall time in each phase (the rest of a point's \
         wall time is set-up and, for the dam break, writing the archive).\n"
    );
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let f = |v: Option<f64>| {
                v.map(|x| format!("{:.1} %", 100.0 * x))
                    .unwrap_or("-".into())
            };
            let s = r.time_split;
            vec![
                r.point.clone(),
                f(s.map(|s| s.neighbours)),
                f(s.map(|s| s.pairs)),
                f(s.map(|s| s.assembly)),
                f(s.map(|s| s.solve)),
                f(s.map(|s| s.update)),
            ]
        })
        .collect();
    table(
        out,
        &[
            "point",
            "neighbours",
            "pairs (dS_ij)",
            "assembly",
            "CG solve",
            "update",
        ],
        &body,
    );
}

/// The points on each Pareto front, by measure and dimension.
fn pareto_fronts(out: &mut String, rows: &[Row]) {
    let _ = writeln!(out, "## Pareto fronts\n");
    for (m, dim, front) in fronts(rows) {
        let names: Vec<String> = front
            .iter()
            .map(|&i| {
                format!(
                    "{} ({} s, {})",
                    rows[i].point,
                    sig(rows[i].wall_time_s, 3),
                    sig_opt((MEASURES[m].value)(&rows[i]), 3)
                )
            })
            .collect();
        let _ = writeln!(
            out,
            "- {} ({dim}D; {}): {}",
            MEASURES[m].title,
            MEASURES[m].axis,
            names.join(", ")
        );
    }
}

/// The peers' runs (reports/peers): what the peers panels of pareto.png draw, and how each run ended.
fn peers_table(out: &mut String, peers: &Peers) {
    let _ = writeln!(
        out,
        "\n## {PEERS_TITLE}\n\nFrom `{}` ({}). Not the sweep's runs: to 1.25 s, fvp from its relaxed \
         layout (`fvp relax`, its time in its own column), PySPH from the lattice, one thread each, run \
         alternately (A B B A); so they have panels of their own in pareto.png and take no part in the \
         Pareto fronts above. The wall time is the time loop's; the pressure error is the RMS error of the \
         filtered pressure of the wall sensors (sensorN) averaged over sensors 1-4, in ρgH, and the front \
         error the RMS error of the front over the measured front's window (t <= 0.42 s), in H: figures of \
         reports/peers/README.md, which has the others.\n",
        peers.path,
        peers.stamp.trim().trim_end_matches('.')
    );
    let head = [
        "code",
        "case",
        "D (mm)",
        "run",
        "threads",
        "wall time, time loop (s)",
        "fvp relax (s)",
        "steps",
        "simulated to (s)",
        "how it ended",
        "front RMS error (H)",
        "pressure RMS error (ρgH)",
        "sensors read as",
        "sensor-1 arrival error (s)",
        "load before -> after",
    ];
    let body: Vec<Vec<String>> = peers
        .points
        .iter()
        .map(|p| {
            vec![
                p.code.clone(),
                p.case.clone(),
                p.spacing_m
                    .map(super::sweep::spacing_mm)
                    .unwrap_or_else(|| "-".into()),
                p.run.clone(),
                p.threads
                    .map(|t| t.to_string())
                    .unwrap_or_else(|| "-".into()),
                sig_opt(p.wall_time_s, 3),
                sig_opt(p.relax_s, 3),
                p.steps.map(|s| s.to_string()).unwrap_or_else(|| "-".into()),
                sig_opt(p.simulated_to_s, 3),
                p.ended.replace('|', "/"),
                sig_opt(p.front_rms_h, 3),
                sig_opt(p.pressure_rms_rho_g_h, 3),
                Some(p.sensors_read_as.clone())
                    .filter(|s| !s.is_empty())
                    .unwrap_or_else(|| "-".into()),
                p.arrival_error_s
                    .map(|v| format!("{v:+.4}"))
                    .unwrap_or_else(|| "-".into()),
                p.load.clone(),
            ]
        })
        .collect();
    table(out, &head, &body);
}
