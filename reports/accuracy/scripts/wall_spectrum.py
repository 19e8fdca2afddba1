#!/usr/bin/env python3
"""The fluid's signed pressure beside the wall sensors in time, and its spectrum (Hypothesis 21's second
part): is the pressure next to the wall a step-to-step oscillation whose size grows as dt shrinks?

    target/release/examples/projection_residual reports/accuracy/cases/erbs10_2e-4_clip.toml runs/accuracy/wf_erbs10_2e-4 --seed 1
    (the same for 1e-4 and 5e-5)
    python3 reports/accuracy/scripts/wall_spectrum.py LABEL=DIR [LABEL=DIR ...] [--window T0 T1]

DIR/wall_fluid.csv is the research loop's: every step, the mean pressure of the fluid within 1.5 D of
each wall sensor's centre, as solved (signed) and as kept after the clipping. Over the window (default
0.45-0.60 s, after the impact) and the steps with fluid there, for sensors 1-3: the mean signed and kept
pressure, the share of steps whose signed mean is negative, the step-to-step part (RMS of
s_n - (s_(n-1) + s_(n+1)) / 2), and the share of the signed series' variance (its mean removed) in four
frequency bands, the highest being the top half below the step's Nyquist frequency 1 / (2 dt).
"""
import csv
import sys

import numpy as np

args = sys.argv[1:]
window = (0.45, 0.60)
if "--window" in args:
    k = args.index("--window")
    window = (float(args[k + 1]), float(args[k + 2]))
    del args[k:k + 3]
print(f"Window {window[0]}-{window[1]} s. Pressures in Pa; bands in Hz, share of the variance.\n")
print("| run | sensor | dt, s | signed mean | kept mean | kept - signed | steps signed < 0 | signed std | step-to-step RMS | "
      "0-50 | 50-500 | 500-f_N/2 | f_N/2-f_N |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for arg in args:
    label, d = arg.split("=", 1)
    rows = list(csv.DictReader(open(f"{d}/wall_fluid.csv")))
    t = np.array([float(r["time_s"]) for r in rows])
    dt = float(rows[-1]["dt_s"])
    for k in (1, 2, 3):
        s = np.array([float(r[f"signed_sensor{k}_Pa"]) for r in rows])
        kept = np.array([float(r[f"kept_sensor{k}_Pa"]) for r in rows])
        n = np.array([int(r[f"count_sensor{k}"]) for r in rows])
        m = (t >= window[0]) & (t <= window[1]) & (n > 0)
        if m.sum() < 16:
            continue
        sw, kw = s[m], kept[m]
        osc = sw[1:-1] - 0.5 * (sw[:-2] + sw[2:])
        x = sw - sw.mean()
        f = np.fft.rfftfreq(len(x), dt)
        pw = np.abs(np.fft.rfft(x)) ** 2
        pw[0] = 0.0
        fn = 0.5 / dt
        bands = [(0, 50), (50, 500), (500, fn / 2), (fn / 2, fn + 1)]
        share = [pw[(f >= a) & (f < b)].sum() / pw.sum() for a, b in bands]
        print(f"| {label} | {k} | {dt:.0e} | {sw.mean():.0f} | {kw.mean():.0f} | {kw.mean() - sw.mean():+.0f} | "
              f"{100 * (sw < 0).mean():.0f} % | {sw.std():.0f} | {np.sqrt(np.mean(osc ** 2)):.0f} | "
              + " | ".join(f"{v:.2f}" for v in share) + " |")
