//! Probes (docs/method.md §5): pressure sensors on the faces of walls and obstacles, water-level gauges
//! and the surge-front tracker of a case, and the estimators that turn one particle state into one
//! number per probe.
//!
//! A case lists its probes as an array of tables, each tagged by `kind`; every key carries its unit in its
//! name (or in its documentation) and misspelt keys are errors:
//!
//! ```toml
//! [[probe]]
//! kind = "pressure"
//! name = "P1"
//! centre_m = [3.22, 0.5, 0.025]   # on a face of the tank or of an obstacle
//! normal = [-1.0, 0.0, 0.0]       # out of the wall, into the fluid
//! diameter_m = 0.09
//! estimator = "wall_surface"      # or "fluid_kernel"
//!
//! [[probe]]
//! kind = "level"
//! name = "H2"
//! x_m = 0.992                     # and y_m in 3D
//!
//! [[probe]]
//! kind = "front"
//! name = "front"
//! start_m = [0.6, 0.0, 0.0]       # where the distance is counted from (default: the origin)
//! direction = [1.0, 0.0, 0.0]     # along the floor (default +x)
//! ```
//!
//! Coordinates: x along the tank, y across (3D only; y = 0 in 2D), z up, measured from the inner corner of
//! the tank. [`Walls`] holds the faces a sensor may sit on, as the case gives them and as the lattice
//! snaps them; [`validate`] checks a list of probes against them and [`snap`] moves every sensor onto its
//! face as snapped. [`ProbeSet`] measures the probes every step (it keeps the fixed wall particles a sensor
//! reads, so a step costs a few operations per wall sensor, one pass over the fluid per fluid sensor and
//! gauge, and one labelling of the fluid's connected bodies when there are gauges).

use crate::engine::method::Geometry;
use crate::engine::model::Dimension;
use crate::engine::scene::{Kind, Particles};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use thiserror::Error;

mod air;

/// How far a probe position may lie off its face or outside the tank's inner box and still be
/// accepted, m.
pub const POSITION_TOLERANCE_M: f64 = 1e-3;

/// Height of the band above the floor in which the front tracker looks for the tip, in spacings D: the
/// lowest three particle layers, so that a tongue a few particles thick counts as on the floor.
pub const FRONT_BAND_OVER_SPACING: f64 = 3.0;

/// Largest gap between two fluid particles of one connected body, in spacings D (front tracker and
/// level gauges). Fluid beyond such a gap from the water (droplets, detached spray) is ignored.
pub const CONNECTED_GAP_OVER_SPACING: f64 = 2.0;

/// Support radius of the kernel of the fluid-side sensor and of the level gauges, in spacings D: the
/// Wendland C2 kernel with smoothing length h = D, which reaches 2h.
pub const KERNEL_SUPPORT_OVER_SPACING: f64 = 2.0;

/// Where the fluid-side sensor ([`PressureEstimator::FluidKernel`]) reads, in spacings D in front of
/// the sensor: the second fluid layer, whose kernel support just reaches the first wall layer.
pub const FLUID_POINT_OVER_SPACING: f64 = 1.5;

/// A body of fluid touches the floor when one of its particles lies below this height, in spacings D
/// (the first layer's centres sit at D/2). A level gauge reads only bodies that touch the floor.
pub const FLOOR_CONTACT_OVER_SPACING: f64 = 1.0;

/// Step of a level gauge's line, in spacings D.
const GAUGE_STEP_OVER_SPACING: f64 = 0.125;

/// What is wrong with a probe definition: which probe, which key, the bad value, and why.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProbeError {
    /// A probe without a name (probes are counted from 0 in the order of the case file).
    #[error("probe #{index}: the name is empty; give every probe a unique `name`")]
    EmptyName { index: usize },
    /// Two probes with one name.
    #[error("probe `{name}` (#{index}): the name is taken by probe #{first}; probe names must be unique")]
    Duplicate {
        name: String,
        index: usize,
        first: usize,
    },
    /// A value out of its range.
    #[error("probe `{probe}`: `{key}` = {value}: {why}")]
    Invalid {
        probe: String,
        key: String,
        value: String,
        why: String,
    },
}

/// How a pressure sensor turns particle pressures into one value (docs/method.md §5, "Pressure
/// sensors"). Both read a sensor disc of the given diameter on a face of the tank or of an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureEstimator {
    /// The wall's surface pressure averaged over the sensor disc: the pressures of the face's own wall
    /// particles (the first layer behind the face whose lattice site in front is open, so neither the
    /// other face's corner particle nor a covered particle), interpolated bilinearly over the face
    /// between their centres (held constant from the outermost centres to the face's edge), averaged
    /// over the part of the disc that lies on the face. The value belongs to the layer's centres, D/2
    /// behind the face. The default.
    #[default]
    WallSurface,
    /// The fluid's pressure at the point c + 1.5 D n in front of the sensor (c the centre, n the normal),
    /// a kernel-normalised (Shepard) interpolation sum_j W_j p_j / sum_j W_j over the fluid particles
    /// within the Wendland C2 kernel's support (h = D, radius 2 D); 0 Pa when none is in range.
    FluidKernel,
}

impl PressureEstimator {
    /// The name used in case files and in the archive's `estimator` attribute.
    pub fn name(self) -> &'static str {
        match self {
            PressureEstimator::WallSurface => "wall_surface",
            PressureEstimator::FluidKernel => "fluid_kernel",
        }
    }
}

/// A pressure sensor: a disc on a face of the tank or of an obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureSensor {
    /// Unique name; it names the archive group `/probes/NAME` and the column of probes.csv.
    pub name: String,
    /// Centre of the sensor disc, on the face, m (x, y, z); y is 0 in 2D. A centre on a face as the case
    /// gives it is moved onto the face as the lattice snaps it ([`snap`]).
    pub centre_m: [f64; 3],
    /// Normal of the face, pointing out of the wall into the fluid (along an axis; any non-zero length),
    /// dimensionless; its y component is 0 in 2D.
    pub normal: [f64; 3],
    /// Diameter of the sensing disc, m (8 mm in Hibi et al.'s rig, 90 mm in Zhou et al.'s); in 2D the
    /// disc is the segment of this length across the face.
    pub diameter_m: f64,
    /// The estimator; default `wall_surface`.
    #[serde(default)]
    pub estimator: PressureEstimator,
}

/// A water-level gauge: the level of water along the vertical line through (x, y), in m.
///
/// Both readings start from the fluid fraction of the line, phi(z) = min(1, sum_j V_j W(|x_j - (x, y,
/// z)|)) (V_j = D^dim, W the Wendland C2 kernel with h = D), summed over the fluid particles of the bodies
/// that touch the floor (a body is the particles linked by gaps below [`CONNECTED_GAP_OVER_SPACING`] D;
/// it touches the floor with a particle below [`FLOOR_CONTACT_OVER_SPACING`] D). The footprint is the
/// kernel's support: the disc of radius 2 D around the line in 3D, the strip |x_j - x| < 2 D in 2D.
/// Spray detached from the water does not count, so a few droplets over a dry floor read 0. How air on
/// the line counts is [`LevelEstimator`]. 0 when the footprint is dry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelGauge {
    /// Unique name; it names the archive group `/probes/NAME` and the column of probes.csv.
    pub name: String,
    /// Position along the tank, m.
    pub x_m: f64,
    /// Position across the tank, m: required in 3D, left out in 2D.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_m: Option<f64>,
    /// How the gauge reads air on its line; default `depth`.
    #[serde(default)]
    pub estimator: LevelEstimator,
}

/// How a level gauge ([`LevelGauge`]) counts the air on its line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LevelEstimator {
    /// The depth of the water: the integral of phi over z, with air that the water encloses (the cavity
    /// under a plunging breaker once its jet has landed) counted as water. Air open to the atmosphere,
    /// under a jet still in flight or in front of a bore, is not. A fluid-fraction grid (cells D/2) is
    /// flooded from its boundary through the cells with fraction below 1/2 that no wall fills; the air
    /// it does not reach is enclosed. Built only in a step where the line has air between water.
    #[default]
    Depth,
    /// The wetted length: the integral of phi over z. Air entrained under a bore shortens it by the
    /// cavity's height, as it does the reading of a resistive or capacitive wire gauge.
    Wetted,
}

impl LevelEstimator {
    /// The name a case file gives it.
    pub fn name(self) -> &'static str {
        match self {
            LevelEstimator::Depth => "depth",
            LevelEstimator::Wetted => "wetted",
        }
    }
}

/// The surge-front tracker: how far the water has run from a start point along a direction over the
/// floor.
///
/// The fluid particles split into connected bodies: two particles closer than
/// [`CONNECTED_GAP_OVER_SPACING`] D belong to the same body. The body with the most particles (the
/// farther-reaching one on a tie) is the water; droplets and jets detached from it are ignored, while a
/// thin tongue running ahead stays part of it even where it lifts off the floor between particles. The
/// value is the largest s_j = (x_j - start) . e (e the unit direction) over that body's particles in
/// the band z < [`FRONT_BAND_OVER_SPACING`] D above the floor, plus D/2 (its face), in m; 0 when no
/// particle of the body is near the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrontTracker {
    /// Unique name; it names the archive group `/probes/NAME` and the column of probes.csv.
    pub name: String,
    /// Where the distance is counted from, a point inside the tank, m (x, y, z; y = 0 in 2D; only its
    /// position along the direction matters). Default: the origin, the inner corner at x = 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_m: Option<[f64; 3]>,
    /// Direction of travel along the floor (horizontal, any non-zero length; normalised when used),
    /// dimensionless. Default +x.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<[f64; 3]>,
    /// The earlier form of the start, a distance along the direction from the origin, m; read as
    /// `start_m` = origin_m e so that archived cases still load. Give `start_m` instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_m: Option<f64>,
}

impl FrontTracker {
    /// The unit direction of travel.
    pub fn unit_direction(&self) -> [f64; 3] {
        unit(self.direction.unwrap_or([1.0, 0.0, 0.0])).unwrap_or([1.0, 0.0, 0.0])
    }

    /// The start point, m.
    pub fn start(&self) -> [f64; 3] {
        match (self.start_m, self.origin_m) {
            (Some(s), _) => s,
            (None, Some(o)) => self.unit_direction().map(|e| o * e),
            (None, None) => [0.0; 3],
        }
    }

    /// How far the front can run from the start along its direction before it meets a wall of the tank
    /// whose inner box is `tank` (length, width, height, m; the width is ignored in 2D), m.
    pub fn distance_to_wall(&self, tank: [f64; 3], dim: Dimension) -> f64 {
        let (e, s) = (self.unit_direction(), self.start());
        [0, 1]
            .into_iter()
            .map(|k| 2 * k)
            .chain((dim == Dimension::Three).then_some(1))
            .filter(|&k| e[k].abs() > 1e-12)
            .map(|k| {
                let wall = if e[k] > 0.0 { tank[k] } else { 0.0 };
                (wall - s[k]) / e[k]
            })
            .filter(|&l| l.is_finite())
            .fold(f64::INFINITY, f64::min)
    }
}

/// One probe of a case file, tagged by `kind = "pressure" | "level" | "front"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Probe {
    /// A pressure sensor on a wall face; value in Pa.
    Pressure(PressureSensor),
    /// A water-level gauge; value in m of water along its line.
    Level(LevelGauge),
    /// The surge-front tracker; value in m from its start.
    Front(FrontTracker),
}

impl Probe {
    /// The probe's name.
    pub fn name(&self) -> &str {
        match self {
            Probe::Pressure(s) => &s.name,
            Probe::Level(s) => &s.name,
            Probe::Front(s) => &s.name,
        }
    }

