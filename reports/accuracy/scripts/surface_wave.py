#!/usr/bin/env python3
"""What grows in still water after 2 s (Hypothesis 16): the mode's place, wavelength and frequency.

    surface_wave.py RUN_DIR [RUN_DIR ...]     each holding the relax.h5 and relax.json of `fvp relax`

For each run: the largest fluid speed in the windows 0.5-2, 2-4, 4-6, 6-8, 8-10 s; the growth rate of the
kinetic energy (a line through the logarithm of its 0.25 s maxima over 2-8 s); from the last snapshot the
RMS speed of the top row (the particles with no other within 1.5 D more than D/2 above them), of the rest
within 3 D of the surface and of the water deeper than 10 D; the surface's RMS elevation and the dominant
wavelengths of the top row's vertical velocity along x (interpolated every D/2, Fourier transformed); and the dominant frequencies of the kinetic energy and of the fitted
bottom pressure over 5-10 s above 1 Hz (below it, the growth itself). A deep-water gravity wave of wavelength lambda has f = sqrt(g / (2 pi lambda)).
"""
import json
import os
import sys

import h5py
import numpy as np

G = 9.81


def peaks(y, dx, n=3, above=0.0):
    """The n strongest frequencies of y (sampled every dx) above `above`, strongest first."""
    y = (y - y.mean()) * np.hanning(len(y))
    amp = np.abs(np.fft.rfft(y))
    freq = np.fft.rfftfreq(len(y), dx)
    amp[freq <= above] = 0.0
    order = np.argsort(amp)[::-1][:n]
    return [freq[i] for i in order]


def analyse(run):
    with open(os.path.join(run, "relax.json")) as f:
        meta = json.load(f)
    d = meta["spacing_m"]
    h = h5py.File(os.path.join(run, "relax.h5"), "r")
    t = h["series/time"][:]
    ke = h["series/kinetic_energy"][:]
    speed = h["series/max_speed"][:]
    windows = [(0.5, 2), (2, 4), (4, 6), (6, 8), (8, 10)]
    vmax = [speed[(t >= a) & (t < b)].max() if ((t >= a) & (t < b)).any() else np.nan for a, b in windows]
    starts = np.arange(2.0, min(8.0, t.max() - 0.25), 0.25)
    growth = np.nan
    if len(starts) > 4:
        km = [ke[(t >= a) & (t < a + 0.25)].max() for a in starts]
        growth = np.polyfit(starts, np.log(km), 1)[0]

    s = h["Step#0"]
    fluid = s["kind"][:] == 0
    x, z = s["x"][:][fluid], s["z"][:][fluid]
    v = s["vectors/velocity"][:][fluid]
    sp = np.linalg.norm(v, axis=1)
    # the surface: particles with no fluid particle within 1.5 D that is more than D/2 higher
    near = np.abs(x[:, None] - x[None, :]) < 1.5 * d
    above = (z[None, :] - z[:, None]) > 0.5 * d
    top_row = ~np.any(near & above & (np.hypot(x[:, None] - x[None, :], z[:, None] - z[None, :]) < 1.5 * d), axis=1)
    xs, zs, ws = x[top_row], z[top_row], v[top_row, 2]
    order = np.argsort(xs)
    grid = np.arange(xs.min(), xs.max(), d / 2)
    elevation = np.interp(grid, xs[order], zs[order])
    upward = np.interp(grid, xs[order], ws[order])
    surface_z = np.interp(x, xs[order], zs[order])
    depth = surface_z - z
    def rms(m):
        return np.sqrt(np.mean(sp[m] ** 2)) if m.any() else np.nan

    layers = (rms(top_row), rms(~top_row & (depth < 3 * d)), rms(depth > 10 * d))
    lam = [1.0 / k / d for k in peaks(upward, d / 2) if k > 0]
    m = (t >= 5) & (t <= 10)
    fke = peaks(ke[m], t[1] - t[0], above=1.0) if m.sum() > 100 else []
    fpb = peaks(h["series/fit_bottom_pressure"][:][m], t[1] - t[0], above=1.0) if m.sum() > 100 else []
    return meta, d, vmax, growth, layers, elevation.std() / d, lam, fke, fpb


def main(runs):
    print("| run | D, mm | dt, s | largest speed 0.5-2 / 2-4 / 4-6 / 6-8 / 8-10 s, m/s | KE growth, 1/s "
          "| RMS speed: top row / 0.5-3 D / below 10 D, m/s | surface RMS, D | wavelengths, D "
          "| KE / bottom-pressure frequencies 5-10 s, Hz | gravity wave f at the first wavelength, Hz |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run in runs:
        meta, d, vmax, growth, layers, srms, lam, fke, fpb = analyse(run)
        dt = meta["measures"].split("dt = ")[1].split(" s")[0] if "dt = " in meta["measures"] else "?"
        fg = np.sqrt(G / (2 * np.pi * lam[0] * d)) if lam else np.nan
        print(f"| {os.path.basename(os.path.normpath(run))} | {1000 * d:.0f} | {dt} | "
              + " / ".join(f"{u:.4f}" for u in vmax)
              + f" | {growth:.2f} | " + " / ".join(f"{u:.4f}" for u in layers)
              + f" | {srms:.3f} | " + ", ".join(f"{u:.1f}" for u in lam)
              + " | " + ", ".join(f"{u:.1f}" for u in fke) + " / " + ", ".join(f"{u:.1f}" for u in fpb)
              + f" | {fg:.1f} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
