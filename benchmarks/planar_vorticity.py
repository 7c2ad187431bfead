"""The vorticity omega_z = dv/dx - du/dy of planar (2-D) snapshots, one panel per snapshot.

    python benchmarks/planar_vorticity.py RUN_DIR [RUN_DIR ...] --out figure.png [--time T]

Reads each run's snapshot nearest to ``--time`` (default: its last), takes omega_z from the
particles' VelocityGradient (the scheme's own limited or renormalised gradient, the 2x2 block
of a planar snapshot: J[a, b] = dv_a/dx_b) and draws the particles coloured by it, the
standard view of the double shear layer (Minion & Brown 1997, fig. 1-4).  Prints per run the
extremes of omega_z and e_v against its value at t = 0 (series.csv).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sphles.io.snapshots import read_snapshot


def snapshots(run):
    return sorted(Path(run).glob("snapshot_*.h5"))


def vorticity(snap):
    J = snap["VelocityGradient"]
    return J[:, 1, 0] - J[:, 0, 1]


def energy_ratio(run, t):
    """e_v(t) / e_v(0) from the run's series.csv (the row nearest t)."""
    d = np.genfromtxt(Path(run) / "series.csv", delimiter=",", names=True)
    return float(d["e_v"][np.argmin(np.abs(d["t"] - t))] / d["e_v"][0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--time", type=float, default=None)
    ap.add_argument("--labels", nargs="*", default=None)
    a = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(a.runs), figsize=(4.6 * len(a.runs), 4.2), squeeze=False)
    for k, run in enumerate(a.runs):
        files = snapshots(run)
        if not files:
            raise SystemExit(f"{run}: no snapshot_*.h5")
        snaps = [read_snapshot(f) for f in files]
        times = np.array([s["Time"] for s in snaps])
        pick = len(snaps) - 1 if a.time is None else int(np.argmin(np.abs(times - a.time)))
        s = snaps[pick]
        w = vorticity(s)
        x = s["Coordinates"]
        lim = float(np.percentile(np.abs(w), 99.5))
        ax = axes[0, k]
        ax.scatter(x[:, 0], x[:, 1], c=w, s=2.0, cmap="RdBu_r", vmin=-lim, vmax=lim,
                   linewidths=0)
        label = a.labels[k] if a.labels else Path(run).name
        ax.set_title(f"{label}: omega_z, t = {s['Time']:.3f}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(0, s["BoxLengths"][0])
        ax.set_ylim(0, s["BoxLengths"][1])
        print(f"{label}: t = {s['Time']:.4f}, omega_z in [{w.min():.3f}, {w.max():.3f}], "
              f"e_v / e_v(0) = {energy_ratio(run, s['Time']):.4f}")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"figure: {a.out}")


if __name__ == "__main__":
    main()
