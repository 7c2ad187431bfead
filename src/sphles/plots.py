"""Figures: e_v(t) and eps_t(t) (paper fig. 5a,b), optionally against the DNS reference."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io.series import read_series  # noqa: E402


def smooth_dissipation(t, e, window=0.1):
    """eps_t = -de/dt from a series, by central differences over a time window
    (the per-step differences of series.csv are noisy at low resolution)."""
    t = np.asarray(t)
    e = np.asarray(e)
    out = np.full_like(e, np.nan)
    for i in range(len(t)):
        lo = np.searchsorted(t, t[i] - 0.5 * window)
        hi = min(np.searchsorted(t, t[i] + 0.5 * window, side="right") - 1, len(t) - 1)
        if hi > lo:
            out[i] = -(e[hi] - e[lo]) / (t[hi] - t[lo])
    return out


def plot_energy(run_dirs, path, labels=None, reference=True):
    """Plot e_v(t) and eps_t(t) of one or more runs into ``path`` (PNG)."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    if reference:
        from .reference import dns_series
        for re, style in ((5000, "k-"), (1600, "k:")):
            d = dns_series(re)
            a1.plot(d["t"], d["e_v"], style, lw=1.2, label=f"DNS Re = {re}")
            a2.plot(d["t"], d["eps_t"], style, lw=1.2, label=f"DNS Re = {re}")
    for k, rd in enumerate(run_dirs):
        s = read_series(Path(rd) / "series.csv")
        lab = labels[k] if labels else Path(rd).name
        a1.plot(s["t"], s["e_v"], lw=1.5, label=lab)
        a2.plot(s["t"], smooth_dissipation(s["t"], s["e_v"]), lw=1.5, label=lab)
        if np.any(s["eps_visc"] > 0):
            a2.plot(s["t"], s["eps_visc"], lw=0.8, ls="--", label=lab + r" $\eta\langle|\omega|^2\rangle$")
    a1.set_xlabel("t"); a1.set_ylabel(r"$e_v$"); a1.set_title("kinetic energy")
    a2.set_xlabel("t"); a2.set_ylabel(r"$\epsilon_t = -\mathrm{d}e_v/\mathrm{d}t$")
    a2.set_title("dissipation rate")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
