"""Snapshots as yt datasets in SI units.

yt reads sphles snapshots with its Gadget HDF5 frontend, which takes units only from its
``unit_base`` argument and otherwise assumes cosmological code units (kpc, 1e10 Msun, km/s).
sphles' code units are SI: metres, kilograms, seconds (the paper's box is 2 pi m with
rho_ref = 1 kg/m^3, so its mass is (2 pi)^3 kg = 248.05 kg).
"""
from __future__ import annotations

from pathlib import Path

#: sphles' code units for yt's Gadget frontend.
SI_UNIT_BASE = {"length": (1.0, "m"), "velocity": (1.0, "m/s"), "mass": (1.0, "kg")}


def load_yt(path, **kwargs):
    """The snapshot ``path`` as a yt dataset in SI units (``yt.load`` with
    ``unit_base = SI_UNIT_BASE``); other keyword arguments go to ``yt.load``.  Needs yt
    (``pip install yt``)."""
    try:
        import yt
    except ImportError:
        raise ImportError("sphles.io.load_yt needs yt: pip install yt") from None
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such snapshot")
    kwargs.setdefault("unit_base", SI_UNIT_BASE)
    return yt.load(str(path), **kwargs)
