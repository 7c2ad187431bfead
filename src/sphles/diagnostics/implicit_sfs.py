"""Implicit subfilter stress and the R-index (paper eqs. 4.6, 4.7; docs/method.md section 8).

    tau_imp_i = - sum_j (v_j - v_i)(v_j - v_i)^T W(r_ij, H_i) m_j                    (4.6)
    R_i       = |tau_imp_i|_F / (|tau_imp_i|_F + |rho_i v_i v_i^T|_F)                 (4.7)

The sum runs over the particles inside particle i's support (r_ij < H_i, W = 0 beyond);
the self term vanishes.  tau_imp is negative semi-definite (a negative sum of outer
products), Galilean invariant and zero for uniform motion.  |rho v v^T|_F = rho |v|^2, so
R_i / (1 - R_i) is the ratio of the implicit SFS to the convective stress; R lies in
[0, 1], with R = 0 where both vanish (fluid at rest).  R is not Galilean invariant (the
convective stress is not), as in the paper.

Symmetric tensors are stored as 6 components (xx, xy, xz, yy, yz, zz).  Eqs. (4.6, 4.7) hold
in 2-D as written: a planar kernel id (a planar run) gives the 2-D kernel and one layer of
neighbour cells, and only xx, xy, yy are non-zero (no z velocity differences).
"""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..jit import loop, physics
from ..kernels import kernel_dimension, kernel_w
from ..neighbours import neighbour_list, periodic_length
from ..physics.passes import separation

#: Names of the six stored components.
COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")


@physics
def implicit_sfs_pair(dvx, dvy, dvz, w, mj):
    """One term of eq. (4.6): -(v_j - v_i)(v_j - v_i)^T W(r_ij, H_i) m_j, as 6 components."""
    s = -w * mj
    return (s * dvx * dvx, s * dvx * dvy, s * dvx * dvz,
            s * dvy * dvy, s * dvy * dvz, s * dvz * dvz)


@physics
def frobenius_sym(xx, xy, xz, yy, yz, zz):
    """|T|_F of a symmetric 3x3 tensor from its 6 components."""
    return math.sqrt(xx * xx + yy * yy + zz * zz + 2.0 * (xy * xy + xz * xz + yz * yz))


@physics
def r_index(tau_norm, rho, v2):
    """R = |tau|_F / (|tau|_F + rho |v|^2) (eq. 4.7; |rho v v^T|_F = rho |v|^2); 0 if both
    vanish."""
    conv = rho * v2
    d = tau_norm + conv
    if d > 0.0:
        return tau_norm / d
    return 0.0


@loop
def _tau_loop(x, v, m, H, box, start, end, nbr, kid, tau):
    for i in prange(x.shape[0]):
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        hi = H[i]
        t0 = t1 = t2 = t3 = t4 = t5 = 0.0
        for k in range(start[i], end[i]):
            j = nbr[k]
            _, _, _, r2 = separation(x, i, j, box)
            if r2 < hi * hi:
                w = kernel_w(kid, math.sqrt(r2), hi)
                p = implicit_sfs_pair(v[j, 0] - vx, v[j, 1] - vy, v[j, 2] - vz, w, m[j])
                t0 += p[0]
                t1 += p[1]
                t2 += p[2]
                t3 += p[3]
                t4 += p[4]
                t5 += p[5]
        tau[i, 0] = t0
        tau[i, 1] = t1
        tau[i, 2] = t2
        tau[i, 3] = t3
        tau[i, 4] = t4
        tau[i, 5] = t5


def implicit_sfs(x, v, m, H, box, kid):
    """tau_imp (N, 6) of eq. (4.6) with W(r_ij, H_i), H the kernel support radius; the
    dimension is that of the kernel id ``kid``."""
    box = np.asarray(box, dtype=np.float64)
    dim = kernel_dimension(int(kid))
    x = np.ascontiguousarray(np.mod(np.asarray(x, np.float64), box))
    H = np.ascontiguousarray(H, dtype=np.float64)
    hmax = float(H.max())
    length = periodic_length(box, dim)
    if 2.0 * hmax >= length:
        raise ValueError(f"kernel support {hmax:.4g} exceeds half the box {length:.4g}")
    nl = neighbour_list(x, H, box, dimension=dim)
    tau = np.zeros((x.shape[0], 6))
    _tau_loop(x, np.ascontiguousarray(v, dtype=np.float64),
              np.ascontiguousarray(m, dtype=np.float64), H, box, nl.start, nl.end, nl.nbr,
              int(kid), tau)
    return tau


@loop
def _norm_r_loop(tau, rho, v, norm, R):
    for i in prange(tau.shape[0]):
        tn = frobenius_sym(tau[i, 0], tau[i, 1], tau[i, 2], tau[i, 3], tau[i, 4], tau[i, 5])
        norm[i] = tn
        R[i] = r_index(tn, rho[i], v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2])


def tau_norm_and_r(tau, rho, v):
    """(|tau_imp|_F, R) per particle (eq. 4.7)."""
    tau = np.ascontiguousarray(tau, dtype=np.float64)
    norm = np.empty(tau.shape[0])
    R = np.empty(tau.shape[0])
    _norm_r_loop(tau, np.ascontiguousarray(rho, dtype=np.float64),
                 np.ascontiguousarray(v, dtype=np.float64), norm, R)
    return norm, R


def full_tensor(tau):
    """(N, 3, 3) from the 6 stored components."""
    t = np.asarray(tau)
    out = np.empty((t.shape[0], 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = t[:, 0], t[:, 1], t[:, 2]
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = t[:, 1], t[:, 3], t[:, 4]
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = t[:, 2], t[:, 4], t[:, 5]
    return out
