"""Eddy-viscosity subfilter-stress models (paper eq. 4.4; docs/method.md section 5).

Every model has the signature ``model(J, rho, delta, C) -> eta_SFS`` with J the velocity
gradient as a row-major 9-tuple (J[3a+b] = dv_a/dx_b), rho the density, delta the filter
width and C the model constant.  The SFS stress is tau_SFS = eta_SFS (J + J^T - 2/3 tr J I),
added to the viscous face stress.
"""
import math

from ..jit import physics


@physics
def gram_invariants(J):
    """Invariants (I1, I2, I3) of G = J^T J: trace, second invariant, determinant."""
    j0, j1, j2, j3, j4, j5, j6, j7, j8 = J
    g00 = j0 * j0 + j3 * j3 + j6 * j6
    g11 = j1 * j1 + j4 * j4 + j7 * j7
    g22 = j2 * j2 + j5 * j5 + j8 * j8
    g01 = j0 * j1 + j3 * j4 + j6 * j7
    g02 = j0 * j2 + j3 * j5 + j6 * j8
    g12 = j1 * j2 + j4 * j5 + j7 * j8
    i1 = g00 + g11 + g22
    i2 = g00 * g11 + g00 * g22 + g11 * g22 - g01 * g01 - g02 * g02 - g12 * g12
    detj = j0 * (j4 * j8 - j5 * j7) - j1 * (j3 * j8 - j5 * j6) + j2 * (j3 * j7 - j4 * j6)
    return i1, i2, detj * detj


@physics
def det3(J):
    """Determinant of a row-major 3x3 9-tuple."""
    j0, j1, j2, j3, j4, j5, j6, j7, j8 = J
    return j0 * (j4 * j8 - j5 * j7) - j1 * (j3 * j8 - j5 * j6) + j2 * (j3 * j7 - j4 * j6)


@physics
def singular_values(J):
    """Singular values s1 >= s2 >= s3 >= 0 of J (Nicoud et al. 2011, appendix A).

    s1, s2 from the analytic eigenvalues of G = J^T J via its invariants (argument of the
    arccos clipped to [-1, 1]); s3 = |det J| / (s1 s2), which keeps its relative accuracy
    when the flow is nearly 2-D (the direct formula loses s3 by cancellation).
    """
    i1, i2, i3 = gram_invariants(J)
    if not (i1 > 0.0):
        return 0.0, 0.0, 0.0
    a1 = i1 * i1 / 9.0 - i2 / 3.0
    if a1 <= 1e-30 * i1 * i1:
        s = math.sqrt(i1 / 3.0)
        return s, s, s
    a2 = i1 * i1 * i1 / 27.0 - i1 * i2 / 6.0 + i3 / 2.0
    arg = a2 / (a1 * math.sqrt(a1))
    arg = min(1.0, max(-1.0, arg))
    a3 = math.acos(arg) / 3.0
    sq = 2.0 * math.sqrt(a1)
    l1 = i1 / 3.0 + sq * math.cos(a3)
    l2 = i1 / 3.0 - sq * math.cos(math.pi / 3.0 + a3)
    s1 = math.sqrt(max(l1, 0.0))
    s2 = math.sqrt(max(l2, 0.0))
    if s2 > s1:
        s1, s2 = s2, s1
    s3 = abs(det3(J)) / (s1 * s2) if s2 > 0.0 else 0.0
    s3 = min(s3, s2)
    return s1, s2, s3


@physics
def sigma_operator_jit(J):
    """D_sigma = s3 (s1 - s2)(s2 - s3) / s1^2 (Nicoud et al. 2011, eq. 10); 0 for J = 0."""
    s1, s2, s3 = singular_values(J)
    if not (s1 > 0.0):
        return 0.0
    return max(0.0, s3 * (s1 - s2) * (s2 - s3) / (s1 * s1))


@physics
def sigma_viscosity(J, rho, delta, C):
    """Sigma model (Nicoud et al. 2011; paper eq. 4.4): eta = rho (C Delta)^2 D_sigma,
    C_sigma = 1.35."""
    cd = C * delta
    return rho * cd * cd * sigma_operator_jit(J)


