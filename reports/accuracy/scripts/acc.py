#!/usr/bin/env python3
"""Research runner for reports/accuracy: case variants, `fvp simulate` runs and a like-with-like comparison
of the wall pressures with Lobovsky et al. (2014), event 5.

    acc.py run NAME BASE.toml [section.key=value ...] [--end T] [--from RELAX.h5]
    acc.py rerun NAME [NAME ...]
    acc.py trials N NAME [NAME ...]   (N perturbed starts of each, as `fvp trials`)
    acc.py stats N NAME [NAME ...]    (their means, 95 % intervals, change from one NAME to the next)
    acc.py errors N NAME [NAME ...]   (the trials' errors against the measurement, means and 95 % intervals)
    acc.py show NAME [NAME ...]
    acc.py showr NAME ...     (beside the first-row wall estimator; `rows` shows only that one)

`run` writes reports/accuracy/cases/NAME.toml (the base case with the overrides) and runs it with one thread
into runs/accuracy/NAME/; `rerun` runs the case files already in reports/accuracy/cases (the figures of
reports/accuracy/README.md) and shows them; `show` prints, for each run, the impulse of the raw pressure over the impact window
and the filtered peak, beside the measurement treated the same way.

The comparison (until `fvp analyze` has its own like-with-like comparison): the same centred moving average
of +-0.05 s (the paper's 500 steps of 1e-4 s before and after) is applied to the simulated series and to the
measured one, each on its own samples; the impulse is the trapezoidal integral of the raw series over
0.38-0.60 s (the filter does not change an integral away from the window's ends). Measured time
t = t* sqrt(H/g) + 0.0175 s (the manifest experiments/lobovsky2014_h300.toml: the pressure series start
0.1 t* after the gate's first motion), p = p* rho g H, rho g H = 2943 Pa.

`errors` compares each trial with the measurement: the filtered peak as above; the time average as the mean
of the raw pressure over 0.38-0.60 s on both sides (the impulse / 0.22 s, so its relative error is the
impulse's); the arrival as `fvp analyze` defines it (src/analysis/compare.rs, `compare_series`): both raw
series cut to the span where both exist, averaged over the same bins (the coarser side's samples, as wide as
its sampling interval), and the first bin of each above 10 % of the measured series' largest bin mean; the
arrival error is the simulated rise minus the measured one.
"""
import json
import math
import os
import re
import subprocess
import sys

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
CASES = os.path.join(ROOT, "reports", "accuracy", "cases")
RUNS = os.path.join(ROOT, "runs", "accuracy")
FVP = os.path.join(ROOT, "target", "release", "fvp")
# The experiments' measured data (experiments/data in the repository; FVP_DATA overrides it).
DATA = os.environ.get("FVP_DATA", os.path.join(ROOT, "experiments", "data"))
TIME_SCALE = 0.174874
TIME_OFFSET = 0.0175
P_SCALE = 2943.0
SENSOR_FILES = {
    "sensor1": "event5_sensor1_y003mm.dat",
    "sensor2": "event5_sensor2_y015mm.dat",
    "sensor3": "event5_sensor3_y030mm.dat",
    "sensor4": "event5_sensor4_y080mm.dat",
}
WINDOW = (0.38, 0.60)
HALF = 0.05


def set_key(text, section, key, value):
    """The case text with `key = value` in `[section]` (replaced, or added after the header)."""
    lines = text.split("\n")
    header = f"[{section}]"
    start = None
    for i, l in enumerate(lines):
        if l.strip() == header:
            start = i
            break
    if start is None:
        # A new section before the first [validation] or [[probe]] table.
        at = next((i for i, l in enumerate(lines) if l.startswith("[validation") or l.startswith("[[")),
                  len(lines))
        lines[at:at] = [header, f"{key} = {value}", ""]
        return "\n".join(lines)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    for i in range(start + 1, end):
        if re.match(rf"^{re.escape(key)}\s*=", lines[i]):
            lines[i] = f"{key} = {value}"
            return "\n".join(lines)
    lines.insert(start + 1, f"{key} = {value}")
    return "\n".join(lines)


def make_case(name, base, overrides):
    text = open(base).read()
    text = re.sub(r'^name = ".*"', f'name = "{name}"', text, count=1, flags=re.M)
    # Paths of the base case are relative to its folder; the variant lives in reports/accuracy/cases.
    rel = os.path.relpath(os.path.dirname(os.path.abspath(base)), CASES)
    text = re.sub(r'^experiment = "(.*)"', lambda m: f'experiment = "{os.path.join(rel, m.group(1))}"',
                  text, flags=re.M)
    for o in overrides:
        k, v = o.split("=", 1)
        section, key = k.rsplit(".", 1)
        text = set_key(text, section, key, v)
    os.makedirs(CASES, exist_ok=True)
    path = os.path.join(CASES, name + ".toml")
    open(path, "w").write(text)
    return path


