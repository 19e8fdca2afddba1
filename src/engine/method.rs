//! The particle method with finite-volume techniques (Hibi, Yabushita & Tsutsui; docs/method.md §1-3):
//! particle constants, the micro surface area dS_ij of eq. 7, and the discrete divergence, gradient and
//! Laplacian of eq. 6, written over a list of neighbour pairs. No I/O and no time stepping here.

use crate::engine::model::{
    close_packed_steps, AngleFunction, ClipScope, Dimension, GradientForm, LaplacianForm, Lattice,
    SelfTerm,
};
use crate::engine::solver::upper;
use std::f64::consts::PI;

/// Constants of one particle size (eq. 8, 9) and the surface-area law (eq. 7).
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub dim: Dimension,
    /// D, the mean inter-particle distance, m.
    pub spacing: f64,
    /// r_e = 3.1 D (eq. 9), m.
    pub re: f64,
    /// R: (4/3) pi R^3 = D^3 in 3D (eq. 8), pi R^2 = D^2 in 2D, m.
    pub radius: f64,
    /// A: full sphere area 4 pi R^2 (3D) or circumference 2 pi R (2D).
    pub area: f64,
    /// V = D^3 (3D) or D^2 (2D).
    pub volume: f64,
    /// The reference constant alpha of eq. 7, computed once on the cubic lattice.
    pub alpha: f64,
    pub angle: AngleFunction,
    /// dS(r) of eq. 7 as piecewise polynomials (see [`SurfaceAreaTable`]).
    table: SurfaceAreaTable,
}

/// Segments and polynomial degree + 1 of [`SurfaceAreaTable`].
const SEGMENTS: usize = 128;
const TERMS: usize = 8;

/// dS(r) of eq. 7 on [1.5 R, r_e) as 128 polynomials of degree 7, interpolating the exact law at the
/// Chebyshev points of each segment. The law costs an arcsin per pair, and the pair geometry is
/// computed for every pair of every step; the table costs a few multiply-adds and reproduces the law to
/// about 1e-15 of its largest value (tested). Closer than 1.5 R the arcsin's derivative grows without
/// bound at r = R (the cone angle reaches 90 degrees), so there the law is evaluated directly.
#[derive(Clone, Copy)]
struct SurfaceAreaTable {
    r0: f64,
    inv_h: f64,
    coef: [[f64; TERMS]; SEGMENTS],
}

impl std::fmt::Debug for SurfaceAreaTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "SurfaceAreaTable {{ r0: {}, segments: {SEGMENTS} }}",
            self.r0
        )
    }
}

impl SurfaceAreaTable {
    fn new(r0: f64, re: f64, law: impl Fn(f64) -> f64) -> SurfaceAreaTable {
        let h = (re - r0) / SEGMENTS as f64;
        let mut coef = [[0.0; TERMS]; SEGMENTS];
        let n = TERMS as f64;
        for (s, c) in coef.iter_mut().enumerate() {
            let (mid, half) = (r0 + (s as f64 + 0.5) * h, 0.5 * h);
            let theta: Vec<f64> = (0..TERMS).map(|k| PI * (k as f64 + 0.5) / n).collect();
            let values: Vec<f64> = theta.iter().map(|t| law(mid + half * t.cos())).collect();
            for (j, cj) in c.iter_mut().enumerate() {
                let sum: f64 = theta
                    .iter()
                    .zip(&values)
                    .map(|(t, v)| v * (j as f64 * t).cos())
                    .sum();
                *cj = if j == 0 { sum / n } else { 2.0 * sum / n };
            }
            // To the power basis in t, sum_k c_k T_k(t) = sum_k m_k t^k (T_{k+1} = 2 t T_k - T_{k-1}),
            // for Estrin's scheme in `eval`.
            let (mut t_prev, mut t_cur) = ([0.0; TERMS], [0.0; TERMS]);
            t_prev[0] = 1.0;
            t_cur[1] = 1.0;
            let mut m = [0.0; TERMS];
            m[0] = c[0];
            for k in 0..TERMS {
                m[k] += c[1] * t_cur[k];
            }
            for &ck in &c[2..] {
                let mut t_next = [0.0; TERMS];
                for k in 0..TERMS {
                    t_next[k] = -t_prev[k] + if k > 0 { 2.0 * t_cur[k - 1] } else { 0.0 };
                }
                for k in 0..TERMS {
                    m[k] += ck * t_next[k];
                }
                t_prev = t_cur;
                t_cur = t_next;
            }
            *c = m;
        }
        SurfaceAreaTable {
            r0,
            inv_h: 1.0 / h,
            coef,
        }
    }

    /// The law at r in [r0, r_e): the segment's polynomial by Estrin's scheme, whose independent
    /// multiply-adds overlap (Horner's or Clenshaw's would chain eight of them per pair).
    #[inline]
    fn eval(&self, r: f64) -> f64 {
        let u = (r - self.r0) * self.inv_h;
        let s = (u as usize).min(SEGMENTS - 1);
        let t = 2.0 * (u - s as f64) - 1.0;
        let c = &self.coef[s];
        let t2 = t * t;
        let t4 = t2 * t2;
        let lo = (c[0] + c[1] * t) + t2 * (c[2] + c[3] * t);
        let hi = (c[4] + c[5] * t) + t2 * (c[6] + c[7] * t);
        (lo + t4 * hi).max(0.0)
    }
}

impl Geometry {
    /// The geometry of the cubic lattice (the paper's alpha).
    pub fn new(dim: Dimension, spacing: f64, re_over_d: f64, angle: AngleFunction) -> Geometry {
        Geometry::on_lattice(dim, spacing, re_over_d, angle, Lattice::Cubic)
    }

    /// The geometry with alpha computed on `lattice` (docs/method.md §6: an interior particle of it has
    /// S_i = A).
    pub fn on_lattice(
        dim: Dimension,
        spacing: f64,
        re_over_d: f64,
        angle: AngleFunction,
        lattice: Lattice,
    ) -> Geometry {
        let d = spacing;
        let (radius, area, volume) = match dim {
            Dimension::Three => {
                let r = d / (4.0 * PI / 3.0).cbrt();
                (r, 4.0 * PI * r * r, d * d * d)
            }
            Dimension::Two => {
                let r = d / PI.sqrt();
                (r, 2.0 * PI * r, d * d)
            }
        };
        let mut g = Geometry {
            dim,
            spacing: d,
            re: re_over_d * d,
            radius,
            area,
            volume,
            alpha: match lattice {
                Lattice::Cubic => reference_alpha(dim, re_over_d, angle),
                Lattice::ClosePacked => lattice_alpha(dim, lattice, re_over_d, angle),
            },
            angle,
            table: SurfaceAreaTable {
                r0: f64::INFINITY,
                inv_h: 0.0,
                coef: [[0.0; TERMS]; SEGMENTS],
            },
        };
        let r0 = 1.5 * radius;
        if r0 < g.re {
            g.table = SurfaceAreaTable::new(r0, g.re, |r| g.surface_area_exact(r));
        }
        g
    }

    /// w_ij = (r_e - r) / (r_e - D): 1 at r = D, 0 at r = r_e (eq. 7).
    #[inline]
    pub fn weight(&self, r: f64) -> f64 {
        (self.re - r) / (self.re - self.spacing)
    }

    /// The half-angle beta_ij of the cone from centre i tangent to sphere j (docs/method.md §2).
    #[inline]
    pub fn beta(&self, r: f64) -> f64 {
        half_angle(self.angle, self.radius / r)
    }

    /// dS_ij of eq. 7: 4 alpha R^2 w beta^2 in 3D, 2 alpha R w beta in 2D; 0 at and beyond r_e. From the
    /// table beyond 1.5 R (equal to [`Geometry::surface_area_exact`] to about 1e-15 of its largest value).
    #[inline]
    pub fn surface_area(&self, r: f64) -> f64 {
        if r >= self.re {
            0.0
        } else if r >= self.table.r0 {
            self.table.eval(r)
        } else {
            self.surface_area_exact(r)
        }
    }

