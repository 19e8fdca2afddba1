//! The dam break (section 4.2 of Hibi et al.): from the settled still-water layout (or the lattice), the
//! gate opens by its lift law and the run is archived as it goes — snapshots at the case's interval, every
//! probe and diagnostic at every step, `probes.csv` beside the archive — so that an interrupted run (Ctrl-C,
//! SIGTERM, a kill, a full disk, an instability) keeps everything computed up to its last checkpoint and
//! `--resume` continues it from there ([`files`] says in which order the files are written).

mod files;

use crate::case::{Case, RunError};
use crate::engine::scene::{Kind, Particles, Scene};
use crate::engine::time_step::{Simulation, StepReport};
use crate::io::archive::{ArchiveError, Provenance, RunCounts};
use crate::io::lock::{LockError, RunLock};
use crate::probes::{Probe, ProbeSet};
use crate::stages::relax::{ParticleCounts, RunFigures, TimeSplit};
use crate::stages::size::SizeError;
use files::{RunFiles, MAX_PENDING_ROWS};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SimulateError {
    #[error("{path} exists already: pass --force to replace it, or -o DIR to write elsewhere")]
    Exists { path: String },
    #[error(
        "relax file {path} does not match the case: {what} differ; run `fvp relax` on this case, or pass \
         the matching --from file"
    )]
    Mismatch { path: String, what: String },
    #[error("relax file {path}: {message}")]
    BadRelax { path: String, message: String },
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error(transparent)]
    Lock(#[from] LockError),
    #[error(transparent)]
    Size(#[from] SizeError),
    #[error("cannot index the archive for ParaView: {0}")]
    Xdmf(String),
    #[error("cannot resume {path}: {why}")]
    Resume { path: String, why: String },
    #[error(
        "disk full writing {path} ({detail}); the run is kept to its last snapshot: free some space, \
         then continue it with --resume"
    )]
    DiskFull { path: String, detail: String },
}

impl SimulateError {
    /// A full disk met by a write (rather than foreseen before a checkpoint), in the same words.
    fn or_disk_full(self) -> SimulateError {
        match self {
            SimulateError::Archive(ArchiveError::DiskFull { path }) => SimulateError::DiskFull {
                path,
                detail: "a write failed".into(),
            },
            other => other,
        }
    }
}

/// Where a run reads and writes.
#[derive(Debug, Clone)]
pub struct SimulateOptions {
    pub out_dir: PathBuf,
    /// The relax file to start from; `None` starts from the lattice.
    pub from: Option<PathBuf>,
    /// Replace an existing run.h5.
    pub force: bool,
    /// Continue the run in the folder from its last complete snapshot.
    pub resume: bool,
    /// Move the fluid of the start layout first (repeated trials, `crate::stages::trials`).
    pub perturb: Option<crate::stages::perturbation::Perturbation>,
}

/// Peak and first rise of a probe's series; values in the probe's `units`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeFigures {
    /// Largest value, in `units` (Pa for a pressure sensor, m for gauges and the front); written as
    /// `peak_pa` before it meant any unit.
    #[serde(alias = "peak_pa")]
    pub peak: f64,
    pub peak_time_s: f64,
    /// First time the value exceeds 10 % of its peak (None if the probe stayed at or below 0).
    pub first_rise_time_s: Option<f64>,
    pub units: String,
}