# FVP_EXAMPLE runs another build of the research loop (e.g. a private copy while the shared target is rebuilt).
EXAMPLE = os.environ.get("FVP_EXAMPLE", os.path.join(ROOT, "target", "release", "examples", "projection_residual"))


def run(name, base, overrides, start=None):
    path = make_case(name, base, overrides)
    out = os.path.join(RUNS, name)
    if start is None:
        # The research loop (examples/projection_residual.rs): probes and projection diagnostics.
        cmd = [EXAMPLE, path, out]
    else:
        cmd = [FVP, "simulate", path, "-o", out, "--force", "--threads", "1", "--from", start]
    r = subprocess.run(cmd, capture_output=True, text=True)
    sys.stdout.write(r.stdout[-2000:])
    sys.stderr.write(r.stderr[-2000:])
    return out


def moving_average(t, v, half):
    """Centred moving average over +-half seconds of samples (t ascending), the window shrinking
    symmetrically at the ends (as `fvp analyze`)."""
    c = np.concatenate([[0.0], np.cumsum(v)])
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    # Symmetric at the ends: as many samples on each side.
    i = np.arange(len(t))
    k = np.minimum(i - lo, hi - 1 - i)
    a, b = i - k, i + k + 1
    return (c[b] - c[a]) / (b - a)


def measured(sensor):
    d = np.loadtxt(os.path.join(DATA, "lobovsky2014_h300", "pressure", SENSOR_FILES[sensor]))
    return d[:, 0] * TIME_SCALE + TIME_OFFSET, d[:, 1] * P_SCALE


def impulse(t, v, window=WINDOW):
    m = (t >= window[0]) & (t <= window[1])
    return float(np.trapezoid(v[m], t[m])) if m.sum() > 1 else float("nan")


def figures(t, v, window=WINDOW):
    f = moving_average(t, v, HALF)
    m = (t >= window[0]) & (t <= window[1])
    raw = v[m]
    # Step-to-step oscillation: RMS of p_n - (p_{n-1} + p_{n+1}) / 2 over the window.
    osc = float(np.sqrt(np.mean((raw[1:-1] - 0.5 * (raw[:-2] + raw[2:])) ** 2))) if m.sum() > 2 else float("nan")
    return {
        "impulse": impulse(t, v, window),
        "fpeak": float(f[m].max()) if m.any() else float("nan"),
        "min": float(raw.min()) if m.any() else float("nan"),
        "max": float(raw.max()) if m.any() else float("nan"),
        "osc": osc,
        "mean": float(raw.mean()) if m.any() else float("nan"),
    }


def cut(t, v, a, b):
    """The series on [a, b], its samples strictly inside and the ends interpolated (resample.rs `cut`)."""
    m = (t > a + 1e-12) & (t < b - 1e-12)
    return (np.concatenate([[a], t[m], [b]]),
            np.concatenate([[np.interp(a, t, v)], v[m], [np.interp(b, t, v)]]))


