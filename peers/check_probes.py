"""peers/probes.py evaluated on the particles of an fvp 2D run archive, against fvp's own probe series:
a check that the peers' probes are fvp's (they should agree to round-off at every snapshot).

    python3 peers/check_probes.py runs/lobovsky_h300_2d/run.h5 [EVERY]

Reads the case from the archive, the walls from /static, and at every EVERY-th snapshot (default 5) the
fluid positions and pressures, the moving solids (the gate while fvp holds it) and the wall pressures
(the snapshot's restart group); prints, per probe, the largest difference from the archive's probe value
at that step. For the level gauges it also counts the snapshots whose line has air between water and
those with air the water encloses (where a `depth` gauge reads more than the wetted length), with the
largest such excess, so that one sees whether the check reached the enclosed-air branch. Needs numpy,
scipy and h5py.
"""

import os
import sys
import tomllib

import h5py
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import probes  # noqa: E402


def main():
    f = h5py.File(sys.argv[1], "r")
    every = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    text = f["case/text"][()]
    case = tomllib.loads(text.decode() if isinstance(text, bytes) else text)
    if case["dimension"] != 2:
        sys.exit("check_probes.py reads 2D archives")
    d = case["particles"]["spacing_m"]
    tank = [case["tank"]["length_m"], 0.0, case["tank"]["height_m"]]
    static = f["static"]
    static_kind = static["kind"][:]
    static_pos = static["vectors/position"][:][:, [0, 2]]
    wall = static_kind == 1
    walls = static_pos[wall]
    wall_id = static["id"][:][wall]
    # Every fixed particle (walls, obstacles) is solid in the depth gauges' grid, as in fvp.
    fixed_static = static_pos[static_kind != 0]
    defs = case["probe"]
    sensors = {p["name"]: probes.Sensor(p, 2, d, walls, tank, False) for p in defs if p["kind"] == "pressure"}
    gauges = [p for p in defs if p["kind"] == "level"]
    steps = sorted((k for k in f if k.startswith("Step#")), key=lambda s: int(s[5:]))
    worst = {p["name"]: (-1.0, 0.0, 0.0, 0.0) for p in defs}
    between = {p["name"]: 0 for p in gauges}  # snapshots whose line has air between water
    enclosed = {p["name"]: 0 for p in gauges}  # ... and air the water encloses on it
    excess = {p["name"]: (0.0, 0.0) for p in gauges}  # largest depth - wetted, at t
    checked = with_enclosed = 0
    for s in steps[1::every]:
        g = f[s]
        t = float(g.attrs["TimeValue"])
        kind = g["kind"][:]
        fluid = kind == 0
        xz = g["vectors/position"][:][:, [0, 2]]
        pos = xz[fluid]
        p_fluid = g["pressure"][:][fluid]
        restart = dict(zip(g["restart/id"][:], g["restart/pressure"][:]))
        p_wall = np.array([restart[i] for i in wall_id])
        floor = probes.floor_fluid(pos, d)
        air = probes.enclosed_air_of(floor, np.concatenate([fixed_static, xz[~fluid]]), d, 2)
        checked += 1
        any_enclosed = False
        for p in defs:
            ref = f[f"probes/{p['name']}/value"][int(g.attrs["step"]) - 1]
            if p["kind"] == "pressure":
                v = sensors[p["name"]].read(pos, p_fluid, p_wall)
            elif p["kind"] == "level":
                v = probes.level(floor, p, 2, d, air)
                line = probes.Line(floor, p, 2, d)
                if line.has_air_below_water():
                    between[p["name"]] += 1
                    if line.enclosed(air()).any():
                        enclosed[p["name"]] += 1
                        any_enclosed = True
                gain = v - line.wetted_length()
                if gain > excess[p["name"]][0]:
                    excess[p["name"]] = (gain, t)
            else:
                v = probes.front(pos, p, 2, d)
            if abs(v - ref) > worst[p["name"]][0]:
                worst[p["name"]] = (abs(v - ref), t, v, ref)
        with_enclosed += any_enclosed
    for name, (e, t, v, ref) in worst.items():
        print(f"{name}: largest |peer - fvp| {e:.3g} at t = {t:.2f} s (peer {v:.6g}, fvp {ref:.6g})")
    print(f"{checked} snapshots checked (one in {every}); {with_enclosed} with enclosed air on a gauge line")
    for p in gauges:
        name = p["name"]
        gain, t = excess[name]
        print(f"{name} ({probes.level_estimator(p)}): air between water on the line in {between[name]} "
              f"snapshots, enclosed air in {enclosed[name]}; largest reading above the wetted length "
              f"{gain * 1e3:.3g} mm" + (f" at t = {t:.2f} s" if gain > 0 else ""))


main()
