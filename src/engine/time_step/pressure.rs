//! The pressure Poisson system of eq. 6, -L(p) = -(rho/dt) D(v*) for fluid and active walls
//! (docs/method.md §4): its assembly as an upper triangle, the warm start, the gauge of a nearly closed
//! tank, the multigrid's cached levels and the PCG solve. [`PressureSolve`] owns everything the solve
//! keeps from step to step.

use super::pairs::RowPairs;
use super::NONE;
use crate::disjoint_sets::DisjointSets;
use crate::engine::method::{self, Geometry};
use crate::engine::model::{
    DivergenceForm, Method, PreconditionerKind, Solver, WallDivergence, WallPressure,
};
use crate::engine::scene::{Kind, Particles};
use crate::engine::solver::multigrid::{Hierarchy, MultigridOptions};
use crate::engine::solver::upper::{RowEntries, UpperTriangle};
use crate::engine::solver::{self, Jacobi, SolveStats, SymMatrix};

/// The pressure solve's state between steps: the matrix storage, the multigrid's coarse levels and the
/// pressures the warm start extrapolates from.
#[derive(Default)]
pub struct PressureSolve {
    /// The pressure matrix's upper triangle, as the solve reads it (its storage reused).
    upper: UpperTriangle,
    /// The same without its small entries, for the multigrid's smoother (its storage reused).
    smoother: UpperTriangle,
    /// Pressure of the step before the last, by particle id (NaN where unknown), for the warm start.
    previous: Vec<f64>,
    /// The multigrid's coarse levels and when they were built.
    hierarchy: Option<CachedHierarchy>,
    /// Multigrid hierarchies built so far (once per `reuse_steps` steps at best).
    pub hierarchy_builds: u64,
    /// Unknowns held at p = 0 so far as parts of bodies of water that touch no free surface
    /// ([`closed_bodies`]), summed over the steps.
    pub held_at_ambient: u64,
    /// Unknowns held at p = 0 by the active set of `clip_solve = "active_set"`, and the solves it
    /// added, summed over the steps.
    pub held_negative: u64,
    pub active_set_solves: u64,
    /// Keep a copy of each step's pressure system in `last_system` (for solver benchmarks).
    pub record_system: bool,
    pub last_system: Option<PressureSystem>,
}

/// One step's pressure system as the solver saw it.
#[derive(Debug, Clone)]
pub struct PressureSystem {
    pub matrix: SymMatrix,
    pub rhs: Vec<f64>,
    /// The warm start (the extrapolated pressure).
    pub guess: Vec<f64>,
    /// Position of each unknown, m.
    pub positions: Vec<[f64; 3]>,
}

/// Coarse levels kept between steps, with the particle ids of the unknowns they are labelled for, in
/// unknown order, and the step they were built at.
struct CachedHierarchy {
    h: Hierarchy,
    ids: Vec<u32>,
    built: u64,
}

impl CachedHierarchy {
    /// Makes the levels serve the unknowns whose particle ids are `ids`, in unknown order, relabelling
    /// them if the unknowns changed; false if they cannot (a hierarchy without coarse levels).
    fn follow(&mut self, ids: &[u32]) -> bool {
        if self.ids == ids {
            return true;
        }
        let top = self.ids.iter().chain(ids).copied().max().unwrap_or(0);
        let mut old_of_id = vec![solver::multigrid::OUTSIDE; top as usize + 1];
        for (u, &id) in self.ids.iter().enumerate() {
            old_of_id[id as usize] = u as u32;
        }
        let map: Vec<u32> = ids.iter().map(|&id| old_of_id[id as usize]).collect();
        let done = self.h.relabel(&map);
        if done {
            self.ids = ids.to_vec();
        }
        done
    }
}

/// The unknowns of a step: fluid and active wall rows, in particle order.
#[derive(Clone, Copy)]
pub(super) struct Unknowns<'a> {
    /// The list row of each unknown.
    pub rows: &'a [u32],
    /// The particle of each list row.
    pub particle_of_row: &'a [u32],
}

