"""Smoothing kernels W(r, H) with compact support radius H (W = 0 for r >= H), 3-D.

Every kernel is written as W = sigma / H^3 w(q), q = r / H, normalised so that its integral
over R^3 is 1.  dW/dr = sigma / H^4 w'(q).  The kernel diameter of the paper is D_K = 2 H.

References: cubic and quintic B-splines (Monaghan & Lattanzio 1985; Morris 1996), Wendland
C2/C4/C6 (Wendland 1995; Dehnen & Aly 2012, MNRAS 425, 1068, table 1), here rescaled to
support H.  Wendland C4 is the paper's default (Okraschevski et al. 2026, section 4).

A kernel is selected by an integer id (``KERNEL_IDS``) so compiled loops need no function
objects; the branch is perfectly predictable inside a pair loop.
"""
import math

from .jit import physics

CUBIC_SPLINE = 0
QUINTIC_SPLINE = 1
WENDLAND_C2 = 2
WENDLAND_C4 = 3
WENDLAND_C6 = 4

KERNEL_IDS = {
    "cubic_spline": CUBIC_SPLINE,
    "quintic_spline": QUINTIC_SPLINE,
    "wendland_c2": WENDLAND_C2,
    "wendland_c4": WENDLAND_C4,
    "wendland_c6": WENDLAND_C6,
}

#: Neighbour numbers N_ngb accepted per kernel (inclusive).  Below the lower bound the
#: MLS matrix E becomes ill-conditioned on disordered particles; above the upper bound the
#: splines suffer the pairing instability (Dehnen & Aly 2012) or the cost is unreasonable.
N_NGB_RANGE = {
    "cubic_spline": (16, 128),
    "quintic_spline": (32, 400),
    "wendland_c2": (32, 400),
    "wendland_c4": (64, 600),
    "wendland_c6": (96, 800),
}

_PI = math.pi


@physics
def kernel_wq(kid, q):
    """Dimensionless kernel sigma w(q) and its derivative sigma w'(q) for 0 <= q."""
    if q >= 1.0:
        return 0.0, 0.0
    if kid == WENDLAND_C4:
        # 495/(32 pi) (1-q)^6 (1 + 6q + 35/3 q^2)
        s = 495.0 / (32.0 * _PI)
        u = 1.0 - q
        u5 = u * u * u * u * u
        w = s * u5 * u * (1.0 + 6.0 * q + (35.0 / 3.0) * q * q)
        dw = -s * (56.0 / 3.0) * q * (1.0 + 5.0 * q) * u5
        return w, dw
    if kid == WENDLAND_C2:
        # 21/(2 pi) (1-q)^4 (1 + 4q)
        s = 21.0 / (2.0 * _PI)
        u = 1.0 - q
        u3 = u * u * u
        return s * u3 * u * (1.0 + 4.0 * q), -s * 20.0 * q * u3
    if kid == WENDLAND_C6:
        # 1365/(64 pi) (1-q)^8 (1 + 8q + 25 q^2 + 32 q^3)
        s = 1365.0 / (64.0 * _PI)
        u = 1.0 - q
        u7 = u * u * u * u * u * u * u
        w = s * u7 * u * (1.0 + 8.0 * q + 25.0 * q * q + 32.0 * q * q * q)
        dw = -s * 22.0 * q * (1.0 + 7.0 * q + 16.0 * q * q) * u7
        return w, dw
    if kid == CUBIC_SPLINE:
        # M4 B-spline with support H: 8/pi {1 - 6q^2 + 6q^3 (q < 1/2); 2 (1-q)^3}
        s = 8.0 / _PI
        if q < 0.5:
            return s * (1.0 - 6.0 * q * q + 6.0 * q * q * q), s * (-12.0 * q + 18.0 * q * q)
        u = 1.0 - q
        return s * 2.0 * u * u * u, -s * 6.0 * u * u
    if kid == QUINTIC_SPLINE:
        # M6 B-spline with support H (h = H/3): 9/(40 pi) [(3-3q)^5 - 6(2-3q)^5 + 15(1-3q)^5]_+
        s = 9.0 / (40.0 * _PI)
        a = 3.0 - 3.0 * q
        a4 = a * a * a * a
        w = a4 * a
        dw = -15.0 * a4
        if q < 2.0 / 3.0:
            b = 2.0 - 3.0 * q
            b4 = b * b * b * b
            w -= 6.0 * b4 * b
            dw += 90.0 * b4
        if q < 1.0 / 3.0:
            c = 1.0 - 3.0 * q
            c4 = c * c * c * c
            w += 15.0 * c4 * c
            dw -= 225.0 * c4
        return s * w, s * dw
    return math.nan, math.nan


