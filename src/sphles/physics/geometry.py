"""Geometry every scheme uses: the periodic minimum image and the moving-least-squares
(renormalisation) matrices, E_i = sum_j w_ij x_ij x_ij^T and its safeguarded inverse B_i =
E_i^-1 (WCMFM's MLS gradients and faces, docs/method.md section 2; delta+-SPH's
renormalisation L_i, section 6d).  WCMFM's H solve and effective faces are in
:mod:`sphles.schemes.wcmfm.geometry`.

Symmetric 3x3 matrices are 6-tuples (xx, xy, xz, yy, yz, zz).  In a planar (2-D) run the z
row and column of E are zero: :func:`mls_inverse_for` inverts its 2x2 block
(:func:`mls_inverse_planar`) and leaves B's z row and column zero.
"""
import math

from ..jit import physics
from ..kernels import PLANAR

#: Largest condition number accepted for E before it is regularised (docs/method.md section 2).
KAPPA_MAX = 1.0e4
#: 4 pi / 3
FOUR_PI_3 = 4.0 * math.pi / 3.0


@physics
def minimum_image(d, box):
    """Wrap a coordinate difference into [-box/2, box/2] (periodic minimum image).

    Antisymmetric bit for bit: minimum_image(-d) == -minimum_image(d), because negation is
    exact and IEEE rounding is symmetric.
    """
    if d > 0.5 * box:
        return d - box
    if d < -0.5 * box:
        return d + box
    return d


@physics
def particle_spacing(vol, kid):
    """dx_i = V_i^(1/d), d the dimension of kernel id ``kid`` (V_i an area in 2-D): the
    spacing of the time step and of delta+-SPH's anti-clustering weight."""
    if kid >= PLANAR:
        return math.sqrt(vol)
    return vol ** (1.0 / 3.0)


@physics
def sym3_det(a, b, c, d, e, f):
    """Determinant of the symmetric matrix [[a,b,c],[b,d,e],[c,e,f]]."""
    return a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d)


@physics
def sym3_inverse(a, b, c, d, e, f):
    """Inverse of a symmetric 3x3 matrix by cofactors; returns a 6-tuple (NaN if singular)."""
    det = sym3_det(a, b, c, d, e, f)
    inv = 1.0 / det
    return ((d * f - e * e) * inv, (c * e - b * f) * inv, (b * e - c * d) * inv,
            (a * f - c * c) * inv, (b * c - a * e) * inv, (a * d - b * b) * inv)


@physics
def sym3_frobenius(m):
    """Frobenius norm of a symmetric 3x3 matrix given as a 6-tuple."""
    return math.sqrt(m[0] * m[0] + m[3] * m[3] + m[5] * m[5]
                     + 2.0 * (m[1] * m[1] + m[2] * m[2] + m[4] * m[4]))


@physics
def mls_inverse(E):
    """B = E^-1 with the conditioning safeguard of docs/method.md section 2.

    kappa = max(1, ||E||_F ||E^-1||_F / 3).  If kappa > 1e4 (or E is singular), add eps I with
    eps = 1.05 tr(E) / (3 1e4), growing eps by 1.2x until kappa < 1e4.  Returns (B, kappa),
    kappa being the condition number of the matrix actually inverted.
    """
    a, b, c, d, e, f = E
    nE = sym3_frobenius(E)
    B = sym3_inverse(a, b, c, d, e, f)
    kappa = nE * sym3_frobenius(B) / 3.0
    if math.isfinite(kappa) and kappa <= KAPPA_MAX:
        return B, max(1.0, kappa)
    tr = a + d + f
    eps = 1.05 * tr / (3.0 * KAPPA_MAX)
    if not (eps > 0.0):
        eps = 1.0e-300 + abs(tr) + nE  # degenerate E (no neighbours): any positive shift
    for _ in range(200):
        Er = (a + eps, b, c, d + eps, e, f + eps)
        B = sym3_inverse(Er[0], b, c, Er[3], e, Er[5])
        kappa = sym3_frobenius(Er) * sym3_frobenius(B) / 3.0
        if math.isfinite(kappa) and kappa < KAPPA_MAX:
            break
        eps *= 1.2
    return B, max(1.0, kappa)


@physics
def _planar_inverse(a, b, d):
    """Inverse (xx, xy, yy) of the symmetric 2x2 matrix [[a, b], [b, d]] and its condition
    number ||E||_F ||E^-1||_F / 2 (NaN if singular)."""
    inv = 1.0 / (a * d - b * b)
    B0 = d * inv
    B1 = -b * inv
    B3 = a * inv
    kappa = (math.sqrt(a * a + d * d + 2.0 * b * b)
             * math.sqrt(B0 * B0 + B3 * B3 + 2.0 * B1 * B1) / 2.0)
    return B0, B1, B3, kappa


@physics
def mls_inverse_planar(E):
    """B = E^-1 of the 2x2 block (xx, xy, yy) of E with the safeguard of :func:`mls_inverse`
    in two dimensions: kappa = max(1, ||E||_F ||E^-1||_F / 2), eps = 1.05 tr(E) / (2 1e4);
    the z row and column of B are zero."""
    a = E[0]
    b = E[1]
    d = E[3]
    B0, B1, B3, kappa = _planar_inverse(a, b, d)
    if not (math.isfinite(kappa) and kappa <= KAPPA_MAX):
        tr = a + d
        eps = 1.05 * tr / (2.0 * KAPPA_MAX)
        if not (eps > 0.0):
            eps = 1.0e-300 + abs(tr) + math.sqrt(a * a + d * d + 2.0 * b * b)
        for _ in range(200):
            B0, B1, B3, kappa = _planar_inverse(a + eps, b, d + eps)
            if math.isfinite(kappa) and kappa < KAPPA_MAX:
                break
            eps *= 1.2
    return (B0, B1, 0.0, B3, 0.0, 0.0), max(1.0, kappa)


@physics
def mls_inverse_for(kid, E):
    """:func:`mls_inverse` of the dimension of kernel id ``kid`` (kernels.kernel_dimension)."""
    if kid >= PLANAR:
        return mls_inverse_planar(E)
    return mls_inverse(E)


@physics
def sym3_apply(B, x, y, z):
    """B . (x, y, z) for a symmetric 6-tuple B."""
    return (B[0] * x + B[1] * y + B[2] * z,
            B[1] * x + B[3] * y + B[4] * z,
            B[2] * x + B[4] * y + B[5] * z)


@physics
def mls_apply(B, s):
    """B s for the symmetric 6-tuple B: grad f = B sum_j W x_ij (f_j - f_i) (Hopkins 2015,
    eq. 7)."""
    return (B[0] * s[0] + B[1] * s[1] + B[2] * s[2],
            B[1] * s[0] + B[3] * s[1] + B[4] * s[2],
            B[2] * s[0] + B[4] * s[1] + B[5] * s[2])
