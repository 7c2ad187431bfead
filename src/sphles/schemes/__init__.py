"""The schemes sphles runs, each a unit (:mod:`sphles.schemes.base`):

- ``wcmfm``: the weakly compressible meshless finite-mass method of the paper (GIZMO's MFM;
  docs/method.md sections 1-6c);
- ``delta_plus_sph``: weakly compressible SPH with density diffusion and particle shifting
  (Sun et al. 2017; docs/method.md section 6d).

``[scheme] method`` picks one; the driver, backends, snapshots, checkpoints and MPI halos
take the fields and passes from it.
"""
from importlib import import_module

from ..engine import SERIES_MAXS, SERIES_MINS, SERIES_SUMS, Field, Pass, real_params
from .base import Scheme, lattice_smoothing_length

#: method name -> module that defines ``SCHEME`` (relative to this package, so that a second
#: copy of the package imported under another name, as compare_revisions.py --in-process
#: does, finds its own schemes)
METHODS = {"wcmfm": ".wcmfm", "delta_plus_sph": ".delta_plus"}


def get_scheme(method="wcmfm") -> Scheme:
    """The scheme of ``[scheme] method``."""
    try:
        module = METHODS[method]
    except KeyError:
        raise ValueError(f"unknown scheme method {method!r}; allowed: "
                         + ", ".join(METHODS)) from None
    return import_module(module, __name__).SCHEME


__all__ = ["Field", "Pass", "Scheme", "METHODS", "get_scheme", "SERIES_SUMS", "SERIES_MINS",
           "SERIES_MAXS", "lattice_smoothing_length", "real_params"]