/// simulate.json (docs/architecture.md, "Stage summaries").
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SimulateSummary {
    pub case: String,
    pub dimension: u8,
    pub spacing_m: f64,
    pub tank_snapped_m: [f64; 3],
    /// "relax file PATH (sha256 ...)" or "lattice".
    pub initial_layout: String,
    pub gate: String,
    /// The scene at the start of the run (`particles`: the gate included while it is there) and the
    /// run's size and speed.
    #[serde(flatten)]
    pub run: RunFigures,
    /// Time the lifted gate left the scene (out of the water's reach), s; None if it did not in this run
    /// (or had left before the snapshot a resumed run starts from).
    pub gate_left_s: Option<f64>,
    pub solver: SolverFigures,
    pub dt: DtFigures,
    pub escaped: usize,
    pub probes: BTreeMap<String, ProbeFigures>,
    /// Time the surge front reached the far wall (within one spacing), s.
    pub front: Option<f64>,
    pub snapshots: usize,
    pub interrupted: bool,
    pub error: Option<String>,
    pub time_split: TimeSplit,
    pub threads: usize,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct SolverFigures {
    pub mean_iterations: f64,
    pub max_iterations: usize,
    /// Unknowns held at p = 0 as bodies of water that touch no free surface (drops against a wall),
    /// summed over the steps (docs/method.md §4).
    #[serde(default)]
    pub held_at_ambient: u64,
    /// With `clip_solve = "active_set"`: unknowns held at p = 0 and the solves that added, summed over
    /// the steps (a resumed run counts from its resumption).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub held_negative: u64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub active_set_solves: u64,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct DtFigures {
    pub min_s: f64,
    pub max_s: f64,
}

/// The outcome of a run: its summary and, if it stopped early, why.
pub struct SimulateOutcome {
    pub summary: SimulateSummary,
    pub error: Option<RunError>,
}

/// Geometry of a case, for comparing a relax file with the case it is used for.
fn geometry_signature(c: &Case) -> Vec<(&'static str, String)> {
    let gate = c.gate.as_ref().map(|g| (g.x_m, g.height_m, g.layers));
    vec![
        ("dimension", format!("{:?}", c.dimension)),
        ("particles", format!("{:?}", c.particles)),
        ("tank", format!("{:?}", c.tank)),
        ("water blocks", format!("{:?}", c.water)),
        ("obstacles", format!("{:?}", c.obstacles)),
        ("gate position", format!("{gate:?}")),
        ("fluid", format!("{:?}", c.fluid)),
    ]
}

/// Everything a resumed run must share with the run it continues (all but the end time).
fn resume_signature(c: &Case) -> Vec<(&'static str, String)> {
    let mut v = geometry_signature(c);
    v.push(("gate", format!("{:?}", c.gate)));
    v.push(("method", format!("{:?}", c.method)));
    v.push(("solver", format!("{:?}", c.solver)));
    v.push(("time", format!("{:?}", c.time)));
    v.push(("probes", format!("{:?}", c.probes)));
    v.push((
        "snapshot interval",
        format!("{:?}", c.simulate.snapshot_interval_s),
    ));
    v
}

/// The keys whose signatures differ.
fn differences(a: &[(&'static str, String)], b: &[(&'static str, String)]) -> Vec<&'static str> {
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.1 != y.1)
        .map(|(x, _)| x.0)
        .collect()
}

/// Checks particles read from a file against the scene the case builds: the same walls, obstacles and
/// gate (or no gate, where it may have left), and no more fluid particles (splashes may have left).
fn check_counts(built: &Particles, read: &Particles, gate_may_be_gone: bool) -> Result<(), String> {
    let count = |p: &Particles, k: Kind| p.kind.iter().filter(|&&x| x == k).count();
    for (kind, name) in [(Kind::Wall, "wall"), (Kind::Obstacle, "obstacle")] {
        let (a, b) = (count(built, kind), count(read, kind));
        if a != b {
            return Err(format!(
                "it holds {b} {name} particles where the case builds {a}"
            ));
        }
    }
    let (gate, got) = (count(built, Kind::Gate), count(read, Kind::Gate));
    if got != gate && !(gate_may_be_gone && got == 0) {
        return Err(format!(
            "it holds {got} gate particles where the case builds {gate}"
        ));
    }
    let (fluid, got) = (built.fluid_count(), read.fluid_count());
    if got == 0 || got > fluid {
        return Err(format!(
            "it holds {got} fluid particles where the case builds {fluid} (at most that many, at least 1)"
        ));
    }
    Ok(())
}

