"""Explicit subfilter-stress (eddy-viscosity) models: the registry.

A model maps (velocity gradient J, density rho, filter width Delta) to the eddy viscosity
eta_SFS of one particle.  ``none`` is always available.
"""
_MODELS = {"none": None}


def model_names():
    """Names accepted by ``[sfs] model``."""
    return tuple(_MODELS)
