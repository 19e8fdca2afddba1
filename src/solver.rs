//! The pressure system: a sparse symmetric positive-definite matrix (the negated Laplacian of eq. 6) and a
//! Jacobi-preconditioned conjugate-gradient solver written for it — warm-started from the last pressure,
//! with a parallel matrix-vector product and deterministic (fixed-order) reductions.

use rayon::prelude::*;

/// A symmetric matrix stored as its diagonal and its off-diagonal part (both triangles) in padded CSR
/// form: row i's entries are `start[i]..end[i]` of `col` and `val` (rows may leave unused slots, so that
/// the matrix can be filled in one parallel pass over the neighbour pairs).
#[derive(Debug, Clone, Default)]
pub struct SymMatrix {
    pub diag: Vec<f64>,
    pub start: Vec<usize>,
    pub end: Vec<usize>,
    pub col: Vec<u32>,
    pub val: Vec<f64>,
}

const CHUNK: usize = 1024;

impl SymMatrix {
    pub fn n(&self) -> usize {
        self.diag.len()
    }

    /// A matrix from plain CSR offsets (`offsets[i]..offsets[i + 1]` is row i).
    pub fn from_csr(
        diag: Vec<f64>,
        offsets: Vec<usize>,
        col: Vec<u32>,
        val: Vec<f64>,
    ) -> SymMatrix {
        let end = offsets[1..].to_vec();
        let mut start = offsets;
        start.pop();
        SymMatrix {
            diag,
            start,
            end,
            col,
            val,
        }
    }

    /// y = A x, rows in parallel.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ys)| {
            let base = c * CHUNK;
            for (k, yi) in ys.iter_mut().enumerate() {
                let i = base + k;
                let mut s = self.diag[i] * x[i];
                for e in self.start[i]..self.end[i] {
                    s += self.val[e] * x[self.col[e] as usize];
                }
                *yi = s;
            }
        });
    }

    /// y = A x, returning x . y (fixed-order reduction).
    pub fn mul_dot(&self, x: &[f64], y: &mut [f64]) -> f64 {
        let parts: Vec<f64> = y
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, ys)| {
                let base = c * CHUNK;
                let mut acc = 0.0;
                for (k, yi) in ys.iter_mut().enumerate() {
                    let i = base + k;
                    let mut s = self.diag[i] * x[i];
                    for e in self.start[i]..self.end[i] {
                        s += self.val[e] * x[self.col[e] as usize];
                    }
                    *yi = s;
                    acc += s * x[i];
                }
                acc
            })
            .collect();
        parts.iter().sum()
    }

    /// The largest |A_ij - A_ji| over stored entries, relative to the largest |A_ij| (0 for exact symmetry).
    pub fn asymmetry(&self) -> f64 {
        let csr = self.to_sprs();
        let t = csr.transpose_view().to_csr();
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for (v, (i, j)) in csr.iter() {
            scale = scale.max(v.abs());
            let w = t.get(i, j).copied().unwrap_or(0.0);
            worst = worst.max((v - w).abs());
        }
        if scale > 0.0 {
            worst / scale
        } else {
            0.0
        }
    }

    /// The matrix as a `sprs` CSR matrix (diagonal included), for inspection and tests.
    pub fn to_sprs(&self) -> sprs::CsMat<f64> {
        let n = self.n();
        let mut tri = sprs::TriMat::new((n, n));
        for i in 0..n {
            tri.add_triplet(i, i, self.diag[i]);
            for e in self.start[i]..self.end[i] {
                tri.add_triplet(i, self.col[e] as usize, self.val[e]);
            }
        }
        tri.to_csr()
    }
}

/// Deterministic parallel dot product (fixed chunking, sequential sum of the chunk sums).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let parts: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, Default)]
pub struct SolveStats {
    pub iterations: usize,
    /// ||b - A x|| / ||b|| at the end (0 for b = 0).
    pub residual: f64,
    pub converged: bool,
}

