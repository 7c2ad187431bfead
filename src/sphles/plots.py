"""Figures: e_v(t) and eps_t(t) (paper fig. 5a,b), optionally against the DNS reference.

The DNS is the 3-D Taylor-Green vortex: a figure with a planar (2-D) run leaves it out (and
says so); a taylor_green_2d run is drawn with its exact decay instead,
e_v(t) = e_v(0) exp(-4 nu t), eps_t = 4 nu e_v (nu = eta / rho_ref; the velocity amplitude
decays as exp(-nu |k|^2 t) = exp(-2 nu t), |k|^2 = 2: cases.taylor_green_2d).
"""
from __future__ import annotations

import sys
import tomllib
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


def _config(run_dir):
    p = Path(run_dir) / "config.toml"
    if not p.exists():
        return {}
    with open(p, "rb") as fh:
        return tomllib.load(fh)


def exact_tgv2d(config, t, e0):
    """(e_v, eps_t) of the 2-D Taylor-Green vortex at times t from e_v(0) = e0 (module
    docstring), or None when the run is not that case or has no viscosity."""
    case, fluid = config.get("case", {}), config.get("fluid", {})
    eta = float(fluid.get("eta", 0.0))
    if case.get("name") != "taylor_green_2d" or not eta > 0:
        return None
    nu = eta / float(fluid.get("rho_ref", 1.0))
    e = e0 * np.exp(-4.0 * nu * np.asarray(t))
    return e, 4.0 * nu * e


def plot_energy(run_dirs, path, labels=None, reference=True, stream=None):
    """Plot e_v(t) and eps_t(t) of one or more runs into ``path`` (PNG); the DNS reference
    only when no run is planar (module docstring)."""
    from .diagnostics.analyze import config_dimension
    stream = sys.stdout if stream is None else stream
    configs = [_config(rd) for rd in run_dirs]
    planar = [Path(rd).name for rd, c in zip(run_dirs, configs) if config_dimension(c) == 2]
    if reference and planar:
        stream.write(f"plot: no DNS reference (the 3-D Taylor-Green vortex) with the planar "
                     f"run(s) {', '.join(planar)}\n")
        reference = False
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
        ex = exact_tgv2d(configs[k], s["t"], float(s["e_v"][0])) if len(s["t"]) else None
        if ex is not None:
            a1.plot(s["t"], ex[0], "k:", lw=1.0, label=lab + " exact (2-D TGV)")
            a2.plot(s["t"], ex[1], "k:", lw=1.0, label=lab + " exact (2-D TGV)")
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
