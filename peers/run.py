"""fvp side by side with PySPH on fvp cases (`make peers`): runs, analysis, reports/peers/README.md.

    python3 peers/run.py [--cases CASE.toml ...] [--threads N] [--data-dir DIR] [--order ABBA]

For each case the codes run alternately, fvp (relax, then simulate) and PySPH's EDAC in the order given
by --order (A = fvp, B = EDAC; ABBA by default), then fvp-paper (fvp in the paper's method: the case
without the OPTIONS of its [method] table, from a copy in its run folder), PySPH's WCSPH and IISPH once each. /proc/loadavg
is read before and after every run. Every run folder's probes.csv (fvp's own, and the ones
peers/pysph_case.py writes in fvp's columns) goes through `fvp analyze DIR --case CASE` against the
case's experiment manifest, so every code meets the same metric code. The tables between the markers
of reports/peers/README.md are then rewritten from the run folders, and peers.json beside it gets the same
figures, one record per run, for `fvp bench` (--table-only rewrites both from the folders as they are,
without running anything).
"""

import argparse
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BEGIN = "<!-- peers table: written by peers/run.py -->"
END = "<!-- end of peers table -->"
SENSORS = ["sensor1", "sensor2", "sensor3", "sensor4"]
GAUGES = ["H1", "H2", "H3", "H4"]


def load():
    return Path("/proc/loadavg").read_text().split()[0]


def run_logged(cmd, log, env=None):
    with open(log, "w") as f:
        f.write("$ " + " ".join(map(str, cmd)) + "\n")
        f.flush()
        return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env).returncode


# "fvp-paper": the case with the method options of the 2D cases (docs/method.md section 6) taken out of its
# [method] table and its dam break's time policy out of [time], i.e. the paper's method and fixed 1e-4 s step
# with the case's clipping, otherwise unchanged.
OPTIONS = ("wall_pressure", "gradient", "wall_divergence", "divergence")
TIME_KEYS = ("policy", "courant", "dt_s", "dt_min_s", "dt_max_s")


def paper_case(case, folder):
    """The case file without OPTIONS in its [method] table and TIME_KEYS in its [time] table (the paper's
    dt = 1e-4 s), written as folder/case.toml."""
    lines = Path(case).read_text().splitlines()
    out_lines, table = [], None
    for line in lines:
        s = line.strip()
        if s.startswith("["):
            table = s
        key = s.split("=", 1)[0].strip() if "=" in s and not s.startswith("#") else None
        if (table == "[method]" and key in OPTIONS) or (table == "[time]" and key in TIME_KEYS):
            continue
        out_lines.append(line)
        if s == "[method]":
            out_lines.append(f"# fvp-paper (peers/run.py): {', '.join(OPTIONS)} left at the paper's, whatever the notes below say")
        if s == "[time]":
            out_lines.append("# fvp-paper (peers/run.py): the paper's fixed dt = 1e-4 s, whatever the notes below say")
    out = folder / "case.toml"
    out.write_text("\n".join(out_lines) + "\n")
    return str(out)


def case_of(case, code, folder):
    """The case file a code's run (and its analysis) reads."""
    return paper_case(case, folder) if code == "fvp-paper" else case


def run_fvp(a, case, folder):
    fvp = str(a.fvp)
    threads = ["--threads", str(a.threads)]
    rc = run_logged([fvp, "relax", case, "-o", folder, "--force"] + threads, folder / "relax.log")
    if rc == 0:
        rc = run_logged(
            [fvp, "simulate", case, "-o", folder, "--force"] + threads, folder / "simulate.log"
        )
    return rc


def run_pysph(a, case, folder, scheme):
    env = dict(os.environ, OMP_NUM_THREADS=str(a.threads), OMP_WAIT_POLICY="passive")
    cmd = [
        str(a.python), str(ROOT / "peers" / "pysph_case.py"), "--case", case, "--scheme", scheme,
        "-d", str(folder), "--disable-output", "--max-wall-s", str(a.max_wall_s),
    ]
    if a.threads > 1:
        cmd.append("--openmp")
    return run_logged(cmd, folder / "pysph.log", env)


