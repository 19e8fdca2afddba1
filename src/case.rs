//! Case files: the TOML description of a scene, its physics, the method options and the stage settings.
//!
//! Every table denies unknown keys, so a misspelt key is an error that names it; every number carries its
//! unit in its name, and [`Case::validate`] rejects values outside their range with the range in the message.

use crate::check::{Checker, Violation};
use crate::engine::model::{
    AngleFunction, Block, ClipScope, ClipSolve, Dimension, DivergenceForm, Fluid, GatePlane,
    GradientForm, LaplacianForm, Lattice, Layout, Lift, Method, PreconditionerKind, PressureSource,
    SelfTerm, Solver, TimeStep, ViscosityScheme, WallDivergence, WallPressure,
};
use crate::engine::time_step::{Params, SimError};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// What is wrong with a case file: where (the file, the key) and how to fix it.
#[derive(Debug, Error)]
pub enum CaseError {
    #[error("cannot read case file {path}: {cause}")]
    Read { path: String, cause: std::io::Error },
    #[error("case file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("case file {path}: `{key}` = {value}: {why}")]
    Invalid {
        path: String,
        key: String,
        value: String,
        why: String,
    },
}

/// A run that stopped early, as the user reads it: the time loop's message and the keys of the case
/// file that set what it asks to change.
#[derive(Debug, Error)]
#[error("{}{}", .0, keys_to_change(.0))]
pub struct RunError(#[source] pub SimError);

/// The case-file keys behind what a run error asks to change, as " (key, ...)".
fn keys_to_change(e: &SimError) -> &'static str {
    match e {
        SimError::NonFinite { .. } => " (time.dt_s, or time.courant with the courant policy)",
        SimError::SolverFailed { .. } => " (solver.tolerance, solver.max_iterations, time.dt_s)",
        SimError::Unstable { .. } => " (solver.max_speed_mps, time.dt_s, [method])",
        SimError::NoFluid { .. } => "",
    }
}

/// A whole case file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Case name: names the default output folder `runs/<name>/`.
    pub name: String,
    /// 2 or 3. In 2D the model lives in the x-z plane (x along the tank, z up).
    pub dimension: Dimension,
    pub particles: ParticleSpec,
    #[serde(default)]
    pub fluid: FluidSpec,
    pub tank: TankSpec,
    /// Water blocks, each filled with particles on the lattice.
    #[serde(default, rename = "water")]
    pub water: Vec<BoxSpec>,
    /// Box obstacles standing on the floor (wall particles).
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<BoxSpec>,
    /// The gate holding the water until the dam breaks.
    #[serde(default)]
    pub gate: Option<GateSpec>,
    #[serde(default)]
    pub time: TimeSpec,
    #[serde(default)]
    pub method: MethodOptions,
    #[serde(default)]
    pub solver: SolverOptions,
    #[serde(default)]
    pub relax: RelaxSpec,
    #[serde(default)]
    pub simulate: SimulateSpec,
    /// Pressure sensors, water-level gauges and the surge-front tracker (`[[probe]]`, see `probes`).
    #[serde(default, rename = "probe")]
    pub probes: Vec<crate::probes::Probe>,
    /// What the `pipeline`, `plot` and `report` stages compare with and what they show.
    #[serde(default)]
    pub validation: ValidationSpec,
    /// Repeated trials of the dam break (`[trials]`; `fvp trials`, and a pipeline stage when given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trials: Option<TrialsSpec>,
}

/// The default start-layout perturbation of repeated trials, over D (docs/method.md §5, "Repeated
/// trials").
pub const DEFAULT_TRIAL_AMPLITUDE: f64 = 1.0e-3;

/// `[trials]`: an ensemble of dam breaks from perturbed start layouts (`crate::stages::trials`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialsSpec {
    /// Number of trials, at least 2.
    pub count: usize,
    /// Largest displacement of a fluid particle along each axis over D (default 1e-3).
    #[serde(default = "default_trial_amplitude")]
    pub amplitude_over_spacing: f64,
}
fn default_trial_amplitude() -> f64 {
    DEFAULT_TRIAL_AMPLITUDE
}

/// `[validation]`: the experiment a run is judged against, the tolerances it must meet, the GUM budget
/// shown beside it, and the snapshot times drawn as bird's-eye views.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationSpec {
    /// Experiment manifest (TOML), relative to the case file's folder (e.g.
    /// `../experiments/lobovsky2014_h300.toml`).
    #[serde(default)]
    pub experiment: Option<String>,
    /// Folder of the manifest's data folder, relative to the case file's folder (default: `data/` beside
    /// the manifest; `--data-dir` overrides both).
    #[serde(default)]
    pub data_dir: Option<String>,
    /// GUM budget file (TOML) whose table the report shows, relative to the case file's folder.
    #[serde(default)]
    pub gum_budget: Option<String>,
    /// Times (s) of the bird's-eye views of the particles (the nearest snapshot is drawn); default:
    /// four times spread over the run.
    #[serde(default)]
    pub snapshot_times_s: Vec<f64>,
    /// The tolerances the report checks, one per metric (`[[validation.metric]]`).
    #[serde(default, rename = "metric")]
    pub metrics: Vec<MetricTolerance>,
}

/// Which figure of `analysis.json` a tolerance bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// RMS of the filtered simulation minus the experiment over the common window, in the probe's unit.
    RmsError,
    /// Relative error of the filtered peak.
    PeakErrorRel,
    /// Simulated first rise minus measured first rise, s.
    ArrivalErrorS,
    /// Relative error of the eq. (11) time average over the window.
    TimeAverageRel,
}

impl Metric {
    pub fn name(self) -> &'static str {
        match self {
            Metric::RmsError => "rms_error",
            Metric::PeakErrorRel => "peak_error_rel",
            Metric::ArrivalErrorS => "arrival_error_s",
            Metric::TimeAverageRel => "time_average_rel",
        }
    }
}