impl Unknowns<'_> {
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// The particle of unknown u.
    #[inline]
    pub fn particle(&self, u: usize) -> usize {
        self.particle_of_row[self.rows[u] as usize] as usize
    }
    pub fn positions(&self, pos: &[[f64; 3]]) -> Vec<[f64; 3]> {
        (0..self.len()).map(|u| pos[self.particle(u)]).collect()
    }
}

/// What the rows of the pressure system read.
pub(super) struct RowInputs<'a> {
    pub g: &'a Geometry,
    pub method: &'a Method,
    pub rho: f64,
    pub dt: f64,
    pub unknowns: Unknowns<'a>,
    pub pairs: RowPairs<'a>,
    pub kind: &'a [Kind],
    pub pos: &'a [[f64; 3]],
    /// The predicted velocity v* (eq. 5); zero for every particle but fluid.
    pub vstar: &'a [[f64; 3]],
    pub unknown_of: &'a [u32],
    /// rho g, Pa/m (extrapolated walls' hydrostatic difference).
    pub rho_g: f64,
    /// The tank's inner extents (`Scene::snapped`) and lid: which axes a wall particle lies outside on.
    pub tank: [f64; 3],
    pub closed: bool,
}

/// The assembled right-hand side, with what the step reads of each row besides the matrix.
pub(super) struct Assembled {
    pub rhs: Vec<f64>,
    /// The row's free-surface term over its diagonal (0 for walls): 0.3 and more at a free surface.
    pub surface_share: Vec<f64>,
    /// The coverage S_i of each fluid row (0 for walls).
    pub coverage: Vec<f64>,
}

/// Per row: the source b, the free-surface share and the coverage.
type RowOut = (f64, f64, f64);

