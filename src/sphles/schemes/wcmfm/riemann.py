"""Approximate Riemann solvers for the MFM momentum flux (docs/method.md section 4).

States are one-dimensional along the face normal n, in the frame of the face: rho, normal
velocity v, pressure p on the left (particle i) and right (particle j) side; c is one sound
speed for both waves: c_s for the linear EOS, the larger of the two particles' for the Tait
form (flux.pair_flux; docs/method.md section 0).
"""
import math

from ...jit import physics
from ...physics.eos import barotropic_density, sound_speed, state_sound_speed


@physics
def hllc_star(rho_L, v_L, p_L, rho_R, v_R, p_R, c):
    """HLLC star pressure and contact speed (p*, S*) (Toro 2009, section 10.4; Hopkins 2015).

    S_L = min(v_L, v_R) - c, S_R = max(v_L, v_R) + c, a = rho_L (S_L - v_L),
    b = rho_R (S_R - v_R), S* = (p_R - p_L + a v_L - b v_R)/(a - b),
    p* = (p_L b - p_R a + a b (v_R - v_L))/(b - a).
    """
    S_L = min(v_L, v_R) - c
    S_R = max(v_L, v_R) + c
    a = rho_L * (S_L - v_L)
    b = rho_R * (S_R - v_R)
    s_star = (p_R - p_L + a * v_L - b * v_R) / (a - b)
    p_star = (p_L * b - p_R * a + a * b * (v_R - v_L)) / (b - a)
    return p_star, s_star


@physics
def hllc_pressure(rho_L, v_L, p_L, rho_R, v_R, p_R, c):
    """The p* of :func:`hllc_star` alone (the Lagrangian flux needs no S*: one division
    fewer per pair)."""
    S_L = min(v_L, v_R) - c
    S_R = max(v_L, v_R) + c
    a = rho_L * (S_L - v_L)
    b = rho_R * (S_R - v_R)
    return (p_L * b - p_R * a + a * b * (v_R - v_L)) / (b - a)


@physics
def kt_momentum_flux(rho_L, v_L, p_L, rho_R, v_R, p_R, c):
    """Kurganov-Tadmor interface in MFM form (Kurganov & Tadmor 2000; paper App. A).

    S = max(|v_L| + c, |v_R| + c), f_L = rho_L (v_L + S), f_R = rho_R (v_R - S),
    Dn = rho_L v_L - rho_R v_R + S (rho_L + rho_R); returns (p*, g) with
    p* = (f_L p_R - f_R p_L)/Dn and g = f_L f_R / Dn, the coefficient of the velocity-jump
    term (v_R_vec - v_L_vec) g of the momentum flux per unit area.
    """
    S = max(abs(v_L) + c, abs(v_R) + c)
    f_L = rho_L * (v_L + S)
    f_R = rho_R * (v_R - S)
    Dn = rho_L * v_L - rho_R * v_R + S * (rho_L + rho_R)
    return (f_L * p_R - f_R * p_L) / Dn, f_L * f_R / Dn


@physics
def scaled_jump_velocities(v_L, v_R, z):
    """Face states with the velocity jump scaled by z in [0, 1] about its mean (Thornber,
    Mosedale, Drikakis, Youngs & Williams 2008, J. Comput. Phys. 227, 4873, eq. 8):
    v_L' = (v_L + v_R)/2 + z (v_L - v_R)/2, v_R' likewise.  The HLLC p* then carries
    z times the O(rho c) velocity-jump (upwind) term, the leading dissipation at low Mach
    number (Guillard & Viozat 1999); z = 1 leaves the states unchanged."""
    if z == 1.0:
        return v_L, v_R
    m = 0.5 * (v_L + v_R)
    h = 0.5 * z * (v_L - v_R)
    return m + h, m - h


#: upwind switches (scheme.upwind_switch)
UPWIND_CONSTANT = 0
UPWIND_JUMP = 1
UPWIND_SWITCHES = {"none": UPWIND_CONSTANT, "jump": UPWIND_JUMP}