def one_run(a, case, code, k):
    folder = a.runs / Path(case).stem / f"{code}-{k}"
    folder.mkdir(parents=True, exist_ok=True)
    before, t0 = load(), time.perf_counter()
    run_case = case_of(case, code, folder)
    rc = run_fvp(a, run_case, folder) if code.startswith("fvp") else run_pysph(a, case, folder, code)
    record = {
        "code": code,
        "case": run_case,
        "exit_code": rc,
        "elapsed_s": time.perf_counter() - t0,
        "load_before": before,
        "load_after": load(),
        "threads": a.threads,
    }
    (folder / "peers_run.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"{case} {code}-{k}: exit {rc}, {record['elapsed_s']:.0f} s, load {before} -> "
          f"{record['load_after']}", flush=True)
    if (folder / "probes.csv").exists():
        analyze(a, case, folder, run_case)


def experiment_of(a, case):
    if a.experiment:
        return a.experiment
    with open(case, "rb") as f:
        rel = tomllib.load(f)["validation"]["experiment"]
    return str((Path(case).parent / rel).resolve().relative_to(ROOT))


def analyze(a, case, folder, run_case=None):
    """`fvp analyze` of a run folder: the probes of run_case (default case), the experiment of case."""
    cmd = [str(a.fvp), "analyze", str(folder), "--case", run_case or case,
           "--experiment", experiment_of(a, case)]
    if a.data_dir:
        cmd += ["--data-dir", a.data_dir]
    rc = run_logged(cmd, folder / "analyze.log")
    if rc != 0:
        print(f"  analyze failed: see {folder / 'analyze.log'}", flush=True)


def plan(order):
    """The runs of one case: the --order letters (A fvp, B EDAC) numbered, then fvp in the paper's method,
    WCSPH and IISPH once each."""
    count = {"fvp": 0, "edac": 0}
    out = []
    for letter in order:
        code = "fvp" if letter == "A" else "edac"
        count[code] += 1
        out.append((code, count[code]))
    return out + [("fvp-paper", 1), ("wcsph", 1), ("iisph", 1)]


# The tables.
def fmt(v, scale=1.0, digits=1, signed=False):
    if v is None:
        return "-"
    return f"{v * scale:{'+' if signed else ''}.{digits}f}"


def summary(folder):
    """One run's row: what ran, how long, how it ended, and the analysis's figures."""
    run = json.loads((folder / "peers_run.json").read_text())
    row = {"folder": folder, "code": run["code"], "load": f"{run['load_before']} -> {run['load_after']}",
           "threads": run.get("threads")}
    if run["code"].startswith("fvp"):
        sim = json.loads((folder / "simulate.json").read_text()) if (folder / "simulate.json").exists() else {}
        relax = json.loads((folder / "relax.json").read_text()) if (folder / "relax.json").exists() else {}
        row.update(
            name=run["code"], spacing=sim.get("spacing_m"), wall=sim.get("wall_time_s"),
            relax=relax.get("wall_time_s"), steps=sim.get("steps"),
            particles=sim.get("particles", {}), end=sim.get("sim_time_s"),
            ended=(sim.get("error") or ("interrupted" if sim.get("interrupted") else "completed"))
            + (f"; {sim['escaped']} particles left the tank" if sim.get("escaped") else ""),
        )
        if not sim:
            row["ended"] = f"failed (exit {run['exit_code']}, no simulate.json; see relax.log and simulate.log)"
    else:
        peer = json.loads((folder / "peer.json").read_text()) if (folder / "peer.json").exists() else {}
        stop = peer.get("stopped")
        row.update(
            name=f"PySPH {run['code'].upper()}", spacing=peer.get("spacing_m"),
            wall=peer.get("wall_time_s"), relax=None, steps=peer.get("steps"),
            particles=peer.get("particles", {}), end=peer.get("end_time_s"),
            estimators=peer.get("sensor_estimators"),
            ended=(f"stopped at {stop['time_s']:.3f} s: {stop['reason']}" if stop else "completed")
            + (f"; {peer['left_tank']} particles left the tank" if peer.get("left_tank") else ""),
        )
        if run["exit_code"] != 0 and not peer:
            row["ended"] = f"failed (exit {run['exit_code']}, see pysph.log)"
    path = folder / "analysis.json"
    row["probes"] = json.loads(path.read_text())["probes"] if path.exists() else {}
    return row


def comparison(row, probe):
    return (row["probes"].get(probe) or {}).get("experiment") or {}


