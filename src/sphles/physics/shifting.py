"""Particle shifting as every scheme uses it (docs/method.md sections 6c, 6d): the shifting
velocity du_i = -A U_ref H_i g_i from a particle's concentration gradient g_i, capped at
U_ref, and the anti-clustering weight of delta+-SPH (Sun, Colagrossi, Marrone & Zhang 2017,
eq. 12: 1 + R (W_ij / W(dx_i))^n, R = 0.2, n = 4).  WCMFM's shifting laws and its exchange of
mass over the moving faces are in :mod:`sphles.schemes.wcmfm.mitigation`.
"""
import math

from ..jit import physics
from ..kernels import kernel_w_inv
from .geometry import particle_spacing

#: anti-clustering constants of delta+-SPH (Sun et al. 2017)
DELTA_PLUS_R = 0.2
DELTA_PLUS_N = 4


@physics
def shift_reference_weight_inv(kid, vol, hinv):
    """1 / W(dx_i, H_i), dx_i = V_i^(1/d) (the particle spacing of delta+-SPH,
    physics.geometry.particle_spacing)."""
    w = kernel_w_inv(kid, particle_spacing(vol, kid), hinv)
    if w > 0.0:
        return 1.0 / w
    return 0.0


@physics
def shift_velocity(g, H, coefficient, u_max):
    """du_i = -A U_ref H_i g_i (``coefficient`` = A U_ref), its magnitude capped at u_max =
    U_ref: a strongly disordered start (or delta_plus's anti-clustering weight, up to ~10 for
    pairs at half the spacing) would otherwise shift faster than the flow moves."""
    s = -coefficient * H
    ux = s * g[0]
    uy = s * g[1]
    uz = s * g[2]
    u2 = ux * ux + uy * uy + uz * uz
    if u2 > u_max * u_max:
        f = u_max / math.sqrt(u2)
        return (f * ux, f * uy, f * uz)
    return (ux, uy, uz)
