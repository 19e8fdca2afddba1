#!/usr/bin/env python3
"""Issue 21's targets, measured and tabulated by one command: reports/accuracy/targets.md.

    python3 reports/accuracy/targets.py [--fvp BIN] [--runs DIR] [--jobs N] [--only GROUP,...] [--tables-only]

(`make accuracy` is this with the repository's folders.) Every run is an `fvp` command on a case file that
this script writes into reports/accuracy/cases/targets/ from the cases in cases/ (so each figure follows the
cases' current defaults; the variants differ only in the keys named in JOBS below). A run whose result file
exists in the runs folder is not run again: delete its folder to rerun it. Groups:

- still:   still water in the paper's tank, no damping, no density term, the dam breaks' methods: 2D at
           D = 20, 10, 5 mm for 10 s, 3D X2 for 10 s and X4 for 3 s (`fvp relax` held to the end time);
- step:    Lobovsky 2D at D = 10 mm, fixed 2e-4, 1e-4, 5e-5 s and Courant 0.2 (5 trials each);
- space2d: Lobovsky 2D at D = 20, 10, 5 mm at the case's own step (5 trials each);
- space3d: Lobovsky 3D at D = 38.1, 25.4, 19.05 mm at the case's own step (5 trials each);
- x4:      the paper's X4 dam break from one relaxed layout, the case's method and paper mode (fixed 1e-4 s),
           with `fvp analyze` and `fvp plot`; the sensor plots and bird's-eye views are copied to
           reports/accuracy/figures/.

The full set takes about four hours of one core per job on this kind of machine (the D = 5 mm trials and
still water, and paper mode's X4 at the fixed step, are the long ones).
"""
import argparse
import concurrent.futures as cf
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(HERE, "scripts"))
from acc import set_key  # noqa: E402

sys.path.insert(0, os.path.join(ROOT, "reports", "dam_break"))
import x4_figures as x4  # noqa: E402

VARIANTS = os.path.join(HERE, "cases", "targets")
FIGURES = os.path.join(HERE, "figures")
OUT = os.path.join(HERE, "targets.md")
TRIALS = 5


def case_path(rel):
    return os.path.join(ROOT, rel)


def variant(name, base, sets):
    """Write VARIANTS/name.toml: `base` (a path under the repository) with `sets` ((section, key, value)
    triples, value a TOML literal, or None to delete the key) applied, and its name replaced."""
    text = open(case_path(base)).read()
    text = re.sub(r'^name = ".*"', f'name = "{name}"', text, count=1, flags=re.M)
    rel = os.path.relpath(os.path.dirname(case_path(base)), VARIANTS)
    text = re.sub(r'^experiment = "(.*)"', lambda m: f'experiment = "{os.path.normpath(os.path.join(rel, m.group(1)))}"',
                  text, flags=re.M)
    for section, key, value in sets:
        if section == "text":
            # A literal replacement, for what set_key cannot reach (an array of tables such as [[water]]).
            assert key in text, f"{base} has no {key!r}"
            text = text.replace(key, value)
        elif value is None:
            text = del_key(text, section, key)
        else:
            text = set_key(text, section, key, value)
    changed = ", ".join(f"'{k}' -> '{v}'" if sec == "text" else f"{sec}.{k}" + (" removed" if v is None else f" = {v}")
                        for sec, k, v in sets) or "nothing"
    text = (f"# Written by reports/accuracy/targets.py from {base}; changed: {changed}.\n"
            "# The comments below are the base case's.\n" + text)
    os.makedirs(VARIANTS, exist_ok=True)
    path = os.path.join(VARIANTS, name + ".toml")
    open(path, "w").write(text)
    return path


def del_key(text, section, key):
    lines = text.split("\n")
    try:
        start = next(i for i, l in enumerate(lines) if l.strip() == f"[{section}]")
    except StopIteration:
        return text
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    lines = [l for i, l in enumerate(lines) if not (start < i < end and re.match(rf"^{key}\s*=", l))]
    return "\n".join(lines)


def fixed(dt):
    return [("time", "policy", '"fixed"'), ("time", "dt_s", repr(dt)), ("time", "courant", None)]


