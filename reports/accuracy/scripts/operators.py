#!/usr/bin/env python3
"""The discrete operators of fvp (docs/method.md §2-3) as dense matrices, for the spectrum of the projection.

2D only (the x-z plane). For a layout (fluid and wall positions) it builds, over the unknowns (fluid plus
active walls: walls with a fluid particle within r_e), the matrices of

    divergence  D  (unknowns x 2 n_fluid):  D_i(u) = R sum_j (u_j - u_i) . n_ij dS_ij / r_ij
                (a wall row sees only the fluid's motion, walls at rest)
    gradient    G  (2 n_fluid x unknowns):  G_i(p) = sum_j [p_i + lambda_ij (p_j - p_i)] n_ij dS_ij
    Laplacian   L  (unknowns x unknowns):   L_i(p) = sum_j kappa_ij (p_j - p_i) dS_ij - p_i (A - S_i)^+ / R

so that one step's correction is v = v* - (1/V) G L^-1 D v* and the divergence left after it is
(I - M) D v*, M = D G L^-1 / V. The projection removes a divergence mode with eigenvalue mu of M by the
factor (1 - mu): it is exact for mu = 1, leaves the mode for mu = 0 and flips it with growth for mu > 2.

The formulas are those of src/engine/method.rs and src/engine/time_step.rs (pairs within r_e, alpha on the
square lattice, arcsin half-angles); the module checks alpha = 0.5934 and the c factor 1.295 of the docs.
"""
import math

import numpy as np


class Geometry:
    def __init__(self, d, re_over_d=3.1):
        self.d = d
        self.re = re_over_d * d
        self.R = d / math.sqrt(math.pi)
        self.A = 2 * math.pi * self.R
        self.V = d * d
        self.alpha = 1.0
        m = math.ceil(re_over_d)
        s = 0.0
        for i in range(-m, m + 1):
            for k in range(-m, m + 1):
                r = math.hypot(i, k)
                if 0 < r < re_over_d:
                    w = (re_over_d - r) / (re_over_d - 1)
                    s += w * math.asin(min(1.0, (1 / math.sqrt(math.pi)) / r))
        self.alpha = math.pi / s

    def ds(self, r):
        w = (self.re - r) / (self.re - self.d)
        b = np.arcsin(np.minimum(1.0, self.R / r))
        return np.where(r < self.re, 2 * self.alpha * self.R * w * b, 0.0)


def pairs(g, x):
    """All pairs (i, j), i != j, within r_e of the 2D points x (n x 2): i, j, r, n_ij, dS_ij."""
    diff = x[None, :, :] - x[:, None, :]
    r = np.sqrt((diff ** 2).sum(-1))
    i, j = np.nonzero((r < g.re) & (r > 0))
    rr = r[i, j]
    n = diff[i, j] / rr[:, None]
    return i, j, rr, n, g.ds(rr)


