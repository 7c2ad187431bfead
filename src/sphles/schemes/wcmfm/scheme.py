"""WCMFM as a unit: its fields, its passes, its parameters, its evaluation and step
(docs/method.md sections 1-6c; what each role means: :mod:`sphles.schemes.base`).

The functions of the passes live in :mod:`sphles.schemes.wcmfm.passes`; every backend runs
them through its loop of the pass's shape (:mod:`sphles.engine`).
"""
from __future__ import annotations

from typing import NamedTuple

from ...engine import ANTISYMMETRIC, ITERATED, PARTICLE, Pass
from ...kernels import kernel_id
from .flux import FRAME_EULERIAN, FRAME_IDS, RIEMANN_IDS
from .gradients import LIMITER_CONSTANTS
from .mitigation import (SHIFT_CLOSURE, SHIFT_COEFFICIENTS, SHIFT_LAWS, SHIFT_NONE,
                         SHIFT_REMAPS, diffusion_eigenvalue)
from .riemann import STAR_PRESSURE_IDS, UPWIND_SWITCHES
from .viscosity import VISCOSITY_AVERAGES, VISCOUS_LIMITERS
from ..base import (ACCELERATION, EDDY_VISCOSITY, IDS, INTEGRATOR_PASSES, POSITION,
                    PREDICTED_VELOCITY, SHIFT, SIGNAL_VELOCITY, VELOCITY, Field,
                    lattice_smoothing_length)
from . import passes as P


FIELDS = (
    POSITION,
    VELOCITY,
    Field("m", 1, "conserved", snapshot="Masses", doc="mass"),
    IDS,
    Field("H", 1, "carried", snapshot="SmoothingLength", doc="kernel support radius"),
    ACCELERATION,
    Field("force", 3, "carried", doc="M dv/dt: sum_j of the pair momentum fluxes"),
    Field("mdot", 1, "carried", doc="dm/dt (Eulerian frame; zero in the Lagrangian frame)"),
    SHIFT,
    Field("ngb_factor", 1, "carried", initial=1.0,
          doc="factor on N_ngb of the next H solve (1 to 2; more neighbours where E is "
              "ill-conditioned or the faces leak)"),
    Field("n", 1, "derived", doc="number density sum_j W(r_ij, H_i)"),
    Field("rho", 1, "derived", snapshot="Density", doc="density m n"),
    Field("vol", 1, "derived", doc="volume 1/n"),
    Field("h_inv", 1, "derived", doc="1/H (the pair loops multiply by it)"),
    Field("kappa", 1, "derived", snapshot="ConditionNumber", doc="condition number of E"),
    Field("fce", 1, "derived", snapshot="FaceClosureError",
          doc="face closure error (schemes/wcmfm/geometry.py: face_closure_error)"),
    Field("B", 6, "derived", doc="MLS matrix E^-1 (symmetric 6-tuple)"),
    Field("grad_rho", 3, "derived", doc="limited density gradient"),
    Field("grad_p", 3, "derived", doc="limited pressure gradient"),
    Field("J", 9, "derived", snapshot="VelocityGradient",
          doc="limited velocity gradient, J[3a+b] = dv_a/dx_b"),
    EDDY_VISCOSITY,
    SIGNAL_VELOCITY,
    Field("closure", 1, "derived",
          doc="face closure error |sum_j A_ij| / sum_j |A_ij| of the force pass"),
    Field("face_sum", 3, "derived", doc="face-closure vector sum_j A_ij of the force pass"),
    PREDICTED_VELOCITY,
    Field("m_pred", 1, "scratch", doc="predicted mass (Eulerian frame)"),
    Field("m_half", 1, "scratch", doc="mass after the first half kick (Eulerian frame)"),
    Field("P_half", 3, "scratch", doc="momentum after the first half kick (Eulerian frame)"),
)

_FORCE_READS = ("x", "ids", "H", "h_inv", "vol", "rho", "velocity", "B", "grad_rho", "grad_p", "J",
                "eta_sfs", "mass", "fce")
_MITIGATION_READS = ("x", "ids", "H", "h_inv", "vol", "rho", "velocity", "B", "grad_rho",
                     "du", "J")
