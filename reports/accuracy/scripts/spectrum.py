#!/usr/bin/env python3
"""Spectrum of the projection M = D G L^-1 / V (operators.py) on small 2D layouts.

    spectrum.py lattice [NX NZ_WATER NZ_TANK]        still water on the square lattice
    spectrum.py snapshot RUN.h5 STEP_INDEX           a snapshot of a run (fluid and gate) with the run's walls
    spectrum.py snapshot RUN.h5 STEP_INDEX combo     the same for paper mode, the best combination
                                                     (extrapolated + renormalized + free slip) and its parts

For each operator variant: the eigenvalues of M (real range, largest imaginary part), how many lie outside
(0, 2) (modes the correction flips and grows: |1 - mu| > 1), how many below 0.05 (modes it cannot remove),
and where the worst modes live (fluid interior, free surface, walls).
"""
import sys

import numpy as np

import operators as op

VARIANTS = [
    ("paper", dict()),
    ("corrected kappa", dict(kappa="corrected")),
    ("neumann walls", dict(walls_mode="neumann")),
    ("neumann corr", dict(walls_mode="neumann", kappa="corrected")),
]

# The best opt-in combination of reports/accuracy/README.md (Hypotheses 5, 7): extrapolated walls,
# renormalised gradient, free-slip walls in the divergence; and each of its parts alone (`combo`).
COMBO = [
    ("paper", dict()),
    ("extrapolated", dict(walls_mode="extrapolated")),
    ("renormalized", dict(gradient="renormalized")),
    ("free slip", dict(divergence="free_slip")),
    ("ext+ren", dict(walls_mode="extrapolated", gradient="renormalized")),
    ("ext+ren+slip", dict(walls_mode="extrapolated", gradient="renormalized", divergence="free_slip")),
]


def lattice(nx, nzw, nzt, d=0.02, layers=3, jitter=0.0, seed=1):
    rng = np.random.default_rng(seed)
    fluid, walls = [], []
    for i in range(-layers, nx + layers):
        for k in range(-layers, nzt):
            x = [(i + 0.5) * d, (k + 0.5) * d]
            inner = 0 <= i < nx and k >= 0
            if not inner:
                walls.append(x)
            elif k < nzw:
                fluid.append(x)
    f = np.array(fluid)
    if jitter > 0:
        f += rng.uniform(-jitter * d, jitter * d, f.shape)
    return f, np.array(walls), d


def snapshot(path, idx):
    import h5py
    h = h5py.File(path, "r")
    s = h[f"Step#{idx}"]
    kind = s["kind"][:]
    x = np.stack([s["x"][:], s["z"][:]], 1)
    st = h["static"]
    w = np.stack([st["x"][:], st["z"][:]], 1)
    fluid = x[kind == 0]
    walls = np.vstack([w, x[kind != 0]])
    import re
    case = None
    if "case" in h:
        case = h["case"]["text"][()] if isinstance(h["case"], h5py.Group) else h["case"][()]
    d = None
    text = h.attrs.get("case_text")
    if case is not None and hasattr(case, "decode"):
        text = case.decode()
    if isinstance(case, np.ndarray):
        text = case.tobytes().decode()
    if text is None and "case" in h:
        text = str(h["case"].attrs.get("text", ""))
    m = re.search(r"spacing_m\s*=\s*([0-9.eE+-]+)", text or "")
    d = float(m.group(1)) if m else 0.02
    global TANK, N_GATE
    # The inner tank as the lattice snapped it: the outermost wall layer's centres lie 2.5 D beyond it
    # (three layers), the floor's 2.5 D below z = 0.
    TANK = (float(w[:, 0].max()) - 2.5 * d, None)
    N_GATE = int((kind != 0).sum())
    return fluid, walls, d, float(s.attrs["TimeValue"])


TANK, N_GATE = None, 0


