//! The time loop: one fractional-step projection per step (docs/method.md §4), each phase a function
//! named for what it is in the method — the neighbour search, the pairs and their dS_ij (eq. 7), the
//! unknowns, the predictor with gravity and viscosity (eq. 5), the pressure Poisson system (eq. 6,
//! [`PressureSolve`]), the pressure-gradient corrector, the remedies, the advection — with the checks
//! that stop a run cleanly (non-finite values, a solver that does not converge) and the diagnostics.

mod diagnostics;
mod motion;
mod pairs;
mod pressure;
mod remedies;
#[cfg(test)]
mod tests;
mod viscosity;

pub use diagnostics::ProjectionDiagnostics;
pub use pressure::{PressureSolve, PressureSystem};

use crate::engine::method::{self, Geometry};
use crate::engine::model::{
    ClipSolve, Fluid, GradientForm, Method, PressureSource, SelfTerm, Solver, TimeStep,
    ViscosityScheme,
};
use crate::engine::neighbours::NeighbourSearch;
use crate::engine::scene::{Kind, Scene};
use crate::engine::solver::multigrid::MultigridOptions;
use crate::engine::solver::SolveStats;
use motion::GateMotion;
use pairs::PairTable;
use pressure::{Assembled, RowInputs, SolveInputs, Unknowns};
use rayon::prelude::*;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a run stopped before its end.
#[derive(Debug, Error)]
pub enum SimError {
    #[error("non-finite {what} at step {step} (t = {time:.5} s): the run is unstable; reduce the time step")]
    NonFinite {
        what: &'static str,
        step: u64,
        time: f64,
    },
    #[error(
        "the {which} solve did not converge at step {step} (t = {time:.5} s): {iterations} iterations, \
         relative residual {residual:.3e} above the tolerance; allow more iterations or reduce the time \
         step"
    )]
    SolverFailed {
        which: &'static str,
        step: u64,
        time: f64,
        iterations: usize,
        residual: f64,
    },
    #[error(
        "unstable at step {step} (t = {time:.5} s): a fluid particle moves at {speed:.3} m/s, above the \
         limit {limit:.3} m/s; reduce the time step or enable a method remedy"
    )]
    Unstable {
        step: u64,
        time: f64,
        speed: f64,
        limit: f64,
    },
    #[error("every fluid particle has left the tank by step {step} (t = {time:.5} s)")]
    NoFluid { step: u64, time: f64 },
}

/// Physical and numerical parameters of the loop. None of them depends on the spacing D, which the
/// scene owns.
#[derive(Debug, Clone)]
pub struct Params {
    /// r_e / D (eq. 9: 3.1).
    pub re_over_spacing: f64,
    pub fluid: Fluid,
    pub method: Method,
    pub solver: Solver,
    pub time: TimeStep,
    /// Verlet skin of the neighbour lists over D: 0.45. The lists are rebuilt once a particle has moved
    /// half of it (reports/performance/README.md weighs rebuilds against candidates).
    pub skin_over_spacing: f64,
    /// What the step leaves out because the scene does not need it (all on by default).
    pub skips: Skips,
    /// Settings of the multigrid preconditioner (`PreconditionerKind::Multigrid`).
    pub multigrid: MultigridOptions,
}

impl Params {
    /// The loop's parameters with the default skin, skips and multigrid settings.
    pub fn new(
        re_over_spacing: f64,
        fluid: Fluid,
        method: Method,
        solver: Solver,
        time: TimeStep,
    ) -> Params {
        Params {
            re_over_spacing,
            fluid,
            method,
            solver,
            time,
            skin_over_spacing: 0.45,
            skips: Skips::default(),
            multigrid: MultigridOptions::default(),
        }
    }

    /// The particle constants (eq. 8, 9) of a scene's spacing under these parameters.
    pub fn geometry_of(&self, scene: &Scene) -> Geometry {
        Geometry::on_lattice(
            scene.dim,
            scene.spacing,
            self.re_over_spacing,
            self.method.angle,
            scene.lattice,
        )
    }
}