def courant(c):
    return [("time", "policy", '"courant"'), ("time", "courant", repr(c)), ("time", "dt_s", None)]


def method_of(case):
    """The [method] keys of a case in cases/, as (section, key, literal) triples."""
    m = tomllib.load(open(case_path(case), "rb")).get("method", {})
    return [("method", k, json.dumps(v) if isinstance(v, str) else str(v).lower()) for k, v in m.items()]


def still_sets(case_method, end):
    return case_method + [
        ("method", "density_correction", None),
        ("relax", "damping_per_s", None),
        ("relax", "min_time_s", repr(end)),
        ("relax", "end_time_s", repr(end)),
    ]


# (group, job name, kind, base case, overrides). Kinds: relax (held to its end), trials, x4.
CP21 = [("particles", "lattice", '"close_packed"'), ("particles", "effective_radius_over_spacing", "2.1")]
M2 = "cases/lobovsky_h300_2d.toml"
M3 = "cases/dam_break_x4.toml"
STILL = [
    ("still", "still_2d_d20", "relax", "cases/bench/still_water_2d.toml",
     [("particles", "spacing_m", "0.02")] + still_sets(method_of(M2), 10.0)),
    ("still", "still_2d_d10", "relax", "cases/bench/still_water_2d.toml",
     [("particles", "spacing_m", "0.01")] + still_sets(method_of(M2), 10.0)),
    ("still", "still_2d_d5", "relax", "cases/bench/still_water_2d.toml",
     [("particles", "spacing_m", "0.005")] + still_sets(method_of(M2), 10.0)),
    ("still", "still_x2", "relax", "cases/still_water_x2.toml", still_sets(method_of(M3), 10.0)),
    ("still", "still_x4", "relax", "cases/still_water_x4.toml", still_sets(method_of(M3), 3.0)),
]
ADJOINT = [("method", "gradient", '"adjoint"')]
JOBS = STILL + [
    # The lever of Hypothesis 15: a close-packed start and r_e = 2.1 D, otherwise the same still water.
    (group, name + "_cp21", kind, base, sets + CP21) for group, name, kind, base, sets in STILL
] + [
    # Hypothesis 17: the same with the gradient as the divergence's negative adjoint.
    (group, name + "_cp21adj", kind, base, sets + CP21 + ADJOINT) for group, name, kind, base, sets in STILL
] + [
    ("step", "step_d10_2e-4", "trials", M2, fixed(2e-4)),
    ("step", "step_d10_1e-4", "trials", M2, fixed(1e-4)),
    ("step", "step_d10_5e-5", "trials", M2, fixed(5e-5)),
    ("step", "step_d10_c0.2", "trials", M2, courant(0.2)),
    ("space2d", "space2d_d20", "trials", M2, [("particles", "spacing_m", "0.02")]),
    ("space2d", "space2d_d10", "trials", M2, []),
    ("space2d", "space2d_d5", "trials", M2, [("particles", "spacing_m", "0.005")]),
    ("space3d", "space3d_d38.1", "trials", "cases/lobovsky_h300_3d.toml", [("particles", "spacing_m", "0.0381")]),
    ("space3d", "space3d_d25.4", "trials", "cases/lobovsky_h300_3d.toml", [("particles", "spacing_m", "0.0254")]),
    ("space3d", "space3d_d19.05", "trials", "cases/lobovsky_h300_3d.toml",
     [("particles", "spacing_m", "0.01905")]),
    # At 19.05 mm the tank and the water snap to 1.6193 and 0.5906 m, the coarser D to 1.6002 and 0.6096 m:
    # this one gives 19.05 mm the coarser D's geometry, so that only D changes.
    ("space3d", "space3d_d19.05_same", "trials", "cases/lobovsky_h300_3d.toml",
     [("particles", "spacing_m", "0.01905"), ("tank", "length_m", "1.6002"), ("gate", "x_m", "0.6096"),
      ("text", "x_m = [0.0, 0.6]", "x_m = [0.0, 0.6096]"), ("text", "centre_m = [1.61,", "centre_m = [1.6002,")]),
    ("x4", "x4", "x4", M3, []),
]
X4_PAPER = [("method", "wall_pressure", '"paper"'), ("method", "gradient", '"paper"'),
            ("method", "wall_divergence", '"no_slip"'), ("method", "clip_negative_pressure", "true")] + fixed(1e-4)
