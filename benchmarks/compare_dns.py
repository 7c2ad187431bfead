"""Table of e_v and eps_t at given times for run directories next to the DNS series.

    python benchmarks/compare_dns.py runs/paper32_nosfs runs/paper32_sigma_f1 [--times 5 9 14]

eps_t of a run is -de_v/dt by central differences over a window of 0.5 time units (the
per-step differences of series.csv carry acoustic oscillations at low resolution).
"""
import argparse
from pathlib import Path

import numpy as np

from sphles.io.series import read_series
from sphles.plots import smooth_dissipation
from sphles.reference import dns_series


def at(t, ts, ys):
    return float(np.interp(t, ts, ys))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+")
    p.add_argument("--times", type=float, nargs="+", default=[5.0, 9.0, 14.0])
    p.add_argument("--window", type=float, default=0.5)
    a = p.parse_args()
    cols = []
    for re in (5000, 1600):
        d = dns_series(re)
        cols.append((f"DNS Re={re}", d["t"], d["e_v"], d["eps_t"]))
    for rd in a.runs:
        s = read_series(Path(rd) / "series.csv")
        cols.append((Path(rd).name, s["t"], s["e_v"], smooth_dissipation(s["t"], s["e_v"],
                                                                        a.window)))
    print("| t | quantity | " + " | ".join(c[0] for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for t in a.times:
        print(f"| {t:g} | e_v | " + " | ".join(f"{at(t, c[1], c[2]):.5f}" for c in cols) + " |")
        print(f"| {t:g} | eps_t | " + " | ".join(f"{at(t, c[1], c[3]):.5f}" for c in cols)
              + " |")


if __name__ == "__main__":
    main()
