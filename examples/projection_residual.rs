//! Research run for reports/accuracy: a dam break or still water from the lattice with the library's time
//! loop (the gate lifted as `fvp simulate` lifts it), no archive, writing every step's probes and the
//! projection's diagnostics (`ProjectionDiagnostics`: the divergence of v* and of v^{n+1} per class of
//! rows) to CSV files.
//!
//!     cargo run --release --example projection_residual -- CASE.toml OUT_DIR [END_TIME_S] [--seed N]
//!
//! `--seed N` moves the fluid particles of the start as trial N of `fvp trials` does (the perturbation of
//! src/stages/perturbation.rs, amplitude `DEFAULT_TRIAL_AMPLITUDE` D), to measure the spread of one run.
//!
//! OUT_DIR/probes.csv: time and one column per probe (as `fvp simulate` writes it), then for each wall
//! sensor a column `row_NAME_Pa`: the hat-weighted mean pressure of the wall particles of the first row
//! behind its face (depth up to 1.1 D, weight 1 - |offset along the face| / D), an estimator that needs
//! no cubic lattice (the `wall_surface` estimator reads the cubic lattice's cells, so it finds nothing
//! on close-packed walls);
//! OUT_DIR/diagnostics.csv: time, dt, kinetic energy, max speed, the divergence columns, pressure range;
//! OUT_DIR/wall_fluid.csv: for each wall sensor, the mean pressure of the fluid within 1.5 D of its
//! centre as solved (signed, before any clipping) and as kept, and how many particles that is;
//! OUT_DIR/summary.txt: the end (time reached, or the error).

use fvp::case::Case;
use fvp::engine::model::Dimension;
use fvp::engine::scene::{Kind, Particles, Scene};
use fvp::engine::time_step::Simulation;
use fvp::probes::Probe;
use fvp::probes::ProbeSet;
use fvp::stages::perturbation::Perturbation;
use fvp::stages::relax::{hydrostatic_fit, water_depth};
use std::io::Write;

fn main() -> anyhow::Result<()> {
    fvp::engine::pool::on_pool(Some(1), run)?
}

