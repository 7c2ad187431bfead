"""The simulation driver: steps a scheme over a backend (docs/method.md section 6).

The driver is generic: it holds no particle arrays of its own; the scheme
(``[scheme] method``, :mod:`sphles.schemes`) says which fields exist and in which order its
passes and kicks run, and the backend (``run.backend``: ``cpu`` or ``cuda``, see
:mod:`sphles.backends.base`) runs them, with neighbour upkeep and one reduction per step.
Usable from a notebook::

    from sphles import load_config, Simulation
    sim = Simulation(load_config("examples/taylor_green_paper.toml", ["case.n=16"]))
    sim.step(); sim.t, sim.state.v, sim.fields["rho"]
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .backends import backend_class
from .backends.base import NeighbourRadiusError
from .cases import make_initial_state, particle_count
from .config import Config, ConfigError
from .parallel import rank_rows, threads_per_rank, world
from .relaxation import relaxed_taylor_green
from .schemes import get_scheme, lattice_smoothing_length
from .sfs import FORCES, VISCOSITY, get_model, model_passes
from .state import DTYPES, ParticleState

#: Per-particle fields shown as ``Simulation.fields`` (the last evaluation's results).
FIELD_VIEW = ("n", "rho", "vol", "kappa", "B", "grad_rho", "grad_p", "J", "eta_sfs", "vsig")


class SimulationError(RuntimeError):
    """The run cannot continue (non-finite or non-physical state, failed H solve, ...)."""


class Simulation:
    """A scheme (WCMFM or delta+-SPH) on periodic particles (docs/method.md).

    Attributes: ``state`` (positions, velocities, masses, H, ids; host arrays), ``t``,
    ``step_count``, ``dt`` (the next step), ``acc`` (accelerations), ``fields`` (per-particle
    arrays of the last force evaluation: rho, vol, n, kappa, grad_rho, grad_p, J, eta_sfs;
    read-only copies on the CUDA backend: to change the state, use ``backend.upload``),
    ``summary`` (the reductions of the synchronised state) and ``backend``.  Particles are
    kept in cell order; use ``state.ids`` to follow them.  On the CPU backend the host
    arrays are the live ones; on the CUDA backend they are copies fetched when first asked
    for after a step.
    """

    def __init__(self, cfg: Config, state: ParticleState | None = None, t0: float = 0.0,
                 _restore: dict | None = None, _n_total: int | None = None):
        self.cfg = cfg
        self.dtype = DTYPES[cfg.run.precision]
        self.comm = comm = world()
        if state is None and comm.parallel:
            # each rank builds only its share of the lattice (the same rows of the same
            # state); an impossible configuration is refused on every rank alike
            _n_total = particle_count(cfg)
            st = collective(comm, self._initial_state, cfg,
                             rank_rows(_n_total, comm.rank, comm.size))
        else:
            st = self._initial_state(cfg) if state is None else state
        self.box = np.asarray(st.box, dtype=np.float64)
        scheme = get_scheme(cfg.scheme.method)
        self.sfs_model = model = get_model(cfg.sfs.model)
        self.params = scheme.make_params(cfg, model)
        self.kid = self.params.kid
        #: whether the SFS model's passes run (a model with a filter width)
        self.sfs_active = model is not None and cfg.sfs.filter_width != 0.0
        passes = scheme.passes
        if self.sfs_active:       # (config._cross_checks refuses a model for another scheme)
            # the model's own fields join the scheme's (allocation, sorting, halos,
            # checkpoints and snapshots follow from the one table)
            own = tuple(f for f in model.fields if not scheme.has_field(f.name))
            scheme = dataclasses.replace(scheme, fields=scheme.fields + own)
            passes = passes + model_passes(model)
        self.scheme = scheme
        H = st.H
        n_total = st.n if _n_total is None else int(_n_total)
        if not np.all(H > 0):
            H = np.full(st.n, lattice_smoothing_length(self.box, n_total, cfg.scheme.n_ngb,
                                                       cfg.case.dimension))
        arrays = {"x": st.x, "v": st.v, "m": st.m, "H": H, "ids": st.ids}
        if scheme.initial_fields is not None and _restore is None:
            arrays.update(scheme.initial_fields(cfg, st, n_total, self.box))
        if comm.parallel:
            if cfg.run.backend == "cuda":
                from .backends.distributed_cuda import DistributedCUDABackend as cls
            else:
                from .backends.distributed import DistributedCPUBackend as cls
            if _n_total is None:     # a whole state: this rank starts with its share
                a, b = rank_rows(n_total, comm.rank, comm.size)
                arrays = {k: v[a:b] for k, v in arrays.items()}
            n_local = len(arrays["x"])
            self.backend = cls(
                self.params, self.box, n_local, self.dtype, cfg.scheme.neighbour_skin,
                scheme, passes, threads=threads_per_rank(cfg.run.threads, comm),
                comm=comm, n_total=n_total)
        else:
            cls = backend_class(cfg.run.backend)
            self.backend = cls(self.params, self.box, st.n, self.dtype,
                               cfg.scheme.neighbour_skin, scheme, passes,
                               threads=cfg.run.threads)
        self.backend.upload(arrays)
        self.t = float(t0)
        self.step_count = 0
        self.last_dt = 0.0
        self.summary = {}
        self._host = {}
        if _restore is not None:
            self._restore(_restore)
            return
        self.update_neighbours(force=True)
        self.evaluate("v")
        self._summarise()

    @classmethod
    def _initial_state(cls, cfg, rows=None):
        """The case's particles (``rows``: this rank's ids), after the relaxation phase
        where case.relax_steps asks for one (a run of this class, sphles.relaxation)."""
        if cfg.case.relax_steps > 0:
            return relaxed_taylor_green(cls, cfg, rows)
        return make_initial_state(cfg, rows)

    # -- host views --------------------------------------------------------------------------
    def host(self, *names):
        """Host arrays of the named fields (cached until the next step)."""
        missing = [k for k in names if k not in self._host]
        if missing:
            self._host.update(self.backend.to_host(missing))
        return tuple(self._host[k] for k in names)

    def _invalidate(self):
        self._host = {}

    @property
    def n(self):
        """Number of particles (of all ranks)."""
        return getattr(self.backend, "n_total", self.backend.n)

    @property
    def n_local(self):
        """Number of particles of this rank (``n`` on one process)."""
        return getattr(self.backend, "n_own", self.backend.n)

    @property
    def state(self) -> ParticleState:
        x, v, m, H, ids = self.host("x", "v", "m", "H", "ids")
        return ParticleState(x, v, m, H, ids, self.box)

    @property
    def fields(self) -> dict:
        names = [k for k in FIELD_VIEW if self.scheme.has_field(k)]
        return dict(zip(names, self.host(*names)))

    @property
    def acc(self):
        return self.host("acc")[0]

    @property
    def force(self):
        return self.host("force")[0]

    @property
    def mdot(self):
        return self.host("mdot")[0]

    @property
    def timings(self):
        return self.backend.timings

    @property
    def pair_count(self):
        return self.backend.pair_count

    @property
    def list_builds(self):
        return self.backend.list_builds

    @property
    def neighbours(self):
        """The CPU backend's neighbour list (None on backends that store none)."""
        return getattr(self.backend, "neighbours", None)

    # -- checkpoints --------------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """Everything needed to continue bit for bit: the conserved and carried fields in
        their current order, the clock, and the backend's neighbour build state (empty for
        a backend that keeps none; another backend then builds afresh)."""
        names = self.scheme.checkpoint_fields
        out = dict(zip(names, self.host(*names)))
        out.update({"fields": names, "box": self.box, "t": self.t, "step_count": self.step_count,
                    "dt": self.dt, "last_dt": self.last_dt, "backend": self.backend.name,
                    "n_total": self.n})
        out.update(self.backend.neighbour_state())
        return out

    @classmethod
    def from_checkpoint(cls, cfg: Config, ck: dict) -> "Simulation":
        """Rebuild a simulation from :meth:`checkpoint_state` (no force evaluation).  Under
        MPI ``ck`` holds this rank's rows only and ``ck["n_total"]`` the particle count."""
        st = ParticleState(np.array(ck["x"]), np.array(ck["v"]), np.array(ck["m"]),
                           np.array(ck["H"]), np.array(ck["ids"]), np.array(ck["box"]))
        return cls(cfg, state=st, _restore=ck, _n_total=ck.get("n_total"))

    def _restore(self, ck):
        # the carried fields other than H (which travels with the state); a field that an
        # older checkpoint lacks keeps its allocation value
        self.backend.upload({k: np.asarray(ck[k]) for k in self.scheme.checkpoint_fields
                             if k not in ("x", "v", "m", "H", "ids") and k in ck})
        self.t = float(ck["t"])
        self.step_count = int(ck["step_count"])
        self.dt = float(ck["dt"])
        self.last_dt = float(ck["last_dt"])
        same = ck.get("backend", "cpu") == self.backend.name
        self.neighbour_call(self.backend.restore_neighbours, ck if same else {})
        self.backend.list_builds = int(ck.get("list_builds", 0))

    # -- what a scheme's evaluate and step call ------------------------------------------------
    def neighbour_call(self, fn, *args):
        try:
            return fn(*args)
        except NeighbourRadiusError as e:
            raise SimulationError(str(e)) from None

    def update_neighbours(self, force=False):
        """The backend's neighbour upkeep (rebuild where the particles moved too far)."""
        self.neighbour_call(self.backend.update_neighbours, force)

    def check_density_solve(self, bad):
        if bad:
            raise SimulationError(f"t = {self.t:.6g}, step {self.step_count}: the smoothing "
                                  f"length solve did not converge for {bad} particles")

    def eddy_viscosity(self, velocity="v", mass="m", dt=0.0):
        """The SFS model's viscosity stage (sphles.sfs): eta_SFS of a pointwise model and the
        model's passes of that stage (nothing without a model: eta_SFS stays 0 from
        allocation), with a clear error where eta_SFS is non-finite or negative.  A scheme
        calls it before its force pass; ``dt`` is the step the rates are for."""
        if not self.sfs_active:
            return
        if self.sfs_model.function is not None:
            self.backend.run_pass("eddy_viscosity")
        self._model_stage(VISCOSITY, velocity, mass, dt)

    def sfs_forces(self, velocity="v", mass="m", dt=0.0):
        """The SFS model's forces stage (after the scheme's force pass): the model's own
        forces (nothing for a pointwise model)."""
        if self.sfs_active and self.sfs_model.stage(FORCES):
            self._model_stage(FORCES, velocity, mass, dt)

    def _model_stage(self, stage, velocity, mass, dt):
        for name in self.sfs_model.stage(stage):
            self.backend.run_pass(name, velocity, mass, h=dt)
        problem = self.backend.first_invalid("eta_sfs")
        if problem is not None:
            pid, value = problem
            raise SimulationError(
                f"t = {self.t:.6g}, step {self.step_count}: non-finite or negative eddy "
                f"viscosity {value!r} from SFS model {self.cfg.sfs.model!r} at particle "
                f"id {pid}")

    def evaluate(self, velocity="v", mass="m", dt=0.0):
        """Recompute everything the next step needs at the current positions with the named
        velocity and mass fields (the scheme's ``evaluate``); dt is the step the rates are
        for (0 at the start: no step yet)."""
        self.scheme.evaluate(self, velocity, mass, dt)
        self._invalidate()

    def _summarise(self):
        self.summary = self.backend.summary()
        self.dt = self.summary["dt_min"]

    def timestep(self):
        """dt = min_i dt_i (physics.passes.particle_timestep) of the last evaluation."""
        return self.summary["dt_min"]

    def step(self, dt: float | None = None):
        """One step of the scheme (docs/method.md section 6) of length ``dt`` (default: the
        Courant step)."""
        if dt is None:
            dt = self.dt
        self.scheme.step(self, dt)
        self._invalidate()
        self.t += dt
        self.step_count += 1
        self.last_dt = dt
        self._summarise()
        return dt


def collective(comm, fn, *args):
    """fn(*args) on every rank; if it raised a ConfigError on any rank, raise the first
    one's on all (before any rank enters a collective the others would not reach)."""
    try:
        out, err = fn(*args), None
    except ConfigError as e:
        out, err = None, str(e)
    first = next((e for e in comm.allgather(err) if e is not None), None)
    if first is not None:
        raise ConfigError(first)
    return out


__all__ = ["Simulation", "SimulationError", "collective", "rank_rows"]