/// Loads the settled layout of a relax file made for the same geometry; returns the file's hash.
fn load_relaxed(case: &Case, path: &Path, scene: &mut Scene) -> Result<String, SimulateError> {
    let ps = path.display().to_string();
    let bad = |message: String| SimulateError::BadRelax {
        path: ps.clone(),
        message,
    };
    let contents = crate::io::archive::inspect(path)?;
    if contents.format != "fvp-relax" || contents.steps.is_empty() {
        return Err(bad(format!(
            "format {:?} with {} steps: not a relax file",
            contents.format,
            contents.steps.len()
        )));
    }
    let theirs = Case::parse(&contents.case_text, &ps)
        .map_err(|e| bad(format!("its case does not parse: {e}")))?;
    let diff = differences(&geometry_signature(case), &geometry_signature(&theirs));
    if !diff.is_empty() {
        return Err(SimulateError::Mismatch {
            path: ps,
            what: diff.join(", "),
        });
    }
    let last = contents.steps.len() - 1;
    let particles = crate::io::archive::read_particles(path, last)?;
    check_counts(&scene.particles, &particles, false).map_err(bad)?;
    scene.particles = particles;
    crate::io::archive::file_hash(path)
        .map_err(|e| SimulateError::Archive(crate::io::hdf::io_error(path, &e, false)))
}

/// Running figures of the steps, for the summary.
struct Tally {
    iterations: usize,
    max_iterations: usize,
    dt_min: f64,
    dt_max: f64,
    /// Every probe's (time, value) rows.
    history: Vec<Vec<(f64, f64)>>,
}

impl Tally {
    fn new(probes: usize) -> Tally {
        Tally {
            iterations: 0,
            max_iterations: 0,
            dt_min: f64::MAX,
            dt_max: 0.0,
            history: vec![Vec::new(); probes],
        }
    }

    fn add(&mut self, dt: f64, iterations: usize) {
        self.iterations += iterations;
        self.max_iterations = self.max_iterations.max(iterations);
        self.dt_min = self.dt_min.min(dt);
        self.dt_max = self.dt_max.max(dt);
    }
}

/// A run under way: the simulation, its probes, its files, and where the next snapshot falls.
struct Run {
    sim: Simulation,
    probes: Vec<Probe>,
    probe_set: ProbeSet,
    files: RunFiles,
    tally: Tally,
    /// Index of the next snapshot: it is due at `next_snapshot * snapshot_interval_s`.
    next_snapshot: usize,
    initial_layout: String,
    start_counts: ParticleCounts,
}

/// Runs the dam break of `case`; `stop` ends it early (Ctrl-C, SIGTERM) with everything written.
pub fn simulate(
    case: &Case,
    case_text: &str,
    opts: &SimulateOptions,
    stop: &AtomicBool,
    mut on_step: impl FnMut(&StepReport, &Simulation),
) -> Result<SimulateOutcome, SimulateError> {
    let start = Instant::now();
    let _lock = RunLock::acquire(&opts.out_dir)?;
    crate::stages::size::check_fits(case)?;
    let h5 = opts.out_dir.join("run.h5");
    if h5.exists() && !opts.force && !opts.resume {
        return Err(SimulateError::Exists {
            path: h5.display().to_string(),
        });
    }
    let mut run = if opts.resume {
        resume(case, opts)?
    } else {
        begin(case, case_text, opts)?
    };
    match run_steps(case, &mut run, stop, &mut on_step) {
        Ok(end) => finish(case, opts, run, end, start),
        Err(e) => Err(abandon(run, opts, e)),
    }
}

/// A new run: the scene from the relax file (or the lattice), the gate as its law starts, new files.
fn begin(case: &Case, case_text: &str, opts: &SimulateOptions) -> Result<Run, SimulateError> {
    let mut scene = Scene::build(&case.layout());
    let (initial_layout, parent) = match &opts.from {
        Some(p) => {
            let hash = load_relaxed(case, p, &mut scene)?;
            (
                format!("relax file {} (sha256 {hash})", p.display()),
                Some((p.display().to_string(), hash)),
            )
        }
        None => ("lattice (no relax file)".to_string(), None),
    };
    let initial_layout = match &opts.perturb {
        Some(p) => {
            p.apply(&mut scene.particles, scene.spacing, scene.dim);
            format!("{initial_layout}; {}", p.describe())
        }
        None => initial_layout,
    };
    let probes = snapped_probes(case);
    let mut sim = Simulation::new(case.params(), scene);
    // The gate: removed at once, or lifted by its law as the run goes.
    if let Some((lift, top)) = case.gate_motion() {
        sim.open_gate(lift, top);
    }
    let prov = Provenance::here(parent);
    let files = RunFiles::create(
        &opts.out_dir,
        case,
        case_text,
        &prov,
        &sim.scene.particles,
        &probes,
    )?;
    Ok(assemble(
        sim,
        probes,
        files,
        Tally::new(0),
        1,
        initial_layout,
    ))
}

