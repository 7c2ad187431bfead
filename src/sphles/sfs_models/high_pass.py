"""High-pass-filtered sigma: the variational-multiscale form of the sigma model for SPH
(docs/method.md section 5b; docs/sfs_models.md).

The kernel filter <.>_K splits the velocity into the part the kernel resolves and the rest,
v' = v - <v>_K (the small scales; Hughes, Mazzei & Jansen 2000 split the solution space,
Vreman 2003 and Stolz, Schlatter & Kleiser 2005 the filtered field).  The model is the
small-small form: the eddy viscosity from the small-scale gradient J' = J - <J>_K,

    eta'_i = rho_i (C_sigma Delta_i)^2 D_sigma(J'_i),   Delta_i = 2 f H_i,

acting on the small-scale velocity only, through a Monaghan-Cleary pair term (central and
antisymmetric: momentum and angular momentum are conserved to round-off),

    F_i = sum_j K V_i V_j (eta'_i + eta'_j)/2 ((v'_j - v'_i) . x_ij / r_ij^2) grad_i W_ij,

with grad_i W_ij at the mean support (H_i + H_j)/2, K = 10.  Why this filter and this form:
the kernel is the filter the paper identifies with SPH's coarse-graining (its width D_K is
the scale below which fig. 1's noise lives), and it is the only filter whose support the
neighbour list covers; <J>_K is exact for a constant gradient, so eta' = 0 exactly on a
linear velocity field on any particle arrangement, and for a Fourier mode of wavenumber k,
J' = (1 - W^(k)) J = O((k H)^2) J: with D_sigma homogeneous of degree one and the force
acting on v' = O((k H)^2) v, the model's force on a resolved mode falls as (k H)^4.  The
scheme's own viscous operator sees no eddy viscosity (eta_sfs is zero when the scheme's
force pass reads it); after the model's force pass eta_sfs holds eta' for the time step and
the snapshots.
"""
import math

from ..engine import ANTISYMMETRIC, Pass
from ..kernels import kernel_w_f_inv
from ..jit import physics
from ..physics.passes import filter_width
from ..physics.sfs import sigma_viscosity
from .filters import (MODEL_VISCOSITY, MONAGHAN_CLEARY_K, SMALL_SCALE_VELOCITY, add_force,
                      model_spec, neighbour_weight, self_weight, zero_force_init)


# -- the filter: <v>_K and <J>_K, then v', J' and eta' -----------------------------------------
@physics
def small_scale_init(ins, i, prm):
    """Accumulator: (sum w, sum w v (3), sum w J (9)), i's own term (w = W(0, H_i) V_i)."""
    x, H, vol, rho, v, J = ins
    w = self_weight(prm.kid, vol[i], H[i])
    return (w, (w * v[i, 0], w * v[i, 1], w * v[i, 2]),
            (w * J[i, 0], w * J[i, 1], w * J[i, 2], w * J[i, 3], w * J[i, 4], w * J[i, 5],
             w * J[i, 6], w * J[i, 7], w * J[i, 8]))


@physics(inline="always")
def small_scale_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    x, H, vol, rho, v, J = ins
    w = neighbour_weight(kid, r2, vol[j], H[i])
    if w == 0.0:
        return acc
    s, sv, sJ = acc
    return (s + w, (sv[0] + w * v[j, 0], sv[1] + w * v[j, 1], sv[2] + w * v[j, 2]),
            (sJ[0] + w * J[j, 0], sJ[1] + w * J[j, 1], sJ[2] + w * J[j, 2],
             sJ[3] + w * J[j, 3], sJ[4] + w * J[j, 4], sJ[5] + w * J[j, 5],
             sJ[6] + w * J[j, 6], sJ[7] + w * J[j, 7], sJ[8] + w * J[j, 8]))


@physics
def small_scale_gradient(J, i, s, sJ):
    """J'_i = J_i - <J>_i (a 9-tuple)."""
    q = 1.0 / s
    return (J[i, 0] - q * sJ[0], J[i, 1] - q * sJ[1], J[i, 2] - q * sJ[2],
            J[i, 3] - q * sJ[3], J[i, 4] - q * sJ[4], J[i, 5] - q * sJ[5],
            J[i, 6] - q * sJ[6], J[i, 7] - q * sJ[7], J[i, 8] - q * sJ[8])


