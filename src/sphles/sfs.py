"""Explicit subfilter-stress (eddy-viscosity) models: the public registry.

A model is one small plain-Python function ``model(J, rho, delta, C) -> eta_SFS``:

- ``J``: the particle's limited velocity gradient, a row-major 9-tuple, J[3a+b] = dv_a/dx_b;
- ``rho``: its density; ``delta``: the filter width Delta = f D_K = 2 f H;
- ``C``: the model constant (``[sfs] constant``, or the default given at registration).

It must use only scalars, tuples and ``math`` so numba can compile it for every backend.
Adding a model takes a few lines::

    import math
    from sphles.sfs import register_model

    @register_model("strain_cubed", constant=0.1)
    def strain_cubed(J, rho, delta, C):
        s = J[0] * J[0] + J[4] * J[4] + J[8] * J[8]
        return rho * (C * delta) ** 2 * math.sqrt(s)

then ``--set sfs.model=strain_cubed --set sfs.filter_width=1`` (the registration must run
before the configuration is loaded, e.g. in your own script, or from a module named in
``[sfs] plugin``).

A model may also have **fields and passes of its own** (:func:`register_sfs_model`): fields
(:class:`sphles.engine.Field`: a filtered velocity, carried averages) that are allocated,
re-sorted, exchanged between MPI ranks and written to checkpoints like the scheme's, and
passes of the engine's shapes (:mod:`sphles.engine`), run at two *stages* of every
evaluation of both schemes:

- ``viscosity``: before the scheme's force pass, which reads ``eta_sfs`` (the eddy
  viscosity the scheme's own viscous operator applies; a pointwise model's pass runs here);
- ``forces``: after it: a pass here may add a force of the model's own to ``force`` (and
  ``acc``, ``drho``), e.g. one that acts on the small-scale velocity only.

The models of :mod:`sphles.sfs_models` (high-pass sigma, the Lagrangian dynamic model,
delta-LES-SPH, the noise drag) are built this way; docs/extending.md has a short example.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .engine import PARTICLE, Pass
from .jit import define, physics
from .physics import sfs as _phys
from .physics.passes import filter_width, row9


#: The stages of an evaluation at which a model's passes run (module docstring).
VISCOSITY, FORCES = "viscosity", "forces"


@dataclass(frozen=True)
class SFSModel:
    """A registered model: a pointwise ``function`` (run as the pass 'eddy_viscosity' at the
    viscosity stage; None for a model of passes only) and/or ``fields`` and ``passes`` of its
    own, run at the stages in ``stages`` ({stage: pass names in order; a name may repeat});
    ``schemes``: the schemes it is defined for (empty: every scheme); ``dimensions``: the
    spatial dimensions it is defined for, and ``planar_note`` why it is not in 2-D (the
    configuration's error names it)."""
    name: str
    function: Callable | None   # compiled (numba dispatcher)
    constant: float             # published default constant
    reference: str
    fields: tuple = ()
    passes: tuple = ()
    stages: dict = field(default_factory=dict)
    schemes: tuple = ()
    dimensions: tuple = (2, 3)
    planar_note: str = ""

    def stage(self, name):
        """Names of the model's passes run at stage ``name``, in order."""
        return tuple(self.stages.get(name, ()))


_MODELS: dict[str, SFSModel | None] = {"none": None}


def _compiled(fn):
    """A model function compiled with jit.physics (as given, if it already is)."""
    return fn if hasattr(fn, "py_func") else physics(fn)


def register_model(name: str, constant: float, reference: str = "", *, replace=False,
                   dimensions=(2, 3), planar_note=""):
    """Decorator registering ``fn(J, rho, delta, C) -> eta_SFS`` under ``name`` (in a planar
    run J's z row and column are zero: a model of J is defined there as for a planar 3-D
    flow, unless ``dimensions`` leaves 2 out)."""
    def wrap(fn):
        if name in _MODELS and not replace:
            raise ValueError(f"SFS model {name!r} is already registered")
        compiled = _compiled(fn)
        _MODELS[name] = SFSModel(name, compiled, float(constant), reference or (fn.__doc__ or ""),
                                 dimensions=tuple(dimensions), planar_note=planar_note)
        return compiled
    return wrap


def register_sfs_model(name: str, constant: float, reference: str, *, fields=(), passes=(),
                       viscosity=(), forces=(), function=None, schemes=(), replace=False,
                       dimensions=(3,), planar_note="its passes are built and tested in 3-D "
                       "only"):
    """Register a model with fields and passes of its own (module docstring).

    ``passes``: :class:`sphles.engine.Pass` objects (any shape; a neighbour pass says in
    ``neighbour_reads`` what it reads of neighbours, so that MPI ghosts hold it);
    ``viscosity`` / ``forces``: the names of the passes run at those stages, in order (a
    name may repeat, e.g. a filter applied three times); ``function``: an optional pointwise
    ``model(J, rho, delta, C)`` run before the viscosity stage's passes; ``schemes``: the
    schemes the model is defined for (empty: all).  The passes read the scheme's fields and
    parameter record (``prm.sfs_constant`` is the model's constant, ``prm.filter_width``
    f) and may read ``velocity`` and ``mass`` (bound to the evaluation's) and receive the
    evaluation's step as ``h`` (0 at the first evaluation); ``dimensions``: those it is
    defined for (default 3 only: a gather's constants, e.g. the Monaghan-Cleary K, are
    dimensional), ``planar_note`` why not 2."""
    if name in _MODELS and not replace:
        raise ValueError(f"SFS model {name!r} is already registered")
    by_name = {p.name: p for p in passes}
    if len(by_name) != len(passes):
        raise ValueError(f"SFS model {name!r}: pass names must be distinct")
    for stage_passes in (viscosity, forces):
        for p in stage_passes:
            if p not in by_name:
                raise ValueError(f"SFS model {name!r}: stage names pass {p!r}, which it does "
                                 f"not declare")
    compiled = _compiled(function) if function is not None else None
    _MODELS[name] = SFSModel(name, compiled, float(constant), reference, tuple(fields),
                             tuple(passes), {VISCOSITY: tuple(viscosity), FORCES: tuple(forces)},
                             tuple(schemes), tuple(dimensions), planar_note)
    return _MODELS[name]


def model_passes(model: SFSModel):
    """All passes a run of ``model`` needs: the pointwise pass (if any), then its own."""
    own = (eddy_viscosity_pass(model.function),) if model.function is not None else ()
    return own + model.passes


def model_names():
    """Names accepted by ``[sfs] model``."""
    return tuple(_MODELS)


def get_model(name: str) -> SFSModel | None:
    """The registered model (None for 'none'); KeyError naming the choices otherwise."""
    if name not in _MODELS:
        raise KeyError(f"unknown SFS model {name!r}; registered: {', '.join(_MODELS)}")
    return _MODELS[name]


_EDDY_VISCOSITY_UPDATE = """
def {name}(ins, outs, i, h, box, prm):
    J, rho, H = ins
    (eta,) = outs
    eta[i] = model(row9(J, i), rho[i], filter_width(H[i], prm.filter_width), prm.sfs_constant)
"""
_PASSES = {}


def eddy_viscosity_pass(function) -> Pass:
    """The PARTICLE pass 'eddy_viscosity' of a pointwise model ``function`` (a compiled
    ``model(J, rho, delta, C)``): eta_SFS_i = model(J_i, rho_i, Delta_i, C), Delta_i = 2 f
    H_i (paper eq. 4.4), for any scheme (reads J, rho, H; writes eta_sfs).  Its update
    function is generated around the model (a global of its own build, not an argument, so
    that numba's on-disk cache, which indexes a function by file and name, keeps it for
    sphles' own models)."""
    py = function.py_func
    if py not in _PASSES:
        name = f"eddy_viscosity__{py.__module__}__{py.__name__}".replace(".", "_")
        own = py.__module__.startswith("sphles.")
        update = physics(define(_EDDY_VISCOSITY_UPDATE.format(name=name), name,
                                {"__name__": py.__module__, "model": function, "row9": row9,
                                 "filter_width": filter_width}, __file__), cache=own)
        _PASSES[py] = Pass("eddy_viscosity", ("J", "rho", "H"), ("eta_sfs",), shape=PARTICLE,
                           update=update, timer="sfs")
    return _PASSES[py]


def load_plugin(module: str):
    """Import a module that registers models (``[sfs] plugin``)."""
    importlib.import_module(module)


def sigma_operator(J) -> float:
    """D_sigma = s3 (s1 - s2)(s2 - s3)/s1^2 of a 3x3 velocity gradient (numpy array-like),
    s1 >= s2 >= s3 its singular values, s3 = |det J|/(s1 s2) (Nicoud et al. 2011, eq. 10).
    Finite for every finite input; 0 for J = 0."""
    J = np.asarray(J, dtype=np.float64)
    if J.shape != (3, 3):
        raise ValueError(f"sigma_operator expects a 3x3 gradient, got shape {J.shape}")
    return float(_phys.sigma_operator_jit(tuple(J.ravel())))


def eddy_viscosity(name: str, J, rho: float, delta: float, C: float | None = None) -> float:
    """eta_SFS of one particle for a 3x3 gradient ``J`` (numpy), for checks and notebooks."""
    m = get_model(name)
    if m is None:
        return 0.0
    if m.function is None:
        raise ValueError(f"SFS model {name!r} has passes of its own: it is not a pointwise "
                         "function of one particle's gradient")
    J = np.asarray(J, dtype=np.float64)
    return float(m.function(tuple(J.ravel()), float(rho), float(delta),
                            m.constant if C is None else float(C)))


register_model("sigma", 1.35, "Nicoud, Toda, Cabrit, Bose & Lee 2011, Phys. Fluids 23, 085106",
               dimensions=(3,), planar_note="it vanishes identically for two-dimensional "
               "flows (sigma_3 = 0: Nicoud et al. 2011, its design property), so it would "
               "do nothing; use smagorinsky, wale or vreman"
               )(_phys.sigma_viscosity)
register_model("smagorinsky", 0.17, "Smagorinsky 1963; C_s = 0.17 (Lilly 1967)"
               )(_phys.smagorinsky_viscosity)
register_model("wale", 0.5, "Nicoud & Ducros 1999, Flow Turb. Combust. 62, 183"
               )(_phys.wale_viscosity)
register_model("vreman", 0.07, "Vreman 2004, Phys. Fluids 16, 3670; c = 2.5 C_s^2"
               )(_phys.vreman_viscosity)

# the built-in models with passes of their own (sphles.sfs_models imports nothing of this
# module: no import circle)
from .sfs_models import MODELS as _BUILT_IN  # noqa: E402

for _model in _BUILT_IN:
    register_sfs_model(**_model)
