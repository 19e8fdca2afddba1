//! The whole user job in one call: relax still water, run the dam break from the relaxed layout, analyse
//! it against the case's experiment, plot it and write the validation report (docs/architecture.md, "Command line").
//!
//! Every stage leaves a stamp in `DIR/pipeline.json`: the SHA-256 of its inputs (the parts of the case it
//! reads, the files of the stages before it, the code that runs it: [`stage_code`]) and of the files it
//! wrote. A stage
//! whose inputs hash is unchanged and whose files are still those it wrote is reused, not rerun. The
//! record is rewritten after every stage, so a failure leaves the stamps of the stages that completed.

use crate::analysis::run::analyze_run;
use crate::case::{Case, CaseError};
use crate::engine::time_step::StepReport;
use crate::io::archive::{file_hash, now_iso8601, sha256_hex};
use crate::plot::{plot_dir, PlotOptions};
use crate::report::{write_report, ReportOptions};
pub use crate::stages::record::{PipelineRecord, Stage, StageStamp};
use crate::stages::relax::relax_to_dir;
use crate::stages::simulate::{simulate, SimulateOptions};
use crate::stages::trials;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;
use thiserror::Error;

/// Why the pipeline stopped.
#[derive(Debug, Error)]
pub enum PipelineError {
    #[error(transparent)]
    Case(#[from] CaseError),
    #[error("stage {stage}: {message}")]
    Stage {
        stage: &'static str,
        message: String,
    },
    #[error("interrupted during {0}; the files written so far are complete, rerun the pipeline to go on")]
    Interrupted(&'static str),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error(transparent)]
    Lock(#[from] crate::io::lock::LockError),
}

/// What the pipeline reads.
#[derive(Debug, Clone)]
pub struct PipelineOptions {
    pub case_file: PathBuf,
    /// Output folder (default `runs/<case name>/`).
    pub out_dir: Option<PathBuf>,
    /// Folder of the experiment's data folder (`--data-dir`): overrides the case's
    /// `validation.data_dir` and the default, `data/` beside the manifest.
    pub data_dir: Option<PathBuf>,
    /// Rerun every stage even if its stamp matches.
    pub force: bool,
}

/// What the driver tells its display.
pub enum Event<'a> {
    /// A stage begins (`index` from 1 of `count`); a time-stepping stage runs to `end_time_s`.
    Start {
        index: usize,
        count: usize,
        stage: Stage,
        end_time_s: f64,
    },
    /// One time step of relax or simulate.
    Step(&'a StepReport),
    /// A stage ended; `reused` when its stamp matched.
    Done(&'a StageStamp),
}

/// The identity of the code a stage runs (hashes of its modules' sources and Cargo.lock, made by
/// build.rs): a change to the plots does not rerun the dam break, a change to the method does.
pub fn stage_code(stage: Stage) -> String {
    let (physics, analysis, plot, report) = (
        env!("FVP_CODE_PHYSICS"),
        env!("FVP_CODE_ANALYSIS"),
        env!("FVP_CODE_PLOT"),
        env!("FVP_CODE_REPORT"),
    );
    let parts: &[&str] = match stage {
        Stage::Relax | Stage::Simulate => &[physics],
        Stage::Trials => &[physics, analysis],
        Stage::Analyze => &[analysis],
        Stage::Plot => &[plot, analysis],
        Stage::Report => &[report, analysis],
    };
    format!("fvp {} {}", env!("CARGO_PKG_VERSION"), parts.join("+"))
}

/// The case as JSON without the tables a stage does not read.
fn case_part(case: &Case, drop: &[&str]) -> String {
    let mut v = serde_json::to_value(case).expect("plain data serialises");
    if let Some(m) = v.as_object_mut() {
        for k in drop {
            m.remove(*k);
        }
    }
    v.to_string()
}

fn hash_parts(parts: &[&str]) -> String {
    sha256_hex(parts.join("\u{1f}").as_bytes())
}

fn hash_file(dir: &Path, rel: &str) -> Option<String> {
    file_hash(&dir.join(rel)).ok()
}

/// SHA-256 of a file outside the run folder (manifest, budget), or a marker when it cannot be read (the
/// stage then fails with its own message).
fn hash_external(path: &Option<PathBuf>) -> String {
    match path {
        Some(p) => file_hash(p).unwrap_or_else(|e| format!("unreadable {}: {e}", p.display())),
        None => "none".into(),
    }
}

/// The hashes of the experiment's data files, so that new data reruns the analysis.
fn hash_experiment_data(manifest: &Option<PathBuf>, data_dir: Option<&Path>) -> String {
    let (Some(path), Some(data_dir)) = (manifest, data_dir) else {
        return "none".into();
    };
    let Ok(m) = crate::analysis::compare::Manifest::load(path) else {
        return "unreadable manifest".into();
    };
    let folder = data_dir.join(&m.data_folder);
    let mut parts = Vec::new();
    for s in &m.series {
        for f in s.files.iter().chain(s.band_file.iter()) {
            parts.push(file_hash(&folder.join(f)).unwrap_or_else(|_| format!("missing {f}")));
        }
    }
    sha256_hex(parts.join(",").as_bytes())
}

/// Runs every stage in order; `on` sees the progress. Returns the record written to `pipeline.json`.
pub fn run_pipeline(
    opts: &PipelineOptions,
    stop: &AtomicBool,
    on: &mut dyn FnMut(Event),
) -> Result<PipelineRecord, PipelineError> {
    let job = Job::load(opts)?;
    std::fs::create_dir_all(&job.dir).map_err(|e| PipelineError::Io {
        path: job.dir.display().to_string(),
        message: format!("cannot create the output folder: {e}"),
    })?;
    // One pipeline at a time in a folder; its stages share this lock.
    let _lock = crate::io::lock::RunLock::acquire(&job.dir)?;
    let previous = if opts.force {
        None
    } else {
        PipelineRecord::read(&job.dir)
    };
    let mut record = job.new_record(opts);
    let stages: Vec<Stage> = Stage::ALL
        .into_iter()
        .filter(|&s| s != Stage::Trials || job.case.trials.is_some())
        .collect();
    for (k, &stage) in stages.iter().enumerate() {
        let inputs = job.inputs_hash(stage, &record);
        on(Event::Start {
            index: k + 1,
            count: stages.len(),
            stage,
            end_time_s: job.end_time_s(stage),
        });
        let stamp = match job.reusable(previous.as_ref(), stage, &inputs) {
            Some(mut s) => {
                s.status = "reused".into();
                s
            }
            None => job.run(stage, inputs, stop, on)?,
        };
        on(Event::Done(&stamp));
        record.stages.push(stamp);
        record
            .write(&job.dir)
            .map_err(|(path, e)| PipelineError::Io {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
    }
    Ok(record)
}

/// What every stage of one pipeline shares: the case, its folder and the files it names.
struct Job {
    case: Case,
    /// The case file's text.
    text: String,
    dir: PathBuf,
    /// The experiment's manifest, its data folder and the GUM budget (resolved against the case file).
    experiment: Option<PathBuf>,
    data_dir: Option<PathBuf>,
    gum_budget: Option<PathBuf>,
}

impl Job {
    /// Reads the case and resolves the folders and files it names.
    fn load(opts: &PipelineOptions) -> Result<Job, PipelineError> {
        let (case, text) = Case::load(&opts.case_file)?;
        let dir = opts
            .out_dir
            .clone()
            .unwrap_or_else(|| Path::new("runs").join(&case.name));
        let resolve = |p: &Option<String>| p.as_ref().map(|r| Case::resolve(&opts.case_file, r));
        let experiment = resolve(&case.validation.experiment);
        let gum_budget = resolve(&case.validation.gum_budget);
        let given = opts
            .data_dir
            .clone()
            .or_else(|| resolve(&case.validation.data_dir));
        let data_dir = experiment
            .as_deref()
            .map(|m| crate::analysis::compare::data_dir_of(m, given.as_deref()));
        Ok(Job {
            case,
            text,
            dir,
            experiment,
            data_dir,
            gum_budget,
        })
    }

    /// The record of this pipeline before its first stage.
    fn new_record(&self, opts: &PipelineOptions) -> PipelineRecord {
        PipelineRecord {
            case_file: opts.case_file.display().to_string(),
            out_dir: self.dir.display().to_string(),
            case_sha256: sha256_hex(self.text.as_bytes()),
            fvp_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: env!("FVP_GIT_COMMIT").to_string(),
            experiment: self.experiment.as_ref().map(|p| p.display().to_string()),
            data_dir: self.data_dir.as_ref().map(|d| d.display().to_string()),
            gum_budget: self.gum_budget.as_ref().map(|p| p.display().to_string()),
            stages: Vec::new(),
        }
    }

    /// The hash of what `stage` reads: its code, the parts of the case it uses, the files of the stages
    /// before it (as stamped in `record`) and the external files it opens.
    fn inputs_hash(&self, stage: Stage, record: &PipelineRecord) -> String {
        let code = stage_code(stage);
        let case = &self.case;
        let out = |s: Stage| outputs_hash(record, s);
        let experiment = || {
            [
                hash_external(&self.experiment),
                hash_experiment_data(&self.experiment, self.data_dir.as_deref()),
            ]
        };
        let parts: Vec<String> = match stage {
            Stage::Relax => vec![case_part(
                case,
                &["name", "simulate", "probe", "validation", "trials"],
            )],
            Stage::Simulate => vec![
                case_part(case, &["name", "relax", "validation", "trials"]),
                out(Stage::Relax),
            ],
            Stage::Trials => {
                let mut v = vec![case_part(case, &["name", "relax"]), out(Stage::Relax)];
                v.extend(experiment());
                v
            }
            Stage::Analyze => {
                let mut v = vec![out(Stage::Simulate)];
                v.extend(experiment());
                v
            }
            Stage::Plot => vec![
                case_part(case, &[]),
                out(Stage::Relax),
                out(Stage::Simulate),
                out(Stage::Analyze),
                out(Stage::Trials),
            ],
            Stage::Report => vec![
                record.case_sha256.clone(),
                hash_external(&self.gum_budget),
                out(Stage::Relax),
                out(Stage::Simulate),
                out(Stage::Analyze),
                out(Stage::Trials),
                out(Stage::Plot),
            ],
        };
        let mut all: Vec<&str> = vec![&code, stage.name()];
        all.extend(parts.iter().map(String::as_str));
        hash_parts(&all)
    }

    /// The simulated time a time-stepping stage runs to (0 for the others).
    fn end_time_s(&self, stage: Stage) -> f64 {
        match stage {
            Stage::Relax => self.case.relax.end_time_s,
            Stage::Simulate | Stage::Trials => self.case.simulate.end_time_s,
            _ => 0.0,
        }
    }

    /// The previous stamp of `stage` when its inputs are unchanged and its files are still those it wrote.
    fn reusable(
        &self,
        previous: Option<&PipelineRecord>,
        stage: Stage,
        inputs: &str,
    ) -> Option<StageStamp> {
        previous
            .and_then(|p| p.stamp(stage))
            .filter(|s| {
                s.inputs_sha256 == inputs
                    && s.outputs
                        .iter()
                        .all(|(f, h)| hash_file(&self.dir, f).as_deref() == Some(h.as_str()))
            })
            .cloned()
    }

    /// Runs `stage` and stamps it with its inputs and the hashes of the files it wrote.
    fn run(
        &self,
        stage: Stage,
        inputs: String,
        stop: &AtomicBool,
        on: &mut dyn FnMut(Event),
    ) -> Result<StageStamp, PipelineError> {
        let start = Instant::now();
        let (outputs, detail) = self.run_stage(stage, stop, on)?;
        let outputs = outputs
            .into_iter()
            .map(|f| {
                let h = hash_file(&self.dir, &f).unwrap_or_default();
                (f, h)
            })
            .collect();
        Ok(StageStamp {
            stage,
            inputs_sha256: inputs,
            code: stage_code(stage),
            outputs,
            status: "ran".into(),
            wall_time_s: start.elapsed().as_secs_f64(),
            finished: now_iso8601(),
            detail,
        })
    }

    /// Runs one stage; returns the files it wrote (relative to the folder) and a line on its outcome.
    fn run_stage(
        &self,
        stage: Stage,
        stop: &AtomicBool,
        on: &mut dyn FnMut(Event),
    ) -> Result<StageOutcome, PipelineError> {
        let fail = |message: String| PipelineError::Stage {
            stage: stage.name(),
            message,
        };
        match stage {
            Stage::Relax => self.relax(on).map_err(fail),
            Stage::Simulate => self.simulate(stop, on),
            Stage::Trials => self.trials(stop, on),
            Stage::Analyze => self.analyze().map_err(fail),
            Stage::Plot => self.plot().map_err(fail),
            Stage::Report => self.report().map_err(fail),
        }
    }

    fn relax(&self, on: &mut dyn FnMut(Event)) -> Result<StageOutcome, String> {
        let run = relax_to_dir(&self.case, &self.text, &self.dir, true, |rep, _| {
            on(Event::Step(rep))
        })
        .map_err(|e| e.to_string())?;
        if let Some(e) = &run.outcome.error {
            return Err(format!(
                "the relaxation stopped at t = {:.4} s: {e} (its history is in {})",
                run.outcome.sim.time,
                run.h5.display()
            ));
        }
        let h = &run.summary.hydrostatic;
        Ok((
            files(&["relax.h5", "relax.json"]),
            format!(
                "settled = {} at t = {:.3} s; bottom pressure {:+.2} % against rho g h",
                run.summary.settled,
                run.summary.run.sim_time_s,
                100.0 * (h.fit_bottom_pa / h.expected_bottom_pa - 1.0)
            ),
        ))
    }

    fn simulate(
        &self,
        stop: &AtomicBool,
        on: &mut dyn FnMut(Event),
    ) -> Result<StageOutcome, PipelineError> {
        let fail = |message: String| PipelineError::Stage {
            stage: Stage::Simulate.name(),
            message,
        };
        let opts = SimulateOptions {
            out_dir: self.dir.clone(),
            from: Some(self.dir.join("relax.h5")),
            force: true,
            resume: false,
            perturb: None,
        };
        let out = simulate(&self.case, &self.text, &opts, stop, |rep, _| {
            on(Event::Step(rep))
        })
        .map_err(|e| fail(e.to_string()))?;
        let s = &out.summary;
        if let Some(e) = &out.error {
            return Err(fail(format!(
                "the run stopped at t = {:.4} s: {e} (everything up to it is in {}/run.h5)",
                s.run.sim_time_s,
                self.dir.display()
            )));
        }
        if s.interrupted {
            return Err(PipelineError::Interrupted(Stage::Simulate.name()));
        }
        Ok((
            files(&["run.h5", "run.xdmf", "probes.csv", "simulate.json"]),
            format!(
                "{} steps to t = {:.3} s, {:.3e} particle-steps/s, CG {:.1} iterations per step",
                s.run.steps, s.run.sim_time_s, s.run.particle_steps_per_s, s.solver.mean_iterations
            ),
        ))
    }

    fn trials(
        &self,
        stop: &AtomicBool,
        on: &mut dyn FnMut(Event),
    ) -> Result<StageOutcome, PipelineError> {
        let (count, amplitude_over_spacing) = trials::case_trials(&self.case);
        let opts = trials::TrialsOptions {
            dir: self.dir.clone(),
            experiment: self.experiment.clone(),
            data_dir: self.data_dir.clone(),
            count,
            amplitude_over_spacing,
        };
        let s = trials::run_trials(&self.case, &self.text, &opts, stop, |_, rep| {
            on(Event::Step(rep))
        })
        .map_err(|e| match e {
            trials::TrialsError::Interrupted(_) => PipelineError::Interrupted(Stage::Trials.name()),
            e => PipelineError::Stage {
                stage: Stage::Trials.name(),
                message: e.to_string(),
            },
        })?;
        let mut out = files(&["trials.json"]);
        out.extend(s.trials.iter().map(|t| format!("{t}/analysis.json")));
        Ok((
            out,
            format!(
                "{} trials{}; {} of {} tolerances met on the interval, {} undecided",
                s.count,
                match s.stopped.len() {
                    0 => String::new(),
                    n => format!(" ({n} more stopped before the end: see trials.json)"),
                },
                s.passed,
                s.tolerances.len(),
                s.undecided
            ),
        ))
    }

    fn analyze(&self) -> Result<StageOutcome, String> {
        let a = analyze_run(
            &self.dir,
            self.experiment.as_deref(),
            self.data_dir.as_deref(),
        )
        .map_err(|e| e.to_string())?;
        Ok((
            files(&["analysis.json", "filtered.csv"]),
            match &a.experiment {
                Some(e) => format!("{} probes against {e}", a.probes.len()),
                None => format!("{} probes, no experiment", a.probes.len()),
            },
        ))
    }

    fn plot(&self) -> Result<StageOutcome, String> {
        let opts = PlotOptions {
            data_dir: self.data_dir.clone(),
            ..PlotOptions::default()
        };
        let plots = plot_dir(&self.dir, &opts).map_err(|e| e.to_string())?;
        let mut out = files(&["plots/index.json"]);
        out.extend(plots.iter().map(|p| p.file.clone()));
        Ok((out, format!("{} plots", plots.len())))
    }

    fn report(&self) -> Result<StageOutcome, String> {
        let opts = ReportOptions {
            gum_budget: self.gum_budget.clone(),
            publish: None,
        };
        let r = write_report(&self.dir, &opts).map_err(|e| e.to_string())?;
        Ok((
            files(&["report.md"]),
            format!("{} of {} tolerances met", r.passed, r.checked),
        ))
    }
}

/// A stage's outcome: the files it wrote (relative to the run folder) and a line on how it went.
type StageOutcome = (Vec<String>, String);

fn files(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// The hashes of the files `stage` wrote, as its stamp in `record` has them ("" when it has none).
fn outputs_hash(record: &PipelineRecord, stage: Stage) -> String {
    record
        .stamp(stage)
        .map(|s| {
            s.outputs
                .iter()
                .map(|(_, h)| h.as_str())
                .collect::<Vec<_>>()
                .join(",")
        })
        .unwrap_or_default()
}