# The bird's-eye views: the run of the surge, the impact, the run-up and its fall.
X4_VIEWS = [("validation", "snapshot_times_s", "[0.2, 0.4, 0.5, 0.7, 1.0]")]
X4_KEPT = (0.4, 0.5, 0.7)


def run(cmd, log):
    """Runs cmd with its output appended to log; a failed run shows in the tables as its own files say."""
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)


def write_variants(job):
    """The case files of a job, written into VARIANTS: {label: path}."""
    group, name, kind, base, sets = job
    if kind != "x4":
        return {name: variant(name, base, sets)}
    return {"relax": variant("x4_relax", "cases/still_water_x4.toml", []),
            "default": variant("x4_default", base, sets + X4_VIEWS),
            "paper": variant("x4_paper", base, sets + X4_PAPER + X4_VIEWS)}


def do_job(job, fvp, runs):
    group, name, kind, base, sets = job
    out = os.path.join(runs, name)
    os.makedirs(out, exist_ok=True)
    log = os.path.join(out, "targets.log")
    paths = write_variants(job)
    if kind == "relax":
        if not os.path.exists(os.path.join(out, "relax.json")):
            run([fvp, "relax", paths[name], "-o", out, "--threads", "1", "--force"], log)
    elif kind == "trials":
        if not os.path.exists(os.path.join(out, "trials.json")):
            run([fvp, "trials", paths[name], "-n", str(TRIALS), "--threads", "1", "-o", out], log)
    elif kind == "x4":
        relax = os.path.join(out, "relax")
        if not os.path.exists(os.path.join(relax, "relax.h5")):
            run([fvp, "relax", paths["relax"], "-o", relax, "--threads", "1", "--force"], log)
        for label in ("default", "paper"):
            d = os.path.join(out, label)
            if not os.path.exists(os.path.join(d, "analysis.json")):
                run([fvp, "simulate", paths[label], "--from", os.path.join(relax, "relax.h5"), "-o", d, "--force",
                     "--threads", "1"], log)
                run([fvp, "analyze", d], log)
            if not os.path.isdir(os.path.join(d, "plots")):
                run([fvp, "plot", d, "--threads", "1", "--width", "900", "--height", "600"], log)
    return name


# ---------------------------------------------------------------------------------------------- tables


def pct(x):
    return f"{100 * x:+.1f} %"


def still_row(runs, name, end):
    d = os.path.join(runs, name)
    try:
        rj = json.load(open(os.path.join(d, "relax.json")))
    except FileNotFoundError:
        return None
    with h5py.File(os.path.join(d, "relax.h5"), "r") as f:
        t = f["series/time"][()]
        v = f["series/max_speed"][()]
    late = t >= 0.5
    vmax = float(v[late].max()) if late.any() else float("nan")
    tmax = float(t[late][np.argmax(v[late])]) if late.any() else float("nan")
    h = rj["hydrostatic"]
    reached = rj["sim_time_s"] >= end - 1e-6
    err, slope = h["rel_error"], h["slope_rel"] - 1.0
    ok = reached and abs(err) <= 0.005 and abs(slope) <= 0.01 and vmax <= 0.01
    return dict(name=name, spacing=rj["spacing_m"], fluid=rj["particles"]["fluid"], reached=rj["sim_time_s"],
                end=end, err=err, slope=slope, vmax=vmax, tmax=tmax, steps=rj["steps"],
                wall=rj["wall_time_s"], ok=ok, stop=rj["stop_reason"])


def trials(runs, name):
    try:
        return json.load(open(os.path.join(runs, name, "trials.json")))
    except FileNotFoundError:
        return None


def iv(t, probe, metric):
    try:
        i = t["metrics"][probe][metric]["interval"]
        return i["mean"], i["half_width"]
    except (KeyError, TypeError):
        return None


