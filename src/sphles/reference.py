"""Reference series of the Taylor-Green vortex shipped with sphles.

DNS: Incompact3d (Dairay et al. 2017, J. Comput. Phys. 337, 252), BSD-3-Clause; see
``sphles/data/incompact3d/``.  GIZMO's MFM on sphles' own 24^3 initial particles: see
``sphles/data/gizmo/README.md``.
"""
from importlib import resources

import numpy as np

AVAILABLE = (1600, 5000)


def dns_series(re):
    """{'t', 'e_v', 'eps_t', 'eps'} of the DNS at Reynolds number ``re`` (1600 or 5000)."""
    if re not in AVAILABLE:
        raise ValueError(f"no DNS series for Re = {re}; available: {AVAILABLE}")
    path = resources.files("sphles") / "data" / "incompact3d" / f"TGV_Re{re}.dat"
    d = np.loadtxt(str(path), comments="#")
    return {"t": d[:, 0], "e_v": d[:, 1], "eps_t": d[:, 2], "eps": d[:, 3]}


GIZMO_RUNS = ("gizmo_re100_n24_p25", "gizmo_re100_n24_gamma4", "gizmo_re1e4_n24_p25",
              "gizmo_re1e4_n24_gamma4",
              # 2026-12-17 (data/gizmo/README.md): rerun, viscosity off, tight neighbour
              # number, and the ensembles of starts perturbed by case.jitter = 1e-6
              "gizmo_re100_n24_p25_baseline", "gizmo_re100_n24_p25_viscoff",
              "gizmo_re100_n24_p25_tightngb", "gizmo_re100_n24_p25_jitter_1",
              "gizmo_re100_n24_p25_jitter_2", "gizmo_re100_n24_p25_jitter_3",
              "gizmo_re100_n24_p25_viscoff_jitter_1", "gizmo_re100_n24_p25_viscoff_jitter_2",
              # 2026-12-24: one step for all particles (FORCE_EQUAL_TIMESTEPS), at GIZMO's
              # own step choice and all at 10/1024
              "gizmo_re100_n24_p25_equaldt_jitter_1", "gizmo_re100_n24_p25_equaldt_jitter_2",
              "gizmo_re100_n24_p25_viscoff_equaldt_jitter_1",
              "gizmo_re100_n24_p25_dt1024_jitter_1", "gizmo_re100_n24_p25_dt1024_jitter_2",
              "gizmo_re100_n24_p25_viscoff_dt1024_jitter_1",
              "gizmo_re100_n24_p25_viscoff_dt1024_jitter_2")


def gizmo_series(name):
    """{'t', 'e_v'} of one GIZMO run (``GIZMO_RUNS``; data/gizmo/README.md)."""
    if name not in GIZMO_RUNS:
        raise ValueError(f"no GIZMO series {name!r}; available: {GIZMO_RUNS}")
    path = resources.files("sphles") / "data" / "gizmo" / f"{name}.txt"
    d = np.loadtxt(str(path), comments="#")
    return {"t": d[:, 0], "e_v": d[:, 1]}


def ensemble_mean(series, t):
    """Mean over the runs ``series`` (dicts with 't', 'e_v') of e_v interpolated at t."""
    return np.mean([np.interp(t, s["t"], s["e_v"]) for s in series], axis=0)
