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

import spectrum as s

path, idx = sys.argv[1], int(sys.argv[2])
D = float(sys.argv[3]) if len(sys.argv) > 3 else 0.01
c = s.CaseProjection(path, idx, D)
o, g, u, rhs, t, dt = c.o, c.g, c.u, c.rhs, c.t, c.dt
A = c.realised
p_c = np.linalg.solve(o.L, rhs)
p_e, *_ = np.linalg.lstsq(A, rhs, rcond=None)
res_e = np.linalg.norm(A @ p_e - rhs) / np.linalg.norm(rhs)
surf, inner = c.surf, c.inner
rms = lambda a, m: float(np.sqrt(np.mean(a[m] ** 2))) / g.V
print(f"snapshot {idx}, t = {t:.3f} s, dt = {dt}: {o.nf} fluid, {o.nu - o.nf} active walls; "
      f"exact system's relative residual {res_e:.1e}")
print(f"D(v*): interior {rms(o.D @ u, inner):.3f}, surface {rms(o.D @ u, surf):.3f} 1/s")
for name, p in (("compact", p_c), ("exact", p_e)):
    un = c.corrected(p)
    dn = o.D @ un
    pf = p[o.is_fluid]
    near = [f"{q.mean():.0f}" if q is not None else "-" for q in c.beside_sensors(p)]
    print(f"{name:8s}: left interior {rms(dn, inner):.3f}, surface {rms(dn, surf):.3f} 1/s; fluid beside "
          f"sensors 1-3 {' / '.join(near)} Pa; max |p| fluid {np.abs(pf).max():.0f} Pa, walls "
          f"{np.abs(p[~o.is_fluid]).max():.0f} Pa; |v| change max {np.abs(un - u).max():.3f} m/s")
