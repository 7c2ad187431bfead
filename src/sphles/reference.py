"""DNS reference series of the Taylor-Green vortex shipped with sphles.

Incompact3d (Dairay et al. 2017, J. Comput. Phys. 337, 252), BSD-3-Clause; see
``sphles/data/incompact3d/``.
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