_KICK_READS = ("m", "v", "force", "mdot")
PASSES = (
    Pass("density", ("x", "H", "ngb_factor"), ("H", "n"), shape=ITERATED,
         neighbour_reads=("x",), guess=P.density_guess, init=P.density_init,
         pair=P.density_pair, step=P.density_step, finish=P.density_finish,
         iterations=P.H_MAX_ITERATIONS, timer="smoothing_length"),
    Pass("volumes", ("mass", "n", "H"), ("rho", "vol", "h_inv"), shape=PARTICLE,
         update=P.volumes_update),
    Pass("gradients", ("x", "H", "rho", "velocity"),
         ("B", "kappa", "grad_rho", "grad_p", "J", "fce", "ngb_factor"),
         neighbour_reads=("x", "H", "rho", "velocity"), init=P.gradients_init,
         pair=P.gradients_pair, finish=P.gradients_finish),
    Pass("forces", _FORCE_READS, ("force", "mdot", "vsig", "acc", "closure", "face_sum"),
         shape=ANTISYMMETRIC, neighbour_reads=_FORCE_READS, side=P.forces_side,
         init=P.forces_init, pair=P.forces_pair, finish=P.forces_finish,
         mirror=P.FORCE_MIRROR, maxima=1),
    # noise mitigation (scheme.shifting, scheme.density_diffusion; schemes/wcmfm/mitigation.py)
    Pass("shifting", ("x", "H", "h_inv", "vol"), ("du",), neighbour_reads=("x", "vol"),
         init=P.shifting_init, pair=P.shifting_pair, finish=P.shifting_finish),
    Pass("closure_shifting", ("H", "vol", "face_sum"), ("du",), shape=PARTICLE,
         update=P.closure_shifting_update, timer="shifting"),
    Pass("mitigation", _MITIGATION_READS + ("mass", "force", "mdot"), ("force", "mdot", "acc"),
         shape=ANTISYMMETRIC, neighbour_reads=_MITIGATION_READS, side=P.mitigation_side,
         init=P.mitigation_init, pair=P.mitigation_pair, finish=P.mitigation_finish,
         mirror=P.MITIGATION_MIRROR),
    # the integrator's kicks of m and P = m v (mass exchange, the Eulerian frame)
    Pass("conservative_kick", _KICK_READS, ("mass", "velocity"), shape=PARTICLE,
         update=P.conservative_kick_update),
    Pass("eulerian_predict", _KICK_READS, ("m_pred", "v_pred", "m_half", "P_half"),
         shape=PARTICLE, update=P.eulerian_predict_update),
    Pass("eulerian_correct", ("m_half", "P_half", "force", "mdot"), ("m", "v", "acc"),
         shape=PARTICLE, update=P.eulerian_correct_update),
) + INTEGRATOR_PASSES


class SchemeParams(NamedTuple):
    """Constants of the passes (docs/method.md sections 1-6), one record for all loops."""
    kid: int                 # kernel id (kernels.KERNEL_IDS)
    n_ngb: float             # N_ngb of the H solve
    h_tol: float             # tolerance on N_eff - N_ngb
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
    dt_diffusion: float = 0.0  # Lambda delta of the time step (passes.particle_timestep; 0: off)
    velocity_sign: int = 0   # 1: sign-preserving face velocities (velocity_reconstruction gizmo)
    star_pressure: int = 0   # riemann.STAR_PRESSURE_IDS (1: GIZMO's face sound speeds and chain)


#: The fields of SchemeParams that select code paths of the pair functions; the backends
#: compile the density, gradient and force loops with them as constants, so that a run's
#: loops hold its configuration's branches only (jit.source_variant).
SWITCHES = ("kid", "frame", "riemann", "visc_limit", "visc_mode", "gamma", "velocity_sign",
            "star_pressure")


def make_params(cfg, sfs_model) -> SchemeParams:
    """Bind the configuration's constants once."""
    sc, fl = cfg.scheme, cfg.fluid
    alpha_factor, s_v, psi1, psi2 = LIMITER_CONSTANTS[sc.slope_limiter_tolerance]
    n_ngb = float(sc.n_ngb)
    constant = cfg.sfs.constant
    if constant < 0 and sfs_model is not None:
        constant = sfs_model.constant
    law = SHIFT_LAWS["none" if sc.shifting == "auto" else sc.shifting]
    a = sc.shifting_coefficient if sc.shifting_coefficient >= 0 else SHIFT_COEFFICIENTS[law]
    u_ref = sc.shifting_velocity if sc.shifting_velocity >= 0 else cfg.case.velocity
    delta = max(0.0, float(sc.density_diffusion))
    return SchemeParams(
        kid=kernel_id(sc.kernel, cfg.case.dimension), n_ngb=n_ngb,
        h_tol=float(sc.h_tolerance) if sc.h_tolerance > 0 else max(0.05, n_ngb / 640.0),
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
        p_offset=float(fl.p_ref) if sc.flux_pressure == "relative" else 0.0,  # auto: absolute
        gamma=float(fl.gamma), shift_law=law,
        shift_coefficient=float(a * u_ref) if law != SHIFT_NONE else 0.0,
        shift_max=float(u_ref) if law != SHIFT_NONE else 0.0,
        shift_remap=SHIFT_REMAPS[sc.shifting_remap],
        density_diffusion=delta,
        velocity_sign=int(sc.velocity_reconstruction == "gizmo"),
        star_pressure=STAR_PRESSURE_IDS[sc.star_pressure],
        # the Eulerian frame's kick-kick on m needs it (docs/noise_mitigation.md); the
        # Lagrangian and ALE frames are stable at C with the exchange (measured there)
        dt_diffusion=(delta * diffusion_eigenvalue(
            kernel_id(sc.kernel, cfg.case.dimension),
            lattice_smoothing_length((1.0, 1.0, 1.0), 1, n_ngb, cfg.case.dimension))
            if sc.frame == "eulerian" and delta > 0.0 else 0.0))


