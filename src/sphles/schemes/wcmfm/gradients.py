"""Second-order MLS gradients and the two slope limiters of MFM.

Gradient (Hopkins 2015, eq. 7 with docs/method.md section 3):
    grad f_i = B_i sum_j W(r_ij, H_i) x_ij (f_j - f_i),
exact for linear fields on any particle arrangement.

Per-particle limiter (Hopkins 2015, App. B, eq. B1-B3) and pairwise face limiter (App. B,
eq. B4-B5), with the constants selected by ``slope_limiter_tolerance`` (docs/method.md section 3).
"""
import math

from ...jit import physics

#: Constants per slope_limiter_tolerance: (alpha factor, s for v and p, psi1, psi2).
#: Tolerance 0 doubles alpha and runs the pairwise limiter with psi1 = psi2 = 0 (each face
#: value clipped into [f_i, fbar] resp. [fbar, f_j], as GIZMO's SLOPE_LIMITER_TOLERANCE 0;
#: not first-order faces); 2 halves alpha; s for density is always 0.
LIMITER_CONSTANTS = {
    0: (2.0, 0.0, 0.0, 0.0),
    1: (1.0, 0.1, 0.5, 0.375),
    2: (0.5, 0.125, 0.75, 0.40),
}


@physics
def limiter_alpha(kappa, alpha_factor):
    """alpha = 0.25, raised to min(0.5, 0.25 + 0.25 (kappa - 100)/100) for kappa > 100,
    times the tolerance factor (docs/method.md section 3)."""
    a = 0.25
    if kappa > 100.0:
        a = min(0.5, 0.25 + 0.25 * (kappa - 100.0) / 100.0)
    return a * alpha_factor


@physics
def gradient_limiter_factor(gnorm, d_plus, d_minus, H, alpha, s):
    """beta = min(1, lim / (alpha H |grad f|)) with lim = min(a_small + s a_big, a_big).

    d_plus = max(0, max_j (f_j - f_i)) and d_minus = min(0, min_j (f_j - f_i)) over the
    neighbours with r < max(H_i, H_j).  Returns 1 when the gradient vanishes.
    """
    if gnorm <= 0.0:
        return 1.0
    return min(1.0, limiter_allowance(d_plus, d_minus, s) / (alpha * H * gnorm))


@physics
def limiter_allowance(d_plus, d_minus, s):
    """lim = min(a_small + s a_big, a_big), a_big/a_small the larger/smaller of |d+|, |d-|:
    the change the limited gradient may make over alpha H."""
    a_big = max(abs(d_plus), abs(d_minus))
    a_small = min(abs(d_plus), abs(d_minus))
    return min(a_small + s * a_big, a_big)


@physics
def positivity_factor(f, gnorm, d_minus, lim, d_max):
    """Factor <= 1 on the gradient of a positive quantity (rho, p) so that its linear
    extrapolation over the whole stencil (the largest neighbour distance d_max) stays above
    f_floor = min(f, max(0, min(f_min / 2, f - lim))), f_min = f + d_minus the smallest
    neighbour value: the positivity safeguard of GIZMO's per-particle limiter
    (docs/method.md section 3).  1 where the gradient or the stencil vanish."""
    if gnorm <= 0.0 or d_max <= 0.0:
        return 1.0
    f_floor = min(f, max(0.0, min(0.5 * (f + d_minus), f - lim)))
    return min(1.0, (f - f_floor) / (d_max * gnorm))


@physics
def _expand_bound(f, d1, upward, positive):
    """f + d1 (upward) or f - d1; for positive quantities (density, pressure) shrunk
    towards zero instead of crossing it.  Velocities are not sign-preserved: their sign
    depends on the frame, and the scheme must stay Galilean invariant."""
    g = f + d1 if upward else f - d1
    if not positive:
        return g
    if f > 0.0 and g <= 0.0:
        return f * f / (f + d1)
    if f < 0.0 and g >= 0.0:
        return f * f / (f - d1)
    return g


@physics(inline="always")
def pairwise_limit(fi, fj, face_i, face_j, psi1, psi2, positive):
    """Clip the two reconstructed face values of one field (Hopkins 2015, App. B).

    fi, fj: particle values; face_i, face_j: the linear extrapolations from i and from j.
    With D = |fi - fj|, f+ = max(fi,fj) + psi1 D and f- = min(fi,fj) - psi1 D (sign
    preserving), fbar = (fi + fj)/2: if fi < fj the i side is clipped to [f-, fbar + psi2 D]
    and the j side to [fbar - psi2 D, f+]; mirrored if fi > fj; both get fi if fi == fj.
    """
    if fi == fj:
        return fi, fi
    D = abs(fi - fj)
    d1 = psi1 * D
    d2 = psi2 * D
    fbar = 0.5 * (fi + fj)
    if fi < fj:
        f_minus = _expand_bound(fi, d1, False, positive)
        f_plus = _expand_bound(fj, d1, True, positive)
        li = min(max(face_i, f_minus), fbar + d2)
        lj = max(min(face_j, f_plus), fbar - d2)
    else:
        f_minus = _expand_bound(fj, d1, False, positive)
        f_plus = _expand_bound(fi, d1, True, positive)
        li = max(min(face_i, f_plus), fbar - d2)
        lj = min(max(face_j, f_minus), fbar + d2)
    return li, lj


@physics
def norm3(x, y, z):
    """Euclidean norm of a 3-vector."""
    return math.sqrt(x * x + y * y + z * z)
