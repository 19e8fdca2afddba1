//! `fvp bench SWEEP.toml [-o DIR]`: the run-time-against-error sweep (see `fvp::bench`).
use super::out::outln;
use super::progress::StageBar;
use anyhow::Context;
use clap::Args;
use fvp::bench::{
    run_sweep, write_outputs, write_tables, Benchmark, Peers, PlannedPoint, Progress, Results, Row,
    Status, Sweep,
};
use fvp::engine::time_step::StepReport;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args)]
pub struct BenchArgs {
    /// The sweep file (TOML), e.g. cases/bench/sweep.toml, or cases/bench/quick.toml for a short check.
    pub sweep: PathBuf,
    /// Where bench.csv, bench.md, pareto.png and bench.json go (default: runs/bench/<sweep name>/); a
    /// README.md there is left alone.
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
    /// Where the dam-break points' run folders go (default: runs/bench/<sweep name>/points/).
    #[arg(long)]
    pub runs: Option<PathBuf>,
    /// Folder holding the experiment manifests' data folders (default: data/ beside each manifest).
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
    /// List the points with their particle counts and steps, run nothing.
    #[arg(long, conflicts_with = "replot")]
    pub dry_run: bool,
    /// Redraw bench.csv, bench.md and pareto.png from the bench.json in the output folder, run nothing.
    #[arg(long)]
    pub replot: bool,
}

/// Progress on stderr: one line as a point starts and one as it ends, a bar in between; the tables
/// are saved after every point.
struct Lines<'a> {
    bar: Option<StageBar>,
    start: Instant,
    sweep_start: Instant,
    sweep: &'a Sweep,
    sweep_file: &'a Path,
    out: &'a Path,
    peers: Option<&'a Peers>,
}

fn what(p: &PlannedPoint) -> String {
    format!(
        "{} ({}, {}D, D = {} mm, {}, to {} s)",
        p.point.id,
        p.point.group.benchmark.name(),
        u8::from(p.case.dimension),
        fvp::bench::sweep::spacing_mm(p.point.spacing_m),
        p.point.time.describe(),
        p.point.group.end_time_s
    )
}

impl Progress for Lines<'_> {
    fn start(&mut self, k: usize, n: usize, p: &PlannedPoint) {
        eprintln!("[{k}/{n}] {}", what(p));
        let prefix = format!("[{k}/{n}]");
        let mut bar = StageBar::new(&prefix);
        bar.stage(&prefix, p.point.group.end_time_s);
        self.bar = Some(bar);
        self.start = Instant::now();
    }

    fn step(&mut self, rep: &StepReport) {
        if let Some(b) = &mut self.bar {
            b.step(rep);
        }
    }

    fn done(&mut self, k: usize, n: usize, rows: &[Row]) {
        if let Some(b) = self.bar.take() {
            b.finish();
        }
        let row = &rows[k - 1];
        let how = match &row.status {
            Status::Ok => "ok".to_string(),
            Status::Stopped {
                why,
                time_s,
                reason,
            } => format!("{why} at t = {time_s:.4} s ({reason})"),
            Status::Error { reason } => format!("error: {reason}"),
        };
        let error = fvp::bench::MEASURES
            .iter()
            .filter(|m| m.benchmark == row.benchmark)
            .filter_map(|m| (m.value)(row).map(|v| format!("{} {v:.3e}", m.key)))
            .collect::<Vec<_>>()
            .join(", ");
        eprintln!(
            "[{k}/{n}] {}: {how}; {} steps, wall {:.1} s (+{:.1} s analysis), {:.3e} particle-steps/s, CG {:.1}; {error}",
            row.point,
            row.steps,
            row.wall_time_s,
            (self.start.elapsed().as_secs_f64() - row.wall_time_s).max(0.0),
            row.particle_steps_per_s,
            row.mean_iterations
        );
        let so_far = Results::here(
            self.sweep,
            self.sweep_file,
            n,
            rows.to_vec(),
            self.sweep_start.elapsed().as_secs_f64(),
        );
        if let Err(e) = write_tables(self.out, &so_far, self.peers) {
            eprintln!("warning: cannot save the tables so far: {e}");
        }
    }
}