/// Solves A x = b by Jacobi-preconditioned CG from the initial guess in `x`, until the relative residual
/// falls to `tol` or `max_iter` iterations.
pub fn pcg(a: &SymMatrix, b: &[f64], x: &mut [f64], tol: f64, max_iter: usize) -> SolveStats {
    let n = a.n();
    let bnorm = dot(b, b).sqrt();
    if n == 0 || bnorm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        return SolveStats {
            iterations: 0,
            residual: 0.0,
            converged: true,
        };
    }
    let inv_d: Vec<f64> = a
        .diag
        .par_iter()
        .map(|&d| if d > 0.0 { 1.0 / d } else { 1.0 })
        .collect();
    let mut r = vec![0.0; n];
    a.mul(x, &mut r);
    r.par_iter_mut()
        .zip(b.par_iter())
        .for_each(|(ri, bi)| *ri = bi - *ri);
    let mut z: Vec<f64> = r
        .par_iter()
        .zip(inv_d.par_iter())
        .map(|(a, b)| a * b)
        .collect();
    let mut p = z.clone();
    let mut q = vec![0.0; n];
    let mut rz = dot(&r, &z);
    let mut rnorm = dot(&r, &r).sqrt();
    let target = tol * bnorm;
    let mut it = 0;
    while rnorm > target && it < max_iter {
        // q = A p and p . q in one pass.
        let pq: f64 = a.mul_dot(&p, &mut q);
        if pq <= 0.0 || !pq.is_finite() {
            break; // not positive definite along p: give up and report
        }
        let alpha = rz / pq;
        // x += alpha p; r -= alpha q; z = M^-1 r; and the new r . z, r . r, in one pass.
        let parts: Vec<(f64, f64)> = x
            .par_chunks_mut(CHUNK)
            .zip(r.par_chunks_mut(CHUNK))
            .zip(z.par_chunks_mut(CHUNK))
            .zip(
                p.par_chunks(CHUNK)
                    .zip(q.par_chunks(CHUNK))
                    .zip(inv_d.par_chunks(CHUNK)),
            )
            .map(|(((xs, rs), zs), ((ps, qs), ds))| {
                let (mut rz, mut rr) = (0.0, 0.0);
                for k in 0..xs.len() {
                    xs[k] += alpha * ps[k];
                    rs[k] -= alpha * qs[k];
                    zs[k] = rs[k] * ds[k];
                    rz += rs[k] * zs[k];
                    rr += rs[k] * rs[k];
                }
                (rz, rr)
            })
            .collect();
        let rz_new: f64 = parts.iter().map(|v| v.0).sum();
        rnorm = parts.iter().map(|v| v.1).sum::<f64>().sqrt();
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut()
            .zip(z.par_iter())
            .for_each(|(pi, zi)| *pi = zi + beta * *pi);
        it += 1;
    }
    SolveStats {
        iterations: it,
        residual: rnorm / bnorm,
        converged: rnorm <= target,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2D Poisson-like SPD matrix with a Dirichlet-ish diagonal shift.
    fn grid_matrix(m: usize, shift: f64) -> SymMatrix {
        let n = m * m;
        let (mut diag, mut offsets, mut col, mut val) =
            (vec![0.0; n], vec![0], Vec::new(), Vec::new());
        for i in 0..m {
            for j in 0..m {
                let k = i * m + j;
                let mut d = shift * (1.0 + (k % 7) as f64 * 0.1);
                for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (ii, jj) = (i as i64 + di, j as i64 + dj);
                    if ii >= 0 && jj >= 0 && (ii as usize) < m && (jj as usize) < m {
                        col.push((ii as usize * m + jj as usize) as u32);
                        val.push(-1.0);
                        d += 1.0;
                    }
                }
                diag[k] = d;
                offsets.push(col.len());
            }
        }
        SymMatrix::from_csr(diag, offsets, col, val)
    }

    #[test]
    fn cg_matches_direct_solve() {
        let a = grid_matrix(12, 0.05);
        assert_eq!(a.asymmetry(), 0.0);
        let n = a.n();
        let b: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let mut x = vec![0.0; n];
        let st = pcg(&a, &b, &mut x, 1e-12, 1000);
        assert!(st.converged, "{st:?}");
        let dense = a.to_sprs().to_dense();
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| dense[[i, j]]);
        let want = m
            .cholesky()
            .expect("SPD")
            .solve(&nalgebra::DVector::from_vec(b.clone()));
        let err = (0..n).map(|i| (x[i] - want[i]).abs()).fold(0.0, f64::max);
        let scale = want.amax();
        assert!(err < 1e-9 * scale, "max error {err} (scale {scale})");
        // Warm start from the solution converges at once.
        let st2 = pcg(&a, &b, &mut x, 1e-10, 1000);
        assert!(st2.iterations <= 1, "{st2:?}");
    }

    #[test]
    fn zero_rhs_gives_zero() {
        let a = grid_matrix(4, 1.0);
        let mut x = vec![3.0; a.n()];
        let st = pcg(&a, &vec![0.0; a.n()], &mut x, 1e-10, 10);
        assert!(st.converged && x.iter().all(|&v| v == 0.0));
    }
}
