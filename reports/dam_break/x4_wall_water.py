#!/usr/bin/env python3
"""The water at the X4 dam break's far wall and its pressure, from the snapshots of run folders.

    python3 reports/dam_break/x4_wall_water.py LABEL=DIR [LABEL=DIR ...]

Two tables (reports/dam_break/README.md, "X4's 80 mm sensor"). First, at 0.55-0.8 s every 0.05 s (the
nearest snapshot): the fluid volume within 0.1 m of the far wall (particles times D^3) as a mean depth over
that strip, and the mean pressure of the fluid particles at 60-100 mm up in the first two layers. Second,
the fluid's pressure next to the wall averaged over the snapshots of 0.5-0.75 s and over y = 0.05-0.25 m
(the dam spans the tank, so the flow there is the same across it), by distance from the wall and height:
the field the wall's sensors read. The snapshots' pressures are those kept after the solve (clipped at 0
where the case clips).
"""
import sys
from pathlib import Path

import h5py
import numpy as np

from x4_figures import labelled_dirs  # noqa: E402  (the X4 scripts' one command line)

WALL_X = 1.62
DEPTH_Y = 0.30
D = 0.01905
TIMES = [0.55, 0.60, 0.65, 0.70, 0.75, 0.80]
MEAN = (0.5, 0.75)
ACROSS = (0.05, 0.25)
DIST = np.array([0, 1, 2, 3, 4]) * D
HEIGHT = np.array([0.0, 0.04, 0.065, 0.095, 0.13, 0.2])


def snapshots(path):
    """(time, fluid x, y, z, pressure) of every snapshot, in time order."""
    with h5py.File(path, "r") as f:
        steps = sorted((float(f[k].attrs["TimeValue"]), k) for k in f if k.startswith("Step#"))
        for t, key in steps:
            s = f[key]
            fluid = s["kind"][:] == 0
            yield t, *(s[c][:][fluid] for c in ("x", "y", "z", "pressure"))


def main():
    groups = labelled_dirs(__doc__)
    depth, field = [], []
    for label, d in groups:
        snaps = list(snapshots(Path(d) / "run.h5"))
        for t in TIMES:
            tk, x, y, z, p = min(snaps, key=lambda s: abs(s[0] - t))
            strip = x > WALL_X - 0.1
            band = (x > WALL_X - 2 * D) & (z > 0.06) & (z < 0.10)
            depth.append(f"| {label} | {tk:.2f} | {strip.sum() * D**3 / (0.1 * DEPTH_Y) * 1e3:.0f} | "
                         f"{p[band].mean() / 1e3:.2f} |")
        total = np.zeros((len(DIST) - 1, len(HEIGHT) - 1))
        count = np.zeros_like(total)
        for t, x, y, z, p in snaps:
            if not MEAN[0] <= t <= MEAN[1]:
                continue
            sel = (y > ACROSS[0]) & (y < ACROSS[1])
            i = np.digitize(WALL_X - x[sel], DIST) - 1
            j = np.digitize(z[sel], HEIGHT) - 1
            ok = (i >= 0) & (i < total.shape[0]) & (j >= 0) & (j < total.shape[1])
            np.add.at(total, (i[ok], j[ok]), p[sel][ok])
            np.add.at(count, (i[ok], j[ok]), 1)
        mean = total / np.maximum(count, 1) / 1e3
        for a in range(total.shape[0]):
            field.append(f"| {label} | {a}-{a + 1} D | " + " | ".join(f"{v:.2f}" for v in mean[a]) + " |")
    print("| run | t (s) | mean depth within 0.1 m of the wall (mm) | fluid pressure, first two layers, 60-100 mm up (kPa) |")
    print("|---|---|---|---|")
    print("\n".join(depth))
    print()
    cols = " | ".join(f"z {HEIGHT[j] * 1e3:.0f}-{HEIGHT[j + 1] * 1e3:.0f} mm" for j in range(len(HEIGHT) - 1))
    print(f"| run | from the wall | {cols} |")
    print("|---|---|" + "---|" * (len(HEIGHT) - 1))
    print("\n".join(field))


if __name__ == "__main__":
    main()
