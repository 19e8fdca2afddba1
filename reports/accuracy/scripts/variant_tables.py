#!/usr/bin/env python3
"""The tables of targets.md (convergence in space, the D = 5 mm targets) for a variant of the Lobovsky
2D case at D = 20, 10 and 5 mm, five trials each: Hypothesis 21's renormalised divergence (`rd`,
`divergence = "renormalized_bounded"`) or Hypothesis 22's reachable source (`rs`,
`pressure_source = "reachable"`), reports/accuracy/README.md.

    for d in 20 10 5; do
      fvp trials reports/accuracy/cases/targets/space2d_d${d}_rd.toml -n 5 --threads 1 \
          -o runs/accuracy_targets_rd/space2d_d${d}_rd
    done
    python3 reports/accuracy/scripts/variant_tables.py rd [RUNS]   # RUNS: runs/accuracy_targets_rd
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import targets as T  # noqa: E402  (the tables' own code)

variant = sys.argv[1] if len(sys.argv) > 1 else "rd"
runs = sys.argv[2] if len(sys.argv) > 2 else os.path.join(T.ROOT, "runs", f"accuracy_targets_{variant}")
names = [f"space2d_d{d}_{variant}" for d in (20, 10, 5)]
present = [n for n in names if os.path.isdir(os.path.join(runs, n))]
labels = {f"space2d_d{d}_{variant}": f"D = {d} mm" for d in (20, 10, 5)}
lines, verdicts = T.space_table(runs, present, [labels[n] for n in present])
print("\n".join(lines))
print(f"\n{sum(verdicts)} of {len(verdicts)} errors fall or stay within the spread.\n")
if names[-1] in present:
    rows, ok = T.d5_targets(runs, names[-1])
    print("| figure | mean ± 95 % half-width | target | |\n|---|---|---|---|")
    print("\n".join(rows))
    print(f"\n{sum(ok)} of {len(ok)} met.")