@physics
def small_scale_finish(acc, ins, outs, i, prm):
    """v'_i, eta'_i = sigma(J'_i) (C = prm.sfs_constant, Delta = 2 f H_i); eta_sfs_i = 0: the
    scheme's viscous operator carries no eddy viscosity with this model."""
    x, H, vol, rho, v, J = ins
    v_small, eta_model, eta_sfs = outs
    s, sv, sJ = acc
    q = 1.0 / s
    for c in range(3):
        v_small[i, c] = v[i, c] - q * sv[c]
    Jp = small_scale_gradient(J, i, s, sJ)
    eta_model[i] = sigma_viscosity(Jp, rho[i], filter_width(H[i], prm.filter_width),
                                   prm.sfs_constant)
    eta_sfs[i] = 0.0


# -- the force on the small scales ------------------------------------------------------------
@physics
def small_scale_side(ins, k, prm):
    """(H, V, v' (3), eta') of particle k."""
    x, H, vol, mass, v_small, eta_model = ins
    return H[k], vol[k], v_small[k, 0], v_small[k, 1], v_small[k, 2], eta_model[k]


@physics(inline="always")
def small_scale_force_pair(dx, dy, dz, r2, Sa, Sb, prm, kid):
    """a's share of the Monaghan-Cleary force on v' (b's: the negative)."""
    if r2 <= 0.0:
        return 0.0, 0.0, 0.0
    _, G = kernel_w_f_inv(kid, math.sqrt(r2), 2.0 / (Sa[0] + Sb[0]))
    pi = ((Sb[2] - Sa[2]) * dx + (Sb[3] - Sa[3]) * dy + (Sb[4] - Sa[4]) * dz) / r2
    coef = MONAGHAN_CLEARY_K * Sa[1] * Sb[1] * 0.5 * (Sa[5] + Sb[5]) * pi * G
    return coef * dx, coef * dy, coef * dz


@physics
def small_scale_force_finish(acc, ins, outs, i, prm):
    """force and acc += the model's force; eta_sfs_i = eta'_i (the time step's limit)."""
    x, H, vol, mass, v_small, eta_model = ins
    force, a, eta_sfs = outs
    add_force(force, a, i, acc, mass[i])
    eta_sfs[i] = eta_model[i]


_FILTER_READS = ("x", "H", "vol", "rho", "velocity", "J")
_FORCE_READS = ("x", "H", "vol", "mass", "v_small", "eta_model")
PASSES = (
    Pass("small_scales", _FILTER_READS, ("v_small", "eta_model", "eta_sfs"),
         neighbour_reads=("x", "vol", "velocity", "J"), init=small_scale_init,
         pair=small_scale_pair, finish=small_scale_finish, timer="sfs"),
    Pass("small_scale_force", _FORCE_READS, ("force", "acc", "eta_sfs"), shape=ANTISYMMETRIC,
         neighbour_reads=("x", "H", "vol", "v_small", "eta_model"), side=small_scale_side,
         init=zero_force_init, pair=small_scale_force_pair, finish=small_scale_force_finish,
         mirror="---", timer="sfs"),
)

#: The model's registration (sphles.sfs.register_sfs_model, which sphles.sfs calls: the
#: models do not import sphles.sfs, so that the registry and they form no import circle).
MODEL = model_spec(
    "high_pass_sigma", 1.35,
    "sigma (Nicoud et al. 2011) of J - <J>_K acting on v - <v>_K: the small-small "
    "variational-multiscale form (Hughes, Mazzei & Jansen 2000; Vreman 2003; Stolz, "
    "Schlatter & Kleiser 2005); docs/method.md section 5b",
    fields=(SMALL_SCALE_VELOCITY, MODEL_VISCOSITY), passes=PASSES,
    viscosity=("small_scales",), forces=("small_scale_force",),
    planar_note="sigma of the small-scale gradient vanishes identically for two-dimensional "
    "flows (sigma_3 = 0), so it would do nothing")