    /// dS_ij of eq. 7 evaluated from its formula.
    #[inline]
    pub fn surface_area_exact(&self, r: f64) -> f64 {
        if r >= self.re {
            return 0.0;
        }
        let w = self.weight(r);
        let b = self.beta(r);
        match self.dim {
            Dimension::Three => 4.0 * self.alpha * self.radius * self.radius * w * b * b,
            Dimension::Two => 2.0 * self.alpha * self.radius * w * b,
        }
    }

    /// kappa_ij of the Laplacian (docs/method.md §3): 1/r (eq. 6) or 2R/r^2 (consistent with D o G), from
    /// the pair's stored 1/r (no division in the assembly's inner loop).
    #[inline]
    pub fn kappa(&self, form: LaplacianForm, inv_r: f64) -> f64 {
        match form {
            LaplacianForm::Paper => inv_r,
            LaplacianForm::Corrected => 2.0 * self.radius * inv_r * inv_r,
        }
    }

    /// The space dimension as a number of components in use (x, z in 2D; x, y, z in 3D).
    pub fn is_3d(&self) -> bool {
        self.dim == Dimension::Three
    }
}

/// beta for a ratio q = R / r.
#[inline]
fn half_angle(angle: AngleFunction, q: f64) -> f64 {
    match angle {
        AngleFunction::Arcsin => q.min(1.0).asin(),
        AngleFunction::Arctan => q.atan(),
        AngleFunction::Ratio => q,
    }
}

/// The lattice offsets (in units of D) of the neighbours of a particle inside a perfect square (2D) or
/// cubic (3D) lattice, within r_e.
pub fn reference_offsets(dim: Dimension, re_over_d: f64) -> Vec<[f64; 3]> {
    let m = re_over_d.ceil() as i64;
    let mut out = Vec::new();
    let kr: Vec<i64> = match dim {
        Dimension::Three => (-m..=m).collect(),
        Dimension::Two => vec![0],
    };
    for i in -m..=m {
        for &j in &kr {
            for k in -m..=m {
                let r2 = (i * i + j * j + k * k) as f64;
                if r2 > 0.0 && r2.sqrt() < re_over_d {
                    out.push([i as f64, j as f64, k as f64]);
                }
            }
        }
    }
    out
}

/// The neighbour offsets (in units of D) within r_e of a particle inside `lattice`.
pub fn lattice_offsets(dim: Dimension, lattice: Lattice, re_over_d: f64) -> Vec<[f64; 3]> {
    if lattice == Lattice::Cubic {
        return reference_offsets(dim, re_over_d);
    }
    let s = close_packed_steps(dim);
    let m = |k: usize| (re_over_d / s[k]).ceil() as i64;
    let js: Vec<i64> = match dim {
        Dimension::Three => (-m(1)..=m(1)).collect(),
        Dimension::Two => vec![0],
    };
    let mut out = Vec::new();
    for i in -m(0)..=m(0) {
        for &j in &js {
            for k in -m(2)..=m(2) {
                if (i + j + k).rem_euclid(2) != 0 {
                    continue;
                }
                let o = [i as f64 * s[0], j as f64 * s[1], k as f64 * s[2]];
                let o = [o[0], if dim == Dimension::Three { o[1] } else { 0.0 }, o[2]];
                let r2 = o[0] * o[0] + o[1] * o[1] + o[2] * o[2];
                if r2 > 0.0 && r2.sqrt() < re_over_d {
                    out.push(o);
                }
            }
        }
    }
    out
}

/// alpha of eq. 7 on `lattice` (D = 1): pi / sum w beta^2 (3D), pi / sum w beta (2D).
pub fn lattice_alpha(
    dim: Dimension,
    lattice: Lattice,
    re_over_d: f64,
    angle: AngleFunction,
) -> f64 {
    let radius = match dim {
        Dimension::Three => 1.0 / (4.0 * PI / 3.0).cbrt(),
        Dimension::Two => 1.0 / PI.sqrt(),
    };
    let sum: f64 = lattice_offsets(dim, lattice, re_over_d)
        .iter()
        .map(|o| {
            let r = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
            let w = (re_over_d - r) / (re_over_d - 1.0);
            let b = half_angle(angle, radius / r);
            match dim {
                Dimension::Three => w * b * b,
                Dimension::Two => w * b,
            }
        })
        .sum();
    PI / sum
}

/// alpha of eq. 7 on the reference lattice, D = 1: pi / sum w beta^2 (3D), pi / sum w beta (2D), so that a
/// fully surrounded particle has coverage S_i = A. A constant, like n0 in MPS: recomputed per particle it
/// would make S_i = A everywhere and remove the free surface from the equations (docs/method.md §2).
pub fn reference_alpha(dim: Dimension, re_over_d: f64, angle: AngleFunction) -> f64 {
    lattice_alpha(dim, Lattice::Cubic, re_over_d, angle)
}

/// One neighbour pair (i, j) with r_ij < r_e, seen from i: precomputed once per step and reused by every
/// operator (divergence, matrix, gradient, viscosity). The unit vector n_ij is not stored (it is recomputed
/// from the positions, which keeps the pair list small: the step is bound by memory traffic).
///
/// 1/r_ij and dS_ij are computed in double precision and stored in single: a pair is 12 bytes instead of
/// 24, and the pair lists are the step's largest stream of memory (written by the pair phase, read by the
/// assembly and the gradient). The rounding, a relative 6e-8 on each, is the same for (i, j) and (j, i),
/// so the matrix stays symmetric and the fluxes antisymmetric; the operators are exact for linear fields
/// to about 1e-7 of their terms instead of 1e-13, five orders below the method's discretization error
/// (percent at these resolutions). Every sum over pairs is still done in double precision.
#[derive(Debug, Clone, Copy, Default)]
pub struct Pair {
    /// Index of j.
    pub j: u32,
    /// 1 / r_ij, 1/m.
    inv_r: f32,
    /// dS_ij of eq. 7, m^2 (3D) or m (2D).
    ds: f32,
}

impl Pair {
    /// The pair from its double-precision geometry.
    #[inline]
    pub fn new(j: u32, inv_r: f64, ds: f64) -> Pair {
        Pair {
            j,
            inv_r: inv_r as f32,
            ds: ds as f32,
        }
    }
    /// A slot that holds j and r^2 (the first pass of [`append_pairs`]): the two f32 fields carry the
    /// f64's bits, so r is computed from the exact r^2.
    #[inline]
    fn holding_r2(j: u32, r2: f64) -> Pair {
        let b = r2.to_bits();
        Pair {
            j,
            inv_r: f32::from_bits((b >> 32) as u32),
            ds: f32::from_bits(b as u32),
        }
    }
    /// The r^2 of [`Pair::holding_r2`].
    #[inline]
    fn held_r2(&self) -> f64 {
        f64::from_bits(u64::from(self.inv_r.to_bits()) << 32 | u64::from(self.ds.to_bits()))
    }
    /// 1 / r_ij, 1/m.
    #[inline]
    pub fn inv_r(&self) -> f64 {
        f64::from(self.inv_r)
    }
    /// dS_ij of eq. 7.
    #[inline]
    pub fn ds(&self) -> f64 {
        f64::from(self.ds)
    }
    /// r_ij, m.
    #[inline]
    pub fn r(&self) -> f64 {
        1.0 / self.inv_r()
    }
    /// n_ij = (r_j - r_i) / r_ij.
    #[inline]
    pub fn n(&self, xi: &[f64; 3], pos: &[[f64; 3]]) -> [f64; 3] {
        let xj = &pos[self.j as usize];
        let inv_r = self.inv_r();
        [
            (xj[0] - xi[0]) * inv_r,
            (xj[1] - xi[1]) * inv_r,
            (xj[2] - xi[2]) * inv_r,
        ]
    }
}

/// Builds the pair of (i, j) if r_ij < r_e.
#[inline]
pub fn pair(g: &Geometry, xi: &[f64; 3], xj: &[f64; 3], j: u32) -> Option<Pair> {
    let d = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if r2 >= g.re * g.re || r2 == 0.0 {
        return None;
    }
    let r = r2.sqrt();
    Some(Pair::new(j, 1.0 / r, g.surface_area(r)))
}

