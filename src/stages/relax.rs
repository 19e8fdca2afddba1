//! The still-water relaxation (section 4.1 of Hibi et al.): water held behind the gate settles from the
//! lattice to hydrostatic equilibrium; the settled layout becomes the dam break's initial state.
//!
//! No measure that changes the settled state is used: the case's own time step, no damping. The run stops
//! by the case's stop rule ([`crate::case::RelaxSpec`]).

use crate::case::{Case, RunError};
use crate::engine::model::{Dimension, Layout};
use crate::engine::scene::{Kind, Particles, Scene};
use crate::engine::time_step::{Simulation, StepReport};
use serde::{Deserialize, Deserializer, Serialize};

/// Reads a figure that the summary wrote as `null` because it was not finite (serde_json writes NaN and
/// infinities so) back as NaN.
pub(crate) fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Least-squares fit p = a + b z over the fluid particles (Fig. 11 of the paper).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Hydrostatic {
    /// rho g h with h the water depth of the block (fluid volume over its footprint), Pa.
    #[serde(deserialize_with = "nan_if_null")]
    pub expected_bottom_pa: f64,
    /// The fit evaluated at the floor (z = 0), Pa.
    #[serde(deserialize_with = "nan_if_null")]
    pub fit_bottom_pa: f64,
    /// |fit - expected| / expected.
    #[serde(deserialize_with = "nan_if_null")]
    pub rel_error: f64,
    /// -(dp/dz) / (rho g).
    #[serde(deserialize_with = "nan_if_null")]
    pub slope_rel: f64,
    /// RMS of the particle pressures about the fit, Pa.
    #[serde(deserialize_with = "nan_if_null")]
    pub residual_rms_pa: f64,
    /// The water depth h used, m.
    pub depth_m: f64,
}

/// Fits p against z over fluid particles and compares with rho g h.
pub fn hydrostatic_fit(sim: &Simulation, depth: f64) -> Hydrostatic {
    let p = &sim.scene.particles;
    let (mut n, mut sz, mut sp, mut szz, mut szp) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i].is_fluid() {
            let (z, q) = (p.pos[i][2], p.pressure[i]);
            n += 1.0;
            sz += z;
            sp += q;
            szz += z * z;
            szp += z * q;
        }
    }
    let var = n * szz - sz * sz;
    let b = if var > 0.0 {
        (n * szp - sz * sp) / var
    } else {
        0.0
    };
    let a = (sp - b * sz) / n.max(1.0);
    let mut ss = 0.0;
    for i in 0..p.len() {
        if p.kind[i].is_fluid() {
            let e = p.pressure[i] - (a + b * p.pos[i][2]);
            ss += e * e;
        }
    }
    let rg = sim.params.fluid.rho * sim.params.fluid.g;
    let expected = rg * depth;
    Hydrostatic {
        expected_bottom_pa: expected,
        fit_bottom_pa: a,
        rel_error: (a - expected).abs() / expected,
        slope_rel: -b / rg,
        residual_rms_pa: (ss / n.max(1.0)).sqrt(),
        depth_m: depth,
    }
}

/// Water depth h of the layout's first water block: fluid volume over the block's footprint.
pub fn water_depth(layout: &Layout, scene: &Scene) -> f64 {
    let d = scene.spacing;
    let b = &layout.water[0];
    // The block's footprint in the lattice's periods (Scene::period: D on the cubic lattice).
    let [sx, sy, _] = scene.period;
    let cells = |r: [f64; 2], s: f64| ((r[1] / s).round() - (r[0] / s).round()).max(1.0);
    let nx = cells(b.x, sx);
    let (v, area) = match layout.dim {
        Dimension::Three => (d * d * d, nx * cells(b.y, sy) * sx * sy),
        Dimension::Two => (d * d, nx * sx),
    };
    scene.particles.fluid_count() as f64 * v / area
}

/// One sample of the relaxation's history.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RelaxSample {
    pub report_time_s: f64,
    pub dt_s: f64,
    pub iterations: usize,
    pub residual: f64,
    pub kinetic_energy_j: f64,
    pub max_speed_mps: f64,
    /// Fitted bottom pressure, Pa.
    pub fit_bottom_pa: f64,
    /// Pressure of the fluid particle nearest the floor at the block's centre (Fig. 10), Pa.
    pub bottom_particle_pa: f64,
    pub active_walls: usize,
}