/// `|metric of probe| <= max_abs` is a pass.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricTolerance {
    /// The probe's name (a `[[probe]]` of the case with a measured series in the experiment).
    pub probe: String,
    pub metric: Metric,
    /// The largest magnitude that passes, in the metric's unit.
    pub max_abs: f64,
}

/// Particle lattice.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    /// D, the mean inter-particle distance (eq. 8), in metres.
    pub spacing_m: f64,
    /// Layers of wall particles behind every wall face; r_e = 3.1 D needs 3 (docs/method.md §5).
    #[serde(default = "default_wall_layers")]
    pub wall_layers: usize,
    /// Effective radius over D (eq. 9: 3.1).
    #[serde(default = "default_re_over_d")]
    pub effective_radius_over_spacing: f64,
    /// The lattice the particles start on (water, walls, gate and obstacles alike).
    #[serde(default)]
    pub lattice: Lattice,
}
fn default_wall_layers() -> usize {
    3
}
fn default_re_over_d() -> f64 {
    3.1
}

/// Fluid properties and gravity.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSpec {
    /// rho, kg/m^3.
    #[serde(default = "default_rho")]
    pub density_kgpm3: f64,
    /// nu, m^2/s (water at 20 degC: 1.0e-6); 0 skips the viscous term.
    #[serde(default = "default_nu")]
    pub kinematic_viscosity_m2ps: f64,
    /// g, m/s^2, acting along -z.
    #[serde(default = "default_g")]
    pub gravity_mps2: f64,
}
fn default_rho() -> f64 {
    1000.0
}
fn default_nu() -> f64 {
    1.0e-6
}
fn default_g() -> f64 {
    9.81
}
impl Default for FluidSpec {
    fn default() -> Self {
        FluidSpec {
            density_kgpm3: default_rho(),
            kinematic_viscosity_m2ps: default_nu(),
            gravity_mps2: default_g(),
        }
    }
}

/// A box tank with its inner corner at the origin: x along the tank, y across (3D only), z up.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TankSpec {
    /// Inner length along x, m.
    pub length_m: f64,
    /// Inner height along z, m.
    pub height_m: f64,
    /// Inner depth along y, m (3D; ignored in 2D).
    #[serde(default)]
    pub depth_m: Option<f64>,
    /// A lid on top (closed tank). Default: open.
    #[serde(default)]
    pub closed: bool,
}

/// An axis-aligned box given by its extent along each axis, m. `y_m` defaults to the tank's full depth.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    pub x_m: [f64; 2],
    #[serde(default)]
    pub y_m: Option<[f64; 2]>,
    pub z_m: [f64; 2],
}

/// The gate: a plane of wall particles across the tank at `x_m` (the face on the water side).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateSpec {
    /// Position of the gate's upstream face, m.
    pub x_m: f64,
    /// Gate height, m (default: the tank height).
    #[serde(default)]
    pub height_m: Option<f64>,
    /// Layers of gate particles (default: the wall layers).
    #[serde(default)]
    pub layers: Option<usize>,
    /// How the gate opens in `simulate` (`relax` always holds it): `instant` (removed at t = 0),
    /// `constant_speed` (lifted at `lift_speed_mps`), or `table` (lift displacement `lift_m` at the times
    /// `lift_time_s`, linear in between, e.g. a measured flap motion).
    #[serde(default)]
    pub lift_law: LiftLaw,
    /// Lift speed of the `constant_speed` law, m/s (Lobovsky et al. 2014: 3.46 m/s median for H = 300 mm).
    #[serde(default)]
    pub lift_speed_mps: Option<f64>,
    /// Times of the `table` law, s, increasing from 0.
    #[serde(default)]
    pub lift_time_s: Option<Vec<f64>>,
    /// Lift displacements of the `table` law at `lift_time_s`, m, starting at 0.
    #[serde(default)]
    pub lift_m: Option<Vec<f64>>,
}

/// How the gate opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LiftLaw {
    #[default]
    Instant,
    ConstantSpeed,
    Table,
}

/// The dam-break run of `fvp simulate`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulateSpec {
    /// Simulated time to reach, s.
    #[serde(default = "default_sim_end")]
    pub end_time_s: f64,
    /// Interval between particle snapshots in the archive, s.
    #[serde(default = "default_snapshot")]
    pub snapshot_interval_s: f64,
}
fn default_sim_end() -> f64 {
    1.5
}
fn default_snapshot() -> f64 {
    0.01
}
impl Default for SimulateSpec {
    fn default() -> Self {
        SimulateSpec {
            end_time_s: default_sim_end(),
            snapshot_interval_s: default_snapshot(),
        }
    }
}

