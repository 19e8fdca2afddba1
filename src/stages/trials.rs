//! Repeated trials (docs/method.md §5, "Repeated trials"): an ensemble of N dam breaks of one case, each
//! from the relaxed layout with its fluid particles moved by a small random displacement of a stated
//! size, each analysed against the case's experiment; every metric is then given as the mean over the
//! trials with its 95 % confidence interval (eq. 10), and a tolerance is judged on that interval rather
//! than on one draw.
//!
//! The trials live in `DIR/trials/trial_NN/` (the files of `fvp simulate` and `fvp analyze`) and the
//! ensemble in `DIR/trials.json`.

use crate::analysis::compare::Analysis;
use crate::analysis::run::analyze_run;
use crate::analysis::stats::{confidence_interval, ConfidenceInterval};
use crate::case::Case;
use crate::engine::time_step::StepReport;
use crate::io::archive::{file_hash, inspect, sha256_hex};
pub use crate::stages::perturbation::Perturbation;
use crate::stages::simulate::{simulate, SimulateOptions, SimulateSummary};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use thiserror::Error;

/// The figures of a comparison the ensemble reduces (names of `Comparison::metric`).
pub const METRICS: [&str; 6] = [
    "rms_error",
    "peak_error_rel",
    "raw_peak_error_rel",
    "arrival_error_s",
    "time_average_rel",
    "impulse_rel",
];

/// Why the trials stopped.
#[derive(Debug, Error)]
pub enum TrialsError {
    #[error("trial {trial} ({dir}): {message}")]
    Trial {
        trial: usize,
        dir: String,
        message: String,
    },
    #[error("interrupted during trial {0}; the trials before it are complete, rerun to go on")]
    Interrupted(usize),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("the ensemble needs at least 2 trials, got {0}; give -n 2 or more")]
    TooFew(usize),
}

/// A tolerance of the case judged on the ensemble's interval.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IntervalVerdict {
    pub probe: String,
    pub metric: String,
    pub max_abs: f64,
    pub interval: Option<ConfidenceInterval>,
    /// `pass` (the whole interval within +-max_abs), `fail` (the whole interval beyond it), `undecided`
    /// (the interval straddles the limit: more trials, or a better method, decide), or `no data`.
    pub verdict: String,
}

/// trials.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrialsSummary {
    pub case: String,
    pub count: usize,
    pub amplitude_over_spacing: f64,
    /// The perturbation in words.
    pub perturbation: String,
    /// The trials' folders, relative to the run folder.
    pub trials: Vec<String>,
    /// Probe -> metric -> the values of the trials (in trial order) and their 95 % interval (eq. 10).
    pub metrics: BTreeMap<String, BTreeMap<String, MetricEnsemble>>,
    pub tolerances: Vec<IntervalVerdict>,
    pub passed: usize,
    pub failed: usize,
    pub undecided: usize,
    /// The trials whose run stopped before the end (unstable, or the solve did not converge): results
    /// of the method, kept beside the ensemble, which is over the trials that finished.
    #[serde(default)]
    pub stopped: Vec<StoppedTrial>,
}

/// A trial whose run stopped before the case's end time.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StoppedTrial {
    pub trial: usize,
    /// Its folder, relative to the run folder (the run's files up to the stop are there).
    pub dir: String,
    pub time_s: f64,
    pub reason: String,
}

/// One metric over the trials.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MetricEnsemble {
    pub values: Vec<f64>,
    pub interval: Option<ConfidenceInterval>,
}

/// What the ensemble reads: the run folder (holding relax.h5), the experiment and its data, the count.
#[derive(Debug, Clone)]
pub struct TrialsOptions {
    pub dir: PathBuf,
    pub experiment: Option<PathBuf>,
    /// The folder holding the manifest's data folder; `None`: data/ beside the manifest.
    pub data_dir: Option<PathBuf>,
    pub count: usize,
    pub amplitude_over_spacing: f64,
}

/// The count and amplitude of a case's `[trials]` table, or the defaults (5 trials, 1e-3 D).
pub fn case_trials(case: &Case) -> (usize, f64) {
    case.trials
        .as_ref()
        .map_or((5, crate::case::DEFAULT_TRIAL_AMPLITUDE), |t| {
            (t.count, t.amplitude_over_spacing)
        })
}

