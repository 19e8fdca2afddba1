//! The sweep file (`cases/bench/*.toml`): groups of points, each group one base case and one benchmark
//! (still water or dam break) crossed with a list of spacings and of time policies, all run to one
//! simulated time. A point is the base case with its spacing, time policy and end time replaced
//! ([`Point::apply`]) and validated again as a case.

use super::BenchError;
use crate::case::{Case, CaseError, TimePolicy};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A whole sweep file. Paths in it are relative to its folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// Name of the sweep: names the default output folder `runs/bench/<name>/`.
    pub name: String,
    /// What the sweep is for, in words (shown at the head of bench.md).
    #[serde(default)]
    pub description: String,
    /// The peers' results (`peers.json` of `peers/run.py`), relative to the sweep file's folder: drawn in
    /// panels and a table of their own when the file is there (optional; see `bench::peers`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peers: Option<String>,
    /// The groups, run in order (`[[group]]`).
    #[serde(rename = "group")]
    pub groups: Vec<Group>,
}

/// What a group measures and the reference its error is taken against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Benchmark {
    /// `fvp relax` behind the closed gate for exactly `end_time_s`; error of the fitted bottom pressure
    /// against rho g h.
    StillWater,
    /// `fvp simulate` from the lattice to `end_time_s`, then `fvp analyze` against the experiment: front,
    /// first rise and filtered wall pressure.
    DamBreak,
}

impl Benchmark {
    pub fn name(self) -> &'static str {
        match self {
            Benchmark::StillWater => "still_water",
            Benchmark::DamBreak => "dam_break",
        }
    }
}

/// `[[group]]`: one base case crossed with spacings and time policies.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Group {
    /// Names the group's points (`<name>_D<mm>mm_<policy>`); letters, digits, '_', '-'.
    pub name: String,
    pub benchmark: Benchmark,
    /// The base case file, relative to the sweep file's folder.
    pub case: String,
    /// Particle spacings D, m, each replacing `particles.spacing_m`.
    pub spacing_m: Vec<f64>,
    /// Fixed time steps, s (`time.policy = "fixed"`; the paper: 1e-4).
    #[serde(default)]
    pub fixed_dt_s: Vec<f64>,
    /// Courant numbers C (`time.policy = "courant"`, dt = C D / max|v| within the bounds).
    #[serde(default)]
    pub courant: Vec<f64>,
    /// Bounds of the Courant policy, s (default: the base case's `time.dt_min_s`, `time.dt_max_s`).
    #[serde(default)]
    pub dt_min_s: Option<f64>,
    #[serde(default)]
    pub dt_max_s: Option<f64>,
    /// Simulated time of every point, s (still water: `relax.min_time_s` = `relax.end_time_s`; dam
    /// break: `simulate.end_time_s`).
    pub end_time_s: f64,
    /// Dam break: interval between particle snapshots, s (default 0.1; fewer snapshots, less I/O).
    #[serde(default)]
    pub snapshot_interval_s: Option<f64>,
    /// Dam break: the experiment manifest, relative to the sweep file's folder (default: the base
    /// case's `validation.experiment`).
    #[serde(default)]
    pub experiment: Option<String>,
    /// Dam break: the probe series are put on a uniform grid of this step before the paper's filter
    /// (+-0.05 s, `analysis::compare::paper_filter`), so that every point is sampled and filtered alike
    /// whatever its time policy (default 1e-4 s, the paper's step: 500 samples either side).
    #[serde(default = "default_filter_dt")]
    pub filter_dt_s: f64,
    /// Dam break: the probe whose RMS error against the experiment is the front error (in units of H).
    #[serde(default = "default_front_probe")]
    pub front_probe: String,
    /// Dam break: the pressure sensor whose first rise and arrival error are reported.
    #[serde(default = "default_arrival_probe")]
    pub arrival_probe: String,
    /// Dam break: the sensors whose filtered-pressure RMS errors are averaged (in units of rho g H).
    #[serde(default = "default_pressure_probes")]
    pub pressure_probes: Vec<String>,
}

fn default_filter_dt() -> f64 {
    1.0e-4
}
fn default_front_probe() -> String {
    "front".into()
}
fn default_arrival_probe() -> String {
    "sensor1".into()
}
fn default_pressure_probes() -> Vec<String> {
    (1..=4).map(|k| format!("sensor{k}")).collect()
}

/// Snapshot interval of dam-break points when the group gives none, s.
pub const DEFAULT_SNAPSHOT_INTERVAL_S: f64 = 0.1;

/// The time policy of one point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum TimeChoice {
    Fixed { dt_s: f64 },
    Courant { courant: f64 },
}