    /// The kind as written in case files and in the archive's `kind` attribute.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Probe::Pressure(_) => "pressure",
            Probe::Level(_) => "level",
            Probe::Front(_) => "front",
        }
    }

    /// Unit of the measured value.
    pub fn units(&self) -> &'static str {
        match self {
            Probe::Pressure(_) => "Pa",
            Probe::Level(_) | Probe::Front(_) => "m",
        }
    }

    /// Where the probe is, m: the sensor centre; the gauge's (x, y, 0) (y = 0 in 2D); the tracker's
    /// start point.
    pub fn position(&self) -> [f64; 3] {
        match self {
            Probe::Pressure(s) => s.centre_m,
            Probe::Level(s) => [s.x_m, s.y_m.unwrap_or(0.0), 0.0],
            Probe::Front(s) => s.start(),
        }
    }

    /// The probe's unit direction: the sensor normal; +z for a gauge; the tracker's direction.
    pub fn normal(&self) -> [f64; 3] {
        match self {
            Probe::Pressure(s) => unit(s.normal).unwrap_or([0.0; 3]),
            Probe::Level(_) => [0.0, 0.0, 1.0],
            Probe::Front(s) => s.unit_direction(),
        }
    }

    /// The sensor diameter, m; the footprint's diameter (4 D) for a gauge is not stored here: 0 for
    /// probes that are not discs.
    pub fn diameter_m(&self) -> f64 {
        match self {
            Probe::Pressure(s) => s.diameter_m,
            Probe::Level(_) | Probe::Front(_) => 0.0,
        }
    }

    /// The estimator's name: the pressure estimator, `wetted_length` for gauges,
    /// `farthest_connected_near_floor` for the front tracker.
    pub fn estimator_name(&self) -> &'static str {
        match self {
            Probe::Pressure(s) => s.estimator.name(),
            Probe::Level(s) => s.estimator.name(),
            Probe::Front(_) => "farthest_connected_near_floor",
        }
    }
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (l.is_finite() && l > 1e-12).then(|| [v[0] / l, v[1] / l, v[2] / l])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum()
}

/// A face a pressure sensor may sit on: the plane x[axis] = coord of a tank wall or of an obstacle, with
/// the fluid on the side `side` (+1: towards larger x[axis]), spanning lo..hi along the other axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    /// What it is, for messages: "the tank's wall x = 1.61 m", "obstacle #0's face z = 0.161 m".
    pub label: String,
    pub axis: usize,
    pub side: f64,
    pub coord: f64,
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Face {
    fn in_plane(&self, dim: Dimension) -> Vec<usize> {
        (0..3)
            .filter(|&b| b != self.axis && (b != 1 || dim == Dimension::Three))
            .collect()
    }

    /// Whether `c` lies on this face within `tol` (m).
    fn holds(&self, c: [f64; 3], dim: Dimension, tol: f64) -> bool {
        (c[self.axis] - self.coord).abs() <= tol
            && self
                .in_plane(dim)
                .iter()
                .all(|&b| c[b] >= self.lo[b] - tol && c[b] <= self.hi[b] + tol)
    }

    /// Distance from `c` to the face's rectangle, m.
    fn distance(&self, c: [f64; 3], dim: Dimension) -> f64 {
        let mut d2 = (c[self.axis] - self.coord).powi(2);
        for b in self.in_plane(dim) {
            let out = (self.lo[b] - c[b]).max(c[b] - self.hi[b]).max(0.0);
            d2 += out * out;
        }
        d2.sqrt()
    }
}

/// Why a sensor sits on no usable face.
enum Miss {
    /// On no face; the nearest one and its distance, m.
    NoFace(String, f64),
    /// On a face, with its normal into the wall.
    IntoWall(String, f64, usize),
    /// On a face, with a normal that is not perpendicular to it.
    Skew(String, f64, usize),
    /// On a face that another solid covers.
    Covered(String),
}

/// The faces of a case's tank and obstacles, as the case gives them and as the lattice snaps them
/// (`given[k]` and `snapped[k]` are the same face), and the tank's inner box both ways.
#[derive(Debug, Clone)]
pub struct Walls {
    pub dim: Dimension,
    pub given: Vec<Face>,
    pub snapped: Vec<Face>,
    /// The tank's inner box (length, width, height, m; the width is unused in 2D): as given, snapped.
    pub tank: [f64; 3],
    pub tank_snapped: [f64; 3],
    /// The obstacles (lower corner, upper corner), m: as given, snapped.
    solids: Vec<([f64; 3], [f64; 3])>,
    solids_snapped: Vec<([f64; 3], [f64; 3])>,
}

impl Walls {
    /// The faces of a tank with inner box `tank` (length, width, height, m; the width is unused in 2D),
    /// a lid when `closed`, and the obstacle boxes `obstacles` ([min, max] along x, y, z, m), on a
    /// lattice of periods `period` (`model::lattice_period`) that snaps every extent L along axis k to
    /// round(L / P_k) P_k, as the scene does (docs/method.md §5).
    pub fn new(
        dim: Dimension,
        period: [f64; 3],
        tank: [f64; 3],
        closed: bool,
        obstacles: &[[[f64; 2]; 3]],
    ) -> Walls {
        let snap_on = |k: usize, x: f64| (x / period[k]).round() * period[k];
        let tank_snapped = [0, 1, 2].map(|k| snap_on(k, tank[k]).max(period[k]));
        let three = dim == Dimension::Three;
        let axes: Vec<usize> = if three { vec![0, 1, 2] } else { vec![0, 2] };
        let axis_name = ["x", "y", "z"];
        let mut given = Vec::new();
        let mut snapped = Vec::new();
        // The tank: the fluid is inside, so its lower faces have the fluid on their + side.
        for &a in &axes {
            for upper in [false, true] {
                if a == 2 && upper && !closed {
                    continue;
                }
                let name = match (a, upper) {
                    (2, false) => "the floor",
                    (2, true) => "the lid",
                    _ => "the tank's wall",
                };
                let label = |x: f64| format!("{name} {} = {} m", axis_name[a], fmt_m(x));
                let (g, s, side) = if upper {
                    (tank[a], tank_snapped[a], -1.0)
                } else {
                    (0.0, 0.0, 1.0)
                };
                given.push(Face {
                    label: label(g),
                    axis: a,
                    side,
                    coord: g,
                    lo: [0.0; 3],
                    hi: tank,
                });
                snapped.push(Face {
                    label: label(s),
                    axis: a,
                    side,
                    coord: s,
                    lo: [0.0; 3],
                    hi: tank_snapped,
                });
            }
        }
        let mut solids = Vec::new();
        let mut solids_snapped = Vec::new();
        for (k, b) in obstacles.iter().enumerate() {
            let lo = [b[0][0], if three { b[1][0] } else { 0.0 }, b[2][0]];
            let hi = [b[0][1], if three { b[1][1] } else { tank[1] }, b[2][1]];
            // In 2D the y extent is the model's depth, which does not snap.
            let snap_corner = |c: [f64; 3]| {
                [0, 1, 2].map(|k| {
                    if k == 1 && !three {
                        c[k]
                    } else {
                        snap_on(k, c[k])
                    }
                })
            };
            let (lo_s, hi_s) = (snap_corner(lo), snap_corner(hi));
            solids.push((lo, hi));
            solids_snapped.push((lo_s, hi_s));
            for &a in &axes {
                for side in [-1.0, 1.0] {
                    // The fluid lies outside the obstacle; a face on the tank's own wall has none.
                    let c = if side > 0.0 { hi[a] } else { lo[a] };
                    if (side < 0.0 && c <= 1e-9) || (side > 0.0 && c >= tank[a] - 1e-9) {
                        continue;
                    }
                    let label =
                        |x: f64| format!("obstacle #{k}'s face {} = {} m", axis_name[a], fmt_m(x));
                    let (g, s) = if side > 0.0 {
                        (hi[a], hi_s[a])
                    } else {
                        (lo[a], lo_s[a])
                    };
                    given.push(Face {
                        label: label(g),
                        axis: a,
                        side,
                        coord: g,
                        lo,
                        hi,
                    });
                    snapped.push(Face {
                        label: label(s),
                        axis: a,
                        side,
                        coord: s,
                        lo: lo_s,
                        hi: hi_s,
                    });
                }
            }
        }
        Walls {
            dim,
            given,
            snapped,
            tank,
            tank_snapped,
            solids,
            solids_snapped,
        }
    }