/// Writes the pairs of i with those of `cands` within r_e into `out[k..]`, in candidate order, and returns
/// the new count: the same pairs, to the bit, as [`pair`] on each candidate. `out` must have room for one
/// slot per candidate after `k` (the padded slots of a neighbour list).
///
/// Two passes: the first keeps each in-range candidate's j and r^2 without a branch (a slot is written for
/// every candidate and kept by advancing the count), the second computes r, 1/r and dS_ij for the kept
/// ones. About a third of a list's candidates are beyond r_e, in no order a branch predictor can learn;
/// one pass that branched on each cost a mispredicted branch every few candidates, and with it the
/// square root, division and surface-area polynomial already under way for the following ones.
#[inline]
pub fn append_pairs(
    g: &Geometry,
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    cands: &[u32],
    out: &mut [Pair],
    k: usize,
) -> usize {
    let re2 = g.re * g.re;
    let out = &mut out[k..k + cands.len()];
    let mut kept = 0;
    for &j in cands {
        let xj = &pos[j as usize];
        let d = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        out[kept] = Pair::holding_r2(j, r2);
        kept += usize::from(r2 < re2 && r2 != 0.0);
    }
    for q in &mut out[..kept] {
        let r = q.held_r2().sqrt();
        *q = Pair::new(q.j, 1.0 / r, g.surface_area(r));
    }
    k + kept
}

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Vector coverage S_vec_i = sum_j n_ij dS_ij.
pub fn coverage_vector(pairs: &[Pair], xi: &[f64; 3], pos: &[[f64; 3]]) -> [f64; 3] {
    let mut s = [0.0; 3];
    for p in pairs {
        let n = p.n(xi, pos);
        for (sk, nk) in s.iter_mut().zip(n) {
            *sk += nk * p.ds();
        }
    }
    s
}

/// kappa_ij dS_ij of pair q, the weight of the Laplacian's pair term (eq. 6) and -A_ij of the pressure
/// matrix, rounded as the matrix stores it ([`upper::stored`]): a row's diagonal sums these same values,
/// so the stored rows sum as the diagonal says.
#[inline]
pub fn matrix_weight(g: &Geometry, form: LaplacianForm, q: &Pair) -> f64 {
    upper::stored(g.kappa(form, q.inv_r()) * q.ds())
}

/// What one pass over a row's pairs gives besides the row's off-diagonal entries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowSums {
    /// sum_j kappa_ij dS_ij over the pairs with an unknown: the diagonal of -L without its free-surface
    /// term ([`free_surface_term`]).
    pub diagonal: f64,
    /// S_i = sum_j dS_ij (docs/method.md §2).
    pub coverage: f64,
    /// D_i(u) = sum_j (R / r_ij) (u_j - u_i) . n_ij dS_ij over the pairs from `moving_from` on: the surface
    /// integral of u . n over the sphere (eq. 6, right-hand side; the u_i terms of the paper cancel against
    /// u_i . S_vec_i).
    pub divergence: f64,
}

/// Row i of the pressure system of eq. 6 in one pass over its pairs, the step's largest stream of
/// memory: `entry(j_u, A_ij)` for each pair whose j is an unknown (`unknown(j)`; pairs with other
/// particles carry no flux, Neumann, docs/method.md §5), the coverage S_i and the divergence of u, u_j
/// being `u(j)` (free-slip walls give theirs, docs/method.md §6). The
/// divergence skips the first `moving_from` pairs: a wall row's pairs with fixed particles, whose
/// velocities are zero, add nothing to it. Every discrete Laplacian, coverage and divergence of the
/// method is this one function.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn pressure_row(
    g: &Geometry,
    form: LaplacianForm,
    pairs: &[Pair],
    moving_from: usize,
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    ui: &[f64; 3],
    u: impl Fn(usize) -> [f64; 3],
    unknown: impl Fn(usize) -> Option<u32>,
    mut entry: impl FnMut(u32, f64),
) -> RowSums {
    let (mut d, mut s, mut div) = (0.0, 0.0, 0.0);
    let mut laplacian_and_coverage = |q: &Pair| {
        if let Some(ju) = unknown(q.j as usize) {
            let w = matrix_weight(g, form, q);
            entry(ju, -w);
            d += w;
        }
        s += q.ds();
    };
    let (fixed, moving) = pairs.split_at(moving_from);
    for q in fixed {
        laplacian_and_coverage(q);
    }
    for q in moving {
        laplacian_and_coverage(q);
        let uj = u(q.j as usize);
        let du = [uj[0] - ui[0], uj[1] - ui[1], uj[2] - ui[2]];
        div += dot(&du, &q.n(xi, pos)) * q.ds() * q.inv_r();
    }
    RowSums {
        diagonal: d,
        coverage: s,
        divergence: g.radius * div,
    }
}

/// Gradient G_i(p) = sum_j [p_i + lambda_ij (p_j - p_i)] n_ij dS_ij with lambda = R / r_ij (eq. 6), clamped at
/// 1 when `clamp_lambda` (docs/method.md §3). The surface integral of p n; divide by V for the mean.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn gradient(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    pi: f64,
    p: &[f64],
    clamp_lambda: bool,
) -> [f64; 3] {
    face_sum(g, pairs, xi, pos, clamp_lambda, |lambda, j| {
        pi + lambda * (p[j] - pi)
    })
}

/// lambda_ij = R / r_ij of the gradient's face pressure, clamped at 1 when `clamp_lambda` (docs/method.md §3).
#[inline]
fn face_weight(g: &Geometry, q: &Pair, clamp_lambda: bool) -> f64 {
    let lambda = g.radius * q.inv_r();
    if clamp_lambda && lambda > 1.0 {
        1.0
    } else {
        lambda
    }
}

/// sum_j face(lambda_ij, j) n_ij dS_ij: the surface integral of a face pressure, the one loop of the
/// gradients that sum a face pressure (the paper's, [`gradient`], and the adjoint one).
#[inline]
fn face_sum(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    clamp_lambda: bool,
    face: impl Fn(f64, usize) -> f64,
) -> [f64; 3] {
    let mut s = [0.0; 3];
    for q in pairs {
        let f = face(face_weight(g, q, clamp_lambda), q.j as usize) * q.ds();
        let n = q.n(xi, pos);
        s[0] += f * n[0];
        s[1] += f * n[1];
        s[2] += f * n[2];
    }
    s
}

/// The two parts of the gradient of eq. 6, G_i = p_i S_vec_i + sum_j lambda_ij (p_j - p_i) n_ij dS_ij: the
/// vector coverage S_vec_i (the uniform part's direction) and the difference part, in one pass.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn gradient_parts(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    pi: f64,
    p: &[f64],
    clamp_lambda: bool,
) -> ([f64; 3], [f64; 3]) {
    let (mut sv, mut diff) = ([0.0; 3], [0.0; 3]);
    for q in pairs {
        let f = face_weight(g, q, clamp_lambda) * (p[q.j as usize] - pi) * q.ds();
        let n = q.n(xi, pos);
        for k in 0..3 {
            sv[k] += n[k] * q.ds();
            diff[k] += f * n[k];
        }
    }
    (sv, diff)
}

/// The gradient with the options of docs/method.md §6 applied to its two parts: max(p_i, 0) in the
/// uniform part (`SelfTerm::Positive`), the difference part renormalised by V M_i^-1
/// (`GradientForm::Renormalized`, [`renormalise`]). Paper mode gives [`gradient`]'s sum.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn gradient_with(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    pi: f64,
    p: &[f64],
    clamp_lambda: bool,
    self_term: SelfTerm,
    form: GradientForm,
) -> [f64; 3] {
    let ps = match self_term {
        SelfTerm::Signed => pi,
        SelfTerm::Positive => pi.max(0.0),
    };
    if form == GradientForm::Adjoint {
        return adjoint_gradient(g, pairs, xi, pos, ps, p, clamp_lambda);
    }
    let (sv, mut diff) = gradient_parts(g, pairs, xi, pos, pi, p, clamp_lambda);
    match form {
        GradientForm::Paper | GradientForm::Adjoint => {}
        GradientForm::Renormalized => diff = renormalise(g, pairs, xi, pos, diff),
        GradientForm::RenormalizedBounded => diff = renormalise_bounded(g, pairs, xi, pos, diff),
    }
    [
        ps * sv[0] + diff[0],
        ps * sv[1] + diff[1],
        ps * sv[2] + diff[2],
    ]
}