@physics
def upwind_factor(v_L, v_R, dv_pair, z_min, switch, threshold):
    """z of :func:`scaled_jump_velocities`.  ``none``: z = z_min everywhere.  ``jump``: the
    ratio theta = |v_R - v_L| / |dv_pair| of the reconstructed jump at the face to the pair's
    own normal velocity difference, z = min(1, max(z_min, theta / threshold)) (threshold
    in (0, 10]; smaller switches to full upwinding earlier, larger weakens the switch):
    where the gradients describe the pair (smooth flow) the jump is second order and theta
    small; where they do not (particle noise) theta ~ 1 and the face keeps the full upwind
    term.  (A local
    switch in the spirit of Thornber et al. 2008, with a Galilean-invariant sensor.)"""
    if switch == UPWIND_CONSTANT:
        return z_min
    jump = abs(v_R - v_L)
    d = threshold * abs(dv_pair)
    if jump >= d:
        return 1.0
    return max(z_min, jump / d)


#: GIZMO's bound on p*: P_CAP times the larger side's pressure plus approach ram pressure.
P_CAP = 1.1
#: Relaxation of the bound for the first-order retry.
P_CAP_RETRY = 1.4


@physics
def pressure_cap(rho_a, p_a, rho_b, p_b, dvx, dvy, dvz, ex, ey, ez, nx, ny, nz, factor):
    """Largest acceptable p*: factor * P_CAP * max(p_a + rho_a w^2, p_b + rho_b w^2), w the
    approach speed of the pair (the larger negative part of dv.e and dv.n, dv = v_b - v_a,
    e = x_ab / r, n the face normal); factor 100 for slope_limiter_tolerance 2 (GIZMO's
    press_tot_limiter, docs/method.md section 4)."""
    w2 = 0.0
    we = dvx * ex + dvy * ey + dvz * ez
    if we < 0.0:
        w2 = we * we
    wn = dvx * nx + dvy * ny + dvz * nz
    if wn < 0.0:
        w2 = max(w2, wn * wn)
    return factor * P_CAP * max(p_a + rho_a * w2, p_b + rho_b * w2)


@physics(inline="always")
def velocity_free_pressure(rho_i, p_i, rho_j, p_j):
    """The HLLC p* of the particle states with the velocity jump ignored,
    (p_i rho_j + p_j rho_i)/(rho_i + rho_j), clipped at zero: the last resort of both star
    pressures (GIZMO's too)."""
    s = rho_i + rho_j
    if s > 0.0:
        p = (p_i * rho_j + p_j * rho_i) / s
        if math.isfinite(p):
            return max(p, 0.0)
    return 0.0


@physics
def interface_pressure(rho_L, v_L, p_L, rho_R, v_R, p_R, rho_i, vi_n, p_i, rho_j, vj_n, p_j, c,
                       p_max):
    """HLLC p* with GIZMO's bound (sphles' default, scheme.star_pressure = "sphles"): the p*
    of the reconstructed states is accepted if finite and in [0, P_CAP_RETRY p_max] (GIZMO
    replaces a p* above p_max by its chain, :func:`interface_pressure_gizmo`, 1-7 % lower
    at its own faces); else the HLLC p* of the first-order (particle) states if finite
    and >= 0; else the p* with the velocity jump ignored, (p_i rho_j + p_j rho_i)/(rho_i +
    rho_j), clipped at zero.  Never returns NaN for finite input."""
    p = hllc_pressure(rho_L, v_L, p_L, rho_R, v_R, p_R, c)
    if p >= 0.0 and p <= P_CAP_RETRY * p_max and math.isfinite(p):
        return p
    p = hllc_pressure(rho_i, vi_n, p_i, rho_j, vj_n, p_j, c)
    if p >= 0.0 and math.isfinite(p):
        return p
    return velocity_free_pressure(rho_i, p_i, rho_j, p_j)


