//! The model's parameters, in the paper's terms and SI units: the layout a scene is built from, the
//! fluid, the method's options (docs/method.md §2, §3, §6), the solver, the time step and the gate's
//! prescribed motion. Plain data: the case files (`crate::case`) convert into these, and the engine reads
//! nothing else.

use serde::{Deserialize, Serialize};

/// Space dimension of the model: 3 (spheres, the 2021 paper) or 2 (circles, the 2018 predecessor paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum Dimension {
    Two,
    Three,
}

impl TryFrom<u8> for Dimension {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            2 => Ok(Dimension::Two),
            3 => Ok(Dimension::Three),
            _ => Err(format!("dimension must be 2 or 3, got {v}")),
        }
    }
}
impl From<Dimension> for u8 {
    fn from(d: Dimension) -> u8 {
        match d {
            Dimension::Two => 2,
            Dimension::Three => 3,
        }
    }
}

/// The angle in dS_ij (eq. 7): the half-angle of the cone from centre i tangent to sphere j.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleFunction {
    /// beta = arcsin(min(1, R/r)): the exact tangent-cone half-angle (default).
    #[default]
    Arcsin,
    /// beta = arctan(R/r).
    Arctan,
    /// beta = R/r (small-angle reading).
    Ratio,
}

/// kappa_ij of the Laplacian (docs/method.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaplacianForm {
    /// kappa = 1 / r_ij, as in eq. 6 (overestimates a quadratic field by c = 1.213 in 3D).
    #[default]
    Paper,
    /// kappa = 2 R / r_ij^2: consistent with the divergence of the gradient on a lattice.
    Corrected,
}

/// The starting lattice (docs/method.md §1, §6). Both hold one particle per volume D^3 (D^2 in 2D), and alpha
/// of eq. 7 is computed on the lattice in use, so that an interior particle of it has S_i = A.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lattice {
    /// Square (2D) or simple cubic (3D), spacing D: the paper's.
    #[default]
    Cubic,
    /// Hexagonal in 2D (rows along x, spacing (2/sqrt 3)^(1/2) D) or face-centred cubic in 3D (cube edge
    /// 4^(1/3) D), the walls continuing the same lattice behind each face. Its uniform-pressure stiffness
    /// is positive for every mode (the cubic lattice is a saddle of it).
    ClosePacked,
}

/// How an active wall particle gets its pressure (docs/method.md §5, §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallPressure {
    /// Its row of eq. 6: the Laplacian over its unknown neighbours against the divergence of the fluid's
    /// motion relative to it (the paper's walls).
    #[default]
    Paper,
    /// The kappa dS-weighted mean of its fluid neighbours' pressures plus the hydrostatic difference,
    /// p_w = sum_j w_j (p_j + rho g (z_j - z_w)) / sum_j w_j (a Neumann condition dp/dn = rho g . n, the
    /// wall pressure of Adami, Hu & Adams 2012), in the same symmetric system.
    Extrapolated,
}

/// Which pressure the uniform part p_i S_vec_i of the gradient (eq. 6) uses (docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelfTerm {
    /// p_i, signed (the paper).
    #[default]
    Signed,
    /// max(p_i, 0): a negative pressure keeps its difference part but does not make the uniform part
    /// attractive (its stiffness flips sign with p).
    Positive,
}

/// The difference part sum_j lambda_ij (p_j - p_i) n_ij dS_ij of the gradient (docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GradientForm {
    /// As eq. 6.
    #[default]
    Paper,
    /// Multiplied by V M_i^-1, M_i = sum_j R n_ij n_ij^T dS_ij: exact for linear fields on any layout
    /// (M_i = V I on the lattice, where both agree).
    Renormalized,
    /// As `Renormalized`, with M_i's eigenvalues raised to at least V before the inverse: it corrects a
    /// direction the neighbours over-count and leaves alone one they under-count (a free surface, a jet).
    RenormalizedBounded,
    /// The whole gradient as the divergence's negative adjoint, sum_j lambda_ij (p_i + p_j) n_ij dS_ij:
    /// pair forces equal and opposite, and pressure forces that do no work on a velocity field the
    /// divergence calls solenoidal (exactly so with the paper's walls and no-slip divergence).
    Adjoint,
}

/// The divergence of a fluid row's source (eq. 6's right-hand side; docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DivergenceForm {
    /// As eq. 6: exact for a linear velocity only where M_i = V I (the lattice), so on a disordered
    /// layout a shear flow reads as a divergence of the order of its shear rate, whatever dt.
    #[default]
    Paper,
    /// The trace of V M_i^-1 sum_j R (dS_ij / r_ij) n_ij (u_j - u_i)^T with M_i's eigenvalues raised to at
    /// least V, the gradient's `RenormalizedBounded` applied to the velocity gradient: exact for a linear
    /// velocity wherever no direction is under-covered.
    RenormalizedBounded,
}