/// -D^T of the divergence (docs/method.md §6): sum_j lambda_ij (p_i + p_j) n_ij dS_ij, with p_i = `pi`.
/// Exact for a linear field where sum_j lambda n dS = 0 and M_i = V I (the lattice's interior); elsewhere
/// its error, 2 p_i sum_j lambda n dS, pushes a particle away from where its neighbours crowd.
#[inline]
fn adjoint_gradient(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    pi: f64,
    p: &[f64],
    clamp_lambda: bool,
) -> [f64; 3] {
    face_sum(g, pairs, xi, pos, clamp_lambda, |lambda, j| {
        lambda * (pi + p[j])
    })
}

/// M_i = sum_j R n_ij n_ij^T dS_ij over i's pairs.
fn moment(g: &Geometry, pairs: &[Pair], xi: &[f64; 3], pos: &[[f64; 3]]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for q in pairs {
        let n = q.n(xi, pos);
        let w = g.radius * q.ds();
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += w * n[a] * n[b];
            }
        }
    }
    m
}

/// V M_i^-1 d with M_i's eigenvalues raised to at least V (in 2D the x-z block): exact for a linear
/// field wherever no direction is under-covered, and never larger than d in any eigen-direction, so a
/// particle short of neighbours (a free surface, a splash) keeps the paper's difference part there.
pub fn renormalise_bounded(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    d: [f64; 3],
) -> [f64; 3] {
    let m = moment(g, pairs, xi, pos);
    if g.is_3d() {
        let out = bounded_solve(
            nalgebra::Matrix3::from_fn(|a, b| m[a][b]),
            nalgebra::Vector3::from(d),
            g.volume,
        );
        [out[0], out[1], out[2]]
    } else {
        let out = bounded_solve(
            nalgebra::Matrix2::new(m[0][0], m[0][2], m[2][0], m[2][2]),
            nalgebra::Vector2::new(d[0], d[2]),
            g.volume,
        );
        [out[0], d[1], out[1]]
    }
}

/// The divergence in its renormalised form (docs/method.md §6, `divergence = "renormalized_bounded"`):
/// the trace of V M_i^-1 T_i with T_i = sum_j R (dS_ij / r_ij) n_ij (u_j - u_i)^T, M_i's eigenvalues
/// raised to at least V as in [`renormalise_bounded`]. With M_i = V I (the lattice) it is the paper's
/// sum; on any layout it gives V tr(A) for u = A x wherever no direction is under-covered.
pub fn renormalised_divergence(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    ui: &[f64; 3],
    u: impl Fn(usize) -> [f64; 3],
) -> f64 {
    let (mut m, mut t) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
    for q in pairs {
        let (n, uj) = (q.n(xi, pos), u(q.j as usize));
        let w = g.radius * q.ds();
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += w * n[a] * n[b];
                t[a][b] += w * q.inv_r() * n[a] * (uj[b] - ui[b]);
            }
        }
    }
    let v = g.volume;
    if g.is_3d() {
        bounded_trace(
            nalgebra::Matrix3::from_fn(|a, b| m[a][b]),
            nalgebra::Matrix3::from_fn(|a, b| t[a][b]),
            v,
        )
    } else {
        bounded_trace(
            nalgebra::Matrix2::new(m[0][0], m[0][2], m[2][0], m[2][2]),
            nalgebra::Matrix2::new(t[0][0], t[0][2], t[2][0], t[2][2]),
            v,
        )
    }
}

/// sum_k (V / max(lambda_k, V)) u_k^T t u_k over the eigenpairs (lambda_k, u_k) of the symmetric m: the
/// trace of the bounded V m^-1 t, one code for the 2D block and the 3D moment (as [`bounded_solve`]).
fn bounded_trace<D>(m: nalgebra::OMatrix<f64, D, D>, t: nalgebra::OMatrix<f64, D, D>, v: f64) -> f64
where
    D: nalgebra::DimSub<nalgebra::U1>,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<D, D>
        + nalgebra::allocator::Allocator<D>
        + nalgebra::allocator::Allocator<nalgebra::DimDiff<D, nalgebra::U1>>,
{
    let e = m.symmetric_eigen();
    (0..e.eigenvalues.len())
        .map(|k| {
            let u = e.eigenvectors.column(k);
            u.dot(&(&t * u)) * v / e.eigenvalues[k].max(v)
        })
        .sum()
}

/// sum_k u_k (u_k . d) V / max(lambda_k, V) over the eigenpairs (lambda_k, u_k) of the symmetric m: one
/// code for the 2D block and the 3D moment.
fn bounded_solve<D>(
    m: nalgebra::OMatrix<f64, D, D>,
    d: nalgebra::OVector<f64, D>,
    v: f64,
) -> nalgebra::OVector<f64, D>
where
    D: nalgebra::DimSub<nalgebra::U1>,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<D, D>
        + nalgebra::allocator::Allocator<D>
        + nalgebra::allocator::Allocator<nalgebra::DimDiff<D, nalgebra::U1>>,
{
    let e = m.symmetric_eigen();
    let mut out = nalgebra::OVector::zeros_generic(d.shape_generic().0, nalgebra::Const::<1>);
    for k in 0..d.len() {
        let u = e.eigenvectors.column(k);
        out += u * (u.dot(&d) * v / e.eigenvalues[k].max(v));
    }
    out
}

/// V M_i^-1 d with M_i = sum_j R n_ij n_ij^T dS_ij, the moment that makes the difference part exact for a
/// linear field on any layout (M_i = V I inside the lattice). In 2D the x-z block is inverted. A particle
/// whose moment is singular or nearly so (fewer than two directions covered) keeps d unchanged.
pub fn renormalise(
    g: &Geometry,
    pairs: &[Pair],
    xi: &[f64; 3],
    pos: &[[f64; 3]],
    d: [f64; 3],
) -> [f64; 3] {
    let m = moment(g, pairs, xi, pos);
    let v = g.volume;
    if g.is_3d() {
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        if det.abs() <= 1e-3 * v * v * v {
            return d;
        }
        let inv = |a: usize, b: usize| {
            let (a1, a2) = ((b + 1) % 3, (b + 2) % 3);
            let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
            (m[a1][b1] * m[a2][b2] - m[a1][b2] * m[a2][b1]) / det
        };
        let mut out = [0.0; 3];
        for (a, o) in out.iter_mut().enumerate() {
            *o = v * (0..3).map(|b| inv(a, b) * d[b]).sum::<f64>();
        }
        out
    } else {
        let (a, b, c) = (m[0][0], m[0][2], m[2][2]);
        let det = a * c - b * b;
        if det <= 1e-3 * v * v {
            return d;
        }
        [
            v * (c * d[0] - b * d[2]) / det,
            d[1],
            v * (a * d[2] - b * d[0]) / det,
        ]
    }
}

/// The pressure kept after the solve (docs/method.md §6): max(p, 0) where `clip_negative_pressure`
/// applies, p elsewhere. With [`ClipScope::FreeSurface`] it applies only to a fluid row with a
/// free-surface term, coverage S_i < A (`coverage` is S_i; walls have none); with
/// [`ClipScope::FreeSurfaceAndWalls`] to those and to every wall unknown.
#[inline]
pub fn kept_pressure(
    g: &Geometry,
    p: f64,
    clip: bool,
    scope: ClipScope,
    fluid: bool,
    coverage: f64,
) -> f64 {
    if clips(g, clip, scope, fluid, coverage) {
        p.max(0.0)
    } else {
        p
    }
}

