"""e_v(t) and the density deviation max|rho - rho_ref|/rho_ref of run directories at a few
times (paper fig. 8 / App. A), as a Markdown table.

    python benchmarks/fig8_summary.py runs/paper32_nosfs runs/fig8/* [--times 2 5 9 14 20]
"""
import argparse
from pathlib import Path

import numpy as np

from sphles.io.series import read_series


def main():
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+")
    p.add_argument("--times", type=float, nargs="+", default=[2, 5, 9, 12, 14, 20])
    a = p.parse_args()
    print("| run | " + " | ".join(f"t = {t:g}" for t in a.times) + " | max dev (t) | status |")
    print("|---|" + "---|" * (len(a.times) + 2))
    for rd in a.runs:
        s = read_series(Path(rd) / "series.csv")
        dev = np.maximum(s["rho_max"] - 1.0, 1.0 - s["rho_min"])
        cells = []
        for t in a.times:
            if t > s["t"][-1] + 1e-9:
                cells.append("–")
                continue
            i = int(np.searchsorted(s["t"], t - 1e-9))
            cells.append(f"{s['e_v'][i]:.4f} / {dev[i] * 100:.1f} %")
        k = int(np.argmax(dev))
        status = "complete" if s["t"][-1] >= 20 - 1e-9 else f"stopped at t = {s['t'][-1]:.2f}"
        print(f"| {Path(rd).name} | " + " | ".join(cells)
              + f" | {dev[k] * 100:.1f} % ({s['t'][k]:.1f}) | {status} |")


if __name__ == "__main__":
    main()
