#!/usr/bin/env python3
"""The reachable source on frozen states (Hypothesis 22). On snapshots of a 2D run, with the case's
operators (operators.py: the bounded renormalised gradient, extrapolated walls, free-slip divergence):

  A = (D G / V) L^-1, the divergence a source's compact-Laplacian pressure removes, per unit of source.
  A ~ 1 where the gradient reaches the source, ~ 0 in the near-null space of D G; the case's projection
  leaves (1 - A) of the divergence per step, the reachable source (1 - A^2), which amplifies where
  A > sqrt(2).

For the first snapshot: the spectrum of A and where its largest eigenvalues' modes lie. For each
snapshot: the divergence left in the interior, the largest |p|, the share of negative fluid pressures and
the mean fluid pressure within 1.5 D of the sensors at 3, 15 and 30 mm on the far wall (signed / kept),
for the case's pressure L^-1 b, the reachable one L^-1 A b, and the pressure of the parameter-free
rational filter L^-1 A (2 A^2 - 2 A + 1)^-1 b, whose residual (1 - A)^2 / (A^2 + (1 - A)^2) never
exceeds 1.

    fvp --threads 1 simulate reports/accuracy/cases/erbs10_1e-4_clip.toml -o /tmp/erbs10_snap
    python3 reports/accuracy/scripts/reachable_frozen.py /tmp/erbs10_snap/run.h5 FIRST LAST [D]
"""
import sys

import numpy as np

import spectrum as s

path, first, last = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
D = float(sys.argv[4]) if len(sys.argv) > 4 else 0.01
for idx in range(first, last + 1):
    c = s.CaseProjection(path, idx, D)
    o, g, rhs, t, tank_x = c.o, c.g, c.rhs, c.t, c.tank_x
    Ad = c.realised
    Linv = np.linalg.inv(o.L)
    A = Ad @ Linv
    if idx == first:
        ev, vec = np.linalg.eig(Linv @ Ad)
        re = ev.real
        print(f"snapshot {idx}, t = {t:.3f} s: {len(ev)} eigenvalues of A, |Im| <= {np.abs(ev.imag).max():.3f}")
        edges = [-np.inf, 0.0, 0.1, 0.5, 0.9, 1.1, np.sqrt(2.0), 2.0, np.inf]
        print("  Re in " + ", ".join(f"[{a:.2f}, {b:.2f}): {int(np.sum((re >= a) & (re < b)))}"
                                     for a, b in zip(edges[:-1], edges[1:])))
        for k in np.argsort(-re)[:4]:
            m = np.abs(vec[:, k])
            top = np.argsort(-m)[:2]
            share = np.sum(m[np.argsort(-m)[:4]] ** 2) / np.sum(m ** 2)
            gap = np.linalg.norm(o.x[top[0]] - o.x[top[1]])
            print(f"  A = {re[k]:.3f}: mostly ({share:.0%} in 4 rows) at x = {o.x[top[0], 0]:.3f} m, "
                  f"z = {o.x[top[0], 1]:.3f} m (the far wall at {tank_x:.3f} m), its two largest rows "
                  f"{gap / D:.2f} D apart, fluid {bool(o.is_fluid[top[0]])} / {bool(o.is_fluid[top[1]])}")
    inner = c.inner
    sources = {
        "case": rhs,
        "reachable": A @ rhs,
        "rational": np.linalg.solve(2 * A @ A - 2 * A + np.eye(len(rhs)), A @ rhs),
    }
    for name, b in sources.items():
        p = Linv @ b
        left = o.D @ c.corrected(p)
        pf = p[o.is_fluid]
        near = [f"{q.mean():.0f} / {np.maximum(q, 0).mean():.0f}" if q is not None else "-"
                for q in c.beside_sensors(p)]
        print(f"{idx} t = {t:.2f} s {name:9s}: left {np.sqrt(np.mean(left[inner] ** 2)) / g.V:.3f} 1/s, "
              f"max |p| {np.abs(pf).max():.0f} Pa, negative {np.mean(pf < 0):.3f}; beside sensors 1-3 "
              + ", ".join(near) + " Pa")