    /// The largest inner box of the tank, given or snapped, m.
    fn outer(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| self.tank[k].max(self.tank_snapped[k]))
    }

    /// The face a sensor at `c` with unit normal `n` sits on, given or snapped, within
    /// [`POSITION_TOLERANCE_M`].
    fn face_of(&self, c: [f64; 3], n: [f64; 3]) -> Result<usize, Miss> {
        let tol = POSITION_TOLERANCE_M;
        let mut miss = None;
        for (k, (g, s)) in self.given.iter().zip(&self.snapped).enumerate() {
            if !(g.holds(c, self.dim, tol) || s.holds(c, self.dim, tol)) {
                continue;
            }
            let along = n[g.axis] * g.side;
            let as_given = g.holds(c, self.dim, tol);
            let here = if as_given { g } else { s };
            if along > 1.0 - 1e-6 {
                let mut front = c;
                front[g.axis] = here.coord + 1e-6 * g.side;
                match self.covering(front, !as_given) {
                    Some(by) => {
                        miss = miss.or(Some(Miss::Covered(format!(
                            "{} (covered by {by})",
                            here.label
                        ))))
                    }
                    None => return Ok(k),
                }
            } else if along < -(1.0 - 1e-6) {
                miss = Some(Miss::IntoWall(here.label.clone(), g.side, g.axis));
            } else if miss.is_none() {
                miss = Some(Miss::Skew(here.label.clone(), g.side, g.axis));
            }
        }
        Err(miss.unwrap_or_else(|| {
            let (label, dist) = self
                .given
                .iter()
                .map(|f| (f.label.clone(), f.distance(c, self.dim)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or_default();
            Miss::NoFace(label, dist)
        }))
    }

    /// The solid that holds the point `x` (an obstacle, or the tank's walls beyond its box), if any, in
    /// the geometry as given or as `snapped`.
    fn covering(&self, x: [f64; 3], snapped: bool) -> Option<String> {
        let three = self.dim == Dimension::Three;
        let axes: &[usize] = if three { &[0, 1, 2] } else { &[0, 2] };
        let (tank, solids) = if snapped {
            (self.tank_snapped, &self.solids_snapped)
        } else {
            (self.tank, &self.solids)
        };
        if axes.iter().any(|&a| x[a] < 0.0 || x[a] > tank[a]) {
            return Some("the tank's walls".into());
        }
        solids
            .iter()
            .position(|(lo, hi)| axes.iter().all(|&a| x[a] > lo[a] && x[a] < hi[a]))
            .map(|k| format!("obstacle #{k}"))
    }
}

/// A length in metres as the case would write it (no trailing zeros).
fn fmt_m(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// Checks probes against the faces and the tank of `walls`: names present, unique and usable as HDF5
/// group names; positive diameters; finite non-zero normals and directions (in the x-z plane in 2D);
/// every pressure sensor on a face of the tank or of an obstacle (as given or as snapped, within
/// [`POSITION_TOLERANCE_M`]) with its normal out of that face into the fluid, and not on a face another
/// solid covers; gauges and the front's start inside the tank; a gauge's `y_m` given in 3D and only
/// there; a horizontal front direction. The first problem found is returned, naming the probe and the
/// value.
pub fn validate(probes: &[Probe], walls: &Walls) -> Result<(), ProbeError> {
    for (index, probe) in probes.iter().enumerate() {
        let name = probe.name();
        if name.trim().is_empty() {
            return Err(ProbeError::EmptyName { index });
        }
        if let Some(first) = probes[..index].iter().position(|q| q.name() == name) {
            return Err(ProbeError::Duplicate {
                name: name.to_string(),
                index,
                first,
            });
        }
        let check = Check { name, walls };
        if name.contains('/') || name == "." || name == ".." {
            return Err(check.bad(
                "name",
                format!("{name:?}"),
                "a name must not contain '/' or be '.' or '..': it names the archive group /probes/NAME",
            ));
        }
        match probe {
            Probe::Pressure(s) => check.sensor(s)?,
            Probe::Level(s) => check.gauge(s)?,
            Probe::Front(s) => check.front(s)?,
        }
    }
    Ok(())
}

/// The checks of one probe of [`validate`].
struct Check<'a> {
    name: &'a str,
    walls: &'a Walls,
}

impl Check<'_> {
    fn bad(&self, key: &str, value: String, why: &str) -> ProbeError {
        ProbeError::Invalid {
            probe: self.name.to_string(),
            key: key.to_string(),
            value,
            why: why.to_string(),
        }
    }

    fn three(&self) -> bool {
        self.walls.dim == Dimension::Three
    }

    fn axis_range(&self, k: usize) -> String {
        format!(
            "must lie in [{}, {}] m (the tank's inner box, within {} mm)",
            -POSITION_TOLERANCE_M,
            self.walls.outer()[k] + POSITION_TOLERANCE_M,
            POSITION_TOLERANCE_M * 1e3
        )
    }

    fn inside(&self, k: usize, v: f64) -> bool {
        v.is_finite()
            && v >= -POSITION_TOLERANCE_M
            && v <= self.walls.outer()[k] + POSITION_TOLERANCE_M
    }

    /// A point inside the tank (y = 0 in 2D).
    fn point(&self, key: &str, c: [f64; 3]) -> Result<(), ProbeError> {
        for k in 0..3 {
            if k == 1 && !self.three() {
                if c[1] != 0.0 {
                    return Err(self.bad(key, format!("{c:?}"), "y must be 0 in 2D"));
                }
            } else if !self.inside(k, c[k]) {
                let why = format!("{} {}", ["x", "y", "z"][k], self.axis_range(k));
                return Err(self.bad(key, format!("{c:?}"), &why));
            }
        }
        Ok(())
    }

    /// A finite non-zero vector, in the x-z plane in 2D.
    fn direction(&self, key: &str, v: [f64; 3]) -> Result<(), ProbeError> {
        if !v.iter().all(|c| c.is_finite()) || unit(v).is_none() {
            return Err(self.bad(
                key,
                format!("{v:?}"),
                "must be a finite vector of non-zero length",
            ));
        }
        if !self.three() && v[1] != 0.0 {
            return Err(self.bad(
                key,
                format!("{v:?}"),
                "must lie in the x-z plane in 2D (y component 0)",
            ));
        }
        Ok(())
    }

    fn sensor(&self, s: &PressureSensor) -> Result<(), ProbeError> {
        self.point("centre_m", s.centre_m)?;
        self.direction("normal", s.normal)?;
        if !(s.diameter_m.is_finite() && s.diameter_m > 0.0) {
            return Err(self.bad(
                "diameter_m",
                format!("{}", s.diameter_m),
                "must be positive",
            ));
        }
        let out = |side: f64, axis: usize| {
            let mut v = [0.0; 3];
            v[axis] = side;
            format!("{v:?}")
        };
        let (key, why) = match self.walls.face_of(s.centre_m, unit(s.normal).unwrap_or([0.0; 3])) {
            Ok(_) => return Ok(()),
            Err(Miss::NoFace(face, dist)) => (
                "centre_m",
                format!(
                    "lies on no face of the tank or of an obstacle (the nearest, {face}, is {:.1} mm \
                     away); put the centre on a face, within {} mm",
                    dist * 1e3,
                    POSITION_TOLERANCE_M * 1e3
                ),
            ),
            Err(Miss::IntoWall(face, side, axis)) => (
                "normal",
                format!(
                    "points into the wall of {face}; the normal points out of the wall into the \
                     fluid: use {}",
                    out(side, axis)
                ),
            ),
            Err(Miss::Skew(face, side, axis)) => (
                "normal",
                format!(
                    "is not perpendicular to {face}, on which the centre lies: use {}",
                    out(side, axis)
                ),
            ),
            Err(Miss::Covered(face)) => (
                "centre_m",
                format!("lies on {face}, where no fluid can reach it"),
            ),
        };
        let value = if key == "normal" {
            format!("{:?}", s.normal)
        } else {
            format!("{:?}", s.centre_m)
        };
        Err(self.bad(key, value, &why))
    }

    fn gauge(&self, s: &LevelGauge) -> Result<(), ProbeError> {
        if !self.inside(0, s.x_m) {
            return Err(self.bad("x_m", format!("{}", s.x_m), &self.axis_range(0)));
        }
        match (s.y_m, self.three()) {
            (Some(y), false) => {
                Err(self.bad("y_m", format!("{y}"), "is for 3D cases: leave it out in 2D"))
            }
            (None, true) => Err(self.bad(
                "y_m",
                "(missing)".into(),
                "a 3D gauge needs its position across the tank: give y_m",
            )),
            (Some(y), true) if !self.inside(1, y) => {
                Err(self.bad("y_m", format!("{y}"), &self.axis_range(1)))
            }
            _ => Ok(()),
        }
    }

    fn front(&self, s: &FrontTracker) -> Result<(), ProbeError> {
        if let Some(d) = s.direction {
            self.direction("direction", d)?;
            if d[2] != 0.0 {
                return Err(self.bad(
                    "direction",
                    format!("{d:?}"),
                    "the front runs along the floor: give a horizontal direction (z component 0)",
                ));
            }
        }
        match (s.start_m, s.origin_m) {
            (Some(_), Some(o)) => Err(self.bad(
                "origin_m",
                format!("{o}"),
                "give the start once: start_m (origin_m is its earlier form)",
            )),
            (Some(c), None) => self.point("start_m", c),
            (None, Some(o)) if !o.is_finite() => {
                Err(self.bad("origin_m", format!("{o}"), "must be a finite length"))
            }
            (None, Some(o)) => self.point("origin_m", s.start()).map_err(|_| {
                self.bad(
                    "origin_m",
                    format!("{o}"),
                    &format!(
                        "puts the start at {} along the direction, outside the tank: give start_m, \
                         a point inside the tank",
                        fmt_point(s.start())
                    ),
                )
            }),
            (None, None) => Ok(()),
        }
    }
}

/// The probes with every pressure sensor moved onto its face as the lattice snaps it: the coordinate
/// across the face becomes the snapped face's, and the coordinates along the face are mapped from the
/// face's extent as given onto its extent as snapped (a sensor given on the snapped face stays where it
/// is along it). Returns the probes and one warning line per sensor that moved. Sensors on no face
/// (refused by [`validate`]) are left as they are.
pub fn snap(probes: &[Probe], walls: &Walls) -> (Vec<Probe>, Vec<String>) {
    let mut out = probes.to_vec();
    let mut warnings = Vec::new();
    for p in &mut out {
        let Probe::Pressure(s) = p else {
            continue;
        };
        let n = unit(s.normal).unwrap_or([0.0; 3]);
        let Ok(k) = walls.face_of(s.centre_m, n) else {
            continue;
        };
        let (g, f) = (&walls.given[k], &walls.snapped[k]);
        let c = s.centre_m;
        let mut moved = c;
        moved[f.axis] = f.coord;
        let as_given = (c[g.axis] - g.coord).abs() <= POSITION_TOLERANCE_M;
        for b in f.in_plane(walls.dim) {
            let span = g.hi[b] - g.lo[b];
            if as_given && span > 0.0 {
                moved[b] = f.lo[b] + (c[b] - g.lo[b]) * (f.hi[b] - f.lo[b]) / span;
            }
            moved[b] = moved[b].clamp(f.lo[b], f.hi[b]);
        }
        let across = (moved[f.axis] - c[f.axis]).abs();
        let along = (dist2(c, moved) - across * across).max(0.0).sqrt();
        if across > 1e-9 || along > 1e-9 {
            warnings.push(format!(
                "probe `{}`: moved {:.1} mm onto {} as the lattice snaps it (given on {}) and {:.1} mm \
                 along it (the face's extent as snapped): centre {} -> {}",
                s.name,
                across * 1e3,
                f.label,
                g.label,
                along * 1e3,
                fmt_point(c),
                fmt_point(moved)
            ));
        }
        s.centre_m = moved;
    }
    (out, warnings)
}

fn fmt_point(c: [f64; 3]) -> String {
    format!("[{}, {}, {}]", fmt_m(c[0]), fmt_m(c[1]), fmt_m(c[2]))
}

/// A fixed wall particle a sensor reads: its id, its index at the last look-up, its weight.
#[derive(Debug, Clone, Copy)]
struct WallTap {
    id: u32,
    index: usize,
    weight: f64,
}

/// A probe with everything that depends on the geometry worked out once.
#[derive(Debug, Clone)]
enum Prepared {
    /// The wall particles under the disc and their weights (they never move; the weights sum to 1).
    WallSurface { taps: Vec<WallTap> },
    /// The point the fluid is read at.
    FluidKernel { point: [f64; 3] },
    Level {
        x: f64,
        y: Option<f64>,
        estimator: LevelEstimator,
    },
    Front {
        direction: [f64; 3],
        start: [f64; 3],
    },
}

/// Probes ready to be measured step after step.
///
/// Wall and obstacle particles never move, so the wall particles a wall-surface sensor reads and their
/// weights are found once. Particles are reordered by the neighbour search, so the set remembers
/// particle ids and finds their new indices with one pass over the particles whenever the order has
/// changed.
#[derive(Debug, Clone)]
pub struct ProbeSet {
    probes: Vec<Probe>,
    prepared: Vec<Prepared>,
}

impl ProbeSet {
    /// Prepares `probes` (sensors on their faces as snapped, [`snap`]) for the particles `p` (whose walls
    /// and obstacles are in place) of geometry `g`.
    pub fn new(probes: Vec<Probe>, p: &Particles, g: &Geometry) -> ProbeSet {
        let d = g.spacing;
        let three = g.dim == Dimension::Three;
        let flat = |mut v: [f64; 3]| {
            if !three {
                v[1] = 0.0;
            }
            v
        };
        let mut fixed = None;
        let prepared = probes
            .iter()
            .map(|probe| match probe {
                Probe::Pressure(s) => {
                    let centre = flat(s.centre_m);
                    let normal = unit(flat(s.normal)).unwrap_or([0.0, 0.0, 1.0]);
                    match s.estimator {
                        PressureEstimator::WallSurface => {
                            let sites = fixed.get_or_insert_with(|| FixedSites::of(p, d));
                            let disc = Disc {
                                centre,
                                normal,
                                radius: 0.5 * s.diameter_m,
                            };
                            let taps = surface_taps(p, sites, &disc, d, three);
                            Prepared::WallSurface {
                                taps: if taps.is_empty() {
                                    first_row_taps(p, &disc, d, three)
                                } else {
                                    taps
                                },
                            }
                        }
                        PressureEstimator::FluidKernel => Prepared::FluidKernel {
                            point: [0, 1, 2]
                                .map(|k| centre[k] + FLUID_POINT_OVER_SPACING * d * normal[k]),
                        },
                    }
                }
                Probe::Level(s) => Prepared::Level {
                    x: s.x_m,
                    y: if three { s.y_m } else { None },
                    estimator: s.estimator,
                },
                Probe::Front(s) => Prepared::Front {
                    direction: unit(flat(s.unit_direction())).unwrap_or([1.0, 0.0, 0.0]),
                    start: flat(s.start()),
                },
            })
            .collect();
        ProbeSet { probes, prepared }
    }

    /// The probes, in the order of the values [`ProbeSet::measure`] returns.
    pub fn probes(&self) -> &[Probe] {
        &self.probes
    }

    /// One line per wall-surface sensor that finds no wall particle under its disc (it reads 0 Pa): a
    /// face thinner than the lattice resolves, or a disc off every face of the model.
    pub fn warnings(&self) -> Vec<String> {
        self.probes
            .iter()
            .zip(&self.prepared)
            .filter(|(_, prep)| matches!(prep, Prepared::WallSurface { taps } if taps.is_empty()))
            .map(|(probe, _)| {
                format!(
                    "probe `{}`: no wall particle of the model lies under the sensor disc at {}; it will \
                     read 0 Pa",
                    probe.name(),
                    fmt_point(probe.position())
                )
            })
            .collect()
    }

    /// Measures every probe on the particle state `p` (the same particles as given to
    /// [`ProbeSet::new`], possibly reordered or with fluid particles removed) of geometry `g` (the
    /// scene's D and dimension; the set keeps no copy of them).
    pub fn measure(&mut self, p: &Particles, g: &Geometry) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.probes.len());
        self.measure_into(p, g, &mut out);
        out
    }

    /// As [`ProbeSet::measure`], into `out` (cleared first), so that a time loop allocates little.
    pub fn measure_into(&mut self, p: &Particles, g: &Geometry, out: &mut Vec<f64>) {
        self.refresh_indices(p);
        out.clear();
        let d = g.spacing;
        let mut on_floor = None;
        let mut enclosed = None;
        for prep in &self.prepared {
            let v = match prep {
                Prepared::WallSurface { taps } => {
                    taps.iter().map(|t| t.weight * p.pressure[t.index]).sum()
                }
                Prepared::FluidKernel { point } => fluid_kernel(p, *point, d),
                Prepared::Level { x, y, estimator } => {
                    let floor = on_floor.get_or_insert_with(|| floor_bodies(p, d));
                    let line = Line::of(p, floor, *x, *y, d, g.dim);
                    if *estimator == LevelEstimator::Depth && line.has_air_below_water() {
                        let air = enclosed
                            .get_or_insert_with(|| air::EnclosedAir::of(p, floor, d, g.dim));
                        line.depth(|z| air.holds([*x, y.unwrap_or(0.0), z]))
                    } else {
                        line.wetted_length()
                    }
                }
                Prepared::Front { direction, start } => {
                    front(p, *direction, d).map_or(0.0, |s| s - dot(*start, *direction))
                }
            };
            out.push(v);
        }
    }

    /// Makes the remembered indices point at the remembered ids again after a reorder.
    fn refresh_indices(&mut self, p: &Particles) {
        let valid = |id: u32, index: usize| index < p.len() && p.id[index] == id;
        let fresh = self.prepared.iter().all(|prep| match prep {
            Prepared::WallSurface { taps } => taps.iter().all(|t| valid(t.id, t.index)),
            _ => true,
        });
        if fresh {
            return;
        }
        let max_id = p.id.iter().copied().max().map_or(0, |m| m as usize + 1);
        let mut index_of = vec![usize::MAX; max_id];
        for (i, &id) in p.id.iter().enumerate() {
            index_of[id as usize] = i;
        }
        let find = |id: u32| index_of.get(id as usize).copied().unwrap_or(usize::MAX);
        for prep in &mut self.prepared {
            if let Prepared::WallSurface { taps } = prep {
                taps.retain_mut(|t| {
                    t.index = find(t.id);
                    t.index != usize::MAX
                });
            }
        }
    }
}