/// The case's probes as snapped onto the walls' faces, each move said as a warning.
fn snapped_probes(case: &Case) -> Vec<Probe> {
    let (probes, moved) = case.probes_snapped();
    for w in moved {
        eprintln!("warning: {w}");
    }
    probes
}

/// The parts of a run, new or resumed.
fn assemble(
    sim: Simulation,
    probes: Vec<Probe>,
    files: RunFiles,
    mut tally: Tally,
    next_snapshot: usize,
    initial_layout: String,
) -> Run {
    let geometry = sim.geometry;
    let probe_set = ProbeSet::new(probes.clone(), &sim.scene.particles, &geometry);
    for w in probe_set.warnings() {
        eprintln!("warning: {w}");
    }
    tally.history.resize(probes.len(), Vec::new());
    Run {
        start_counts: ParticleCounts::of(&sim.scene.particles),
        sim,
        probes,
        probe_set,
        files,
        tally,
        next_snapshot,
        initial_layout,
    }
}

/// Continues the run of `opts.out_dir` from its last consistent snapshot (see [`files`]), with probes.csv
/// written again from the archive.
fn resume(case: &Case, opts: &SimulateOptions) -> Result<Run, SimulateError> {
    let h5 = opts.out_dir.join("run.h5");
    let why = |why: String| SimulateError::Resume {
        path: h5.display().to_string(),
        why,
    };
    if !h5.exists() {
        return Err(why(format!(
            "{} holds no run.h5, so there is no run to resume; start it without --resume",
            opts.out_dir.display()
        )));
    }
    let c = crate::io::archive::inspect(&h5)?;
    if c.format != "fvp-run" {
        return Err(why(format!("it is an {:?} archive, not a run", c.format)));
    }
    let theirs = Case::parse(&c.case_text, &h5.display().to_string())
        .map_err(|e| why(format!("its case does not parse: {e}")))?;
    let differ = differences(&resume_signature(case), &resume_signature(&theirs));
    if !differ.is_empty() {
        return Err(why(format!(
            "the case differs in {} (only simulate.end_time_s may change on resume)",
            differ.join(", ")
        )));
    }
    let mut scene = Scene::build(&case.layout());
    let probes = snapped_probes(case);
    let end = case.simulate.end_time_s;
    // The snapshot grid of the uninterrupted run: snapshot k is due at k * interval. A state written
    // at an interruption (or at the end) lies before its grid point; the run restarts from the grid
    // snapshot before it, whose step the uninterrupted run also began afresh (run_steps).
    let interval = case.simulate.snapshot_interval_s;
    let on_grid = |k: usize, t: f64| t >= k as f64 * interval - 1e-9;
    let mut restart_state = None;
    let (files, restart) = RunFiles::reopen(
        &opts.out_dir,
        &probes,
        on_grid,
        |index, _, latest| {
            if latest >= end - 1e-12 {
                return Err(why(format!(
                    "the run is already at t = {latest} s and simulate.end_time_s is {end} s; raise \
                     simulate.end_time_s in the case to continue it"
                )));
            }
            let mut p = crate::io::archive::read_particles(&h5, index)?;
            check_counts(&scene.particles, &p, true)
                .map_err(|m| why(format!("/Step#{index}: {m}")))?;
            let state = crate::io::archive::read_restart_state(&h5, index)?;
            if let Some(s) = &state {
                s.apply_pressure(&mut p)
                    .map_err(|m| why(format!("/Step#{index}/{m}")))?;
            }
            restart_state = Some((p, state));
            Ok(())
        },
    )?;
    let (particles, state) = restart_state.expect("checked before the archive was cut");
    scene.particles = particles;
    let mut sim = Simulation::new(case.params(), scene);
    if let Some((lift, top)) = case.gate_motion() {
        sim.open_gate(lift, top);
    }
    sim.time = restart.time;
    sim.steps = restart.step;
    if let Some(s) = state {
        sim.set_previous_pressure(s.previous_by_id());
        if let Some(c) = s.counts {
            sim.escaped = c.escaped as usize;
            sim.pressure.held_at_ambient = c.held_at_ambient;
        }
    }
    let next = restart.index + 1;
    let mut tally = Tally::new(probes.len());
    for (dt, its) in restart.diagnostics[1].iter().zip(&restart.diagnostics[2]) {
        tally.add(*dt, *its as usize);
    }
    tally.history = restart.probe_rows;
    let layout = format!("resumed from {} at t = {:.5} s", h5.display(), restart.time);
    Ok(assemble(sim, probes, files, tally, next, layout))
}