/// Work the time loop skips because a scene does not need it. Every skip is exact: turning one off
/// changes the run time, not the result. They exist as switches so that benchmarks can measure what each
/// one saves (`examples/skip_savings.rs`); cases cannot turn them off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Skips {
    /// Wall particles farther than r_e + skin from every fluid particle get no neighbour list, no pair
    /// geometry and no unknown (docs/architecture.md: walls that never see fluid cost nothing per step).
    pub far_walls: bool,
    /// With nu = 0 the viscous term is not evaluated (it would add zero).
    pub inviscid_viscosity: bool,
    /// The pair geometry of two fixed particles (walls, obstacles) is computed once per neighbour-list
    /// rebuild instead of every step.
    pub fixed_pairs: bool,
}

impl Default for Skips {
    fn default() -> Self {
        Skips {
            far_walls: true,
            inviscid_viscosity: true,
            fixed_pairs: true,
        }
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepReport {
    pub step: u64,
    /// Time at the end of the step, s.
    pub time: f64,
    pub dt: f64,
    pub pressure: SolveStats,
    /// Viscosity solve (implicit scheme only).
    pub viscosity_iterations: usize,
    /// Kinetic energy of the fluid, J.
    pub kinetic_energy: f64,
    pub max_speed: f64,
    /// Unknowns of the pressure system: fluid plus active wall particles.
    pub unknowns: usize,
    pub active_walls: usize,
    pub fluid: usize,
    /// Fluid particles currently outside the tank's inner box (crossed a wall).
    pub outside: usize,
    pub rebuilt: bool,
}

/// Wall-clock time spent in each phase of the step.
#[derive(Debug, Clone, Copy, Default)]
pub struct PhaseTimes {
    pub neighbours: Duration,
    pub pairs: Duration,
    pub assembly: Duration,
    pub solve: Duration,
    pub update: Duration,
}

impl PhaseTimes {
    pub fn total(&self) -> Duration {
        self.neighbours + self.pairs + self.assembly + self.solve + self.update
    }
}

/// Adds the time since its last lap to a phase's total.
struct Clock(Instant);

impl Clock {
    fn lap(&mut self, total: &mut Duration) {
        let now = Instant::now();
        *total += now - self.0;
        self.0 = now;
    }
}

/// A running simulation: the scene, its particles and the loop's workspace.
pub struct Simulation {
    pub params: Params,
    /// The particle constants of the scene's spacing (eq. 8, 9).
    pub geometry: Geometry,
    pub scene: Scene,
    pub time: f64,
    pub steps: u64,
    /// Fluid particles removed because they left the domain.
    pub escaped: usize,
    /// Sum of particle-steps over the unknowns (fluid + active walls).
    pub unknown_steps: u64,
    pub fluid_steps: u64,
    pub times: PhaseTimes,
    /// The pressure system's matrix, preconditioner cache and warm start.
    pub pressure: PressureSolve,
    /// Velocity of the gate particles (prescribed), m/s.
    pub gate_velocity: [f64; 3],
    /// Fluid speed above which the run is declared unstable, m/s.
    pub speed_limit: f64,
    search: NeighbourSearch,
    pairs: PairTable,
    /// Particle index -> list row (NONE if none).
    row_of: Vec<u32>,
    /// Particle index -> pressure unknown (NONE if none).
    unknown_of: Vec<u32>,
    gate: Option<GateMotion>,
    damping_per_s: f64,
    /// Compute `diagnostics` every step (research; costs two divergence passes).
    pub diagnose: bool,
    pub diagnostics: ProjectionDiagnostics,
}

/// No row, no unknown.
const NONE: u32 = u32::MAX;

impl Simulation {
    /// The step's error when the `which` solve stopped above its tolerance.
    fn converged(&self, which: &'static str, stats: &SolveStats) -> Result<(), SimError> {
        if stats.converged {
            return Ok(());
        }
        Err(SimError::SolverFailed {
            which,
            step: self.steps,
            time: self.time,
            iterations: stats.iterations,
            residual: stats.residual,
        })
    }

    pub fn new(params: Params, scene: Scene) -> Simulation {
        let geometry = params.geometry_of(&scene);
        let (lo, hi) = scene.domain(geometry.re);
        let skin = params.skin_over_spacing * scene.spacing;
        let mut search = NeighbourSearch::new(lo, hi, geometry.re, skin);
        search.all_rows = !params.skips.far_walls;
        let speed_limit = params
            .solver
            .max_speed
            .unwrap_or_else(|| 2.0 * (2.0 * params.fluid.g.max(1.0) * (hi[2] - lo[2])).sqrt());
        Simulation {
            speed_limit,
            pressure: PressureSolve::default(),
            params,
            geometry,
            scene,
            time: 0.0,
            steps: 0,
            escaped: 0,
            unknown_steps: 0,
            fluid_steps: 0,
            times: PhaseTimes::default(),
            search,
            pairs: PairTable::default(),
            row_of: Vec::new(),
            unknown_of: Vec::new(),
            gate_velocity: [0.0; 3],
            gate: None,
            damping_per_s: 0.0,
            diagnose: false,
            diagnostics: ProjectionDiagnostics::default(),
        }
    }

    /// Advances one step. On error the state is that of the start of the failed step's update (no
    /// non-finite value is written back into the particles).
    pub fn step(&mut self) -> Result<StepReport, SimError> {
        self.move_gate();
        let dt = self.next_dt();
        let mut clock = Clock(Instant::now());
        self.remove_escaped()?;
        let rebuilt = self.update_neighbours();
        clock.lap(&mut self.times.neighbours);
        let scheme = self.viscosity_scheme();
        self.make_pairs(rebuilt, scheme);
        clock.lap(&mut self.times.pairs);

        let unknown_rows = self.select_unknowns();
        let fluid = self.scene.particles.fluid_count();
        let (vstar, viscosity_iterations) = self.predict(dt, scheme)?;
        let mut system = self.assemble_pressure(dt, &unknown_rows, &vstar);
        clock.lap(&mut self.times.assembly);
        let (mut solved, mut stats) = self.solve_pressure(&mut system, &unknown_rows, None)?;
        if self.params.method.pressure_source == PressureSource::Reachable {
            (solved, stats) =
                self.reachable_pressure(dt, &unknown_rows, &mut system, solved, stats)?;
        }
        let pressure = self.kept_pressure(&solved, &system, &unknown_rows);
        clock.lap(&mut self.times.solve);

        let predicted = self.diagnose.then(|| vstar.clone());
        let vel = self.correct(dt, vstar, &pressure)?;
        if let Some(vs) = &predicted {
            self.diagnose_projection(&unknown_rows, vs, &vel);
        }
        let shift = self.shifting(&system.coverage);
        self.advect(dt, vel, &shift, pressure);
        self.time += dt;
        self.steps += 1;
        self.unknown_steps += unknown_rows.len() as u64;
        self.fluid_steps += fluid as u64;
        let (kinetic_energy, max_speed, outside) = self.fluid_diagnostics();
        clock.lap(&mut self.times.update);
        self.damp(dt);
        Ok(StepReport {
            step: self.steps,
            time: self.time,
            dt,
            pressure: stats,
            viscosity_iterations,
            kinetic_energy,
            max_speed,
            unknowns: unknown_rows.len(),
            active_walls: unknown_rows.len() - fluid,
            fluid,
            outside,
            rebuilt,
        })
    }

    /// The step the time policy asks for now (docs/method.md §4: fixed, or a Courant number).
    pub fn next_dt(&self) -> f64 {
        match self.params.time {
            TimeStep::Fixed { dt } => dt,
            TimeStep::Courant {
                number,
                dt_min,
                dt_max,
            } => {
                let vmax = self
                    .scene
                    .particles
                    .vel
                    .par_iter()
                    .zip(self.scene.particles.kind.par_iter())
                    .filter(|(_, k)| k.is_fluid())
                    .map(|(v, _)| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
                    .reduce(|| 0.0, f64::max);
                let d = self.geometry.spacing;
                let dt = if vmax > 0.0 {
                    number * d / vmax
                } else {
                    dt_max
                };
                dt.clamp(dt_min, dt_max)
            }
        }
    }

    /// Removes fluid particles that have left the domain (splashes, docs/method.md §4) or crossed into a
    /// tank wall, counting them; an error once no fluid is left. A particle inside a wall is covered by
    /// wall particles alone, and with them it would make a body of water with no free surface, whose
    /// pressure system is singular.
    fn remove_escaped(&mut self) -> Result<(), SimError> {
        let (lo, hi) = self.scene.domain(0.0);
        let p = &self.scene.particles;
        let keep: Vec<bool> = (0..p.len())
            .map(|i| {
                !p.kind[i].is_fluid() || {
                    let x = &p.pos[i];
                    (0..3).all(|k| x[k] >= lo[k] && x[k] <= hi[k]) && !self.scene.in_walls(x)
                }
            })
            .collect();
        let gone = keep.iter().filter(|k| !**k).count();
        if gone > 0 {
            self.escaped += gone;
            self.scene.particles.retain(&keep);
        }
        if self.scene.particles.fluid_count() == 0 {
            return Err(SimError::NoFluid {
                step: self.steps,
                time: self.time,
            });
        }
        Ok(())
    }

    /// The neighbours within r_e (eq. 9, docs/method.md §1): Verlet lists, rebuilt once a particle has
    /// moved half the skin; true if they were.
    fn update_neighbours(&mut self) -> bool {
        let rebuilt = self.search.update(&mut self.scene.particles);
        let n = self.scene.particles.len();
        if rebuilt || self.row_of.len() != n {
            self.row_of = vec![NONE; n];
            for (r, &i) in self.search.lists.rows.iter().enumerate() {
                self.row_of[i as usize] = r as u32;
            }
        }
        rebuilt
    }

    /// The viscous scheme of this step (eq. 5, docs/method.md §4): none when nu = 0 (it would add zero).
    fn viscosity_scheme(&self) -> ViscosityScheme {
        if self.params.fluid.nu == 0.0 && self.params.skips.inviscid_viscosity {
            ViscosityScheme::Off
        } else {
            self.params.method.viscosity
        }
    }

    /// The pairs within r_e and their dS_ij (eq. 7, docs/method.md §2); the explicit viscous sums with them.
    fn make_pairs(&mut self, rebuilt: bool, scheme: ViscosityScheme) {
        let all = rebuilt || !self.params.skips.fixed_pairs || self.pairs.stale(&self.search.lists);
        self.pairs.compute(
            &self.geometry,
            &self.search.lists,
            &self.scene.particles,
            self.gate_velocity,
            all,
            scheme == ViscosityScheme::Explicit,
        );
    }

    /// The unknowns of the pressure system (docs/method.md §5): every fluid row and every wall row with
    /// a fluid pair (an active wall), as list rows in particle order; `unknown_of` maps particles to them.
    fn select_unknowns(&mut self) -> Vec<u32> {
        let rows = &self.search.lists.rows;
        let kind = &self.scene.particles.kind;
        let pairs = self.pairs.view(&self.search.lists);
        // A row's pairs with fixed particles come first, and fluid is never fixed: only the moving
        // pairs need a look, and an inactive wall has few or none.
        let is_unknown: Vec<bool> = (0..rows.len())
            .into_par_iter()
            .map(|r| {
                kind[rows[r] as usize].is_fluid()
                    || pairs
                        .moving(r)
                        .iter()
                        .any(|q| kind[q.j as usize].is_fluid())
            })
            .collect();
        let unknown_rows: Vec<u32> = (0..rows.len() as u32)
            .filter(|&r| is_unknown[r as usize])
            .collect();
        self.unknown_of.clear();
        self.unknown_of.resize(kind.len(), NONE);
        for (u, &r) in unknown_rows.iter().enumerate() {
            self.unknown_of[rows[r as usize] as usize] = u as u32;
        }
        unknown_rows
    }

    /// Predictor (eq. 5): v* = v^n + dt g plus the viscous term for fluid; walls and the gate at rest
    /// (the gate slides in its own plane: its motion is tangential to its faces and carries no volume
    /// change, so it enters the pressure source at rest; it moves in the advection). Returns v* and the
    /// viscosity solve's iterations.
    fn predict(
        &self,
        dt: f64,
        scheme: ViscosityScheme,
    ) -> Result<(Vec<[f64; 3]>, usize), SimError> {
        let mut vstar = self.scene.particles.vel.clone();
        for (v, k) in vstar.iter_mut().zip(self.scene.particles.kind.iter()) {
            match k {
                Kind::Fluid => v[2] -= dt * self.params.fluid.g,
                _ => *v = [0.0; 3],
            }
        }
        let iterations = match scheme {
            ViscosityScheme::Off => 0,
            ViscosityScheme::Explicit => {
                self.explicit_viscosity(dt, &mut vstar);
                0
            }
            ViscosityScheme::Implicit => self.implicit_viscosity(dt, &mut vstar)?,
        };
        Ok((vstar, iterations))
    }

    /// The pressure system -L(p) = -(rho/dt) D(v*) (eq. 6, docs/method.md §3) for the unknowns.
    fn assemble_pressure(
        &mut self,
        dt: f64,
        unknown_rows: &[u32],
        vstar: &[[f64; 3]],
    ) -> Assembled {
        let mut solve = std::mem::take(&mut self.pressure);
        let system = solve.assemble(&self.row_inputs(dt, unknown_rows, vstar));
        self.pressure = solve;
        system
    }

    /// What the pressure rows read this step, u the velocity their divergence is of.
    fn row_inputs<'a>(
        &'a self,
        dt: f64,
        unknown_rows: &'a [u32],
        u: &'a [[f64; 3]],
    ) -> RowInputs<'a> {
        let p = &self.scene.particles;
        RowInputs {
            g: &self.geometry,
            method: &self.params.method,
            rho: self.params.fluid.rho,
            dt,
            unknowns: self.unknowns(unknown_rows),
            pairs: self.pairs.view(&self.search.lists),
            kind: &p.kind,
            pos: &p.pos,
            vstar: u,
            unknown_of: &self.unknown_of,
            rho_g: self.params.fluid.rho * self.params.fluid.g,
            tank: self.scene.snapped,
            closed: self.scene.closed,
        }
    }

    /// `pressure_source = "reachable"` (docs/method.md §6): the pressure whose source is the part of the
    /// step's source that the solved pressure's gradient reaches, -L(p') = -(rho/dt) D(dt/(rho V) G(p)),
    /// the divergence the first projection removes; solved from p.
    fn reachable_pressure(
        &mut self,
        dt: f64,
        unknown_rows: &[u32],
        system: &mut Assembled,
        solved: Vec<f64>,
        first: SolveStats,
    ) -> Result<(Vec<f64>, SolveStats), SimError> {
        let signed = self.particle_pressure(&solved, unknown_rows);
        let reached = self.pressure_change(dt, &signed);
        let inputs = self.row_inputs(dt, unknown_rows, &reached);
        let rhs: Vec<f64> = (0..unknown_rows.len())
            .into_par_iter()
            .map(|me| inputs.source(me))
            .collect();
        system.rhs = rhs;
        let (x, again) = self.solve_pressure(system, unknown_rows, Some(&solved))?;
        Ok((
            x,
            SolveStats {
                iterations: first.iterations + again.iterations,
                ..again
            },
        ))
    }

    /// The step's unknowns (fluid and active wall rows, in particle order) as the solve reads them.
    fn unknowns<'a>(&'a self, unknown_rows: &'a [u32]) -> Unknowns<'a> {
        Unknowns {
            rows: unknown_rows,
            particle_of_row: &self.search.lists.rows,
        }
    }

    /// Every particle's value from the solve's unknowns x, `value(u, i, x_u)` for unknown u of
    /// particle i (0 where a particle is not an unknown).
    fn per_particle(
        &self,
        x: &[f64],
        unknown_rows: &[u32],
        value: impl Fn(usize, usize, f64) -> f64,
    ) -> Vec<f64> {
        let unknowns = self.unknowns(unknown_rows);
        let mut out = vec![0.0; self.scene.particles.len()];
        for (u, &xu) in x.iter().enumerate() {
            let i = unknowns.particle(u);
            out[i] = value(u, i, xu);
        }
        out
    }

    /// Every particle's pressure from the solve's unknowns, unclipped (0 where not an unknown).
    fn particle_pressure(&self, x: &[f64], unknown_rows: &[u32]) -> Vec<f64> {
        self.per_particle(x, unknown_rows, |_, _, xu| xu)
    }

    /// The pressure of every particle as the step keeps it (0 where not an unknown, clipped at 0 with
    /// `clip_negative_pressure`, docs/method.md §6).
    fn kept_pressure(&self, x: &[f64], system: &Assembled, unknown_rows: &[u32]) -> Vec<f64> {
        let (m, kind) = (&self.params.method, &self.scene.particles.kind);
        let (clip, scope) = (m.clip_negative_pressure, m.clip_scope);
        self.per_particle(x, unknown_rows, |u, i, xu| {
            let fluid = kind[i].is_fluid();
            method::kept_pressure(&self.geometry, xu, clip, scope, fluid, system.coverage[u])
        })
    }

    /// Solves the pressure system (eq. 6, docs/method.md §4) from the warm start or `guess`; the
    /// pressure of each unknown as solved and the solve's figures.
    fn solve_pressure(
        &mut self,
        system: &mut Assembled,
        unknown_rows: &[u32],
        guess: Option<&[f64]>,
    ) -> Result<(Vec<f64>, SolveStats), SimError> {
        let p = &self.scene.particles;
        // Built from the field, not `self.unknowns`: the solve below borrows `self.pressure` mutably.
        let unknowns = Unknowns {
            rows: unknown_rows,
            particle_of_row: &self.search.lists.rows,
        };
        let (clip, scope) = (
            self.params.method.clip_negative_pressure,
            self.params.method.clip_scope,
        );
        // docs/method.md §6, `clip_solve = "active_set"`: the rows the solve may hold at p = 0.
        let clampable: Option<Vec<bool>> = (self.params.method.clip_solve == ClipSolve::ActiveSet)
            .then(|| {
                (0..unknowns.len())
                    .map(|u| {
                        let fluid = p.kind[unknowns.particle(u)].is_fluid();
                        method::clips(&self.geometry, clip, scope, fluid, system.coverage[u])
                    })
                    .collect()
            });
        let inputs = SolveInputs {
            unknowns,
            particles: p,
            solver: &self.params.solver,
            multigrid: &self.params.multigrid,
            spacing: self.geometry.spacing,
            rho_g: self.params.fluid.rho * self.params.fluid.g,
            top: self.scene.snapped[2],
            closed: self.scene.closed,
            step: self.steps,
            clampable: clampable.as_deref(),
            guess,
        };
        let (x, stats) = self.pressure.solve(system, &inputs);
        self.converged("pressure", &stats)?;
        if x.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "pressure",
                step: self.steps,
                time: self.time,
            });
        }
        if self.diagnose {
            let area = self.geometry.area;
            self.diagnostics
                .note_pressure(&x, unknowns, p, system, area);
        }
        Ok((x, stats))
    }

    /// dt / (rho V) G(p) of every fluid particle (eq. 6's gradient, docs/method.md §3; 0 for the rest):
    /// what the corrector takes from v*.
    fn pressure_change(&self, dt: f64, pressure: &[f64]) -> Vec<[f64; 3]> {
        let (g, m) = (&self.geometry, &self.params.method);
        let p = &self.scene.particles;
        let (kind, pos) = (&p.kind, &p.pos);
        let fac = dt / (self.params.fluid.rho * g.volume);
        let pairs = self.pairs.view(&self.search.lists);
        // docs/method.md §6: the positive self term and the renormalised difference part.
        let paper = m.gradient_self_term == SelfTerm::Signed && m.gradient == GradientForm::Paper;
        (0..p.len())
            .into_par_iter()
            .map(|i| {
                if !kind[i].is_fluid() {
                    return [0.0; 3];
                }
                let (pairs, pi) = (pairs.all(self.row_of[i] as usize), pressure[i]);
                let gr = if paper {
                    method::gradient(g, pairs, &pos[i], pos, pi, pressure, m.clamp_lambda)
                } else {
                    let (st, form) = (m.gradient_self_term, m.gradient);
                    method::gradient_with(
                        g,
                        pairs,
                        &pos[i],
                        pos,
                        pi,
                        pressure,
                        m.clamp_lambda,
                        st,
                        form,
                    )
                };
                [fac * gr[0], fac * gr[1], fac * gr[2]]
            })
            .collect()
    }

    /// Corrector: v^{n+1} = v* - dt / (rho V) G(p) for fluid (eq. 6's gradient, docs/method.md §3), then the collision
    /// remedy; an error, before anything is written back, if a speed is above the limit or not finite.
    fn correct(
        &self,
        dt: f64,
        mut vel: Vec<[f64; 3]>,
        pressure: &[f64],
    ) -> Result<Vec<[f64; 3]>, SimError> {
        let m = &self.params.method;
        let kind = &self.scene.particles.kind;
        let change = self.pressure_change(dt, pressure);
        vel.par_iter_mut()
            .zip(change.par_iter())
            .for_each(|(v, d)| {
                for k in 0..3 {
                    v[k] -= d[k];
                }
            });
        if m.collision {
            self.collide(&mut vel);
        }
        let vmax = vel
            .iter()
            .zip(kind.iter())
            .filter(|(_, k)| k.is_fluid())
            .map(|(v, _)| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .fold(0.0, f64::max);
        if vmax > self.speed_limit {
            return Err(SimError::Unstable {
                step: self.steps + 1,
                time: self.time + dt,
                speed: vmax,
                limit: self.speed_limit,
            });
        }
        if vel
            .iter()
            .any(|v| !(v[0].is_finite() && v[1].is_finite() && v[2].is_finite()))
        {
            return Err(SimError::NonFinite {
                what: "velocity",
                step: self.steps,
                time: self.time,
            });
        }
        Ok(vel)
    }

    /// Advection (docs/method.md §4): fluid moves with its new velocity (and its shift), the gate with its prescribed one;
    /// the new velocities and pressures replace the old, which the warm start keeps.
    fn advect(&mut self, dt: f64, mut vel: Vec<[f64; 3]>, shift: &[[f64; 3]], pressure: Vec<f64>) {
        let p = &mut self.scene.particles;
        let gv = self.gate_velocity;
        for ((x, v), k) in p.pos.iter_mut().zip(vel.iter_mut()).zip(p.kind.iter()) {
            match k {
                Kind::Fluid => {
                    for (xc, vc) in x.iter_mut().zip(v.iter()) {
                        *xc += dt * vc;
                    }
                }
                Kind::Gate => {
                    *v = gv;
                    for (xc, vc) in x.iter_mut().zip(gv) {
                        *xc += dt * vc;
                    }
                }
                _ => {}
            }
        }
        for (x, d) in p.pos.iter_mut().zip(shift) {
            for (xc, dc) in x.iter_mut().zip(d) {
                *xc += dc;
            }
        }
        p.vel = vel;
        self.pressure.remember(p);
        p.pressure = pressure;
    }

    /// The fluid's kinetic energy (J), largest speed (m/s) and the count of particles outside the tank
    /// (the step's diagnostics, docs/method.md §4).
    /// Sums per fixed chunk of particles, added in chunk order: the same to the bit whatever the threads
    /// did (a rayon `reduce` adds in the order work was split).
    fn fluid_diagnostics(&self) -> (f64, f64, usize) {
        const CHUNK: usize = 4096;
        let m = self.params.fluid.rho * self.geometry.volume;
        let (scene, p) = (&self.scene, &self.scene.particles);
        let n = p.len();
        (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut acc = (0.0, 0.0f64, 0);
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    if p.kind[i].is_fluid() {
                        let v = &p.vel[i];
                        let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                        acc.0 += 0.5 * m * v2;
                        acc.1 = acc.1.max(v2.sqrt());
                        acc.2 += usize::from(!scene.in_tank(&p.pos[i]));
                    }
                }
                acc
            })
            .collect::<Vec<_>>()
            .into_iter()
            .fold((0.0, 0.0f64, 0), |a, b| {
                (a.0 + b.0, a.1.max(b.1), a.2 + b.2)
            })
    }

    /// Forgets what the step carries over from earlier steps besides the particles' state and the warm
    /// start (the neighbour lists, the multigrid's coarse levels): the next step then computes what a run
    /// resumed from a snapshot of this state computes, to the bit (docs/architecture.md, "Restart state").
    pub fn start_afresh(&mut self) {
        self.search.invalidate();
        self.pressure.forget_levels();
    }

    /// The warm start's memory by particle id, as a snapshot stores it ([`PressureSolve`]).
    pub fn previous_pressure(&self) -> &[f64] {
        self.pressure.previous_pressure()
    }

    /// Restores the warm start's memory (a resumed run).
    pub fn set_previous_pressure(&mut self, by_id: Vec<f64>) {
        self.pressure.set_previous_pressure(by_id);
    }

    /// Neighbour-list rebuilds so far.
    pub fn rebuilds(&self) -> u64 {
        self.search.rebuilds
    }

    /// Unknown index of each particle after the last step (u32::MAX where the particle was not in the solve).
    pub fn unknown_map(&self) -> &[u32] {
        &self.unknown_of
    }

    /// The last step's pressure matrix (rows: the unknowns in particle order), both triangles, built
    /// from the stored upper triangle.
    pub fn pressure_matrix(&self) -> crate::engine::solver::SymMatrix {
        self.pressure.matrix()
    }
}