@physics
def hllc_lab_flux(rho_L, vx_L, vy_L, vz_L, p_L, rho_R, vx_R, vy_R, vz_R, p_R,
                  nx, ny, nz, c):
    """HLLC flux through a fixed face with unit normal n (Eulerian frame; Toro 2009, 10.4).

    Conserved U = (rho, rho v), flux F = (rho v_n, rho v_n v + p n); wave speeds and S* as
    in :func:`hllc_star`; star states U*_K = rho_K (S_K - v_nK)/(S_K - S*) (1, v_K +
    (S* - v_nK) n).  Returns (mass flux, momentum flux x, y, z) per unit area, L -> R.
    """
    vnL = vx_L * nx + vy_L * ny + vz_L * nz
    vnR = vx_R * nx + vy_R * ny + vz_R * nz
    S_L = min(vnL, vnR) - c
    S_R = max(vnL, vnR) + c
    a = rho_L * (S_L - vnL)
    b = rho_R * (S_R - vnR)
    s_star = (p_R - p_L + a * vnL - b * vnR) / (a - b)
    if S_L >= 0.0:
        m = rho_L * vnL
        return m, m * vx_L + p_L * nx, m * vy_L + p_L * ny, m * vz_L + p_L * nz
    if S_R <= 0.0:
        m = rho_R * vnR
        return m, m * vx_R + p_R * nx, m * vy_R + p_R * ny, m * vz_R + p_R * nz
    if s_star >= 0.0:
        rho, vx, vy, vz, p, vn, S = rho_L, vx_L, vy_L, vz_L, p_L, vnL, S_L
    else:
        rho, vx, vy, vz, p, vn, S = rho_R, vx_R, vy_R, vz_R, p_R, vnR, S_R
    m = rho * vn
    fac = rho * (S - vn) / (S - s_star)
    dvn = s_star - vn
    # F* = F_K + S_K (U*_K - U_K)
    fm = m + S * (fac - rho)
    fx = m * vx + p * nx + S * (fac * (vx + dvn * nx) - rho * vx)
    fy = m * vy + p * ny + S * (fac * (vy + dvn * ny) - rho * vy)
    fz = m * vz + p * nz + S * (fac * (vz + dvn * nz) - rho * vz)
    return fm, fx, fy, fz


@physics
def kt_lab_flux(rho_L, vx_L, vy_L, vz_L, p_L, rho_R, vx_R, vy_R, vz_R, p_R, nx, ny, nz, c):
    """Kurganov-Tadmor (central, local Lax-Friedrichs) flux through a fixed face:
    F = (F_L + F_R)/2 - S/2 (U_R - U_L), S = max(|v_nL| + c, |v_nR| + c)
    (Kurganov & Tadmor 2000; paper App. A, without a dissipation switch)."""
    vnL = vx_L * nx + vy_L * ny + vz_L * nz
    vnR = vx_R * nx + vy_R * ny + vz_R * nz
    S = max(abs(vnL) + c, abs(vnR) + c)
    mL = rho_L * vnL
    mR = rho_R * vnR
    fm = 0.5 * (mL + mR) - 0.5 * S * (rho_R - rho_L)
    fx = 0.5 * (mL * vx_L + p_L * nx + mR * vx_R + p_R * nx) - 0.5 * S * (rho_R * vx_R - rho_L * vx_L)
    fy = 0.5 * (mL * vy_L + p_L * ny + mR * vy_R + p_R * ny) - 0.5 * S * (rho_R * vy_R - rho_L * vy_L)
    fz = 0.5 * (mL * vz_L + p_L * nz + mR * vz_R + p_R * nz) - 0.5 * S * (rho_R * vz_R - rho_L * vz_L)
    return fm, fx, fy, fz


# -- GIZMO's star pressure (scheme.star_pressure = "gizmo") -----------------------------------
#: scheme.star_pressure: sphles' (interface_pressure) or GIZMO's (interface_pressure_gizmo)
STAR_PRESSURE_IDS = {"sphles": 0, "gizmo": 1}
STAR_PRESSURE_GIZMO = 1
#: iterations of the exact solver's bracketed secant (Illinois) search
EXACT_ITERATIONS = 60


