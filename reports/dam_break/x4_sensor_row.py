#!/usr/bin/env python3
"""The X4 dam break's sensors across the tank: the spread of equivalent sensors (reports/dam_break/README.md).

    python3 reports/dam_break/x4_sensor_row.py LABEL=DIR [LABEL=DIR ...]

DIR is a run folder of one of reports/dam_break/cases/x4_row_*.toml, whose far wall carries five sensors at
each height, 40 and 80 mm, at y = 75, 112.5, 150 (the case's own), 187.5 and 225 mm. The dam spans the
tank, so away from the side walls the five read the same pressure in expectation; their spread is what one
8 mm sensor at D = 19.05 mm reads by chance. For each height: every sensor's filtered peak over 0.4-0.7 s
(the +-0.05 s filter of `fvp analyze`, in filtered.csv) and when it falls, the filtered mean over 0.5-0.75 s,
and over the five the mean with its 95 % Student-t half-width (acc.py's `mean_hw`).
"""
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "accuracy" / "scripts"))
from acc import mean_hw  # noqa: E402  (the reports' one Student-t interval)
from x4_figures import labelled_dirs  # noqa: E402  (the X4 scripts' one command line)

HEIGHTS = ["40", "80"]
YS = ["y075", "y112", "", "y188", "y225"]
PEAK = (0.4, 0.7)
MEAN = (0.5, 0.75)


def name(h, y):
    return f"p{h}mm" + (f"_{y}" if y else "")


def main():
    groups = labelled_dirs(__doc__)
    print("| run | sensor height | filtered peak 0.4-0.7 s at y = 75 / 112.5 / 150 / 187.5 / 225 mm (kPa) "
          "| at (s) | five-sensor mean (kPa) | filtered mean 0.5-0.75 s, five sensors (kPa) | five-sensor mean (kPa) |")
    print("|---|---|---|---|---|---|---|")
    for label, d in groups:
        with open(Path(d) / "filtered.csv") as f:
            rows = list(csv.DictReader(f))
        for h in HEIGHTS:
            peaks, times, means = [], [], []
            for y in YS:
                col = f"{name(h, y)}_filtered_Pa"
                win = [(float(r["time_s"]), float(r[col])) for r in rows if PEAK[0] <= float(r["time_s"]) <= PEAK[1]]
                t, p = max(win, key=lambda tp: tp[1])
                peaks.append(p / 1e3)
                times.append(t)
                m = [float(r[col]) for r in rows if MEAN[0] <= float(r["time_s"]) <= MEAN[1]]
                means.append(sum(m) / len(m) / 1e3)
            pm, ph = mean_hw(peaks)
            mm, mh = mean_hw(means)
            print(f"| {label} | {h} mm | " + " / ".join(f"{p:.2f}" for p in peaks) + " | "
                  + " / ".join(f"{t:.2f}" for t in times) + f" | {pm:.2f} ± {ph:.2f} | "
                  + " / ".join(f"{m:.2f}" for m in means) + f" | {mm:.2f} ± {mh:.2f} |")


if __name__ == "__main__":
    main()
