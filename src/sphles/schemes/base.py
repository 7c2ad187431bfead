"""What a scheme is: its fields, its passes, its parameters, and how it evaluates and steps.

A scheme (``sphles.schemes.<name>``, docs/backends.md) declares

- **fields** (:class:`Field`): name, components, role.  Allocation, re-sorting by cell,
  snapshots, checkpoints and MPI halos are derived from this table.  Roles:

  ``conserved``  evolved by the equations (x, v, m; rho where a scheme evolves it) or a
                 permanent label (ids);
  ``carried``    not evolved, but needed to continue a step (rates of the last evaluation
                 used by the next kick, H as the next solve's guess);
  ``derived``    recomputed by every evaluation;
  ``scratch``    temporaries of the integrator (predicted state), never written out.

- **passes** (:class:`Pass`): what each reads and writes (and reads of neighbours: what a
  distributed run refreshes in its ghosts before the pass).  A pass that carries its
  ``functions`` (init, pair, finish) is run by every backend through one generic loop
  (``run_pass``); the others have a loop of their own in each backend.

- **parameters**: every constant of the passes in one typed record (a NamedTuple), bound once
  from the configuration and handed to the compiled loops as a single argument.

- ``evaluate(sim, ...)`` and ``step(sim, dt)``: the order of passes and kicks, in terms of
  the backend's operations (:mod:`sphles.backends.base`).

Every scheme offers the fields the driver and the diagnostics read (x, v, m, ids, H, acc,
rho, vol, J, eta_sfs, vsig, kappa, closure: the per-step summary's inputs).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Field:
    """One per-particle array: ``components`` columns (1: a flat array), ``kind`` 'real'
    (the run's precision) or 'int'; ``snapshot`` the GADGET/GIZMO dataset name, if any."""
    name: str
    components: int
    role: str
    kind: str = "real"
    snapshot: str | None = None
    doc: str = ""
    initial: float | None = None   # value at allocation (None: written before it is read)

    def shape(self, n):
        return (n,) if self.components == 1 else (n, self.components)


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


@dataclass(frozen=True)
class Pass:
    """A loop over particles (and their neighbours): the fields it reads and writes.
    ``velocity``/``mass`` placeholders mean the evaluation's velocity (v or v_pred) and
    mass (m or m_pred).  ``neighbour_reads``: what the pair function reads of neighbour j,
    i.e. what a distributed run refreshes in its ghost copies before the pass.

    ``functions`` = (init, pair, finish) makes it a generic pass: the backend hands
    ``reads`` (as a tuple of arrays, in that order) and ``writes`` (likewise) to

    - a pair pass: ``acc = init(ins, i, prm)``; for every listed neighbour j
      ``acc = pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid)`` (x_j - x_i, minimum image;
      kid the kernel id, a compile-time constant of the loop);
      ``finish(acc, ins, outs, i, prm)``;
    - a particle pass (``pair=False``): ``finish(None, ins, outs, i, prm)``.
    """
    name: str
    reads: tuple
    writes: tuple
    pair: bool = True
    neighbour_reads: tuple = ()
    functions: tuple | None = None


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
    #: (m_i = rho(x_i) V_i: the relaxed start, cases.relaxed): "kernel", the scheme's own
    #: particle volume (WCMFM's V_i = 1 / sum_j W_ij, from which it computes the density),
    #: or "lattice", V_box / N (a scheme whose initial_fields carries rho = m / (V_box / N))
    start_volume: str = "kernel"
    extra: dict = field(default_factory=dict)
    #: Integer fields of the parameter record that select code paths of the pair functions
    #: (kernel, frame, Riemann solver, ...): backends compile the scheme's own loops with
    #: their values as compile-time constants (jit.source_variant).
    switches: tuple = ()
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
        return tuple((f"prm.{k}", int(getattr(params, k))) for k in self.switches)

    def field_named(self, name):
        return next(f for f in self.fields if f.name == name)

    def has_field(self, name):
        return any(f.name == name for f in self.fields)

    def with_role(self, *roles):
        return tuple(f.name for f in self.fields if f.role in roles)

    def pass_named(self, name):
        return next(p for p in self.passes if p.name == name)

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


def real_params(params, dtype):
    """The record with every float field of type ``dtype`` (np.float32 for a float32 GPU
    build, whose kernels must not meet a float64 constant)."""
    return params._replace(**{k: dtype(v) for k, v in params._asdict().items()
                              if isinstance(v, float)})


def with_step(params, dt):
    """The record for a force pass whose rates are for a step dt (dt <= 0: none yet)."""
    return params._replace(dt_inv=1.0 / dt if dt > 0.0 else 0.0)


def lattice_smoothing_length(box, n, n_ngb):
    """Initial guess for H: N_ngb particles of volume V_box/N in the sphere of radius H."""
    vol = float(np.prod(box)) / n
    return (3.0 * n_ngb * vol / (4.0 * math.pi)) ** (1.0 / 3.0)


#: Columns of the per-step reduction (sums, then minima, then maxima) that feed
#: series.csv and the state checks; see physics.passes.summary_terms.
SERIES_SUMS = ("mass", "two_e_kin", "momentum_x", "momentum_y", "momentum_z",
               "vol_vorticity2", "vol_sfs_dissipation", "non_finite", "internal_energy",
               "volume")
SERIES_MINS = ("rho_min", "h_min", "dt_min")
SERIES_MAXS = ("rho_max", "speed_max", "kappa_max", "h_max", "closure_max")
