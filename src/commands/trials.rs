use super::progress::StageBar;
use anyhow::{bail, Context};
use clap::Args;
use fvp::case::Case;
use fvp::stages::relax::relax_to_dir;
use fvp::stages::trials::{case_trials, run_trials, TrialsOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Args)]
pub struct TrialsArgs {
    /// The case file (TOML).
    pub case: PathBuf,
    /// Number of trials (default: the case's [trials] count, else 5).
    #[arg(short = 'n', long = "count")]
    pub count: Option<usize>,
    /// Run folder holding relax.h5 (made first when missing; default: runs/<case name>/).
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
    /// Folder holding the experiment's data folder, instead of the case's `validation.data_dir` or, when
    /// it names none, data/ beside the manifest.
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
}

pub fn run(a: TrialsArgs) -> anyhow::Result<()> {
    let (case, text) = Case::load(&a.case)?;
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&case.name));
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the Ctrl-C handler")?;
    }
    if !dir.join("relax.h5").exists() {
        let mut bar = StageBar::new("relax");
        bar.stage("relax", case.relax.end_time_s);
        let run = relax_to_dir(&case, &text, &dir, true, |rep, _| bar.step(rep));
        bar.finish();
        let run = run?;
        if let Some(e) = &run.outcome.error {
            bail!("the relaxation stopped: {e}");
        }
    }
    let resolve = |p: &Option<String>| p.as_ref().map(|r| Case::resolve(&a.case, r));
    let (count, amplitude) = case_trials(&case);
    let opts = TrialsOptions {
        dir: dir.clone(),
        experiment: resolve(&case.validation.experiment),
        data_dir: a
            .data_dir
            .clone()
            .or_else(|| resolve(&case.validation.data_dir)),
        count: a.count.unwrap_or(count),
        amplitude_over_spacing: amplitude,
    };
    let mut bar = StageBar::new("trials");
    let mut current = 0;
    let out = run_trials(&case, &text, &opts, &stop, |k, rep| {
        if k != current {
            current = k;
            bar.stage(
                &format!("trial {k}/{}", opts.count),
                case.simulate.end_time_s,
            );
        }
        bar.step(rep)
    });
    bar.finish();
    let s = out?;
    println!("trials {}: {} runs, {}", s.case, s.count, s.perturbation);
    for (probe, metrics) in &s.metrics {
        for (m, e) in metrics {
            if let Some(ci) = &e.interval {
                println!(
                    "  {probe} {m}: {:.4e} +- {:.2e} (95 %, {} trials)",
                    ci.mean, ci.half_width, ci.n
                );
            }
        }
    }
    for t in &s.tolerances {
        println!(
            "  tolerance {} {} <= {}: {}",
            t.probe, t.metric, t.max_abs, t.verdict
        );
    }
    println!(
        "  {} of {} tolerances met on the interval, {} undecided; wrote {}",
        s.passed,
        s.tolerances.len(),
        s.undecided,
        dir.join("trials.json").display()
    );
    if let Some(first) = s.stopped.first() {
        bail!(
            "{} of {} trials stopped before the end (trial {} at t = {:.4} s: {}); trials.json summarises the {} that finished",
            s.stopped.len(),
            opts.count,
            first.trial,
            first.time_s,
            first.reason,
            s.count
        );
    }
    Ok(())
}