def mass_exchange(params):
    """Whether particles exchange mass: the Eulerian frame, or a mitigation of
    schemes/wcmfm/mitigation.py (the integrator then kicks m and P = m v)."""
    return (params.frame == FRAME_EULERIAN or params.shift_law != SHIFT_NONE
            or params.density_diffusion > 0.0)


def mitigation_active(params):
    """Whether the mitigation pass runs (shifting or density diffusion)."""
    return params.shift_law != SHIFT_NONE or params.density_diffusion > 0.0


def with_step(params, dt):
    """The record for a force pass whose rates are for a step dt (dt <= 0: none yet)."""
    return params._replace(dt_inv=1.0 / dt if dt > 0.0 else 0.0)


def unused_fields(params):
    """Fields a run with these parameters never touches (a device backend leaves them
    unallocated): the Eulerian frame's half-kicked state, the predicted mass without mass
    exchange."""
    out = set()
    if params.frame != FRAME_EULERIAN:
        out |= {"m_half", "P_half"}
    if not mass_exchange(params):
        out.add("m_pred")
    return out


# -- evaluation and step (docs/method.md sections 1-6c) --------------------------------------
def evaluate(sim, velocity="v", mass="m", dt=0.0):
    """Recompute H, densities, gradients, eddy viscosities and rates at the current
    positions with the named velocity and mass fields (v or v_pred, m or m_pred); dt is the
    step the rates are for (0 at the start: no step yet)."""
    be = sim.backend
    sim.check_density_solve(sim.neighbour_call(be.run_pass, "density"))
    be.run_pass("volumes", mass=mass)
    be.run_pass("gradients", velocity=velocity)
    sim.eddy_viscosity(velocity, mass, dt)
    be.run_pass("forces", velocity, mass, params=with_step(sim.params, float(dt)))
    sim.sfs_forces(velocity, mass, dt)
    law = sim.params.shift_law
    if law == SHIFT_CLOSURE:
        be.run_pass("closure_shifting")
    elif law != SHIFT_NONE:
        be.run_pass("shifting")
    if mitigation_active(sim.params):
        be.run_pass("mitigation", velocity, mass)


def step(sim, dt):
    """One step of length dt: kick-drift-kick (docs/method.md section 6); kick-kick on m and
    P = m v in the Eulerian frame (section 6b) and with mass exchange (section 6c)."""
    be = sim.backend
    half = 0.5 * dt
    if sim.params.frame == FRAME_EULERIAN:
        # Fixed particles (paper App. A): kick-kick on m and P = m v, rates evaluated at
        # the predicted state.
        be.run_pass("eulerian_predict", h=dt)
        sim.evaluate("v_pred", "m_pred", dt)
        be.run_pass("eulerian_correct", h=dt)
    elif mass_exchange(sim.params):
        # Lagrangian (ALE with shifting) with mass exchange: kick-drift-kick on m and
        # P = m v, the particles drifting with v + du after the first half kick
        be.run_pass("conservative_kick", h=half)
        be.run_pass("ale_drift", h=dt)
        sim.update_neighbours()
        be.run_pass("conservative_kick", velocity="v_pred", mass="m_pred", h=half)
        sim.evaluate("v_pred", "m_pred", dt)
        be.run_pass("conservative_kick", h=half)
    else:
        be.run_pass("kick", h=half)
        be.run_pass("drift", h=dt)
        sim.update_neighbours()
        be.run_pass("kick", velocity="v_pred", h=half)
        sim.evaluate("v_pred", dt=dt)
        be.run_pass("kick", h=half)
