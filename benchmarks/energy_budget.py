"""The energy budget of the early e_v overshoot (docs/results.md): for each run directory, the
rise of e_v, e_int and e_tot = e_v + e_int between t = 0 and the e_v maximum in t < 2, the
largest |1 - volume_ratio| and the median/maximum face closure error at that time.

    python benchmarks/energy_budget.py runs/budget/*
"""
import argparse
from pathlib import Path

import numpy as np

from sphles.io.series import read_series


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+")
    a = p.parse_args()
    print("| run | t of e_v max | e_v(0) -> max | e_int(0) -> at max | e_tot(0) -> at max "
          "| 1 - volume_ratio (0 / at max) | closure median / max at max |")
    print("|---|---|---|---|---|---|---|")
    for rd in a.runs:
        s = read_series(Path(rd) / "series.csv")
        m = (s["t"] > 0.2) & (s["t"] < 2.0)
        i = int(np.flatnonzero(m)[np.argmax(s["e_v"][m])])
        print(f"| {Path(rd).name} | {s['t'][i]:.2f} | {s['e_v'][0]:.4f} -> {s['e_v'][i]:.4f} "
              f"| {s['e_int'][0]:.5f} -> {s['e_int'][i]:.5f} "
              f"| {s['e_tot'][0]:.4f} -> {s['e_tot'][i]:.4f} "
              f"| {1 - s['volume_ratio'][0]:.2e} / {1 - s['volume_ratio'][i]:.2e} "
              f"| {s['closure_median'][i]:.2e} / {s['closure_max'][i]:.2e} |")


if __name__ == "__main__":
    main()
