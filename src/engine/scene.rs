//! The scene builder: a layout ([`Layout`]) becomes particles on a lattice of spacing D — water blocks,
//! the tank's wall layers, obstacles and the gate.
//!
//! Every extent is snapped to the lattice (a length L becomes round(L / D) D) so that the water fills its
//! block and the walls meet the fluid at the spacing D; [`Scene::snapped`] records the extents used.

use crate::engine::model::{Block, Dimension, Lattice, Layout};
use serde::Serialize;

/// What a particle is. Walls, obstacles and the gate are fixed (or prescribed) particles that carry pressure
/// unknowns when they see fluid (docs/method.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[repr(u8)]
pub enum Kind {
    Fluid = 0,
    Wall = 1,
    Gate = 2,
    Obstacle = 3,
}

impl Kind {
    pub fn is_fluid(self) -> bool {
        self == Kind::Fluid
    }
    pub fn from_code(c: u8) -> Option<Kind> {
        match c {
            0 => Some(Kind::Fluid),
            1 => Some(Kind::Wall),
            2 => Some(Kind::Gate),
            3 => Some(Kind::Obstacle),
            _ => None,
        }
    }
}

/// Particle state, structure of arrays. Positions are 3-vectors in 2D too (y = 0), so that one code path
/// serves both dimensions.
#[derive(Debug, Clone, Default)]
pub struct Particles {
    pub pos: Vec<[f64; 3]>,
    pub vel: Vec<[f64; 3]>,
    pub pressure: Vec<f64>,
    pub kind: Vec<Kind>,
    pub id: Vec<u32>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    pub fn push(&mut self, x: [f64; 3], kind: Kind) {
        self.id.push(self.pos.len() as u32);
        self.pos.push(x);
        self.vel.push([0.0; 3]);
        self.pressure.push(0.0);
        self.kind.push(kind);
    }
    /// Number of fluid particles.
    pub fn fluid_count(&self) -> usize {
        self.kind.iter().filter(|k| k.is_fluid()).count()
    }
    /// Reorders every field by `order` (new index -> old index).
    pub fn permute(&mut self, order: &[usize]) {
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
            let n: Vec<T> = order.iter().map(|&i| v[i]).collect();
            *v = n;
        }
        apply(&mut self.pos, order);
        apply(&mut self.vel, order);
        apply(&mut self.pressure, order);
        apply(&mut self.kind, order);
        apply(&mut self.id, order);
    }
    /// Keeps only the particles for which `keep` is true.
    pub fn retain(&mut self, keep: &[bool]) {
        let order: Vec<usize> = (0..self.len()).filter(|&i| keep[i]).collect();
        self.permute(&order);
    }
    /// Removes every particle of one kind (e.g. the gate once it is out of the water's reach).
    pub fn remove_kind(&mut self, kind: Kind) {
        let keep: Vec<bool> = self.kind.iter().map(|k| *k != kind).collect();
        self.retain(&keep);
    }
}

/// The built scene.
#[derive(Debug, Clone)]
pub struct Scene {
    pub dim: Dimension,
    /// D, m: the lattice's spacing, which the loop's constants ([`crate::engine::method::Geometry`]) are
    /// made from.
    pub spacing: f64,
    /// Inner tank extents after snapping to the lattice, m (x, y, z); y = D in 2D.
    pub snapped: [f64; 3],
    /// The gate's upstream face after snapping, m, if the case has a gate.
    pub gate_x: Option<f64>,
    pub particles: Particles,
    /// Wall layers behind each face.
    pub wall_layers: usize,
    /// Whether the tank has a lid.
    pub closed: bool,
    /// The lattice the particles started on (alpha of eq. 7 is computed on it).
    pub lattice: Lattice,
    /// The lattice's period along each axis, m, to which every extent is snapped: D on the cubic
    /// lattice; on the close-packed one the row spacing along x and the row distance along z (2D), half
    /// the cube edge (3D).
    pub period: [f64; 3],
}

fn cells(len: f64, d: f64) -> i64 {
    ((len / d).round() as i64).max(1)
}