def median_interval(t):
    d = np.sort(np.diff(t))
    return float(d[len(d) // 2]) if len(d) else 0.0


def bin_means(t, v, centres, width):
    """The mean of the samples in [c - width/2, c + width/2) around each centre; the interpolant at the
    centre where a bin holds none (resample.rs `bin_means`)."""
    c = np.concatenate([[0.0], np.cumsum(v)])
    lo = np.searchsorted(t, centres - 0.5 * width, side="left")
    hi = np.searchsorted(t, centres + 0.5 * width, side="left")
    n = hi - lo
    return np.where(n > 0, (c[hi] - c[lo]) / np.maximum(n, 1), np.interp(centres, t, v))


def arrival(ts, vs, te, ve):
    """Simulated first rise minus measured first rise, s, as `fvp analyze` (compare.rs `compare_series`):
    both raw series binned alike over the span where both exist, the level 10 % of the measured largest bin
    mean; None when either never rises above it."""
    a, b = max(ts[0], te[0]), min(ts[-1], te[-1])
    s, e = cut(ts, vs, a, b), cut(te, ve, a, b)
    ws, we = median_interval(s[0]), median_interval(e[0])
    grid, width = (s[0], ws) if ws >= we else (e[0], we)
    rs, re_ = bin_means(*s, grid, width), bin_means(*e, grid, width)
    level = 0.1 * re_.max()
    if level <= 0.0:
        return None
    above_s, above_e = np.nonzero(rs > level)[0], np.nonzero(re_ > level)[0]
    if not len(above_s) or not len(above_e):
        return None
    return float(grid[above_s[0]] - grid[above_e[0]])


T95 = {2: 12.71, 3: 4.303, 4: 3.182, 5: 2.776, 6: 2.571, 7: 2.447, 8: 2.365, 9: 2.306, 10: 2.262}


def mean_hw(v):
    """The mean and the half-width of its 95 % t-interval."""
    v = np.array(v)
    h = T95.get(len(v), 2.0) * v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else float("nan")
    return float(v.mean()), h


def load_run(name):
    """A finished run's probe series and summary; OSError if it has not finished (its probes.csv may
    still be being written) or does not exist."""
    out = os.path.join(RUNS, name)
    done = [f for f in ("summary.txt", "simulate.json") if os.path.exists(os.path.join(out, f))]
    if not done:
        raise OSError(f"{out}: no summary.txt or simulate.json (not finished yet, or not run)")
    d = np.genfromtxt(os.path.join(out, "probes.csv"), delimiter=",", names=True)
    if os.path.exists(os.path.join(out, "summary.txt")):
        text = open(os.path.join(out, "summary.txt")).read()
        s = {"error": text if text.startswith("stopped") else None,
             "steps": int(re.search(r"steps (\d+)", text).group(1))}
    else:
        s = json.load(open(os.path.join(out, "simulate.json")))
    return d, s


def completed_trials(name, n):
    """The probe series of the trials NAME_t1..N that exist and ran to their end (a stopped one is said)."""
    for k in range(1, n + 1):
        try:
            d, s = load_run(f"{name}_t{k}")
        except OSError as e:
            if os.path.isdir(os.path.join(RUNS, f"{name}_t{k}")):
                print(f"{name}_t{k}: skipped, {e}")
            continue
        if s.get("error"):
            print(f"{name}_t{k}: {s['error'].splitlines()[0]}")
            continue
        yield d


def diagnostics(name):
    return np.genfromtxt(os.path.join(RUNS, name, "diagnostics.csv"), delimiter=",", names=True)


def show(names, sensors=("sensor1", "sensor2", "sensor3")):
    sensors = tuple(sensors)
    meas = {s: figures(*measured(s)) for s in sensors if s in SENSOR_FILES}
    print("measured: " + "  ".join(f"{s} I {meas[s]['impulse']:.0f} Pa s, fpeak {meas[s]['fpeak']:.0f} Pa"
                                   for s in meas))
    for n in names:
        try:
            d, s = load_run(n)
        except OSError as e:
            print(f"{n}: {e}")
            continue
        t = d["time_s"]
        err = s.get("error")
        stop = f"stopped {t[-1]:.3f} s" if err else f"to {t[-1]:.2f} s"
        parts = []
        for sn in sensors:
            f = figures(t, d[f"{sn}_Pa"])
            parts.append(f"{sn} I {f['impulse']:.0f} fpk {f['fpeak']:.0f} min {f['min']:.0f} "
                         f"max {f['max']:.0f} osc {f['osc']:.0f}")
        # The smallest pressure of any particle over the window (diagnostics.csv, before any clipping).
        pmin = ""
        if os.path.exists(os.path.join(RUNS, n, "diagnostics.csv")):
            g = diagnostics(n)
            w = (g["time_s"] >= WINDOW[0]) & (g["time_s"] <= WINDOW[1])
            if w.any():
                pmin = f", p_min {g['p_min'][w].min():.0f} Pa"
        print(f"{n} ({stop}, {s['steps']} steps{pmin}): " + " | ".join(parts))


if __name__ == "__main__":
    a = sys.argv[1:]
    if a[0] == "run":
        end = None
        start = None
        rest = []
        i = 3
        while i < len(a):
            if a[i] == "--end":
                end = a[i + 1]
                i += 2
            elif a[i] == "--from":
                start = a[i + 1]
                i += 2
            else:
                rest.append(a[i])
                i += 1
        if end:
            rest.append(f"simulate.end_time_s={end}")
        run(a[1], a[2], rest, start)
        show([a[1]])
    elif a[0] == "rerun":
        for name in a[1:]:
            r = subprocess.run([EXAMPLE, os.path.join(CASES, name + ".toml"), os.path.join(RUNS, name)],
                               capture_output=True, text=True)
            sys.stdout.write(r.stdout[-2000:])
            sys.stderr.write(r.stderr[-2000:])
        show(a[1:])
    elif a[0] == "trials":
        # acc.py trials N NAME [NAME ...]: N runs of each case from the start perturbed as trial k of
        # `fvp trials` (seeds 1..N), into runs/accuracy/NAME_tK, then the first-row figures of each.
        n = int(a[1])
        done = []
        for name in a[2:]:
            for k in range(1, n + 1):
                r = subprocess.run([EXAMPLE, os.path.join(CASES, name + ".toml"),
                                    os.path.join(RUNS, f"{name}_t{k}"), "--seed", str(k)],
                                   capture_output=True, text=True)
                sys.stderr.write(r.stderr[-2000:])
                done.append(f"{name}_t{k}")
        show(done, ("row_sensor1", "row_sensor2", "row_sensor3"))
    elif a[0] == "stats":
        # acc.py stats N NAME [NAME ...]: over the trials NAME_t1..N, the mean of the first-row impulse and
        # filtered peak at sensors 1-3 with its 95 % t-interval (half-width), and the change of the mean
        # from each NAME to the next.
        n = int(a[1])
        prev = None
        for name in a[2:]:
            vals = {}
            for d in completed_trials(name, n):
                for sn in ("row_sensor1", "row_sensor2", "row_sensor3"):
                    f = figures(d["time_s"], d[f"{sn}_Pa"])
                    vals.setdefault((sn, "impulse"), []).append(f["impulse"])
                    vals.setdefault((sn, "fpeak"), []).append(f["fpeak"])
            means = {}
            parts = []
            for key, v in vals.items():
                m, h = mean_hw(v)
                means[key] = m
                ch = f" ({100 * (m / prev[key] - 1):+.1f} %)" if prev and key in prev else ""
                parts.append(f"{key[0][4:]} {key[1][:3]} {m:.0f} +- {h:.0f}{ch}")
            count = len(vals.get(("row_sensor1", "impulse"), []))
            print(f"{name} ({count} trials): " + " | ".join(parts))
            prev = means
    elif a[0] == "errors":
        # acc.py errors N NAME [NAME ...]: over the trials NAME_t1..N, per sensor 1-3 (first-row estimator),
        # the mean and 95 % t-interval of the filtered peak's, the time average's and the arrival's error
        # against the measurement treated the same way (see the docstring).
        n = int(a[1])
        sensors = ("sensor1", "sensor2", "sensor3")
        meas = {sn: measured(sn) for sn in sensors}
        mf = {sn: figures(*meas[sn]) for sn in sensors}
        span = WINDOW[1] - WINDOW[0]
        print("measured: " + "  ".join(f"{sn} fpk {mf[sn]['fpeak']:.0f} Pa, mean {mf[sn]['impulse'] / span:.0f} Pa"
                                       for sn in sensors))
        for name in a[2:]:
            err = {}
            for d in completed_trials(name, n):
                t = d["time_s"]
                for sn in sensors:
                    v = d[f"row_{sn}_Pa"]
                    f = figures(t, v)
                    err.setdefault((sn, "fpk"), []).append(100 * (f["fpeak"] / mf[sn]["fpeak"] - 1))
                    err.setdefault((sn, "avg"), []).append(100 * (f["impulse"] / mf[sn]["impulse"] - 1))
                    r = arrival(t, v, *meas[sn])
                    err.setdefault((sn, "arr"), []).append(1e3 * r if r is not None else float("nan"))
            count = len(err.get(("sensor1", "fpk"), []))
            parts = []
            for sn in sensors:
                if (sn, "fpk") not in err:
                    continue
                (fm, fh), (am, ah), (rm, rh) = (mean_hw(err[(sn, q)]) for q in ("fpk", "avg", "arr"))
                parts.append(f"{sn[6:]} fpk {fm:+.1f} +- {fh:.1f} %, avg {am:+.1f} +- {ah:.1f} %, "
                             f"arr {rm:+.1f} +- {rh:.1f} ms")
            print(f"{name} ({count} trials): " + " | ".join(parts))
    elif a[0] == "show":
        show(a[1:])
    elif a[0] == "showr":
        # Beside the first-row wall estimator of examples/projection_residual.rs (any lattice).
        show(a[1:], ("sensor1", "row_sensor1", "sensor2", "row_sensor2", "sensor3", "row_sensor3"))
    elif a[0] == "rows":
        show(a[1:], ("row_sensor1", "row_sensor2", "row_sensor3"))
    elif a[0] == "showf":
        show(a[1:], ("sensor1", "fluid1", "sensor2", "fluid2", "sensor3", "fluid3"))