@physics
def roe_hllc_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R):
    """HLLC p* with wave speeds bounded by the Roe (sqrt(rho)-weighted) averages v~, c~
    (Roe 1981; Einfeldt 1988; Toro 2009, section 10.5): S_L = min(v_L - c_L, v~ - c~),
    S_R = max(v_R + c_R, v~ + c~), S* the HLLC contact speed and
    p* = p_L + rho_L (v_L - S_L)(v_L - S*).  c~ is the weighted mean of c_L and c_R (GIZMO
    takes it from the Roe enthalpy of an ideal gas: the same to O((gamma - 1) dv^2))."""
    wL = math.sqrt(rho_L)
    wR = math.sqrt(rho_R)
    v = (wL * v_L + wR * v_R) / (wL + wR)
    c = (wL * c_L + wR * c_R) / (wL + wR)
    S_L = min(v_L - c_L, v - c)
    S_R = max(v_R + c_R, v + c)
    a = rho_L * (S_L - v_L)
    b = rho_R * (S_R - v_R)
    s_star = (p_R - p_L + a * v_L - b * v_R) / (a - b)
    return p_L + rho_L * (v_L - S_L) * (v_L - s_star)


@physics
def linearised_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R):
    """The primitive-variable (acoustic) star pressure
    p* = (p_L + p_R)/2 + (v_L - v_R)(rho_L + rho_R)(c_L + c_R)/8 (Toro 2009, eq. 9.20)."""
    return 0.5 * (p_L + p_R) + 0.125 * (v_L - v_R) * (rho_L + rho_R) * (c_L + c_R)


@physics
def _velocity_change(p, rho_K, p_K, c_K, rho_ref, p_ref, c_s, gamma):
    """f_K(p) of the barotropic Riemann problem: the velocity jump across side K's wave to
    the star pressure p.  Shock (p > p_K; mass and momentum conserved, Rankine-Hugoniot):
    sqrt((p - p_K)(rho - rho_K)/(rho rho_K)); rarefaction: the Riemann invariant
    int_rho_K^rho c/rho' drho' = c_s ln(rho/rho_K) (gamma = 1) or 2 (c - c_K)/(gamma - 1);
    rho = rho(p) of the EOS (physics/eos.py)."""
    rho = barotropic_density(p, rho_ref, p_ref, c_s, gamma)
    if not (rho > 0.0):
        return -1e300
    if p > p_K:
        return math.sqrt((p - p_K) * (rho - rho_K) / (rho * rho_K))
    if gamma == 1.0:
        return c_s * math.log(rho / rho_K)
    return 2.0 * (sound_speed(rho, rho_ref, c_s, gamma) - c_K) / (gamma - 1.0)


@physics(inline="always")
def _star_residual(p, rho_L, p_L, c_L, rho_R, p_R, c_R, dv, rho_ref, p_ref, c_s, gamma):
    """f_L(p) + f_R(p) + v_R - v_L (dv = v_R - v_L): zero at the exact star pressure,
    increasing in p."""
    return (_velocity_change(p, rho_L, p_L, c_L, rho_ref, p_ref, c_s, gamma)
            + _velocity_change(p, rho_R, p_R, c_R, rho_ref, p_ref, c_s, gamma) + dv)


@physics
def exact_barotropic_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R, rho_ref, p_ref,
                              c_s, gamma):
    """Star pressure of the exact Riemann problem of the barotropic EOS: the root of
    f_L(p) + f_R(p) + v_R - v_L = 0 (Toro 2009, section 4.2, with the barotropic wave
    curves of :func:`_velocity_change`), by a bracketed secant (Illinois) search.  GIZMO's
    exact solver is the ideal gas's, whose shock curve differs at third order in the
    shock strength (4e-7 of p* at the faces of docs/gizmo_parity.md).  The search is over
    p > 0, as GIZMO's: 0 where the star pressure would be negative or a vacuum."""
    dv = v_R - v_L
    lo = 1e-12 * (p_L + p_R)
    f_lo = _star_residual(lo, rho_L, p_L, c_L, rho_R, p_R, c_R, dv, rho_ref, p_ref, c_s,
                          gamma)
    if f_lo >= 0.0:
        return 0.0
    hi = max(p_L, p_R, linearised_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R))
    f_hi = -1.0
    for _ in range(200):
        f_hi = _star_residual(hi, rho_L, p_L, c_L, rho_R, p_R, c_R, dv, rho_ref, p_ref, c_s,
                              gamma)
        if f_hi > 0.0:
            break
        lo, f_lo = hi, f_hi
        hi = 2.0 * hi
    if not (f_hi > 0.0):
        return math.nan
    side = 0
    p = hi
    for _ in range(EXACT_ITERATIONS):
        p = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        f = _star_residual(p, rho_L, p_L, c_L, rho_R, p_R, c_R, dv, rho_ref, p_ref, c_s,
                           gamma)
        if f > 0.0:
            hi, f_hi = p, f
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = p, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        if hi - lo <= 1e-15 * hi:
            break
    return p