def impulse_error(row, probe):
    return (comparison(row, probe).get("impulse") or {}).get("error_rel")


def mean_of(values):
    """The mean of values, None unless every one is there."""
    return sum(values) / len(values) if values and all(v is not None for v in values) else None


def estimator_rows(row):
    """(label, sensor probe names) for each sensor estimator a run's probes.csv holds: sensorN (fvp's
    `wall_surface`; a peer's estimator as its peer.json says) and sensorN_fluid (`fluid_kernel`)."""
    used = row.get("estimators") or {}
    out = []
    for suffix in ("", "_fluid"):
        names = [s + suffix for s in SENSORS]
        if any(n in row["probes"] for n in names):
            label = used.get(names[0]) or ("fluid_kernel" if suffix else "wall_surface")
            out.append((f"{names[0].replace('sensor1', 'sensorN')}: {label}", names))
    return out


def tables(rows):
    out = ["| code | D (mm) | run | wall time, time loop (s) | fvp relax (s) | particles (fluid / walls / gate) "
           "| steps | simulated to (s) | how it ended | load before -> after |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        p = r["particles"]
        parts = " / ".join(str(p[k]) for k in ("fluid", "wall", "walls", "gate") if k in p)
        out.append(
            f"| {r['name']} | {fmt(r['spacing'], 1e3, 0)} | {r['folder'].name} | {fmt(r['wall'])} "
            f"| {fmt(r['relax'])} | {parts} | {r['steps'] or '-'} | {fmt(r['end'], 1, 3)} | {r['ended']} "
            f"| {r['load']} |"
        )
    head = (["code", "D (mm)", "run", "front RMS, t <= 0.42 s (mm)"] + [f"{g} RMS (mm)" for g in GAUGES])
    out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = ([r["name"], fmt(r["spacing"], 1e3, 0), r["folder"].name,
                  fmt(comparison(r, "front").get("rms_error_pa"), 1e3)]
                 + [fmt(comparison(r, g).get("rms_error_pa"), 1e3) for g in GAUGES])
        out.append("| " + " | ".join(cells) + " |")
    head = (["code", "D (mm)", "run", "sensors read as", "sensor-1 arrival (ms)"]
            + [f"S{k + 1} filtered peak vs measured (%)" for k in range(4)]
            + [f"S{k + 1} impulse vs measured (%)" for k in range(4)]
            + [f"S{k + 1} filtered RMS (kPa)" for k in range(4)] + ["filtered RMS, mean of 1-4 (kPa)"])
    out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        for label, names in estimator_rows(r):
            rms = [comparison(r, s).get("rms_error_pa") for s in names]
            mean = mean_of(rms)
            cells = ([r["name"], fmt(r["spacing"], 1e3, 0), r["folder"].name, label,
                      fmt(comparison(r, names[0]).get("arrival_error_s"), 1e3, 1, True)]
                     + [fmt(comparison(r, s).get("peak_error_rel"), 100, 0, True) for s in names]
                     + [fmt(impulse_error(r, s), 100, 0, True) for s in names]
                     + [fmt(v, 1e-3, 2) for v in rms] + [fmt(mean, 1e-3, 2)])
            out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def collect_rows(a):
    """(case, row) of every run folder of the plan that holds a peers_run.json."""
    rows = []
    for case in a.cases:
        base = a.runs / Path(case).stem
        for code, k in plan(a.order):
            folder = base / f"{code}-{k}"
            if (folder / "peers_run.json").exists():
                rows.append((case, summary(folder)))
    return rows


def write_tables(a, rows, stamp):
    readme = a.out / "README.md"
    text = readme.read_text() if readme.exists() else f"# fvp and PySPH side by side\n\n{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        sys.exit(f"{readme}: the markers {BEGIN!r} and {END!r} are missing; put them back around the table")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{BEGIN}\n{stamp}\n\n{tables([r for _, r in rows])}\n{END}{tail}")
    print(f"wrote {readme}")


# peers.json: the tables' figures in SI units, for `fvp bench` (its peers panels and table).
def water_units(case):
    """(H, rho g H) of a case file as fvp's bench takes them: the first water block's height, the fluid's
    density and gravity (fvp's defaults 1000 kg/m3 and 9.81 m/s2)."""
    with open(case, "rb") as f:
        c = tomllib.load(f)
    z = c["water"][0]["z_m"]
    fluid = c.get("fluid", {})
    h = z[1] - z[0]
    return h, fluid.get("density_kgpm3", 1000.0) * fluid.get("gravity_mps2", 9.81) * h