/// The time policy.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// `fixed` (the paper: dt = 1e-4 s) or `courant` (dt = C D / max|v| within bounds).
    #[serde(default)]
    pub policy: TimePolicy,
    /// The fixed step, s.
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Courant number C for the adaptive policy.
    #[serde(default = "default_courant")]
    pub courant: f64,
    /// Smallest and largest dt of the adaptive policy, s.
    #[serde(default = "default_dt_min")]
    pub dt_min_s: f64,
    #[serde(default = "default_dt_max")]
    pub dt_max_s: f64,
}
fn default_dt() -> f64 {
    1.0e-4
}
fn default_courant() -> f64 {
    0.2
}
fn default_dt_min() -> f64 {
    1.0e-6
}
fn default_dt_max() -> f64 {
    1.0e-3
}
impl Default for TimeSpec {
    fn default() -> Self {
        TimeSpec {
            policy: TimePolicy::Fixed,
            dt_s: default_dt(),
            courant: default_courant(),
            dt_min_s: default_dt_min(),
            dt_max_s: default_dt_max(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimePolicy {
    #[default]
    Fixed,
    Courant,
}

/// Method options (docs/method.md §2, §3 and §6). The defaults are the paper's method ("paper" mode):
/// every remedy is off.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodOptions {
    #[serde(default)]
    pub angle: AngleFunction,
    #[serde(default)]
    pub laplacian: LaplacianForm,
    #[serde(default)]
    pub viscosity: ViscosityScheme,
    /// Clamp lambda_ij = R / r_ij at 1 so that the face pressure never extrapolates (r_ij < R).
    #[serde(default)]
    pub clamp_lambda: bool,
    /// gamma of the density term gamma (rho / dt^2) V max(S_i/A - 1, 0) added to the source (0 = off).
    #[serde(default)]
    pub density_correction: f64,
    /// Clip negative pressures at 0 after the solve.
    #[serde(default)]
    pub clip_negative_pressure: bool,
    /// Where the clipping applies: `everywhere`, `free_surface` (fluid rows with S_i < A) or
    /// `free_surface_and_walls`.
    #[serde(default, skip_serializing_if = "ClipScope::is_everywhere")]
    pub clip_scope: ClipScope,
    /// When the clipping applies: `after` the solve, or inside it as an `active_set`.
    #[serde(default, skip_serializing_if = "ClipSolve::is_after")]
    pub clip_solve: ClipSolve,
    /// Collision step below `collision_distance_over_spacing` D with restitution `collision_restitution`.
    #[serde(default)]
    pub collision: bool,
    #[serde(default = "default_collision_distance")]
    pub collision_distance_over_spacing: f64,
    #[serde(default = "default_restitution")]
    pub collision_restitution: f64,
    /// Particle shifting coefficient beta (0 = off): after each step an interior fluid particle
    /// (coverage S_i >= 0.95 A) moves by -beta D S_vec_i / A, away from where its neighbours crowd.
    #[serde(default)]
    pub shifting: f64,
    /// How active wall particles get their pressure.
    #[serde(default)]
    pub wall_pressure: WallPressure,
    /// The pressure of the gradient's uniform part p_i S_vec_i.
    #[serde(default)]
    pub gradient_self_term: SelfTerm,
    /// The gradient's difference part.
    #[serde(default)]
    pub gradient: GradientForm,
    /// The velocity of the tank's walls and the gate in a fluid particle's divergence.
    #[serde(default)]
    pub wall_divergence: WallDivergence,
    /// The form of a fluid row's divergence.
    #[serde(default)]
    pub divergence: DivergenceForm,
    /// The source of the kept pressure: eq. 6's divergence, or the part of it the gradient reaches.
    #[serde(default)]
    pub pressure_source: PressureSource,
}
fn default_collision_distance() -> f64 {
    0.5
}
fn default_restitution() -> f64 {
    0.2
}
impl Default for MethodOptions {
    fn default() -> Self {
        MethodOptions {
            angle: AngleFunction::Arcsin,
            laplacian: LaplacianForm::Paper,
            viscosity: ViscosityScheme::Explicit,
            clamp_lambda: false,
            density_correction: 0.0,
            clip_negative_pressure: false,
            clip_scope: ClipScope::Everywhere,
            clip_solve: ClipSolve::After,
            collision: false,
            collision_distance_over_spacing: default_collision_distance(),
            collision_restitution: default_restitution(),
            shifting: 0.0,
            wall_pressure: WallPressure::Paper,
            gradient_self_term: SelfTerm::Signed,
            gradient: GradientForm::Paper,
            wall_divergence: WallDivergence::NoSlip,
            divergence: DivergenceForm::Paper,
            pressure_source: PressureSource::Divergence,
        }
    }
}

impl MethodOptions {
    /// The options that differ from paper mode, as (key, value) pairs in the case file's words.
    pub fn changed_from_paper(&self) -> Vec<(String, String)> {
        let (ours, paper) = (
            serde_json::to_value(self).unwrap_or_default(),
            serde_json::to_value(MethodOptions::default()).unwrap_or_default(),
        );
        ours.as_object()
            .into_iter()
            .flatten()
            .filter(|(k, v)| paper.get(k.as_str()) != Some(v))
            .map(|(k, v)| (k.clone(), v.to_string()))
            .collect()
    }

    /// "paper mode", or "paper mode except " and each changed option as `item(key, value)` writes it.
    pub fn in_words(&self, item: impl Fn(&str, &str) -> String) -> String {
        let changed: Vec<String> = self
            .changed_from_paper()
            .iter()
            .map(|(k, v)| item(k, v))
            .collect();
        if changed.is_empty() {
            "paper mode".into()
        } else {
            format!("paper mode except {}", changed.join(", "))
        }
    }
}

/// The pressure solver.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverOptions {
    /// Stop when ||b - A x|| <= tolerance ||b|| (relative residual).
    #[serde(default = "default_tol")]
    pub tolerance: f64,
    /// A solve that needs more iterations stops the run with an error.
    #[serde(default = "default_max_iter")]
    pub max_iterations: usize,
    /// A fluid speed above this stops the run as unstable, m/s. Default: twice the free-fall speed from the
    /// top of the domain, 2 sqrt(2 g Z) (no particle of a sound run gets near it).
    #[serde(default)]
    pub max_speed_mps: Option<f64>,
    /// The preconditioner of the pressure solve. The solution is the same to `tolerance`; only the run
    /// time changes.
    #[serde(default)]
    pub preconditioner: PreconditionerKind,
}

fn default_tol() -> f64 {
    1.0e-8
}
fn default_max_iter() -> usize {
    2000
}
impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            tolerance: default_tol(),
            max_iterations: default_max_iter(),
            max_speed_mps: None,
            preconditioner: PreconditionerKind::default(),
        }
    }
}

