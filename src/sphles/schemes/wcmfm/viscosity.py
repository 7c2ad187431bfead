"""Viscous (and eddy-viscous) face stress (paper eq. 3.6, 4.4; Hopkins 2016, MNRAS 466, 3387).

Velocity gradients J are 9-tuples in row-major order, J[3 a + b] = d v_a / d x_b.
"""
import math

from ...jit import physics
from ...physics.geometry import sym3_apply    # tau . A for the symmetric 6-tuple tau

#: Face combinations of the two particles' viscosities (``[scheme] viscosity_average``).
VISCOSITY_AVERAGES = {"arithmetic": 0, "harmonic": 1}

#: Viscous pair-force limiters (``[scheme] viscous_limiter``): none; "energy" (the two-point
#: corrected face gradient, limited by :func:`limit_viscous_force`); "gizmo" (the mean face
#: gradient with GIZMO's HLL-type and work limiters, :func:`gizmo_viscous_face_force`);
#: "gizmo_lab" (the same and GIZMO's lab-frame cap :func:`lab_frame_cap`, not Galilean
#: invariant; docs/gizmo_parity.md).
VISC_NONE, VISC_ENERGY, VISC_GIZMO, VISC_GIZMO_LAB = 0, 1, 2, 3
VISCOUS_LIMITERS = {"none": VISC_NONE, "energy": VISC_ENERGY, "gizmo": VISC_GIZMO,
                    "gizmo_lab": VISC_GIZMO_LAB}

#: Constants of the GIZMO-type limiter (docs/method.md section 5).
HLL_CAP = 0.1            # |HLL term| <= HLL_CAP p_tot
HLL_CAP_OPPOSED = 0.03   # ... <= HLL_CAP_OPPOSED p_tot where it opposes the mean-gradient flux
HLL_CAP_ALIGNED = 0.009  # ... <= max(|F|/2, HLL_CAP_ALIGNED p_tot) where it is aligned with it
OVERSHOOT = 0.005        # a component against a two-point flux larger than OVERSHOOT |F| is dropped
WORK_ROUND_OFF = 1e-8    # relative size of F.dv below which the work test treats it as zero
DV_FLOOR = 1e-8          # |dv| / c_s below which the work test is skipped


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
    """Viscous momentum change rate of i from the face with j: +tau(G_face) . A_ij with the
    two-point corrected face gradient, limited by :func:`limit_viscous_force` unless
    ``limit`` is VISC_NONE."""
    G = face_velocity_gradient(Ji, Jj, dvx, dvy, dvz, ex, ey, ez, r)
    Fx, Fy, Fz = sym3_apply(deviatoric_stress(G, eta_f), Ax, Ay, Az)
    if limit != VISC_NONE:
        return limit_viscous_force(Fx, Fy, Fz, dvx, dvy, dvz, delta2)
    return Fx, Fy, Fz


@physics
def mean_gradient(Ji, Jj):
    """(J_i + J_j)/2."""
    return (0.5 * (Ji[0] + Jj[0]), 0.5 * (Ji[1] + Jj[1]), 0.5 * (Ji[2] + Jj[2]),
            0.5 * (Ji[3] + Jj[3]), 0.5 * (Ji[4] + Jj[4]), 0.5 * (Ji[5] + Jj[5]),
            0.5 * (Ji[6] + Jj[6]), 0.5 * (Ji[7] + Jj[7]), 0.5 * (Ji[8] + Jj[8]))


@physics
def two_point_velocity(dvx, dvy, dvz, dx, dy, dz, rinv, nx, ny, nz):
    """u = [dv (x.n) + x (dv.n) - 2/3 (dv.x) n] / r, the velocity jump that the two-point
    deviatoric stress eta (dv x^T + x dv^T - 2/3 (dv.x) I) / r^2 puts through the face:
    its force on i is eta |A| u / r (dv = v_j - v_i, x = x_j - x_i, n = A/|A|, rinv = 1/r)."""
    xn = dx * nx + dy * ny + dz * nz
    dn = dvx * nx + dvy * ny + dvz * nz
    dx2 = (2.0 / 3.0) * (dvx * dx + dvy * dy + dvz * dz)
    return ((dvx * xn + dx * dn - dx2 * nx) * rinv, (dvy * xn + dy * dn - dx2 * ny) * rinv,
            (dvz * xn + dz * dn - dx2 * nz) * rinv)


@physics
def hll_viscous_weight(v_hll, rho_f, r, eta_f):
    """k = (0.2 + K)/(0.2 + K + K^2), K = v_hll rho_f r / eta_f the face Reynolds number of
    the signal speed: the HLL-type term 2 k rho_f v_hll |A| u is the two-point viscous flux
    eta |A| 2u / r for K -> 0 and falls off as 1/K for K >> 1.  Evaluated with one
    division, as (0.2 eta + X) eta / ((0.2 eta + X) eta + X^2), X = v_hll rho_f r."""
    X = v_hll * rho_f * r
    a = (0.2 * eta_f + X) * eta_f
    return a / (a + X * X)


@physics
def minmod(a, b):
    """The smaller in magnitude of a and b if they have the same sign, else 0."""
    if a * b <= 0.0:
        return 0.0
    if abs(a) < abs(b):
        return a
    return b


