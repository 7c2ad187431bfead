"""Barotropic equations of state (docs/method.md section 0).

gamma = 1 is the paper's linear EOS p = p_ref + c_s^2 (rho - rho_ref) (Okraschevski et al.
2026, eq. 4.3).  gamma != 1 is the Tait (Cole) form of weakly compressible SPH (Monaghan
1994, J. Comput. Phys. 110, 399), shifted so that p(rho_ref) = p_ref:

    p = p_ref + B ((rho/rho_ref)^gamma - 1),  B = rho_ref c_s^2 / gamma,

whose sound speed c(rho) = c_s (rho/rho_ref)^((gamma - 1)/2) is c_s at rho_ref; it tends to
the linear EOS as gamma -> 1.  With p_ref = B it is the polytrope p = K rho^gamma of an
adiabatic gas (GIZMO's p = 6.25 rho^4 is gamma = 4, c_s = 5, p_ref = 6.25).
The gamma = 1 branches are the linear expressions themselves, so the paper configuration is
computed exactly as before the Tait form existed.
"""
import math

from ..jit import physics


@physics
def barotropic_pressure(rho, rho_ref, p_ref, c_s, gamma):
    """p(rho): p_ref + c_s^2 (rho - rho_ref) for gamma = 1 (paper eq. 4.3), else the Tait
    form p_ref + (rho_ref c_s^2 / gamma)((rho/rho_ref)^gamma - 1).  Works on arrays too
    (numba compiles the array version)."""
    if gamma == 1.0:
        return p_ref + c_s * c_s * (rho - rho_ref)
    return p_ref + (rho_ref * c_s * c_s / gamma) * ((rho / rho_ref) ** gamma - 1.0)


@physics
def sound_speed(rho, rho_ref, c_s, gamma):
    """c(rho) = sqrt(dp/drho) = c_s (rho/rho_ref)^((gamma - 1)/2); c_s for gamma = 1."""
    if gamma == 1.0:
        return c_s
    return c_s * (rho / rho_ref) ** (0.5 * (gamma - 1.0))


@physics
def barotropic_density(p, rho_ref, p_ref, c_s, gamma):
    """Inverse of :func:`barotropic_pressure`: rho_ref + (p - p_ref)/c_s^2 for gamma = 1,
    else rho_ref (1 + gamma (p - p_ref)/(rho_ref c_s^2))^(1/gamma) (NaN where that base is
    negative: no density has this pressure).  Works on arrays too."""
    if gamma == 1.0:
        return rho_ref + (p - p_ref) / (c_s * c_s)
    return rho_ref * (1.0 + gamma * (p - p_ref) / (rho_ref * c_s * c_s)) ** (1.0 / gamma)


@physics
def barotropic_internal_energy(rho, rho_ref, p_ref, c_s, gamma):
    """Specific internal energy u(rho) = int_rho_ref^rho p(r)/r^2 dr, zero at rho_ref
    (du/drho = p/rho^2, the reversible work of compression).  Writing p = a + b rho^gamma:
    u = a (1/rho_ref - 1/rho) + (B/rho_ref) ((rho/rho_ref)^(gamma-1) - 1)/(gamma - 1),
    a = p_ref - B, B = rho_ref c_s^2/gamma; for gamma = 1 the last term is
    c_s^2 ln(rho/rho_ref) (evaluated with expm1 near gamma = 1 to keep its digits)."""
    x = rho / rho_ref
    if gamma == 1.0:
        return ((p_ref - c_s * c_s * rho_ref) * (1.0 / rho_ref - 1.0 / rho)
                + c_s * c_s * math.log(x))
    B = rho_ref * c_s * c_s / gamma
    g1 = gamma - 1.0
    return ((p_ref - B) * (1.0 / rho_ref - 1.0 / rho)
            + (B / rho_ref) * math.expm1(g1 * math.log(x)) / g1)


@physics
def state_sound_speed(p, rho, rho_ref, p_ref, c_s, gamma):
    """c = sqrt(gamma (p - p_0)/rho), p_0 = p_ref - rho_ref c_s^2 / gamma, of a (p, rho) pair
    that need not lie on the EOS (a face state reconstructed from separate gradients of p and
    rho); on the EOS it is :func:`sound_speed` for both forms, and for the polytrope
    (p_0 = 0) it is the ideal gas's sqrt(gamma p/rho), as GIZMO takes it from its face states
    (docs/gizmo_parity.md).  Zero where p < p_0."""
    return math.sqrt(max(gamma * (p - p_ref) / rho + c_s * c_s * rho_ref / rho, 0.0))