/// Measures one probe on `p` from scratch (for repeated measurements use [`ProbeSet`], which keeps the
/// wall particles a sensor reads).
pub fn measure(probe: &Probe, p: &Particles, g: &Geometry) -> f64 {
    ProbeSet::new(vec![probe.clone()], p, g).measure(p, g)[0]
}

/// The lattice cells of the fixed particles (walls, obstacles): cell floor(x / D) on each axis.
struct FixedSites(HashSet<[i64; 3]>);

fn cell(x: [f64; 3], d: f64) -> [i64; 3] {
    x.map(|c| (c / d).floor() as i64)
}

impl FixedSites {
    fn of(p: &Particles, d: f64) -> FixedSites {
        FixedSites(
            (0..p.len())
                .filter(|&i| matches!(p.kind[i], Kind::Wall | Kind::Obstacle))
                .map(|i| cell(p.pos[i], d))
                .collect(),
        )
    }
}

/// A sensor disc on a face.
struct Disc {
    centre: [f64; 3],
    normal: [f64; 3],
    radius: f64,
}

/// Points and weights (summing to 1) of a quadrature over the disc of radius `r`, in the coordinates
/// along the face (u, v): 16 midpoints on the segment [-r, r] in 2D (v = 0); 4 equal-area rings of 12
/// points in 3D.
fn disc_points(r: f64, three: bool) -> Vec<(f64, f64, f64)> {
    if !three {
        let n = 16;
        return (0..n)
            .map(|k| {
                (
                    r * (2.0 * (k as f64 + 0.5) / n as f64 - 1.0),
                    0.0,
                    1.0 / n as f64,
                )
            })
            .collect();
    }
    let (rings, per) = (4, 12);
    let mut out = Vec::with_capacity(rings * per);
    for m in 0..rings {
        let rho = r * ((m as f64 + 0.5) / rings as f64).sqrt();
        for j in 0..per {
            let a = std::f64::consts::TAU * (j as f64 + 0.5 * (m % 2) as f64) / per as f64;
            out.push((rho * a.cos(), rho * a.sin(), 1.0 / (rings * per) as f64));
        }
    }
    out
}

/// The axis a disc's face is normal to (its normal's largest component) and the axes along the face.
fn face_axes(n: [f64; 3], three: bool) -> (usize, Vec<usize>) {
    let axis = (0..3)
        .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(2);
    let axes: &[usize] = if three { &[0, 1, 2] } else { &[0, 2] };
    (axis, axes.iter().copied().filter(|&b| b != axis).collect())
}

/// The wall particles under a disc and their weights ([`PressureEstimator::WallSurface`]). The face's
/// cells are those of its first-layer particles (centres D/2 behind the face) whose lattice cell in
/// front is open; each such particle stands for its cell's patch of the face, except a particle at a
/// convex edge or corner (open on two sides or more), which stands for neither face, so its patch takes
/// the face's next particle (unless the face has no other). The disc's quadrature points that lie on
/// the face are read by bilinear interpolation between the particles' centres; a point whose
/// interpolation finds none of its corner particles takes the nearest particle of the face.
fn surface_taps(
    p: &Particles,
    sites: &FixedSites,
    disc: &Disc,
    d: f64,
    three: bool,
) -> Vec<WallTap> {
    let n = disc.normal;
    let (axis, along) = face_axes(n, three);
    let side = n[axis].signum() as i64;
    let axes: Vec<usize> = if three { vec![0, 1, 2] } else { vec![0, 2] };
    let layer = disc.centre[axis] - side as f64 * 0.5 * d;
    let key_of = |c: [i64; 3]| [0, 1].map(|k| along.get(k).map_or(0, |&b| c[b]));
    // The face's cells, and the particles that stand for them (edge particles apart).
    let mut on_face: HashSet<[i64; 2]> = HashSet::new();
    let (mut nodes, mut edges): (HashMap<[i64; 2], usize>, HashMap<[i64; 2], usize>) =
        (HashMap::new(), HashMap::new());
    for i in 0..p.len() {
        if !matches!(p.kind[i], Kind::Wall | Kind::Obstacle)
            || (p.pos[i][axis] - layer).abs() > 1e-3 * d
        {
            continue;
        }
        let c = cell(p.pos[i], d);
        let open = |a: usize, s: i64| {
            let mut q = c;
            q[a] += s;
            !sites.0.contains(&q)
        };
        if !open(axis, side) {
            continue;
        }
        on_face.insert(key_of(c));
        let sides_open = axes
            .iter()
            .map(|&a| open(a, -1) as usize + open(a, 1) as usize)
            .sum::<usize>();
        if sides_open > 1 {
            edges.insert(key_of(c), i);
        } else {
            nodes.insert(key_of(c), i);
        }
    }
    if nodes.is_empty() {
        nodes = edges;
    }
    let centre_of = |key: [i64; 2]| key.map(|k| (k as f64 + 0.5) * d);
    let mut weights: HashMap<usize, f64> = HashMap::new();
    for (u, v, w) in disc_points(disc.radius, three) {
        let offsets = [u, v];
        let x: Vec<f64> = along
            .iter()
            .enumerate()
            .map(|(k, &b)| disc.centre[b] + offsets[k])
            .collect();
        let own = [0, 1].map(|k| x.get(k).map_or(0, |c| (c / d).floor() as i64));
        if !on_face.contains(&own) {
            continue; // this part of the disc is off the face
        }
        // Bilinear weights of the (up to) four particle centres around the point.
        let mut corners: Vec<([i64; 2], f64)> = vec![([0, 0], 1.0)];
        for (k, c) in x.iter().enumerate() {
            let s = c / d - 0.5;
            let k0 = s.floor();
            let f = s - k0;
            corners = corners
                .into_iter()
                .flat_map(|(lo, wt)| {
                    let (mut a, mut b) = (lo, lo);
                    a[k] = k0 as i64;
                    b[k] = k0 as i64 + 1;
                    [(a, wt * (1.0 - f)), (b, wt * f)]
                })
                .collect();
        }
        let mut present: Vec<(usize, f64)> = corners
            .iter()
            .filter_map(|(key, wt)| nodes.get(key).map(|&i| (i, *wt)))
            .filter(|x| x.1 > 0.0)
            .collect();
        if present.is_empty() {
            let here = [
                x.first().copied().unwrap_or(0.0),
                x.get(1).copied().unwrap_or(0.0),
            ];
            let nearest = nodes.iter().min_by(|a, b| {
                let da = (0..2)
                    .map(|k| (centre_of(*a.0)[k] - here[k]).powi(2))
                    .sum::<f64>();
                let db = (0..2)
                    .map(|k| (centre_of(*b.0)[k] - here[k]).powi(2))
                    .sum::<f64>();
                da.total_cmp(&db).then(a.0.cmp(b.0))
            });
            present.extend(nearest.map(|(_, &i)| (i, 1.0)));
        }
        let total: f64 = present.iter().map(|x| x.1).sum();
        for (i, wt) in present {
            *weights.entry(i).or_insert(0.0) += w * wt / total;
        }
    }
    let total: f64 = weights.values().sum();
    let mut taps: Vec<WallTap> = weights
        .into_iter()
        .filter(|&(_, w)| w > 0.0)
        .map(|(i, w)| WallTap {
            id: p.id[i],
            index: i,
            weight: w / total,
        })
        .collect();
    taps.sort_by_key(|t| t.id);
    taps
}

/// The wall particles under a disc on a face whose particles lie off the cubic lattice's cells (a
/// close-packed wall, where [`surface_taps`] finds none): those of the first row, at a depth in
/// (0, 1.1 D] behind the disc's centre; each of the disc's quadrature points takes those within D of it
/// along the face, with hat weights 1 - distance / D.
fn first_row_taps(p: &Particles, disc: &Disc, d: f64, three: bool) -> Vec<WallTap> {
    let n = disc.normal;
    let (_, along) = face_axes(n, three);
    let row: Vec<(usize, [f64; 2])> = (0..p.len())
        .filter(|&i| matches!(p.kind[i], Kind::Wall | Kind::Obstacle))
        .filter_map(|i| {
            let r = [0, 1, 2].map(|k| p.pos[i][k] - disc.centre[k]);
            let depth = -dot(r, n);
            let offset = [0, 1].map(|k| along.get(k).map_or(0.0, |&b| r[b]));
            (depth > 0.0 && depth <= 1.1 * d).then_some((i, offset))
        })
        .collect();
    let mut weights: HashMap<usize, f64> = HashMap::new();
    for (u, v, w) in disc_points(disc.radius, three) {
        let hats: Vec<(usize, f64)> = row
            .iter()
            .filter_map(|&(i, o)| {
                let dist = ((o[0] - u).powi(2) + (o[1] - v).powi(2)).sqrt();
                (dist < d).then_some((i, 1.0 - dist / d))
            })
            .collect();
        let total: f64 = hats.iter().map(|h| h.1).sum();
        for (i, h) in hats {
            *weights.entry(i).or_insert(0.0) += w * h / total;
        }
    }
    let total: f64 = weights.values().sum();
    let mut taps: Vec<WallTap> = weights
        .into_iter()
        .map(|(i, w)| WallTap {
            id: p.id[i],
            index: i,
            weight: w / total,
        })
        .collect();
    taps.sort_by_key(|t| t.id);
    taps
}

/// The shape of the Wendland C2 kernel at q = r / h (support q < 2), without its normalisation.
fn wendland(q: f64) -> f64 {
    if q >= 2.0 {
        0.0
    } else {
        (1.0 - 0.5 * q).powi(4) * (2.0 * q + 1.0)
    }
}

/// The normalisation of [`wendland`] for h = D times the particle volume D^dim: sum_j of this times
/// wendland(r_j / D) is the kernel's fluid fraction.
fn wendland_volume_factor(dim: Dimension) -> f64 {
    match dim {
        Dimension::Two => 7.0 / (4.0 * std::f64::consts::PI),
        Dimension::Three => 21.0 / (16.0 * std::f64::consts::PI),
    }
}

/// The fluid-side estimate ([`PressureEstimator::FluidKernel`]) at `point`: Shepard interpolation of
/// the fluid pressure with the Wendland C2 kernel (h = D); 0 when no fluid is in its support.
fn fluid_kernel(p: &Particles, point: [f64; 3], d: f64) -> f64 {
    let reach2 = (KERNEL_SUPPORT_OVER_SPACING * d).powi(2);
    let (mut sw, mut swp) = (0.0, 0.0);
    for i in 0..p.len() {
        if !p.kind[i].is_fluid() {
            continue;
        }
        let r2 = dist2(p.pos[i], point);
        if r2 >= reach2 {
            continue;
        }
        let w = wendland(r2.sqrt() / d);
        sw += w;
        swp += w * p.pressure[i];
    }
    if sw > 0.0 {
        swp / sw
    } else {
        0.0
    }
}

