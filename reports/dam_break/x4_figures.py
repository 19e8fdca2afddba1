#!/usr/bin/env python3
"""The X4 dam break's figures from run folders or `fvp trials` folders (reports/dam_break/README.md).

    python3 reports/dam_break/x4_figures.py LABEL=DIR [LABEL=DIR ...]

DIR is one run folder (simulate.json, filtered.csv, analysis.json from `fvp simulate` and `fvp analyze`) or
a trials folder (its trials/trial_NN/ folders). For each LABEL: steps, wall time, how far it ran, the time
the front reaches the far wall, the sensors' first rises and their filtered peaks over 0.4-0.7 s (the
+-0.05 s filter of `fvp analyze`, in filtered.csv), and the particles that escaped. Several runs give the
mean and the 95 % Student-t half-width (acc.py's `mean_hw`); the last column block of each later LABEL
is its mean minus the first LABEL's.
"""
import csv
import json
import math
import sys
from pathlib import Path

SENSORS = ["p40mm", "p80mm"]
WINDOW = (0.4, 0.7)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "accuracy" / "scripts"))
from acc import mean_hw  # noqa: E402  (the reports' one Student-t interval)


def runs_of(d):
    d = Path(d)
    trials = sorted((d / "trials").glob("trial_*")) if (d / "trials").is_dir() else []
    return [t for t in trials if (t / "simulate.json").exists()] or [d]


def labelled_dirs(usage):
    """The command line's LABEL=DIR pairs, or the usage and exit when there are none or one is malformed."""
    groups = [a.split("=", 1) for a in sys.argv[1:]]
    if not groups or any(len(g) != 2 for g in groups):
        sys.exit(usage)
    return groups


def figures(run):
    sim = json.loads((run / "simulate.json").read_text())
    probes = json.loads((run / "analysis.json").read_text())["probes"]
    with open(run / "filtered.csv") as f:
        rows = [r for r in csv.DictReader(f) if WINDOW[0] <= float(r["time_s"]) <= WINDOW[1]]
    out = {
        "steps": sim["steps"],
        "wall time (s)": sim["wall_time_s"],
        "reached (s)": sim["sim_time_s"],
        "front at far wall (s)": sim["front"],
        "escaped": sim["escaped"],
    }
    for s in SENSORS:
        out[f"{s} first rise (s)"] = probes[s]["first_rise_time_s"]
        out[f"{s} filtered peak 0.4-0.7 s (kPa)"] = max(float(r[f"{s}_filtered_Pa"]) for r in rows) / 1e3
    return out


def interval(values):
    """The mean and its 95 % half-width (None for a single run)."""
    mean, hw = mean_hw(values)
    return mean, (None if math.isnan(hw) else hw)


def main():
    groups = labelled_dirs(__doc__)
    table = {label: [figures(r) for r in runs_of(d)] for label, d in groups}
    keys = list(next(iter(table.values()))[0])
    first = {k: interval([f[k] for f in table[groups[0][0]]])[0] for k in keys}
    print("| figure | " + " | ".join(f"{lab} ({len(table[lab])} runs)" for lab, _ in groups) + " |")
    print("|---|" + "---|" * len(groups))
    for k in keys:
        digits = 1 if k.startswith("wall time") else 4 if k.endswith("(s)") else 2 if "kPa" in k else 0
        cells = []
        for i, (lab, _) in enumerate(groups):
            mean, hw = interval([f[k] for f in table[lab]])
            cell = f"{mean:.{digits}f}" + ("" if hw is None else f" ± {hw:.{digits}f}")
            if i > 0:
                cell += f" ({mean - first[k]:+.{digits}f})"
            cells.append(cell)
        print(f"| {k} | " + " | ".join(cells) + " |")
    return table


if __name__ == "__main__":
    main()