def finished(runs, name):
    """How many trials finished, and which stopped (trials.json's `stopped`)."""
    t = trials(runs, name)
    if t is None:
        return "-"
    stopped = t.get("stopped", [])
    cell = f"{t['count']} of {t['count'] + len(stopped)}"
    for x in stopped:
        reason = x["reason"].split(":")[0]
        cell += f"; trial {x['trial']} stopped at {x['time_s']:.3f} s ({reason})"
    return cell


def steps_and_time(runs, name):
    sj = [json.load(open(f)) for f in sorted(glob.glob(os.path.join(runs, name, "trials", "*", "simulate.json")))]
    if not sj:
        return "-"
    st = [s["steps"] for s in sj]
    w = [s["wall_time_s"] for s in sj]
    return f"{min(st)}-{max(st)} steps, {np.mean(w):.0f} s"


def geometry(runs, name):
    """The snapped tank length and the water's end (the gate's first particle less half a spacing)."""
    try:
        rj = json.load(open(os.path.join(runs, name, "relax.json")))
        with h5py.File(os.path.join(runs, name, "relax.h5"), "r") as f:
            kind = f["Step#0/kind"][()]
            x = f["Step#0/vectors/position"][()][:, 0]
    except (FileNotFoundError, OSError):
        return "-"
    if not (kind == 2).any():
        return f"tank {rj['tank_snapped_m'][0]:.4f} m"
    end = x[kind == 2].min() - rj["spacing_m"] / 2
    return f"tank {rj['tank_snapped_m'][0]:.4f} m, water to {end:.4f} m, water depth {rj['hydrostatic']['depth_m']:.4f} m"


ERRORS = (
    [(f"sensor{k} filtered peak", f"sensor{k}", "peak_error_rel", "%") for k in (1, 2, 3)]
    + [(f"sensor{k} time average", f"sensor{k}", "time_average_rel", "%") for k in (1, 2, 3)]
    + [(f"sensor{k} impulse", f"sensor{k}", "impulse_rel", "%") for k in (1, 2, 3)]
    + [(f"sensor{k} arrival", f"sensor{k}", "arrival_error_s", "ms") for k in (1, 2, 3)]
    + [(f"sensor{k} filtered RMS", f"sensor{k}", "rms_error", "kPa") for k in (1, 2, 3, 4)]
    + [("front RMS", "front", "rms_error", "mm")]
    + [(f"H{k} RMS", f"H{k}", "rms_error", "mm") for k in (1, 2, 3, 4)]
)
SCALE = {"%": 100.0, "ms": 1e3, "kPa": 1e-3, "mm": 1e3}


def fmt_iv(x, unit):
    if x is None:
        return "-"
    s = SCALE[unit]
    return f"{x[0] * s:+.1f} ± {x[1] * s:.1f}" if unit in ("%", "ms") else f"{x[0] * s:.2f} ± {x[1] * s:.2f}"


def space_table(runs, names, labels, extra=()):
    """Errors per D; the verdict over `names` in order. `extra` (name, label) columns are shown beside,
    outside the verdict."""
    names, labels = list(names) + [n for n, _ in extra], list(labels) + [lab for _, lab in extra]
    ts = [trials(runs, n) for n in names]
    k = len(names) - len(extra)
    lines = ["| error against the measurement | " + " | ".join(labels) + " | verdict |",
             "|---" * (len(labels) + 2) + "|",
             "| wall time per trial | " + " | ".join(steps_and_time(runs, n) for n in names) + " | |",
             "| geometry as snapped | " + " | ".join(geometry(runs, n) for n in names) + " | |",
             "| trials finished | " + " | ".join(finished(runs, n) for n in names) + " | |"]
    verdicts = []
    for label, probe, metric, unit in ERRORS:
        xs = [iv(t, probe, metric) for t in ts]
        cells = [fmt_iv(x, unit) for x in xs]
        v = "-"
        if all(x is not None for x in xs[:k]):
            xs_v = xs[:k]
            # Each refinement: the error's size falls, or the two means lie within their half-widths combined.
            ok = all(abs(b[0]) <= abs(a[0]) or abs(b[0] - a[0]) <= a[1] + b[1] for a, b in zip(xs_v, xs_v[1:]))
            v = "falls or within spread" if ok else "**grows beyond spread**"
            verdicts.append(ok)
        lines.append(f"| {label} ({unit}) | " + " | ".join(cells) + f" | {v} |")
    return lines, verdicts