/// The sites of the close-packed lattice (docs/method.md §6) strictly inside the box (lo, hi), m: the
/// centres of the cells with an even index sum of a grid of steps `st`, in x, y, z loop order (y = 0
/// and no y test in 2D).
fn close_packed_sites(st: [f64; 3], lo: [f64; 3], hi: [f64; 3], three: bool) -> Vec<[f64; 3]> {
    let range =
        |k: usize| ((lo[k] / st[k]).floor() as i64 - 1)..=((hi[k] / st[k]).ceil() as i64 + 1);
    let js: Vec<i64> = if three { range(1).collect() } else { vec![0] };
    let c = |n: i64, k: usize| (n as f64 + 0.5) * st[k];
    let mut out = Vec::new();
    for i in range(0) {
        for &j in &js {
            for k in range(2) {
                let x = [c(i, 0), if three { c(j, 1) } else { 0.0 }, c(k, 2)];
                let within = (0..3).all(|a| (a == 1 && !three) || (x[a] > lo[a] && x[a] < hi[a]));
                if (i + j + k).rem_euclid(2) == 0 && within {
                    out.push(x);
                }
            }
        }
    }
    out
}

impl Scene {
    /// Builds the particles of a layout (of a validated case).
    pub fn build(layout: &Layout) -> Scene {
        if layout.lattice == Lattice::ClosePacked {
            return Scene::build_close_packed(layout);
        }
        let d = layout.spacing;
        let three = layout.dim == Dimension::Three;
        let [length, depth, height] = layout.tank;
        let nx = cells(length, d);
        let ny = if three { cells(depth, d) } else { 1 };
        let nz = cells(height, d);
        let layers = layout.wall_layers as i64;
        let snapped = [nx as f64 * d, ny as f64 * d, nz as f64 * d];
        let centre = |i: i64| (i as f64 + 0.5) * d;
        let ys: Vec<i64> = if three {
            (-layers..ny + layers).collect()
        } else {
            vec![0]
        };
        let y_of = |j: i64| if three { centre(j) } else { 0.0 };
        // Node index range [lo, hi) covered by a box extent [a, b] snapped to the lattice.
        let span = |r: [f64; 2]| ((r[0] / d).round() as i64, (r[1] / d).round() as i64);

        let gate_x = layout.gate.map(|g| (g.x / d).round() as i64);
        let gate_layers = layout.gate.map(|g| g.layers as i64).unwrap_or(0);
        let gate_top = layout.gate.map(|g| cells(g.height, d)).unwrap_or(0);
        let in_gate = |i: i64, k: i64| match gate_x {
            Some(g) => i >= g && i < g + gate_layers && k >= 0 && k < gate_top,
            None => false,
        };
        let boxes = |list: &[Block]| -> Vec<[(i64, i64); 3]> {
            list.iter()
                .map(|b| {
                    let y = if three { span(b.y) } else { (0, 1) };
                    [span(b.x), y, span(b.z)]
                })
                .collect()
        };
        let obstacles = boxes(&layout.obstacles);
        let waters = boxes(&layout.water);
        let inside = |b: &[(i64, i64); 3], i: i64, j: i64, k: i64| {
            i >= b[0].0 && i < b[0].1 && j >= b[1].0 && j < b[1].1 && k >= b[2].0 && k < b[2].1
        };

        let mut p = Particles::default();
        let k_top = if layout.closed { nz + layers } else { nz };
        for i in -layers..nx + layers {
            for &j in &ys {
                for k in -layers..k_top {
                    let x = [centre(i), y_of(j), centre(k)];
                    let inner =
                        i >= 0 && i < nx && k >= 0 && k < nz && (!three || (j >= 0 && j < ny));
                    if !inner {
                        p.push(x, Kind::Wall);
                    } else if in_gate(i, k) {
                        p.push(x, Kind::Gate);
                    } else if obstacles.iter().any(|b| inside(b, i, j, k)) {
                        p.push(x, Kind::Obstacle);
                    } else if waters.iter().any(|b| inside(b, i, j, k)) {
                        p.push(x, Kind::Fluid);
                    }
                }
            }
        }
        Scene {
            dim: layout.dim,
            spacing: d,
            snapped,
            gate_x: gate_x.map(|g| g as f64 * d),
            particles: p,
            wall_layers: layout.wall_layers,
            closed: layout.closed,
            lattice: Lattice::Cubic,
            period: crate::engine::model::lattice_period(layout.dim, Lattice::Cubic, d),
        }
    }

