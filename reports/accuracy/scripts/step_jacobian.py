#!/usr/bin/env python3
"""The whole time step of still water, linearised: which modes of positions and velocities grow, and how
fast (Hypothesis 16).

    step_jacobian.py check BEFORE_DIR AFTER_DIR      one step in numpy from BEFORE's snapshot against the
                                                     run AFTER, one step later (relax.h5 of `fvp relax`)
    step_jacobian.py modes RUN_DIR [DT] [VARIANT]    the eigenvalues of the step's Jacobian at RUN's snapshot
    step_jacobian.py scan NPZ [DT ...]               the same at other steps, from the Jacobian `modes` saved
                                                     (JACOBIAN_NPZ=NPZ)

The step is docs/method.md §4 with the 2D cases' method (extrapolated walls, the bounded renormalised
gradient, free-slip walls in the divergence) on the run's own layout, r_e and lattice: v* = v + g dt,
L p = (rho / dt) D v* (+ the walls' hydrostatic rows), clipping, v' = v* - dt / (rho V) G p, x' = x + dt v'
(viscosity, 1e-7 of the step here, is left out). The Jacobian of (x, v) -> (x', v') is exact in v (the
step is linear in v for a fixed layout and clipping set) and by central differences in x (1e-7 D). An
eigenvalue mu gives a growth rate ln|mu| / dt per second and a frequency arg(mu) / (2 pi dt).
VARIANT: `case` (the default), `paper_gradient`, `paper_walls`, `corrected` (the corrected Laplacian),
`adjoint` (G = -D^T, a research form).
"""
import json
import math
import os
import sys

import h5py
import numpy as np

import operators as op

RHO, GRAV = 1000.0, 9.81

VARIANTS = {
    "case": dict(gradient="renormalized_bounded", walls_mode="extrapolated", divergence="free_slip"),
    "paper_gradient": dict(walls_mode="extrapolated", divergence="free_slip"),
    "paper_walls": dict(gradient="renormalized_bounded", divergence="free_slip"),
    "corrected": dict(gradient="renormalized_bounded", walls_mode="extrapolated", divergence="free_slip",
                      kappa="corrected"),
    # a research form, not an option of fvp: the gradient as the divergence's negative adjoint, G = -D^T,
    # pressure forces that do no work on a field D calls solenoidal; with the paper's walls and no-slip
    # divergence (the extrapolated walls' rows carry no divergence, so -D^T would feel no wall pressure)
    "adjoint": dict(gradient="renormalized_bounded"),
}


def geometry(d, re_over_d, lattice):
    """op.Geometry with alpha on the lattice in use (method.rs `lattice_alpha`)."""
    g = op.Geometry(d, re_over_d)
    if lattice == "close_packed":
        a = math.sqrt(2 / math.sqrt(3))
        s0, s2 = a / 2, a * math.sqrt(3) / 2
        m = math.ceil(re_over_d / s0) + 1
        total = 0.0
        for i in range(-m, m + 1):
            for k in range(-m, m + 1):
                if (i + k) % 2:
                    continue
                r = math.hypot(i * s0, k * s2)
                if 0 < r < re_over_d:
                    total += (re_over_d - r) / (re_over_d - 1) * math.asin(min(1.0, (1 / math.sqrt(math.pi)) / r))
        g.alpha = math.pi / total
    return g


def load(run):
    meta = json.load(open(os.path.join(run, "relax.json")))
    h = h5py.File(os.path.join(run, "relax.h5"), "r")
    text = h["case/text"][()]
    text = text.decode() if hasattr(text, "decode") else str(text)
    re_over_d = 3.1
    lattice = "cubic"
    for line in text.splitlines():
        if line.startswith("effective_radius_over_spacing"):
            re_over_d = float(line.split("=")[1])
        if line.startswith("lattice"):
            lattice = line.split("=")[1].strip().strip('"')
    s = h["Step#0"]
    kind = s["kind"][:]
    xz = np.stack([s["x"][:], s["z"][:]], 1)
    v = np.stack([s["vectors/velocity"][:, 0], s["vectors/velocity"][:, 2]], 1)
    st = h["static"]
    walls = np.vstack([np.stack([st["x"][:], st["z"][:]], 1), xz[kind != 0]])
    fluid_ids = s["id"][:][kind == 0]
    return dict(d=meta["spacing_m"], re=re_over_d, lattice=lattice, x=xz[kind == 0], v=v[kind == 0],
                p=s["pressure"][:][kind == 0], ids=fluid_ids, walls=walls, n_gate=int((kind != 0).sum()),
                tank=(meta["tank_snapped_m"][0], None), t=float(s.attrs["TimeValue"]),
                dt=float(s.attrs["dt"]))