impl RowInputs<'_> {
    /// Unknown `me`'s row of -L (eq. 6): its entries right of the diagonal into `entries`, its source
    /// -(rho/dt) D(v*) (less the density term, docs/method.md §6) and shares into `out`; returns its
    /// diagonal.
    fn row(&self, me: usize, entries: &mut RowEntries, out: &mut RowOut) -> f64 {
        let mine = me as u32;
        self.row_with(me, out, |ju, a| {
            if ju > mine {
                entries.push(ju, a);
            }
        })
    }

    /// [`RowInputs::row`] with every entry of the row given to `entry` (left of the diagonal too).
    fn row_with(&self, me: usize, out: &mut RowOut, entry: impl FnMut(u32, f64)) -> f64 {
        let (g, m) = (self.g, self.method);
        let i = self.unknowns.particle(me);
        let fluid = self.kind[i].is_fluid();
        if !fluid && m.wall_pressure == WallPressure::Extrapolated {
            return self.extrapolated_wall_row(me, out, entry);
        }
        let sums = self.sums_of(me, entry);
        let (rho, dt) = (self.rho, self.dt);
        let mut source = rho / dt * sums.divergence;
        let (surface, coverage) = if fluid {
            if m.density_correction > 0.0 {
                // Density term: compressed particles (S_i > A) get a larger pressure.
                source -= m.density_correction * rho / (dt * dt)
                    * g.volume
                    * (sums.coverage / g.area - 1.0).max(0.0);
            }
            (method::free_surface_term(g, sums.coverage), sums.coverage)
        } else {
            (0.0, 0.0)
        };
        let diag = sums.diagonal + surface;
        *out = (-source, surface / diag, coverage);
        diag
    }

    /// The pair sums of unknown `me`'s row, the walls moving in a fluid row's divergence as the method
    /// says (docs/method.md §6: at rest, or free slip).
    fn sums_of(&self, me: usize, entry: impl FnMut(u32, f64)) -> method::RowSums {
        let i = self.unknowns.particle(me);
        if self.kind[i].is_fluid() && self.method.wall_divergence == WallDivergence::FreeSlip {
            self.sums(me, |j| self.slip_velocity(i, j), entry)
        } else {
            self.sums(me, |j| self.vstar[j], entry)
        }
    }

    /// Unknown `me`'s right-hand side alone, u the velocity given as `vstar`.
    pub(super) fn source(&self, me: usize) -> f64 {
        let mut out = (0.0, 0.0, 0.0);
        self.row_with(me, &mut out, |_, _| {});
        out.0
    }

    /// D_i(u) / V of unknown `me`, u the velocity given as `vstar`, and its coverage S_i (the
    /// projection's diagnostics).
    pub(super) fn divergence(&self, me: usize) -> (f64, f64) {
        let sums = self.sums_of(me, |_, _| {});
        (sums.divergence / self.g.volume, sums.coverage)
    }

    /// The pair sums of unknown `me`'s row ([`method::pressure_row`]), u_j = `u(j)`.
    fn sums(
        &self,
        me: usize,
        u: impl Fn(usize) -> [f64; 3],
        entry: impl FnMut(u32, f64),
    ) -> method::RowSums {
        let r = self.unknowns.rows[me] as usize;
        let i = self.unknowns.particle(me);
        // Wall rows see only the fluid's motion: rigid wall-wall motion carries no volume change, and
        // a wall row's pairs with fixed particles come first.
        let moving_from = if self.kind[i].is_fluid() {
            0
        } else {
            self.pairs.fixed_count(r)
        };
        let mut sums = method::pressure_row(
            self.g,
            self.method.laplacian,
            self.pairs.all(r),
            moving_from,
            &self.pos[i],
            self.pos,
            &self.vstar[i],
            &u,
            |j| Some(self.unknown_of[j]).filter(|&u| u != NONE),
            entry,
        );
        if self.kind[i].is_fluid() && self.method.divergence == DivergenceForm::RenormalizedBounded
        {
            let (xi, ui) = (&self.pos[i], &self.vstar[i]);
            sums.divergence =
                method::renormalised_divergence(self.g, self.pairs.all(r), xi, self.pos, ui, u);
        }
        sums
    }

    /// u_j in fluid particle i's divergence with free-slip walls (docs/method.md §6): a tank wall
    /// particle moves with u_i less the components along the axes on which it lies outside the tank,
    /// the gate with u_i less its x component, obstacles rest.
    fn slip_velocity(&self, i: usize, j: usize) -> [f64; 3] {
        let (ui, xj, t) = (&self.vstar[i], &self.pos[j], &self.tank);
        let three = self.g.is_3d();
        match self.kind[j] {
            Kind::Fluid => self.vstar[j],
            Kind::Obstacle => [0.0; 3],
            Kind::Gate => [0.0, ui[1], ui[2]],
            Kind::Wall => {
                let out = |k: usize| xj[k] < 0.0 || xj[k] > t[k];
                let through_floor_or_lid = xj[2] < 0.0 || (self.closed && xj[2] > t[2]);
                [
                    if out(0) { 0.0 } else { ui[0] },
                    if three && out(1) { 0.0 } else { ui[1] },
                    if through_floor_or_lid { 0.0 } else { ui[2] },
                ]
            }
        }
    }

    /// The row of a wall particle whose pressure is extrapolated from the fluid (docs/method.md §6,
    /// `WallPressure::Extrapolated`): sum_j w_j (p_w - p_j) = rho g sum_j w_j (z_j - z_w) over its fluid
    /// pairs, w_j the pair's matrix weight. Its pairs with walls carry nothing; the fluid rows keep
    /// theirs, so the matrix stays symmetric.
    fn extrapolated_wall_row(
        &self,
        me: usize,
        out: &mut RowOut,
        mut entry: impl FnMut(u32, f64),
    ) -> f64 {
        let r = self.unknowns.rows[me] as usize;
        let zw = self.pos[self.unknowns.particle(me)][2];
        let (mut diag, mut rhs) = (0.0, 0.0);
        for q in self.pairs.moving(r) {
            let j = q.j as usize;
            if self.kind[j].is_fluid() {
                let w = method::matrix_weight(self.g, self.method.laplacian, q);
                entry(self.unknown_of[j], -w);
                diag += w;
                rhs += w * self.rho_g * (self.pos[j][2] - zw);
            }
        }
        *out = (rhs, 0.0, 0.0);
        diag
    }
}