@physics
def strain_rate_squared(J):
    """S:S, S the symmetric part of J."""
    j0, j1, j2, j3, j4, j5, j6, j7, j8 = J
    s01 = 0.5 * (j1 + j3)
    s02 = 0.5 * (j2 + j6)
    s12 = 0.5 * (j5 + j7)
    return j0 * j0 + j4 * j4 + j8 * j8 + 2.0 * (s01 * s01 + s02 * s02 + s12 * s12)


@physics
def strain_rate_norm(J):
    """|S| = sqrt(2 S:S), S the symmetric part of J."""
    return math.sqrt(2.0 * strain_rate_squared(J))


@physics
def smagorinsky_viscosity(J, rho, delta, C):
    """Smagorinsky (1963) model: eta = rho (C_s Delta)^2 |S|, C_s = 0.17 (Lilly 1967)."""
    cd = C * delta
    return rho * cd * cd * strain_rate_norm(J)


@physics
def wale_viscosity(J, rho, delta, C):
    """WALE model (Nicoud & Ducros 1999, eq. 13): eta = rho (C_w Delta)^2
    (Sd:Sd)^(3/2) / ((S:S)^(5/2) + (Sd:Sd)^(5/4)), Sd the traceless symmetric part of J^2;
    C_w = 0.5 (their C_w^2 = 10.6 C_s^2 with C_s = 0.16-0.18 gives 0.52-0.59)."""
    j0, j1, j2, j3, j4, j5, j6, j7, j8 = J
    # g2 = J . J
    q0 = j0 * j0 + j1 * j3 + j2 * j6
    q1 = j0 * j1 + j1 * j4 + j2 * j7
    q2 = j0 * j2 + j1 * j5 + j2 * j8
    q3 = j3 * j0 + j4 * j3 + j5 * j6
    q4 = j3 * j1 + j4 * j4 + j5 * j7
    q5 = j3 * j2 + j4 * j5 + j5 * j8
    q6 = j6 * j0 + j7 * j3 + j8 * j6
    q7 = j6 * j1 + j7 * j4 + j8 * j7
    q8 = j6 * j2 + j7 * j5 + j8 * j8
    tr = (q0 + q4 + q8) / 3.0
    d00 = q0 - tr
    d11 = q4 - tr
    d22 = q8 - tr
    d01 = 0.5 * (q1 + q3)
    d02 = 0.5 * (q2 + q6)
    d12 = 0.5 * (q5 + q7)
    sdsd = d00 * d00 + d11 * d11 + d22 * d22 + 2.0 * (d01 * d01 + d02 * d02 + d12 * d12)
    ss = strain_rate_squared(J)
    den = ss ** 2.5 + sdsd ** 1.25
    if not (den > 0.0):
        return 0.0
    cd = C * delta
    return rho * cd * cd * sdsd ** 1.5 / den


@physics
def vreman_viscosity(J, rho, delta, C):
    """Vreman (2004) model: nu = c sqrt(B_beta / (alpha_ij alpha_ij)), alpha_ij = du_j/dx_i,
    beta_ij = Delta^2 alpha_mi alpha_mj, B_beta = b11 b22 - b12^2 + b11 b33 - b13^2
    + b22 b33 - b23^2; c = 2.5 C_s^2 = 0.07 (C_s = 0.17).  eta = rho nu."""
    # alpha[i][j] = d u_j / d x_i = J[3 j + i]
    a00, a01, a02 = J[0], J[3], J[6]
    a10, a11, a12 = J[1], J[4], J[7]
    a20, a21, a22 = J[2], J[5], J[8]
    aa = (a00 * a00 + a01 * a01 + a02 * a02 + a10 * a10 + a11 * a11 + a12 * a12
          + a20 * a20 + a21 * a21 + a22 * a22)
    if not (aa > 0.0):
        return 0.0
    d2 = delta * delta
    b11 = d2 * (a00 * a00 + a10 * a10 + a20 * a20)
    b22 = d2 * (a01 * a01 + a11 * a11 + a21 * a21)
    b33 = d2 * (a02 * a02 + a12 * a12 + a22 * a22)
    b12 = d2 * (a00 * a01 + a10 * a11 + a20 * a21)
    b13 = d2 * (a00 * a02 + a10 * a12 + a20 * a22)
    b23 = d2 * (a01 * a02 + a11 * a12 + a21 * a22)
    bb = b11 * b22 - b12 * b12 + b11 * b33 - b13 * b13 + b22 * b33 - b23 * b23
    return rho * C * math.sqrt(max(bb, 0.0) / aa)