/// The stop rule of the still-water relaxation: stop once, after `min_time_s`, both the mean kinetic
/// energy per unit mass and the relative change of the fitted bottom pressure over the last `window_s`
/// stay below their thresholds; give up (settled = false) at `end_time_s`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelaxSpec {
    #[serde(default = "default_relax_min")]
    pub min_time_s: f64,
    #[serde(default = "default_relax_end")]
    pub end_time_s: f64,
    #[serde(default = "default_relax_window")]
    pub window_s: f64,
    /// Threshold of 0.5 <|v|^2> over fluid particles, J/kg.
    #[serde(default = "default_relax_ke")]
    pub kinetic_energy_jpkg: f64,
    /// Threshold of |max - min| / mean of the fitted bottom pressure over the window.
    #[serde(default = "default_relax_dp")]
    pub pressure_change_rel: f64,
    /// Velocity damping rate c, 1/s: after each step fluid velocities are scaled by max(0, 1 - c dt).
    /// Speeds the settling; the settled state (v = 0, hydrostatic p) is the same. 0 = off.
    #[serde(default)]
    pub damping_per_s: f64,
    /// The relaxation's own time policy (`[relax.time]`, the keys of `[time]`); default: the case's
    /// `[time]`. Still water under a Courant step runs at its largest dt and settles less.
    #[serde(default)]
    pub time: Option<TimeSpec>,
}
fn default_relax_min() -> f64 {
    0.2
}
fn default_relax_end() -> f64 {
    3.0
}
fn default_relax_window() -> f64 {
    0.05
}
fn default_relax_ke() -> f64 {
    2.0e-4
}
fn default_relax_dp() -> f64 {
    2.0e-3
}
/// A time policy's ranges; `table` names it in the message (`time` or `relax.time`).
fn check_time<F: Fn(&str, Violation) -> CaseError>(
    c: &Checker<F>,
    table: &str,
    t: &TimeSpec,
) -> Result<(), CaseError> {
    c.positive(&format!("{table}.dt_s"), t.dt_s)?;
    c.in_range(&format!("{table}.courant"), t.courant, 1e-3, 2.0)?;
    c.positive(&format!("{table}.dt_min_s"), t.dt_min_s)?;
    c.positive(&format!("{table}.dt_max_s"), t.dt_max_s)?;
    c.ensure(
        t.dt_min_s <= t.dt_max_s,
        &format!("{table}.dt_min_s"),
        crate::format::number(t.dt_min_s),
        format!("must not exceed {table}.dt_max_s"),
    )?;
    Ok(())
}

impl Default for RelaxSpec {
    fn default() -> Self {
        RelaxSpec {
            min_time_s: default_relax_min(),
            end_time_s: default_relax_end(),
            window_s: default_relax_window(),
            kinetic_energy_jpkg: default_relax_ke(),
            pressure_change_rel: default_relax_dp(),
            damping_per_s: 0.0,
            time: None,
        }
    }
}

impl Case {
    /// Reads, parses and validates a case file.
    pub fn load(path: &Path) -> Result<(Case, String), CaseError> {
        let text = std::fs::read_to_string(path).map_err(|e| CaseError::Read {
            path: path.display().to_string(),
            cause: e,
        })?;
        let case = Case::parse(&text, &path.display().to_string())?;
        Ok((case, text))
    }

    /// Parses and validates case text; `origin` names it in messages.
    pub fn parse(text: &str, origin: &str) -> Result<Case, CaseError> {
        let case: Case = toml::from_str(text).map_err(|e| CaseError::Parse {
            path: origin.to_string(),
            message: e.to_string().trim().replace('\n', " "),
        })?;
        case.validate(origin)?;
        Ok(case)
    }

    /// The faces of the tank and the obstacles a pressure sensor may sit on, as given and as the lattice
    /// snaps them (docs/method.md §5).
    pub fn walls(&self) -> crate::probes::Walls {
        let depth = match self.dimension {
            Dimension::Three => self.tank.depth_m.unwrap_or(0.0),
            Dimension::Two => self.particles.spacing_m,
        };
        let boxes: Vec<[[f64; 2]; 3]> = self
            .obstacles
            .iter()
            .map(|b| [b.x_m, b.y_m.unwrap_or([0.0, depth]), b.z_m])
            .collect();
        let d = self.particles.spacing_m;
        crate::probes::Walls::new(
            self.dimension,
            crate::engine::model::lattice_period(self.dimension, self.particles.lattice, d),
            [self.tank.length_m, depth, self.tank.height_m],
            self.tank.closed,
            &boxes,
        )
    }

    /// The probes with every pressure sensor moved onto its face as the lattice snaps it
    /// (`crate::probes::snap`), and a warning line for each sensor that moved.
    pub fn probes_snapped(&self) -> (Vec<crate::probes::Probe>, Vec<String>) {
        crate::probes::snap(&self.probes, &self.walls())
    }

    /// Depth along y that the model uses: the tank depth in 3D, one spacing in 2D.
    pub fn depth(&self) -> f64 {
        match self.dimension {
            Dimension::Three => self.tank.depth_m.unwrap_or(0.0),
            Dimension::Two => self.particles.spacing_m,
        }
    }

    /// The layout the scene is built from, every default resolved (a block's y extent spans the model's
    /// depth, the gate is as high as the tank and has the walls' layers unless given).
    pub fn layout(&self) -> Layout {
        let depth = self.depth();
        let block = |b: &BoxSpec| Block {
            x: b.x_m,
            y: b.y_m.unwrap_or([0.0, depth]),
            z: b.z_m,
        };
        Layout {
            dim: self.dimension,
            spacing: self.particles.spacing_m,
            wall_layers: self.particles.wall_layers,
            lattice: self.particles.lattice,
            tank: [self.tank.length_m, depth, self.tank.height_m],
            closed: self.tank.closed,
            water: self.water.iter().map(block).collect(),
            obstacles: self.obstacles.iter().map(block).collect(),
            gate: self.gate.as_ref().map(|g| GatePlane {
                x: g.x_m,
                height: g.height_m.unwrap_or(self.tank.height_m),
                layers: g.layers.unwrap_or(self.particles.wall_layers),
            }),
        }
    }

