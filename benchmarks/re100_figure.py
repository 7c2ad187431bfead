"""e_v and eps_t of Re = 100 runs against the spectral reference of validation/ (the study
report draws the paper's Re = 1e4 DNS only).

    python benchmarks/re100_figure.py runs/methods_re100/{wcmfm_24,dplus_24,wcmfm_32,dplus_32} \
        -o docs/figures/methods_re100.png
"""
import argparse
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from noise_bands import reference, series, smoothed_rate  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("-o", "--output", default="re100.png")
    a = ap.parse_args(argv)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    label, tr, er = reference(a.runs[0])
    a1.plot(tr, er, "k-", lw=1.5, label=label)
    t2, r2 = smoothed_rate(tr, er)
    a2.plot(t2, r2, "k-", lw=1.5, label=label)
    for run in a.runs:
        t, e = series(run)
        a1.plot(t, e, lw=1.2, label=Path(run).name)
        ts, rs = smoothed_rate(t, e)
        a2.plot(ts, rs, lw=1.2, label=Path(run).name)
    a1.set(xlabel="t", ylabel="e_v", title="kinetic energy")
    a2.set(xlabel="t", ylabel="eps_t = -de_v/dt (0.5 window)", title="dissipation rate")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.output, dpi=110)
    print(a.output)


if __name__ == "__main__":
    main()
