"""What a scheme is: its fields, its passes, its parameters, and how it evaluates and steps.

A scheme (``sphles.schemes.<name>``, docs/backends.md) declares

- **fields** (:class:`sphles.engine.Field`): name, components, role.  Allocation, re-sorting by cell,
  snapshots, checkpoints and MPI halos are derived from this table.  Roles:

  ``conserved``  evolved by the equations (x, v, m; rho where a scheme evolves it) or a
                 permanent label (ids);
  ``carried``    not evolved, but needed to continue a step (rates of the last evaluation
                 used by the next kick, H as the next solve's guess);
  ``derived``    recomputed by every evaluation;
  ``scratch``    temporaries of the integrator (predicted state), never written out.

- **passes** (:class:`sphles.engine.Pass`): what each reads and writes (and reads of
  neighbours: what a distributed run refreshes in its ghosts before the pass), its shape
  and the functions its loop calls; every backend runs every pass through its one loop of
  that shape (``backend.run_pass``).

- **parameters**: every constant of the passes in one typed record (a NamedTuple), bound once
  from the configuration and handed to the compiled loops as a single argument.

- ``evaluate(sim, ...)`` and ``step(sim, dt)``: the order of passes and kicks, in terms of
  the backend's operations (:mod:`sphles.backends.base`): which passes run, in which
  order, with which velocity and mass.

Every scheme offers the fields the driver and the diagnostics read (x, v, m, ids, H, acc,
rho, vol, J, eta_sfs, vsig, kappa, closure: the per-step summary's inputs).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..engine import PARTICLE, Field, Pass
from ..physics.passes import ale_drift_update, drift_update, kick_update

#: Fields every scheme declares alike (the driver, the summary and the diagnostics read them).
POSITION = Field("x", 3, "conserved", snapshot="Coordinates", doc="position in [0, box)")
VELOCITY = Field("v", 3, "conserved", snapshot="Velocities", doc="velocity")
IDS = Field("ids", 1, "conserved", kind="int", snapshot="ParticleIDs",
            doc="permanent label (lattice index at t = 0)")
ACCELERATION = Field("acc", 3, "carried", snapshot="Acceleration",
                     doc="dv/dt of the last evaluation")
SHIFT = Field("du", 3, "carried", initial=0.0,
              doc="shifting velocity of the last evaluation: the particle drifts with v + du "
                  "(zero without scheme.shifting)")
EDDY_VISCOSITY = Field("eta_sfs", 1, "derived", snapshot="EddyViscosity", initial=0.0,
                       doc="eddy viscosity (never written without a model)")
SIGNAL_VELOCITY = Field("vsig", 1, "derived", doc="largest pair signal velocity")
PREDICTED_VELOCITY = Field("v_pred", 3, "scratch", doc="predicted velocity of the evaluation")

#: The integrator's passes every scheme declares alike (``run_pass(name, h=...)``): the kick
#: v + acc h into the velocity field (``velocity``: v or v_pred), the drift x + v h and the
#: drift of a shifted particle, x + (v + du) h.
INTEGRATOR_PASSES = (
    Pass("kick", ("v", "acc"), ("velocity",), shape=PARTICLE, update=kick_update),
    Pass("drift", ("v",), ("x",), shape=PARTICLE, update=drift_update),
    Pass("ale_drift", ("v", "du"), ("x",), shape=PARTICLE, update=ale_drift_update),
)


#: SPHLES_SPECIALISE=0: backends compile the generic loops and kernels, with the switches
#: read at run time, so that one build serves every configuration (a test suite on a cold
#: cache compiles one force loop instead of one per configuration); results bit for bit
#: the same (tests/test_jit.py), the pair loops slower.  Default 1: what runs are compiled.
SPECIALISE = os.environ.get("SPHLES_SPECIALISE", "1") != "0"


@dataclass(frozen=True)
class Scheme:
    """A scheme as a unit (module docstring)."""
    name: str
    fields: tuple
    passes: tuple
    make_params: Callable          # (cfg, sfs_model) -> parameter record
    evaluate: Callable             # (sim, velocity="v", mass="m", dt=0.0)
    step: Callable                 # (sim, dt)
    doc: str = ""
    backends: tuple = ("cpu", "cuda")
    initial_fields: Callable | None = None   # (cfg, state, n_total, box) -> {name: array}
    #: The volume that turns a density sampled at the particles into their masses
    #: (m_i = rho(x_i) V_i: the relaxed start, sphles.relaxation): "kernel", the scheme's own
    #: particle volume (WCMFM's V_i = 1 / sum_j W_ij, from which it computes the density),
    #: or "lattice", V_box / N (a scheme whose initial_fields carries rho = m / (V_box / N))
    start_volume: str = "kernel"
    extra: dict = field(default_factory=dict)
    #: Fields of the parameter record that select code paths of the pass functions
    #: (kernel, frame, Riemann solver, the EOS exponent, ...): backends compile the
    #: scheme's loops with their values as compile-time constants (jit.source_variant).
    switches: tuple = ()
    #: (params) -> names of the fields a run with these parameters never touches (a device
    #: backend leaves them unallocated)
    unused_fields: Callable | None = None
    #: The room the neighbour list's keep-criterion leaves for H to grow before the next
    #: check (H_i * margin + 2 d_max < R_i): 2 % for a scheme that solves for H every step
    #: (WCMFM), none for one whose H is fixed (delta+-SPH): its list lasts 20 % longer
    h_margin: float = 1.02

    def switch_values(self, params):
        """(("prm.<name>", value), ...) of :attr:`switches` for this parameter record: the
        constants (jit.source_variant) of a loop or kernel whose record parameter is
        ``prm``."""
        if not SPECIALISE:
            return ()
        return tuple((f"prm.{k}", _switch(getattr(params, k))) for k in self.switches)

    def has_field(self, name):
        return any(f.name == name for f in self.fields)

    def with_role(self, *roles):
        return tuple(f.name for f in self.fields if f.role in roles)

    def allocated_fields(self, params):
        """The fields a run with these parameters uses."""
        unused = self.unused_fields(params) if self.unused_fields is not None else ()
        return tuple(f for f in self.fields if f.name not in unused)

    @property
    def sorted_fields(self):
        """Fields that travel with a particle when the particles are re-sorted.  Derived and
        scratch fields are recomputed after every re-sort before anything reads them (the
        re-sort happens at the neighbour upkeep, before the evaluation), so they are not
        moved."""
        return self.with_role("conserved", "carried")

    @property
    def checkpoint_fields(self):
        """Fields a checkpoint holds: enough to continue a step bit for bit."""
        return self.with_role("conserved", "carried")

    @property
    def snapshot_fields(self):
        return tuple(f for f in self.fields if f.snapshot is not None)


def _switch(value):
    """A switch's value as a compile-time constant: an int, or a float (the EOS exponent,
    whose value 1 selects the linear EOS's branches)."""
    return float(value) if isinstance(value, float) else int(value)


def lattice_smoothing_length(box, n, n_ngb, dimension=3):
    """Initial guess for H: N_ngb particles of volume V_box/N in the sphere of radius H (in
    2-D: of area V_box/N in the circle; a planar box's third length is 1)."""
    vol = float(np.prod(box)) / n
    if dimension == 2:
        return math.sqrt(n_ngb * vol / math.pi)
    return (3.0 * n_ngb * vol / (4.0 * math.pi)) ** (1.0 / 3.0)