/// For every particle, whether it is fluid of a body that touches the floor ([`LevelGauge`]).
fn floor_bodies(p: &Particles, d: f64) -> Vec<bool> {
    let fluid: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i].is_fluid()).collect();
    let pos: Vec<[f64; 3]> = fluid.iter().map(|&i| p.pos[i]).collect();
    let body = connected_bodies(&pos, CONNECTED_GAP_OVER_SPACING * d);
    let mut touches = vec![false; pos.len()];
    for (k, x) in pos.iter().enumerate() {
        if x[2] < FLOOR_CONTACT_OVER_SPACING * d {
            touches[body[k]] = true;
        }
    }
    let mut out = vec![false; p.len()];
    for (k, &i) in fluid.iter().enumerate() {
        out[i] = touches[body[k]];
    }
    out
}

/// The fluid fraction phi along a level gauge's vertical line through (x, y) ([`LevelGauge`]), from the
/// particles flagged in `on_floor`, sampled every [`GAUGE_STEP_OVER_SPACING`] D from 2 D below the floor.
struct Line {
    z0: f64,
    step: f64,
    phi: Vec<f64>,
}

impl Line {
    fn of(
        p: &Particles,
        on_floor: &[bool],
        x: f64,
        y: Option<f64>,
        d: f64,
        dim: Dimension,
    ) -> Line {
        let reach = KERNEL_SUPPORT_OVER_SPACING * d;
        let step = GAUGE_STEP_OVER_SPACING * d;
        let z0 = -reach;
        let column: Vec<(f64, f64)> = (0..p.len())
            .filter(|&i| on_floor[i])
            .filter_map(|i| {
                let q = p.pos[i];
                let lateral2 = match y {
                    Some(y) => (q[0] - x).powi(2) + (q[1] - y).powi(2),
                    None => (q[0] - x).powi(2),
                };
                (lateral2 < reach * reach).then_some((lateral2, q[2]))
            })
            .collect();
        if column.is_empty() {
            return Line {
                z0,
                step,
                phi: Vec::new(),
            };
        }
        let top = column.iter().map(|c| c.1).fold(f64::MIN, f64::max) + reach;
        let n = ((top - z0) / step).ceil().max(1.0) as usize;
        let mut phi = vec![0.0; n];
        let factor = wendland_volume_factor(dim);
        for &(l2, z) in &column {
            let half = (reach * reach - l2).max(0.0).sqrt();
            let lo = (((z - half - z0) / step).floor().max(0.0)) as usize;
            let hi = ((((z + half - z0) / step).ceil()) as usize).min(n);
            for (s, f) in phi.iter_mut().enumerate().take(hi).skip(lo) {
                let zs = z0 + (s as f64 + 0.5) * step;
                *f += factor * wendland(((zs - z).powi(2) + l2).sqrt() / d);
            }
        }
        for f in &mut phi {
            *f = f.min(1.0);
        }
        Line { z0, step, phi }
    }

    /// The integral of phi over z.
    fn wetted_length(&self) -> f64 {
        self.phi.iter().sum::<f64>() * self.step
    }

    /// Whether samples with phi < 1/2 lie between samples with phi >= 1/2: air with water below and
    /// above it (the kernel's strip at the floor, below the lowest water, is not such air).
    fn has_air_below_water(&self) -> bool {
        let water = |f: &f64| *f >= 0.5;
        match (
            self.phi.iter().position(water),
            self.phi.iter().rposition(water),
        ) {
            (Some(a), Some(b)) => self.phi[a..b].iter().any(|f| !water(f)),
            _ => false,
        }
    }

    /// The integral over z of phi, with 1 in the air `enclosed(z)` holds (where phi < 1/2) and across
    /// the kernel's smearing of its boundary: from each enclosed run outwards while phi rises.
    fn depth(&self, enclosed: impl Fn(f64) -> bool) -> f64 {
        let n = self.phi.len();
        let mut full: Vec<bool> = (0..n)
            .map(|s| self.phi[s] < 0.5 && enclosed(self.z0 + (s as f64 + 0.5) * self.step))
            .collect();
        let core = full.clone();
        for s in 0..n {
            if !core[s] {
                continue;
            }
            let mut k = s;
            while k > 0 && !core[k - 1] && self.phi[k - 1] >= self.phi[k] {
                k -= 1;
                full[k] = true;
            }
            let mut k = s;
            while k + 1 < n && !core[k + 1] && self.phi[k + 1] >= self.phi[k] {
                k += 1;
                full[k] = true;
            }
        }
        let sum: f64 = (0..n)
            .map(|s| if full[s] { 1.0 } else { self.phi[s] })
            .sum();
        sum * self.step
    }
}

/// The front tracker ([`FrontTracker`]): the face of the largest connected body near the floor, as a
/// coordinate along `e`; `None` when no fluid of that body is near the floor. Connectivity is followed
/// in the slab z < band + 2 gap (band [`FRONT_BAND_OVER_SPACING`] D, gap [`CONNECTED_GAP_OVER_SPACING`]
/// D): enough for a tongue lifting off the floor between particles, and it keeps the cost to the lower
/// layers of the water.
fn front(p: &Particles, e: [f64; 3], d: f64) -> Option<f64> {
    let band = FRONT_BAND_OVER_SPACING * d;
    let gap = CONNECTED_GAP_OVER_SPACING * d;
    let slab: Vec<[f64; 3]> = (0..p.len())
        .filter(|&i| p.kind[i].is_fluid() && p.pos[i][2] < band + 2.0 * gap)
        .map(|i| p.pos[i])
        .collect();
    let body = connected_bodies(&slab, gap);
    let mut size = vec![0usize; slab.len()];
    for &b in &body {
        size[b] += 1;
    }
    // The largest body; on a tie the one reaching farther along e.
    let mut reach = vec![f64::MIN; slab.len()];
    for (k, &b) in body.iter().enumerate() {
        reach[b] = reach[b].max(dot(slab[k], e));
    }
    let main = (0..slab.len())
        .filter(|&b| size[b] > 0)
        .max_by(|&a, &b| size[a].cmp(&size[b]).then(reach[a].total_cmp(&reach[b])))?;
    (0..slab.len())
        .filter(|&k| body[k] == main && slab[k][2] < band)
        .map(|k| dot(slab[k], e))
        .max_by(f64::total_cmp)
        .map(|s| s + 0.5 * d)
}

