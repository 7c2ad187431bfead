"""Viscous (and eddy-viscous) face stress (paper eq. 3.6, 4.4; Hopkins 2016, MNRAS 466, 3387).

Velocity gradients J are 9-tuples in row-major order, J[3 a + b] = d v_a / d x_b.
"""
from ..jit import physics

#: Face combinations of the two particles' viscosities (``[scheme] viscosity_average``).
VISCOSITY_AVERAGES = {"arithmetic": 0, "harmonic": 1}


@physics
def face_viscosity(eta, eta_sfs_i, eta_sfs_j, mode):
    """Face viscosity eta_f from the physical viscosity eta and the particles' eddy viscosities.

    mode 0 (arithmetic, default): eta + (eta_sfs_i + eta_sfs_j)/2.
    mode 1 (harmonic): harmonic mean of the totals eta + eta_sfs (GIZMO's choice for
    physical viscosities; for constant eta without SFS both modes give eta).
    """
    if mode == 1:
        a = eta + eta_sfs_i
        b = eta + eta_sfs_j
        s = a + b
        if s <= 0.0:
            return 0.0
        return 2.0 * a * b / s
    return eta + 0.5 * (eta_sfs_i + eta_sfs_j)


@physics
def face_velocity_gradient(Ji, Jj, dvx, dvy, dvz, ex, ey, ez, r):
    """Face velocity gradient: the mean (J_i + J_j)/2 with its normal derivative replaced by
    the two-point difference (v_j - v_i)/r along e = x_ij/r.

    G = Gbar + ((v_j - v_i)/r - Gbar e) e^T.  The correction vanishes for fields up to
    quadratic order (both terms then equal the derivative at the midpoint), so it keeps the
    scheme consistent while coupling neighbours directly (it damps odd-even noise that
    averaged gradients cannot see) -- the role of the two-point HLL-type term in GIZMO.
    """
    g0 = 0.5 * (Ji[0] + Jj[0]); g1 = 0.5 * (Ji[1] + Jj[1]); g2 = 0.5 * (Ji[2] + Jj[2])
    g3 = 0.5 * (Ji[3] + Jj[3]); g4 = 0.5 * (Ji[4] + Jj[4]); g5 = 0.5 * (Ji[5] + Jj[5])
    g6 = 0.5 * (Ji[6] + Jj[6]); g7 = 0.5 * (Ji[7] + Jj[7]); g8 = 0.5 * (Ji[8] + Jj[8])
    rinv = 1.0 / r
    cx = dvx * rinv - (g0 * ex + g1 * ey + g2 * ez)
    cy = dvy * rinv - (g3 * ex + g4 * ey + g5 * ez)
    cz = dvz * rinv - (g6 * ex + g7 * ey + g8 * ez)
    return (g0 + cx * ex, g1 + cx * ey, g2 + cx * ez,
            g3 + cy * ex, g4 + cy * ey, g5 + cy * ez,
            g6 + cz * ex, g7 + cz * ey, g8 + cz * ez)


@physics
def deviatoric_stress(G, eta):
    """tau = eta (G + G^T - 2/3 tr(G) I) (paper eq. 3.6), as a symmetric 6-tuple."""
    tr3 = (G[0] + G[4] + G[8]) / 3.0
    return (eta * 2.0 * (G[0] - tr3), eta * (G[1] + G[3]), eta * (G[2] + G[6]),
            eta * 2.0 * (G[4] - tr3), eta * (G[5] + G[7]), eta * 2.0 * (G[8] - tr3))


@physics
def limit_viscous_force(Fx, Fy, Fz, dvx, dvy, dvz, delta2):
    """Remove the part of the pair force on i that would increase |v_j - v_i|.

    The force on i is F and on j is -F, so d|v_j - v_i|^2/dt = -2 (1/m_i + 1/m_j) F.dv and
    the pair's kinetic energy changes at the rate -F.dv.  If F.dv < 0 the component of F
    along dv is removed: F' = F - (F.dv) dv / (|dv|^2 + delta^2).  The tiny velocity scale
    delta (1e-8 c_s in the scheme) makes F' continuous at dv = 0, where the direction of
    dv is round-off; for |dv| >> delta the pair's energy can then rise at most at the rate
    |F.dv| delta^2/|dv|^2 (relative 1e-16 for |dv| = c_s).
    """
    fdv = Fx * dvx + Fy * dvy + Fz * dvz
    if fdv >= 0.0:
        return Fx, Fy, Fz
    s = fdv / (dvx * dvx + dvy * dvy + dvz * dvz + delta2)
    return Fx - s * dvx, Fy - s * dvy, Fz - s * dvz


@physics
def viscous_face_force(Ji, Jj, dvx, dvy, dvz, ex, ey, ez, r, eta_f, Ax, Ay, Az, limit, delta2):
    """Viscous momentum change rate of i from the face with j: +tau(G_face) . A_ij,
    optionally limited by :func:`limit_viscous_force`."""
    G = face_velocity_gradient(Ji, Jj, dvx, dvy, dvz, ex, ey, ez, r)
    t = deviatoric_stress(G, eta_f)
    Fx = t[0] * Ax + t[1] * Ay + t[2] * Az
    Fy = t[1] * Ax + t[3] * Ay + t[4] * Az
    Fz = t[2] * Ax + t[4] * Ay + t[5] * Az
    if limit:
        return limit_viscous_force(Fx, Fy, Fz, dvx, dvy, dvz, delta2)
    return Fx, Fy, Fz
