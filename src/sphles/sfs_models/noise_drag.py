"""The noise drag: sphles' own SFS model for SPH (docs/method.md section 5b;
docs/sfs_models.md).

The paper's implicit SFS (eq. 4.6) is built from the pair velocity differences v_j - v_i
(eq. 4.5).  Part of each difference is the resolved field's: to first order J x_ij.  What is
left,

    d_ij = (v_j - v_i) - (J_i + J_j)/2 . x_ij,

is what the particles' velocities do that no linear field can: the Lagrangian noise of fig. 1
(on a linear velocity field with an exact gradient d_ij = 0 on any arrangement; on a Fourier
mode of wavenumber k, |d_ij| = O((k r)^3) |v|).  The model damps exactly that, pair by pair:

    F_i = sum_j gamma_ij rho_ij V_i V_j W(r_ij, H_ij) d_ij,   gamma_i = C sqrt(e_i) / H_i,
    e_i = sum_j W(r_ij, H_i) V_j |d_ij|^2 / sum_j W(r_ij, H_i) V_j,

with gamma_ij, rho_ij, H_ij the pair means: a drag towards the partner's velocity less the
resolved part, at a rate set by the size of the residual itself (the trace of eq. 4.6 with
the resolved part removed, per unit density, is e_i; sqrt(e_i)/H_i is its eddy-turnover
rate at the kernel scale).  Each pair's force is computed once and shared with opposite
signs: momentum is conserved to round-off (the force is not central: angular momentum is
not conserved exactly).  Its work sum_i v_i . F_i = -sum_pairs k_ij (|d_ij|^2 +
d_ij . J_ij x_ij) is dissipative in the residual.  Why it should pass the paper's criterion
(fig. 1): it acts where d_ij is, i.e. at and below the kernel scale, and its rate and its
force vanish together on resolved fields (fourth order in k r for a mode).  Its time-step
limit gamma dt < 1 is not in dt: with C = 1 and |d| ~ 0.1 U, gamma dt ~ 1e-3 at 32^3.
"""
import math

from ..engine import ANTISYMMETRIC, Pass
from ..jit import physics
from ..kernels import kernel_w_inv
from ..physics.passes import row9
from .filters import MODEL_RATE, add_force, model_spec, neighbour_weight, zero_force_init


@physics
def linear_residual(dvx, dvy, dvz, Ja, Jb, dx, dy, dz):
    """d = dv - (Ja + Jb)/2 . x for 9-tuples Ja, Jb (J[3a+b] = dv_a/dx_b)."""
    rx = dvx - 0.5 * ((Ja[0] + Jb[0]) * dx + (Ja[1] + Jb[1]) * dy + (Ja[2] + Jb[2]) * dz)
    ry = dvy - 0.5 * ((Ja[3] + Jb[3]) * dx + (Ja[4] + Jb[4]) * dy + (Ja[5] + Jb[5]) * dz)
    rz = dvz - 0.5 * ((Ja[6] + Jb[6]) * dx + (Ja[7] + Jb[7]) * dy + (Ja[8] + Jb[8]) * dz)
    return rx, ry, rz


# -- the residual's size and the rate ------------------------------------------------------
@physics
def residual_init(ins, i, prm):
    """(sum W V |d|^2, sum W V) over the neighbours (i's own d is zero)."""
    return 0.0, 0.0


@physics(inline="always")
def residual_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    x, H, vol, v, J = ins
    w = neighbour_weight(kid, r2, vol[j], H[i])
    if w == 0.0:
        return acc
    d = linear_residual(v[j, 0] - v[i, 0], v[j, 1] - v[i, 1], v[j, 2] - v[i, 2],
                        row9(J, i), row9(J, j), dx, dy, dz)
    return acc[0] + w * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), acc[1] + w


@physics
def residual_finish(acc, ins, outs, i, prm):
    """gamma_i = C sqrt(e_i) / H_i."""
    x, H, vol, v, J = ins
    (rate,) = outs
    e = acc[0] / acc[1] if acc[1] > 0.0 else 0.0
    rate[i] = prm.sfs_constant * math.sqrt(e) / H[i]


# -- the drag -------------------------------------------------------------------------------
@physics
def drag_side(ins, k, prm):
    """(H, V, rho, gamma, v (3), J (9)) of particle k."""
    x, H, vol, rho, mass, v, J, rate = ins
    return (H[k], vol[k], rho[k], rate[k], v[k, 0], v[k, 1], v[k, 2],
            J[k, 0], J[k, 1], J[k, 2], J[k, 3], J[k, 4], J[k, 5], J[k, 6], J[k, 7], J[k, 8])


@physics(inline="always")
def drag_pair(dx, dy, dz, r2, Sa, Sb, prm, kid):
    """a's share gamma_ab rho_ab V_a V_b W_ab d_ab (b's: the negative)."""
    if r2 <= 0.0:
        return 0.0, 0.0, 0.0
    w = kernel_w_inv(kid, math.sqrt(r2), 2.0 / (Sa[0] + Sb[0]))
    if w == 0.0:
        return 0.0, 0.0, 0.0
    d = linear_residual(Sb[4] - Sa[4], Sb[5] - Sa[5], Sb[6] - Sa[6], Sa[7:16], Sb[7:16],
                        dx, dy, dz)
    k = 0.25 * (Sa[3] + Sb[3]) * (Sa[2] + Sb[2]) * Sa[1] * Sb[1] * w
    return k * d[0], k * d[1], k * d[2]


@physics
def drag_finish(acc, ins, outs, i, prm):
    x, H, vol, rho, mass, v, J, rate = ins
    force, a = outs
    add_force(force, a, i, acc, mass[i])


PASSES = (
    Pass("noise_residual", ("x", "H", "vol", "velocity", "J"), ("sfs_rate",),
         neighbour_reads=("x", "vol", "velocity", "J"), init=residual_init, pair=residual_pair,
         finish=residual_finish, timer="sfs"),
    Pass("noise_drag", ("x", "H", "vol", "rho", "mass", "velocity", "J", "sfs_rate"),
         ("force", "acc"), shape=ANTISYMMETRIC,
         neighbour_reads=("x", "H", "vol", "rho", "velocity", "J", "sfs_rate"),
         side=drag_side, init=zero_force_init, pair=drag_pair, finish=drag_finish, mirror="---",
         timer="sfs"),
)

#: The model's registration (sphles.sfs.register_sfs_model, which sphles.sfs calls: the
#: models do not import sphles.sfs, so that the registry and they form no import circle).
MODEL = model_spec(
    "noise_drag", 1.0,
    "sphles' own (docs/method.md section 5b): a pairwise drag on the part of the pair "
    "velocity difference (paper eq. 4.5) that the resolved linear field does not explain, "
    "at the rate sqrt(e)/H of that residual (eq. 4.6 without its resolved part)",
    fields=(MODEL_RATE,), passes=PASSES, viscosity=("noise_residual",), forces=("noise_drag",))