class Step:
    def __init__(self, state, variant="case", dt=None, clip=True):
        self.s = state
        self.g = geometry(state["d"], state["re"], state["lattice"])
        self.kw = dict(VARIANTS[variant])
        self.variant = variant
        if self.kw.get("divergence") == "free_slip":
            self.kw.update(tank=state["tank"], n_gate=state["n_gate"])
        self.dt = dt or state["dt"]
        self.clip = clip
        self.keep = None  # the clipping set, frozen for the linearisation

    def ops(self, x):
        o = op.Operators(self.g, x, self.s["walls"], **self.kw)
        if self.variant == "adjoint":
            o.G = -o.D.T.copy()
        return o

    def pressure(self, o, vstar):
        p = np.linalg.solve(o.L, RHO / self.dt * (o.D @ vstar.reshape(-1)) + o.extra)
        # the solve's rows are -L p = ... in the Rust code; operators.py's L carries the sign
        if self.clip:
            if self.keep is None:
                self.keep = p >= 0
            p = np.where(self.keep, p, 0.0)
        return p

    def __call__(self, x, v):
        o = self.ops(x)
        vstar = v + np.array([0.0, -GRAV * self.dt])
        p = self.pressure(o, vstar)
        v1 = vstar.reshape(-1) - self.dt / (RHO * self.g.V) * (o.G @ p)
        v1 = v1.reshape(-1, 2)
        return x + self.dt * v1, v1, p[o.is_fluid], o


def check(before, after):
    b, a = load(before), load(after)
    step = Step(b, dt=a["dt"])
    x1, v1, p1, o = step(b["x"], b["v"])
    order = np.argsort(a["ids"])
    ob = np.argsort(b["ids"])
    assert np.array_equal(a["ids"][order], b["ids"][ob])
    dx = np.abs(x1[ob] - a["x"][order]).max()
    dv = np.abs(v1[ob] - a["v"][order]).max()
    dp = np.abs(p1[ob] - a["p"][order]).max()
    print(f"one step from t = {b['t']:.4f} s (dt = {a['dt']:g} s): |x - x_run| {dx:.2e} m, |v - v_run| {dv:.2e} m/s "
          f"(largest |v| {np.abs(a['v']).max():.2e}), |p - p_run| {dp:.2e} Pa (largest p {a['p'].max():.1f} Pa)")