class Operators:
    """D, G, L of a layout. `fluid` (n_f x 2) and `walls` (n_w x 2) positions; walls include the gate."""

    def __init__(self, g, fluid, walls, kappa="paper", lam="paper", gradient="paper", walls_mode="paper",
                 divergence="no_slip", tank=None, n_gate=0, rho=1000.0, grav=9.81):
        """gradient "renormalized", walls_mode "extrapolated" (= "neumann") and divergence "free_slip" are the
        options of docs/method.md §6 (src/engine/method.rs `renormalise`, time_step/pressure.rs
        `extrapolated_wall_row` and `slip_velocity`). free_slip needs `tank` = (inner length, inner height)
        of an open tank; the last `n_gate` rows of `walls` are the gate."""
        self.g = g
        if walls_mode == "extrapolated":
            walls_mode = "neumann"
        nf = len(fluid)
        x = np.vstack([fluid, walls])
        isf = np.arange(len(x)) < nf
        i, j, r, n, ds = pairs(g, x)
        # Active walls: a wall with a fluid pair.
        active = isf.copy()
        active[i[isf[j] & ~isf[i]]] = True
        # The pairs of the rows that matter: fluid rows, active-wall rows.
        keep = active[i]
        i, j, r, n, ds = i[keep], j[keep], r[keep], n[keep], ds[keep]
        unk = -np.ones(len(x), int)
        unk[active] = np.arange(active.sum())
        self.nu = int(active.sum())
        self.nf = nf
        self.x = x[active]
        self.is_fluid = isf[active]
        nu = self.nu
        # Coverage over all pairs of the row (fluid rows: all neighbours are unknowns anyway).
        S = np.zeros(len(x))
        np.add.at(S, i, ds)
        Svec = np.zeros((len(x), 2))
        np.add.at(Svec, i, n * ds[:, None])
        self.S = S[active]
        self.Svec = Svec[active]
        # Laplacian: pairs with unknowns; free-surface term on fluid rows.
        kap = 1 / r if kappa == "paper" else 2 * g.R / r ** 2
        both = active[j]
        L = np.zeros((nu, nu))
        w = kap * ds
        np.add.at(L, (unk[i[both]], unk[j[both]]), w[both])
        np.add.at(L, (unk[i[both]], unk[i[both]]), -w[both])
        fs = np.maximum(g.A - S, 0) / g.R
        fl = np.nonzero(isf)[0]
        L[unk[fl], unk[fl]] -= fs[fl]
        # Right-hand side of the rows that is not a divergence (rho/dt D v* is added by the caller).
        self.extra = np.zeros(nu)
        self.neumann = walls_mode == "neumann"
        if self.neumann:
            # Wall rows: p_w = sum_j w (p_j + rho g (z_j - z_w)) / sum_j w over the fluid neighbours j,
            # w = kappa dS: the row  sum_j w (p_j - p_w) = -rho g sum_j w (z_j - z_w)  (as L p = rhs).
            wr = np.nonzero(~isf[np.arange(len(x))] & active)[0]
            L[unk[wr], :] = 0.0
            wf = (~isf[i]) & isf[j]
            np.add.at(L, (unk[i[wf]], unk[j[wf]]), w[wf])
            np.add.at(L, (unk[i[wf]], unk[i[wf]]), -w[wf])
            dz = x[j[wf], 1] - x[i[wf], 1]
            np.add.at(self.extra, unk[i[wf]], -rho * grav * w[wf] * dz)
            # Fluid rows keep their pairs with walls; the matrix is symmetric again.
        self.L = L
        self.surface = np.where(self.is_fluid, fs[active], 0.0)
        # Divergence: unknown rows x fluid velocity components (x, z).
        Dm = np.zeros((nu, 2 * nf))
        c = g.R * ds / r
        # + u_j . n  for fluid j (any row)
        fj = isf[j]
        for k in range(2):
            np.add.at(Dm, (unk[i[fj]], 2 * j[fj] + k), c[fj] * n[fj, k])
        # - u_i . n for fluid rows i (over all neighbours; walls at rest)
        fi = isf[i]
        if divergence == "free_slip":
            # time_step/pressure.rs `slip_velocity`: a tank wall j moves with u_i less the components along
            # the axes on which it lies outside the tank (x < 0 or x > length; z < 0, the tank open), the
            # gate with u_i less its x component; so (u_j - u_i) . n keeps -u_i,k n_k only for those axes.
            tx = tank[0]
            xo = x[:, 0]
            isgate = np.zeros(len(x), bool)
            if n_gate:
                isgate[len(x) - n_gate:] = True
            out_x = (~isf) & (isgate | (xo < 0) | (xo > tx))
            out_z = (~isf) & (~isgate) & (x[:, 1] < 0)
            keep_k = [isf[j] | out_x[j], isf[j] | out_z[j]]
        else:
            keep_k = [np.ones(len(i), bool)] * 2
        for k in range(2):
            sel = fi & keep_k[k]
            np.add.at(Dm, (unk[i[sel]], 2 * i[sel] + k), -c[sel] * n[sel, k])
        if walls_mode == "neumann":
            Dm[~isf[active]] = 0.0
        self.D = Dm
        # Gradient: fluid rows x unknown pressures.
        lamv = g.R / r
        if lam == "clamp":
            lamv = np.minimum(lamv, 1.0)
        Gm = np.zeros((2 * nf, nu))
        for k in range(2):
            # p_j part
            np.add.at(Gm, (2 * i[fi] + k, unk[j[fi]]), lamv[fi] * n[fi, k] * ds[fi])
            if gradient == "paper":
                np.add.at(Gm, (2 * i[fi] + k, unk[i[fi]]), (1 - lamv[fi]) * n[fi, k] * ds[fi])
            elif gradient == "adjoint":
                # -D^T: lambda (p_i + p_j), antisymmetric pair forces
                np.add.at(Gm, (2 * i[fi] + k, unk[i[fi]]), lamv[fi] * n[fi, k] * ds[fi])
            elif gradient in ("renormalized", "renormalized_bounded"):
                # method.rs `gradient_with` / `renormalise`: p_i S_vec_i + V M_i^-1 sum_j lambda (p_j - p_i)
                # n dS, M_i = sum_j R n n^T dS over all of i's pairs; the p_j part is renormalised below.
                np.add.at(Gm, (2 * i[fi] + k, unk[i[fi]]), -lamv[fi] * n[fi, k] * ds[fi])
            elif gradient == "difference":
                # p_i taken out of the difference: lambda (p_j - p_i) only
                np.add.at(Gm, (2 * i[fi] + k, unk[i[fi]]), -lamv[fi] * n[fi, k] * ds[fi])
        if gradient in ("renormalized", "renormalized_bounded"):
            Mi = np.zeros((len(x), 2, 2))
            np.add.at(Mi, i[fi], g.R * ds[fi, None, None] * n[fi, :, None] * n[fi, None, :])
            if gradient == "renormalized_bounded":
                # method.rs `renormalise_bounded`: M_i's eigenvalues raised to at least V.
                lam_m, vec_m = np.linalg.eigh(Mi[:nf])
                inv = np.einsum("fak,fk,fbk->fab", vec_m, g.V / np.maximum(lam_m, g.V), vec_m)
                rows = Gm.reshape(nf, 2, nu)
                Gm = np.einsum("fab,fbu->fau", inv, rows).reshape(2 * nf, nu)
            for f in range(nf if gradient == "renormalized" else 0):
                m = Mi[f]
                det = m[0, 0] * m[1, 1] - m[0, 1] ** 2
                if det > 1e-3 * g.V * g.V:
                    Gm[2 * f:2 * f + 2] = g.V * np.linalg.solve(m, Gm[2 * f:2 * f + 2])
            # the uniform part, not renormalised
            for k in range(2):
                Gm[2 * np.arange(nf) + k, unk[:nf]] += Svec[:nf, k]
        self.G = Gm

    def projection(self):
        """M = D G L^-1 / V."""
        return self.D @ self.G @ np.linalg.inv(self.L) / self.g.V

    def where(self, vec):
        """Share of |vec|^2 on fluid interior rows, fluid surface rows (free-surface term > 0.05 A / R),
        wall rows."""
        a = np.abs(vec) ** 2
        a = a / a.sum()
        surf = self.is_fluid & (self.surface > 0.05 * self.g.A / self.g.R)
        inner = self.is_fluid & ~surf
        return a[inner].sum(), a[surf].sum(), a[~self.is_fluid].sum()


def lattice_check():
    g = Geometry(1.0)
    assert abs(g.alpha - 0.5934) < 5e-5, g.alpha
    m = 4
    pts = np.array([[i, k] for i in range(-m, m + 1) for k in range(-m, m + 1) if 0 < math.hypot(i, k) < 3.1],
                   float)
    r = np.hypot(pts[:, 0], pts[:, 1])
    ds = g.ds(r)
    assert abs(ds.sum() / g.A - 1) < 1e-12
    c = (r * ds).sum() / (2 * g.R * g.A)
    assert abs(c - 1.295) < 1e-3, c
    return g.alpha, c


if __name__ == "__main__":
    print("alpha, c:", lattice_check())