/// The outcome of a relaxation.
pub struct RelaxOutcome {
    pub sim: Simulation,
    pub history: Vec<RelaxSample>,
    pub settled: bool,
    /// Why it stopped, in words.
    pub stop_reason: String,
    pub hydrostatic: Hydrostatic,
    /// Hydrostatic fit after the first step (how far a single projection gets).
    pub first_step: Option<Hydrostatic>,
    /// The error that stopped the run early, if any: the history up to it is kept.
    pub error: Option<RunError>,
}

/// Runs the relaxation of a case; `on_step` sees every step (progress display). A run that fails
/// (instability, solver failure) still returns its history, with the error in [`RelaxOutcome::error`].
pub fn relax(case: &Case, mut on_step: impl FnMut(&StepReport, &Simulation)) -> RelaxOutcome {
    let layout = case.layout();
    let scene = Scene::build(&layout);
    let depth = water_depth(&layout, &scene);
    let centre = {
        let b = &layout.water[0];
        [
            0.5 * (b.x[0] + b.x[1]),
            if layout.dim == Dimension::Three {
                0.5 * (b.y[0] + b.y[1])
            } else {
                0.0
            },
        ]
    };
    let mut sim = Simulation::new(case.relax_params(), scene);
    let spec = &case.relax;
    sim.set_damping(spec.damping_per_s);
    let mut history: Vec<RelaxSample> = Vec::new();
    let mut first_step = None;
    let kg =
        (sim.scene.particles.fluid_count() as f64) * sim.params.fluid.rho * sim.geometry.volume;
    let mut error = None;
    let (settled, stop_reason) = loop {
        let rep = match sim.step() {
            Ok(r) => r,
            Err(e) => {
                let e = RunError(e);
                let msg = e.to_string();
                error = Some(e);
                break (false, format!("stopped: {msg}"));
            }
        };
        let fit = hydrostatic_fit(&sim, depth);
        if first_step.is_none() {
            first_step = Some(fit);
        }
        history.push(RelaxSample {
            report_time_s: rep.time,
            dt_s: rep.dt,
            iterations: rep.pressure.iterations,
            residual: rep.pressure.residual,
            kinetic_energy_j: rep.kinetic_energy,
            max_speed_mps: rep.max_speed,
            fit_bottom_pa: fit.fit_bottom_pa,
            bottom_particle_pa: bottom_particle_pressure(&sim, centre),
            active_walls: rep.active_walls,
        });
        on_step(&rep, &sim);
        if sim.time >= spec.min_time_s {
            let since = sim.time - spec.window_s;
            let window: Vec<&RelaxSample> = history
                .iter()
                .filter(|s| s.report_time_s >= since)
                .collect();
            let ke = window
                .iter()
                .map(|s| s.kinetic_energy_j)
                .fold(0.0, f64::max)
                / kg;
            let (lo, hi) = window.iter().fold((f64::MAX, f64::MIN), |(a, b), s| {
                (a.min(s.fit_bottom_pa), b.max(s.fit_bottom_pa))
            });
            let dp = (hi - lo) / fit.fit_bottom_pa.abs().max(1e-300);
            if ke <= spec.kinetic_energy_jpkg && dp <= spec.pressure_change_rel {
                break (
                    true,
                    format!(
                        "settled at t = {:.4} s: kinetic energy {:.2e} J/kg <= {:.2e}, bottom-pressure change {:.2e} <= {:.2e} over the last {} s",
                        sim.time, ke, spec.kinetic_energy_jpkg, dp, spec.pressure_change_rel, spec.window_s
                    ),
                );
            }
            if sim.time >= spec.end_time_s - 1e-12 {
                break (
                    false,
                    format!(
                        "end time {} s reached before settling: kinetic energy {:.2e} J/kg (threshold {:.2e}), bottom-pressure change {:.2e} (threshold {:.2e})",
                        spec.end_time_s, ke, spec.kinetic_energy_jpkg, dp, spec.pressure_change_rel
                    ),
                );
            }
        }
    };
    let hydrostatic = hydrostatic_fit(&sim, depth);
    RelaxOutcome {
        sim,
        history,
        settled,
        stop_reason,
        hydrostatic,
        first_step,
        error,
    }
}

/// Pressure of the fluid particle nearest the floor below a point (x, y).
fn bottom_particle_pressure(sim: &Simulation, at: [f64; 2]) -> f64 {
    let p = &sim.scene.particles;
    let d = sim.scene.spacing;
    let mut best = (f64::MAX, 0.0);
    for i in 0..p.len() {
        let x = &p.pos[i];
        if p.kind[i].is_fluid() && x[2] < d {
            let r2 = (x[0] - at[0]).powi(2) + (x[1] - at[1]).powi(2);
            if r2 < best.0 {
                best = (r2, p.pressure[i]);
            }
        }
    }
    best.1
}