/// Whether `clip_negative_pressure` applies to an unknown (fluid or wall, `coverage` its S_i) under
/// `scope` ([`kept_pressure`]; the rows the active set of `clip_solve` may hold at 0).
#[inline]
pub fn clips(g: &Geometry, clip: bool, scope: ClipScope, fluid: bool, coverage: f64) -> bool {
    clip && match scope {
        ClipScope::Everywhere => true,
        ClipScope::FreeSurface => fluid && coverage < g.area,
        ClipScope::FreeSurfaceAndWalls => !fluid || coverage < g.area,
    }
}

/// The free-surface term of the Laplacian, (1 / R) max(A - S_i, 0): the uncovered part of the sphere is
/// exposed to p = 0 at distance R (eq. 6, last term). Clamped at 0 so that compressed particles (S_i > A)
/// keep the matrix definite (docs/method.md §3).
#[inline]
pub fn free_surface_term(g: &Geometry, coverage: f64) -> f64 {
    (g.area - coverage).max(0.0) / g.radius
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sums of [`pressure_row`] over every pair, every neighbour an unknown numbered by its index.
    fn row_sums(
        g: &Geometry,
        form: LaplacianForm,
        pairs: &[Pair],
        xs: &[[f64; 3]],
        u: &[[f64; 3]],
    ) -> RowSums {
        pressure_row(
            g,
            form,
            pairs,
            0,
            &xs[0],
            xs,
            &u[0],
            |j| u[j],
            |j| Some(j as u32),
            |_, _| {},
        )
    }

    /// Coverage S_i.
    fn coverage(g: &Geometry, pairs: &[Pair], xs: &[[f64; 3]]) -> f64 {
        let u = vec![[0.0; 3]; xs.len()];
        row_sums(g, LaplacianForm::Paper, pairs, xs, &u).coverage
    }

    /// Divergence D_i(u) / V.
    fn divergence(g: &Geometry, pairs: &[Pair], xs: &[[f64; 3]], u: &[[f64; 3]]) -> f64 {
        row_sums(g, LaplacianForm::Paper, pairs, xs, u).divergence
    }

    /// Laplacian L_i(p) = sum_j kappa_ij (p_j - p_i) dS_ij - p_i (A - S_i)^+ / R (docs/method.md §3) of
    /// particle 0, from the pressure matrix's row: -(A p)_i.
    fn laplacian(
        g: &Geometry,
        form: LaplacianForm,
        pairs: &[Pair],
        xs: &[[f64; 3]],
        p: &[f64],
    ) -> f64 {
        let u = vec![[0.0; 3]; xs.len()];
        let mut offdiag = 0.0;
        let sums = pressure_row(
            g,
            form,
            pairs,
            0,
            &xs[0],
            xs,
            &u[0],
            |j| u[j],
            |j| Some(j as u32),
            |j, a| offdiag += a * p[j as usize],
        );
        -(offdiag + (sums.diagonal + free_surface_term(g, sums.coverage)) * p[0])
    }

    fn lattice_pairs(g: &Geometry) -> (Vec<[f64; 3]>, Vec<Pair>) {
        displaced_lattice_pairs(g, |_| 0.0)
    }

    /// A particle of the cubic lattice (spacing D) and its neighbours, each particle moved along x by
    /// `dx(offset)` (its own offset is 0): positions (the particle first) and its pairs.
    fn displaced_lattice_pairs(
        g: &Geometry,
        dx: impl Fn([f64; 3]) -> f64,
    ) -> (Vec<[f64; 3]>, Vec<Pair>) {
        let mut xs = vec![[dx([0.0; 3]), 0.0, 0.0]];
        for o in reference_offsets(g.dim, g.re / g.spacing) {
            xs.push([o[0] * g.spacing + dx(o), o[1] * g.spacing, o[2] * g.spacing]);
        }
        let pairs = (1..xs.len())
            .filter_map(|j| pair(g, &xs[0], &xs[j], j as u32))
            .collect();
        (xs, pairs)
    }

    /// Stiffness K = dS_vec,x / d(delta) / D^(d-2) of the uniform-pressure part of the gradient for a
    /// displacement mode of the cubic lattice: particle i moves by delta x, a neighbour at lattice offset o
    /// by delta * shift(o) x. The acceleration of that part is -p S_vec / (rho V) = -p K delta / (rho D^2),
    /// so K < 0 is a mode that grows at sigma = sqrt(p |K| / (rho D^2)) with no restoring force.
    fn uniform_pressure_stiffness(dim: Dimension, shift: impl Fn([f64; 3]) -> f64) -> f64 {
        let g = Geometry::new(dim, 1.0, 3.1, AngleFunction::Arcsin);
        // Small against D, large against the single-precision rounding of dS_ij (6e-8 of it, struct Pair),
        // which a displacement of 1e-6 D would not dominate.
        let delta = 1e-4;
        // Particle i (offset 0) moves by +delta.
        let (xs, pairs) = displaced_lattice_pairs(&g, |o| {
            if o == [0.0; 3] {
                delta
            } else {
                delta * shift(o)
            }
        });
        coverage_vector(&pairs, &xs[0], &xs)[0] / delta
    }

    #[test]
    fn uniform_pressure_term_destabilises_the_layer_shear_of_the_cubic_lattice() {
        // The paper's gradient keeps p_i: for a smooth pressure its force is -p_i S_vec_i / (rho V), a
        // repulsive potential force. A particle displaced alone is pushed back (K > 0), and so is a
        // checkerboard. Horizontal layers sliding alternately (+delta, -delta, ...) are pushed on (K < 0):
        // the cubic start of still water is a saddle, the mode grows where p is largest (the floor), at a
        // rate set by p and D and not by dt (reports/relax/README.md compares it with the runs).
        for (dim, shear_k, single_k) in [
            (Dimension::Two, -0.3768, 1.5373),
            (Dimension::Three, -0.3427, 1.6077),
        ] {
            // z is the vertical in 2D (the x-z plane) as in 3D.
            let parity = |o: [f64; 3]| {
                if (o[2].round() as i64) % 2 == 0 {
                    1.0
                } else {
                    -1.0
                }
            };
            let shear = uniform_pressure_stiffness(dim, parity);
            let single = uniform_pressure_stiffness(dim, |_| 0.0);
            let checker = uniform_pressure_stiffness(dim, |o| {
                let s: f64 = o.iter().map(|c| c.round()).sum();
                if (s as i64) % 2 == 0 {
                    1.0
                } else {
                    -1.0
                }
            });
            assert!((shear - shear_k).abs() < 1e-3, "{dim:?}: shear K = {shear}");
            assert!(
                (single - single_k).abs() < 1e-3,
                "{dim:?}: single K = {single}"
            );
            assert!(checker > 1.0, "{dim:?}: checkerboard K = {checker}");
        }
    }

    #[test]
    fn alpha_reference_constants() {
        // docs/method.md §2: D = 1, r_e = 3.1.
        let cases = [
            (Dimension::Three, AngleFunction::Arcsin, 0.4431),
            (Dimension::Two, AngleFunction::Arcsin, 0.5934),
            (Dimension::Three, AngleFunction::Arctan, 0.5503),
            (Dimension::Two, AngleFunction::Arctan, 0.6545),
            (Dimension::Three, AngleFunction::Ratio, 0.4829),
            (Dimension::Two, AngleFunction::Ratio, 0.6162),
        ];
        for (dim, angle, want) in cases {
            let a = reference_alpha(dim, 3.1, angle);
            assert!(
                (a - want).abs() < 5e-5,
                "{dim:?} {angle:?}: alpha = {a}, want {want}"
            );
        }
    }

    #[test]
    fn neighbour_count_and_full_coverage() {
        for (dim, count) in [(Dimension::Three, 122), (Dimension::Two, 28)] {
            let g = Geometry::new(dim, 0.02, 3.1, AngleFunction::Arcsin);
            let (xs, pairs) = lattice_pairs(&g);
            assert_eq!(pairs.len(), count, "{dim:?}");
            // Exact to the single-precision storage of dS_ij (struct Pair): 6e-8 of each term.
            let s = coverage(&g, &pairs, &xs);
            assert!(
                (s / g.area - 1.0).abs() < 1e-7,
                "{dim:?}: S/A = {}",
                s / g.area
            );
            let sv = coverage_vector(&pairs, &[0.0; 3], &xs);
            assert!(sv.iter().all(|c| c.abs() < 1e-7 * g.area), "{sv:?}");
            assert!(free_surface_term(&g, s).abs() < 1e-7 * g.area / g.radius);
        }
    }

    #[test]
    fn operators_exact_for_linear_fields() {
        for dim in [Dimension::Three, Dimension::Two] {
            let g = Geometry::new(dim, 0.0381, 3.1, AngleFunction::Arcsin);
            let (xs, pairs) = lattice_pairs(&g);
            let third = if dim == Dimension::Three { 1.0 } else { 0.0 };
            // u = (a x, b y, c z) + u0: div u = a + b + c.
            let (a, b, c) = (1.5, -0.7 * third, 0.4);
            let u: Vec<[f64; 3]> = xs
                .iter()
                .map(|x| [a * x[0] + 0.3, b * x[1] - 0.2, c * x[2] + 1.0])
                .collect();
            // Exact to the single-precision storage of 1/r and dS (struct Pair): a relative 6e-8 on each
            // term, about 1e-8 of the result here; 1e-7 of it is allowed.
            let div = divergence(&g, &pairs, &xs, &u) / g.volume;
            assert!(
                (div - (a + b + c)).abs() < 1e-7 * (a + b + c),
                "{dim:?}: div = {div}"
            );
            // p = p0 + k . x: grad p = k.
            let k = [2.0, -3.0 * third, 5.0];
            let p: Vec<f64> = xs.iter().map(|x| 7.0 + dot(&k, x)).collect();
            let gr = gradient(&g, &pairs, &xs[0], &xs, p[0], &p, false);
            for d in 0..3 {
                let got = gr[d] / g.volume;
                assert!(
                    (got - k[d]).abs() < 1e-7 * 5.0,
                    "{dim:?} component {d}: {got} vs {}",
                    k[d]
                );
            }
            // Laplacian of a linear field vanishes (full coverage: no free-surface term).
            let l = laplacian(&g, LaplacianForm::Paper, &pairs, &xs, &p);
            // To the single-precision storage of the pairs: 1e-6 of the sum of its terms' sizes.
            let size: f64 = pairs
                .iter()
                .map(|q| (q.inv_r() * (p[q.j as usize] - p[0]) * q.ds()).abs())
                .sum();
            assert!(l.abs() < 1e-6 * size, "{dim:?}: L(linear) = {l} of {size}");
        }
    }

    #[test]
    fn laplacian_c_factor() {
        // docs/method.md §3: for a quadratic field the paper's kappa = 1/r overestimates the volume
        // integral of the Laplacian by c = sum r dS / (2 R A): 1.213 (3D), 1.295 (2D).
        for (dim, c_want) in [(Dimension::Three, 1.213), (Dimension::Two, 1.295)] {
            let g = Geometry::new(dim, 1.0, 3.1, AngleFunction::Arcsin);
            let (xs, pairs) = lattice_pairs(&g);
            let p: Vec<f64> = xs.iter().map(|x| x[0] * x[0]).collect();
            let exact = 2.0 * g.volume; // volume integral of d2(x^2)/dx2 = 2
            let paper = laplacian(&g, LaplacianForm::Paper, &pairs, &xs, &p) / exact;
            let c_formula: f64 =
                pairs.iter().map(|q| q.r() * q.ds()).sum::<f64>() / (2.0 * g.radius * g.area);
            assert!((paper - c_want).abs() < 1e-3, "{dim:?}: c = {paper}");
            assert!(
                (c_formula - c_want).abs() < 1e-3,
                "{dim:?}: formula c = {c_formula}"
            );
            let corrected = laplacian(&g, LaplacianForm::Corrected, &pairs, &xs, &p) / exact;
            // Exact to the single-precision storage of the pairs (struct Pair).
            assert!(
                (corrected - 1.0).abs() < 1e-7,
                "{dim:?}: corrected ratio {corrected}"
            );
        }
    }

    #[test]
    fn surface_area_table_reproduces_the_law() {
        for dim in [Dimension::Two, Dimension::Three] {
            for angle in [
                AngleFunction::Arcsin,
                AngleFunction::Arctan,
                AngleFunction::Ratio,
            ] {
                let g = Geometry::new(dim, 0.02, 3.1, angle);
                let top = g.surface_area_exact(0.3 * g.spacing);
                let mut worst: f64 = 0.0;
                for k in 0..20_000 {
                    let r = 0.3 * g.spacing + (g.re - 0.3 * g.spacing) * k as f64 / 20_000.0;
                    worst = worst.max((g.surface_area(r) - g.surface_area_exact(r)).abs());
                }
                assert!(
                    worst <= 1e-13 * top,
                    "{dim:?} {angle:?}: table error {worst:e} of a largest value {top:e}"
                );
            }
        }
    }

    #[test]
    fn surface_area_is_symmetric_and_vanishes_at_re() {
        let g = Geometry::new(Dimension::Three, 0.019, 3.1, AngleFunction::Arcsin);
        assert_eq!(g.surface_area(g.re), 0.0);
        assert!(g.surface_area(g.re * 0.999) > 0.0);
        let a = [0.1, 0.2, 0.3];
        let b = [0.13, 0.19, 0.31];
        let pab = pair(&g, &a, &b, 1).unwrap();
        let pba = pair(&g, &b, &a, 0).unwrap();
        assert_eq!(pab.ds(), pba.ds());
        assert_eq!(pab.inv_r(), pba.inv_r());
        let pos = [a, b];
        let (nab, nba) = (pab.n(&a, &pos), pba.n(&b, &pos));
        for k in 0..3 {
            assert!((nab[k] + nba[k]).abs() < 1e-15);
        }
    }

    #[test]
    fn appended_pairs_are_those_of_each_candidate_in_order() {
        let g = Geometry::new(Dimension::Three, 0.02, 3.1, AngleFunction::Arcsin);
        // Candidates on a jittered lattice out to 4 D, some beyond r_e, one at i's own position.
        let xi = [0.0; 3];
        let mut pos = vec![xi];
        let mut seed = 12345u64;
        let mut jitter = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.4 * g.spacing
        };
        for a in -4..=4 {
            for b in -4..=4 {
                for c in -4..=4 {
                    let o = [a as f64, b as f64, c as f64].map(|v| v * g.spacing);
                    pos.push([o[0] + jitter(), o[1] + jitter(), o[2] + jitter()]);
                }
            }
        }
        pos.push(xi);
        let cands: Vec<u32> = (1..pos.len() as u32).rev().collect();
        let expected: Vec<Pair> = cands
            .iter()
            .filter_map(|&j| pair(&g, &xi, &pos[j as usize], j))
            .collect();
        assert!(expected.len() > 100 && expected.len() < cands.len() / 2);
        // Behind two slots already filled, as a wall row's moving pairs follow its fixed ones.
        let mut out = vec![Pair::default(); 2 + cands.len()];
        let k = append_pairs(&g, &xi, &pos, &cands, &mut out, 2);
        assert_eq!(k - 2, expected.len());
        for (a, b) in out[2..k].iter().zip(&expected) {
            assert_eq!(
                (a.j, a.inv_r().to_bits(), a.ds().to_bits()),
                (b.j, b.inv_r().to_bits(), b.ds().to_bits())
            );
        }
    }

    #[test]
    fn renormalised_gradient_is_exact_for_a_linear_field_on_a_perturbed_layout() {
        for dim in [Dimension::Three, Dimension::Two] {
            let g = Geometry::new(dim, 0.02, 3.1, AngleFunction::Arcsin);
            // Every neighbour moved along x by up to 0.2 D, smoothly but not linearly in its offset.
            let (xs, pairs) = displaced_lattice_pairs(&g, |o| {
                if o == [0.0; 3] {
                    0.0
                } else {
                    0.2 * g.spacing * (1.3 * o[0] + 0.7 * o[2] + 0.4 * o[1]).sin()
                }
            });
            let third = if dim == Dimension::Three { 1.0 } else { 0.0 };
            let k = [2.0, -3.0 * third, 5.0];
            // p_i = 0, so the uniform part p_i S_vec_i vanishes and the gradient is its difference part.
            let p: Vec<f64> = xs
                .iter()
                .map(|x| dot(&k, &[x[0] - xs[0][0], x[1] - xs[0][1], x[2] - xs[0][2]]))
                .collect();
            let grad = |form| {
                gradient_with(
                    &g,
                    &pairs,
                    &xs[0],
                    &xs,
                    p[0],
                    &p,
                    false,
                    SelfTerm::Signed,
                    form,
                )
                .map(|c| c / g.volume)
            };
            let (paper, renorm) = (grad(GradientForm::Paper), grad(GradientForm::Renormalized));
            let err = |v: [f64; 3]| (0..3).map(|d| (v[d] - k[d]).abs()).fold(0.0, f64::max);
            // To the single-precision storage of the pairs.
            assert!(
                err(renorm) < 1e-5,
                "{dim:?}: renormalised {renorm:?}, k {k:?}"
            );
            // The paper's difference part is not exact on this layout (the test has teeth).
            assert!(err(paper) > 1e-2, "{dim:?}: paper {paper:?}, k {k:?}");
            // On the undisturbed lattice both forms agree (M_i = V I there).
            let (xl, pl) = lattice_pairs(&g);
            let q: Vec<f64> = xl.iter().map(|x| 1.0 + dot(&k, x)).collect();
            let a = gradient(&g, &pl, &xl[0], &xl, q[0], &q, false);
            let b = gradient_with(
                &g,
                &pl,
                &xl[0],
                &xl,
                q[0],
                &q,
                false,
                SelfTerm::Signed,
                GradientForm::Renormalized,
            );
            for d in 0..3 {
                assert!(
                    (a[d] - b[d]).abs() < 1e-6 * g.volume * 5.0,
                    "{dim:?}: {a:?} {b:?}"
                );
            }
        }
    }

    /// The renormalised divergence reads tr(A) for u = A x on a crowded layout, where the paper's reads a
    /// traceless shear as a divergence of the order of its rate; on the lattice both agree.
    #[test]
    fn renormalised_divergence_is_exact_for_a_linear_velocity_on_a_crowded_layout() {
        for dim in [Dimension::Three, Dimension::Two] {
            let g = Geometry::new(dim, 0.02, 3.1, AngleFunction::Arcsin);
            let third = if dim == Dimension::Three { 1.0 } else { 0.0 };
            // Traceless: a shear and a plane strain, 1 /s each; in 3D a y part too.
            let a = [
                [1.0, 0.5 * third, 2.0],
                [0.3 * third, -0.4 * third, 0.7 * third],
                [3.0, -0.6 * third, -1.0 + 0.4 * third],
            ];
            let field = |xs: &[[f64; 3]]| -> Vec<[f64; 3]> {
                xs.iter()
                    .map(|x| [0, 1, 2].map(|r| (0..3).map(|c| a[r][c] * (x[c] - xs[0][c])).sum()))
                    .collect()
            };
            let div = |xs: &[[f64; 3]], pairs: &[Pair]| {
                let u = field(xs);
                let renorm = renormalised_divergence(&g, pairs, &xs[0], xs, &u[0], |j| u[j]);
                (divergence(&g, pairs, xs, &u) / g.volume, renorm / g.volume)
            };
            // Every neighbour drawn 10 % towards i along x: M_xx > V.
            let (xs, pairs) = displaced_lattice_pairs(&g, |o| -0.1 * o[0] * g.spacing);
            let (paper, renorm) = div(&xs, &pairs);
            assert!(
                paper.abs() > 0.05,
                "{dim:?}: the layout must matter ({paper})"
            );
            assert!(renorm.abs() < 1e-5, "{dim:?}: renormalised {renorm}");
            let (xl, pl) = lattice_pairs(&g);
            let (paper, renorm) = div(&xl, &pl);
            assert!((paper - renorm).abs() < 1e-6, "{dim:?}: {paper} {renorm}");
        }
    }

    /// The adjoint gradient is -D^T to rounding on a disordered cluster with a free surface: the power of
    /// the pressure forces, -sum_i u_i . G_i(p), equals sum_i p_i D_i(u) for any p and u, so a field the
    /// divergence calls solenoidal takes no work from them. The paper's gradient is not.
    #[test]
    fn adjoint_gradient_is_the_divergence_s_negative_adjoint() {
        for dim in [Dimension::Two, Dimension::Three] {
            let g = Geometry::new(dim, 0.02, 2.1, AngleFunction::Arcsin);
            let third = if dim == Dimension::Three { 1.0 } else { 0.0 };
            // A 4 x 4 (x 4) block of particles jittered by up to 0.3 D: every particle is near a surface.
            let hash = |k: usize| ((k as f64 * 12.9898).sin() * 43758.5453).fract();
            let mut xs = Vec::new();
            for i in 0..4 {
                for j in 0..if dim == Dimension::Three { 4 } else { 1 } {
                    for k in 0..4 {
                        let n = xs.len();
                        let c = [i as f64, j as f64, k as f64];
                        xs.push([0, 1, 2].map(|a| {
                            let jitter = if a == 1 { third } else { 1.0 } * 0.3 * hash(3 * n + a);
                            (c[a] + jitter) * g.spacing
                        }));
                    }
                }
            }
            let pairs: Vec<Vec<Pair>> = (0..xs.len())
                .map(|i| {
                    (0..xs.len())
                        .filter_map(|j| pair(&g, &xs[i], &xs[j], j as u32))
                        .collect()
                })
                .collect();
            let p: Vec<f64> = (0..xs.len())
                .map(|i| 1000.0 * (1.0 + hash(7 * i)))
                .collect();
            let u: Vec<[f64; 3]> = (0..xs.len())
                .map(|i| {
                    [
                        hash(11 * i) - 0.5,
                        third * (hash(13 * i) - 0.5),
                        hash(17 * i) - 0.5,
                    ]
                })
                .collect();
            let power = |form| -> f64 {
                (0..xs.len())
                    .map(|i| {
                        let gi = gradient_with(
                            &g,
                            &pairs[i],
                            &xs[i],
                            &xs,
                            p[i],
                            &p,
                            false,
                            SelfTerm::Signed,
                            form,
                        );
                        -dot(&u[i], &gi)
                    })
                    .sum()
            };
            let work: f64 = (0..xs.len())
                .map(|i| {
                    let d = pressure_row(
                        &g,
                        LaplacianForm::Paper,
                        &pairs[i],
                        0,
                        &xs[i],
                        &xs,
                        &u[i],
                        |j| u[j],
                        |j| Some(j as u32),
                        |_, _| {},
                    );
                    p[i] * d.divergence
                })
                .sum();
            let scale: f64 = (0..xs.len()).map(|i| p[i] * g.area).sum::<f64>() * g.spacing;
            let adjoint = power(GradientForm::Adjoint);
            assert!(
                (adjoint - work).abs() < 1e-6 * scale,
                "{dim:?}: -u.G {adjoint}, p D(u) {work}, scale {scale}"
            );
            let paper = power(GradientForm::Paper);
            assert!(
                (paper - work).abs() > 1e-3 * scale,
                "{dim:?}: the paper's gradient must differ: {paper} against {work}"
            );
        }
    }

    #[test]
    fn bounded_renormalisation_corrects_a_crowded_layout_and_leaves_a_free_surface_alone() {
        for dim in [Dimension::Three, Dimension::Two] {
            let g = Geometry::new(dim, 0.02, 3.1, AngleFunction::Arcsin);
            let third = if dim == Dimension::Three { 1.0 } else { 0.0 };
            let k = [2.0, -3.0 * third, 5.0];
            let grad = |xs: &[[f64; 3]], pairs: &[Pair], form| {
                // p_i = 0: the gradient is its difference part alone.
                let p: Vec<f64> = xs
                    .iter()
                    .map(|x| dot(&k, &[x[0] - xs[0][0], x[1] - xs[0][1], x[2] - xs[0][2]]))
                    .collect();
                gradient_with(
                    &g,
                    pairs,
                    &xs[0],
                    xs,
                    0.0,
                    &p,
                    false,
                    SelfTerm::Signed,
                    form,
                )
                .map(|c| c / g.volume)
            };
            let err = |v: [f64; 3]| (0..3).map(|d| (v[d] - k[d]).abs()).fold(0.0, f64::max);
            // Crowded: every neighbour drawn 10 % towards i along x, so M_xx > V and the paper's
            // difference part over-reads d p / d x; the bounded form corrects it as the full one does.
            let (xs, pairs) = displaced_lattice_pairs(&g, |o| -0.1 * o[0] * g.spacing);
            let bounded = grad(&xs, &pairs, GradientForm::RenormalizedBounded);
            let full = grad(&xs, &pairs, GradientForm::Renormalized);
            assert!(
                err(grad(&xs, &pairs, GradientForm::Paper)) > 0.1,
                "the layout must matter"
            );
            assert!(err(full) < 1e-5, "{dim:?}: full {full:?}");
            assert!(err(bounded) < 1e-5, "{dim:?}: bounded {bounded:?}");
            // A free surface: the neighbours above i removed. Every direction is under-covered, so the
            // full form amplifies the difference part and the bounded one keeps the paper's.
            let (xl, pl) = lattice_pairs(&g);
            let below: Vec<Pair> = pl
                .iter()
                .copied()
                .filter(|q| xl[q.j as usize][2] <= 1e-12)
                .collect();
            let paper = grad(&xl, &below, GradientForm::Paper);
            let bounded = grad(&xl, &below, GradientForm::RenormalizedBounded);
            let full = grad(&xl, &below, GradientForm::Renormalized);
            for d in 0..3 {
                assert!(
                    (bounded[d] - paper[d]).abs() <= 1e-9 * (1.0 + paper[d].abs()),
                    "{dim:?}: bounded {bounded:?}, paper {paper:?}"
                );
            }
            assert!(
                err(full) < err(paper),
                "{dim:?}: full {full:?}, paper {paper:?}"
            );
            assert!(
                err(paper) > 1.0,
                "{dim:?}: the half space must under-read: {paper:?}"
            );
        }
    }

    #[test]
    fn positive_self_term_drops_only_a_negative_uniform_part() {
        let g = Geometry::new(Dimension::Two, 0.02, 3.1, AngleFunction::Arcsin);
        let (xs, pairs) = displaced_lattice_pairs(&g, |o| 0.1 * g.spacing * o[2].cos());
        let p: Vec<f64> = xs.iter().map(|x| 50.0 * x[2] + 3.0 * x[0]).collect();
        let (sv, diff) = gradient_parts(&g, &pairs, &xs[0], &xs, p[0], &p, false);
        assert!(
            sv[0].abs() > 1e-3 * g.area,
            "the layout must have a net S_vec: {sv:?}"
        );
        for pi in [-400.0, 0.0, 400.0] {
            let mut q = p.clone();
            q[0] = pi;
            let signed = gradient_with(
                &g,
                &pairs,
                &xs[0],
                &xs,
                pi,
                &q,
                false,
                SelfTerm::Signed,
                GradientForm::Paper,
            );
            let pos = gradient_with(
                &g,
                &pairs,
                &xs[0],
                &xs,
                pi,
                &q,
                false,
                SelfTerm::Positive,
                GradientForm::Paper,
            );
            let paper = gradient(&g, &pairs, &xs[0], &xs, pi, &q, false);
            let (_, d) = gradient_parts(&g, &pairs, &xs[0], &xs, pi, &q, false);
            for c in 0..3 {
                assert!((signed[c] - paper[c]).abs() <= 1e-12 * (1.0 + paper[c].abs()));
                let want = if pi > 0.0 { paper[c] } else { d[c] };
                assert!(
                    (pos[c] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "p_i {pi}"
                );
            }
        }
        let _ = diff;
    }

    #[test]
    fn close_packed_lattice_has_one_particle_per_volume_and_full_coverage() {
        for dim in [Dimension::Two, Dimension::Three] {
            // One site per D^2 (D^3): the even-index-sum sites of the grid fill half its cells.
            let s = close_packed_steps(dim);
            let cell = match dim {
                Dimension::Two => s[0] * s[2],
                Dimension::Three => s[0] * s[1] * s[2],
            };
            assert!((2.0 * cell - 1.0).abs() < 1e-12, "{dim:?}: {}", 2.0 * cell);
            // The nearest neighbours: 6 at the hexagonal spacing (2/sqrt 3)^(1/2) D, 12 at the fcc
            // 4^(1/3) / sqrt 2 D.
            let offs = lattice_offsets(dim, Lattice::ClosePacked, 3.1);
            let r = |o: &[f64; 3]| (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
            let rmin = offs.iter().map(r).fold(f64::MAX, f64::min);
            let (nearest, want) = match dim {
                Dimension::Two => (6, (2.0 / 3f64.sqrt()).sqrt()),
                Dimension::Three => (12, 4f64.cbrt() / 2f64.sqrt()),
            };
            assert!((rmin - want).abs() < 1e-12, "{dim:?}: {rmin}");
            assert_eq!(offs.iter().filter(|o| r(o) < rmin + 1e-9).count(), nearest);
            // alpha on this lattice gives an interior particle S_i = A and S_vec_i = 0.
            let g =
                Geometry::on_lattice(dim, 0.02, 3.1, AngleFunction::Arcsin, Lattice::ClosePacked);
            let mut xs = vec![[0.0; 3]];
            xs.extend(offs.iter().map(|o| o.map(|c| c * g.spacing)));
            let pairs: Vec<Pair> = (1..xs.len())
                .filter_map(|j| pair(&g, &xs[0], &xs[j], j as u32))
                .collect();
            let cov = pairs.iter().map(|q| q.ds()).sum::<f64>() / g.area;
            assert!((cov - 1.0).abs() < 1e-6, "{dim:?}: S/A = {cov}");
            let sv = coverage_vector(&pairs, &[0.0; 3], &xs);
            assert!(sv.iter().all(|c| c.abs() < 1e-6 * g.area), "{sv:?}");
            // Its alpha differs from the cubic one (the cubic alpha would not cover it exactly).
            let cubic = Geometry::new(dim, 0.02, 3.1, AngleFunction::Arcsin);
            assert!((g.alpha / cubic.alpha - 1.0).abs() > 1e-3, "{dim:?}");
        }
    }

    /// The clipping's scope: everywhere, a negative pressure becomes 0; at the free surface only, only a
    /// fluid row with S_i < A is clipped, and interior fluid and walls keep their sign; unclipped, nothing.
    #[test]
    fn clipping_at_the_free_surface_keeps_interior_and_wall_signs() {
        let g = Geometry::new(Dimension::Two, 0.02, 3.1, AngleFunction::Arcsin);
        let (a, p) = (g.area, -150.0);
        let (surface, interior) = (0.7 * a, 1.02 * a);
        let every = ClipScope::Everywhere;
        let free = ClipScope::FreeSurface;
        for (fluid, cov) in [(true, surface), (true, interior), (false, 0.0)] {
            assert_eq!(kept_pressure(&g, p, true, every, fluid, cov), 0.0);
            assert_eq!(kept_pressure(&g, p, false, free, fluid, cov), p);
            // A positive pressure is never changed.
            assert_eq!(kept_pressure(&g, 42.0, true, free, fluid, cov), 42.0);
        }
        assert_eq!(kept_pressure(&g, p, true, free, true, surface), 0.0);
        assert_eq!(kept_pressure(&g, p, true, free, true, interior), p);
        // Exactly covered (S_i = A): no free-surface term, so not a free-surface row.
        assert_eq!(kept_pressure(&g, p, true, free, true, a), p);
        assert_eq!(kept_pressure(&g, p, true, free, false, 0.0), p);
        // With the walls: a wall is clipped too, interior fluid still keeps its sign.
        let walls = ClipScope::FreeSurfaceAndWalls;
        assert_eq!(kept_pressure(&g, p, true, walls, false, 0.0), 0.0);
        assert_eq!(kept_pressure(&g, p, true, walls, true, surface), 0.0);
        assert_eq!(kept_pressure(&g, p, true, walls, true, interior), p);
    }
}
