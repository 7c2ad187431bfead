"""What every backend offers the driver (``integrate.Simulation``).

A backend owns the particle fields of its scheme (``scheme.fields``) where it computes on them (host
memory, a GPU) and runs the scheme's passes over them.  The driver only calls:

- data: ``upload(arrays)``, ``to_host(names)`` (host copies for output), ``array_bytes()``;
  eta_SFS is zero from allocation and written only by ``eddy_viscosity()`` (called only with
  a model);
- neighbour upkeep: ``update_neighbours(force)``, ``neighbour_state()`` /
  ``restore_neighbours(state)`` (for exact resume; a backend supplies ``_rebuild_at``);
- passes: ``solve_density()``, ``volumes(mass)``, ``gradients(velocity)``,
  ``eddy_viscosity()``, ``eddy_viscosity_problem()``, ``forces(velocity, mass, dt)``;
- integrator: ``kick(h, out)``, ``drift(dt)``, ``eulerian_predict(dt)``,
  ``eulerian_correct(dt)``;
- generic passes (a pass with ``functions``, :class:`sphles.schemes.base.Pass`):
  ``run_pass(name, velocity="v", mass="m")``; ``advance(out, base, rate=None, h=0)``
  (out = base + rate h, or a copy of base);
- reductions: ``summary()`` (sums, minima and maxima of ``schemes.SERIES_*``: the series row,
  the time step and the state checks, without copying fields to the host).
"""
from __future__ import annotations

import numpy as np

from ..schemes import SERIES_MAXS, SERIES_MINS, SERIES_SUMS, get_scheme


class NeighbourRadiusError(RuntimeError):
    """The kernel search radius exceeds half the box: the periodic images would interact."""

    def __init__(self, radius, box_min):
        super().__init__(f"kernel search radius {radius:.4g} exceeds half the smallest box "
                         f"length {box_min:.4g}: use more particles, more layers or a smaller "
                         f"n_ngb")


class Backend:
    name = "base"

    def __init__(self, params, box, n, dtype, skin, sfs_function=None, scheme=None):
        #: the scheme whose fields the backend holds and whose passes it runs
        self.scheme = scheme if scheme is not None else get_scheme("wcmfm")
        self.params = params
        self.box_array = np.asarray(box, dtype=np.float64)
        self.box = tuple(float(b) for b in self.box_array)
        self.n = int(n)
        self.dtype = dtype
        self.skin = float(skin)
        self.sfs_function = sfs_function
        self.timings = {}
        self.pair_count = 0
        self.list_builds = 0

    def add_time(self, name, dt):
        self.timings[name] = self.timings.get(name, 0.0) + dt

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

    def _pass_arrays(self, name, velocity, mass):
        """(pass, ins, outs) of a generic pass: its reads and writes as tuples of this
        backend's arrays (the placeholders bound to the evaluation's velocity and mass);
        the ghosts of what it reads of neighbours refreshed first."""
        p = self.scheme.pass_named(name)
        self._refresh(name, velocity=velocity, mass=mass)
        sub = {"velocity": velocity, "mass": mass}
        return (p, tuple(self.f[sub.get(k, k)] for k in p.reads),
                tuple(self.f[sub.get(k, k)] for k in p.writes))

    def neighbour_state(self):
        """What a checkpoint keeps of the neighbour structure (here: only the build count)."""
        return {"list_builds": self.list_builds}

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
