//! Stability facts that must hold whatever the method options (the fast part of the stress tests; the
//! long runs are `examples/stress.rs`, their results `reports/stress/README.md`):
//! - a closed tank filled completely (no free surface, so the pressure is defined only up to a constant)
//!   runs without a solver failure and keeps a bounded, hydrostatic pressure gradient, at a steady level;
//! - particles that splash out of an open-topped tank are removed, counted in `escaped`, and the run goes
//!   on to its end;
//! - a run pushed beyond its stable time step stops with a clear message (`SimError::Unstable`, exit code
//!   1 and the message on stderr) rather than writing non-finite values, and the state it stops in is
//!   the state before the failed step, not the blown-up one.

use super::support::{assert_fails_with, fvp, write_case};
use fvp::case::Case;
use fvp::engine::scene::Scene;
use fvp::engine::time_step::{SimError, Simulation};
use fvp::stages::relax::hydrostatic_fit;

/// A closed tank 0.3 m x 0.1 m, completely filled (15 x 5 fluid particles at D = 20 mm), paper mode.
const CLOSED: &str = include_str!("../fixtures/closed_full_2d.toml");

#[test]
fn a_closed_filled_tank_runs_without_solver_failure_and_stays_hydrostatic() {
    let case = Case::parse(CLOSED, "closed").unwrap();
    let mut sim = Simulation::new(case.params(), Scene::build(&case.layout()));
    let n0 = sim.scene.particles.fluid_count();
    assert_eq!(n0, 75);
    let rho_g_h = 1000.0 * 9.81 * 0.1;
    for step in 0..1000 {
        let rep = sim
            .step()
            .unwrap_or_else(|e| panic!("step {step} of the closed tank failed: {e}"));
        assert!(rep.pressure.converged, "step {step}: {:?}", rep.pressure);
        assert_eq!(rep.outside, 0, "step {step}: fluid inside the walls or lid");
        // Bounded: no pressure beyond a few times the hydrostatic range, at any step.
        let p = &sim.scene.particles;
        let worst = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .map(|i| p.pressure[i].abs())
            .fold(0.0, f64::max);
        assert!(
            worst.is_finite() && worst < 10.0 * rho_g_h,
            "step {step}: |p| up to {worst:.0} Pa (rho g H = {rho_g_h:.0} Pa)"
        );
    }
    assert_eq!(sim.scene.particles.fluid_count(), n0);
    assert_eq!(sim.escaped, 0);
    // Hydrostatic: the pressure rises with depth at rho g (the level itself is free in a closed tank).
    let fit = hydrostatic_fit(&sim, 0.1);
    assert!(
        (fit.slope_rel - 1.0).abs() < 0.1,
        "slope {:.3} rho g, {fit:?}",
        fit.slope_rel
    );
    assert!(fit.residual_rms_pa < 0.1 * rho_g_h, "{fit:?}");
    // Still water stays still: no spurious flow beyond a few cm/s after 0.1 s.
    let p = &sim.scene.particles;
    let vmax = (0..p.len())
        .filter(|&i| p.kind[i].is_fluid())
        .map(|i| p.vel[i].iter().map(|v| v * v).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    assert!(vmax < 0.05, "max speed {vmax:.4} m/s after 0.1 s");
}

/// The level of the pressure in the closed tank at the lid (the mean pressure of the top row of fluid
/// particles) over a run.
fn lid_pressure(sim: &Simulation) -> f64 {
    let p = &sim.scene.particles;
    let top = sim.scene.snapped[2] - sim.scene.spacing;
    let (mut s, mut n) = (0.0, 0.0);
    for i in 0..p.len() {
        if p.kind[i].is_fluid() && p.pos[i][2] > top {
            s += p.pressure[i];
            n += 1.0;
        }
    }
    s / n
}

#[test]
fn a_closed_filled_tank_has_a_steady_pressure_level() {
    // Without a free surface the Poisson system fixes the pressure only up to a constant. Whatever
    // constant the method settles on (a gauge), it must be a property of the state: water at rest keeps
    // the level it has once the pressure has built up. The gauge of a nearly closed tank fixes it
    // (docs/method.md §5; reports/stress/README.md, "Closed tank").
    let case = Case::parse(CLOSED, "closed").unwrap();
    let mut sim = Simulation::new(case.params(), Scene::build(&case.layout()));
    let rho_g_h = 1000.0 * 9.81 * 0.1;
    let mut levels = Vec::new();
    for step in 0..3000 {
        sim.step().unwrap();
        if step >= 500 && step % 100 == 0 {
            levels.push(lid_pressure(&sim));
        }
    }
    let (lo, hi) = levels
        .iter()
        .fold((f64::MAX, f64::MIN), |a, &v| (a.0.min(v), a.1.max(v)));
    assert!(
        hi - lo < 0.1 * rho_g_h,
        "the pressure at the lid wandered over {lo:.0}..{hi:.0} Pa between t = 0.05 and 0.3 s \
         (rho g H = {rho_g_h:.0} Pa): nothing fixes the level of the pressure in a closed tank"
    );
}

/// An open tank 0.4 m x 0.2 m with a layer of water at rest 60 mm deep, and a blob of 3 x 3 particles
/// above it thrown towards the right wall at (4, 0, 2) m/s: it flies over the wall (its top at 0.2 m)
/// and out of the domain at about 0.08 s.
const THROWN: &str = include_str!("../fixtures/thrown_2d.toml");

#[test]
fn particles_splashing_out_of_an_open_tank_are_counted_and_the_run_goes_on() {
    let case = Case::parse(THROWN, "thrown").unwrap();
    let mut scene = Scene::build(&case.layout());
    let p = &mut scene.particles;
    let mut blob = 0;
    for i in 0..p.len() {
        if p.kind[i].is_fluid() && p.pos[i][2] > 0.09 {
            p.vel[i] = [4.0, 0.0, 2.0];
            blob += 1;
        }
    }
    assert_eq!(blob, 9);
    let n0 = p.fluid_count();
    let mut sim = Simulation::new(case.params(), scene);
    for step in 0..1500 {
        sim.step()
            .unwrap_or_else(|e| panic!("step {step} after the splash: {e}"));
    }
    assert_eq!(
        sim.escaped, blob,
        "every particle of the blob left the tank"
    );
    assert_eq!(sim.scene.particles.fluid_count(), n0 - blob);
    // The rest goes on as before: the layer at rest, inside the tank.
    let p = &sim.scene.particles;
    for i in 0..p.len() {
        if p.kind[i].is_fluid() {
            assert!(sim.scene.in_tank(&p.pos[i]), "{:?}", p.pos[i]);
            assert!(
                p.pos[i][2] < 0.1,
                "a blob particle is still there: {:?}",
                p.pos[i]
            );
        }
    }
}

/// A small dam break at dt = 0.02 s, a hundred times the paper's step: far beyond what the method
/// bears at D = 20 mm (the Courant scan of reports/stress finds the limit near dt = 0.5 D / sqrt(2 g H)).
const TOO_LONG_A_STEP: &str = include_str!("../fixtures/too_long_a_step_2d.toml");

#[test]
fn a_run_beyond_its_stable_time_step_stops_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), TOO_LONG_A_STEP);
    let out = dir.path().join("run");
    let r = fvp()
        .arg("simulate")
        .arg(&case)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    // One line that says what happened, when, and what to do.
    assert_fails_with(&r, &["unstable", "reduce the time step", "run.h5"]);
    // Everything written up to the failure is finite (no NaN or inf reached the files).
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("simulate.json")).unwrap()).unwrap();
    assert!(s["error"].as_str().unwrap().contains("unstable"), "{s}");
    let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    for row in csv.lines().skip(1) {
        for v in row.split(',') {
            let x: f64 = v.parse().unwrap_or_else(|_| panic!("{v:?} in {row:?}"));
            assert!(x.is_finite(), "non-finite value in probes.csv: {row}");
        }
    }
}

