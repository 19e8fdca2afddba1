#!/usr/bin/env python3
"""How crowded the fluid is next to the impact wall (Hypothesis 21): M_i / V, M_i = sum_j R n n^T dS_ij over all
pairs (as src/engine/method.rs `moment`), and S_i / A, for the fluid within 3 D of the far wall and below
0.06 m, against the interior of the reservoir, in the snapshots of a 2D `fvp simulate` run.

    fvp --threads 1 simulate reports/accuracy/cases/erbs10_1e-4_clip.toml -o /tmp/erbs10_snap
    python3 reports/accuracy/scripts/crowding.py /tmp/erbs10_snap/run.h5 [D]     # D: 0.01 m
"""
import os
import sys

import h5py
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import operators as op  # noqa: E402

h = h5py.File(sys.argv[1], "r")
D = float(sys.argv[2]) if len(sys.argv) > 2 else 0.01
g = op.Geometry(D)
wall_x = float(h["static"]["x"][()].max()) - 2.5 * D  # the far wall's inner face: three layers behind it
st = h["static"]
w = np.stack([st["x"][()], st["z"][()]], 1)
print("| t, s | fluid next to the wall | M_xx / V mean (max) | M_zz / V mean | S / A | interior M_xx / V, M_zz / V, S / A |")
print("|---|---|---|---|---|---|")
for idx in [44, 46, 48, 50, 55]:
    s = h[f"Step#{idx}"]
    kind = s["kind"][()]
    x = np.stack([s["x"][()], s["z"][()]], 1)
    fl = x[kind == 0]
    allx = np.vstack([fl, w, x[kind != 0]])
    near = np.nonzero((fl[:, 0] > wall_x - 3 * D) & (fl[:, 1] < 0.06))[0]
    far = np.nonzero((fl[:, 0] < 0.5) & (fl[:, 1] < 0.1) & (fl[:, 1] > 0.03))[0]
    if len(near) == 0:
        continue

    def moments(ids):
        out = []
        for i in ids:
            d = allx - fl[i]
            r = np.hypot(d[:, 0], d[:, 1])
            m = (r > 0) & (r < g.re)
            n = d[m] / r[m][:, None]
            ds = g.ds(r[m])
            M = (g.R * ds[:, None, None] * n[:, :, None] * n[:, None, :]).sum(0) / g.V
            out.append((M[0, 0], M[1, 1], ds.sum() / g.A))
        return np.array(out)

    a, b = moments(near), moments(far)
    print(f"| {s.attrs['TimeValue']:.2f} | {len(near)} | {a[:, 0].mean():.3f} ({a[:, 0].max():.3f}) | "
          f"{a[:, 1].mean():.3f} | {a[:, 2].mean():.3f} | {b[:, 0].mean():.3f}, {b[:, 1].mean():.3f}, {b[:, 2].mean():.3f} |")