/// The source of the pressure the step keeps (eq. 6's right-hand side; docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureSource {
    /// As eq. 6: -L(p) = -(rho/dt) D(v*).
    #[default]
    Divergence,
    /// The part of it the gradient reaches: eq. 6 is solved, then solved again with the divergence
    /// that its pressure's gradient removes, -L(p') = -(rho/dt) D(dt/(rho V) G(p)), and p' is kept. What
    /// D G cannot remove (its near-null space, the particles' passing noise) gives no pressure.
    Reachable,
}

/// The velocity a wall particle has in a fluid particle's divergence (eq. 6's source; docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallDivergence {
    /// At rest (the paper): fluid sliding along a wall of discrete particles sees them pass, a divergence
    /// that oscillates with the wall's spacing.
    #[default]
    NoSlip,
    /// The fluid particle's own velocity without its component through the wall: for the tank's walls the
    /// components along the axes on which the wall particle lies outside the tank, for the gate the x
    /// component. Only motion through the wall counts; obstacles stay at rest.
    FreeSlip,
}

/// Where `clip_negative_pressure` clips (docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipScope {
    /// Every unknown: fluid and active walls.
    #[default]
    Everywhere,
    /// Only the fluid rows with a free-surface term (coverage S_i < A), where p = 0 is the boundary
    /// condition anyway; interior fluid and walls keep their signed pressures, so that a zero-mean
    /// oscillation there is not rectified.
    FreeSurface,
    /// The free-surface rows and the active walls (whose extrapolated pressure is solved with their fluid
    /// neighbours' signed values); interior fluid keeps its signed pressure.
    FreeSurfaceAndWalls,
}

impl ClipScope {
    /// Whether this is the default (so that the case summaries of default runs do not change).
    pub fn is_everywhere(&self) -> bool {
        *self == ClipScope::Everywhere
    }
}

/// When `clip_negative_pressure` clips (docs/method.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipSolve {
    /// After the solve: each negative pressure is set to 0, its neighbours keep the values solved
    /// with it.
    #[default]
    After,
    /// Inside the solve, an active set: the rows solved negative are held at p = 0 and the rest solved
    /// again, until none is negative, so that p >= 0 everywhere and eq. 6 holds wherever p > 0.
    ActiveSet,
}

impl ClipSolve {
    /// Whether this is the default (so that the case summaries of default runs do not change).
    pub fn is_after(&self) -> bool {
        *self == ClipSolve::After
    }
}

/// How the viscous term of eq. 5 is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityScheme {
    /// v* += dt nu L(v) / V, explicit (default; skipped when nu = 0).
    #[default]
    Explicit,
    /// (I - dt nu L / V) v* = v^n + dt K, solved by CG (eq. 5 of the paper).
    Implicit,
    /// No viscous term whatever nu is.
    Off,
}

/// The preconditioner of the pressure CG.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreconditionerKind {
    /// The diagonal of the matrix.
    Jacobi,
    /// A V-cycle of the aggregation multigrid on the cell grid (`fvp::engine::solver::multigrid`); Jacobi where
    /// the water has no free surface (a filled closed tank, whose matrix is singular).
    #[default]
    Multigrid,
}

/// An axis-aligned box of the lattice, m: [min, max] along x, y and z (y spans the model's depth in 2D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub z: [f64; 2],
}

/// The gate's plane of particles across the tank (docs/method.md §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatePlane {
    /// Its upstream face, m.
    pub x: f64,
    /// Its top, m.
    pub height: f64,
    /// Particle layers.
    pub layers: usize,
}

/// What a scene is built from: a box tank with its inner corner at the origin (x along the tank, y
/// across, z up), its water blocks, obstacles and gate, on a lattice of spacing D.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub dim: Dimension,
    /// D, the mean inter-particle distance (eq. 8), m: the one place it is set; the scene keeps it.
    pub spacing: f64,
    /// Layers of wall particles behind every face (r_e = 3.1 D needs 3).
    pub wall_layers: usize,
    /// The lattice the particles start on (docs/method.md §6).
    pub lattice: Lattice,
    /// Inner length (x), depth (y: one spacing in 2D) and height (z) of the tank, m.
    pub tank: [f64; 3],
    /// A lid on top.
    pub closed: bool,
    pub water: Vec<Block>,
    /// Boxes of wall particles standing in the tank.
    pub obstacles: Vec<Block>,
    pub gate: Option<GatePlane>,
}

/// Fluid properties and gravity (along -z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fluid {
    /// rho, kg/m^3.
    pub rho: f64,
    /// nu, m^2/s.
    pub nu: f64,
    /// g, m/s^2.
    pub g: f64,
}