/// The counts a snapshot keeps for a run resumed from it.
fn run_counts(sim: &Simulation) -> RunCounts {
    RunCounts {
        escaped: sim.escaped as u64,
        held_at_ambient: sim.pressure.held_at_ambient,
    }
}

/// How the time loop ended.
enum End {
    Finished,
    Interrupted,
    Failed(RunError),
}

/// The time loop: steps to the end time, each recorded, checkpoints at the snapshot grid.
fn run_steps(
    case: &Case,
    run: &mut Run,
    stop: &AtomicBool,
    on_step: &mut impl FnMut(&StepReport, &Simulation),
) -> Result<End, SimulateError> {
    let interval = case.simulate.snapshot_interval_s;
    let end = case.simulate.end_time_s;
    let mut values = Vec::new();
    while run.sim.time < end - 1e-12 {
        if stop.load(Ordering::Relaxed) {
            return Ok(End::Interrupted);
        }
        let rep = match run.sim.step() {
            Ok(r) => r,
            Err(e) => return Ok(End::Failed(RunError(e))),
        };
        run.tally.add(rep.dt, rep.pressure.iterations);
        run.probe_set
            .measure_into(&run.sim.scene.particles, &run.sim.geometry, &mut values);
        for (h, v) in run.tally.history.iter_mut().zip(&values) {
            h.push((rep.time, *v));
        }
        run.files.record(&rep, &values)?;
        if rep.time >= run.next_snapshot as f64 * interval - 1e-9 {
            let (p, prev) = (&run.sim.scene.particles, run.sim.previous_pressure());
            let counts = run_counts(&run.sim);
            run.files
                .checkpoint(Some((rep.time, rep.step, rep.dt, p, prev, counts)))?;
            run.next_snapshot += 1;
            // The next step starts as a run resumed from this snapshot does, so that one equals this.
            run.sim.start_afresh();
        } else if run.files.pending_rows() >= MAX_PENDING_ROWS {
            run.files.checkpoint(None)?;
        }
        on_step(&rep, &run.sim);
    }
    Ok(End::Finished)
}

/// A run stopped by an I/O error: nothing more is written past the last checkpoint (run.xdmf is
/// refreshed where the disk allows), and the error is returned.
fn abandon(mut run: Run, opts: &SimulateOptions, e: SimulateError) -> SimulateError {
    run.files.discard_pending();
    let h5 = run.files.h5.clone();
    drop(run);
    let _ = crate::io::xdmf::write_xdmf_for_archive(&h5, &opts.out_dir.join("run.xdmf"));
    e.or_disk_full()
}

/// The last checkpoint (the final state is a snapshot too, unless it was just written), run.xdmf
/// and simulate.json.
fn finish(
    case: &Case,
    opts: &SimulateOptions,
    mut run: Run,
    end: End,
    start: Instant,
) -> Result<SimulateOutcome, SimulateError> {
    let sim = &run.sim;
    let last = (sim.steps != run.files.last_snapshot_step).then_some((
        sim.time,
        sim.steps,
        case.time.dt_s,
        &sim.scene.particles,
        sim.previous_pressure(),
        run_counts(sim),
    ));
    if let Err(e) = run.files.checkpoint(last) {
        return Err(abandon(run, opts, e));
    }
    let h5 = run.files.h5.clone();
    let Run {
        sim,
        probes,
        files,
        tally,
        initial_layout,
        start_counts,
        ..
    } = run;
    let snapshots = files.close().map_err(SimulateError::or_disk_full)?;
    crate::io::xdmf::write_xdmf_for_archive(&h5, &opts.out_dir.join("run.xdmf"))
        .map_err(|e| SimulateError::Xdmf(e.to_string()))?;
    let (interrupted, error) = match end {
        End::Finished => (false, None),
        End::Interrupted => (true, None),
        End::Failed(e) => (false, Some(e)),
    };
    let figures = Figures {
        sim: &sim,
        dimension: case.dimension,
        probes: &probes,
        tally: &tally,
        start_counts,
        initial_layout,
        snapshots,
        interrupted,
        error: error.as_ref(),
    };
    let summary = figures.summary(case, start.elapsed().as_secs_f64());
    let json = opts.out_dir.join("simulate.json");
    let text = serde_json::to_string_pretty(&summary).expect("summary serialises") + "\n";
    std::fs::write(&json, text)
        .map_err(|e| SimulateError::Archive(crate::io::hdf::io_error(&json, &e, true)))
        .map_err(SimulateError::or_disk_full)?;
    Ok(SimulateOutcome { summary, error })
}

