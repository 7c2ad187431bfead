"""The WCMFM scheme as a unit: its fields, its passes and its parameters.

A scheme declares (docs/method.md):

- **fields** (:data:`FIELDS`): name, components, role.  Allocation, re-sorting by cell,
  snapshots, checkpoints and (later) halo exchange are derived from this table instead of
  being listed by hand in each place.  Roles:

  ``conserved``  evolved by the equations (x, v, m) or a permanent label (ids);
  ``carried``    not evolved, but needed to continue a step (H is the next solve's guess;
                 acc, force, mdot are the last evaluation's rates used by the next kick);
  ``derived``    recomputed by every evaluation (rho, gradients, eta_SFS, ...);
  ``scratch``    temporaries of the integrator (predicted state), never written out.

- **passes** (:data:`PASSES`): what each reads and writes.  Their per-particle *init*,
  *pair* and *finish* functions live in :mod:`sphles.physics.passes`; a backend only walks
  neighbours and launches.

- **parameters** (:class:`SchemeParams`): every constant of the passes in one typed record,
  bound once from the configuration and handed to the compiled loops as a single argument.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .kernels import kernel_id
from .physics.flux import FRAME_EULERIAN, FRAME_IDS, RIEMANN_IDS
from .physics.gradients import LIMITER_CONSTANTS
from .physics.mitigation import SHIFT_COEFFICIENTS, SHIFT_LAWS, SHIFT_NONE, SHIFT_REMAPS
from .physics.riemann import UPWIND_SWITCHES
from .physics.viscosity import VISCOSITY_AVERAGES, VISCOUS_LIMITERS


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


FIELDS = (
    Field("x", 3, "conserved", snapshot="Coordinates", doc="position in [0, box)"),
    Field("v", 3, "conserved", snapshot="Velocities", doc="velocity"),
    Field("m", 1, "conserved", snapshot="Masses", doc="mass"),
    Field("ids", 1, "conserved", kind="int", snapshot="ParticleIDs",
          doc="permanent label (lattice index at t = 0)"),
    Field("H", 1, "carried", snapshot="SmoothingLength", doc="kernel support radius"),
    Field("acc", 3, "carried", snapshot="Acceleration", doc="dv/dt of the last evaluation"),
    Field("force", 3, "carried", doc="M dv/dt: sum_j of the pair momentum fluxes"),
    Field("mdot", 1, "carried", doc="dm/dt (Eulerian frame; zero in the Lagrangian frame)"),
    Field("du", 3, "carried", initial=0.0,
          doc="shifting velocity of the last evaluation: the particle drifts with v + du "
              "(zero without scheme.shifting)"),
    Field("ngb_factor", 1, "carried", initial=1.0,
          doc="factor on N_ngb of the next H solve (1 to 2; more neighbours where E is "
              "ill-conditioned or the faces leak)"),
    Field("n", 1, "derived", doc="number density sum_j W(r_ij, H_i)"),
    Field("rho", 1, "derived", snapshot="Density", doc="density m n"),
    Field("vol", 1, "derived", doc="volume 1/n"),
    Field("h_inv", 1, "derived", doc="1/H (the pair loops multiply by it)"),
    Field("kappa", 1, "derived", snapshot="ConditionNumber", doc="condition number of E"),
    Field("fce", 1, "derived", snapshot="FaceClosureError",
          doc="face closure error (physics.geometry.face_closure_error)"),
    Field("B", 6, "derived", doc="MLS matrix E^-1 (symmetric 6-tuple)"),
    Field("grad_rho", 3, "derived", doc="limited density gradient"),
    Field("grad_p", 3, "derived", doc="limited pressure gradient"),
    Field("J", 9, "derived", snapshot="VelocityGradient",
          doc="limited velocity gradient, J[3a+b] = dv_a/dx_b"),
    Field("eta_sfs", 1, "derived", snapshot="EddyViscosity", initial=0.0,
          doc="eddy viscosity (never written without a model)"),
    Field("vsig", 1, "derived", doc="largest pair signal velocity"),
    Field("closure", 1, "derived",
          doc="face closure error |sum_j A_ij| / sum_j |A_ij| of the force pass"),
    Field("face_sum", 3, "derived", doc="face-closure vector sum_j A_ij of the force pass"),
    Field("v_pred", 3, "scratch", doc="predicted velocity of the evaluation"),
    Field("m_pred", 1, "scratch", doc="predicted mass (Eulerian frame)"),
    Field("m_half", 1, "scratch", doc="mass after the first half kick (Eulerian frame)"),
    Field("P_half", 3, "scratch", doc="momentum after the first half kick (Eulerian frame)"),
)

FIELD = {f.name: f for f in FIELDS}


def fields_with_role(*roles):
    return tuple(f.name for f in FIELDS if f.role in roles)


#: Fields that travel with a particle when the particles are re-sorted.  Derived and scratch
#: fields are recomputed after every re-sort before anything reads them (the re-sort happens
#: at the neighbour upkeep, before the evaluation), so they are not moved.
SORTED_FIELDS = fields_with_role("conserved", "carried")
#: Fields a checkpoint holds: enough to continue a step bit for bit.
CHECKPOINT_FIELDS = fields_with_role("conserved", "carried")


@dataclass(frozen=True)
class Pass:
    """A loop over particles (and their neighbours): the fields it reads and writes.
    ``velocity``/``mass`` placeholders mean the evaluation's velocity (v or v_pred) and
    mass (m or m_pred).  ``neighbour_reads``: what the pair function reads of neighbour j,
    i.e. what a distributed run refreshes in its ghost copies before the pass."""
    name: str
    reads: tuple
    writes: tuple
    pair: bool = True
    neighbour_reads: tuple = ()


_FORCE_READS = ("x", "ids", "H", "h_inv", "vol", "rho", "velocity", "B", "grad_rho", "grad_p", "J",
                "eta_sfs", "mass", "fce")
_MITIGATION_READS = ("x", "ids", "H", "h_inv", "vol", "rho", "velocity", "B", "grad_rho",
                     "du", "J")
PASSES = (
    Pass("density", ("x", "H", "ngb_factor"), ("H", "n"), neighbour_reads=("x",)),
    Pass("volumes", ("mass", "n", "H"), ("rho", "vol", "h_inv"), pair=False),
    Pass("gradients", ("x", "H", "rho", "velocity"),
         ("B", "kappa", "grad_rho", "grad_p", "J", "fce", "ngb_factor"),
         neighbour_reads=("x", "H", "rho", "velocity")),
    Pass("eddy_viscosity", ("J", "rho", "H"), ("eta_sfs",), pair=False),
    Pass("forces", _FORCE_READS, ("force", "mdot", "vsig", "acc", "closure", "face_sum"),
         neighbour_reads=_FORCE_READS),
    # noise mitigation (scheme.shifting, scheme.density_diffusion; physics/mitigation.py)
    Pass("shifting", ("x", "H", "h_inv", "vol", "face_sum"), ("du",),
         neighbour_reads=("x", "vol")),
    Pass("mitigation", _MITIGATION_READS + ("mass", "force", "mdot"), ("force", "mdot", "acc"),
         neighbour_reads=_MITIGATION_READS),
    Pass("timestep", ("vol", "vsig", "rho", "eta_sfs"), (), pair=False),
)


class SchemeParams(NamedTuple):
    """Constants of the passes (docs/method.md sections 1-6), one record for all loops."""
    kid: int                 # kernel id (kernels.KERNEL_IDS)
    n_ngb: float             # N_ngb of the H solve
    h_tol: float             # tolerance on N_eff - N_ngb
    h_max_iter: int          # Newton iterations of the H solve
    alpha_factor: float      # slope-limiter alpha factor of the tolerance
    s_v: float               # limiter constant s of v
    s_p: float               # limiter constant s of p
    psi1: float              # pairwise limiter psi1
    psi2: float              # pairwise limiter psi2
    p_cap_factor: float      # factor on the bound of p* (riemann.pressure_cap)
    rho_ref: float           # EOS rho_ref
    p_ref: float             # EOS p_ref
    c_s: float               # sound speed (at rho_ref)
    eta: float               # dynamic viscosity
    visc_mode: int           # face viscosity average (viscosity.VISCOSITY_AVERAGES)
    visc_limit: int          # viscous limiter (viscosity.VISCOUS_LIMITERS)
    riemann: int             # flux.RIEMANN_IDS
    frame: int               # flux.FRAME_IDS
    courant: float           # Courant factor C
    filter_width: float      # SFS filter width f (Delta = 2 f H)
    sfs_constant: float      # SFS model constant
    upwind_scale: float = 1.0  # z of riemann.scaled_jump_velocities (1: HLLC as GIZMO)
    upwind_switch: int = 0   # riemann.UPWIND_SWITCHES
    upwind_threshold: float = 1.0  # theta at which the jump switch reaches full upwinding
    p_offset: float = 0.0    # subtracted from the flux pressure (flux.pair_flux)
    gamma: float = 1.0       # EOS exponent (physics/eos.py; 1: the paper's linear EOS)
    dt_inv: float = 0.0      # 1/dt of the step the force pass evaluates rates for (0: none)
    shift_law: int = 0       # mitigation.SHIFT_LAWS (0: no shifting)
    shift_coefficient: float = 0.0  # A U_ref of du = -A U_ref H g
    shift_max: float = 0.0   # cap on |du| (U_ref)
    shift_remap: int = 2     # mitigation.SHIFT_REMAPS: donor state of the swept mass
    density_diffusion: float = 0.0  # delta of the density-diffusion mass exchange (0: off)


def make_params(cfg, sfs_model) -> SchemeParams:
    """Bind the configuration's constants once."""
    sc, fl = cfg.scheme, cfg.fluid
    alpha_factor, s_v, psi1, psi2 = LIMITER_CONSTANTS[sc.slope_limiter_tolerance]
    n_ngb = float(sc.n_ngb)
    constant = cfg.sfs.constant
    if constant < 0 and sfs_model is not None:
        constant = sfs_model.constant
    law = SHIFT_LAWS[sc.shifting]
    a = sc.shifting_coefficient if sc.shifting_coefficient >= 0 else SHIFT_COEFFICIENTS[law]
    u_ref = sc.shifting_velocity if sc.shifting_velocity >= 0 else cfg.case.velocity
    return SchemeParams(
        kid=kernel_id(sc.kernel), n_ngb=n_ngb, h_tol=max(0.05, n_ngb / 640.0), h_max_iter=50,
        alpha_factor=alpha_factor, s_v=s_v, s_p=s_v, psi1=psi1, psi2=psi2,
        p_cap_factor=100.0 if sc.slope_limiter_tolerance == 2 else 1.0,
        rho_ref=float(fl.rho_ref), p_ref=float(fl.p_ref), c_s=float(fl.c_s), eta=float(fl.eta),
        visc_mode=VISCOSITY_AVERAGES[sc.viscosity_average],
        visc_limit=VISCOUS_LIMITERS[sc.viscous_limiter],
        riemann=RIEMANN_IDS[sc.riemann], frame=FRAME_IDS[sc.frame], courant=float(sc.courant),
        filter_width=float(cfg.sfs.filter_width), sfs_constant=float(constant),
        upwind_scale=float(sc.upwind_scale),
        upwind_switch=UPWIND_SWITCHES[sc.upwind_switch],
        upwind_threshold=float(sc.upwind_threshold),
        p_offset=float(fl.p_ref) if sc.flux_pressure == "relative" else 0.0,
        gamma=float(fl.gamma), shift_law=law,
        shift_coefficient=float(a * u_ref) if law != SHIFT_NONE else 0.0,
        shift_max=float(u_ref) if law != SHIFT_NONE else 0.0,
        shift_remap=SHIFT_REMAPS[sc.shifting_remap],
        density_diffusion=float(sc.density_diffusion))