/// What the solve reads besides the system.
pub(super) struct SolveInputs<'a> {
    pub unknowns: Unknowns<'a>,
    pub particles: &'a Particles,
    pub solver: &'a Solver,
    pub multigrid: &'a MultigridOptions,
    pub spacing: f64,
    /// rho g, Pa/m, and the tank's inner top, m: the gauge of a nearly closed tank.
    pub rho_g: f64,
    pub top: f64,
    /// Whether the tank has a lid: only an open tank's bodies of water without a free surface are drops
    /// held at p = 0 ([`closed_bodies`]).
    pub closed: bool,
    /// The step the solve is for.
    pub step: u64,
    /// With `clip_solve = "active_set"`, the unknowns the clipping applies to (docs/method.md §6).
    pub clampable: Option<&'a [bool]>,
    /// Where the solve starts instead of the warm start.
    pub guess: Option<&'a [f64]>,
}

impl PressureSolve {
    /// Drops the cached coarse levels: the next solve builds them anew, as a resumed run's first does.
    pub(super) fn forget_levels(&mut self) {
        self.hierarchy = None;
    }

    /// The warm start's memory: each particle's pressure of the step before the last, by particle id
    /// (NaN where there is none).
    pub fn previous_pressure(&self) -> &[f64] {
        &self.previous
    }

    /// Restores [`PressureSolve::previous_pressure`] (a resumed run).
    pub fn set_previous_pressure(&mut self, by_id: Vec<f64>) {
        self.previous = by_id;
    }

    /// Assembles the system (eq. 6) as its upper triangle, each entry once (solver::upper), in row
    /// blocks of about equal shares of the upper triangle.
    pub(super) fn assemble(&mut self, inp: &RowInputs) -> Assembled {
        let n = inp.unknowns.len();
        let mut out: Vec<RowOut> = vec![(0.0, 0.0, 0.0); n];
        let weight = |me: usize| inp.pairs.upper_weight(inp.unknowns.rows[me] as usize);
        self.upper
            .assemble_weighted(n, weight, &mut out, |me, entries, o| {
                inp.row(me, entries, o)
            });
        let mut a = Assembled {
            rhs: Vec::with_capacity(n),
            surface_share: Vec::with_capacity(n),
            coverage: Vec::with_capacity(n),
        };
        for (b, share, coverage) in out {
            a.rhs.push(b);
            a.surface_share.push(share);
            a.coverage.push(coverage);
        }
        a
    }

    /// The warm start: the last pressure, extrapolated linearly in time from the two last steps (the
    /// pressure of a particle that just joined the solve is its last value, 0 for a fresh wall).
    fn warm_start(&self, unknowns: Unknowns, p: &Particles) -> Vec<f64> {
        (0..unknowns.len())
            .map(|u| {
                let i = unknowns.particle(u);
                let pn = p.pressure[i];
                match self.previous.get(p.id[i] as usize) {
                    Some(&pm) if pm.is_finite() => 2.0 * pn - pm,
                    _ => pn,
                }
            })
            .collect()
    }

    /// The multigrid's levels for this step's matrix: the cached ones for up to `reuse_steps` steps,
    /// relabelled by particle id when active walls join or leave the solve or a list rebuild reorders
    /// the particles (Hierarchy::relabel), else built anew.
    fn update_hierarchy(&mut self, inp: &SolveInputs) {
        let ids: Vec<u32> = (0..inp.unknowns.len())
            .map(|u| inp.particles.id[inp.unknowns.particle(u)])
            .collect();
        let fresh = match &mut self.hierarchy {
            Some(c) if inp.step - c.built < inp.multigrid.reuse_steps => !c.follow(&ids),
            _ => true,
        };
        if fresh {
            self.hierarchy_builds += 1;
            let at = inp.unknowns.positions(&inp.particles.pos);
            // The first Galerkin product reads the upper triangle (no full rows are built).
            self.hierarchy = Some(CachedHierarchy {
                h: Hierarchy::from_upper(&self.upper, &at, inp.spacing, inp.multigrid),
                ids,
                built: inp.step,
            });
        }
    }