#[test]
fn an_unstable_step_leaves_the_state_before_it() {
    // The contract of Simulation::step: on error the particles are those of the start of the failed
    // step's update, so the last snapshot of a failed run is the last sound state, not the blown-up one.
    let case = Case::parse(TOO_LONG_A_STEP, "too_long").unwrap();
    let mut sim = Simulation::new(case.params(), Scene::build(&case.layout()));
    let mut failed = None;
    for _ in 0..50 {
        let before = sim.scene.particles.pos.clone();
        let ids = sim.scene.particles.id.clone();
        match sim.step() {
            Ok(_) => {}
            Err(e) => {
                failed = Some((e, before, ids));
                break;
            }
        }
    }
    let (e, before, ids) = failed.expect("dt = 0.02 s must blow up within 50 steps");
    assert!(
        matches!(e, SimError::Unstable { .. }),
        "expected SimError::Unstable, got {e}"
    );
    let p = &sim.scene.particles;
    let mut moved = 0.0f64;
    for i in 0..p.len() {
        // Particles are matched by id: the failed step may have reordered them.
        let k = ids.iter().position(|&id| id == p.id[i]).unwrap();
        for (x, x0) in p.pos[i].iter().zip(&before[k]) {
            moved = moved.max((x - x0).abs());
        }
    }
    assert!(
        moved == 0.0,
        "after `{e}` the particles are not those before the failed step: moved up to {moved:.3} m \
         (the run's last snapshot then holds the blown-up state)"
    );
}