/// Runs the trials of `case` (text `text`) from `DIR/relax.h5` and writes `DIR/trials.json`; `on` sees
/// each trial's number and its steps.
pub fn run_trials(
    case: &Case,
    text: &str,
    opts: &TrialsOptions,
    stop: &AtomicBool,
    mut on: impl FnMut(usize, &StepReport),
) -> Result<TrialsSummary, TrialsError> {
    if opts.count < 2 {
        return Err(TrialsError::TooFew(opts.count));
    }
    let relax = opts.dir.join("relax.h5");
    let relax_hash = file_hash(&relax).map_err(|e| TrialsError::Io {
        path: relax.display().to_string(),
        message: e.to_string(),
    })?;
    let mut analyses = Vec::new();
    let mut folders = Vec::new();
    let mut stopped = Vec::new();
    for k in 1..=opts.count {
        let rel = format!("trials/trial_{k:02}");
        let dir = opts.dir.join(&rel);
        let fail = |message: String| TrialsError::Trial {
            trial: k,
            dir: dir.display().to_string(),
            message,
        };
        let perturb = Perturbation {
            seed: k as u64,
            amplitude_over_spacing: opts.amplitude_over_spacing,
        };
        let summary = match earlier_trial(&dir, text, &relax_hash, &perturb) {
            Some(s) => s,
            None => {
                let sim = SimulateOptions {
                    out_dir: dir.clone(),
                    from: Some(relax.clone()),
                    force: true,
                    resume: false,
                    perturb: Some(perturb),
                };
                let out = simulate(case, text, &sim, stop, |rep, _| on(k, rep))
                    .map_err(|e| fail(e.to_string()))?;
                if out.summary.interrupted {
                    return Err(TrialsError::Interrupted(k));
                }
                out.summary
            }
        };
        if let Some(e) = &summary.error {
            // One draw of the method going unstable is a result: keep it, and go on with the others.
            stopped.push(StoppedTrial {
                trial: k,
                dir: rel,
                time_s: summary.run.sim_time_s,
                reason: e.clone(),
            });
            continue;
        }
        let a = analyze_run(&dir, opts.experiment.as_deref(), opts.data_dir.as_deref())
            .map_err(|e| fail(e.to_string()))?;
        analyses.push(a);
        folders.push(rel);
    }
    let mut summary = ensemble(case, opts, folders, &analyses)?;
    summary.stopped = stopped;
    let path = opts.dir.join("trials.json");
    let text = serde_json::to_string_pretty(&summary).expect("plain data serialises") + "\n";
    std::fs::write(&path, text).map_err(|e| TrialsError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(summary)
}

/// A trial already in `dir` from the same case text, relax file and perturbation, run to its end or to
/// a stop (an ensemble that was interrupted, or is being extended): its summary, so it is not run again.
fn earlier_trial(
    dir: &Path,
    text: &str,
    relax_hash: &str,
    perturb: &Perturbation,
) -> Option<SimulateSummary> {
    let json = std::fs::read_to_string(dir.join("simulate.json")).ok()?;
    let s: SimulateSummary = serde_json::from_str(&json).ok()?;
    let archive = inspect(&dir.join("run.h5")).ok()?;
    let same = archive.case_sha256 == sha256_hex(text.as_bytes())
        && s.initial_layout.contains(&format!("(sha256 {relax_hash})"))
        && s.initial_layout.ends_with(&perturb.describe())
        && !s.interrupted;
    same.then_some(s)
}

/// The ensemble of the trials' analyses: every metric's values and interval, the case's tolerances
/// judged on the intervals.
pub fn ensemble(
    case: &Case,
    opts: &TrialsOptions,
    trials: Vec<String>,
    analyses: &[Analysis],
) -> Result<TrialsSummary, TrialsError> {
    let mut metrics: BTreeMap<String, BTreeMap<String, MetricEnsemble>> = BTreeMap::new();
    let names: Vec<&String> = analyses
        .first()
        .map(|a| a.probes.keys().collect())
        .unwrap_or_default();
    for name in names {
        let mut per = BTreeMap::new();
        for m in METRICS {
            let values: Vec<f64> = analyses
                .iter()
                .filter_map(|a| a.probes.get(name)?.experiment.as_ref()?.metric(m))
                .filter(|v| v.is_finite())
                .collect();
            if values.is_empty() {
                continue;
            }
            let interval = (values.len() >= 2)
                .then(|| confidence_interval(&values, 0.95).ok())
                .flatten();
            per.insert(m.to_string(), MetricEnsemble { values, interval });
        }
        if !per.is_empty() {
            metrics.insert(name.clone(), per);
        }
    }
    let tolerances: Vec<IntervalVerdict> = case
        .validation
        .metrics
        .iter()
        .map(|t| {
            let interval = metrics
                .get(&t.probe)
                .and_then(|m| m.get(t.metric.name()))
                .and_then(|e| e.interval.clone());
            IntervalVerdict {
                probe: t.probe.clone(),
                metric: t.metric.name().to_string(),
                max_abs: t.max_abs,
                verdict: judge(interval.as_ref(), t.max_abs).to_string(),
                interval,
            }
        })
        .collect();
    let count = |v: &str| tolerances.iter().filter(|t| t.verdict == v).count();
    Ok(TrialsSummary {
        case: case.name.clone(),
        count: analyses.len(),
        amplitude_over_spacing: opts.amplitude_over_spacing,
        perturbation: Perturbation {
            seed: 1,
            amplitude_over_spacing: opts.amplitude_over_spacing,
        }
        .describe()
        .replace("(seed 1)", "(seeds 1 to N, one per trial)"),
        trials,
        passed: count("pass"),
        failed: count("fail"),
        undecided: count("undecided"),
        metrics,
        tolerances,
        stopped: Vec::new(),
    })
}

/// A tolerance |m| <= max judged on the interval of the mean of m.
pub fn judge(interval: Option<&ConfidenceInterval>, max_abs: f64) -> &'static str {
    match interval {
        None => "no data",
        Some(ci) if ci.lower >= -max_abs && ci.upper <= max_abs => "pass",
        Some(ci) if ci.upper < -max_abs || ci.lower > max_abs => "fail",
        Some(_) => "undecided",
    }
}