def step_table(runs):
    names = ["step_d10_c0.2", "step_d10_2e-4", "step_d10_1e-4", "step_d10_5e-5", "space2d_d10"]
    labels = ["Courant 0.2", "2e-4 s", "1e-4 s", "5e-5 s", "Courant 0.05 (the case's)"]
    ts = [trials(runs, n) for n in names]
    lines = ["| simulated, against the measurement | " + " | ".join(labels) + " | 1e-4 -> 5e-5 s |",
             "|---" * (len(labels) + 2) + "|",
             "| wall time per trial | " + " | ".join(steps_and_time(runs, n) for n in names) + " | |",
             "| trials finished | " + " | ".join(finished(runs, n) for n in names) + " | |"]
    changes = []
    for k in (1, 2, 3):
        for what, metric in (("filtered peak", "peak_error_rel"), ("impulse", "impulse_rel")):
            xs = [iv(t, f"sensor{k}", metric) for t in ts]
            ch = "-"
            if xs[2] is not None and xs[3] is not None:
                c = (1 + xs[3][0]) / (1 + xs[2][0]) - 1
                changes.append(abs(c))
                ch = pct(c)
            lines.append(f"| sensor{k} {what} (%) | " + " | ".join(fmt_iv(x, "%") for x in xs) + f" | {ch} |")
    return lines, changes


def d5_targets(runs, name="space2d_d5"):
    t = trials(runs, name)
    rows, ok = [], []
    for label, metric, lim, unit in (("filtered peak", "peak_error_rel", 0.25, "%"),
                                     ("time average", "time_average_rel", 0.15, "%"),
                                     ("arrival", "arrival_error_s", 0.005, "ms")):
        for k in (1, 2, 3):
            x = iv(t, f"sensor{k}", metric)
            if x is None:
                rows.append(f"| sensor{k} {label} | - | {lim * SCALE[unit]:g} {unit} | not run |")
                continue
            met = abs(x[0]) <= lim
            ok.append(met)
            rows.append(f"| sensor{k} {label} | {fmt_iv(x, unit)} {unit} | {lim * SCALE[unit]:g} {unit} | "
                        f"{'met' if met else '**missed**'} |")
    return rows, ok


def copy_x4_figures(runs):
    base = os.path.join(runs, "x4")
    out = []
    for label in ("default", "paper"):
        d = os.path.join(base, label)
        try:
            a = json.load(open(os.path.join(d, "analysis.json")))
            s = json.load(open(os.path.join(d, "simulate.json")))
        except FileNotFoundError:
            out.append((label, None, None))
            continue
        out.append((label, a, s))
        plots = os.path.join(d, "plots")
        if os.path.isdir(plots):
            os.makedirs(FIGURES, exist_ok=True)
            # The sensors, and three of the views: the surge before the wall, the impact, the run-up.
            for f in os.listdir(plots):
                view = f.startswith("snapshot_t") and any(abs(float(f[10:-4]) - t) < 0.005 for t in X4_KEPT)
                if f.endswith(".png") and (f.startswith("pressure_") or view):
                    shutil.copy(os.path.join(plots, f), os.path.join(FIGURES, f"x4_{label}_{f}"))
    return out