    /// The parameters of the time loop: the fluid, the method, the solver and the time step.
    pub fn params(&self) -> Params {
        self.params_with(&self.time)
    }

    /// The relaxation's time step: `[relax.time]` when given, else the case's `[time]`.
    pub fn relax_time(&self) -> &TimeSpec {
        self.relax.time.as_ref().unwrap_or(&self.time)
    }

    /// The time loop's parameters for the relaxation (its own time policy).
    pub fn relax_params(&self) -> Params {
        self.params_with(self.relax_time())
    }

    fn params_with(&self, t: &TimeSpec) -> Params {
        let (m, s) = (&self.method, &self.solver);
        Params::new(
            self.particles.effective_radius_over_spacing,
            Fluid {
                rho: self.fluid.density_kgpm3,
                nu: self.fluid.kinematic_viscosity_m2ps,
                g: self.fluid.gravity_mps2,
            },
            Method {
                angle: m.angle,
                laplacian: m.laplacian,
                viscosity: m.viscosity,
                clamp_lambda: m.clamp_lambda,
                density_correction: m.density_correction,
                clip_negative_pressure: m.clip_negative_pressure,
                clip_scope: m.clip_scope,
                clip_solve: m.clip_solve,
                collision: m.collision,
                collision_distance_over_spacing: m.collision_distance_over_spacing,
                collision_restitution: m.collision_restitution,
                shifting: m.shifting,
                wall_pressure: m.wall_pressure,
                gradient_self_term: m.gradient_self_term,
                gradient: m.gradient,
                wall_divergence: m.wall_divergence,
                divergence: m.divergence,
                pressure_source: m.pressure_source,
            },
            Solver {
                tolerance: s.tolerance,
                max_iterations: s.max_iterations,
                max_speed: s.max_speed_mps,
                preconditioner: s.preconditioner,
            },
            match t.policy {
                TimePolicy::Fixed => TimeStep::Fixed { dt: t.dt_s },
                TimePolicy::Courant => TimeStep::Courant {
                    number: t.courant,
                    dt_min: t.dt_min_s,
                    dt_max: t.dt_max_s,
                },
            },
        )
    }

    /// How the gate opens in `simulate` and how high it is (m), if the case has one.
    pub fn gate_motion(&self) -> Option<(Lift, f64)> {
        let g = self.gate.as_ref()?;
        let lift = match g.lift_law {
            LiftLaw::Instant => Lift::Instant,
            LiftLaw::ConstantSpeed => Lift::ConstantSpeed(g.lift_speed_mps.unwrap_or(0.0)),
            LiftLaw::Table => Lift::Table {
                time: g.lift_time_s.clone().unwrap_or_default(),
                lift: g.lift_m.clone().unwrap_or_default(),
            },
        };
        Some((lift, g.height_m.unwrap_or(self.tank.height_m)))
    }

    /// Resolves a path of the case file (`[validation]`) against the case file's folder.
    pub fn resolve(case_file: &Path, relative: &str) -> std::path::PathBuf {
        let p = Path::new(relative);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        // Lexical clean-up of `dir/../x`, so that reports show `experiments/x`, not `cases/../experiments/x`.
        let mut out = std::path::PathBuf::new();
        for c in case_file
            .parent()
            .unwrap_or(Path::new(""))
            .join(p)
            .components()
        {
            match c {
                std::path::Component::ParentDir
                    if matches!(
                        out.components().next_back(),
                        Some(std::path::Component::Normal(_))
                    ) =>
                {
                    out.pop();
                }
                std::path::Component::CurDir => {}
                other => out.push(other),
            }
        }
        out
    }

    /// Checks every value against its range; the first violation is returned.
    pub fn validate(&self, origin: &str) -> Result<(), CaseError> {
        let c = Checker::new(|key: &str, v: Violation| CaseError::Invalid {
            path: origin.to_string(),
            key: key.to_string(),
            value: v.value,
            why: v.why,
        });
        self.check_name(&c)?;
        self.check_particles(&c)?;
        let depth = self.check_tank(&c)?;
        self.check_blocks(&c, depth)?;
        self.check_gate(&c)?;
        self.check_numerics(&c)?;
        self.check_probes(origin)?;
        self.check_relax(&c)?;
        self.check_validation(&c)
    }

    /// The name names the output folder `runs/<name>/`: plain characters, and not `.`, `..` or a
    /// hidden folder.
    fn check_name<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<(), CaseError> {
        let plain = self
            .name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-' || ch == '.');
        c.ensure(
            plain && !self.name.trim().is_empty() && !self.name.starts_with('.'),
            "name",
            format!("{:?}", self.name),
            "must be non-empty, use only letters, digits, '_', '-', '.', and not start with '.' (it \
             names the output folder runs/<name>/)",
        )
    }

    fn check_particles<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<(), CaseError> {
        c.positive("particles.spacing_m", self.particles.spacing_m)?;
        c.in_range(
            "particles.effective_radius_over_spacing",
            self.particles.effective_radius_over_spacing,
            1.5,
            6.0,
        )?;
        c.count_in(
            "particles.wall_layers",
            self.particles.wall_layers,
            1,
            8,
            " (3 covers r_e = 3.1 D)",
        )?;
        c.positive("fluid.density_kgpm3", self.fluid.density_kgpm3)?;
        c.in_range(
            "fluid.kinematic_viscosity_m2ps",
            self.fluid.kinematic_viscosity_m2ps,
            0.0,
            1.0,
        )?;
        c.in_range("fluid.gravity_mps2", self.fluid.gravity_mps2, 0.0, 1000.0)?;
        Ok(())
    }