/// Reads `dir/trials.json`, if there is one that parses.
pub fn read_trials(dir: &Path) -> Option<TrialsSummary> {
    let text = std::fs::read_to_string(dir.join("trials.json")).ok()?;
    serde_json::from_str(&text).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::model::Dimension;
    use crate::engine::scene::{Kind, Particles};

    #[test]
    fn a_perturbation_is_reproducible_bounded_and_moves_only_fluid() {
        let mut p = Particles::default();
        for k in 0..200 {
            p.push([k as f64 * 0.01, 0.0, 0.005], Kind::Fluid);
        }
        p.push([0.0, 0.0, -0.005], Kind::Wall);
        let before = p.clone();
        let pert = Perturbation {
            seed: 3,
            amplitude_over_spacing: 1e-3,
        };
        pert.apply(&mut p, 0.01, Dimension::Two);
        let mut q = before.clone();
        pert.apply(&mut q, 0.01, Dimension::Two);
        assert_eq!(p.pos, q.pos, "not reproducible");
        let mut largest: f64 = 0.0;
        for i in 0..p.len() {
            let moved: Vec<f64> = (0..3).map(|k| p.pos[i][k] - before.pos[i][k]).collect();
            assert_eq!(moved[1], 0.0, "y moved in 2D");
            if p.kind[i] == Kind::Wall {
                assert_eq!(p.pos[i], before.pos[i]);
            }
            for m in [moved[0], moved[2]] {
                assert!(m.abs() <= 1e-5, "{m}");
                largest = largest.max(m.abs());
            }
        }
        // 400 uniform draws reach close to the bound; another seed draws otherwise.
        assert!(largest > 0.9e-5, "{largest}");
        let mut r = before.clone();
        Perturbation { seed: 4, ..pert }.apply(&mut r, 0.01, Dimension::Two);
        assert_ne!(r.pos, p.pos);
    }

    /// One trial's analysis with a single probe `H1` whose comparison has the given filtered-peak
    /// error and RMS error (the other figures fixed).
    fn analysis(peak_error_rel: f64, rms: f64) -> Analysis {
        use crate::analysis::compare::{Comparison, ProbeAnalysis};
        let c = Comparison {
            trials: 1,
            window_s: [0.0, 1.0],
            filter_half_width_s: 0.05,
            sampling_s: [1e-4, 1e-4],
            grid: "simulation".into(),
            grid_interval_s: 1e-4,
            treatment: String::new(),
            rms_error_pa: rms,
            simulated_peak: 1.0 + peak_error_rel,
            measured_peak: 1.0,
            peak_error_rel,
            raw_simulated_peak: 1.0,
            raw_measured_peak: 1.0,
            raw_peak_error_rel: 0.0,
            arrival_error_s: None,
            time_average_pa: 1.0,
            experiment_time_average_pa: 1.0,
            confidence_interval: None,
            impulse: None,
        };
        let probe = ProbeAnalysis {
            units: "m".into(),
            samples: 10,
            filter: String::new(),
            raw_peak: 1.0,
            raw_peak_time_s: 0.5,
            filtered_peak: 1.0,
            filtered_peak_time_s: 0.5,
            first_rise_time_s: None,
            time_average: 1.0,
            experiment: Some(c),
        };
        Analysis {
            run: "r".into(),
            experiment: Some("e".into()),
            citation: None,
            experiment_manifest: None,
            data_dir: None,
            probes: [("H1".to_string(), probe)].into_iter().collect(),
        }
    }

    #[test]
    fn the_ensemble_gives_each_metric_as_a_mean_with_its_t_interval() {
        let text = "name = \"t\"\ndimension = 2\n[particles]\nspacing_m = 0.05\n[tank]\nlength_m = 1.0\n\
                    height_m = 0.5\n[[water]]\nx_m = [0.0, 0.4]\nz_m = [0.0, 0.3]\n\
                    [[probe]]\nkind = \"level\"\nname = \"H1\"\nx_m = 0.5\n\
                    [validation]\nexperiment = \"e.toml\"\n\
                    [[validation.metric]]\nprobe = \"H1\"\nmetric = \"peak_error_rel\"\nmax_abs = 0.3\n\
                    [[validation.metric]]\nprobe = \"H1\"\nmetric = \"rms_error\"\nmax_abs = 0.015\n";
        let case = Case::parse(text, "t.toml").unwrap();
        // Five draws of the filtered-peak error, +24..+32 % (mean 0.28, sample s.d. sqrt(0.001)), and of
        // the RMS error (all below 15 mm, mean 10 mm, s.d. 0.8 mm).
        let peaks = [0.24, 0.28, 0.32, 0.26, 0.30];
        let rms = [0.010, 0.011, 0.009, 0.0105, 0.0095];
        let analyses: Vec<Analysis> = peaks
            .iter()
            .zip(rms)
            .map(|(&p, r)| analysis(p, r))
            .collect();
        let opts = TrialsOptions {
            dir: PathBuf::new(),
            experiment: None,
            data_dir: None,
            count: 5,
            amplitude_over_spacing: 1e-3,
        };
        let names = (1..=5).map(|k| format!("trials/trial_{k:02}")).collect();
        let s = ensemble(&case, &opts, names, &analyses).unwrap();
        assert_eq!(s.count, 5);
        let peak = s.metrics["H1"]["peak_error_rel"].interval.clone().unwrap();
        assert_eq!(peak.n, 5);
        assert!((peak.mean - 0.28).abs() < 1e-12, "{}", peak.mean);
        // t(0.975, 4) = 2.7764 (tables); half-width t s / sqrt(5).
        assert!((peak.t - 2.7764).abs() < 1e-4, "t = {}", peak.t);
        let hw = 2.776_445 * 0.001f64.sqrt() / 5f64.sqrt();
        assert!(
            (peak.half_width - hw).abs() < 1e-5,
            "{} vs {hw}",
            peak.half_width
        );
        // The peak interval 0.241..0.319 straddles 0.3: undecided though three draws of five pass; the
        // RMS interval 9.0..11.0 mm lies within 15 mm: met.
        let verdict = |m: &str| {
            s.tolerances
                .iter()
                .find(|t| t.metric == m)
                .map(|t| t.verdict.clone())
                .unwrap()
        };
        assert_eq!(verdict("peak_error_rel"), "undecided");
        assert_eq!(verdict("rms_error"), "pass");
        assert_eq!((s.passed, s.failed, s.undecided), (1, 0, 1));
        // A metric none of the trials has (no arrival) is left out, not reported as 0.
        assert!(!s.metrics["H1"].contains_key("arrival_error_s"));
    }

    #[test]
    fn a_tolerance_is_judged_on_the_interval() {
        let ci = |values: &[f64]| confidence_interval(values, 0.95).unwrap();
        // Inside, straddling, beyond the limit 0.3 (and beyond -0.3).
        assert_eq!(judge(Some(&ci(&[0.1, 0.12, 0.09, 0.11, 0.1])), 0.3), "pass");
        assert_eq!(
            judge(Some(&ci(&[0.25, 0.35, 0.28, 0.33, 0.3])), 0.3),
            "undecided"
        );
        assert_eq!(judge(Some(&ci(&[1.4, 1.5, 1.45, 1.6, 1.5])), 0.3), "fail");
        assert_eq!(judge(Some(&ci(&[-1.4, -1.5, -1.45])), 0.3), "fail");
        assert_eq!(judge(None, 0.3), "no data");
    }
}
