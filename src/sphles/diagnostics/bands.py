"""Spectral bands and kernel-scale measures of an analysed run (docs/noise_mitigation.md).

The paper's fig. 1 splits an SPH spectrum into a properly resolved range, an energy-deficit
range below the kernel wavenumber and a Lagrangian noise range above it, and states the
incompatibility as what an eddy-viscosity model does to them: it should take energy from the
noise in favour of the deficit range; incompatible models barely reduce the noise and
exacerbate the deficit.  The bands here are fixed in units of k_kern = 2 pi / D_K (paper
section 5, docs/diagnostics.md), so that runs of different resolution and method compare:

- resolved  k <= k_kern / 2,
- deficit   k_kern / 2 < k <= k_kern,
- noise     k > k_kern.

Beside them, per snapshot: the peculiar velocity u_pec = sqrt(|tau_imp|_F / rho) (paper eqs.
4.5-4.6: tau_imp = -sum_j m_j W_ij dv_ij dv_ij^T is rho times the kernel-scale velocity
covariance), mass-weighted mean and 95th percentile, and the R-index (eq. 4.7) mean and 5th,
50th and 95th percentiles.  ``sfs_pairs`` finds, among runs, each run with an SFS model and
the run that differs from it only in ``[sfs]``: what the model withdraws per band is the
difference of the two.
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from ..io.snapshots import read_snapshot
from ..config import SCHEMA
from ..study import IGNORED_KEYS
from .analyze import analysis_groups

#: (name, lower, upper edge in units of k_kern); a shell k is in a band if lower < k <= upper
BANDS = (("resolved", 0.0, 0.5), ("deficit", 0.5, 1.0), ("noise", 1.0, math.inf))


def band_energies(k, E, k_kern):
    """{band: sum of E over the shells k in it} (the spectrum of ``spectrum.py``, sum E = e_v)."""
    k, E = np.asarray(k), np.asarray(E)
    return {name: float(np.sum(E[(k > lo * k_kern) & (k <= hi * k_kern)]))
            for name, lo, hi in BANDS}


def peculiar_velocity(tau_norm, rho, m):
    """(mass-weighted mean, 95th percentile) of u_pec = sqrt(|tau_imp|_F / rho)."""
    u = np.sqrt(np.maximum(np.asarray(tau_norm), 0.0) / np.asarray(rho))
    w = np.asarray(m) / np.sum(m)
    return float(np.sum(w * u)), float(np.percentile(u, 95))


def run_bands(run_dir, times=None, tol=1e-6):
    """{t: {'bands': {...}, 'pec': (mean, p95), 'R': (mean, p5, p50, p95), 'k_kern': ...}}
    of the analysed snapshots of ``run_dir`` (``sphles analyze``); with ``times``, only the
    snapshots within ``tol`` of one of them, keyed by that requested time (so callers look
    them up by it).  Empty when the run has no analysis."""
    run_dir = Path(run_dir)
    out = {}
    for name, g in analysis_groups(run_dir):
        t = float(g.attrs["Time"])
        if times is not None:
            t = next((w for w in times if abs(t - w) < tol), None)
            if t is None:
                continue
        if "spectrum" not in g or not (run_dir / f"{name}.h5").exists():
            continue
        snap = read_snapshot(run_dir / f"{name}.h5")
        order = np.argsort(snap["ParticleIDs"])      # analysis.h5 is in id order
        m = np.asarray(snap["Masses"])[order]
        rho = np.asarray(snap["Density"])[order] if "Density" in snap else np.ones_like(m)
        R = np.asarray(g["RIndex"])
        k_kern = float(g.attrs["k_kern"])
        out[t] = {"bands": band_energies(g["spectrum/k"][()], g["spectrum/E"][()], k_kern),
                  "pec": peculiar_velocity(g["ImplicitSFSNorm"][()], rho, m),
                  "R": (float(np.mean(R)), *(float(np.percentile(R, q)) for q in (5, 50, 95))),
                  "k_kern": k_kern}
    return out


def sfs_width_and_rest(config):
    """(filter width f of a resolved configuration's SFS model, 0 without one; a key of the
    rest of the configuration, [sfs] and the bookkeeping keys left out).  ``config``: the
    TOML text of a run's config.toml or its parsed table."""
    cfg = tomllib.loads(config) if isinstance(config, str) else dict(config)
    sfs = cfg.pop("sfs", {})
    f = float(sfs.get("filter_width", 0.0)) if sfs.get("model", "none") != "none" else 0.0
    # an option the run's version did not write yet (added since) has its default: two
    # runs that differ only in that are the same configuration
    for sec, opts in SCHEMA.items():
        if sec in cfg:
            for k, opt in opts.items():
                cfg[sec].setdefault(k, opt.default)
    rest = {sec: {k: v for k, v in vals.items() if (sec, k) not in IGNORED_KEYS}
            for sec, vals in cfg.items()}
    return f, json.dumps(rest, sort_keys=True)


def sfs_pairs(configs):
    """[(run without SFS, run with SFS, f)] among ``configs`` ({name: configuration, as
    ``sfs_width_and_rest`` takes it}, in order): each run with an SFS model and the run that
    differs from it only in [sfs] and has none."""
    keyed = {name: sfs_width_and_rest(c) for name, c in configs.items()}
    base = {rest: name for name, (f, rest) in keyed.items() if f == 0}
    return [(base[rest], name, f) for name, (f, rest) in keyed.items()
            if f > 0 and rest in base]


def withdrawn(base_bands, sfs_bands):
    """{band: (E_base - E_sfs, its share of E_base, or None for a band without energy)}:
    what the SFS model withdraws from each band.  A band holding less than 1e-6 of the
    base run's energy (at 24^3 the resolved band holds only the shell k = 1, empty for the
    Taylor-Green vortex) has no share."""
    total = sum(base_bands.values())
    out = {}
    for name, _, _ in BANDS:
        a, b = base_bands[name], sfs_bands[name]
        out[name] = (a - b, None if abs(a) < 1e-6 * total else (a - b) / a)
    return out


def withdrawn_cells(base_bands, sfs_bands):
    """Table cells of :func:`withdrawn`, one per band: "+E (+share %)", or "–" for a band
    without energy."""
    d = withdrawn(base_bands, sfs_bands)
    return ["–" if d[n][1] is None else f"{d[n][0]:+.3e} ({100 * d[n][1]:+.0f} %)"
            for n, _, _ in BANDS]