def sensor_record(r, label, names):
    """One sensor estimator's figures: errors as fractions, RMS in Pa, arrival in s."""
    rms = [comparison(r, s).get("rms_error_pa") for s in names]
    return {
        "read_as": label.split(": ", 1)[1],
        "probes": names,
        "arrival_error_s": comparison(r, names[0]).get("arrival_error_s"),
        "filtered_peak_error_rel": [comparison(r, s).get("peak_error_rel") for s in names],
        "impulse_error_rel": [impulse_error(r, s) for s in names],
        "filtered_rms_pa": rms,
        "filtered_rms_mean_pa": mean_of(rms),
    }


def record(case, r):
    """One run's record of peers.json: what the three tables show of it."""
    h, rho_g_h = water_units(case)
    return {
        "code": r["name"], "case": Path(case).stem, "spacing_m": r["spacing"], "run": r["folder"].name,
        "wall_time_s": r["wall"], "relax_s": r["relax"], "steps": r["steps"],
        "particles": r["particles"], "simulated_to_s": r["end"], "ended": r["ended"],
        "completed": r["ended"].startswith("completed"), "load": r["load"], "threads": r["threads"],
        "h_m": h, "rho_g_h_pa": rho_g_h,
        "front_rms_m": comparison(r, "front").get("rms_error_pa"),
        "gauge_rms_m": {g: comparison(r, g).get("rms_error_pa") for g in GAUGES},
        "sensors": {label.split(":")[0]: sensor_record(r, label, names)
                    for label, names in estimator_rows(r)},
    }


def finite(v):
    """v with every non-finite float as None (JSON has no NaN)."""
    if isinstance(v, float):
        return v if v == v and abs(v) != float("inf") else None
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [finite(x) for x in v]
    return v


def write_json(a, rows, stamp):
    out = a.out / "peers.json"
    doc = {
        "written_by": "peers/run.py", "stamp": stamp, "date": time.strftime("%Y-%m-%d %H:%M"),
        "host": os.uname().nodename, "cores": os.cpu_count(), "order": a.order,
        "units": "SI: s, m, Pa; *_rel are fractions of the measured value; h_m and rho_g_h_pa are the "
                 "water column's H and rho g H of the case",
        "runs": [record(case, r) for case, r in rows],
    }
    out.write_text(json.dumps(finite(doc), indent=2, allow_nan=False) + "\n")
    print(f"wrote {out}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+",
                    default=["cases/lobovsky_h300_2d_coarse.toml", "cases/lobovsky_h300_2d.toml"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--order", default="ABBA", help="A = fvp, B = PySPH EDAC (default ABBA)")
    ap.add_argument("--data-dir", default=None, help="passed to `fvp analyze --data-dir`")
    ap.add_argument("--experiment", default=None, help="manifest (default: the case's)")
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    ap.add_argument("--fvp", type=Path, default=target / "release" / "fvp",
                    help="the fvp binary (default $CARGO_TARGET_DIR/release/fvp, else target/release/fvp)")
    ap.add_argument("--python", type=Path, default=ROOT / "runs" / "peers" / "venv" / "bin" / "python")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "peers")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "peers")
    ap.add_argument("--max-wall-s", type=float, default=3600.0,
                    help="a PySPH run stops after this much wall time")
    ap.add_argument("--only", nargs="+", default=None, help="run only these codes (fvp edac fvp-paper wcsph iisph)")
    ap.add_argument("--table-only", action="store_true")
    a = ap.parse_args()
    os.chdir(ROOT)
    if not a.table_only:
        for case in a.cases:
            for code, k in plan(a.order):
                if a.only is None or code in a.only:
                    one_run(a, case, code, k)
    rows = collect_rows(a)
    stamp = (f"Written by `make peers` (`python3 peers/run.py`), {time.strftime('%Y-%m-%d %H:%M')}, "
             f"{a.threads} thread(s) per run, order {a.order} then fvp-paper, WCSPH and IISPH; "
             f"host {os.uname().nodename}, {os.cpu_count()} cores.")
    write_tables(a, rows, stamp)
    write_json(a, rows, stamp)


if __name__ == "__main__":
    main()