/// Labels the connected bodies of `pos`: two points closer than `gap` belong to the same body. Returns,
/// per point, the index of its body's representative point. The points are counted into a dense grid of
/// cells of size `gap` over their bounding box, so the cost is O(n).
fn connected_bodies(pos: &[[f64; 3]], gap: f64) -> Vec<usize> {
    fn root(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    if pos.is_empty() {
        return Vec::new();
    }
    let mut lo = pos[0];
    let mut hi = pos[0];
    for x in pos {
        for k in 0..3 {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / gap) as usize + 1);
    let cell = |x: &[f64; 3]| [0, 1, 2].map(|k| (((x[k] - lo[k]) / gap) as usize).min(dims[k] - 1));
    let linear = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
    // Counting sort of the points by cell.
    let mut start = vec![0usize; dims[0] * dims[1] * dims[2] + 1];
    for x in pos {
        start[linear(cell(x)) + 1] += 1;
    }
    for c in 1..start.len() {
        start[c] += start[c - 1];
    }
    let mut fill = start.clone();
    let mut order = vec![0usize; pos.len()];
    for (k, x) in pos.iter().enumerate() {
        let c = linear(cell(x));
        order[fill[c]] = k;
        fill[c] += 1;
    }
    let mut parent: Vec<usize> = (0..pos.len()).collect();
    for (k, x) in pos.iter().enumerate() {
        let c = cell(x);
        let range = |v: usize, n: usize| v.saturating_sub(1)..=(v + 1).min(n - 1);
        for cz in range(c[2], dims[2]) {
            for cy in range(c[1], dims[1]) {
                for cx in range(c[0], dims[0]) {
                    let l = linear([cx, cy, cz]);
                    for &j in &order[start[l]..start[l + 1]] {
                        if j < k && dist2(pos[j], *x) <= gap * gap {
                            let (a, b) = (root(&mut parent, j), root(&mut parent, k));
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                }
            }
        }
    }
    (0..pos.len()).map(|k| root(&mut parent, k)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::Case;
    use crate::engine::model::AngleFunction;
    use crate::engine::scene::Scene;

    const RHO: f64 = 1000.0;
    const G: f64 = 9.81;

    /// A tank of `n` lattice cells (x, y, z; y ignored in 2D) with 3 wall layers, water up to `h_cells`
    /// cells, hydrostatic pressure p = rho g (h - z) on every particle (walls too, as a solved field).
    fn hydrostatic(dim: Dimension, d: f64, n: [i64; 3], h_cells: i64) -> (Particles, Geometry) {
        let three = dim == Dimension::Three;
        let layers = 3;
        let h = h_cells as f64 * d;
        let mut p = Particles::default();
        let ys: Vec<i64> = if three {
            (-layers..n[1] + layers).collect()
        } else {
            vec![0]
        };
        for i in -layers..n[0] + layers {
            for &j in &ys {
                for k in -layers..n[2] {
                    let x = [
                        (i as f64 + 0.5) * d,
                        if three { (j as f64 + 0.5) * d } else { 0.0 },
                        (k as f64 + 0.5) * d,
                    ];
                    let inner = i >= 0 && i < n[0] && k >= 0 && (!three || (j >= 0 && j < n[1]));
                    if !inner {
                        p.push(x, Kind::Wall);
                    } else if k < h_cells {
                        p.push(x, Kind::Fluid);
                    } else {
                        continue;
                    }
                    let last = p.len() - 1;
                    p.pressure[last] = RHO * G * (h - x[2]);
                }
            }
        }
        (p, Geometry::new(dim, d, 3.1, AngleFunction::Arcsin))
    }

    /// `field` on every wall and obstacle particle, and a pressure no estimator may read on the fluid.
    fn set_wall_field(p: &mut Particles, field: impl Fn([f64; 3]) -> f64) {
        for i in 0..p.len() {
            p.pressure[i] = if p.kind[i].is_fluid() {
                -1e9
            } else {
                field(p.pos[i])
            };
        }
    }

    fn sensor(name: &str, centre: [f64; 3], normal: [f64; 3], est: PressureEstimator) -> Probe {
        Probe::Pressure(PressureSensor {
            name: name.into(),
            centre_m: centre,
            normal,
            diameter_m: 0.008,
            estimator: est,
        })
    }

    fn gauge(x: f64, y: Option<f64>) -> Probe {
        gauge_reading(x, y, LevelEstimator::default())
    }

    fn gauge_reading(x: f64, y: Option<f64>, estimator: LevelEstimator) -> Probe {
        Probe::Level(LevelGauge {
            name: "H".into(),
            x_m: x,
            y_m: y,
            estimator,
        })
    }

    /// `p` without the fluid particles at positions where `gone` holds.
    fn without_fluid(p: &Particles, gone: impl Fn([f64; 3]) -> bool) -> Particles {
        let keep: Vec<bool> = (0..p.len())
            .map(|i| !(p.kind[i].is_fluid() && gone(p.pos[i])))
            .collect();
        let mut out = p.clone();
        out.retain(&keep);
        out
    }

    #[test]
    fn side_wall_sensors_read_hydrostatic_pressure_in_2d_and_3d() {
        let d = 0.02;
        for dim in [Dimension::Two, Dimension::Three] {
            let (p, g) = hydrostatic(dim, d, [10, 6, 12], 10);
            let h = 10.0 * d;
            let y = if dim == Dimension::Three {
                3.0 * d
            } else {
                0.0
            };
            for (x, nx) in [(0.0, 1.0), (10.0 * d, -1.0)] {
                // The wall surface, interpolated between the layer's centres: exact for a linear field,
                // on a row, between rows and near the floor.
                for zc in [4.5 * d, 5.0 * d, 0.7 * d, 8.25 * d] {
                    let s = sensor(
                        "P",
                        [x, y, zc],
                        [nx, 0.0, 0.0],
                        PressureEstimator::WallSurface,
                    );
                    let v = measure(&s, &p, &g);
                    let want = RHO * G * (h - zc);
                    assert!(
                        (v - want).abs() < 1e-6,
                        "{dim:?} wall z = {zc}: {v} vs {want}"
                    );
                }
                // The fluid 1.5 D in front, where the kernel's support is whole: exact too.
                for zc in [4.5 * d, 5.0 * d] {
                    let s = sensor(
                        "P",
                        [x, y, zc],
                        [nx, 0.0, 0.0],
                        PressureEstimator::FluidKernel,
                    );
                    let v = measure(&s, &p, &g);
                    let want = RHO * G * (h - zc);
                    assert!(
                        (v - want).abs() < 1e-6,
                        "{dim:?} fluid z = {zc}: {v} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn wall_sensors_read_close_packed_walls_from_their_first_row() {
        let d = 0.02;
        let case = Case::parse(
            "name = \"cp\"\ndimension = 2\n[particles]\nspacing_m = 0.02\nlattice = \"close_packed\"\n\
             [tank]\nlength_m = 0.4\nheight_m = 0.3\n[[water]]\nx_m = [0.0, 0.4]\nz_m = [0.0, 0.2]\n\
             [[probe]]\nkind = \"pressure\"\nname = \"side\"\ncentre_m = [0.4, 0.0, 0.05]\n\
             normal = [-1.0, 0.0, 0.0]\ndiameter_m = 0.01\n\
             [[probe]]\nkind = \"pressure\"\nname = \"floor\"\ncentre_m = [0.2, 0.0, 0.0]\n\
             normal = [0.0, 0.0, 1.0]\ndiameter_m = 0.01\n",
            "cp.toml",
        )
        .unwrap();
        let (snapped, _) = case.probes_snapped();
        let scene = Scene::build(&case.layout());
        // Each sensor sits on its face as the close-packed lattice snaps it (0.4 m -> 19 rows of
        // 1.0746 D), not as the cubic one would (20 D).
        assert!(
            (scene.snapped[0] - 0.40834).abs() < 1e-4,
            "{:?}",
            scene.snapped
        );
        assert_eq!(snapped[0].position()[0], scene.snapped[0]);
        assert_eq!(snapped[1].position()[2], 0.0);
        let mut p = scene.particles;
        // A linear field on the walls (the fluid's pressures must not be read).
        let field = |x: [f64; 3]| 1000.0 + 3000.0 * x[0] - 5000.0 * x[2];
        set_wall_field(&mut p, field);
        let g = Geometry::new(Dimension::Two, d, 3.1, AngleFunction::Arcsin);
        let mut set = ProbeSet::new(snapped.clone(), &p, &g);
        assert!(set.warnings().is_empty(), "{:?}", set.warnings());
        let v = set.measure(&p, &g);
        for (probe, v) in snapped.iter().zip(v) {
            let (c, n) = (probe.position(), probe.normal());
            // The field at the disc's centre, between the face and the first row (depth 0-1.1 D):
            // within the field's change over 1.1 D along the normal and D/2 along the face.
            let want = field(c);
            let slack = 1.1 * d * (3000.0 * n[0].abs() + 5000.0 * n[2].abs())
                + 0.5 * d * (3000.0 * n[2].abs() + 5000.0 * n[0].abs());
            assert!(
                (v - want).abs() <= slack,
                "{}: {v} Pa vs {want} Pa (slack {slack})",
                probe.name()
            );
        }
    }

    #[test]
    fn floor_sensor_estimators_read_where_they_are_documented() {
        let d = 0.02;
        let (p, g) = hydrostatic(Dimension::Three, d, [8, 8, 10], 8);
        let h = 8.0 * d;
        let c = [4.5 * d, 4.5 * d, 0.0];
        let up = [0.0, 0.0, 1.0];
        let wall = measure(&sensor("P", c, up, PressureEstimator::WallSurface), &p, &g);
        let fluid = measure(&sensor("P", c, up, PressureEstimator::FluidKernel), &p, &g);
        // Wall: the first layer's centres, D/2 below the face; fluid: the point 1.5 D above it.
        assert!((wall - RHO * G * (h + 0.5 * d)).abs() < 1e-6, "wall {wall}");
        assert!(
            (fluid - RHO * G * (h - 1.5 * d)).abs() < 1e-6,
            "fluid {fluid}"
        );
    }

    #[test]
    fn sensors_a_fraction_of_a_spacing_apart_read_different_pressures() {
        let d = 0.02;
        let (p, g) = hydrostatic(Dimension::Two, d, [10, 1, 12], 10);
        let read = |zc: f64| {
            let s = sensor(
                "P",
                [10.0 * d, 0.0, zc],
                [-1.0, 0.0, 0.0],
                PressureEstimator::WallSurface,
            );
            measure(&s, &p, &g)
        };
        let v: Vec<f64> = [4.5, 4.8, 5.1].iter().map(|k| read(k * d)).collect();
        assert!(v[0] > v[1] && v[1] > v[2], "{v:?}");
        assert!((v[0] - v[1] - RHO * G * 0.3 * d).abs() < 1e-6);
    }

    #[test]
    fn a_sensor_at_the_tank_corner_reads_no_particle_of_the_other_face() {
        let d = 0.02;
        let (mut p, g) = hydrostatic(Dimension::Two, d, [10, 1, 12], 10);
        // The wall particles diagonally behind the corner (under the floor, behind the far wall) get a
        // pressure no face particle has.
        let l = 10.0 * d;
        for i in 0..p.len() {
            let x = p.pos[i];
            if x[0] > l && x[2] < 0.0 {
                p.pressure[i] = 1e9;
            }
        }
        let wall = sensor(
            "W",
            [l, 0.0, 0.2 * d],
            [-1.0, 0.0, 0.0],
            PressureEstimator::WallSurface,
        );
        let floor = sensor(
            "F",
            [l - 0.2 * d, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            PressureEstimator::WallSurface,
        );
        let h = 10.0 * d;
        // Both read their own face's last particle, held to the face's edge.
        let v = measure(&wall, &p, &g);
        assert!((v - RHO * G * (h - 0.5 * d)).abs() < 1e-6, "wall {v}");
        let v = measure(&floor, &p, &g);
        assert!((v - RHO * G * (h + 0.5 * d)).abs() < 1e-6, "floor {v}");
    }

    /// A 2D tank with a box obstacle on the floor, built by the scene builder from a case.
    fn obstacle_case(d: f64, probes: &str) -> Result<Case, String> {
        let text = format!(
            "name = \"box\"\ndimension = 2\n[particles]\nspacing_m = {d}\n[tank]\nlength_m = 1.6\n\
             height_m = 0.6\n[[water]]\nx_m = [0.0, 0.4]\nz_m = [0.0, 0.3]\n[[obstacle]]\n\
             x_m = [0.6635, 0.8245]\nz_m = [0.0, 0.161]\n{probes}"
        );
        Case::parse(&text, "box.toml").map_err(|e| e.to_string())
    }

    fn pressure_probe(name: &str, c: [f64; 3], n: [f64; 3], est: &str) -> String {
        format!(
            "[[probe]]\nkind = \"pressure\"\nname = \"{name}\"\ncentre_m = {c:?}\nnormal = {n:?}\n\
             diameter_m = 0.01\nestimator = \"{est}\"\n"
        )
    }

    #[test]
    fn a_sensor_on_an_obstacle_face_given_off_the_lattice_moves_onto_the_face_with_a_warning() {
        let d = 0.05;
        // On the box's right face (x = 0.8245 m as given, 0.80 m on the lattice), 61 mm above the floor.
        let probes = pressure_probe("P2", [0.8245, 0.0, 0.061], [1.0, 0.0, 0.0], "wall_surface");
        let case = obstacle_case(d, &probes).unwrap();
        let (snapped, warnings) = case.probes_snapped();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].contains("P2")
                && warnings[0].contains("24.5 mm")
                && warnings[0].contains("obstacle #0"),
            "{}",
            warnings[0]
        );
        let Probe::Pressure(s) = &snapped[0] else {
            panic!("not a sensor")
        };
        assert!((s.centre_m[0] - 0.80).abs() < 1e-12, "{:?}", s.centre_m);
        // Along the face, the height maps from the box as given (0.161 m) onto its 0.15 m on the lattice.
        assert!((s.centre_m[2] - 0.061 * 0.15 / 0.161).abs() < 1e-12);
        // It reads the face's particles: p = 1000 z on the obstacle, interpolated between their centres.
        let scene = Scene::build(&case.layout());
        let mut p = scene.particles.clone();
        for i in 0..p.len() {
            p.pressure[i] = if p.kind[i] == Kind::Obstacle {
                1000.0 * p.pos[i][2]
            } else {
                -1.0
            };
        }
        let g = Geometry::new(Dimension::Two, d, 3.1, AngleFunction::Arcsin);
        let v = measure(&snapped[0], &p, &g);
        assert!((v - 1000.0 * s.centre_m[2]).abs() < 1e-9, "{v}");
    }

    #[test]
    fn a_sensor_on_every_face_of_tank_lid_and_obstacle_is_snapped_and_reads_its_own_wall() {
        // A closed 3D tank with a box on the floor whose extents are off the lattice (D = 50 mm: x 0.3 to
        // 0.455 m snaps to 0.3 to 0.45, y 0.1 to 0.213 to 0.1 to 0.2, z to 0.161 to 0.15).
        let d = 0.05;
        let head =
            "name = \"b3\"\ndimension = 3\n[particles]\nspacing_m = 0.05\n[tank]\nlength_m = 1.0\n\
                    depth_m = 0.5\nheight_m = 0.6\nclosed = true\n[[water]]\nx_m = [0.6, 1.0]\n\
                    z_m = [0.0, 0.2]\n[[obstacle]]\nx_m = [0.3, 0.455]\ny_m = [0.1, 0.213]\n\
                    z_m = [0.0, 0.161]\n";
        let walls = Case::parse(head, "b3.toml").unwrap().walls();
        // The tank's 6 faces and the box's 5 (its bottom lies on the floor).
        assert_eq!(walls.given.len(), 11);
        let mut probes = String::new();
        for (k, f) in walls.given.iter().enumerate() {
            let mut c = [0, 1, 2].map(|b| 0.5 * (f.lo[b] + f.hi[b]));
            c[f.axis] = f.coord;
            let mut n = [0.0; 3];
            n[f.axis] = f.side;
            probes += &format!(
                "[[probe]]\nkind = \"pressure\"\nname = \"S{k}\"\ncentre_m = {c:?}\nnormal = {n:?}\n\
                 diameter_m = 0.01\n"
            );
        }
        let case = Case::parse(&format!("{head}{probes}"), "b3.toml").unwrap();
        let (snapped, warnings) = case.probes_snapped();
        // Only the box's faces are off the lattice: each of its 5 sensors moved and said so.
        assert_eq!(warnings.len(), 5, "{warnings:?}");
        assert!(
            warnings.iter().all(|w| w.contains("obstacle #0")),
            "{warnings:?}"
        );
        let field = |x: [f64; 3]| 1000.0 * x[0] + 2000.0 * x[1] + 3000.0 * x[2];
        let mut p = Scene::build(&case.layout()).particles;
        set_wall_field(&mut p, field);
        let g = Geometry::new(Dimension::Three, d, 3.1, AngleFunction::Arcsin);
        let mut set = ProbeSet::new(snapped.clone(), &p, &g);
        assert!(set.warnings().is_empty(), "{:?}", set.warnings());
        let v = set.measure(&p, &g);
        for (k, f) in walls.snapped.iter().enumerate() {
            let Probe::Pressure(s) = &snapped[k] else {
                panic!("not a sensor")
            };
            // On the snapped face, at the centre of its snapped extent.
            assert!(
                (s.centre_m[f.axis] - f.coord).abs() < 1e-12,
                "{}: {:?}",
                f.label,
                s.centre_m
            );
            for b in (0..3).filter(|&b| b != f.axis) {
                let mid = 0.5 * (f.lo[b] + f.hi[b]);
                assert!(
                    (s.centre_m[b] - mid).abs() < 1e-12,
                    "{}: {:?}",
                    f.label,
                    s.centre_m
                );
            }
            // The linear field at the first wall layer's centres, D/2 behind the face: the sensor read
            // its own face's particles, no fluid and no other face.
            let mut behind = s.centre_m;
            behind[f.axis] -= f.side * 0.5 * d;
            // Exact on the tank's faces; on the box's faces 3 particles wide the middle row's values are
            // held where the interpolation would use an edge particle (docs/method.md §5), which moves
            // the reading by less than the field's change over half the disc's radius (7.5 Pa; a
            // particle of another face or of the fluid would move it by 150 Pa or 1e9 Pa).
            let tol = if f.label.contains("obstacle") {
                3000.0 * 0.25 * 0.01
            } else {
                1e-6
            };
            assert!(
                (v[k] - field(behind)).abs() < tol,
                "{}: {} vs {}",
                f.label,
                v[k],
                field(behind)
            );
        }
    }

    #[test]
    fn sensors_at_an_obstacle_edge_read_their_own_faces() {
        let d = 0.05;
        // On the box's top 21 mm behind its right edge, and on its right face 20 mm below the top.
        let top = pressure_probe(
            "top",
            [0.8245 - 0.021, 0.0, 0.161],
            [0.0, 0.0, 1.0],
            "wall_surface",
        );
        let side = pressure_probe(
            "side",
            [0.8245, 0.0, 0.141],
            [1.0, 0.0, 0.0],
            "wall_surface",
        );
        let case = obstacle_case(d, &format!("{top}{side}")).unwrap();
        let (snapped, _) = case.probes_snapped();
        let scene = Scene::build(&case.layout());
        let mut p = scene.particles.clone();
        // The corner particle (centre 25 mm inside both faces) gets a pressure of its own.
        for i in 0..p.len() {
            let x = p.pos[i];
            p.pressure[i] = if p.kind[i] != Kind::Obstacle {
                0.0
            } else if (x[0] - 0.775).abs() < 1e-9 && (x[2] - 0.125).abs() < 1e-9 {
                1e9
            } else {
                1000.0 * x[0] + 3000.0 * x[2]
            };
        }
        let g = Geometry::new(Dimension::Two, d, 3.1, AngleFunction::Arcsin);
        let mut set = ProbeSet::new(snapped, &p, &g);
        let v = set.measure(&p, &g);
        // Each reads its face's next particle inwards: the top (0.725, 0.125), the side (0.775, 0.075).
        assert!(
            (v[0] - (1000.0 * 0.725 + 3000.0 * 0.125)).abs() < 1e-6,
            "top {}",
            v[0]
        );
        assert!(
            (v[1] - (1000.0 * 0.775 + 3000.0 * 0.075)).abs() < 1e-6,
            "side {}",
            v[1]
        );
        assert!(set.warnings().is_empty());
    }

    #[test]
    fn four_sensors_on_a_face_three_particles_tall_do_not_read_alike() {
        let d = 0.05;
        let probes: String = [0.021, 0.061, 0.101, 0.141]
            .iter()
            .enumerate()
            .map(|(k, z)| {
                pressure_probe(
                    &format!("P{k}"),
                    [0.8245, 0.0, *z],
                    [1.0, 0.0, 0.0],
                    "wall_surface",
                )
            })
            .collect();
        let case = obstacle_case(d, &probes).unwrap();
        let (snapped, _) = case.probes_snapped();
        let mut p = Scene::build(&case.layout()).particles;
        for i in 0..p.len() {
            p.pressure[i] = RHO * G * (0.3 - p.pos[i][2]);
        }
        let g = Geometry::new(Dimension::Two, d, 3.1, AngleFunction::Arcsin);
        let v = ProbeSet::new(snapped, &p, &g).measure(&p, &g);
        // The face has two particles of its own (the top one is the box's corner, which stands for
        // neither face): the lower three sensors differ, the top two read the upper particle.
        assert!(v[0] > v[1] && v[1] > v[2], "{v:?}");
        assert!((v[2] - v[3]).abs() < 1e-9, "{v:?}");
        assert!((v[3] - RHO * G * (0.3 - 0.075)).abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn a_sensor_on_no_wall_or_facing_into_it_is_refused_by_name() {
        let d = 0.05;
        let check = |probe: String, needles: &[&str]| {
            let e = obstacle_case(d, &probe).expect_err("accepted");
            for n in needles {
                assert!(e.contains(n), "`{e}` lacks `{n}`");
            }
        };
        // In mid-air.
        check(
            pressure_probe("air", [1.0, 0.0, 0.3], [-1.0, 0.0, 0.0], "wall_surface"),
            &["air", "centre_m", "lies on no face"],
        );
        // On the far wall with its normal into the wall.
        check(
            pressure_probe("back", [1.6, 0.0, 0.05], [1.0, 0.0, 0.0], "fluid_kernel"),
            &["back", "normal", "points into the wall", "[-1.0, 0.0, 0.0]"],
        );
        // On the floor under the obstacle.
        check(
            pressure_probe("under", [0.75, 0.0, 0.0], [0.0, 0.0, 1.0], "wall_surface"),
            &["under", "covered by obstacle #0"],
        );
        // A normal that is not perpendicular to the face.
        check(
            pressure_probe("skew", [1.6, 0.0, 0.05], [-1.0, 0.0, 1.0], "wall_surface"),
            &["skew", "not perpendicular"],
        );
        // On the box's top, as given and as snapped, both accepted.
        for z in [0.161, 0.15] {
            let ok = pressure_probe("top", [0.7, 0.0, z], [0.0, 0.0, 1.0], "wall_surface");
            obstacle_case(d, &ok).unwrap();
        }
    }

    #[test]
    fn gauges_and_fronts_are_refused_where_they_cannot_measure() {
        let d = 0.05;
        let e = obstacle_case(
            d,
            "[[probe]]\nkind = \"front\"\nname = \"F\"\nstart_m = [1.7, 0.0, 0.0]\ndirection = [-1.0, 0.0, 0.0]\n",
        )
        .expect_err("a start outside the tank accepted");
        assert!(
            e.contains("`F`") && e.contains("start_m") && e.contains("x must lie"),
            "{e}"
        );
        let e = obstacle_case(
            d,
            "[[probe]]\nkind = \"front\"\nname = \"F\"\ndirection = [1.0, 0.0, 1.0]\n",
        )
        .expect_err("a front up the wall accepted");
        assert!(e.contains("horizontal"), "{e}");
        let three =
            "name = \"t\"\ndimension = 3\n[particles]\nspacing_m = 0.05\n[tank]\nlength_m = 1.0\n\
                     height_m = 0.5\ndepth_m = 0.3\n[[water]]\nx_m = [0.0, 0.4]\nz_m = [0.0, 0.3]\n\
                     [[probe]]\nkind = \"level\"\nname = \"H9\"\nx_m = 0.5\n";
        let e = Case::parse(three, "t.toml")
            .expect_err("a 3D gauge without y_m accepted")
            .to_string();
        assert!(
            e.contains("H9") && e.contains("y_m") && e.contains("give y_m"),
            "{e}"
        );
        Case::parse(&format!("{three}y_m = 0.15\n"), "t.toml").unwrap();
    }

    #[test]
    fn level_gauge_of_a_flat_layer_is_its_height() {
        let d = 0.02;
        for dim in [Dimension::Two, Dimension::Three] {
            let y = (dim == Dimension::Three).then_some(2.4 * d);
            for cells in [3, 7] {
                let (mut p, g) = hydrostatic(dim, d, [10, 5, 12], cells);
                let h = cells as f64 * d;
                // A droplet far above the surface is not part of the water.
                p.push([3.1 * d, 2.5 * d, h + 5.0 * d], Kind::Fluid);
                let v = measure(&gauge(3.3 * d, y), &p, &g);
                assert!((v - h).abs() <= 0.1 * d, "{dim:?} level {v} vs {h}");
            }
            let (p, g) = hydrostatic(dim, d, [10, 5, 12], 0);
            assert_eq!(measure(&gauge(0.05, y), &p, &g), 0.0);
        }
    }

    #[test]
    fn spray_over_a_dry_floor_reads_no_water() {
        let d = 0.01;
        // Water against the left wall; over the dry floor at x = 1.3 m, four spray particles at
        // 0.35-0.72 m, one of them right over the gauge.
        let (mut p, g) = hydrostatic(Dimension::Two, d, [160, 1, 80], 0);
        for i in 0..40 {
            for k in 0..30 {
                p.push(
                    [(i as f64 + 0.5) * d, 0.0, (k as f64 + 0.5) * d],
                    Kind::Fluid,
                );
            }
        }
        for (x, z) in [(1.3, 0.35), (1.305, 0.5), (1.29, 0.6), (1.31, 0.72)] {
            p.push([x, 0.0, z], Kind::Fluid);
        }
        assert_eq!(measure(&gauge(1.3, None), &p, &g), 0.0);
        // The same spray over a wet floor (a layer 5 D deep reaching the gauge) adds nothing.
        for i in 40..140 {
            for k in 0..5 {
                p.push(
                    [(i as f64 + 0.5) * d, 0.0, (k as f64 + 0.5) * d],
                    Kind::Fluid,
                );
            }
        }
        let v = measure(&gauge(1.3, None), &p, &g);
        assert!((v - 5.0 * d).abs() <= 0.1 * d, "{v}");
    }

    #[test]
    fn an_overturning_bore_reads_its_depth_with_the_enclosed_air_and_its_wetted_length_without() {
        let d = 0.01;
        // A layer 3 D deep, an air cavity 4 D high under an overhang 3 D thick that joins the layer
        // through a wall of water 3 D wide on the right (the bore's back): the jet has landed.
        let (mut p, g) = hydrostatic(Dimension::Two, d, [60, 1, 30], 0);
        for i in 0..50 {
            for k in 0..10 {
                let x = (i as f64 + 0.5) * d;
                let in_cavity = (3..7).contains(&k) && (3..47).contains(&i);
                if !in_cavity {
                    p.push([x, 0.0, (k as f64 + 0.5) * d], Kind::Fluid);
                }
            }
        }
        let read = |p: &Particles, e| measure(&gauge_reading(0.2, None, e), p, &g);
        // The depth counts the cavity: 10 D of water and air; the wire gauge's wetted length 3 + 3 D.
        let v = read(&p, LevelEstimator::Depth);
        assert!((v - 10.0 * d).abs() <= 0.2 * d, "depth {v}");
        let v = read(&p, LevelEstimator::Wetted);
        assert!((v - 6.0 * d).abs() <= 0.2 * d, "wetted {v}");
        // The back removed below the overhang: the cavity opens to the air on the right (a jet still in
        // flight, held by the run-up on the left wall), and the depth reads the water alone.
        let open = without_fluid(&p, |x| x[0] > 0.47 && (0.03..0.07).contains(&x[2]));
        let v = read(&open, LevelEstimator::Depth);
        assert!((v - 6.0 * d).abs() <= 0.2 * d, "open cavity, depth {v}");
        // The overhang detached from the floor water (its back and the run-up removed) is spray.
        let p = without_fluid(&p, |x| (x[0] > 0.47 || x[0] < 0.03) && x[2] > 0.03);
        for e in [LevelEstimator::Depth, LevelEstimator::Wetted] {
            let v = read(&p, e);
            assert!((v - 3.0 * d).abs() <= 0.2 * d, "{e:?}: {v}");
        }
    }

    #[test]
    fn a_3d_gauge_counts_a_cavity_closed_across_the_tank_and_not_one_open_at_the_side() {
        let d = 0.02;
        // The 2D bore of the test above, 4 cells across a tank 4 cells wide, the cavity under the gauge
        // closed by the side walls; then the same with the back removed (open on the right).
        let (mut p, g) = hydrostatic(Dimension::Three, d, [30, 4, 14], 0);
        for i in 0..25 {
            for j in 0..4 {
                for k in 0..10 {
                    let in_cavity = (3..7).contains(&k) && (3..22).contains(&i);
                    if !in_cavity {
                        let x = [
                            (i as f64 + 0.5) * d,
                            (j as f64 + 0.5) * d,
                            (k as f64 + 0.5) * d,
                        ];
                        p.push(x, Kind::Fluid);
                    }
                }
            }
        }
        let probe = |e| gauge_reading(0.2, Some(2.0 * d), e);
        let depth = measure(&probe(LevelEstimator::Depth), &p, &g);
        let wetted = measure(&probe(LevelEstimator::Wetted), &p, &g);
        assert!((depth - 10.0 * d).abs() <= 0.3 * d, "depth {depth}");
        assert!((wetted - 6.0 * d).abs() <= 0.3 * d, "wetted {wetted}");
        let p = without_fluid(&p, |x| {
            x[0] > 22.0 * d && (3.0 * d..7.0 * d).contains(&x[2])
        });
        let open = measure(&probe(LevelEstimator::Depth), &p, &g);
        assert!(
            (open - wetted).abs() <= 0.05 * d,
            "open cavity: depth {open}, wetted {wetted}"
        );
    }

    /// A block of fluid `nx` cells long and 4 high, starting at x = `x0`.
    fn block(dim: Dimension, d: f64, x0: f64, nx: i64) -> (Particles, Geometry) {
        let mut p = Particles::default();
        let ny = if dim == Dimension::Three { 3 } else { 1 };
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..4 {
                    let y = if ny > 1 { (j as f64 + 0.5) * d } else { 0.0 };
                    p.push(
                        [x0 + (i as f64 + 0.5) * d, y, (k as f64 + 0.5) * d],
                        Kind::Fluid,
                    );
                }
            }
        }
        (p, Geometry::new(dim, d, 3.1, AngleFunction::Arcsin))
    }

    fn tracker(start: Option<[f64; 3]>, direction: Option<[f64; 3]>) -> Probe {
        Probe::Front(FrontTracker {
            name: "F".into(),
            start_m: start,
            direction,
            origin_m: None,
        })
    }

    #[test]
    fn front_of_a_block_is_its_leading_face() {
        let d = 0.025;
        for dim in [Dimension::Two, Dimension::Three] {
            let (mut p, g) = block(dim, d, 0.0, 12);
            let edge = 12.0 * d;
            let v = measure(&tracker(None, None), &p, &g);
            assert!((v - edge).abs() < 1e-12, "{dim:?}: front {v} vs {edge}");
            let v = measure(&tracker(Some([0.1, 0.0, 0.0]), None), &p, &g);
            assert!((v - (edge - 0.1)).abs() < 1e-12, "start: {v}");
            // A droplet 5 D ahead on the floor and a jet high above are ignored.
            p.push([edge + 5.0 * d, 0.0, 0.5 * d], Kind::Fluid);
            p.push([edge + 1.0 * d, 0.0, 6.0 * d], Kind::Fluid);
            let v = measure(&tracker(None, None), &p, &g);
            assert!(
                (v - edge).abs() < 1e-12,
                "{dim:?}: with droplets {v} vs {edge}"
            );
            // A tongue running ahead, lifted above the band (z = 4 D) but connected to the body and
            // touching down again at 6 D ahead, carries the front to its tip.
            let mut q = p.clone();
            let y = q.pos[0][1];
            for k in 0..7 {
                q.push([edge + (k as f64 - 0.5) * d, y, 4.0 * d], Kind::Fluid);
            }
            q.push([edge + 6.0 * d, y, 2.5 * d], Kind::Fluid);
            let v = measure(&tracker(None, None), &q, &g);
            assert!((v - (edge + 6.5 * d)).abs() < 1e-12, "{dim:?}: tongue {v}");
        }
    }

    #[test]
    fn a_front_from_the_right_counts_from_its_start_point() {
        let d = 0.025;
        let l = 1.0;
        // Water against the right wall, 12 cells long: its front runs towards -x from x = L.
        let (p, g) = block(Dimension::Two, d, l - 12.0 * d, 12);
        let from_right = FrontTracker {
            name: "F".into(),
            start_m: Some([l, 0.0, 0.0]),
            direction: Some([-2.0, 0.0, 0.0]),
            origin_m: None,
        };
        let v = measure(&Probe::Front(from_right.clone()), &p, &g);
        assert!((v - 12.0 * d).abs() < 1e-12, "{v}");
        assert!((from_right.distance_to_wall([l, 0.0, 0.6], Dimension::Two) - l).abs() < 1e-12);
        let diagonal = FrontTracker {
            name: "F".into(),
            start_m: Some([0.2, 0.1, 0.0]),
            direction: Some([1.0, 1.0, 0.0]),
            origin_m: None,
        };
        let reach = diagonal.distance_to_wall([l, 0.3, 0.6], Dimension::Three);
        assert!((reach - 0.2 * 2f64.sqrt()).abs() < 1e-12, "{reach}");
    }

    #[test]
    fn probe_set_follows_reordered_particles() {
        let d = 0.02;
        let (mut p, g) = hydrostatic(Dimension::Three, d, [6, 4, 8], 6);
        let probes = vec![
            sensor(
                "W",
                [0.0, 2.0 * d, 2.5 * d],
                [1.0, 0.0, 0.0],
                PressureEstimator::WallSurface,
            ),
            sensor(
                "F",
                [0.0, 2.0 * d, 2.5 * d],
                [1.0, 0.0, 0.0],
                PressureEstimator::FluidKernel,
            ),
            gauge(3.0 * d, Some(2.0 * d)),
        ];
        let mut set = ProbeSet::new(probes.clone(), &p, &g);
        let before = set.measure(&p, &g);
        // Reverse the order (as a neighbour-search rebuild would reorder) and drop one far fluid particle.
        let order: Vec<usize> = (0..p.len()).rev().collect();
        p.permute(&order);
        let far = (0..p.len())
            .find(|&i| p.kind[i].is_fluid() && p.pos[i][0] > 5.0 * d && p.pos[i][2] < d)
            .unwrap();
        let keep: Vec<bool> = (0..p.len()).map(|i| i != far).collect();
        p.retain(&keep);
        let after = set.measure(&p, &g);
        assert_eq!(before.len(), 3);
        for k in 0..3 {
            assert!(
                (before[k] - after[k]).abs() < 1e-9,
                "{}: {} vs {}",
                probes[k].name(),
                before[k],
                after[k]
            );
        }
        for (k, q) in probes.iter().enumerate() {
            let fresh = measure(q, &p, &g);
            assert!(
                (after[k] - fresh).abs() < 1e-9,
                "{}: {} vs {fresh}",
                q.name(),
                after[k]
            );
        }
        assert!(before[0] > 0.0 && before[2] > 0.0);
    }

    #[test]
    fn case_toml_parses_and_misspelt_keys_are_errors() {
        #[derive(Deserialize)]
        struct File {
            probe: Vec<Probe>,
        }
        let text = r#"
            [[probe]]
            kind = "pressure"
            name = "P1"
            centre_m = [1.0, 0.0, 0.1]
            normal = [-1.0, 0.0, 0.0]
            diameter_m = 0.09
            estimator = "fluid_kernel"
            [[probe]]
            kind = "level"
            name = "H"
            x_m = 0.5
            [[probe]]
            kind = "front"
            name = "front"
            start_m = [0.6, 0.0, 0.0]
        "#;
        let f: File = toml::from_str(text).unwrap();
        assert_eq!(f.probe.len(), 3);
        match &f.probe[0] {
            Probe::Pressure(s) => {
                assert_eq!(s.estimator, PressureEstimator::FluidKernel);
                assert_eq!(s.diameter_m, 0.09);
            }
            other => panic!("not a pressure sensor: {other:?}"),
        }
        assert_eq!(f.probe[1].kind_name(), "level");
        assert_eq!(f.probe[2].normal(), [1.0, 0.0, 0.0]);
        assert_eq!(f.probe[2].position(), [0.6, 0.0, 0.0]);
        let default = toml::from_str::<File>(
            "[[probe]]\nkind = \"pressure\"\nname = \"P\"\ncentre_m = [0.0, 0.0, 0.1]\n\
             normal = [1.0, 0.0, 0.0]\ndiameter_m = 0.01\n",
        )
        .unwrap();
        assert_eq!(default.probe[0].estimator_name(), "wall_surface");
        let typo = "[[probe]]\nkind = \"level\"\nname = \"H\"\nx_m = 0.5\nym = 0.1\n";
        let e = toml::from_str::<File>(typo)
            .err()
            .expect("misspelt key accepted");
        assert!(e.to_string().contains("ym"), "{e}");
        // The earlier form of a front's start still reads, as a start along its direction.
        let old = "[[probe]]\nkind = \"front\"\nname = \"F\"\ndirection = [-1.0, 0.0, 0.0]\norigin_m = -1.6\n";
        let f: File = toml::from_str(old).unwrap();
        assert_eq!(f.probe[0].position(), [1.6, 0.0, 0.0]);
        let bad_kind = "[[probe]]\nkind = \"temperature\"\nname = \"T\"\n";
        assert!(toml::from_str::<File>(bad_kind).is_err());
        let bad_est = "[[probe]]\nkind = \"pressure\"\nname = \"P\"\ncentre_m = [0.0, 0.0, 0.1]\n\
                       normal = [1.0, 0.0, 0.0]\ndiameter_m = 0.01\nestimator = \"nearest\"\n";
        assert!(toml::from_str::<File>(bad_est).is_err());
    }

    /// The walls of a 1.0 x 0.5 x 0.6 m tank at D = 20 mm.
    fn tank_walls(dim: Dimension) -> Walls {
        Walls::new(dim, [0.02; 3], [1.0, 0.5, 0.6], false, &[])
    }

    /// A sensor on the right wall, a gauge and a tracker, all valid.
    fn valid_probes() -> Vec<Probe> {
        vec![
            sensor(
                "P1",
                [1.0, 0.25, 0.1],
                [-1.0, 0.0, 0.0],
                PressureEstimator::WallSurface,
            ),
            gauge(0.5, Some(0.25)),
            tracker(Some([0.2, 0.0, 0.0]), None),
        ]
    }

    /// `probes` are refused with a message that holds every one of `needles`.
    fn refused(probes: Vec<Probe>, dim: Dimension, needles: &[&str]) {
        let e = validate(&probes, &tank_walls(dim)).expect_err("accepted");
        let msg = e.to_string();
        for n in needles {
            assert!(msg.contains(n), "`{msg}` lacks `{n}`");
        }
    }

    /// A wall sensor "name" at `centre` facing `normal`.
    fn wall_sensor(name: &str, centre: [f64; 3], normal: [f64; 3]) -> Probe {
        sensor(name, centre, normal, PressureEstimator::WallSurface)
    }

    #[test]
    fn valid_probes_are_accepted_and_a_sensor_within_1_mm_of_the_face() {
        assert_eq!(
            validate(&valid_probes(), &tank_walls(Dimension::Three)),
            Ok(())
        );
        let edge = vec![wall_sensor("P4", [1.0009, 0.1, 0.0009], [-1.0, 0.0, 0.0])];
        assert_eq!(validate(&edge, &tank_walls(Dimension::Three)), Ok(()));
    }

    #[test]
    fn names_must_be_unique_non_empty_and_free_of_slashes() {
        let mut dup = valid_probes();
        dup.push(Probe::Level(LevelGauge {
            name: "P1".into(),
            x_m: 0.3,
            y_m: Some(0.1),
            estimator: Default::default(),
        }));
        refused(dup, Dimension::Three, &["P1", "#3", "#0"]);
        refused(
            vec![wall_sensor(" ", [0.0, 0.1, 0.1], [1.0, 0.0, 0.0])],
            Dimension::Three,
            &["#0", "name is empty"],
        );
        refused(
            vec![Probe::Level(LevelGauge {
                name: "a/b".into(),
                x_m: 0.5,
                y_m: None,
                estimator: Default::default(),
            })],
            Dimension::Two,
            &["a/b", "/probes/NAME"],
        );
    }

    #[test]
    fn sensor_errors_name_the_sensor_and_the_value() {
        let mut thin = wall_sensor("P9", [0.0, 0.1, 0.1], [1.0, 0.0, 0.0]);
        if let Probe::Pressure(s) = &mut thin {
            s.diameter_m = 0.0;
        }
        refused(vec![thin], Dimension::Three, &["P9", "diameter_m", "0"]);
        refused(
            vec![wall_sensor("P2", [0.0, 0.1, 0.1], [0.0, 0.0, 0.0])],
            Dimension::Three,
            &["P2", "normal", "non-zero"],
        );
        refused(
            vec![wall_sensor("P3", [1.002, 0.1, 0.1], [-1.0, 0.0, 0.0])],
            Dimension::Three,
            &["P3", "centre_m", "1.002"],
        );
        refused(
            vec![wall_sensor("P5", [0.0, 0.1, 0.1], [1.0, 0.0, 0.0])],
            Dimension::Two,
            &["P5", "centre_m", "2D"],
        );
        refused(
            vec![wall_sensor("P6", [0.0, 0.0, 0.1], [1.0, 0.5, 0.0])],
            Dimension::Two,
            &["P6", "normal", "x-z plane"],
        );
    }

    #[test]
    fn gauge_and_tracker_errors_name_the_probe_and_the_value() {
        refused(
            vec![Probe::Level(LevelGauge {
                name: "H7".into(),
                x_m: -0.5,
                y_m: None,
                estimator: Default::default(),
            })],
            Dimension::Two,
            &["H7", "x_m", "-0.5"],
        );
        refused(
            vec![Probe::Level(LevelGauge {
                name: "H8".into(),
                x_m: 0.5,
                y_m: Some(0.7),
                estimator: Default::default(),
            })],
            Dimension::Three,
            &["H8", "y_m", "0.7"],
        );
        refused(
            vec![Probe::Front(FrontTracker {
                name: "F9".into(),
                start_m: None,
                direction: Some([0.0; 3]),
                origin_m: None,
            })],
            Dimension::Three,
            &["F9", "direction"],
        );
    }
}
