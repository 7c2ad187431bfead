"""Barotropic equation of state (Okraschevski et al. 2026, eq. 4.3)."""
import math

from ..jit import physics


@physics
def barotropic_pressure(rho, rho_ref, p_ref, c_s):
    """p = p_ref + c_s^2 (rho - rho_ref)  (paper eq. 4.3)."""
    return p_ref + c_s * c_s * (rho - rho_ref)


@physics
def barotropic_density(p, rho_ref, p_ref, c_s):
    """Inverse of :func:`barotropic_pressure`: rho = rho_ref + (p - p_ref) / c_s^2."""
    return rho_ref + (p - p_ref) / (c_s * c_s)


@physics
def barotropic_internal_energy(rho, rho_ref, p_ref, c_s):
    """Specific internal energy u(rho) = int_rho_ref^rho p(r)/r^2 dr of the barotropic EOS,
    zero at rho_ref: u = (p_ref - c_s^2 rho_ref)(1/rho_ref - 1/rho) + c_s^2 ln(rho/rho_ref)
    (du/drho = p/rho^2, the reversible work of compression)."""
    return ((p_ref - c_s * c_s * rho_ref) * (1.0 / rho_ref - 1.0 / rho)
            + c_s * c_s * math.log(rho / rho_ref))
