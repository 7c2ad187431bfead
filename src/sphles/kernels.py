"""Smoothing kernels W(r, H) with compact support radius H (W = 0 for r >= H), in 3-D and 2-D.

Every kernel is written as W = sigma_d / H^d w(q), q = r / H, normalised so that its integral
over R^d is 1 (d = 3, or 2 for a planar run, docs/method.md section 7b).  dW/dr = sigma_d /
H^(d+1) w'(q).  The kernel diameter of the paper is D_K = 2 H.

References: cubic and quintic B-splines (Monaghan & Lattanzio 1985; Morris 1996), Wendland
C2/C4/C6 (Wendland 1995; Dehnen & Aly 2012, MNRAS 425, 1068, table 1), here rescaled to
support H.  Wendland C4 is the paper's default (Okraschevski et al. 2026, section 4).

A kernel is selected by an integer id (``KERNEL_IDS``) so compiled loops need no function
objects; the branch is perfectly predictable inside a pair loop.  The id carries the spatial
dimension too: ``kernel_id(name, 2)`` is the 3-D id plus :data:`PLANAR`, so every pass
function that evaluates a kernel (and reads the dimension with :func:`kernel_dimension`) is
compiled for its dimension, with no argument of its own for it.

2-D normalisations sigma_2 (support H): Wendland C2 7/pi, C4 9/pi, C6 78/(7 pi) (Dehnen &
Aly 2012, table 1, rescaled to support H); cubic spline 40/(7 pi), quintic spline 63/(478
pi) (Monaghan & Lattanzio 1985 and Morris 1996 with h = H/2, H/3).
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

#: Added to a kernel's id for the 2-D normalisation (kernel_id(name, 2)).
PLANAR = 8

_PI = math.pi


@physics
def kernel_dimension(kid):
    """The spatial dimension d of kernel id ``kid``: 2 for a planar id, else 3."""
    return 2 if kid >= PLANAR else 3


@physics
def kernel_base(kid):
    """The kernel of ``kid`` without its dimension (the 3-D id)."""
    return kid - PLANAR if kid >= PLANAR else kid


@physics
def dimension_power(hinv, kid):
    """hinv^d: the factor 1/H^d of W's normalisation."""
    if kid >= PLANAR:
        return hinv * hinv
    return hinv * hinv * hinv


@physics
def kernel_wq(kid, q):
    """Dimensionless kernel sigma w(q) and its derivative sigma w'(q) for 0 <= q."""
    if q >= 1.0:
        return 0.0, 0.0
    planar = kid >= PLANAR
    base = kernel_base(kid)
    if base == WENDLAND_C4:
        # 495/(32 pi) (1-q)^6 (1 + 6q + 35/3 q^2); 2-D 9/pi
        s = 9.0 / _PI if planar else 495.0 / (32.0 * _PI)
        u = 1.0 - q
        u5 = u * u * u * u * u
        w = s * u5 * u * (1.0 + 6.0 * q + (35.0 / 3.0) * q * q)
        dw = -s * (56.0 / 3.0) * q * (1.0 + 5.0 * q) * u5
        return w, dw
    if base == WENDLAND_C2:
        # 21/(2 pi) (1-q)^4 (1 + 4q); 2-D 7/pi
        s = 7.0 / _PI if planar else 21.0 / (2.0 * _PI)
        u = 1.0 - q
        u3 = u * u * u
        return s * u3 * u * (1.0 + 4.0 * q), -s * 20.0 * q * u3
    if base == WENDLAND_C6:
        # 1365/(64 pi) (1-q)^8 (1 + 8q + 25 q^2 + 32 q^3); 2-D 78/(7 pi)
        s = 78.0 / (7.0 * _PI) if planar else 1365.0 / (64.0 * _PI)
        u = 1.0 - q
        u7 = u * u * u * u * u * u * u
        w = s * u7 * u * (1.0 + 8.0 * q + 25.0 * q * q + 32.0 * q * q * q)
        dw = -s * 22.0 * q * (1.0 + 7.0 * q + 16.0 * q * q) * u7
        return w, dw
    if base == CUBIC_SPLINE:
        # M4 B-spline with support H: 8/pi {1 - 6q^2 + 6q^3 (q < 1/2); 2 (1-q)^3}; 2-D 40/(7 pi)
        s = 40.0 / (7.0 * _PI) if planar else 8.0 / _PI
        if q < 0.5:
            return s * (1.0 - 6.0 * q * q + 6.0 * q * q * q), s * (-12.0 * q + 18.0 * q * q)
        u = 1.0 - q
        return s * 2.0 * u * u * u, -s * 6.0 * u * u
    if base == QUINTIC_SPLINE:
        # M6 B-spline with support H (h = H/3): 9/(40 pi) [(3-3q)^5 - 6(2-3q)^5 + 15(1-3q)^5]_+;
        # 2-D 63/(478 pi)
        s = 63.0 / (478.0 * _PI) if planar else 9.0 / (40.0 * _PI)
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
    planar = kid >= PLANAR
    base = kernel_base(kid)
    if base == WENDLAND_C4:
        u5 = u * u * u * u * u
        s = 9.0 / _PI if planar else 495.0 / (32.0 * _PI)
        return w, s * (56.0 / 3.0) * (1.0 + 5.0 * q) * u5
    if base == WENDLAND_C2:
        s = 7.0 / _PI if planar else 21.0 / (2.0 * _PI)
        return w, s * 20.0 * (u * u * u)
    if base == WENDLAND_C6:
        u7 = u * u * u * u * u * u * u
        s = 78.0 / (7.0 * _PI) if planar else 1365.0 / (64.0 * _PI)
        return w, s * 22.0 * (1.0 + 7.0 * q + 16.0 * q * q) * u7
    return w, -dw / q


