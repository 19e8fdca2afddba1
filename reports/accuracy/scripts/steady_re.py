"""Frozen-layout still water (steady_lattice.steady) at r_e = 3.1, 2.5, 2.1 D on the cubic lattice, 2D:
the fitted bottom pressure and slope against rho g h and the largest speed after 300 steps (Hypothesis 15).

    cd reports/accuracy/scripts && python3 steady_re.py
"""
import operators as op
import spectrum as s
import steady_lattice as sl

D = 0.02
L, H, HW = 0.3, 0.26, 0.2
FLUID, WALLS, _ = s.lattice(round(L / D), round(HW / D), round(H / D), d=D)
BASE_INIT = op.Geometry.__init__

for re in (3.1, 2.5, 2.1):
    # steady() builds its Geometry with the default r_e; this one gives it `re` instead.
    def init(self, d, re_over_d=3.1, _re=re):
        BASE_INIT(self, d, _re)

    op.Geometry.__init__ = init
    for name, kw in [("paper walls", {}), ("extrapolated walls", dict(walls_mode="neumann"))]:
        bottom, slope, vmax, _ = sl.steady(FLUID, WALLS, HW, D, kw, K=300)
        print(f"r_e = {re} D, {name}: bottom {100 * bottom:+.2f} %, slope {100 * slope:+.2f} %, "
              f"largest speed after 300 frozen steps {vmax:.2e} m/s")