fn run() -> anyhow::Result<()> {
    let mut a: Vec<String> = std::env::args().collect();
    let seed = match a.iter().position(|s| s == "--seed") {
        Some(k) => {
            let v: u64 = a[k + 1].parse()?;
            a.drain(k..k + 2);
            Some(v)
        }
        None => None,
    };
    let (case, _) = Case::load(std::path::Path::new(&a[1]))?;
    let out = std::path::PathBuf::from(&a[2]);
    let end: f64 = match a.get(3) {
        Some(s) => s.parse()?,
        None => case.simulate.end_time_s,
    };
    std::fs::create_dir_all(&out)?;
    let layout = case.layout();
    let mut scene = Scene::build(&layout);
    if let Some(seed) = seed {
        let pert = Perturbation {
            seed,
            amplitude_over_spacing: fvp::case::DEFAULT_TRIAL_AMPLITUDE,
        };
        pert.apply(&mut scene.particles, scene.spacing, case.dimension);
    }
    let (probes, _) = case.probes_snapped();
    // The first-row wall estimator of every wall sensor: (particle indices, weights); the wall particles
    // do not move or get reordered in this loop's lifetime of a fixed scene (only fluid can escape).
    let rows: Vec<(String, Vec<(u32, f64)>)> = probes
        .iter()
        .filter_map(|pr| match pr {
            Probe::Pressure(s) if s.estimator == fvp::probes::PressureEstimator::WallSurface => {
                Some((
                    s.name.clone(),
                    first_row(&scene.particles, pr, scene.spacing),
                ))
            }
            _ => None,
        })
        .collect();
    let mut sim = Simulation::new(case.params(), scene);
    // The gate: removed at once, or lifted by its law as the run goes (as `fvp simulate` does).
    if let Some((lift, top)) = case.gate_motion() {
        sim.open_gate(lift, top);
    }
    sim.diagnose = true;
    let geometry = sim.geometry;
    let mut set = ProbeSet::new(probes.clone(), &sim.scene.particles, &geometry);
    let mut pf = std::io::BufWriter::new(std::fs::File::create(out.join("probes.csv"))?);
    let names: Vec<String> = probes
        .iter()
        .map(|p| format!("{}_{}", p.name(), p.units().replace('/', "p")))
        .collect();
    let row_names: Vec<String> = rows.iter().map(|(n, _)| format!("row_{n}_Pa")).collect();
    writeln!(pf, "time_s,{},{}", names.join(","), row_names.join(","))?;
    // Beside each wall sensor: the fluid within 1.5 D of its centre, its mean pressure as solved (signed)
    // and as kept (clipped where the case clips), every step.
    let centres: Vec<(String, [f64; 3])> = probes
        .iter()
        .filter_map(|pr| match pr {
            Probe::Pressure(s) if s.estimator == fvp::probes::PressureEstimator::WallSurface => {
                Some((s.name.clone(), pr.position()))
            }
            _ => None,
        })
        .collect();
    let mut wf = std::io::BufWriter::new(std::fs::File::create(out.join("wall_fluid.csv"))?);
    let cols: Vec<String> = centres
        .iter()
        .map(|(n, _)| format!("signed_{n}_Pa,kept_{n}_Pa,count_{n}"))
        .collect();
    writeln!(wf, "time_s,dt_s,{}", cols.join(","))?;
    let mut df = std::io::BufWriter::new(std::fs::File::create(out.join("diagnostics.csv"))?);
    writeln!(
        df,
        "time_s,dt_s,kinetic_energy_j,max_speed_mps,div_star_interior,div_star_surface,div_star_walls,\
         div_interior,div_surface,div_walls,p_min,p_max,cg_iterations,min_x,min_z,min_fluid,min_coverage"
    )?;
    // Still water: the hydrostatic fit every 0.05 s (meaningful without a gate).
    let depth = water_depth(&layout, &sim.scene);
    let mut hf = std::io::BufWriter::new(std::fs::File::create(out.join("hydro.csv"))?);
    writeln!(
        hf,
        "time_s,bottom_rel,slope_rel,residual_pa,max_speed_mps,kinetic_energy_jpkg"
    )?;
    let three = case.dimension == Dimension::Three;
    let d = case.particles.spacing_m;
    let mass = sim.scene.particles.fluid_count() as f64
        * case.fluid.density_kgpm3
        * if three { d * d * d } else { d * d };
    let mut next_fit = 0.05;
    let mut values = Vec::new();
    let mut result = format!("reached {end} s");
    while sim.time < end - 1e-12 {
        let rep = match sim.step() {
            Ok(r) => r,
            Err(e) => {
                result = format!("stopped at {:.4} s: {e}", sim.time);
                break;
            }
        };
        set.measure_into(&sim.scene.particles, &sim.geometry, &mut values);
        let mut line: Vec<String> = values.iter().map(|v| format!("{v:.6e}")).collect();
        for (_, taps) in &rows {
            line.push(format!("{:.6e}", row_pressure(&sim.scene.particles, taps)));
        }
        writeln!(pf, "{:.7},{}", rep.time, line.join(","))?;
        if rep.time >= next_fit - 1e-9 {
            let h = hydrostatic_fit(&sim, depth);
            writeln!(
                hf,
                "{:.4},{:.6},{:.6},{:.3},{:.5},{:.4e}",
                rep.time,
                h.fit_bottom_pa / h.expected_bottom_pa - 1.0,
                h.slope_rel - 1.0,
                h.residual_rms_pa,
                rep.max_speed,
                rep.kinetic_energy / mass
            )?;
            next_fit += 0.05;
        }
        let d = &sim.diagnostics;
        let p = &sim.scene.particles;
        let near: Vec<String> = centres
            .iter()
            .map(|(_, c)| {
                let (mut signed, mut kept, mut n) = (0.0, 0.0, 0usize);
                for i in 0..p.len() {
                    let r2: f64 = (0..3).map(|k| (p.pos[i][k] - c[k]).powi(2)).sum();
                    if p.kind[i].is_fluid() && r2 <= (1.5 * sim.geometry.spacing).powi(2) {
                        signed += d.signed.get(i).copied().unwrap_or(0.0);
                        kept += p.pressure[i];
                        n += 1;
                    }
                }
                let m = n.max(1) as f64;
                format!("{:.6e},{:.6e},{n}", signed / m, kept / m)
            })
            .collect();
        writeln!(wf, "{:.7},{:.3e},{}", rep.time, rep.dt, near.join(","))?;
        writeln!(
            df,
            "{:.7},{:.3e},{:.6e},{:.5},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{},{:.4},{:.4},{},{:.3}",
            rep.time,
            rep.dt,
            rep.kinetic_energy,
            rep.max_speed,
            d.predicted[0],
            d.predicted[1],
            d.predicted[2],
            d.corrected[0],
            d.corrected[1],
            d.corrected[2],
            d.pressure_range[0],
            d.pressure_range[1],
            rep.pressure.iterations,
            d.min_at[0],
            d.min_at[2],
            u8::from(d.min_is_fluid),
            d.min_coverage
        )?;
    }
    hf.flush()?;
    wf.flush()?;
    pf.flush()?;
    df.flush()?;
    std::fs::write(
        out.join("summary.txt"),
        format!("{result}\nsteps {}\n", sim.steps),
    )?;
    println!("{result} ({} steps)", sim.steps);
    Ok(())
}

/// The wall particles of the first row behind a sensor's face, by id, with hat weights
/// 1 - |offset along the face| / D (normalised to sum 1): those at a depth in (0, 1.1 D] behind the
/// sensor centre along its normal.
fn first_row(p: &Particles, probe: &Probe, d: f64) -> Vec<(u32, f64)> {
    let (c, n) = (probe.position(), probe.normal());
    let mut taps = Vec::new();
    for i in 0..p.len() {
        if p.kind[i] != Kind::Wall {
            continue;
        }
        let r: [f64; 3] = [0, 1, 2].map(|k| p.pos[i][k] - c[k]);
        let depth = -(r[0] * n[0] + r[1] * n[1] + r[2] * n[2]);
        let along = (0..3)
            .map(|k| (r[k] + depth * n[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        if depth > 0.0 && depth <= 1.1 * d && along < d {
            taps.push((p.id[i], 1.0 - along / d));
        }
    }
    let total: f64 = taps.iter().map(|t| t.1).sum();
    taps.iter().map(|&(id, w)| (id, w / total)).collect()
}

/// The first-row estimate: the weighted pressure of the taps' particles (found by id).
fn row_pressure(p: &Particles, taps: &[(u32, f64)]) -> f64 {
    taps.iter()
        .map(|&(id, w)| {
            p.id.iter()
                .position(|&j| j == id)
                .map_or(0.0, |i| w * p.pressure[i])
        })
        .sum()
}