fn dry_run(points: &[PlannedPoint]) -> anyhow::Result<()> {
    outln!(
        "{} point{}:",
        points.len(),
        if points.len() == 1 { "" } else { "s" }
    );
    for (k, p) in points.iter().enumerate() {
        let scene = fvp::engine::scene::Scene::build(&p.case.layout());
        let fluid = scene.particles.fluid_count();
        let end = p.point.group.end_time_s;
        let steps = match p.point.time {
            fvp::bench::TimeChoice::Fixed { dt_s } => format!("{:.0} steps", (end / dt_s).ceil()),
            fvp::bench::TimeChoice::Courant { .. } => format!(
                "at least {:.0} steps (dt <= {:e} s)",
                (end / p.case.time.dt_max_s).ceil(),
                p.case.time.dt_max_s
            ),
        };
        outln!(
            "  [{}/{}] {}: {} fluid + {} wall particles, {steps}",
            k + 1,
            points.len(),
            what(p),
            fluid,
            scene.particles.len() - fluid
        );
    }
    Ok(())
}

/// The peers file the sweep names, read before anything runs (a bad one fails at once); none when the
/// sweep names none or the file is not there (peers are optional: one line says so).
fn peers_of(sweep: &Sweep, sweep_file: &Path) -> anyhow::Result<Option<Peers>> {
    let Some(path) = sweep.peers_file(sweep_file) else {
        return Ok(None);
    };
    if !path.exists() {
        eprintln!(
            "peers file {} not found (`peers` of {}): no peers panels",
            path.display(),
            sweep_file.display()
        );
        return Ok(None);
    }
    Ok(Some(Peers::read(&path)?))
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    let sweep = Sweep::load(&a.sweep)?;
    let peers = peers_of(&sweep, &a.sweep)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs/bench").join(&sweep.name));
    if a.replot {
        let res = Results::read(&out)?;
        let files = write_outputs(&out, &res, peers.as_ref())?;
        outln!(
            "redrew {}, {} and {} from {}",
            files.csv.display(),
            files.markdown.display(),
            files.png.display(),
            files.json.display()
        );
        return Ok(());
    }
    let points = sweep.plan(&a.sweep)?;
    if a.dry_run {
        return dry_run(&points);
    }
    let runs = a
        .runs
        .clone()
        .unwrap_or_else(|| Path::new("runs/bench").join(&sweep.name).join("points"));
    if points
        .iter()
        .any(|p| p.point.group.benchmark == Benchmark::DamBreak)
    {
        std::fs::create_dir_all(&runs)
            .with_context(|| format!("cannot create the runs folder {}", runs.display()))?;
    }
    let start = Instant::now();
    let mut progress = Lines {
        bar: None,
        start: Instant::now(),
        sweep_start: start,
        sweep: &sweep,
        sweep_file: &a.sweep,
        out: &out,
        peers: peers.as_ref(),
    };
    let rows = run_sweep(&points, &runs, a.data_dir.as_deref(), &mut progress);
    let res = Results::here(
        &sweep,
        &a.sweep,
        points.len(),
        rows,
        start.elapsed().as_secs_f64(),
    );
    let files = write_outputs(&out, &res, peers.as_ref())?;
    let ok = res.rows.iter().filter(|r| r.status.is_ok()).count();
    outln!(
        "bench {}: {} points ({ok} reached their end) in {:.0} s; wrote {}, {}, {} and {}",
        sweep.name,
        res.rows.len(),
        res.sweep_wall_s,
        files.markdown.display(),
        files.csv.display(),
        files.png.display(),
        files.json.display()
    );
    Ok(())
}
