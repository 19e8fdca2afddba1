use anyhow::{bail, Context};
use clap::Args;
use fvp::archive::{ArchiveWriter, Provenance};
use fvp::case::Case;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args)]
pub struct RelaxArgs {
    /// The case file (TOML).
    pub case: PathBuf,
    /// Output folder (default: runs/<case name>/).
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
    /// Replace an existing relax.h5 in the output folder.
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: RelaxArgs) -> anyhow::Result<()> {
    let (case, text) = Case::load(&a.case)?;
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&case.name));
    let h5 = dir.join("relax.h5");
    if h5.exists() && !a.force {
        bail!(
            "{} exists already: pass --force to replace it, or -o DIR to write elsewhere",
            h5.display()
        );
    }
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;

    let start = Instant::now();
    let end = case.relax.end_time_s;
    let bar = ProgressBar::new((end * 1e4).round() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "relax {bar:30} t = {msg} [{elapsed_precise} < {eta_precise}]",
        )
        .expect("valid template"),
    );
    let mut last = Instant::now();
    let outcome = fvp::relax::relax(&case, |rep, _sim| {
        if last.elapsed().as_millis() > 200 {
            last = Instant::now();
            bar.set_position((rep.time * 1e4) as u64);
            bar.set_message(format!(
                "{:.4} s, {} CG iterations, max speed {:.3} m/s",
                rep.time, rep.pressure.iterations, rep.max_speed
            ));
        }
    });
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let summary = outcome.summary(&case, wall);

    // Written under a temporary name and renamed when complete: relax.h5 is never half-written.
    let tmp = dir.join("relax.h5.tmp");
    {
        let prov = Provenance::here(None);
        let mut w = ArchiveWriter::create(&tmp, "fvp-relax", case.dimension.into(), &text, &prov)?;
        let p = &outcome.sim.scene.particles;
        w.write_static(p, false)?;
        w.write_step(
            outcome.sim.time,
            outcome.sim.steps,
            case.time.dt_s,
            p,
            |k| k == fvp::scene::Kind::Fluid || k == fvp::scene::Kind::Gate,
        )?;
        let h = &outcome.history;
        let col =
            |f: &dyn Fn(&fvp::relax::RelaxSample) -> f64| h.iter().map(f).collect::<Vec<f64>>();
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
        w.root_attr("summary_json", &serde_json::to_string(&summary)?)?;
    }
    std::fs::rename(&tmp, &h5)
        .with_context(|| format!("cannot move {} to {}", tmp.display(), h5.display()))?;
    let json = dir.join("relax.json");
    std::fs::write(&json, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", json.display()))?;

    let hs = &summary.hydrostatic;
    println!(
        "relax {}: {} fluid + {} wall particles, {} steps to t = {:.4} s in {:.1} s ({:.3e} particle-steps/s)",
        case.name, summary.run.particles.fluid, summary.run.particles.wall, summary.run.steps, summary.run.sim_time_s, wall,
        summary.run.particle_steps_per_s
    );
    println!("  {}", summary.stop_reason);
    println!(
        "  bottom pressure: fit {:.1} Pa vs rho g h = {:.1} Pa (error {:.3} %), slope {:.4} rho g, residual RMS {:.1} Pa",
        hs.fit_bottom_pa, hs.expected_bottom_pa, 100.0 * hs.rel_error, hs.slope_rel, hs.residual_rms_pa
    );
    println!(
        "  max speed {:.4} m/s, escaped {}, CG iterations mean {:.1} max {}; measures: {}",
        summary.max_speed_mps,
        summary.escaped,
        summary.solver.mean_iterations,
        summary.solver.max_iterations,
        summary.measures
    );
    println!("  wrote {} and {}", h5.display(), json.display());
    if let Some(e) = &outcome.error {
        bail!(
            "relaxation of {} stopped at t = {:.4} s: {e} (the history up to it is in {})",
            a.case.display(),
            outcome.sim.time,
            h5.display()
        );
    }
    Ok(())
}