    /// Solves the assembled system by PCG from the warm start; returns the pressure of each unknown.
    ///
    /// Water with (almost) no free surface, e.g. a filled closed tank, has a singular or nearly singular
    /// matrix with the constant as its null vector (docs/method.md §5): its source is made consistent
    /// (zero mean) and its level fixed after the solve. The test is over all fluid rows at once, so water
    /// in an open tank, which always has a free surface somewhere, is never touched; a closed tank that
    /// also holds a separate body of water with a free surface is not handled.
    ///
    /// In an open tank, the bodies of water that touch no free surface (a drop held against a wall,
    /// [`closed_bodies`]) are held at p = 0; in a closed tank such a body may be a filled part of it, and
    /// is left to the solve.
    pub(super) fn solve(
        &mut self,
        sys: &mut Assembled,
        inp: &SolveInputs,
    ) -> (Vec<f64>, SolveStats) {
        let n = inp.unknowns.len();
        let mut x = match inp.guess {
            Some(g) => g.to_vec(),
            None => self.warm_start(inp.unknowns, inp.particles),
        };
        let guess = if self.record_system {
            x.clone()
        } else {
            Vec::new()
        };
        let near_closed = n > 0 && !sys.surface_share.iter().any(|&s| s >= 0.1);
        if near_closed {
            let mb = sys.rhs.iter().sum::<f64>() / n as f64;
            sys.rhs.iter_mut().for_each(|v| *v -= mb);
        }
        let held = if near_closed || inp.closed {
            Vec::new()
        } else {
            closed_bodies(&self.upper, &sys.surface_share)
        };
        // Each held body is its own block of the matrix: with a zero source and a doubled diagonal its
        // solution is 0, whatever the rest.
        for &u in &held {
            sys.rhs[u] = 0.0;
            self.upper.diag[u] *= 2.0;
            x[u] = 0.0;
        }
        let mut stats = self.solve_from(sys, inp, &mut x, near_closed);
        if let Some(clampable) = inp.clampable {
            stats = self.hold_negative_at_zero(sys, inp, &mut x, near_closed, clampable, stats);
        }
        for &u in &held {
            x[u] = 0.0;
        }
        self.held_at_ambient += held.len() as u64;
        if self.record_system {
            self.last_system = Some(PressureSystem {
                matrix: self.upper.to_full(),
                rhs: sys.rhs.clone(),
                guess,
                positions: inp.unknowns.positions(&inp.particles.pos),
            });
        }
        if near_closed {
            gauge(&mut x, inp);
        }
        (x, stats)
    }

    /// The active set of `clip_solve = "active_set"` (docs/method.md §6): the clampable rows solved
    /// negative are held at p = 0 and the rest solved again, until no clampable row is negative, so that
    /// p >= 0 and eq. 6 holds wherever p > 0 (the clamping inside the iteration of IISPH, Ihmsen et al.
    /// 2014, here around an exact solve). A held row keeps its couplings but gets a zero source and a
    /// diagonal 1e6 times its own, so its p is 0 to about 1e-6 of its neighbours' and they see it as
    /// the free surface's p = 0; the set only grows, so the loop ends. The CG iterations add up.
    fn hold_negative_at_zero(
        &mut self,
        sys: &mut Assembled,
        inp: &SolveInputs,
        x: &mut [f64],
        near_closed: bool,
        clampable: &[bool],
        first: SolveStats,
    ) -> SolveStats {
        const HOLD: f64 = 1e6;
        let mut stats = first;
        let mut held = vec![false; x.len()];
        let mut rounds = 0;
        loop {
            let fresh: Vec<usize> = (0..x.len())
                .filter(|&u| clampable[u] && !held[u] && x[u] < 0.0)
                .collect();
            if fresh.is_empty() || !stats.converged {
                break;
            }
            for &u in &fresh {
                held[u] = true;
                self.upper.diag[u] *= HOLD;
                sys.rhs[u] = 0.0;
                x[u] = 0.0;
            }
            rounds += 1;
            let again = self.solve_from(sys, inp, x, near_closed);
            stats = SolveStats {
                iterations: stats.iterations + again.iterations,
                ..again
            };
        }
        let mut count = 0;
        for u in (0..x.len()).filter(|&u| held[u]) {
            self.upper.diag[u] /= HOLD;
            x[u] = 0.0;
            count += 1;
        }
        self.held_negative += count;
        self.active_set_solves += rounds;
        stats
    }

