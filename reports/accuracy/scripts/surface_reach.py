"""How deep the free-surface term of the Laplacian reaches, on the cubic lattice (reports/accuracy, Hypothesis 15).

    python3 reports/accuracy/scripts/surface_reach.py

For a particle in row m below a flat free surface (row 1 the top row, its centre D/2 below the surface), the
neighbours above the surface are missing: the row's uncovered area A - S_i is what those neighbours' dS_ij
would have been, and the Laplacian's last term exposes it to p = 0 at the distance R (docs/method.md §3).
For the hydrostatic pressure p = rho g (depth) the Laplacian of the present pairs is
rho g sum_missing cos(theta_j) dS_j / r_j * r_j = rho g sum_missing (dz_j / r_j) dS_j, so the row's equation
L_i(p) = 0 holds only if p_i = rho g R sum_missing (dz_j / r_j) dS_j / sum_missing dS_j. The script prints
that pressure beside the hydrostatic one, (m - 1/2) rho g D, for each row and effective radius r_e / D: where
the two differ the solve cannot give a linear pressure, and the gradient of what it gives does not balance
gravity.
"""
import itertools
import math


def rows(dim, re, nrows=4):
    D = 1.0
    R = D / math.sqrt(math.pi) if dim == 2 else D / (4 * math.pi / 3) ** (1 / 3)
    A = 2 * math.pi * R if dim == 2 else 4 * math.pi * R * R
    m = math.ceil(re)
    offs = [o for o in itertools.product(range(-m, m + 1), repeat=dim) if any(o) and math.dist(o, [0] * dim) < re]

    def raw(r):
        w = (re - r) / (re - D)
        b = math.asin(min(1.0, R / r))
        return 2 * R * w * b if dim == 2 else 4 * R * R * w * b * b

    alpha = A / sum(raw(math.dist(o, [0] * dim)) for o in offs)
    out = []
    for row in range(1, nrows + 1):
        missing = [o for o in offs if o[-1] > row - 1]
        s = sum(alpha * raw(math.dist(o, [0] * dim)) for o in missing)
        c = sum(o[-1] / math.dist(o, [0] * dim) * alpha * raw(math.dist(o, [0] * dim)) for o in missing)
        out.append((row, s / A, R * c / s if s else float("nan"), row - 0.5))
    return len(offs), out


def main():
    for dim in (2, 3):
        for re in (3.1, 2.5, 2.1):
            n, out = rows(dim, re)
            cells = "; ".join(f"row {r}: uncovered {100 * s:.1f} % of A, asks {p:.2f} (hydrostatic {h:.1f})"
                              for r, s, p, h in out if s > 0)
            print(f"{dim}D, r_e = {re} D, {n} neighbours: {cells} [rho g D]")


if __name__ == "__main__":
    main()