@physics
def gizmo_limit_component(F, hll, F_dir, p_tot):
    """One component of the GIZMO-type limited viscous force from the mean-gradient force F,
    the HLL-type term hll, the two-point force F_dir and the momentum scale p_tot.

    hll is capped at HLL_CAP p_tot, then at HLL_CAP_OPPOSED p_tot if it opposes F or at
    max(|F|/2, HLL_CAP_ALIGNED p_tot) if not; F' = minmod(F, F + hll), so the HLL term can
    only shrink (or cancel) a mean-gradient flux that disagrees with the two-point estimate.
    A component of F' against F_dir is dropped where |F_dir| > OVERSHOOT |F'|.
    """
    # the caps as clamps (min/max, no division): the loop stays free of data-dependent
    # branches (GIZMO rescales, hll * cap / |hll|: the same value but for round-off)
    cap = HLL_CAP * p_tot
    hll = min(max(hll, -cap), cap)
    cap = max(0.5 * abs(F), HLL_CAP_ALIGNED * p_tot)
    if F * hll <= 0.0:
        cap = HLL_CAP_OPPOSED * p_tot
    hll = min(max(hll, -cap), cap)
    Fl = minmod(F, F + hll)
    if F_dir * Fl < 0.0 and abs(F_dir) > OVERSHOOT * abs(Fl):
        return 0.0
    return Fl


@physics
def gizmo_viscous_face_force(Ji, Jj, dvx, dvy, dvz, dx, dy, dz, r, rinv, eta_f, Ax, Ay, Az,
                             Aabs, nx, ny, nz, rho_i, rho_j, m_i, m_j, c_s, dt_inv):
    """Viscous momentum change rate of i from the face with j (face A_ij = |A| n) as GIZMO
    builds it (Hopkins 2016, MNRAS 466, 3387; GIZMO's Navier-Stokes viscosity,
    docs/method.md section 5).

    F = tau(G) . A_ij with the mean face gradient G = (J_i + J_j)/2, then per component
    :func:`gizmo_limit_component` with the HLL-type term 2 k rho_f v_hll |A| u
    (u = :func:`two_point_velocity`, rho_f = (rho_i + rho_j)/2, v_hll = |dv.x|/(2r) + c_s,
    k = :func:`hll_viscous_weight`), the two-point force eta_f |A| u / r and
    p_tot = min(m_i, m_j) |dv| / dt.  Then the pair's work: F is dropped if F.dv < 0 (it
    would raise the pair's relative kinetic energy; beyond round-off: WORK_ROUND_OFF,
    DV_FLOOR), and scaled down so that |F.dv| dt <= (m_i + m_j) |dv|^2 / 4.  rinv = 1/r;
    dt_inv = 1/dt, 0 before the first step, which switches the dt-based caps off.  GIZMO's
    lab-frame cap on the energy-equation flux F.v_face is left out: sphles has no energy
    equation, and the cap would break Galilean invariance (``viscous_limiter = gizmo_lab``
    adds it after this function: :func:`lab_frame_cap`).
    """
    Fx, Fy, Fz = sym3_apply(deviatoric_stress(mean_gradient(Ji, Jj), eta_f), Ax, Ay, Az)
    ux, uy, uz = two_point_velocity(dvx, dvy, dvz, dx, dy, dz, rinv, nx, ny, nz)
    rho_f = 0.5 * (rho_i + rho_j)
    v_hll = 0.5 * abs(dvx * dx + dvy * dy + dvz * dz) * rinv + c_s
    g = 2.0 * rho_f * hll_viscous_weight(v_hll, rho_f, r, eta_f) * v_hll * Aabs
    fd = eta_f * Aabs * rinv
    dv2 = dvx * dvx + dvy * dvy + dvz * dvz
    p_tot = math.inf
    if dt_inv > 0.0:
        p_tot = min(m_i, m_j) * math.sqrt(dv2) * dt_inv
    Fx = gizmo_limit_component(Fx, g * ux, fd * ux, p_tot)
    Fy = gizmo_limit_component(Fy, g * uy, fd * uy, p_tot)
    Fz = gizmo_limit_component(Fz, g * uz, fd * uz, p_tot)
    work = Fx * dvx + Fy * dvy + Fz * dvz
    # the switch must not flip on round-off, or the scheme would depend on the frame: a
    # force perpendicular to dv is kept, and so is any force where |dv| is below the
    # velocity floor 1e-8 c_s (there the direction of dv is round-off, e.g. two particles
    # at rest in one frame and moving together in another).  work < -eps |F| |dv| is
    # tested squared (no square root).
    if (work < 0.0 and dv2 > (DV_FLOOR * c_s) ** 2
            and work * work > WORK_ROUND_OFF ** 2 * ((Fx * Fx + Fy * Fy + Fz * Fz) * dv2)):
        return 0.0, 0.0, 0.0
    if dt_inv > 0.0:
        ke_rate = 0.25 * (m_i + m_j) * dv2 * dt_inv      # (m_i + m_j) |dv|^2 / (4 dt)
        if work > ke_rate:
            s = ke_rate / work
            return Fx * s, Fy * s, Fz * s
    return Fx, Fy, Fz


@physics
def lab_frame_cap(Fx, Fy, Fz, ux, uy, uz, m_i, m_j, dt_inv):
    """GIZMO's last viscous limiter (its viscosity.h, the cap on the energy flux F.u of the
    face): F scaled down so that |F.u| <= (m_i + m_j) |u|^2 / (4 dt), with u the face's
    lab-frame velocity (v_i + v_j)/2.  u, and so the cap, depends on the frame: it is zero
    for a pair whose mean velocity vanishes (across a stagnation point) and switches the
    viscous face force off there.  dt_inv = 1/dt; no cap before the first step (0)."""
    if dt_inv <= 0.0:
        return Fx, Fy, Fz
    e = abs(Fx * ux + Fy * uy + Fz * uz)
    cap = 0.25 * (m_i + m_j) * (ux * ux + uy * uy + uz * uz) * dt_inv
    if e > cap:
        s = cap / e
        return Fx * s, Fy * s, Fz * s
    return Fx, Fy, Fz