    /// The close-packed start (`[particles] lattice = "close_packed"`, docs/method.md §6): the sites with
    /// an even index sum of a grid of steps `model::close_packed_steps` D, centred in their cells,
    /// classified by position like the cubic lattice's; the walls are the sites within `wall_layers` D
    /// behind each face. Extents snap to the lattice's periods (`Scene::period`).
    fn build_close_packed(layout: &Layout) -> Scene {
        let d = layout.spacing;
        let three = layout.dim == Dimension::Three;
        let st = crate::engine::model::close_packed_steps(layout.dim).map(|v| v * d);
        let period = crate::engine::model::lattice_period(layout.dim, Lattice::ClosePacked, d);
        let snap = |k: usize, v: f64| (v / period[k]).round() * period[k];
        let len = |k: usize, v: f64| snap(k, v).max(period[k]);
        let [length, depth, height] = layout.tank;
        let snapped = [
            len(0, length),
            if three { len(1, depth) } else { d },
            len(2, height),
        ];
        let t = layout.wall_layers as f64 * d;
        let gate = layout
            .gate
            .map(|g| (snap(0, g.x), g.layers as f64 * d, snap(2, g.height)));
        let boxes = |list: &[Block]| -> Vec<[[f64; 2]; 3]> {
            let s = |k: usize, r: [f64; 2]| [snap(k, r[0]), snap(k, r[1])];
            list.iter()
                .map(|b| [s(0, b.x), s(1, b.y), s(2, b.z)])
                .collect()
        };
        let (obstacles, waters) = (boxes(&layout.obstacles), boxes(&layout.water));
        let inside = |b: &[[f64; 2]; 3], x: &[f64; 3]| {
            (0..3).all(|k| (k == 1 && !three) || (x[k] > b[k][0] && x[k] < b[k][1]))
        };
        let top = if layout.closed {
            snapped[2] + t
        } else {
            snapped[2]
        };
        let hi = [snapped[0] + t, snapped[1] + t, top];
        let mut p = Particles::default();
        for x in close_packed_sites(st, [-t; 3], hi, three) {
            let inner = (0..3).all(|k| (k == 1 && !three) || (x[k] > 0.0 && x[k] < snapped[k]));
            let in_gate = gate
                .is_some_and(|(gx, gw, gt)| x[0] > gx && x[0] < gx + gw && x[2] > 0.0 && x[2] < gt);
            if !inner {
                p.push(x, Kind::Wall);
            } else if in_gate {
                p.push(x, Kind::Gate);
            } else if obstacles.iter().any(|b| inside(b, &x)) {
                p.push(x, Kind::Obstacle);
            } else if waters.iter().any(|b| inside(b, &x)) {
                p.push(x, Kind::Fluid);
            }
        }
        Scene {
            dim: layout.dim,
            spacing: d,
            snapped,
            gate_x: gate.map(|g| g.0),
            particles: p,
            wall_layers: layout.wall_layers,
            closed: layout.closed,
            lattice: Lattice::ClosePacked,
            period,
        }
    }

    /// The bounding box of every particle, m (lower, upper), widened by `margin` on each side; open tanks
    /// get head room of one tank height above the walls for splashes.
    pub fn domain(&self, margin: f64) -> ([f64; 3], [f64; 3]) {
        let d = self.spacing;
        let l = self.wall_layers as f64 * d;
        let lo = [
            -l - margin,
            if self.dim == Dimension::Three {
                -l - margin
            } else {
                -margin
            },
            -l - margin,
        ];
        let top = if self.closed {
            self.snapped[2] + l
        } else {
            2.0 * self.snapped[2]
        };
        let hi = [
            self.snapped[0] + l + margin,
            if self.dim == Dimension::Three {
                self.snapped[1] + l + margin
            } else {
                margin
            },
            top + margin,
        ];
        (lo, hi)
    }

    /// Whether a point is inside the tank's walls: within their layers and more than D/2 behind an inner
    /// face, past the centres of the walls' first row (a fluid particle there has crossed the wall).
    pub fn in_walls(&self, x: &[f64; 3]) -> bool {
        let (d, l) = (self.spacing, self.wall_layers as f64 * self.spacing);
        let three = self.dim == Dimension::Three;
        let top = if self.closed {
            self.snapped[2] + l
        } else {
            self.snapped[2]
        };
        let axes = [0, 1, 2].into_iter().filter(|&k| k != 1 || three);
        let within = axes.clone().all(|k| {
            let hi = if k == 2 { top } else { self.snapped[k] + l };
            x[k] > -l && x[k] < hi
        });
        let inner = axes.clone().all(|k| {
            let open_top = k == 2 && !self.closed;
            x[k] >= -0.5 * d && (open_top || x[k] <= self.snapped[k] + 0.5 * d)
        });
        within && !inner
    }

    /// Whether a point is inside the tank's inner box (the space fluid may occupy).
    pub fn in_tank(&self, x: &[f64; 3]) -> bool {
        let three = self.dim == Dimension::Three;
        x[0] >= 0.0
            && x[0] <= self.snapped[0]
            && x[2] >= 0.0
            && (!self.closed || x[2] <= self.snapped[2])
            && (!three || (x[1] >= 0.0 && x[1] <= self.snapped[1]))
    }
}