    /// The tank's extents; returns its depth along y (one spacing in 2D).
    fn check_tank<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<f64, CaseError> {
        let d = self.particles.spacing_m;
        c.positive("tank.length_m", self.tank.length_m)?;
        c.positive("tank.height_m", self.tank.height_m)?;
        let depth = match (self.dimension, self.tank.depth_m) {
            (Dimension::Three, None) => {
                return Err(c.fail(
                    "tank.depth_m",
                    "(missing)",
                    "a 3D case needs the tank depth along y",
                ))
            }
            (Dimension::Three, Some(v)) => c.positive("tank.depth_m", v)?,
            (Dimension::Two, Some(v)) => return Err(c.fail(
                "tank.depth_m",
                crate::format::number(v),
                "is for 3D cases: a 2D case lives in the x-z plane, one spacing deep; remove it",
            )),
            (Dimension::Two, None) => d,
        };
        for (axis, len) in [
            ("tank.length_m", self.tank.length_m),
            ("tank.height_m", self.tank.height_m),
        ] {
            c.ensure(
                len >= 2.0 * d,
                axis,
                crate::format::number(len),
                "must be at least two particle spacings",
            )?;
        }
        Ok(depth)
    }

    /// Water blocks and obstacles: inside the tank, each axis covering lattice nodes (a block spans
    /// nodes round(min / D) to round(max / D), docs/method.md §1), and no water inside an obstacle.
    fn check_blocks<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
        depth: f64,
    ) -> Result<(), CaseError> {
        let d = self.particles.spacing_m;
        c.ensure(
            !self.water.is_empty(),
            "water",
            "(none)",
            "a case needs at least one [[water]] block",
        )?;
        let lim = [self.tank.length_m, depth, self.tank.height_m];
        let three = self.dimension == Dimension::Three;
        for (kind, list) in [("water", &self.water), ("obstacle", &self.obstacles)] {
            for (k, b) in list.iter().enumerate() {
                if let (false, Some(y)) = (three, b.y_m) {
                    return Err(c.fail(
                        &format!("{kind}[{k}].y_m"),
                        format!("{y:?}"),
                        "is for 3D cases: a 2D block spans the one spacing across; remove it",
                    ));
                }
                for (axis, r) in self.extents(b, depth).into_iter().enumerate() {
                    if axis == 1 && !three {
                        continue;
                    }
                    let key = format!("{kind}[{k}].{}", ["x_m", "y_m", "z_m"][axis]);
                    let value = format!("{r:?}");
                    c.ensure(
                        r[0].is_finite() && r[1].is_finite() && r[0] < r[1],
                        &key,
                        &value,
                        "must be [min, max] with min < max",
                    )?;
                    c.ensure(
                        r[0] >= -1e-12 && r[1] <= lim[axis] + 1e-12,
                        &key,
                        &value,
                        format!("must lie inside the tank, [0, {}] m", lim[axis]),
                    )?;
                    c.ensure(
                        r[1] - r[0] >= 0.5 * d,
                        &key,
                        &value,
                        "is thinner than half a particle spacing",
                    )?;
                    c.ensure(
                        (r[0] / d).round() < (r[1] / d).round(),
                        &key,
                        &value,
                        format!(
                            "covers no lattice node at D = {d} m (it spans nodes round(min/D) to \
                             round(max/D)); make it about one spacing longer"
                        ),
                    )?;
                }
            }
        }
        self.check_water_clear_of_obstacles(c, depth)
    }

    /// A box's extents along x, y, z (y the whole depth when not given).
    fn extents(&self, b: &BoxSpec, depth: f64) -> [[f64; 2]; 3] {
        [b.x_m, b.y_m.unwrap_or([0.0, depth]), b.z_m]
    }

    /// Water overlapping an obstacle would be trimmed from the block without a word: refused.
    fn check_water_clear_of_obstacles<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
        depth: f64,
    ) -> Result<(), CaseError> {
        let three = self.dimension == Dimension::Three;
        for (i, w) in self.water.iter().enumerate() {
            for (j, o) in self.obstacles.iter().enumerate() {
                let (a, b) = (self.extents(w, depth), self.extents(o, depth));
                let overlap: Vec<[f64; 2]> = (0..3)
                    .map(|k| [a[k][0].max(b[k][0]), a[k][1].min(b[k][1])])
                    .collect();
                let disjoint = (0..3).any(|k| (k != 1 || three) && overlap[k][0] >= overlap[k][1]);
                c.ensure(
                    disjoint,
                    &format!("water[{i}]"),
                    format!("x_m {:?}, z_m {:?}", w.x_m, w.z_m),
                    format!(
                        "overlaps obstacle[{j}] over x {:?} m, z {:?} m: the water there would be \
                         dropped; shorten the block to end at the obstacle",
                        overlap[0], overlap[2]
                    ),
                )?;
            }
        }
        Ok(())
    }

    fn check_gate<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<(), CaseError> {
        let Some(g) = &self.gate else {
            return Ok(());
        };
        c.ensure(
            g.x_m > 0.0 && g.x_m < self.tank.length_m,
            "gate.x_m",
            crate::format::number(g.x_m),
            format!("must lie inside the tank, (0, {}) m", self.tank.length_m),
        )?;
        if let Some(h) = g.height_m {
            c.positive("gate.height_m", h)?;
        }
        if let Some(l) = g.layers {
            c.count_in("gate.layers", l, 1, 8, "")?;
        }
        match g.lift_law {
            LiftLaw::Instant => Ok(()),
            LiftLaw::ConstantSpeed => match g.lift_speed_mps {
                Some(v) => c.positive("gate.lift_speed_mps", v).map(|_| ()),
                None => Err(c.fail(
                    "gate.lift_speed_mps",
                    "(missing)",
                    "the constant_speed law needs the lift speed",
                )),
            },
            LiftLaw::Table => Self::check_lift_table(c, g),
        }
    }

    fn check_lift_table<F: Fn(&str, Violation) -> CaseError>(
        c: &Checker<F>,
        g: &GateSpec,
    ) -> Result<(), CaseError> {
        let (ts, zs) = match (&g.lift_time_s, &g.lift_m) {
            (Some(a), Some(b)) => (a, b),
            _ => {
                return Err(c.fail(
                    "gate.lift_time_s",
                    "(missing)",
                    "the table law needs lift_time_s and lift_m",
                ))
            }
        };
        c.ensure(
            ts.len() == zs.len() && ts.len() >= 2,
            "gate.lift_m",
            format!("{} values", zs.len()),
            format!(
                "needs as many values as lift_time_s ({}), at least 2",
                ts.len()
            ),
        )?;
        c.ensure(
            ts[0] == 0.0 && ts.iter().all(|t| t.is_finite()) && ts.windows(2).all(|w| w[1] > w[0]),
            "gate.lift_time_s",
            format!("{ts:?}"),
            "must start at 0 and increase",
        )?;
        c.ensure(
            zs.iter().all(|z| z.is_finite()),
            "gate.lift_m",
            format!("{zs:?}"),
            "must be finite",
        )
    }

    /// The time policy, the method's options, the solver and the dam-break run.
    fn check_numerics<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<(), CaseError> {
        check_time(c, "time", &self.time)?;
        if let Some(t) = &self.relax.time {
            check_time(c, "relax.time", t)?;
        }
        let m = &self.method;
        c.in_range("method.density_correction", m.density_correction, 0.0, 10.0)?;
        c.ensure(
            m.clip_solve.is_after() || m.clip_negative_pressure,
            "method.clip_solve",
            "\"active_set\"",
            "clips only with method.clip_negative_pressure = true; set it, or drop clip_solve",
        )?;
        c.in_range(
            "method.collision_distance_over_spacing",
            m.collision_distance_over_spacing,
            0.0,
            1.0,
        )?;
        c.in_range(
            "method.collision_restitution",
            m.collision_restitution,
            0.0,
            1.0,
        )?;
        c.in_range("solver.tolerance", self.solver.tolerance, 1e-14, 1e-2)?;
        if let Some(v) = self.solver.max_speed_mps {
            c.positive("solver.max_speed_mps", v)?;
        }
        c.ensure(
            self.solver.max_iterations >= 1,
            "solver.max_iterations",
            "0",
            "must be at least 1",
        )?;
        c.positive("simulate.end_time_s", self.simulate.end_time_s)?;
        c.positive(
            "simulate.snapshot_interval_s",
            self.simulate.snapshot_interval_s,
        )?;
        if let Some(t) = &self.trials {
            c.ensure(
                t.count >= 2,
                "trials.count",
                t.count.to_string(),
                "an ensemble needs at least 2 trials",
            )?;
            c.in_range(
                "trials.amplitude_over_spacing",
                t.amplitude_over_spacing,
                1e-12,
                0.1,
            )?;
        }
        Ok(())
    }

    /// The probes, which may name the faces as given or as snapped to the lattice (see
    /// [`Case::probes_snapped`]).
    fn check_probes(&self, origin: &str) -> Result<(), CaseError> {
        crate::probes::validate(&self.probes, &self.walls()).map_err(|e| CaseError::Invalid {
            path: origin.to_string(),
            key: "probe".into(),
            value: String::new(),
            why: e.to_string(),
        })
    }

    fn check_relax<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<(), CaseError> {
        let r = &self.relax;
        c.positive("relax.end_time_s", r.end_time_s)?;
        c.in_range("relax.min_time_s", r.min_time_s, 0.0, r.end_time_s)?;
        c.positive("relax.window_s", r.window_s)?;
        c.positive("relax.kinetic_energy_jpkg", r.kinetic_energy_jpkg)?;
        c.positive("relax.pressure_change_rel", r.pressure_change_rel)?;
        c.in_range("relax.damping_per_s", r.damping_per_s, 0.0, 1.0e4)?;
        Ok(())
    }

    fn check_validation<F: Fn(&str, Violation) -> CaseError>(
        &self,
        c: &Checker<F>,
    ) -> Result<(), CaseError> {
        let v = &self.validation;
        for (k, &t) in v.snapshot_times_s.iter().enumerate() {
            c.in_range(
                &format!("validation.snapshot_times_s[{k}]"),
                t,
                0.0,
                self.simulate.end_time_s,
            )?;
        }
        for (k, m) in v.metrics.iter().enumerate() {
            c.positive(&format!("validation.metric[{k}].max_abs"), m.max_abs)?;
            c.ensure(
                self.probes.iter().any(|p| p.name() == m.probe),
                &format!("validation.metric[{k}].probe"),
                format!("{:?}", m.probe),
                "names no [[probe]] of this case; use one of the probe names",
            )?;
        }
        c.ensure(
            v.metrics.is_empty() || v.experiment.is_some(),
            "validation.metric",
            "",
            "tolerances need an experiment: set validation.experiment to a manifest",
        )
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn method_options_name_what_differs_from_paper_mode() {
        assert!(MethodOptions::default().changed_from_paper().is_empty());
        let m = MethodOptions {
            density_correction: 0.01,
            clip_negative_pressure: true,
            ..MethodOptions::default()
        };
        let mut c = m.changed_from_paper();
        c.sort();
        assert_eq!(
            c,
            vec![
                ("clip_negative_pressure".to_string(), "true".to_string()),
                ("density_correction".to_string(), "0.01".to_string()),
            ]
        );
    }

    #[test]
    fn validation_paths_resolve_against_the_case_files_folder() {
        let r = |case: &str, rel: &str| Case::resolve(Path::new(case), rel);
        assert_eq!(
            r("cases/a.toml", "../experiments/m.toml"),
            Path::new("experiments/m.toml")
        );
        assert_eq!(r("a.toml", "m.toml"), Path::new("m.toml"));
        assert_eq!(
            r("/x/cases/a.toml", "./m.toml"),
            Path::new("/x/cases/m.toml")
        );
        assert_eq!(r("a.toml", "../m.toml"), Path::new("../m.toml"));
        assert_eq!(r("cases/a.toml", "/abs/m.toml"), Path::new("/abs/m.toml"));
    }

    use super::*;

    const BASE: &str = r#"
name = "g"
dimension = 2
[particles]
spacing_m = 0.02
[tank]
length_m = 1.0
height_m = 0.5
[[water]]
x_m = [0.0, 0.4]
z_m = [0.0, 0.2]
"#;

    fn with_gate(gate: &str) -> Result<Case, CaseError> {
        Case::parse(&format!("{BASE}[gate]\nx_m = 0.4\n{gate}\n"), "test")
    }

    #[test]
    fn the_relaxation_has_its_own_time_step_when_given_and_the_case_s_otherwise() {
        use crate::engine::model::TimeStep;
        let courant = format!("{BASE}[time]\npolicy = \"courant\"\ncourant = 0.05\n");
        let c = Case::parse(&courant, "test").unwrap();
        let adaptive = TimeStep::Courant {
            number: 0.05,
            dt_min: 1e-6,
            dt_max: 1e-3,
        };
        assert_eq!(c.params().time, adaptive);
        assert_eq!(c.relax_params().time, adaptive);
        let own = format!("{courant}[relax.time]\npolicy = \"fixed\"\ndt_s = 2.0e-4\n");
        let c = Case::parse(&own, "test").unwrap();
        assert_eq!(c.params().time, adaptive);
        assert_eq!(c.relax_params().time, TimeStep::Fixed { dt: 2e-4 });
        let bad = own.replace("dt_s = 2.0e-4", "dt_s = -1.0");
        let e = Case::parse(&bad, "test").unwrap_err().to_string();
        assert!(e.contains("`relax.time.dt_s`"), "{e}");
    }

    #[test]
    fn gate_lift_laws_become_the_model_s() {
        let c = with_gate("lift_law = \"constant_speed\"\nlift_speed_mps = 2.0").unwrap();
        assert_eq!(c.gate_motion(), Some((Lift::ConstantSpeed(2.0), 0.5)));
        let c = with_gate(
            "lift_law = \"table\"\nlift_time_s = [0.0, 0.1, 0.2]\nlift_m = [0.0, 0.05, 0.25]",
        )
        .unwrap();
        let table = Lift::Table {
            time: vec![0.0, 0.1, 0.2],
            lift: vec![0.0, 0.05, 0.25],
        };
        assert_eq!(c.gate_motion(), Some((table, 0.5)));
        assert_eq!(
            with_gate("").unwrap().gate_motion(),
            Some((Lift::Instant, 0.5))
        );
    }

    #[test]
    fn bad_gate_laws_name_the_key() {
        for (gate, key) in [
            ("lift_law = \"constant_speed\"", "gate.lift_speed_mps"),
            (
                "lift_law = \"table\"\nlift_time_s = [0.0, 0.1]",
                "gate.lift_time_s",
            ),
            (
                "lift_law = \"table\"\nlift_time_s = [0.0, 0.1]\nlift_m = [0.0]",
                "gate.lift_m",
            ),
            (
                "lift_law = \"table\"\nlift_time_s = [0.0, 0.0]\nlift_m = [0.0, 0.1]",
                "gate.lift_time_s",
            ),
            ("lift_law = \"lifted\"", "lift_law"),
        ] {
            let e = with_gate(gate).unwrap_err().to_string();
            assert!(e.contains(key), "{gate}: {e}");
        }
    }

    #[test]
    fn inputs_that_would_be_ignored_or_trimmed_are_refused() {
        let with = |from: &str, to: &str| {
            let text = BASE.replacen(from, to, 1);
            assert_ne!(text, BASE, "{from}");
            Case::parse(&text, "test").unwrap_err().to_string()
        };
        // `runs/..` is the working folder.
        let e = with("name = \"g\"", "name = \"..\"");
        assert!(
            e.contains("`name` = \"..\"") && e.contains("not start with '.'"),
            "{e}"
        );
        // A depth or a y extent means nothing in 2D.
        let e = with("height_m = 0.5\n", "height_m = 0.5\ndepth_m = 0.3\n");
        assert!(e.contains("`tank.depth_m` = 0.3: is for 3D cases"), "{e}");
        let e = with("x_m = [0.0, 0.4]\n", "x_m = [0.0, 0.4]\ny_m = [0.0, 0.1]\n");
        assert!(
            e.contains("`water[0].y_m`") && e.contains("is for 3D cases"),
            "{e}"
        );
        // 0.9 D thick, between two nodes: no particle.
        let e = with("x_m = [0.0, 0.4]", "x_m = [0.011, 0.029]");
        assert!(e.contains("covers no lattice node at D = 0.02 m"), "{e}");
        // Water inside an obstacle would be dropped where they overlap.
        let e = with(
            "z_m = [0.0, 0.2]\n",
            "z_m = [0.0, 0.2]\n[[obstacle]]\nx_m = [0.3, 0.5]\nz_m = [0.0, 0.1]\n",
        );
        assert!(
            e.contains("`water[0]`") && e.contains("overlaps obstacle[0] over x [0.3, 0.4] m"),
            "{e}"
        );
        // Beside it is fine.
        let ok = BASE.replacen(
            "z_m = [0.0, 0.2]\n",
            "z_m = [0.0, 0.2]\n[[obstacle]]\nx_m = [0.4, 0.5]\nz_m = [0.0, 0.1]\n",
            1,
        );
        Case::parse(&ok, "test").unwrap();
    }
}