def report(fluid, walls, d, variants=VARIANTS):
    g = op.Geometry(d)
    for name, kw in variants:
        if kw.get("divergence") == "free_slip":
            kw = dict(kw, tank=TANK, n_gate=N_GATE)
        o = op.Operators(g, fluid, walls, **kw)
        M = o.projection()
        mu, vec = np.linalg.eig(M)
        re = mu.real
        bad = (re > 2) | (re < 0)
        small = np.abs(mu) < 0.05
        # Near-null modes that still move the fluid: |G L^-1 q| against the typical |G L^-1 q|.
        GL = o.G @ np.linalg.inv(o.L)
        gq = np.linalg.norm(GL @ vec, axis=0) / np.linalg.norm(vec, axis=0)
        typical = np.median(gq[~small]) if (~small).any() else 1.0
        moving = small & (gq > 0.1 * typical)
        print(f"      near-null modes that move the fluid (|G L^-1 q| > 0.1 typical): {moving.sum()}")
        order = np.argsort(-np.abs(1 - mu))
        worst = order[:5]
        loc = [o.where(vec[:, k]) for k in worst]
        print(f"  {name:16s} unknowns {o.nu} (fluid {o.nf}): mu in [{re.min():.3f}, {re.max():.3f}], "
              f"max |Im| {np.abs(mu.imag).max():.3f}, outside (0,2): {bad.sum()}, |mu| < 0.05: {small.sum()}, "
              f"max |1-mu| {np.abs(1 - mu).max():.3f}")
        # Robust counts (exact zeros of M, e.g. the extrapolated walls' empty divergence rows, come out as
        # +-1e-16), and where the worst mode's largest component sits against the front (largest fluid x).
        amp = np.abs(1 - mu) > 1 + 1e-6
        k0 = worst[0]
        top = int(np.argmax(np.abs(vec[:, k0])))
        xf = o.x[:o.nf, 0].max()
        print(f"      |1-mu| > 1 + 1e-6: {amp.sum()} (mu < 0: {(amp & (re < 1)).sum()}, mu > 2: {(re > 2).sum()}); "
              f"largest mu {re.max():.4f}; worst mode peaks at x = {o.x[top, 0]:.3f} z = {o.x[top, 1]:.3f} m "
              f"({'fluid' if o.is_fluid[top] else 'wall'}, S/A {o.S[top] / g.A:.2f}), front at x = {xf:.3f} m")
        for k, l in zip(worst, loc):
            print(f"      mu = {mu[k].real:+.3f}{mu[k].imag:+.3f}i  interior/surface/walls {l[0]:.2f}/{l[1]:.2f}/{l[2]:.2f}")
        # Smooth-mode figure: the eigenvalue nearest the median.
        print(f"      median mu {np.median(re):.3f}; quartiles {np.percentile(re, 25):.3f} {np.percentile(re, 75):.3f}")


if __name__ == "__main__":
    a = sys.argv[1:]
    if a[0] == "lattice":
        nx, nzw, nzt = (int(v) for v in a[1:4]) if len(a) >= 4 else (16, 8, 12)
        jit = float(a[4]) if len(a) > 4 else 0.0
        f, w, d = lattice(nx, nzw, nzt, jitter=jit)
        print(f"lattice {nx} x {nzw} in a tank {nx} x {nzt}, jitter {jit} D")
        report(f, w, d)
    elif a[0] == "snapshot":
        f, w, d, t = snapshot(a[1], int(a[2]))
        print(f"{a[1]} snapshot {a[2]} (t = {t:.4f} s), D = {d}")
        report(f, w, d, COMBO if "combo" in a[3:] else VARIANTS)


def snapshot_state(path, idx):
    import h5py
    h = h5py.File(path, "r")
    s = h[f"Step#{idx}"]
    kind = s["kind"][:]
    x = np.stack([s["x"][:], s["z"][:]], 1)
    v = np.stack([s["velocity_0"][:], s["velocity_2"][:]], 1)
    st = h["static"]
    w = np.stack([st["x"][:], st["z"][:]], 1)
    return x[kind == 0], v[kind == 0], np.vstack([w, x[kind != 0]]), float(s.attrs["TimeValue"]), float(s.attrs["dt"])