impl TimeChoice {
    /// Short label: `dt1e-4` or `C0.3`.
    pub fn label(&self) -> String {
        match self {
            TimeChoice::Fixed { dt_s } => format!("dt{dt_s:e}"),
            TimeChoice::Courant { courant } => format!("C{courant}"),
        }
    }

    /// In words for tables: `dt = 1e-4 s` or `C = 0.3`.
    pub fn describe(&self) -> String {
        match self {
            TimeChoice::Fixed { dt_s } => format!("dt = {dt_s:e} s"),
            TimeChoice::Courant { courant } => format!("C = {courant}"),
        }
    }
}

/// D in millimetres as written in labels: `38.1`, `19.05`, `10`.
pub fn spacing_mm(d_m: f64) -> String {
    format!("{}", (d_m * 1e5).round() / 100.0)
}

/// One run of the sweep.
#[derive(Debug, Clone)]
pub struct Point {
    /// `<group>_D<mm>mm_<policy>`: the run folder's and the case's name.
    pub id: String,
    pub group: Group,
    /// The base case file (resolved against the sweep file's folder).
    pub case_file: PathBuf,
    pub spacing_m: f64,
    pub time: TimeChoice,
}

impl Point {
    /// The base case with this point's spacing, time policy and end time, validated.
    pub fn apply(&self, base: &Case) -> Result<Case, CaseError> {
        let g = &self.group;
        let mut c = base.clone();
        c.name = self.id.clone();
        c.particles.spacing_m = self.spacing_m;
        match self.time {
            TimeChoice::Fixed { dt_s } => {
                c.time.policy = TimePolicy::Fixed;
                c.time.dt_s = dt_s;
            }
            TimeChoice::Courant { courant } => {
                c.time.policy = TimePolicy::Courant;
                c.time.courant = courant;
            }
        }
        if let Some(v) = g.dt_min_s {
            c.time.dt_min_s = v;
        }
        if let Some(v) = g.dt_max_s {
            c.time.dt_max_s = v;
        }
        match g.benchmark {
            Benchmark::StillWater => {
                // Exactly end_time_s of simulated time, so that the points are comparable.
                c.relax.min_time_s = g.end_time_s;
                c.relax.end_time_s = g.end_time_s;
            }
            Benchmark::DamBreak => {
                c.simulate.end_time_s = g.end_time_s;
                c.simulate.snapshot_interval_s =
                    g.snapshot_interval_s.unwrap_or(DEFAULT_SNAPSHOT_INTERVAL_S);
            }
        }
        // Bird's-eye views are not drawn here; their times may lie past a shortened end.
        c.validation.snapshot_times_s.clear();
        c.validate(&format!(
            "{} as point {}",
            self.case_file.display(),
            self.id
        ))?;
        Ok(c)
    }
}

/// A point with its case ready to run.
#[derive(Debug, Clone)]
pub struct PlannedPoint {
    pub point: Point,
    pub case: Case,
    /// The case as TOML (stored in the run's archive).
    pub case_text: String,
    /// Dam break: the experiment manifest to compare with.
    pub experiment: Option<PathBuf>,
}

