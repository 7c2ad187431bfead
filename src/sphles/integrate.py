"""The simulation object: force evaluation, kick-drift-kick stepping, time-step control.

Usable from a notebook::

    from sphles import load_config, Simulation
    sim = Simulation(load_config("examples/taylor_green_paper.toml", ["case.n=16"]))
    sim.step(); sim.t, sim.state.v, sim.fields["rho"]
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np

from . import neighbours as nb
from .backends import cpu
from .cases import make_initial_state
from .config import Config
from .kernels import kernel_id
from .physics.flux import FRAME_EULERIAN, FRAME_IDS, RIEMANN_IDS
from .physics.gradients import LIMITER_CONSTANTS
from .physics.viscosity import VISCOSITY_AVERAGES
from .sfs import get_model
from .state import DTYPES, ParticleState


class SimulationError(RuntimeError):
    """The run cannot continue (non-finite or non-physical state, failed H solve, ...)."""


class Simulation:
    """WCMFM on periodic particles (METHOD.md sections 1-6).

    Attributes: ``state`` (positions, velocities, masses, H, ids), ``t``, ``step_count``,
    ``dt`` (the next step), ``acc`` (accelerations) and ``fields`` (per-particle arrays of
    the last force evaluation: rho, vol, n, kappa, grad_rho, grad_p, J, eta_sfs).
    Particles are kept in cell order; use ``state.ids`` to follow them.
    """

    def __init__(self, cfg: Config, state: ParticleState | None = None, t0: float = 0.0,
                 _restore: dict | None = None):
        self.cfg = cfg
        numba.set_num_threads(min(cfg.run.threads or numba.config.NUMBA_NUM_THREADS,
                                  numba.config.NUMBA_NUM_THREADS))
        self.dtype = DTYPES[cfg.run.precision]
        st = make_initial_state(cfg) if state is None else state
        self.state = st.astype(self.dtype)
        self.box = np.asarray(self.state.box, dtype=np.float64)
        self.kid = kernel_id(cfg.scheme.kernel)
        self.n_ngb = float(cfg.scheme.n_ngb)
        self.h_tol = max(0.05, self.n_ngb / 640.0)
        tol = LIMITER_CONSTANTS[cfg.scheme.slope_limiter_tolerance]
        self.alpha_factor, self.s_v, self.psi1, self.psi2 = tol
        self.s_p = self.s_v
        self.riemann = RIEMANN_IDS[cfg.scheme.riemann]
        self.frame = FRAME_IDS[cfg.scheme.frame]
        self.eulerian = self.frame == FRAME_EULERIAN
        self.visc_mode = VISCOSITY_AVERAGES[cfg.scheme.viscosity_average]
        self.sfs_model = get_model(cfg.sfs.model)
        self.sfs_constant = (cfg.sfs.constant if cfg.sfs.constant >= 0 or self.sfs_model is None
                             else self.sfs_model.constant)
        self.t = float(t0)
        self.step_count = 0
        self.last_dt = 0.0
        self.pair_count = 0
        self.neighbours = None
        self.list_builds = 0
        self._max_row = 0
        N = self.state.n
        dt = self.dtype
        self.fields = {
            "n": np.zeros(N, dt), "rho": np.zeros(N, dt), "vol": np.zeros(N, dt),
            "kappa": np.zeros(N, dt), "B": np.zeros((N, 6), dt),
            "grad_rho": np.zeros((N, 3), dt), "grad_p": np.zeros((N, 3), dt),
            "J": np.zeros((N, 9), dt), "eta_sfs": np.zeros(N, dt),
            "vsig": np.zeros(N, dt),
        }
        self.force = np.zeros((N, 3), dt)
        self._fbuf = np.zeros((cpu.FORCE_CHUNKS, N, 4), dt)
        self.mdot = np.zeros(N, dt)
        self._vbuf = np.zeros((cpu.FORCE_CHUNKS, N), dt)
        self.acc = np.zeros((N, 3), dt)
        if not np.all(self.state.H > 0):
            # Lattice guess: N_ngb particles of volume V_box/N in the sphere of radius H.
            vol = np.prod(self.box) / N
            self.state.H[:] = (3.0 * self.n_ngb * vol / (4.0 * math.pi)) ** (1.0 / 3.0)
        self.timings = {}
        if _restore is not None:
            self._restore(_restore)
            return
        self._update_neighbours(force=True)
        self.evaluate(self.state.v)
        self.dt = self.timestep()

    # ----------------------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """Everything needed to continue bit for bit: the particles in their current order,
        accelerations, clock, and the neighbour list's build positions and radii."""
        st = self.state
        return {"x": st.x, "v": st.v, "m": st.m, "H": st.H, "ids": st.ids, "box": self.box,
                "acc": self.acc, "force": self.force, "mdot": self.mdot,
                "R": self._R, "x_built": self._x_built,
                "t": self.t, "step_count": self.step_count, "dt": self.dt,
                "last_dt": self.last_dt, "list_builds": self.list_builds}

    @classmethod
    def from_checkpoint(cls, cfg: Config, ck: dict) -> "Simulation":
        """Rebuild a simulation from :meth:`checkpoint_state` (no force evaluation)."""
        st = ParticleState(np.array(ck["x"]), np.array(ck["v"]), np.array(ck["m"]),
                           np.array(ck["H"]), np.array(ck["ids"]), np.array(ck["box"]))
        return cls(cfg, state=st, _restore=ck)

    def _restore(self, ck):
        self.acc = np.array(ck["acc"], dtype=self.dtype)
        self.force = np.array(ck["force"], dtype=self.dtype)
        self.mdot = np.array(ck["mdot"], dtype=self.dtype)
        self.t = float(ck["t"])
        self.step_count = int(ck["step_count"])
        self.dt = float(ck["dt"])
        self.last_dt = float(ck["last_dt"])
        x_now = self.state.x
        self.state.x = np.array(ck["x_built"], dtype=self.dtype)
        self._build_neighbours(np.array(ck["R"], dtype=self.dtype))
        self.state.x = x_now
        self.list_builds = int(ck["list_builds"])

    # ----------------------------------------------------------------------------------
    #: Particle storage order: cells along the Morton curve ("morton") or row-major.
    particle_order = "morton"

    def _sort(self, hmax):
        """Re-sort particles into cell order (neighbours close in memory)."""
        st = self.state
        ncell, _ = nb.cell_layout(self.box, hmax)
        cid = nb.cell_indices(st.x, self.box.astype(st.x.dtype), ncell)
        if self.particle_order == "morton":
            cid = nb.morton_cell_rank(ncell)[cid]
        order, _ = nb.counting_sort(cid, int(np.prod(ncell)))
        st.permute(order)
        self.acc = np.ascontiguousarray(self.acc[order])
        self.force = np.ascontiguousarray(self.force[order])
        self.mdot = self.mdot[order]

    def _build_neighbours(self, R):
        """Neighbour list with search radii R (r_ij < max(R_i, R_j)) at the current positions."""
        st = self.state
        hmax = float(R.max())
        if 2.0 * hmax >= self.box.min():
            raise SimulationError(
                f"kernel search radius {hmax:.4g} exceeds half the smallest box length "
                f"{self.box.min():.4g}: use more particles, more layers or a smaller n_ngb")
        t0 = time.perf_counter()
        cap = int(1.15 * self._max_row) + 8 if self._max_row else 0
        self.neighbours = nb.neighbour_list(st.x, R, self.box, cap)
        nl = self.neighbours
        self._max_row = int(np.max(nl.end - nl.start, initial=0))
        self._R = R
        self._x_built = st.x.copy()
        self._cap = R.copy()
        self.list_builds += 1
        self._acc_time("neighbours", time.perf_counter() - t0)

    def _update_neighbours(self, force=False):
        """Keep the neighbour list while it provably contains every pair that can interact
        (a Verlet list with skin), otherwise re-sort the particles and rebuild it.

        A pair with r < max(H_i, H_j) now was within max(R_i, R_j) at the build if
        H_i + 2 d_max <= R_i for all i, d_max being the largest displacement since the
        build; the H solve is capped at R_i - 2 d_max.
        """
        st = self.state
        if not force and self.neighbours is not None:
            d = st.x - self._x_built
            d -= self.box * np.round(d / self.box)
            dmax = float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d))))
            cap = self._R - 2.0 * dmax
            if np.all(st.H * 1.02 < cap):
                self._cap = cap.astype(st.H.dtype)
                return
        skin = 1.0 + self.cfg.scheme.neighbour_skin
        self._sort(float(st.H.max()) * skin)
        self._build_neighbours(st.H * skin)

    def evaluate(self, v_eval, m_eval=None):
        """Recompute H, densities, gradients and accelerations at the current positions with
        the velocity ``v_eval`` and masses ``m_eval`` (the predicted state during a step)."""
        st, f = self.state, self.fields
        boxd = self.box.astype(st.x.dtype)
        for _ in range(8):
            nl = self.neighbours
            t1 = time.perf_counter()
            bad = cpu.solve_smoothing_lengths(st.x, boxd, nl.start, nl.end, nl.nbr, st.H,
                                              self._cap,
                                              f["n"], self.kid, self.n_ngb, self.h_tol, 50)
            self._acc_time("smoothing_length", time.perf_counter() - t1)
            if bad == 0:
                break
            # H must grow beyond the list's reach: rebuild (same particle order) larger.
            self._build_neighbours((np.maximum(self._R, st.H) * 1.25).astype(st.H.dtype))
        else:
            raise SimulationError(f"t = {self.t:.6g}, step {self.step_count}: the smoothing "
                                  f"length solve did not converge for {bad} particles")
        nl = self.neighbours
        f["rho"][:] = (st.m if m_eval is None else m_eval) * f["n"]
        f["vol"][:] = 1.0 / f["n"]
        t0 = time.perf_counter()
        cpu.gradients(st.x, boxd, nl.start, nl.end, nl.nbr, st.H, f["rho"], v_eval, self.kid,
                      self.cfg.fluid.c_s, self.alpha_factor, self.s_v, self.s_p,
                      f["B"], f["kappa"], f["grad_rho"], f["grad_p"], f["J"])
        t1 = time.perf_counter()
        self._acc_time("gradients", t1 - t0)
        self._eddy_viscosity()
        fl = self.cfg.fluid
        cpu.forces(st.x, boxd, nl.start, nl.end, nl.nbr, st.H, f["vol"], f["rho"], v_eval,
                   f["B"], f["grad_rho"], f["grad_p"], f["J"], f["eta_sfs"], self.kid,
                   fl.rho_ref, fl.p_ref, fl.c_s, fl.eta, self.visc_mode,
                   self.cfg.scheme.viscous_limiter, self.psi1, self.psi2, self.riemann,
                   self.frame, self._fbuf, self._vbuf, self.force, f["vsig"], self.mdot)
        self._acc_time("forces", time.perf_counter() - t1)
        self.acc = self.force / (st.m if m_eval is None else m_eval)[:, None]
        self.pair_count = nl.entries

    def _acc_time(self, name, dt):
        self.timings[name] = self.timings.get(name, 0.0) + dt

    def _eddy_viscosity(self):
        """eta_SFS per particle from the configured model (zero without a model)."""
        f = self.fields
        if self.sfs_model is None or self.cfg.sfs.filter_width == 0.0:
            f["eta_sfs"][:] = 0.0
            return
        t0 = time.perf_counter()
        cpu.eddy_viscosities(f["J"], f["rho"], self.state.H, self.cfg.sfs.filter_width,
                             self.sfs_constant, self.sfs_model.function, f["eta_sfs"])
        bad = ~np.isfinite(f["eta_sfs"]) | (f["eta_sfs"] < 0)
        if bad.any():
            i = int(np.argmax(bad))
            raise SimulationError(f"t = {self.t:.6g}, step {self.step_count}: non-finite or "
                                  f"negative eddy viscosity {f['eta_sfs'][i]!r} from SFS model "
                                  f"{self.cfg.sfs.model!r} at particle id {int(self.state.ids[i])}")
        self._acc_time("sfs", time.perf_counter() - t0)

    def timestep(self):
        """dt = C min_i dx_i / (v_sig,i / 2), limited by 0.25 dx_i^2 rho_i/(eta + eta_SFS)."""
        f = self.fields
        dx = f["vol"] ** (1.0 / 3.0)
        dt = self.cfg.scheme.courant * float(np.min(dx / (0.5 * f["vsig"])))
        visc = self.cfg.fluid.eta + f["eta_sfs"]
        if np.any(visc > 0):
            dtv = float(np.min(0.25 * dx ** 2 * f["rho"] / np.maximum(visc, 1e-300)))
            dt = min(dt, dtv)
        return dt

    def step(self, dt: float | None = None):
        """One kick-drift-kick step (METHOD.md section 6) of length ``dt`` (default: the
        Courant step)."""
        if dt is None:
            dt = self.dt
        if self.eulerian:
            self._step_eulerian(dt)
        else:
            self._step_lagrangian(dt)
        self.t += dt
        self.step_count += 1
        self.last_dt = dt
        self.dt = self.timestep()
        return dt

    def _step_lagrangian(self, dt):
        st = self.state
        half = 0.5 * dt
        st.v += self.acc * half
        st.x += st.v * dt
        boxd = self.box.astype(st.x.dtype)
        np.mod(st.x, boxd, out=st.x)
        # np.mod can return box itself for tiny negative inputs: fold back into [0, box).
        st.x[st.x >= boxd] = 0.0
        self._update_neighbours()
        v_pred = st.v + self.acc * half
        self.evaluate(v_pred)
        st.v += self.acc * half

    def _step_eulerian(self, dt):
        """Fixed particles (paper App. A): kick-kick on the conserved mass m and momentum
        P = m v with the lab-frame fluxes, evaluated at the predicted state m + dm/dt dt,
        P + F dt."""
        st = self.state
        half = 0.5 * dt
        P = st.m[:, None] * st.v
        m_pred = st.m + self.mdot * dt
        v_pred = (P + self.force * dt) / m_pred[:, None]
        m_half = st.m + self.mdot * half
        P_half = P + self.force * half
        self.evaluate(v_pred, m_pred)
        st.m = m_half + self.mdot * half
        st.v = (P_half + self.force * half) / st.m[:, None]
        self.acc = self.force / st.m[:, None]