@physics
def kernel_wq_f(kid, q):
    """(sigma w(q), -sigma w'(q) / q) for 0 < q: the kernel and its gradient factor, grad_i
    W_ij = -W'(r)/r x_ij (x_ij = x_j - x_i) needing -w'/q.  The Wendland kernels' w' carries
    the factor q, so their -w'/q is a polynomial (no division per pair, and finite at
    q -> 0); the splines divide.  w is kernel_wq's (bit for bit)."""
    w, dw = kernel_wq(kid, q)
    if q >= 1.0:
        return 0.0, 0.0
    u = 1.0 - q
    if kid == WENDLAND_C4:
        u5 = u * u * u * u * u
        return w, (495.0 / (32.0 * _PI)) * (56.0 / 3.0) * (1.0 + 5.0 * q) * u5
    if kid == WENDLAND_C2:
        return w, (21.0 / (2.0 * _PI)) * 20.0 * (u * u * u)
    if kid == WENDLAND_C6:
        u7 = u * u * u * u * u * u * u
        return w, (1365.0 / (64.0 * _PI)) * 22.0 * (1.0 + 7.0 * q + 16.0 * q * q) * u7
    return w, -dw / q


@physics
def kernel_w_f_inv(kid, r, hinv):
    """(W(r, H), F = -W'(r)/r) from hinv = 1/H, 0 < r: grad_i W_ij = F x_ij (x_ij = x_j -
    x_i), without the division by r that -W'/r costs for the Wendland kernels."""
    h3 = hinv * hinv * hinv
    w, f = kernel_wq_f(kid, r * hinv)
    return w * h3, f * (h3 * hinv * hinv)


@physics
def kernel_w(kid, r, H):
    """W(r, H) in 3-D."""
    w, _ = kernel_wq(kid, r / H)
    return w / (H * H * H)


@physics
def kernel_w_dw(kid, r, H):
    """(W(r, H), dW/dr(r, H)) in 3-D."""
    return kernel_w_dw_inv(kid, r, 1.0 / H)


@physics
def kernel_w_dw_inv(kid, r, hinv):
    """(W(r, H), dW/dr(r, H)) from hinv = 1/H: the pair loops take 1/H per particle
    (scheme field h_inv) instead of dividing per pair."""
    h3 = hinv * hinv * hinv
    w, dw = kernel_wq(kid, r * hinv)
    return w * h3, dw * h3 * hinv


@physics
def kernel_w_inv(kid, r, hinv):
    """W(r, H) from hinv = 1/H."""
    w, _ = kernel_wq(kid, r * hinv)
    return w * (hinv * hinv * hinv)


@physics
def kernel_w_dh(kid, r, H):
    """(W, dW/dH) in 3-D: dW/dH = -(3 W + r dW/dr) / H, used by the Newton H solve."""
    return kernel_w_dh_inv(kid, r, 1.0 / H)


@physics
def kernel_w_dh_inv(kid, r, hinv):
    """(W, dW/dH) from hinv = 1/H."""
    w, dwdr = kernel_w_dw_inv(kid, r, hinv)
    return w, -(3.0 * w + r * dwdr) * hinv


def kernel_id(name):
    """Integer id of a kernel name; raises ValueError naming the allowed names."""
    try:
        return KERNEL_IDS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; allowed: {', '.join(KERNEL_IDS)}") from None
