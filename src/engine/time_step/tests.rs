//! Tests of the time loop: the assembled matrix against each row's own, CG and multigrid against a
//! direct solve, kept pairs, a free fall, shifting.

use super::*;
use crate::case::Case;
use crate::engine::solver::multigrid::{Hierarchy, Multigrid};
use crate::engine::solver::{self, SymMatrix};

fn small_case(gate: bool) -> Case {
    let mut text = String::from(include_str!("../../../tests/fixtures/box_3d.toml"));
    if gate {
        text.push_str("[gate]\nx_m = 0.2\n");
    }
    Case::parse(&text, "test").unwrap()
}

#[test]
fn pressure_matrix_is_symmetric_and_cg_matches_a_direct_solve() {
    for gate in [false, true] {
        let case = small_case(gate);
        let mut sim = Simulation::new(case.params(), Scene::build(&case.layout()));
        let rep = sim.step().unwrap();
        let a = &sim.pressure_matrix();
        assert_eq!(a.n(), rep.unknowns);
        assert!(rep.active_walls > 0);
        // The solve assembles the upper triangle only; each row computed from its own pairs must give
        // the same matrix, bit for bit.
        let own = sim.pressure_matrix_from_each_row();
        assert_eq!(own.asymmetry(), 0.0, "the matrix must be exactly symmetric");
        let (sa, so) = (a.to_sprs(), own.to_sprs());
        assert_eq!(sa.nnz(), so.nnz());
        assert!(so.iter().all(|(v, (i, j))| sa.get(i, j) == Some(v)));
        assert!(a.diag.iter().all(|&d| d > 0.0));
        // Solve a right-hand side by CG and by a dense Cholesky factorisation.
        let n = a.n();
        let b: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
        let mut x = vec![0.0; n];
        let st = solver::pcg(a, &b, &mut x, 1e-12, 10_000);
        assert!(st.converged, "{st:?}");
        // The multigrid preconditioner reaches the same solution in far fewer iterations.
        let mut at = vec![[0.0; 3]; n];
        for (i, &u) in sim.unknown_map().iter().enumerate() {
            if u != NONE {
                at[u as usize] = sim.scene.particles.pos[i];
            }
        }
        let opts = MultigridOptions::default();
        let h = Hierarchy::new(a, &at, case.particles.spacing_m, &opts);
        let mg = Multigrid::new(a, &h, opts);
        let mut xm = vec![0.0; n];
        let sm = solver::pcg_with(a, &mg, &b, &mut xm, 1e-12, 10_000);
        assert!(
            sm.converged && sm.iterations < st.iterations,
            "{sm:?} against {st:?}"
        );
        let dense = a.to_sprs().to_dense();
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| dense[[i, j]]);
        let chol = m
            .cholesky()
            .expect("the pressure matrix is positive definite");
        let want = chol.solve(&nalgebra::DVector::from_vec(b));
        let err = (0..n).map(|i| (x[i] - want[i]).abs()).fold(0.0, f64::max);
        assert!(
            err <= 1e-8 * want.amax(),
            "gate {gate}: max error {err}, scale {}",
            want.amax()
        );
        let err = (0..n).map(|i| (xm[i] - want[i]).abs()).fold(0.0, f64::max);
        assert!(
            err <= 1e-8 * want.amax(),
            "gate {gate}: multigrid error {err}"
        );
    }
}

#[test]
fn fixed_wall_pairs_kept_between_rebuilds_change_nothing() {
    let case = small_case(true);
    let run = |keep: bool| {
        let mut params = case.params();
        params.skips.fixed_pairs = keep;
        let mut sim = Simulation::new(params, Scene::build(&case.layout()));
        sim.gate_velocity = [0.0, 0.0, 2.0];
        for _ in 0..150 {
            sim.step().unwrap();
        }
        assert!(sim.rebuilds() >= 2, "the run must rebuild its lists");
        let p = &sim.scene.particles;
        let mut by_id: Vec<(u32, f64, [f64; 3])> = (0..p.len())
            .map(|i| (p.id[i], p.pressure[i], p.pos[i]))
            .collect();
        by_id.sort_by_key(|v| v.0);
        by_id
    };
    let (kept, fresh) = (run(true), run(false));
    assert_eq!(kept.len(), fresh.len());
    for (a, b) in kept.iter().zip(&fresh) {
        assert!(
            a.1 == b.1 && a.2 == b.2,
            "particle {}: {a:?} against {b:?}",
            a.0
        );
    }
}

