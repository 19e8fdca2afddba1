//! `fvp bench`: run time against error over resolutions and time policies (benchmarks, never timed
//! assertions in tests).
//!
//! A sweep file ([`sweep::Sweep`], e.g. `cases/bench/sweep.toml`) lists groups of points: a base case
//! and a benchmark crossed with spacings D and time policies (fixed dt, Courant numbers), each run to
//! one simulated time. Every point runs once ([`run::run_point`]) and becomes a [`run::Row`]: particle
//! counts, steps, wall time, particle-steps per second, CG iterations, where the time went, and the error
//! against the benchmark's reference — the hydrostatic bottom pressure for still water; the front, the
//! first rise and the filtered wall pressure against the experiment for the dam break. A point that goes
//! unstable is a result: it is recorded with its time and reason and plotted apart.
//!
//! [`write_outputs`] writes `bench.csv`, `bench.md`, `pareto.png` (error against wall time, the Pareto
//! fronts joined) and `bench.json` (the rows, from which `fvp bench --replot` redraws the rest). A sweep
//! that names a peers file (`peers = "..."`, [`peers`]) gets fvp against PySPH in panels and a table of
//! their own: those runs are not like the sweep's.

pub mod pareto;
pub mod peers;
mod peers_plot;
pub mod plot;
pub mod run;
pub mod sweep;
pub mod table;

pub use pareto::{pareto_front, ErrorMeasure, MEASURES};
pub use peers::Peers;
pub use run::{run_point, Row, Status};
pub use sweep::{Benchmark, PlannedPoint, Point, Sweep, TimeChoice};

use crate::engine::time_step::StepReport;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum BenchError {
    #[error("sweep file {path}: {message}")]
    Sweep { path: String, message: String },
    #[error(transparent)]
    Case(#[from] crate::case::CaseError),
    #[error("cannot read or write {path}: {cause}")]
    Io { path: String, cause: std::io::Error },
    #[error("{path} is not a bench.json of fvp bench: {message}")]
    Results { path: String, message: String },
    #[error("{path} is not a peers.json of peers/run.py: {message}")]
    Peers { path: String, message: String },
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

/// What the sweep reports as it goes (the command line shows it on stderr).
pub trait Progress {
    /// Point `k` (from 1) of `n` starts.
    fn start(&mut self, k: usize, n: usize, p: &PlannedPoint);
    /// One time step of the running point.
    fn step(&mut self, rep: &StepReport);
    /// Point `k` of `n` is done; `rows` holds every row so far, `rows[k - 1]` the new one.
    fn done(&mut self, k: usize, n: usize, rows: &[Row]);
}

/// Runs every point in order; the run folders of dam-break points go to `runs_dir/<point>/`.
pub fn run_sweep(
    points: &[PlannedPoint],
    runs_dir: &Path,
    data_dir: Option<&Path>,
    progress: &mut dyn Progress,
) -> Vec<Row> {
    let n = points.len();
    let mut rows = Vec::with_capacity(n);
    for (k, p) in points.iter().enumerate() {
        progress.start(k + 1, n, p);
        let row = run_point(p, runs_dir, data_dir, |rep, _| progress.step(rep));
        rows.push(row);
        progress.done(k + 1, n, &rows);
    }
    rows
}

/// bench.json: the rows and where they came from, enough to redraw the table and the plot.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Results {
    pub sweep: String,
    pub sweep_file: String,
    pub description: String,
    pub command_line: String,
    pub commit: String,
    pub host: String,
    pub threads: usize,
    pub date: String,
    pub sweep_wall_s: f64,
    /// Points in the sweep (more than `rows` while it runs).
    #[serde(default)]
    pub planned: usize,
    pub rows: Vec<Row>,
}

impl Results {
    /// The results of a sweep just run in this process.
    pub fn here(
        sweep: &Sweep,
        sweep_file: &Path,
        planned: usize,
        rows: Vec<Row>,
        sweep_wall_s: f64,
    ) -> Results {
        Results {
            sweep: sweep.name.clone(),
            sweep_file: sweep_file.display().to_string(),
            description: sweep.description.clone(),
            command_line: std::env::args().collect::<Vec<_>>().join(" "),
            commit: option_env!("FVP_GIT_COMMIT")
                .unwrap_or("unknown")
                .to_string(),
            host: std::fs::read_to_string("/etc/hostname")
                .map(|h| h.trim().to_string())
                .unwrap_or_default(),
            threads: rayon::current_num_threads(),
            date: crate::io::archive::now_iso8601(),
            sweep_wall_s,
            planned,
            rows,
        }
    }

    /// Reads `dir/bench.json`.
    pub fn read(dir: &Path) -> Result<Results, BenchError> {
        let path = dir.join("bench.json");
        let text = read_text(&path)?;
        serde_json::from_str(&text).map_err(|e| BenchError::Results {
            path: path.display().to_string(),
            message: e.to_string(),
        })
    }
}

/// The files written.
#[derive(Debug, Clone)]
pub struct Outputs {
    pub csv: PathBuf,
    pub markdown: PathBuf,
    pub png: PathBuf,
    pub json: PathBuf,
}

/// Writes bench.json, bench.csv, bench.md and pareto.png into `dir` (a README.md there is left alone);
/// with `peers`, their panels and table too.
pub fn write_outputs(
    dir: &Path,
    res: &Results,
    peers: Option<&Peers>,
) -> Result<Outputs, BenchError> {
    let out = write_tables(dir, res, peers)?;
    let title = format!(
        "Error against wall time, sweep {} ({} threads)",
        res.sweep, res.threads
    );
    plot::draw_pareto(&out.png, &title, &res.rows, peers)?;
    Ok(out)
}

/// A bench input file's text; a failure names the file.
pub(crate) fn read_text(path: &Path) -> Result<String, BenchError> {
    std::fs::read_to_string(path).map_err(|cause| BenchError::Io {
        path: path.display().to_string(),
        cause,
    })
}

/// Writes bench.json, bench.csv and bench.md into `dir` (what a sweep saves after every point, so that
/// an interrupted sweep keeps what it ran).
pub fn write_tables(
    dir: &Path,
    res: &Results,
    peers: Option<&Peers>,
) -> Result<Outputs, BenchError> {
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |cause| BenchError::Io { path, cause }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let out = Outputs {
        csv: dir.join("bench.csv"),
        markdown: dir.join("bench.md"),
        png: dir.join("pareto.png"),
        json: dir.join("bench.json"),
    };
    let json = serde_json::to_string_pretty(res).expect("plain data serialises") + "\n";
    std::fs::write(&out.json, json).map_err(io(&out.json))?;
    std::fs::write(&out.csv, table::csv(&res.rows)).map_err(io(&out.csv))?;
    let mut md = String::new();
    if res.rows.len() < res.planned {
        md.push_str(&format!(
            "> **Partial**: {} of {} points so far (the sweep is running, or was interrupted).\n\n",
            res.rows.len(),
            res.planned
        ));
    }
    md.push_str(&table::markdown(res, peers));
    std::fs::write(&out.markdown, md).map_err(io(&out.markdown))?;
    Ok(out)
}
