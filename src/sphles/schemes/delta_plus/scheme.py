"""delta+-SPH as a unit: fields, passes, parameters, evaluation and step (docs/method.md
section 6d; the pass functions: :mod:`sphles.schemes.delta_plus.passes`).

The density is evolved (a conserved field), the smoothing length is fixed (H from N_ngb on
the lattice, the support WCMFM starts from), masses never change.  The step is
kick-drift-kick on v and rho (velocity Verlet; rho^{n+1} = rho^n + dt (drho^n +
drho^{n+1})/2), the particles drifting with v + du (shifting).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...engine import PARTICLE, Pass
from ...kernels import kernel_id
from ...physics.passes import advance_update, copy_update
from ..base import (ACCELERATION, EDDY_VISCOSITY, IDS, INTEGRATOR_PASSES, POSITION,
                    PREDICTED_VELOCITY, SHIFT, SIGNAL_VELOCITY, VELOCITY, Field,
                    lattice_smoothing_length)
from .passes import (OPERATORS, VISCOUS_K_2D, VISCOUS_K_3D, VISCOUS_OPERATORS, VISCOUS_STRESS,
                     rates_finish, rates_init, rates_pair, renormalisation_finish,
                     renormalisation_init, renormalisation_pair, volumes_update)

FIELDS = (
    POSITION,
    VELOCITY,
    Field("m", 1, "conserved", snapshot="Masses", doc="mass (constant)"),
    IDS,
    Field("rho", 1, "conserved", snapshot="Density",
          doc="density, evolved by the continuity equation with the delta term"),
    Field("H", 1, "carried", snapshot="SmoothingLength",
          doc="kernel support radius (fixed: 2h of the delta-SPH literature)"),
    ACCELERATION,
    Field("force", 3, "carried", doc="m dv/dt of the last evaluation"),
    Field("drho", 1, "carried", doc="drho/dt of the last evaluation"),
    SHIFT,
    Field("vol", 1, "derived", doc="volume m / rho"),
    Field("h_inv", 1, "derived", doc="1/H"),
    Field("kappa", 1, "derived", snapshot="ConditionNumber",
          doc="condition number of the renormalisation matrix L^-1"),
    Field("grad_rho", 3, "derived", doc="renormalised density gradient <grad rho>^L"),
    Field("J", 9, "derived", snapshot="VelocityGradient",
          doc="renormalised velocity gradient, J[3a+b] = dv_a/dx_b"),
    EDDY_VISCOSITY,
    SIGNAL_VELOCITY,
    Field("closure", 1, "derived",
          doc="kernel closure |sum_j grad_i W_ij V_j| / sum_j |grad_i W_ij| V_j"),
    Field("L", 6, "derived",
          doc="renormalisation matrix L_i (symmetric: xx, xy, xz, yy, yz, zz); written "
              "only for scheme.stress_divergence = renormalised"),
    PREDICTED_VELOCITY,
    Field("rho_half", 1, "scratch", doc="density after the first half kick"),
)

_RENORM_READS = ("x", "H", "h_inv", "vol", "rho", "velocity")
_RATES_READS = ("x", "ids", "H", "vol", "rho", "velocity", "grad_rho", "eta_sfs", "m", "J")
PASSES = (
    Pass("volumes", ("m", "rho", "H"), ("vol", "h_inv"), shape=PARTICLE,
         update=volumes_update),
    Pass("renormalisation", _RENORM_READS, ("grad_rho", "J", "kappa", "du", "closure", "L"),
         neighbour_reads=("x", "vol", "rho", "velocity"), init=renormalisation_init,
         pair=renormalisation_pair, finish=renormalisation_finish),
    Pass("rates", _RATES_READS + ("du", "L"), ("drho", "force", "acc", "vsig"),
         neighbour_reads=_RATES_READS, init=rates_init, pair=rates_pair, finish=rates_finish),
    # the density's kicks: rho + drho h in place, its copy rho_half, rho_half + drho h
    Pass("density_kick", ("rho", "drho"), ("rho",), shape=PARTICLE, update=advance_update),
    Pass("density_save", ("rho",), ("rho_half",), shape=PARTICLE, update=copy_update),
    Pass("density_predict", ("rho_half", "drho"), ("rho",), shape=PARTICLE,
         update=advance_update),
) + INTEGRATOR_PASSES

#: A of du = -A U_ref H g.  Sun et al. (2017)'s CFL Ma (2h)^2 per step of CFL h / c_0 reads
#: A = 2 here (uncertain by ~2: their h/dx = 2 against our 1.56); measured (docs/results.md)
#: A = 8 brings the 2-D Taylor-Green decay at Re = 100 from +122 % to +21 % (32^2) and +4.4 %
#: (64^2, second-order velocity error) and the 3-D e_v(10) at 24^3 from +10.6 % to +7.9 %
SHIFT_COEFFICIENT = 8.0
#: delta of the density diffusion (Antuono et al. 2010; Marrone et al. 2011)
DENSITY_DIFFUSION = 0.1


class DeltaPlusParams(NamedTuple):
    """Constants of the delta+-SPH passes (docs/method.md section 6d)."""
    kid: int                 # kernel id (kernels.KERNEL_IDS)
    rho_ref: float           # EOS rho_ref
    p_ref: float             # EOS p_ref
    c_s: float               # sound speed c_0 (at rho_ref)
    gamma: float             # EOS exponent (1: the paper's linear EOS)
    eta: float               # dynamic viscosity
    courant: float           # Courant factor C
    filter_width: float      # SFS filter width f (Delta = 2 f H)
    sfs_constant: float      # SFS model constant
    delta: float             # delta of the density diffusion
    viscous_k: float         # K of the Monaghan-Cleary viscous term
    shift_coefficient: float  # A U_ref of du = -A U_ref H g (0: no shifting)
    shift_max: float         # cap on |du| (U_ref)
    p_offset: float          # subtracted from p in the pressure force (p_ref: relative)
    viscous_operator: int = 0  # passes.VISCOUS_OPERATORS (0: Monaghan-Cleary)
    dt_diffusion: float = 0.0  # passes.particle_timestep's diffusion limit (WCMFM's Eulerian)
    shift_correction: int = 0  # 1: (du . grad) v and du . grad rho added to the rates
    pressure_gradient: int = 0  # passes.OPERATORS (0: the symmetric pair sum)
    divergence: int = 0        # passes.OPERATORS (0: the pair sum of u_j - u_i)
    stress_divergence: int = 0  # passes.OPERATORS (0: the symmetric pair sum of the stress)


def make_params(cfg, sfs_model) -> DeltaPlusParams:
    """Bind the configuration's constants once (scheme.density_diffusion, .shifting,
    .shifting_coefficient, .shifting_velocity; the WCMFM-only options are refused by the
    configuration's checks)."""
    sc, fl = cfg.scheme, cfg.fluid
    constant = cfg.sfs.constant
    if constant < 0 and sfs_model is not None:
        constant = sfs_model.constant
    delta = sc.density_diffusion if sc.density_diffusion >= 0 else DENSITY_DIFFUSION
    shifting = sc.shifting in ("auto", "delta_plus")
    a = sc.shifting_coefficient if sc.shifting_coefficient >= 0 else SHIFT_COEFFICIENT
    u_ref = sc.shifting_velocity if sc.shifting_velocity >= 0 else cfg.case.velocity
    op = VISCOUS_OPERATORS["monaghan_cleary" if sc.viscous_operator == "auto"
                           else sc.viscous_operator]
    return DeltaPlusParams(
        kid=kernel_id(sc.kernel, cfg.case.dimension), rho_ref=float(fl.rho_ref),
        p_ref=float(fl.p_ref),
        c_s=float(fl.c_s), gamma=float(fl.gamma), eta=float(fl.eta), courant=float(sc.courant),
        filter_width=float(cfg.sfs.filter_width), sfs_constant=float(constant),
        delta=float(delta), viscous_k=0.0 if op == VISCOUS_STRESS else (
            VISCOUS_K_2D if cfg.case.dimension == 2 else VISCOUS_K_3D),
        shift_coefficient=float(a * u_ref) if shifting else 0.0,
        shift_max=float(u_ref) if shifting else 0.0,
        p_offset=0.0 if sc.flux_pressure == "absolute" else float(fl.p_ref),
        viscous_operator=op,
        shift_correction=int(bool(sc.shift_correction) and shifting and a * u_ref > 0.0),
        pressure_gradient=OPERATORS[sc.pressure_gradient],
        divergence=OPERATORS[sc.divergence],
        stress_divergence=OPERATORS[sc.stress_divergence])