#[test]
fn an_isolated_particle_gets_zero_pressure_and_falls_freely() {
    let case = Case::parse(include_str!("../../../tests/fixtures/drop_2d.toml"), "test").unwrap();
    let mut sim = Simulation::new(case.params(), Scene::build(&case.layout()));
    assert_eq!(sim.scene.particles.fluid_count(), 1);
    for _ in 0..100 {
        let r = sim.step().unwrap();
        assert_eq!(r.active_walls, 0);
    }
    let p = &sim.scene.particles;
    let i = (0..p.len()).find(|&i| p.kind[i].is_fluid()).unwrap();
    assert_eq!(p.pressure[i], 0.0);
    // v = -g t after 100 steps of 1e-4 s (the free-surface term alone fixes p = 0).
    assert!(
        (p.vel[i][2] + 9.81 * 0.01).abs() < 1e-9,
        "v = {:?}",
        p.vel[i]
    );
}

#[test]
fn shifting_moves_a_crowded_particle_back_towards_the_lattice() {
    let text = include_str!("../../../tests/fixtures/closed_weightless_2d.toml");
    let run = |beta: f64| {
        let case = Case::parse(
            &text.replace("[tank]", &format!("[method]\nshifting = {beta}\n[tank]")),
            "t",
        )
        .unwrap();
        let mut scene = Scene::build(&case.layout());
        let p = &mut scene.particles;
        // The fluid particle at the centre of the block, pushed 0.2 D towards +x.
        let i = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .min_by(|&a, &b| {
                let d = |k: usize| (p.pos[k][0] - 0.21).abs() + (p.pos[k][2] - 0.11).abs();
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        let (x0, id) = (p.pos[i][0], p.id[i]);
        p.pos[i][0] += 0.004;
        let mut sim = Simulation::new(case.params(), scene);
        sim.step().unwrap();
        let p = &sim.scene.particles;
        let j = (0..p.len()).find(|&j| p.id[j] == id).unwrap();
        p.pos[j][0] - x0
    };
    // No gravity, no motion: without shifting the particle stays where it was put.
    let still = run(0.0);
    assert!((still - 0.004).abs() < 1e-12, "moved by {still}");
    let shifted = run(0.05);
    assert!(
        shifted < 0.004 && shifted > 0.0,
        "displacement after shifting {shifted}"
    );
}

impl Simulation {
    /// The last step's pressure matrix with every row computed from its own pair list
    /// ([`pressure::matrix_from_each_row`]).
    fn pressure_matrix_from_each_row(&self) -> SymMatrix {
        let unknown_rows = unknown_rows(self);
        let rest = vec![[0.0; 3]; self.scene.particles.len()];
        pressure::matrix_from_each_row(&self.row_inputs(1.0, &unknown_rows, &rest))
    }
}

fn still_water_2d(method: &str, lattice: &str) -> Case {
    Case::parse(
        &format!(
            r#"
name = "still"
dimension = 2
[particles]
spacing_m = 0.02
lattice = "{lattice}"
[tank]
length_m = 0.4
height_m = 0.3
[[water]]
x_m = [0.0, 0.4]
z_m = [0.0, 0.2]
[method]
{method}
"#
        ),
        "test",
    )
    .unwrap()
}

/// Max relative error of the floor walls' pressures (first layer, away from the side walls) against
/// rho g (h - z_w), h the water depth of the scene, after `steps` steps from rest.
fn floor_wall_error(case: &Case, steps: usize) -> f64 {
    let layout = case.layout();
    let scene = Scene::build(&layout);
    let h = crate::stages::relax::water_depth(&layout, &scene);
    let mut sim = Simulation::new(case.params(), scene);
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let p = &sim.scene.particles;
    let (d, rg) = (case.particles.spacing_m, 1000.0 * 9.81);
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for i in 0..p.len() {
        let x = p.pos[i];
        if p.kind[i] == Kind::Wall
            && x[2] < 0.0
            && x[2] > -d
            && x[0] > 5.0 * d
            && x[0] < 0.4 - 5.0 * d
        {
            let want = rg * (h - x[2]);
            worst = worst.max((p.pressure[i] / want - 1.0).abs());
            n += 1;
        }
    }
    assert!(n > 5, "{n} floor walls");
    worst
}

/// The unknowns' list rows of the last step.
fn unknown_rows(sim: &Simulation) -> Vec<u32> {
    let rows = &sim.search.lists.rows;
    (0..rows.len() as u32)
        .filter(|&r| sim.unknown_of[rows[r as usize] as usize] != NONE)
        .collect()
}

#[test]
fn extrapolated_wall_pressure_is_hydrostatic_in_still_water() {
    let ext = floor_wall_error(
        &still_water_2d("wall_pressure = \"extrapolated\"", "cubic"),
        20,
    );
    let paper = floor_wall_error(&still_water_2d("", "cubic"), 20);
    eprintln!("floor walls against rho g (h - z): extrapolated {ext:.4}, paper {paper:.4}");
    // Measured: 2.1 % for both after 20 steps (the pressure is still building up).
    assert!(ext < 0.03, "extrapolated: {ext}");
    // Its rows keep the system symmetric: assembled and row by row, bit for bit.
    let case = still_water_2d("wall_pressure = \"extrapolated\"", "cubic");
    let mut sim = Simulation::new(case.params(), Scene::build(&case.layout()));
    sim.step().unwrap();
    let (a, own) = (sim.pressure_matrix(), sim.pressure_matrix_from_each_row());
    assert_eq!(own.asymmetry(), 0.0);
    let (sa, so) = (a.to_sprs(), own.to_sprs());
    assert_eq!(sa.nnz(), so.nnz());
    assert!(so.iter().all(|(v, (i, j))| sa.get(i, j) == Some(v)));
}

#[test]
fn free_slip_walls_see_no_divergence_from_fluid_sliding_along_them() {
    let case = still_water_2d("wall_divergence = \"free_slip\"", "cubic");
    let mut scene = Scene::build(&case.layout());
    // The fluid a quarter of D off the wall's rows along x: on the lattice itself the floor is
    // symmetric about each fluid particle and the paper's divergence vanishes too.
    let d = case.particles.spacing_m;
    for i in 0..scene.particles.len() {
        if scene.particles.kind[i].is_fluid() {
            scene.particles.pos[i][0] += 0.25 * d;
        }
    }
    let mut sim = Simulation::new(case.params(), scene);
    sim.step().unwrap();
    let p = &sim.scene.particles;
    // Every fluid particle sliding along the floor at 1 m/s, the walls at rest.
    let u: Vec<[f64; 3]> = (0..p.len())
        .map(|i| {
            if p.kind[i].is_fluid() {
                [1.0, 0.0, 0.0]
            } else {
                [0.0; 3]
            }
        })
        .collect();
    let rows = unknown_rows(&sim);
    let slip = sim.row_inputs(1.0, &rows, &u);
    let no_slip = Method {
        wall_divergence: crate::engine::model::WallDivergence::NoSlip,
        ..sim.params.method
    };
    let paper = RowInputs {
        method: &no_slip,
        ..sim.row_inputs(1.0, &rows, &u)
    };
    let mut checked = 0;
    for i in 0..p.len() {
        let x = p.pos[i];
        if p.kind[i].is_fluid() && x[2] < d && x[0] > 0.15 && x[0] < 0.25 {
            let me = sim.unknown_of[i] as usize;
            let (s, q) = (slip.divergence(me).0, paper.divergence(me).0);
            // The paper's walls at rest: the bottom row sees the floor's particles pass.
            assert!(q.abs() > 1e-3, "paper {q}");
            assert!(s.abs() < 1e-9 * q.abs(), "free slip {s}, paper {q}");
            checked += 1;
        }
    }
    assert!(checked > 2);
}

#[test]
fn close_packed_still_water_starts_at_rest_with_full_interior_coverage() {
    let case = still_water_2d("", "close_packed");
    let layout = case.layout();
    let scene = Scene::build(&layout);
    let d = case.particles.spacing_m;
    // One particle per D^2: the fluid's area over its count is D^2 to within a row.
    let h = crate::stages::relax::water_depth(&layout, &scene);
    assert!((h / 0.2 - 1.0).abs() < 0.1, "depth {h}");
    let mut sim = Simulation::new(case.params(), scene);
    sim.step().unwrap();
    let g = sim.geometry;
    let p = &sim.scene.particles;
    let pairs = sim.pairs.view(&sim.search.lists);
    let mut interior = 0;
    for i in 0..p.len() {
        let x = p.pos[i];
        // Interior: more than r_e from the walls and the surface (walls continue the lattice).
        if p.kind[i].is_fluid()
            && x[2] > g.re
            && x[2] < h - g.re - d
            && x[0] > g.re
            && x[0] < 0.4 - g.re
        {
            let s: f64 = pairs
                .all(sim.row_of[i] as usize)
                .iter()
                .map(|q| q.ds())
                .sum();
            assert!(
                (s / g.area - 1.0).abs() < 1e-4,
                "S/A = {} at {x:?}",
                s / g.area
            );
            interior += 1;
        }
    }
    assert!(interior > 3, "{interior} interior particles");
}

/// Still water, D = 20 mm, water 0.2 m deep in a tank 0.4 x 0.6 m, with one fluid particle `depth` behind
/// the right wall's inner face at z = 0.45 m, out of reach of any other fluid.
fn still_water_with_drop_in_wall(method: &str, depth: f64) -> (Simulation, Simulation) {
    let case = Case::parse(
        &format!(
            "name = \"drop\"\ndimension = 2\n[particles]\nspacing_m = 0.02\n[tank]\nlength_m = 0.4\n\
             height_m = 0.6\n[[water]]\nx_m = [0.0, 0.4]\nz_m = [0.0, 0.2]\n[method]\n{method}\n"
        ),
        "test",
    )
    .unwrap();
    let without = Simulation::new(case.params(), Scene::build(&case.layout()));
    let mut scene = Scene::build(&case.layout());
    scene
        .particles
        .push([scene.snapped[0] + depth, 0.0, 0.45], Kind::Fluid);
    (Simulation::new(case.params(), scene), without)
}

#[test]
fn a_drop_against_a_wall_with_no_free_surface_is_held_at_ambient_pressure() {
    // 0.26 D behind the face the wall's particles cover the drop fully (S_i >= A): no p = 0 term, and
    // with its walls it is a singular block of the matrix on its own.
    for method in [
        "",
        "gradient = \"adjoint\"\nwall_pressure = \"extrapolated\"",
    ] {
        let (mut with, mut without) = still_water_with_drop_in_wall(method, 0.0052);
        for _ in 0..5 {
            with.step().unwrap();
            without.step().unwrap();
        }
        assert!(
            with.pressure.held_at_ambient > 0,
            "{method}: the drop was not held"
        );
        let p = &with.scene.particles;
        let drop = (0..p.len())
            .find(|&i| p.kind[i].is_fluid() && p.pos[i][2] > 0.4)
            .expect("the drop is still there");
        assert_eq!(p.pressure[drop], 0.0);
        // Unheld, its pressure grows fiftyfold a step (12 kPa after 5 steps); held, it falls freely but
        // for the walls' viscous drag (2e-8 m/s).
        let v = p.vel[drop];
        assert!(
            v[0].abs() < 1e-9 && (v[2] + 9.81 * 5e-4).abs() < 1e-6,
            "{method}: {v:?}"
        );
        // The water's own pressures are those of the scene without the drop, to the solver's tolerance.
        let q = &without.scene.particles;
        let (mut worst, mut top) = (0.0f64, 0.0f64);
        for i in (0..q.len()).filter(|&i| q.kind[i].is_fluid()) {
            let j = (0..p.len()).find(|&j| p.id[j] == q.id[i]).unwrap();
            worst = worst.max((p.pressure[j] - q.pressure[i]).abs());
            top = top.max(q.pressure[i]);
        }
        assert!(worst < 1e-5 * top, "{method}: {worst} Pa of {top} Pa");
    }
}

#[test]
fn a_fluid_particle_past_a_wall_s_first_row_is_removed_as_escaped() {
    let (mut sim, _) = still_water_with_drop_in_wall("", 0.016);
    let fluid = sim.scene.particles.fluid_count();
    sim.step().unwrap();
    assert_eq!(sim.escaped, 1);
    assert_eq!(sim.scene.particles.fluid_count(), fluid - 1);
}

/// One step of 2D water spreading apart (u = k (x - x_c), w = -k z, a divergence-free stretch pulling
/// the middle into tension), the pressure system recorded; the scene's unknowns' kept pressures.
fn stretched_water(clip_solve: &str) -> (Simulation, PressureSystem, Vec<f64>) {
    let case = Case::parse(
        &format!(
            "name = \"stretch\"\ndimension = 2\n[particles]\nspacing_m = 0.02\n[tank]\nlength_m = 0.6\n\
             height_m = 0.6\n[[water]]\nx_m = [0.1, 0.5]\nz_m = [0.0, 0.2]\n[method]\n\
             clip_negative_pressure = true\n{clip_solve}\n"
        ),
        "test",
    )
    .unwrap();
    let mut scene = Scene::build(&case.layout());
    let p = &mut scene.particles;
    for i in (0..p.len()).filter(|&i| p.kind[i].is_fluid()) {
        let [x, _, z] = p.pos[i];
        p.vel[i] = [2.0 * (x - 0.3), 0.0, -2.0 * z];
    }
    let mut sim = Simulation::new(case.params(), scene);
    sim.pressure.record_system = true;
    sim.step().unwrap();
    let sys = sim.pressure.last_system.take().expect("recorded");
    let mut x = vec![0.0; sys.rhs.len()];
    for (i, &u) in sim.unknown_map().iter().enumerate() {
        if u != NONE {
            x[u as usize] = sim.scene.particles.pressure[i];
        }
    }
    (sim, sys, x)
}

#[test]
fn the_active_set_keeps_eq_6_wherever_the_pressure_is_positive() {
    // Clipped after the solve, a row next to a clipped one keeps the value solved with its neighbour's
    // negative pressure: eq. 6 no longer holds there. Held at 0 inside the solve, every row with p > 0
    // satisfies it, with its held neighbours at the free surface's p = 0.
    let row_error = |sys: &PressureSystem, x: &[f64]| {
        let mut ax = vec![0.0; x.len()];
        sys.matrix.mul(x, &mut ax);
        let scale = sys.rhs.iter().map(|b| b.abs()).fold(0.0, f64::max);
        (0..x.len())
            .filter(|&u| x[u] > 0.0)
            .map(|u| (ax[u] - sys.rhs[u]).abs() / scale)
            .fold(0.0, f64::max)
    };
    let (after, sys_a, xa) = stretched_water("");
    let (held, sys_h, xh) = stretched_water("clip_solve = \"active_set\"");
    assert!(xa.iter().chain(&xh).all(|&v| v >= 0.0));
    assert_eq!(after.pressure.held_negative, 0);
    assert!(
        held.pressure.held_negative > 10 && held.pressure.active_set_solves >= 1,
        "{} held in {} extra solves",
        held.pressure.held_negative,
        held.pressure.active_set_solves
    );
    let (ea, eh) = (row_error(&sys_a, &xa), row_error(&sys_h, &xh));
    assert!(
        ea > 1e-2,
        "clipped after the solve: eq. 6 off by {ea} of the source"
    );
    assert!(eh < 1e-6, "active set: eq. 6 off by {eh} of the source");
}

#[test]
fn the_reachable_source_keeps_still_water_hydrostatic() {
    // Gravity's source is one the gradient reaches: solved again from the divergence its pressure's
    // gradient removes, the pressure is still rho g (h - z).
    let method = "wall_pressure = \"extrapolated\"\npressure_source = \"reachable\"";
    for steps in [20, 200] {
        let reach = floor_wall_error(&still_water_2d(method, "cubic"), steps);
        let case = floor_wall_error(
            &still_water_2d("wall_pressure = \"extrapolated\"", "cubic"),
            steps,
        );
        eprintln!("{steps} steps: floor walls against rho g (h - z): reachable {reach:.4}, divergence {case:.4}");
        // Measured: 0.7 % and 2.5 % (the divergence's: 2.1 % and 2.4 %).
        assert!(reach < 0.03, "{steps} steps: {reach}");
    }
}