def persistence(o, vel, dt, g=9.81, rho=1000.0, steps=(1, 2, 5, 20, 100)):
    """The divergence left after k projections of v* = v - g dt on a fixed layout, RMS over fluid and wall
    rows relative to D v* (per unit volume, 1/s), and the pressure of step k at the walls."""
    vs = vel.copy()
    u = vs.reshape(-1)
    Linv = np.linalg.inv(o.L)
    grav = np.zeros_like(vs)
    grav[:, 1] = -g * dt
    grav = grav.reshape(-1)
    u = u + grav
    d0 = o.D @ u
    f, w = o.is_fluid, ~o.is_fluid
    rms = lambda a, m: float(np.sqrt(np.mean(a[m] ** 2))) / o.g.V
    out = [(0, rms(d0, f), rms(d0, w), 0.0, 0.0)]
    k = 0
    for n in range(1, max(steps) + 1):
        dv = o.D @ u
        p = Linv @ (rho / dt * dv + o.extra)
        u = u - dt / (rho * o.g.V) * (o.G @ p)
        if n in steps:
            dn = o.D @ u
            out.append((n, rms(dn, f), rms(dn, w), float(np.abs(p[w]).max()), float(np.abs(p[f]).max())))
        u = u + grav
    return out


def persistence_report(path, idx, variants=VARIANTS):
    fl, v, w, t, dt = snapshot_state(path, idx)
    print(f"{path} snapshot {idx}, t = {t:.4f} s, dt = {dt}")
    g = op.Geometry(0.02)
    for name, kw in variants:
        o = op.Operators(g, fl, w, **kw)
        rows = persistence(o, v, dt)
        print(f"  {name}: " + "; ".join(f"k={n}: div fluid {a:.3g} walls {b:.3g} 1/s, |p| walls {c:.0f} fluid {e:.0f}"
                                         for n, a, b, c, e in rows))


class CaseProjection:
    """One snapshot of a 2D run under the case's operators (the bounded renormalised gradient,
    extrapolated walls, free-slip divergence): v* = v - g dt, the source (rho / dt) D v* + e, the
    realised operator (D G / V in the fluid rows, the walls' extrapolation rows as in L), and the
    interior and free-surface fluid rows (exact_frozen.py, reachable_frozen.py)."""

    rho = 1000.0

    def __init__(self, path, idx, D):
        fl, v, w, self.t, self.dt = snapshot_state(path, idx)
        self.D, self.g = D, op.Geometry(D)
        self.tank_x = float(w[:, 0].max()) - 2.5 * D
        o = self.o = op.Operators(self.g, fl, w, gradient="renormalized_bounded", walls_mode="extrapolated",
                                  divergence="free_slip", tank=(self.tank_x, 0.6))
        u = v.copy()
        u[:, 1] -= 9.81 * self.dt
        self.u = u.reshape(-1)
        self.rhs = self.rho / self.dt * (o.D @ self.u) + o.extra
        self.realised = o.L.copy()
        self.realised[o.is_fluid] = (o.D @ o.G / self.g.V)[o.is_fluid]
        self.surf = o.is_fluid & (o.surface > 0.05 * self.g.A / self.g.R)
        self.inner = o.is_fluid & ~self.surf

    def corrected(self, p):
        """v^{n+1} = v* - dt / (rho V) G p."""
        return self.u - self.dt / (self.rho * self.g.V) * (self.o.G @ p)

    def beside_sensors(self, p):
        """The fluid pressures within 1.5 D of the sensors at 3, 15 and 30 mm on the far wall (None
        where there is no fluid)."""
        o = self.o
        xf, pf = o.x[o.is_fluid], p[o.is_fluid]
        out = []
        for z in (0.003, 0.015, 0.030):
            m = np.hypot(xf[:, 0] - self.tank_x, xf[:, 1] - z) <= 1.5 * self.D
            out.append(pf[m] if m.any() else None)
        return out