#[test]
fn trials_that_go_unstable_are_kept_in_trials_json_and_fail_the_command() {
    // The too-long step for the dam break, a sound one for the relaxation before it: every trial stops.
    let text = TOO_LONG_A_STEP.replace("[time]", "[gate]\nx_m = 0.3\n[relax]\nmin_time_s = 0.02\nend_time_s = 0.05\n[relax.time]\npolicy = \"fixed\"\ndt_s = 1.0e-3\n[time]");
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), &text);
    let out = dir.path().join("run");
    let trials = || {
        fvp()
            .args(["trials", "-n", "2", "--threads", "1", "-o"])
            .arg(&out)
            .arg(&case)
            .output()
            .unwrap()
    };
    assert_fails_with(
        &trials(),
        &[
            "2 of 2 trials stopped",
            "trial 1 at t =",
            "unstable",
            "trials.json",
        ],
    );
    // The stops are results, written down with their folders, which keep the runs up to the stop.
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trials.json")).unwrap()).unwrap();
    let stopped = s["stopped"].as_array().unwrap();
    assert_eq!(stopped.len(), 2, "{s}");
    assert_eq!(s["count"].as_u64(), Some(0), "{s}");
    for (k, t) in stopped.iter().enumerate() {
        assert_eq!(t["trial"].as_u64(), Some(k as u64 + 1));
        assert!(t["reason"].as_str().unwrap().contains("unstable"), "{t}");
        let time = t["time_s"].as_f64().unwrap();
        assert!(time > 0.0 && time < 1.0, "{t}");
        assert!(out
            .join(t["dir"].as_str().unwrap())
            .join("simulate.json")
            .exists());
    }
    // Run again, the trials are not: each folder already holds that trial, same case, layout and seed.
    let archive = out.join("trials/trial_01/run.h5");
    let before = std::fs::metadata(&archive).unwrap().modified().unwrap();
    assert_eq!(trials().status.code(), Some(1));
    assert_eq!(
        std::fs::metadata(&archive).unwrap().modified().unwrap(),
        before
    );
    let s2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trials.json")).unwrap()).unwrap();
    assert_eq!(s2["stopped"], s["stopped"]);
}
