"""Barotropic equation of state (Okraschevski et al. 2026, eq. 4.3)."""
from ..jit import physics


@physics
def barotropic_pressure(rho, rho_ref, p_ref, c_s):
    """p = p_ref + c_s^2 (rho - rho_ref)  (paper eq. 4.3)."""
    return p_ref + c_s * c_s * (rho - rho_ref)


@physics
def barotropic_density(p, rho_ref, p_ref, c_s):
    """Inverse of :func:`barotropic_pressure`: rho = rho_ref + (p - p_ref) / c_s^2."""
    return rho_ref + (p - p_ref) / (c_s * c_s)