/// Counts of the scene's particles.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ParticleCounts {
    pub fluid: usize,
    pub wall: usize,
}

impl ParticleCounts {
    /// The counts of `p`: fluid, and the rest (walls, obstacles and the gate while it is there).
    pub fn of(p: &Particles) -> ParticleCounts {
        let fluid = p.fluid_count();
        ParticleCounts {
            fluid,
            wall: p.len() - fluid,
        }
    }
}

/// Size and speed of a run: the keys relax.json and simulate.json share.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct RunFigures {
    pub particles: ParticleCounts,
    pub steps: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// (fluid + active wall particles) x steps / wall time.
    #[serde(deserialize_with = "nan_if_null")]
    pub particle_steps_per_s: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub fluid_particle_steps_per_s: f64,
}

impl RunFigures {
    /// The figures of `sim` after `wall_time_s` of wall-clock time.
    pub fn of(sim: &Simulation, wall_time_s: f64) -> RunFigures {
        RunFigures {
            particles: ParticleCounts::of(&sim.scene.particles),
            steps: sim.steps,
            sim_time_s: sim.time,
            wall_time_s,
            particle_steps_per_s: sim.unknown_steps as f64 / wall_time_s,
            fluid_particle_steps_per_s: sim.fluid_steps as f64 / wall_time_s,
        }
    }
}

/// Solver figures of a run.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct SolverSummary {
    pub mean_iterations: f64,
    pub max_iterations: usize,
    pub max_residual: f64,
}

/// Share of the wall time of the steps spent in each phase.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct TimeSplit {
    pub neighbours: f64,
    pub pairs: f64,
    pub assembly: f64,
    pub solve: f64,
    pub update: f64,
}

impl TimeSplit {
    pub fn of(t: &crate::engine::time_step::PhaseTimes) -> TimeSplit {
        let total = t.total().as_secs_f64().max(1e-300);
        TimeSplit {
            neighbours: t.neighbours.as_secs_f64() / total,
            pairs: t.pairs.as_secs_f64() / total,
            assembly: t.assembly.as_secs_f64() / total,
            solve: t.solve.as_secs_f64() / total,
            update: t.update.as_secs_f64() / total,
        }
    }
}

/// relax.json (docs/architecture.md, "Stage summaries").
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RelaxSummary {
    pub case: String,
    pub dimension: u8,
    pub spacing_m: f64,
    /// Tank inner extents after snapping to the lattice (x, y, z), m.
    pub tank_snapped_m: [f64; 3],
    #[serde(flatten)]
    pub run: RunFigures,
    pub settled: bool,
    pub stop_reason: String,
    /// What the relaxation did beyond the plain method.
    pub measures: String,
    pub hydrostatic: Hydrostatic,
    pub first_step_hydrostatic: Option<Hydrostatic>,
    pub max_speed_mps: f64,
    pub escaped: usize,
    pub solver: SolverSummary,
    pub mean_active_walls: f64,
    pub time_split: TimeSplit,
    pub neighbour_rebuilds: u64,
    pub threads: usize,
}

impl RelaxOutcome {
    /// The stage summary, given the wall time of the whole stage.
    pub fn summary(&self, case: &Case, wall_time_s: f64) -> RelaxSummary {
        let sim = &self.sim;
        let p = &sim.scene.particles;
        let its: Vec<usize> = self.history.iter().map(|s| s.iterations).collect();
        let outside = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid() && !sim.scene.in_tank(&p.pos[i]))
            .count();
        RelaxSummary {
            case: case.name.clone(),
            dimension: case.dimension.into(),
            spacing_m: sim.scene.spacing,
            tank_snapped_m: sim.scene.snapped,
            run: RunFigures::of(sim, wall_time_s),
            settled: self.settled,
            stop_reason: self.stop_reason.clone(),
            measures: format!(
                "{} ({:?} policy, dt = {} s); {}; method: {}",
                if case.relax.time.is_some() {
                    "the relaxation's own time step, [relax.time]"
                } else {
                    "the case's own time step"
                },
                case.relax_time().policy,
                case.relax_time().dt_s,
                if case.relax.damping_per_s > 0.0 {
                    format!("velocity damping {} 1/s", case.relax.damping_per_s)
                } else {
                    "no damping".to_string()
                },
                case.method.in_words(|k, v| format!("method.{k} = {v}"))
            ),
            hydrostatic: self.hydrostatic,
            first_step_hydrostatic: self.first_step,
            max_speed_mps: self.history.last().map(|s| s.max_speed_mps).unwrap_or(0.0),
            escaped: sim.escaped + outside,
            solver: SolverSummary {
                mean_iterations: its.iter().sum::<usize>() as f64 / its.len().max(1) as f64,
                max_iterations: its.iter().copied().max().unwrap_or(0),
                max_residual: self.history.iter().map(|s| s.residual).fold(0.0, f64::max),
            },
            mean_active_walls: self
                .history
                .iter()
                .map(|s| s.active_walls as f64)
                .sum::<f64>()
                / self.history.len().max(1) as f64,
            time_split: TimeSplit::of(&sim.times),
            neighbour_rebuilds: sim.rebuilds(),
            threads: rayon::current_num_threads(),
        }
    }
}

