#!/usr/bin/env python3
"""The divergence the projection leaves (Hypothesis 21): from the research loop's diagnostics.csv of
five trials NAME_t1..t5 in runs/accuracy/, the RMS over the rows of D(v*) / V and D(v^(n+1)) / V (1/s) for
interior and free-surface fluid rows, over 0.2-0.35 s (the surge) and 0.45-0.60 s (after the impact), the
mean of the trials. Each run's divergence is its own method's (the renormalised one where it is set).

    python3 reports/accuracy/scripts/divergence_left.py NAME [NAME ...]
"""
import csv, sys
import numpy as np
print("| run | window | D(v*) interior / surface (1/s) | D(v^(n+1)) interior / surface (1/s) |")
print("|---|---|---|---|")
for name in sys.argv[1:]:
    for win in [(0.2,0.35),(0.45,0.6)]:
        a=[]
        for k in range(1,6):
            r=list(csv.DictReader(open(f"runs/accuracy/{name}_t{k}/diagnostics.csv")))
            t=np.array([float(x['time_s']) for x in r]); m=(t>win[0])&(t<win[1])
            a.append([np.sqrt(np.mean(np.array([float(x[c]) for x in r])[m]**2)) for c in ['div_star_interior','div_star_surface','div_interior','div_surface']])
        a=np.mean(a,0)
        print(f"| {name} | {win[0]}-{win[1]} s | {a[0]:.2f} / {a[1]:.2f} | {a[2]:.2f} / {a[3]:.2f} |")