@physics
def bounded_star_pressure(rho_L, v_L, p_L, rho_R, v_R, p_R, p_max, rho_ref, p_ref, c_s, gamma):
    """GIZMO's chain for one set of face states, with the face states' own sound speeds
    c_L, c_R (:func:`physics.eos.state_sound_speed`: GIZMO's sqrt(gamma p/rho) for its
    polytrope; the face's p and rho come from separately limited gradients, so they can
    lie off the EOS): the HLLC p* with c = max(c_L, c_R) if finite and in [0, p_max]; else
    the Roe-bounded HLLC p*, then the linearised p*, each accepted in [0, p_max]; else the
    exact barotropic p* (:func:`exact_barotropic_pressure`).  NaN if every stage fails
    (the caller's retry)."""
    c_L = state_sound_speed(p_L, rho_L, rho_ref, p_ref, c_s, gamma)
    c_R = state_sound_speed(p_R, rho_R, rho_ref, p_ref, c_s, gamma)
    p = hllc_pressure(rho_L, v_L, p_L, rho_R, v_R, p_R, max(c_L, c_R))
    if p >= 0.0 and p <= p_max and math.isfinite(p):
        return p
    p = roe_hllc_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R)
    if p >= 0.0 and p <= p_max and math.isfinite(p):
        return p
    p = linearised_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R)
    if p >= 0.0 and p <= p_max and math.isfinite(p):
        return p
    p = exact_barotropic_pressure(rho_L, v_L, p_L, c_L, rho_R, v_R, p_R, c_R, rho_ref, p_ref,
                                  c_s, gamma)
    if p >= 0.0 and math.isfinite(p):
        return p
    return math.nan


@physics
def interface_pressure_gizmo(rho_L, v_L, p_L, rho_R, v_R, p_R, rho_i, vi_n, p_i, rho_j,
                             vj_n, p_j, p_max, rho_ref, p_ref, c_s, gamma):
    """p* as GIZMO finds it (scheme.star_pressure = "gizmo"; GIZMO's Riemann_solver and
    the retries of its MFM face, docs/gizmo_parity.md): :func:`bounded_star_pressure` of
    the reconstructed states, accepted in [0, P_CAP_RETRY p_max]; else that of the
    first-order (particle) states with the bound P_CAP_RETRY p_max, accepted if >= 0; else
    the p* without the velocity jump, as :func:`interface_pressure`.  It differs from
    :func:`interface_pressure` by the face states' sound speeds (for the linear EOS none)
    and where the HLLC p* exceeds p_max."""
    p = bounded_star_pressure(rho_L, v_L, p_L, rho_R, v_R, p_R, p_max, rho_ref, p_ref, c_s,
                              gamma)
    if p >= 0.0 and p <= P_CAP_RETRY * p_max and math.isfinite(p):
        return p
    p = bounded_star_pressure(rho_i, vi_n, p_i, rho_j, vj_n, p_j, P_CAP_RETRY * p_max,
                              rho_ref, p_ref, c_s, gamma)
    if p >= 0.0 and math.isfinite(p):
        return p
    return velocity_free_pressure(rho_i, p_i, rho_j, p_j)
