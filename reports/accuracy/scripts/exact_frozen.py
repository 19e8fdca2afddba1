#!/usr/bin/env python3
"""Would an exact projection remove the divergence the case's projection leaves (Hypothesis 21)? On one
snapshot of a 2D run, with the case's operators (operators.py: the bounded renormalised gradient,
extrapolated walls, free-slip divergence): v* = v - g dt, then
  compact: L p = (rho / dt) D v* + e           (the case's solve: the paper's Laplacian)
  exact:   (D G / V) p = (rho / dt) D v* + e   in the fluid rows, the walls' extrapolation rows kept,
           solved in least squares (the divergence of the gradient itself, a two-ring stencil).
For each: the divergence left after one projection (RMS over interior / free-surface fluid rows, 1/s),
the mean pressure of the fluid within 1.5 D of the sensors at 3, 15 and 30 mm on the far wall, the
largest |p|, and the relative residual of the exact system.

    fvp --threads 1 simulate reports/accuracy/cases/erbs10_1e-4_clip.toml -o /tmp/erbs10_snap
    python3 reports/accuracy/scripts/exact_frozen.py /tmp/erbs10_snap/run.h5 INDEX [D]
"""
import sys

import numpy as np

import operators as op
import spectrum as s

path, idx = sys.argv[1], int(sys.argv[2])
D = float(sys.argv[3]) if len(sys.argv) > 3 else 0.01
fl, v, w, t, dt = s.snapshot_state(path, idx)
g = op.Geometry(D)
tank_x = float(w[:, 0].max()) - 2.5 * D
o = op.Operators(g, fl, w, gradient="renormalized_bounded", walls_mode="extrapolated", divergence="free_slip",
                 tank=(tank_x, 0.6))
rho = 1000.0
u = v.copy()
u[:, 1] -= 9.81 * dt
u = u.reshape(-1)
rhs = rho / dt * (o.D @ u) + o.extra
A = o.L.copy()
DG = o.D @ o.G / g.V
A[o.is_fluid] = DG[o.is_fluid]
p_c = np.linalg.solve(o.L, rhs)
p_e, *_ = np.linalg.lstsq(A, rhs, rcond=None)
res_e = np.linalg.norm(A @ p_e - rhs) / np.linalg.norm(rhs)
surf = o.is_fluid & (o.surface > 0.05 * g.A / g.R)
inner = o.is_fluid & ~surf
rms = lambda a, m: float(np.sqrt(np.mean(a[m] ** 2))) / g.V
print(f"snapshot {idx}, t = {t:.3f} s, dt = {dt}: {o.nf} fluid, {o.nu - o.nf} active walls; "
      f"exact system's relative residual {res_e:.1e}")
print(f"D(v*): interior {rms(o.D @ u, inner):.3f}, surface {rms(o.D @ u, surf):.3f} 1/s")
xf = o.x[o.is_fluid]
for name, p in (("compact", p_c), ("exact", p_e)):
    un = u - dt / (rho * g.V) * (o.G @ p)
    dn = o.D @ un
    pf = p[o.is_fluid]
    near = []
    for z in (0.003, 0.015, 0.030):
        m = np.hypot(xf[:, 0] - tank_x, xf[:, 1] - z) <= 1.5 * D
        near.append(f"{pf[m].mean():.0f}" if m.any() else "-")
    print(f"{name:8s}: left interior {rms(dn, inner):.3f}, surface {rms(dn, surf):.3f} 1/s; fluid beside "
          f"sensors 1-3 {' / '.join(near)} Pa; max |p| fluid {np.abs(pf).max():.0f} Pa, walls "
          f"{np.abs(p[~o.is_fluid]).max():.0f} Pa; |v| change max {np.abs(un - u).max():.3f} m/s")
