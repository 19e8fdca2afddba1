#!/usr/bin/env python3
"""Hypothesis 21's tables (reports/accuracy/README.md): the Lobovsky 2D case with the renormalised
divergence (`divergence = "renormalized_bounded"`) at D = 20, 10 and 5 mm, five trials each, in the
tables of targets.md (convergence in space, the D = 5 mm targets).

    for d in 20 10 5; do
      fvp trials reports/accuracy/cases/targets/space2d_d${d}_rd.toml -n 5 --threads 1 \
          -o runs/accuracy_targets_rd/space2d_d${d}_rd
    done
    python3 reports/accuracy/scripts/divergence_tables.py [RUNS]   # RUNS: runs/accuracy_targets_rd
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import targets as T  # noqa: E402  (the tables' own code)

runs = sys.argv[1] if len(sys.argv) > 1 else os.path.join(T.ROOT, "runs", "accuracy_targets_rd")
names = ["space2d_d20_rd", "space2d_d10_rd", "space2d_d5_rd"]
lines, verdicts = T.space_table(runs, names, ["D = 20 mm", "D = 10 mm", "D = 5 mm"])
print("\n".join(lines))
print(f"\n{sum(verdicts)} of {len(verdicts)} errors fall or stay within the spread.\n")
rows, ok = T.d5_targets(runs, "space2d_d5_rd")
print("| figure | mean ± 95 % half-width | target | |\n|---|---|---|---|")
print("\n".join(rows))
print(f"\n{sum(ok)} of {len(ok)} met.")