def initial_fields(cfg, state, n_total, box):
    """rho_i = m_i / (V_box / N) (the particle's lattice volume: exact for the lattice
    starts, where m_i = rho(x_i) dx^3) and the fixed H of N_ngb neighbours on the lattice."""
    cell = float(np.prod(box)) / n_total
    H = lattice_smoothing_length(box, n_total, float(cfg.scheme.n_ngb), cfg.case.dimension)
    return {"rho": np.asarray(state.m) / cell, "H": np.full(len(state.m), H)}


def evaluate(sim, velocity="v", mass="m", dt=0.0):
    """Volumes, the renormalised gradients and the shift, eddy viscosities, the rates, the
    SFS model's own forces."""
    be = sim.backend
    be.run_pass("volumes")
    be.run_pass("renormalisation", velocity=velocity)
    sim.eddy_viscosity(velocity, mass, dt)
    be.run_pass("rates", velocity=velocity)
    sim.sfs_forces(velocity, mass, dt)


def step(sim, dt):
    """Kick-drift-kick on v and rho; the drift with v + du (module docstring)."""
    be = sim.backend
    half = 0.5 * dt
    be.run_pass("kick", h=half)
    be.run_pass("density_kick", h=half)              # rho^{n+1/2}, in place (re-sorted)
    be.run_pass("ale_drift", h=dt)
    sim.update_neighbours()
    be.run_pass("kick", velocity="v_pred", h=half)
    be.run_pass("density_save")                      # scratch: formed after the re-sort
    be.run_pass("density_predict", h=half)           # predicted rho^{n+1}, evaluated
    sim.evaluate("v_pred", dt=dt)
    be.run_pass("kick", h=half)
    be.run_pass("density_predict", h=half)