/// What can stop the relax stage from writing its files.
#[derive(Debug, thiserror::Error)]
pub enum RelaxError {
    #[error("{0} exists already: pass --force to replace it, or -o DIR to write elsewhere")]
    Exists(String),
    #[error("cannot write {path}: {cause}")]
    Io { path: String, cause: std::io::Error },
    #[error(transparent)]
    Archive(#[from] crate::io::archive::ArchiveError),
    #[error(transparent)]
    Lock(#[from] crate::io::lock::LockError),
    #[error(transparent)]
    Size(#[from] crate::stages::size::SizeError),
}

/// A relaxation written to its folder.
pub struct RelaxRun {
    pub outcome: RelaxOutcome,
    pub summary: RelaxSummary,
    pub h5: std::path::PathBuf,
    pub json: std::path::PathBuf,
}

/// The relax stage: relaxes `case` and writes `dir/relax.h5` (the settled layout in `/Step#0`, the walls
/// in `/static`, the history in `/series`) and `dir/relax.json`. The archive is written under a
/// temporary name and renamed when complete, so relax.h5 is never half-written. A relaxation that
/// stopped early (instability) is still written, with its error in `outcome.error`.
pub fn relax_to_dir(
    case: &Case,
    text: &str,
    dir: &std::path::Path,
    force: bool,
    on_step: impl FnMut(&StepReport, &Simulation),
) -> Result<RelaxRun, RelaxError> {
    use crate::io::archive::{ArchiveWriter, Provenance};
    let _lock = crate::io::lock::RunLock::acquire(dir)?;
    crate::stages::size::check_fits(case)?;
    let h5 = dir.join("relax.h5");
    if h5.exists() && !force {
        return Err(RelaxError::Exists(h5.display().to_string()));
    }
    let io = |p: &std::path::Path| {
        let path = p.display().to_string();
        move |cause| RelaxError::Io { path, cause }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let start = std::time::Instant::now();
    let outcome = relax(case, on_step);
    let summary = outcome.summary(case, start.elapsed().as_secs_f64());
    let summary_json = serde_json::to_string_pretty(&summary).expect("plain data serialises");
    let tmp = dir.join("relax.h5.tmp");
    let written = (|| -> Result<(), RelaxError> {
        let mut w = ArchiveWriter::create(
            &tmp,
            "fvp-relax",
            case.dimension.into(),
            text,
            &Provenance::here(None),
        )?;
        let p = &outcome.sim.scene.particles;
        w.write_static(p, false)?;
        w.write_step(
            outcome.sim.time,
            outcome.sim.steps,
            case.relax_time().dt_s,
            p,
            |k| k == Kind::Fluid || k == Kind::Gate,
        )?;
        let h = &outcome.history;
        let col = |f: &dyn Fn(&RelaxSample) -> f64| h.iter().map(f).collect::<Vec<f64>>();
        w.write_series(&[
            ("time", "s", col(&|s| s.report_time_s)),
            ("dt", "s", col(&|s| s.dt_s)),
            ("solver_iterations", "1", col(&|s| s.iterations as f64)),
            ("solver_residual", "1", col(&|s| s.residual)),
            ("kinetic_energy", "J", col(&|s| s.kinetic_energy_j)),
            ("max_speed", "m/s", col(&|s| s.max_speed_mps)),
            ("fit_bottom_pressure", "Pa", col(&|s| s.fit_bottom_pa)),
            (
                "bottom_particle_pressure",
                "Pa",
                col(&|s| s.bottom_particle_pa),
            ),
        ])?;
        w.root_attr("summary_json", &summary_json)?;
        Ok(())
    })();
    if let Err(e) = written {
        // A relax file is whole or absent: the half-written temporary goes.
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, &h5).map_err(io(&h5))?;
    let json = dir.join("relax.json");
    std::fs::write(&json, summary_json + "\n").map_err(io(&json))?;
    Ok(RelaxRun {
        outcome,
        summary,
        h5,
        json,
    })
}