def real_params(params, dtype):
    """The record with every float field of type ``dtype`` (np.float32 for a float32 GPU
    build, whose kernels must not meet a float64 constant)."""
    return params._replace(**{k: dtype(v) for k, v in params._asdict().items()
                              if isinstance(v, float)})


def mass_exchange(params):
    """Whether particles exchange mass: the Eulerian frame, or a mitigation of
    physics/mitigation.py (the integrator then kicks m and P = m v)."""
    return (params.frame == FRAME_EULERIAN or params.shift_law != SHIFT_NONE
            or params.density_diffusion > 0.0)


def mitigation_active(params):
    """Whether the mitigation pass runs (shifting or density diffusion)."""
    return params.shift_law != SHIFT_NONE or params.density_diffusion > 0.0


def with_step(params, dt):
    """The record for a force pass whose rates are for a step dt (dt <= 0: none yet)."""
    return params._replace(dt_inv=1.0 / dt if dt > 0.0 else 0.0)


def lattice_smoothing_length(box, n, n_ngb):
    """Initial guess for H: N_ngb particles of volume V_box/N in the sphere of radius H."""
    vol = float(np.prod(box)) / n
    return (3.0 * n_ngb * vol / (4.0 * math.pi)) ** (1.0 / 3.0)


#: Columns of the per-step reduction (sums, then minima, then maxima) that feed
#: series.csv and the state checks; see physics.passes.series_terms.
SERIES_SUMS = ("mass", "two_e_kin", "momentum_x", "momentum_y", "momentum_z",
               "vol_vorticity2", "vol_sfs_dissipation", "non_finite", "internal_energy",
               "volume")
SERIES_MINS = ("rho_min", "h_min", "dt_min")
SERIES_MAXS = ("rho_max", "speed_max", "kappa_max", "h_max", "closure_max")