    /// PCG on the assembled system from `x`: multigrid-preconditioned unless the tank is closed.
    fn solve_from(
        &mut self,
        sys: &Assembled,
        inp: &SolveInputs,
        x: &mut [f64],
        near_closed: bool,
    ) -> SolveStats {
        let (tol, max_iter) = (inp.solver.tolerance, inp.solver.max_iterations);
        if inp.solver.preconditioner == PreconditionerKind::Multigrid && !near_closed {
            self.update_hierarchy(inp);
            let h = &self.hierarchy.as_ref().expect("made above").h;
            solver::pcg_multigrid(
                &self.upper,
                h,
                *inp.multigrid,
                &mut self.smoother,
                &sys.rhs,
                x,
                tol,
                max_iter,
            )
        } else {
            let up = &self.upper;
            solver::pcg_with(up, &Jacobi::new(&up.diag), &sys.rhs, x, tol, max_iter)
        }
    }

    /// Keeps the pressure of the step that ends, by particle id, for the next warm start.
    pub(super) fn remember(&mut self, p: &Particles) {
        let max_id = p.id.iter().copied().max().unwrap_or(0) as usize;
        self.previous.clear();
        self.previous.resize(max_id + 1, f64::NAN);
        for (&id, &pr) in p.id.iter().zip(p.pressure.iter()) {
            self.previous[id as usize] = pr;
        }
    }

    /// The last step's pressure matrix (rows: the unknowns in particle order), both triangles.
    pub fn matrix(&self) -> SymMatrix {
        self.upper.to_full()
    }
}

/// The unknowns of the bodies of water that touch no free surface in a system that has one elsewhere:
/// the connected components of the matrix's graph none of whose rows has a free-surface share of 0.1 or
/// more (the test the whole system gets in `solve`). In an open tank such a body is a drop against a
/// wall whose particles over-cover it (S_i >= A), so it gets no p = 0 term, and its block of the matrix
/// is singular; like an isolated particle it is at the ambient pressure.
fn closed_bodies(upper: &UpperTriangle, surface_share: &[f64]) -> Vec<usize> {
    let n = upper.n();
    let mut sets = DisjointSets::new(n);
    for i in 0..n {
        for &j in upper.row(i).0 {
            sets.join(i, j as usize);
        }
    }
    let mut open = vec![false; n];
    for (i, &s) in surface_share.iter().enumerate() {
        if s >= 0.1 {
            open[sets.root(i)] = true;
        }
    }
    (0..n).filter(|&i| !open[sets.root(i)]).collect()
}

/// The gauge of a nearly closed tank, a convention (an incompressible filled tank has no pressure level
/// of its own): on average over the fluid, p = rho g (H - z), i.e. p = 0 at the lid.
fn gauge(x: &mut [f64], inp: &SolveInputs) {
    let p = inp.particles;
    let (mut sum, mut cnt) = (0.0, 0.0);
    for (u, xu) in x.iter().enumerate() {
        let i = inp.unknowns.particle(u);
        if p.kind[i].is_fluid() {
            sum += xu - inp.rho_g * (inp.top - p.pos[i][2]);
            cnt += 1.0;
        }
    }
    if cnt > 0.0 {
        let shift = sum / cnt;
        x.iter_mut().for_each(|v| *v -= shift);
    }
}

/// The pressure matrix with every row computed from its own pair list, both triangles: it equals the
/// assembled one exactly when the pair lists are symmetric and dS_ij = dS_ji to the bit, which is what
/// assembling the upper triangle alone relies on (a test oracle).
#[cfg(test)]
pub(super) fn matrix_from_each_row(inp: &RowInputs) -> SymMatrix {
    let (mut diag, mut offsets, mut col, mut val) = (Vec::new(), vec![0], Vec::new(), Vec::new());
    let mut out = (0.0, 0.0, 0.0);
    for me in 0..inp.unknowns.len() {
        let d = inp.row_with(me, &mut out, |ju, a| {
            col.push(ju);
            val.push(a);
        });
        diag.push(d);
        offsets.push(col.len());
    }
    SymMatrix::from_csr(diag, offsets, col, val)
}