def x4_table(runs):
    rows = copy_x4_figures(runs)
    names = {"default": "the case's method", "paper": "paper mode"}
    lines = ["| figure | " + " | ".join(names[r[0]] for r in rows) + " |", "|---" * (len(rows) + 1) + "|"]
    figs = {}
    for label, a, s in rows:
        if a is None:
            continue
        # reports/dam_break/x4_figures.py's figures (steps, front, first rises, filtered peaks over 0.4-0.7 s).
        f = x4.figures(Path(runs, "x4", label))
        for probe in x4.SENSORS:
            p = a["probes"][probe]
            f[f"{probe} raw peak (kPa)"] = p["raw_peak"] / 1e3
            f[f"{probe} raw peak at (s)"] = p["raw_peak_time_s"]
        f["threads"] = s.get("threads", "-")
        figs[label] = f
    keys = list(next(iter(figs.values()))) if figs else []
    for k in keys:
        digits = 1 if k.startswith("wall time") else 4 if k.endswith("(s)") else 2 if "kPa" in k else 0
        cells = []
        for label, a, _ in rows:
            v = figs.get(label, {}).get(k)
            cells.append("not run" if v is None else f"{v:.{digits}f}" if isinstance(v, float) else str(v))
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return lines, rows


def tables(runs):
    md = ["# Issue 21's targets (generated)", "",
          "Written by `python3 reports/accuracy/targets.py` (`make accuracy`); do not edit by hand. The runs are in",
          f"`{os.path.relpath(runs, ROOT)}/`, the case files in `reports/accuracy/cases/targets/`. Means ± the "
          "95 % t-interval's half-width over five perturbed trials; every error is `fvp trials`' against "
          "Lobovsky et al. (2014) event 5, the same ±0.05 s filter on both sides.", ""]
    md += ["## Still water, no damping, no density term", "",
           "Target: stable; the fitted bottom pressure within 0.5 % of rho g h and its slope within 1 %; the "
           "largest speed after 0.5 s under 0.01 m/s.", "",
           "| run | D, mm | fluid | reached / asked, s | bottom pressure, off rho g h by | slope - 1 | largest speed after 0.5 s | steps, wall time | target |",
           "|---|---|---|---|---|---|---|---|---|"]
    for name, end in [(n + k, e) for k in ("", "_cp21", "_cp21adj") for n, e in
                      (("still_2d_d20", 10.0), ("still_2d_d10", 10.0), ("still_2d_d5", 10.0),
                       ("still_x2", 10.0), ("still_x4", 3.0))]:
        r = still_row(runs, name, end)
        if r is None:
            md.append(f"| {name} | | | not run | | | | | |")
            continue
        md.append(f"| {name} | {r['spacing'] * 1e3:g} | {r['fluid']} | {r['reached']:.2f} / {end:g} | "
                  f"{100 * r['err']:.2f} % | {100 * r['slope']:+.2f} % | {r['vmax']:.4f} m/s at {r['tmax']:.2f} s | "
                  f"{r['steps']}, {r['wall']:.0f} s | {'met' if r['ok'] else '**missed**'} |")
    lines, changes = step_table(runs)
    md += ["", "## Convergence in the step: Lobovsky 2D, D = 10 mm", "",
           "Target: the filtered peaks and impulses at sensors 1-3 change by at most 10 % between the two "
           "finest steps (1e-4 and 5e-5 s). The cells are the simulated figure's error against the measurement; "
           "the last column the change of the simulated mean.", ""] + lines
    if changes:
        md += ["", f"Largest change between the two finest steps: {100 * max(changes):.1f} % "
               f"({'met' if max(changes) <= 0.10 else '**missed**'})."]
    lines, v2 = space_table(runs, ["space2d_d20", "space2d_d10", "space2d_d5"], ["D = 20 mm", "D = 10 mm", "D = 5 mm"])
    md += ["", "## Convergence in space: Lobovsky 2D, D = 20, 10, 5 mm (the case's step)", "",
           "Target: each error falls with D, or stays within the spread (the two means within their "
           "half-widths combined).", ""] + lines
    lines, v3 = space_table(runs, ["space3d_d38.1", "space3d_d25.4", "space3d_d19.05_same"],
                            ["D = 38.1 mm", "D = 25.4 mm", "D = 19.05 mm, the coarser D's geometry"],
                            extra=[("space3d_d19.05", "D = 19.05 mm, as snapped")])
    md += ["", "## Convergence in space: Lobovsky 3D, D = 38.1, 25.4, 19.05 mm (the case's step)", "",
           "The tank's extents are snapped to whole multiples of D (`fvp` warns of each move), so the "
           "geometry itself moves with D (the row \"geometry as snapped\"; Lobovsky's is a 1.61 m tank, water "
           "0.6 x 0.3 m). The verdict compares the first three columns, which share one geometry; the last "
           "is the case as it snaps at 19.05 mm, 38 mm longer from the water to the far wall.", ""] + lines
    rows, ok = d5_targets(runs)
    md += ["", "## Lobovsky 2D at D = 5 mm against the measurement (the case's step)", "",
           f"Trials finished: {finished(runs, 'space2d_d5')}.", "",
           "| figure | mean ± 95 % half-width | target | |", "|---|---|---|---|"] + rows
    lines, _ = x4_table(runs)
    md += ["", "## The paper's X4 dam break: the case's method beside paper mode", "",
           "One relaxed layout (`cases/still_water_x4.toml`), then each method from it to 1.5 s: the case's "
           "(`cases/dam_break_x4.toml`, Courant 0.1) and paper mode (the paper's walls and gradient, negative "
           "pressures clipped, the fixed 1e-4 s). `fvp analyze` figures; the plots are `fvp plot`'s.", ""] + lines
    md += ["", "| | the case's method | paper mode |", "|---|---|---|"]
    for p in ("p40mm", "p80mm"):
        md.append(f"| {p}, raw and filtered | ![case {p}](figures/x4_default_pressure_{p}.png) | "
                  f"![paper {p}](figures/x4_paper_pressure_{p}.png) |")
    figs = sorted(os.listdir(FIGURES)) if os.path.isdir(FIGURES) else []
    # The two runs' snapshots fall at nearly the same times (the Courant steps end a step later).
    for a, b in zip(*[[f for f in figs if f.startswith(f"x4_{lab}_snapshot_t")] for lab in ("default", "paper")]):
        t = a[len("x4_default_snapshot_t"):-4]
        md.append(f"| bird's-eye view, t = {t} s | ![case {t}](figures/{a}) | ![paper {t}](figures/{b}) |")
    open(OUT, "w").write("\n".join(md) + "\n")
    print(f"wrote {os.path.relpath(OUT, ROOT)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fvp", default=os.path.join(ROOT, "target", "release", "fvp"))
    ap.add_argument("--runs", default=os.path.join(ROOT, "runs", "accuracy_targets"))
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each")
    ap.add_argument("--only", default="", help="comma-separated groups (still, step, space2d, space3d, x4) or job names")
    ap.add_argument("--tables-only", action="store_true", help="rewrite targets.md from the runs there are")
    a = ap.parse_args()
    runs = os.path.abspath(a.runs)
    groups = set(filter(None, a.only.split(",")))
    jobs = [j for j in JOBS if not groups or j[0] in groups or j[1] in groups]
    if not a.tables_only:
        if not os.access(a.fvp, os.X_OK):
            sys.exit(f"error: no fvp binary at {a.fvp}: build it with `cargo build --release` or pass --fvp")
        # The longest first, so that the pool ends together.
        # By what a partial run is worth first, the longest first among equals.
        order = ["space2d_d5", "still_2d_d5_cp21", "x4", "still_2d_d20", "still_2d_d10", "still_2d_d20_cp21",
                 "still_2d_d10_cp21", "still_x2_cp21", "still_x4_cp21", "space2d_d20", "space2d_d10",
                 "still_x4", "still_x2", "step_d10_1e-4", "step_d10_5e-5", "step_d10_2e-4", "step_d10_c0.2",
                 "still_2d_d5", "still_2d_d5_cp21adj", "still_x2_cp21adj", "still_x4_cp21adj",
                 "still_2d_d20_cp21adj", "still_2d_d10_cp21adj"]
        jobs.sort(key=lambda j: order.index(j[1]) if j[1] in order else len(order))
        with cf.ThreadPoolExecutor(a.jobs) as pool:
            for f in cf.as_completed([pool.submit(do_job, j, a.fvp, runs) for j in jobs]):
                print(f"done: {f.result()}", flush=True)
    for j in JOBS:
        write_variants(j)
    tables(runs)


if __name__ == "__main__":
    main()