@physics
def kernel_w_f_inv(kid, r, hinv):
    """(W(r, H), F = -W'(r)/r) from hinv = 1/H, 0 < r: grad_i W_ij = F x_ij (x_ij = x_j -
    x_i), without the division by r that -W'/r costs for the Wendland kernels."""
    h3 = dimension_power(hinv, kid)
    w, f = kernel_wq_f(kid, r * hinv)
    return w * h3, f * (h3 * hinv * hinv)


@physics
def kernel_w(kid, r, H):
    """W(r, H)."""
    w, _ = kernel_wq(kid, r / H)
    if kid >= PLANAR:
        return w / (H * H)
    return w / (H * H * H)


@physics
def kernel_w_dw(kid, r, H):
    """(W(r, H), dW/dr(r, H))."""
    return kernel_w_dw_inv(kid, r, 1.0 / H)


@physics
def kernel_w_dw_inv(kid, r, hinv):
    """(W(r, H), dW/dr(r, H)) from hinv = 1/H: the pair loops take 1/H per particle
    (scheme field h_inv) instead of dividing per pair."""
    h3 = dimension_power(hinv, kid)
    w, dw = kernel_wq(kid, r * hinv)
    return w * h3, dw * h3 * hinv


@physics
def kernel_w_inv(kid, r, hinv):
    """W(r, H) from hinv = 1/H."""
    w, _ = kernel_wq(kid, r * hinv)
    return w * dimension_power(hinv, kid)


@physics
def kernel_w_dh(kid, r, H):
    """(W, dW/dH): dW/dH = -(d W + r dW/dr) / H, used by the Newton H solve."""
    return kernel_w_dh_inv(kid, r, 1.0 / H)


@physics
def kernel_w_dh_inv(kid, r, hinv):
    """(W, dW/dH) from hinv = 1/H."""
    w, dwdr = kernel_w_dw_inv(kid, r, hinv)
    d = 2.0 if kid >= PLANAR else 3.0
    return w, -(d * w + r * dwdr) * hinv


def kernel_id(name, dimension=3):
    """Integer id of a kernel name in ``dimension`` (3, or 2: the id plus PLANAR); raises
    ValueError naming the allowed names."""
    if dimension not in (2, 3):
        raise ValueError(f"dimension {dimension!r}: expected 2 or 3")
    try:
        return KERNEL_IDS[name] + (PLANAR if dimension == 2 else 0)
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; allowed: {', '.join(KERNEL_IDS)}") from None


def planar_neighbour_number(n_ngb_3d):
    """The 2-D counterpart of a 3-D neighbour number by the kernel's support: the N_2 =
    pi (H/dx)^2 of the H/dx at which N_ngb = (4 pi/3) (H/dx)^3 (30.70 for 128)."""
    return math.pi * (3.0 * n_ngb_3d / (4.0 * math.pi)) ** (2.0 / 3.0)


def neighbour_number_range(kernel, dimension=3):
    """The accepted N_ngb of ``kernel`` in ``dimension`` (the 2-D bounds are the planar
    counterparts of N_NGB_RANGE's)."""
    lo, hi = N_NGB_RANGE[kernel]
    if dimension == 2:
        return round(planar_neighbour_number(lo), 1), round(planar_neighbour_number(hi), 1)
    return lo, hi