fn valid_name(s: &str) -> bool {
    !s.trim().is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

impl Sweep {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<Sweep, BenchError> {
        let text = super::read_text(path)?;
        Sweep::parse(&text, &path.display().to_string())
    }

    /// Parses and checks sweep text; `origin` names it in messages.
    pub fn parse(text: &str, origin: &str) -> Result<Sweep, BenchError> {
        let bad = |message: String| BenchError::Sweep {
            path: origin.to_string(),
            message,
        };
        let s: Sweep =
            toml::from_str(text).map_err(|e| bad(e.to_string().trim().replace('\n', " ")))?;
        if !valid_name(&s.name) {
            return Err(bad(format!(
                "`name` = {:?}: must be non-empty and use only letters, digits, '_', '-' (it names the output folder)",
                s.name
            )));
        }
        if s.groups.is_empty() {
            return Err(bad("no [[group]]: a sweep needs at least one group".into()));
        }
        for (k, g) in s.groups.iter().enumerate() {
            let at = |key: &str| format!("group[{k}] ({}).{key}", g.name);
            if !valid_name(&g.name) {
                return Err(bad(format!(
                    "{} = {:?}: must be non-empty and use only letters, digits, '_', '-'",
                    at("name"),
                    g.name
                )));
            }
            if s.groups[..k].iter().any(|h| h.name == g.name) {
                return Err(bad(format!(
                    "{}: the name {:?} is taken by an earlier group; group names must be unique",
                    at("name"),
                    g.name
                )));
            }
            let positive = |key: &str, v: &[f64]| -> Result<(), BenchError> {
                match v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                    Some(x) => Err(bad(format!(
                        "{} holds {x}: every value must be > 0",
                        at(key)
                    ))),
                    None => Ok(()),
                }
            };
            if g.spacing_m.is_empty() {
                return Err(bad(format!(
                    "{} is empty: give at least one spacing",
                    at("spacing_m")
                )));
            }
            positive("spacing_m", &g.spacing_m)?;
            positive("fixed_dt_s", &g.fixed_dt_s)?;
            positive("courant", &g.courant)?;
            positive("end_time_s", &[g.end_time_s])?;
            positive("filter_dt_s", &[g.filter_dt_s])?;
            if g.fixed_dt_s.is_empty() && g.courant.is_empty() {
                return Err(bad(format!(
                    "group[{k}] ({}): no time policy; give fixed_dt_s, courant or both",
                    g.name
                )));
            }
            if g.benchmark == Benchmark::DamBreak && g.pressure_probes.is_empty() {
                return Err(bad(format!("{} is empty", at("pressure_probes"))));
            }
        }
        Ok(s)
    }

    /// The peers file the sweep names, resolved against the sweep file's folder.
    pub fn peers_file(&self, sweep_file: &Path) -> Option<PathBuf> {
        self.peers
            .as_ref()
            .map(|rel| Case::resolve(sweep_file, rel))
    }

    /// Every point in run order: group by group, coarse to fine, fixed steps before Courant numbers.
    pub fn points(&self, sweep_file: &Path) -> Vec<Point> {
        let mut out = Vec::new();
        for g in &self.groups {
            let case_file = Case::resolve(sweep_file, &g.case);
            let times: Vec<TimeChoice> = g
                .fixed_dt_s
                .iter()
                .map(|&dt_s| TimeChoice::Fixed { dt_s })
                .chain(
                    g.courant
                        .iter()
                        .map(|&courant| TimeChoice::Courant { courant }),
                )
                .collect();
            for &d in &g.spacing_m {
                for &t in &times {
                    out.push(Point {
                        id: format!("{}_D{}mm_{}", g.name, spacing_mm(d), t.label()),
                        group: g.clone(),
                        case_file: case_file.clone(),
                        spacing_m: d,
                        time: t,
                    });
                }
            }
        }
        out
    }

    /// Every point with its case built and checked, before anything runs, so that a bad sweep fails
    /// at once: base cases that do not load, overrides out of range, probes the case lacks, a dam
    /// break with no experiment.
    pub fn plan(&self, sweep_file: &Path) -> Result<Vec<PlannedPoint>, BenchError> {
        let mut bases: Vec<(PathBuf, Case)> = Vec::new();
        let mut out = Vec::new();
        for point in self.points(sweep_file) {
            let base = match bases.iter().find(|(p, _)| *p == point.case_file) {
                Some((_, c)) => c.clone(),
                None => {
                    let (c, _) = Case::load(&point.case_file)?;
                    bases.push((point.case_file.clone(), c.clone()));
                    c
                }
            };
            let case = point.apply(&base)?;
            let g = &point.group;
            let experiment = match g.benchmark {
                Benchmark::StillWater => None,
                Benchmark::DamBreak => {
                    let m = match (&g.experiment, &case.validation.experiment) {
                        (Some(rel), _) => Case::resolve(sweep_file, rel),
                        (None, Some(rel)) => Case::resolve(&point.case_file, rel),
                        (None, None) => {
                            return Err(BenchError::Sweep {
                                path: sweep_file.display().to_string(),
                                message: format!(
                                    "group {}: a dam break needs an experiment; set `experiment` in the group or validation.experiment in {}",
                                    g.name,
                                    point.case_file.display()
                                ),
                            })
                        }
                    };
                    let names: Vec<&str> = case.probes.iter().map(|p| p.name()).collect();
                    for want in std::iter::once(&g.front_probe)
                        .chain(std::iter::once(&g.arrival_probe))
                        .chain(&g.pressure_probes)
                    {
                        if !names.contains(&want.as_str()) {
                            return Err(BenchError::Sweep {
                                path: sweep_file.display().to_string(),
                                message: format!(
                                    "group {}: probe {want:?} is not a [[probe]] of {} (it has {})",
                                    g.name,
                                    point.case_file.display(),
                                    names.join(", ")
                                ),
                            });
                        }
                    }
                    Some(m)
                }
            };
            let case_text = toml::to_string(&case).map_err(|e| BenchError::Sweep {
                path: sweep_file.display().to_string(),
                message: format!("point {}: the case does not serialise: {e}", point.id),
            })?;
            out.push(PlannedPoint {
                point,
                case,
                case_text,
                experiment,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SWEEP: &str = r#"
name = "t"
[[group]]
name = "sw"
benchmark = "still_water"
case = "../still_water_x2.toml"
spacing_m = [0.0381, 0.01905]
fixed_dt_s = [1.0e-4]
courant = [0.1, 0.5]
dt_max_s = 5.0e-4
end_time_s = 0.1
"#;

    #[test]
    fn sweep_file_expands_to_spacing_times_policies() {
        let s = Sweep::parse(SWEEP, "test").unwrap();
        let pts = s.points(Path::new("cases/bench/sweep.toml"));
        let ids: Vec<&str> = pts.iter().map(|p| p.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "sw_D38.1mm_dt1e-4",
                "sw_D38.1mm_C0.1",
                "sw_D38.1mm_C0.5",
                "sw_D19.05mm_dt1e-4",
                "sw_D19.05mm_C0.1",
                "sw_D19.05mm_C0.5"
            ]
        );
        assert_eq!(pts[0].case_file, Path::new("cases/still_water_x2.toml"));
    }

    #[test]
    fn a_point_overrides_spacing_time_and_end() {
        let s = Sweep::parse(SWEEP, "test").unwrap();
        let pts = s.points(Path::new("cases/bench/sweep.toml"));
        let base =
            Case::parse(include_str!("../../tests/fixtures/column_2d.toml"), "base").unwrap();
        let c = pts[4].apply(&base).unwrap();
        assert_eq!(c.name, "sw_D19.05mm_C0.1");
        assert_eq!(c.particles.spacing_m, 0.01905);
        assert_eq!(c.time.policy, TimePolicy::Courant);
        assert_eq!(c.time.courant, 0.1);
        assert_eq!(c.time.dt_max_s, 5.0e-4);
        assert_eq!((c.relax.min_time_s, c.relax.end_time_s), (0.1, 0.1));
        let c = pts[0].apply(&base).unwrap();
        assert_eq!((c.time.policy, c.time.dt_s), (TimePolicy::Fixed, 1.0e-4));
        // The overridden case survives its TOML round trip (it is stored in the run archive).
        let again = Case::parse(&toml::to_string(&c).unwrap(), "round trip").unwrap();
        assert_eq!(again.particles.spacing_m, c.particles.spacing_m);
        // An override out of range is the case's own error, naming the key.
        let mut bad = pts[1].clone();
        bad.time = TimeChoice::Courant { courant: 5.0 };
        let e = bad.apply(&base).unwrap_err().to_string();
        assert!(
            e.contains("time.courant") && e.contains("sw_D38.1mm_C0.1"),
            "{e}"
        );
    }

    #[test]
    fn the_peers_file_is_optional_and_relative_to_the_sweep() {
        let s = Sweep::parse(SWEEP, "test").unwrap();
        assert_eq!(s.peers_file(Path::new("cases/bench/sweep.toml")), None);
        let with = format!("peers = \"../../reports/peers/peers.json\"\n{SWEEP}");
        let s = Sweep::parse(&with, "test").unwrap();
        assert_eq!(
            s.peers_file(Path::new("cases/bench/sweep.toml")),
            Some(PathBuf::from("reports/peers/peers.json"))
        );
    }

    #[test]
    fn bad_sweep_files_name_the_key() {
        let misspelt = SWEEP.replace("spacing_m", "spacing");
        let e = Sweep::parse(&misspelt, "sweep.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sweep.toml") && e.contains("spacing"), "{e}");
        let unknown = SWEEP.replace("end_time_s = 0.1", "end_time_s = 0.1\nthreads = 2");
        let e = Sweep::parse(&unknown, "sweep.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `threads`"), "{e}");
        let kind = SWEEP.replace("still_water\"", "sloshing\"");
        let e = Sweep::parse(&kind, "sweep.toml").unwrap_err().to_string();
        assert!(e.contains("sloshing"), "{e}");
        let neg = SWEEP.replace("[0.1, 0.5]", "[0.1, -0.5]");
        let e = Sweep::parse(&neg, "sweep.toml").unwrap_err().to_string();
        assert!(
            e.contains("group[0] (sw).courant") && e.contains("-0.5"),
            "{e}"
        );
        let none = SWEEP
            .replace("fixed_dt_s = [1.0e-4]", "")
            .replace("courant = [0.1, 0.5]", "");
        let e = Sweep::parse(&none, "sweep.toml").unwrap_err().to_string();
        assert!(e.contains("no time policy"), "{e}");
    }
}
