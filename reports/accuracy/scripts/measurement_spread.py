"""The measurement's own spread at the Lobovsky et al. (2014) sensors, through fvp's own metric code.

Each reference series (sensor 2L, the lateral sensor at sensor 2's height; the 2.5 %, median and
97.5 % percentiles of sensor 2 over about 100 repetitions) is written as the `sensor2` column of a run
folder's probes.csv, every 1e-4 s as a simulation's rows, and `fvp analyze --case` compares it with event 5
as it compares a simulation: the same +-0.05 s filter, windows and impulse. So each figure reads
"this reference against event 5", as the simulations' errors read.

    python3 reports/accuracy/scripts/measurement_spread.py [--fvp BIN] [--out DIR]
"""
import argparse, json, os, subprocess, sys
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
DATA = os.path.join(ROOT, "experiments", "data", "lobovsky2014_h300", "pressure")
MANIFEST = os.path.join(ROOT, "experiments", "lobovsky2014_h300.toml")
CASE = os.path.join(ROOT, "cases", "lobovsky_h300_2d.toml")
T_STAR, P_STAR, T0 = 0.174874, 2943.0, 0.0175  # the manifest's scales and the pressure's time origin


def dat(name):
    a = np.loadtxt(os.path.join(DATA, name), comments="#")
    return a[:, 0] * T_STAR + T0, a[:, 1] * P_STAR


def percentiles():
    a = np.loadtxt(os.path.join(DATA, "ensemble_sensor2_y015mm_percentiles.csv"), delimiter=",", skiprows=1)
    t = a[:, 0] * T_STAR + T0
    return {"p2.5": (t, a[:, 1] * P_STAR), "median": (t, a[:, 2] * P_STAR), "p97.5": (t, a[:, 3] * P_STAR)}


def write_run(folder, sensor2):
    """A run folder whose sensors are event 5's, sensor 2 (and its fluid-side twin) replaced."""
    os.makedirs(folder, exist_ok=True)
    grid = np.round(np.arange(T0, 1.25 + 1e-9, 1e-4), 7)
    cols = {}
    for k, f in [(1, "event5_sensor1_y003mm.dat"), (2, None), (3, "event5_sensor3_y030mm.dat"),
                 (4, "event5_sensor4_y080mm.dat")]:
        t, v = sensor2 if k == 2 else dat(f)
        cols[k] = np.interp(grid, t, v)
    names = [f"sensor{k}_Pa" for k in range(1, 5)] + [f"sensor{k}_fluid_Pa" for k in range(1, 5)]
    names += ["H1_m", "H2_m", "H3_m", "H4_m", "front_m"]
    with open(os.path.join(folder, "probes.csv"), "w") as out:
        out.write("time_s," + ",".join(names) + "\n")
        for i, t in enumerate(grid):
            vals = [cols[k][i] for k in range(1, 5)] * 2 + [0.0] * 5
            out.write(f"{t:.7f}," + ",".join(f"{v:.6e}" for v in vals) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fvp", default=os.path.join(ROOT, "target", "release", "fvp"))
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "measurement_spread"))
    a = ap.parse_args()
    refs = {"sensor 2L (lateral), event 5": dat("event5_sensor2L_y015mm_lateral.dat")}
    refs.update({f"sensor 2, {k} of the repetitions": v for k, v in percentiles().items()})
    print("| sensor 2, against event 5 | filtered peak | time average | impulse 0.38-0.60 s | arrival |")
    print("|---|---|---|---|---|")
    for i, (name, series) in enumerate(refs.items()):
        folder = os.path.join(a.out, f"ref{i}")
        write_run(folder, series)
        subprocess.run([a.fvp, "analyze", folder, "--case", CASE, "--experiment", MANIFEST],
                       check=True, stdout=subprocess.DEVNULL)
        m = json.load(open(os.path.join(folder, "analysis.json")))
        c = m["probes"]["sensor2"]["experiment"]
        ta = c["time_average_pa"] / c["experiment_time_average_pa"] - 1.0
        fig = [c["peak_error_rel"], ta, c["impulse"]["error_rel"], 1e3 * c["arrival_error_s"]]
        print(f"| {name} | " + " | ".join(f"{100 * f:+.1f} %" for f in fig[:3]) + f" | {fig[3]:+.1f} ms |")


if __name__ == "__main__":
    sys.exit(main())
