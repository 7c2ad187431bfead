"""WCMFM's geometry: the H solve's neighbour number and Newton step, the effective faces and
their closure (Hopkins 2015, MNRAS 450, 53, section 2; docs/method.md sections 1-2).

Notation: x_ij = x_j - x_i (minimum image), H_i the kernel support radius, n_i = sum_j
W(r_ij, H_i) (self term included), V_i = 1/n_i, E_i = sum_{j!=i} W(r_ij, H_i) x_ij x_ij^T,
B_i = E_i^-1 (:func:`sphles.physics.geometry.mls_inverse`) and
A_ij = V_i W(r_ij, H_i) B_i x_ij + V_j W(r_ij, H_j) B_j x_ij  (Hopkins 2015, eq. 18).
"""
import math

from ...jit import physics
from ...kernels import PLANAR, kernel_w_dw_inv
from ...physics.geometry import FOUR_PI_3, sym3_apply


@physics
def effective_neighbour_number(H, n, kid):
    """N_eff = (4 pi / 3) H^3 n (pi H^2 n in 2-D, kernel id ``kid``): the neighbour number the
    H solve drives to N_ngb."""
    if kid >= PLANAR:
        return math.pi * H * H * n
    return FOUR_PI_3 * H * H * H * n


@physics
def smoothing_length_update(H, n, dn_dH, n_ngb, lo, hi, kid):
    """One safeguarded Newton step for (4 pi/3) H^3 n(H) = N_ngb (pi H^2 n(H) in 2-D).

    Returns (H_new, lo, hi): the bracket [lo, hi] is tightened by the sign of the residual;
    the Newton step (in H, limited to a factor of 1.5 either way) is replaced by bisection
    (geometric mean) when it leaves the bracket.  ``hi <= 0`` means "no upper bound yet".
    """
    neff = effective_neighbour_number(H, n, kid)
    err = neff - n_ngb
    if err < 0.0:
        lo = H
    else:
        hi = H
    if kid >= PLANAR:
        dneff = math.pi * H * (2.0 * n + H * dn_dH)
    else:
        dneff = FOUR_PI_3 * H * H * (3.0 * n + H * dn_dH)
    if dneff > 0.0 and math.isfinite(dneff):
        Hn = H - err / dneff
    else:
        Hn = -1.0
    Hn = min(max(Hn, H / 1.5), H * 1.5)
    if Hn <= lo or (hi > 0.0 and Hn >= hi):
        if hi <= 0.0:
            Hn = 1.26 * H
        elif lo <= 0.0:
            Hn = H / 1.26
        else:
            Hn = math.sqrt(lo * hi)
    return Hn, lo, hi


@physics
def pair_face_area(kid, dx, dy, dz, r, Vi, Hi, hinv_i, Bi, Vj, Hj, hinv_j, Bj):
    """A_ij (:func:`face_area`) with each particle's kernel term W(r, H), dW/dr evaluated
    where r < H (zero beyond its support); hinv = 1/H."""
    Wi = 0.0
    dWi = 0.0
    Wj = 0.0
    dWj = 0.0
    if r < Hi:
        Wi, dWi = kernel_w_dw_inv(kid, r, hinv_i)
    if r < Hj:
        Wj, dWj = kernel_w_dw_inv(kid, r, hinv_j)
    return face_area(dx, dy, dz, r, Vi, Wi, dWi, Bi, Vj, Wj, dWj, Bj)


@physics
def face_area(dx, dy, dz, r, Vi, Wi, dWi, Bi, Vj, Wj, dWj, Bj):
    """Effective face area vector A_ij from i towards j (Hopkins 2015, eq. 18).

    A_ij = (V_i W(r, H_i) B_i + V_j W(r, H_j) B_j) x_ij with x_ij = (dx, dy, dz) = x_j - x_i.
    Falls back to the SPH-like face -(V_i^2 dW_i/dr + V_j^2 dW_j/dr) x_ij / r when
    A_ij . x_ij < 0 (docs/method.md section 2).  Swapping (i, j) and negating x_ij gives -A_ij
    bit for bit: every operation is symmetric in the two particles' terms.
    """
    ax, ay, az = sym3_apply(Bi, dx, dy, dz)
    bx, by, bz = sym3_apply(Bj, dx, dy, dz)
    si = Vi * Wi
    sj = Vj * Wj
    Ax = si * ax + sj * bx
    Ay = si * ay + sj * by
    Az = si * az + sj * bz
    if Ax * dx + Ay * dy + Az * dz < 0.0:
        s = -(Vi * Vi * dWi + Vj * Vj * dWj) / r
        Ax = s * dx
        Ay = s * dy
        Az = s * dz
    return Ax, Ay, Az


#: Condition number above which the H solve asks for more neighbours (GIZMO's
#: CONDITION_NUMBER_DANGER; the regularisation threshold KAPPA_MAX is ten times it).
KAPPA_DANGER = 1.0e3
#: Face closure error above which the H solve asks for more neighbours.
FCE_MORE_NEIGHBOURS = 0.35
#: Face closure error (mean of the pair's) above which a face is reconstructed first order.
FCE_LEAKY_FACE = 1.0


@physics
def face_closure_error(B, sx, E, kid):
    """Dimensionless face closure error of particle i (docs/method.md section 2):
    FCE = sum_k |(B_i s_i)_k| / (D^2 tr E_i), s_i = sum_j W(r_ij, H_i) x_ij, D the dimension
    of kernel id ``kid``.  2 V_i B_i s_i is
    the sum of i's one-sided face areas; FCE compares its mean component with the 2 D faces
    of a cell of size dx^2 = V_i tr E_i.  Zero on a regular lattice."""
    tr = E[0] + E[3] + E[5]
    if not (tr > 0.0):
        return 0.0
    qx = B[0] * sx[0] + B[1] * sx[1] + B[2] * sx[2]
    qy = B[1] * sx[0] + B[3] * sx[1] + B[4] * sx[2]
    qz = B[2] * sx[0] + B[4] * sx[1] + B[5] * sx[2]
    if kid >= PLANAR:
        return (abs(qx) + abs(qy) + abs(qz)) / (4.0 * tr)
    return (abs(qx) + abs(qy) + abs(qz)) / (9.0 * tr)


@physics
def neighbour_factor(kappa, fce):
    """Factor (1 to 2) on N_ngb for particle i's next H solve: sqrt(1 + (kappa - kappa_0) /
    KAPPA_DANGER) above kappa_0 = KAPPA_DANGER / 10, and at least FCE / FCE_MORE_NEIGHBOURS
    when the face closure error exceeds FCE_MORE_NEIGHBOURS (GIZMO's safeguards for
    ill-conditioned or leaky neighbourhoods; docs/method.md section 1)."""
    f = 1.0
    k0 = 0.1 * KAPPA_DANGER
    if kappa > k0:
        f = math.sqrt(1.0 + (kappa - k0) / KAPPA_DANGER)
    if fce > FCE_MORE_NEIGHBOURS:
        f = max(f, fce / FCE_MORE_NEIGHBOURS)
    return min(f, 2.0)