/// The method's options (docs/method.md §2, §3 and §6); all off is the paper's method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Method {
    pub angle: AngleFunction,
    pub laplacian: LaplacianForm,
    pub viscosity: ViscosityScheme,
    /// Clamp lambda_ij = R / r_ij at 1 (the face pressure never extrapolates).
    pub clamp_lambda: bool,
    /// gamma of the density term gamma (rho / dt^2) V max(S_i/A - 1, 0) in the source (0 = off).
    pub density_correction: f64,
    /// Clip negative pressures at 0 after the solve.
    pub clip_negative_pressure: bool,
    /// Where the clipping applies.
    pub clip_scope: ClipScope,
    /// When the clipping applies: after the solve or inside it.
    pub clip_solve: ClipSolve,
    /// Collision step below `collision_distance_over_spacing` D with restitution `collision_restitution`.
    pub collision: bool,
    pub collision_distance_over_spacing: f64,
    pub collision_restitution: f64,
    /// Particle shifting coefficient beta (0 = off).
    pub shifting: f64,
    /// How active wall particles get their pressure.
    pub wall_pressure: WallPressure,
    /// The pressure of the gradient's uniform part p_i S_vec_i.
    pub gradient_self_term: SelfTerm,
    /// The gradient's difference part.
    pub gradient: GradientForm,
    /// The velocity of the tank's walls and the gate in a fluid particle's divergence.
    pub wall_divergence: WallDivergence,
    /// The form of a fluid row's divergence.
    pub divergence: DivergenceForm,
    /// The source of the kept pressure.
    pub pressure_source: PressureSource,
}

/// The pressure solve's limits and preconditioner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solver {
    /// Relative residual ||b - A x|| / ||b|| to reach.
    pub tolerance: f64,
    /// A solve that needs more iterations stops the run.
    pub max_iterations: usize,
    /// A fluid speed above this stops the run as unstable, m/s (default: twice the free fall from the
    /// top of the domain).
    pub max_speed: Option<f64>,
    pub preconditioner: PreconditionerKind,
}

/// The time step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStep {
    /// dt fixed, s (the paper: 1e-4 s).
    Fixed { dt: f64 },
    /// dt = C D / max |v| within [dt_min, dt_max], s.
    Courant {
        number: f64,
        dt_min: f64,
        dt_max: f64,
    },
}

/// How the gate rises once the dam breaks (docs/method.md §5).
#[derive(Debug, Clone, PartialEq)]
pub enum Lift {
    /// Removed at t = 0.
    Instant,
    /// Lifted at a constant speed, m/s.
    ConstantSpeed(f64),
    /// Lift (m) at increasing times (s) from 0, linear in between.
    Table { time: Vec<f64>, lift: Vec<f64> },
}

impl Lift {
    /// Lift displacement (m) and speed (m/s) at time t since the gate started to open.
    pub fn at(&self, t: f64) -> (f64, f64) {
        match self {
            Lift::Instant => (f64::INFINITY, 0.0),
            Lift::ConstantSpeed(v) => (v * t, *v),
            Lift::Table { time: ts, lift: zs } => match ts.iter().position(|&x| x > t) {
                Some(0) => (zs[0], 0.0),
                Some(k) => {
                    let v = (zs[k] - zs[k - 1]) / (ts[k] - ts[k - 1]);
                    (zs[k - 1] + v * (t - ts[k - 1]), v)
                }
                None => (*zs.last().unwrap_or(&0.0), 0.0),
            },
        }
    }
}

/// The axis spacings (in units of D) of the grid whose sites with an even index sum make the close-packed
/// lattice: hexagonal in 2D (x: half the row spacing a = (2/sqrt 3)^(1/2), z: the row distance
/// a sqrt(3)/2), face-centred cubic in 3D (half the cube edge 4^(1/3) on each axis). One site per D^2 or
/// D^3 either way.
pub fn close_packed_steps(dim: Dimension) -> [f64; 3] {
    match dim {
        Dimension::Two => {
            let a = (2.0 / 3f64.sqrt()).sqrt();
            [0.5 * a, 1.0, 0.5 * 3f64.sqrt() * a]
        }
        Dimension::Three => [0.5 * 4f64.cbrt(); 3],
    }
}

/// The period of `lattice` along each axis for spacing `d`, m: a scene snaps every extent to a whole
/// number of it (`Scene::period`), and so must whatever is placed on its faces. D on the cubic lattice; on
/// the close-packed one a row's spacing along x and the row distance along z (2D), a step of the fcc
/// grid (3D).
pub fn lattice_period(dim: Dimension, lattice: Lattice, d: f64) -> [f64; 3] {
    match (lattice, dim) {
        (Lattice::Cubic, _) => [d; 3],
        (Lattice::ClosePacked, Dimension::Three) => close_packed_steps(dim).map(|v| v * d),
        (Lattice::ClosePacked, Dimension::Two) => {
            let st = close_packed_steps(dim).map(|v| v * d);
            [2.0 * st[0], d, st[2]]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gate_lift_laws() {
        assert_eq!(Lift::ConstantSpeed(2.0).at(0.1), (0.2, 2.0));
        // A measured displacement history, linear in between.
        let table = Lift::Table {
            time: vec![0.0, 0.1, 0.2],
            lift: vec![0.0, 0.05, 0.25],
        };
        let (z, v) = table.at(0.15);
        assert!(
            (z - 0.15).abs() < 1e-12 && (v - 2.0).abs() < 1e-12,
            "{z} {v}"
        );
        assert_eq!(table.at(0.5), (0.25, 0.0));
        assert_eq!(Lift::Instant.at(0.0).0, f64::INFINITY);
    }
}