/// What the summary is made of.
struct Figures<'a> {
    sim: &'a Simulation,
    dimension: crate::engine::model::Dimension,
    probes: &'a [Probe],
    tally: &'a Tally,
    start_counts: ParticleCounts,
    initial_layout: String,
    snapshots: usize,
    interrupted: bool,
    error: Option<&'a RunError>,
}

impl Figures<'_> {
    /// Peak, peak time and first rise of each probe, and the time the front reached the far wall.
    fn probe_figures(&self) -> (BTreeMap<String, ProbeFigures>, Option<f64>) {
        let spacing = self.sim.scene.spacing;
        let mut figures = BTreeMap::new();
        let mut front = None;
        for (probe, h) in self.probes.iter().zip(&self.tally.history) {
            let (peak_time, peak) =
                h.iter().fold(
                    (0.0, f64::MIN),
                    |a, &(t, v)| if v > a.1 { (t, v) } else { a },
                );
            let first = if peak > 0.0 {
                h.iter().find(|&&(_, v)| v > 0.1 * peak).map(|&(t, _)| t)
            } else {
                None
            };
            if let Probe::Front(f) = probe {
                let reach = f.distance_to_wall(self.sim.scene.snapped, self.dimension) - spacing;
                front = front.or(h.iter().find(|&&(_, v)| v >= reach).map(|&(t, _)| t));
            }
            figures.insert(
                probe.name().to_string(),
                ProbeFigures {
                    peak: if h.is_empty() { 0.0 } else { peak },
                    peak_time_s: peak_time,
                    first_rise_time_s: first,
                    units: probe.units().to_string(),
                },
            );
        }
        (figures, front)
    }

    fn summary(&self, case: &Case, wall: f64) -> SimulateSummary {
        let (sim, tally) = (self.sim, self.tally);
        let p = &sim.scene.particles;
        let outside = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid() && !sim.scene.in_tank(&p.pos[i]))
            .count();
        let (probes, front) = self.probe_figures();
        let steps = sim.steps;
        let gate = match &case.gate {
            None => "none".to_string(),
            Some(g) => format!("{:?}", g.lift_law).to_lowercase(),
        };
        SimulateSummary {
            case: case.name.clone(),
            dimension: case.dimension.into(),
            spacing_m: sim.scene.spacing,
            tank_snapped_m: sim.scene.snapped,
            initial_layout: self.initial_layout.clone(),
            gate,
            run: RunFigures {
                particles: self.start_counts,
                ..RunFigures::of(sim, wall)
            },
            gate_left_s: sim.gate_left_at(),
            solver: SolverFigures {
                mean_iterations: tally.iterations as f64 / steps.max(1) as f64,
                max_iterations: tally.max_iterations,
                held_at_ambient: sim.pressure.held_at_ambient,
                held_negative: sim.pressure.held_negative,
                active_set_solves: sim.pressure.active_set_solves,
            },
            dt: DtFigures {
                min_s: if steps > 0 { tally.dt_min } else { 0.0 },
                max_s: tally.dt_max,
            },
            escaped: sim.escaped + outside,
            probes,
            front,
            snapshots: self.snapshots,
            interrupted: self.interrupted,
            error: self.error.map(|e| e.to_string()),
            time_split: TimeSplit::of(&sim.times),
            threads: rayon::current_num_threads(),
        }
    }
}