def modes(run, dt=None, variant="case"):
    s = load(run)
    step = Step(s, variant, dt)
    # about the layout at rest: the still water's equilibrium has v = 0, and so d v' / d x = K dt with K
    # independent of dt (v* = g dt), which lets `scan` vary the step
    x0, v0 = s["x"], np.zeros_like(s["v"])
    _, _, _, o = step(x0, v0)
    nf, d = len(x0), s["d"]
    n = 2 * nf
    # d v' / d v = I - G L^-1 D / V on the clipped set
    linv = np.linalg.solve(o.L, o.D)
    G = o.G[:, :] * np.where(step.keep, 1.0, 0.0)[None, :] if step.clip else o.G
    P = np.eye(n) - G @ linv / step.g.V
    # d v' / d x by central differences
    eps = 1e-7 * d
    dvdx = np.zeros((n, n))
    for c in range(n):
        xp, xm = x0.copy(), x0.copy()
        xp.reshape(-1)[c] += eps
        xm.reshape(-1)[c] -= eps
        dvdx[:, c] = (step(xp, v0)[1].reshape(-1) - step(xm, v0)[1].reshape(-1)) / (2 * eps)
    h = step.dt
    save = os.environ.get("JACOBIAN_NPZ")
    if save:
        np.savez(save, P=P, K=dvdx / h, x=x0, d=d, h=h)
    J = np.block([[np.eye(n) + h * dvdx, h * P], [dvdx, P]])
    mu, vec = np.linalg.eig(J)
    rate = np.log(np.abs(mu)) / h
    freq = np.abs(np.angle(mu)) / (2 * np.pi * h)
    order = np.argsort(-rate)
    top = x0[:, 1].max()
    print(f"{run} at t = {s['t']:.4f} s, dt = {h:g} s, variant {variant}: {nf} fluid particles, "
          f"{(~step.keep).sum() if step.clip else 0} rows clipped")
    print("  growth 1/s | frequency Hz | share of |mode|^2 in the top 1.5 D | wavelength of its surface part, D")
    for k in order[:12]:
        w = np.abs(vec[:, k]) ** 2
        w = (w[:n] + w[n:]).reshape(nf, 2).sum(1)
        w /= w.sum()
        near = top - x0[:, 1] < 1.5 * d
        # the dominant wavelength of the mode's vertical velocity at the surface, along x
        vz = vec[n:, k].reshape(nf, 2)[:, 1]
        sel = np.argsort(x0[near, 0])
        xs, ys = x0[near, 0][sel], np.real(vz[near][sel] * np.exp(-1j * np.angle(vz[near][sel]).mean()))
        grid = np.arange(xs.min(), xs.max(), d / 2)
        yi = np.interp(grid, xs, ys) * np.hanning(len(grid))
        amp = np.abs(np.fft.rfft(yi))
        fr = np.fft.rfftfreq(len(grid), d / 2)
        amp[0] = 0
        lam = 1 / fr[np.argmax(amp)] / d
        print(f"  {rate[k]:+9.3f} | {freq[k]:8.2f} | {w[near].sum():.2f} | {lam:.1f}")


def scan(npz, dts):
    """From a saved Jacobian (JACOBIAN_NPZ=FILE step_jacobian.py modes ...): the fastest-growing mode at
    other steps, J(dt) = [[I + dt^2 K, dt P], [dt K, P]], and the spectrum of P alone."""
    f = np.load(npz)
    P, K = f["P"], f["K"]
    n = len(P)
    ev = np.linalg.eigvals(P)
    print(f"P: largest |eigenvalue| {np.abs(ev).max():.6f}; eigenvalues with |.| > 1 + 1e-9: "
          f"{(np.abs(ev) > 1 + 1e-9).sum()}; real parts in [{ev.real.min():.4f}, {ev.real.max():.4f}]")
    for dt in dts:
        J = np.block([[np.eye(n) + dt * dt * K, dt * P], [dt * K, P]])
        mu = np.linalg.eigvals(J)
        rate = np.log(np.abs(mu)) / dt
        k = np.argmax(rate)
        osc = np.abs(np.angle(mu)) > 1e-9
        kk = np.argmax(np.where(osc, rate, -np.inf))
        print(f"  dt {dt:.1e} s: fastest growth {rate[k]:+.3f} /s at {abs(np.angle(mu[k])) / (2 * np.pi * dt):.2f} Hz; "
              f"fastest oscillating {rate[kk]:+.3f} /s at {abs(np.angle(mu[kk])) / (2 * np.pi * dt):.2f} Hz")


if __name__ == "__main__":
    a = sys.argv[1:]
    if not a:
        sys.exit(__doc__)
    if a[0] == "check":
        check(a[1], a[2])
    elif a[0] == "scan":
        scan(a[1], [float(v) for v in a[2:]] or [5e-5, 1e-4, 2e-4, 5e-4, 1e-3])
    elif a[0] == "modes":
        modes(a[1], float(a[2]) if len(a) > 2 and a[2] != "-" else None, a[3] if len(a) > 3 else "case")
