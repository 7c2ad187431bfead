"""What every backend offers the driver (``integrate.Simulation``) and the schemes.

A backend owns the particle fields of its scheme (``scheme.fields``) where it computes on
them (host memory, a GPU) and runs the passes (:class:`sphles.engine.Pass`) over them, one
loop per pass shape; it names no scheme and no pass.  The operations:

- data: ``upload(arrays)``, ``to_host(names)`` (host copies for output), ``array_bytes()``;
- neighbour upkeep: ``update_neighbours(force)``, ``neighbour_state()`` /
  ``restore_neighbours(state)`` (for exact resume; a backend supplies ``_rebuild_at``);
- passes: ``run_pass(name, velocity="v", mass="m", h=0.0, params=None)``: the pass ``name``
  with its placeholders bound to the named velocity and mass fields, ``h`` the scalar a
  particle pass takes (a kick's step), ``params`` a record in place of the run's (one made
  for the step being taken); returns the failures of an iterated pass (0 otherwise);
- the integrator's kicks and drifts are passes too (``schemes.base.INTEGRATOR_PASSES``);
  ``scale(name, factor)`` damps a field (the relaxed start's velocities, on the CPU);
- reductions: ``summary()`` (sums, minima and maxima of ``engine.SERIES_*``: the series row,
  the time step and the state checks, without copying fields to the host) and
  ``first_invalid(name)`` (the id and value of a particle whose field is negative or not
  finite, or None).

The fields every scheme declares alike (x, v, m, ids, H, acc, du, and the summary's inputs)
are the only fields a backend reads by name: positions and ids for the neighbour search and
the operand order of antisymmetric pairs, H for the search radius.
"""
from __future__ import annotations

import time

import numpy as np

from ..engine import ITERATED, SERIES_MAXS, SERIES_MINS, SERIES_SUMS
from ..kernels import kernel_dimension


class NeighbourRadiusError(RuntimeError):
    """The kernel search radius exceeds half the box: the periodic images would interact."""

    def __init__(self, radius, box_min):
        super().__init__(f"kernel search radius {radius:.4g} exceeds half the smallest box "
                         f"length {box_min:.4g}: use more particles, more layers or a smaller "
                         f"n_ngb")


#: Tries of an iterated pass (the H solve), each after widening the neighbour search.
ITERATED_TRIES = 8


class Backend:
    name = "base"

    def __init__(self, params, box, n, dtype, skin, scheme, passes=None):
        #: the scheme whose fields the backend holds
        self.scheme = scheme
        #: the passes it runs by name: the scheme's, or those given (the scheme's with the
        #: run's SFS model pass, integrate.Simulation)
        self.passes = {p.name: p for p in (scheme.passes if passes is None else passes)}
        self.params = params
        #: the spatial dimension (2: a planar run, its kernel id's, kernels.kernel_dimension)
        self.dimension = int(kernel_dimension(int(params.kid)))
        self.box_array = np.asarray(box, dtype=np.float64)
        self.box = tuple(float(b) for b in self.box_array)
        self.n = int(n)
        self.dtype = dtype
        self.skin = float(skin)
        self.timings = {}
        self.pair_count = 0
        self.list_builds = 0

    def add_time(self, name, dt):
        self.timings[name] = self.timings.get(name, 0.0) + dt

    def pass_named(self, name):
        try:
            return self.passes[name]
        except KeyError:
            raise KeyError(f"no pass {name!r} in this run; passes: "
                           + ", ".join(self.passes)) from None

    def restore_neighbours(self, state):
        """Rebuild the neighbour structure exactly as the checkpoint's run built it (its
        radius ``R`` and build positions ``x_built``: ``_rebuild_at``), so that a resumed run
        continues bit for bit; without them (a checkpoint of another backend) build afresh."""
        if state.get("R") is None or state.get("x_built") is None:
            self.update_neighbours(force=True)
            return
        self._rebuild_at(state["R"], state["x_built"])

    @staticmethod
    def combine_summary(sums, mins, maxs):
        """Partial reductions (one row per chunk or block) -> one dict, summed in row order."""
        out = {}
        s = np.zeros(sums.shape[1])
        for row in sums:
            s += row
        out.update(zip(SERIES_SUMS, s.tolist()))
        out.update(zip(SERIES_MINS, np.min(mins, axis=0).tolist()))
        out.update(zip(SERIES_MAXS, np.max(maxs, axis=0).tolist()))
        return out

    def summary(self):
        """The step's reduction (module docstring): the backend's per-chunk or per-block
        partial sums, minima and maxima (``_summary_chunks``) combined."""
        return self.combine_summary(*self._summary_chunks())

    def first_invalid(self, name):
        """(id, value) of the first particle (of the first rank that has one) whose field
        ``name`` is negative or not finite, else None (``_local_first_invalid``)."""
        return self._first_problem(self._local_first_invalid(name))

    def neighbour_state(self):
        """What a checkpoint keeps of the neighbour structure (here: only the build count)."""
        return {"list_builds": self.list_builds}

    # -- passes -----------------------------------------------------------------------------
    def run_pass(self, name, velocity="v", mass="m", h=0.0, params=None):
        """Run pass ``name`` (module docstring); an iterated pass is solved again with a
        wider neighbour search while any rank has particles whose root find failed (at
        most ITERATED_TRIES times), and returns how many failed in the end."""
        p = self.pass_named(name)
        tries = ITERATED_TRIES if p.shape == ITERATED else 1
        for _ in range(tries):
            self._refresh(name, velocity=velocity, mass=mass)
            ins = tuple(self.f[k] for k in p.bound(p.reads, velocity, mass))
            outs = tuple(self.f[k] for k in p.bound(p.writes, velocity, mass))
            t0 = time.perf_counter()
            bad = self._run(p, ins, outs, self._real(h), params)
            self._synchronise()
            self.add_time(p.label, time.perf_counter() - t0)
            self._stale(name, velocity=velocity, mass=mass)
            if p.shape != ITERATED:
                return 0
            bad = self._max(int(bad))        # any rank's failure makes all ranks retry
            if bad == 0:
                return 0
            self._widen_search()
        return int(bad)

    def _run(self, p, ins, outs, h, params):
        """The backend's loop of pass ``p`` (its failures, for an iterated pass)."""
        raise NotImplementedError

    def _real(self, value):
        """A scalar loop argument in the run's precision."""
        return float(value)

    def _synchronise(self):
        """Wait for the pass to finish (a device backend's launches are asynchronous)."""

    # -- hooks of a distributed run (one process: identities and no-ops) ----------------------
    def _max(self, value):
        """The maximum over all ranks (collective decisions: list rebuild, H-solve retry)."""
        return value

    def _all(self, flag):
        return bool(flag)

    def _first_problem(self, problem):
        """The problem found by the first rank that found one (here: this one's)."""
        return problem

    def _refresh(self, pass_name, velocity="v", mass="m"):
        """Bring the ghost copies of what pass ``pass_name`` reads of neighbours up to date."""

    def _stale(self, pass_name, velocity="v", mass="m", names=()):
        """Mark what ``pass_name`` (or the integrator: ``names``) wrote as stale in ghosts."""
