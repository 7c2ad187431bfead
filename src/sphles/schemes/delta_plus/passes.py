"""The passes of delta+-SPH as generic init/pair/finish functions (docs/method.md section 6d).

Weakly compressible SPH with the density evolved by the continuity equation plus the
delta-SPH diffusive term, the pressure force in the symmetric form, a laminar + eddy viscous
term of Monaghan-Cleary form and particle shifting with the anti-clustering term:

- continuity (Antuono et al. 2010, eq. 2; Sun et al. 2017, eq. 1):
  drho_i/dt = -rho_i sum_j (u_j - u_i) . grad_i W_ij V_j + delta h c_0 sum_j psi_ij .
  grad_i W_ij V_j, psi_ij = 2 (rho_j - rho_i) x_ij / r_ij^2 - (<grad rho>_i^L +
  <grad rho>_j^L), x_ij = x_j - x_i; the renormalised gradient <grad rho>^L = L_i sum_j
  (rho_j - rho_i) grad_i W_ij V_j, L_i = [sum_j x_ij (x) grad_i W_ij V_j]^-1 makes the term
  vanish on a linear density (Antuono et al. 2010; 2012);
- momentum (Sun et al. 2017, eq. 1): m_i du_i/dt = -V_i sum_j (p_i + p_j - 2 p_0)
  grad_i W_ij V_j (p_0 = p_ref by default, scheme.flux_pressure = relative: the delta-SPH
  literature runs without background pressure; with the paper's p_ref = 6.25 in the force the
  background pressure turns the particle arrangement elastic and the 2-D Taylor-Green vortex
  loses 85 % of its energy in 2.4 time units, docs/results.md; the tensile-instability control
  of Sun et al. (p_j - p_i where p_i < 0) is not applied: it breaks the momentum
  conservation, and the shifting keeps the arrangement stable without it) + K V_i sum_j mu_ij pi_ij grad_i W_ij V_j, pi_ij = (u_j - u_i) . x_ij /
  r_ij^2, K = 2 (d + 2) = 10 (Monaghan 2005, Rep. Prog. Phys. 68; Cleary 1998: the constant
  that makes the sum mu lap u + 2 mu grad div u in 3-D, derived in docs/method.md section
  7), mu_ij = (mu_i + mu_j)/2 with mu = eta +
  eta_SFS (the LES form of Di Mascio et al. 2017);
- shifting (Sun et al. 2017, eq. 12): the particles drift with u + du, du_i = -A U_ref H_i
  sum_j [1 + R (W_ij / W(dx_i))^n] grad_i W_ij V_j, R = 0.2, n = 4, A = 2 (Sun's CFL Ma
  (2h)^2 per step of CFL h / c_0); no correction terms (the delta+-SPH of Sun et al., not
  delta-ALE-SPH).

Here h = H/2 (the support of Wendland C4 is 2h in the delta-SPH literature) and H is fixed.
Each particle gathers its own side of every pair; the momentum exchange is antisymmetric bit
for bit all the same (delta_plus_pair), so momentum is conserved to round-off.

The passes' functions in the form of their shapes (:mod:`sphles.engine`): ``ins`` and
``outs`` are the tuples of the pass's ``reads`` and ``writes`` arrays, in that order.
"""
import math

from ...jit import physics
from ...kernels import kernel_w_f_inv
from ...physics.eos import barotropic_pressure, sound_speed
from ...physics.geometry import mls_apply, mls_inverse_for
from ...physics.passes import row9, signal_velocity
from ...physics.shifting import (DELTA_PLUS_N, DELTA_PLUS_R, shift_reference_weight_inv,
                                 shift_velocity)

#: K of the Monaghan-Cleary viscous term, 2 (d + 2): in three dimensions and in two
VISCOUS_K_3D = 10.0
VISCOUS_K_2D = 8.0
#: ``scheme.viscous_operator`` of delta+-SPH: the Monaghan-Cleary pair term (the
#: literature's) or the symmetric divergence of the renormalised-gradient stress
VISCOUS_MONAGHAN_CLEARY, VISCOUS_STRESS, VISCOUS_STRESS_RESIDUAL = 0, 1, 2
VISCOUS_OPERATORS = {"monaghan_cleary": VISCOUS_MONAGHAN_CLEARY, "stress": VISCOUS_STRESS,
                     "stress_residual": VISCOUS_STRESS_RESIDUAL}
#: ``scheme.pressure_gradient`` / ``scheme.divergence`` of delta+-SPH: the pair sums of the
#: literature (symmetric p_i + p_j, resp. the difference u_j - u_i with the plain kernel
#: gradient) or the renormalised gradients of the renormalisation pass (first-order
#: consistent: exact for linear fields on any arrangement; not momentum-conserving)
OPERATOR_SPH, OPERATOR_RENORMALISED = 0, 1
OPERATORS = {"auto": OPERATOR_SPH, "sph": OPERATOR_SPH, "renormalised": OPERATOR_RENORMALISED}


# -- volumes: V_i = m_i / rho_i --------------------------------------------------------------
@physics
def volumes_update(ins, outs, i, h, box, prm):
    """V_i = m_i / rho_i and 1/H_i (reads m, rho, H; writes vol, h_inv)."""
    m, rho, H = ins
    vol, h_inv = outs
    vol[i] = m[i] / rho[i]
    h_inv[i] = 1.0 / H[i]


# -- renormalisation: L_i, <grad rho>^L, the velocity gradient, the shift ---------------------
@physics
def renormalisation_init(ins, i, prm):
    """Accumulator: sum_j x_ij (x) grad_i W_ij V_j (symmetric 6), the sums of (f_j - f_i)
    grad_i W_ij V_j for rho, u, v, w (4 x 3), the shift's weighted sum g (3), sum_j grad_i
    W_ij V_j (3, the kernel closure) and sum_j |grad_i W_ij| V_j; last: 1 / W(dx_i) of the
    anti-clustering weight (a constant of particle i)."""
    x, H, h_inv, vol, rho, v = ins
    z = 0.0
    return ((z, z, z, z, z, z), (z, z, z), (z, z, z), (z, z, z), (z, z, z), (z, z, z),
            (z, z, z), z, shift_reference_weight_inv(prm.kid, vol[i], h_inv[i]))


# inlined (jit.physics): a call would pass its 28 accumulators through the stack per pair
@physics(inline="always")
def renormalisation_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    """Add neighbour j within H_i; grad_i W_ij = c x_ij / V_j, c / V_j = -W'(r)/r."""
    x, H, h_inv, vol, rho, v = ins
    hinv = h_inv[i]
    if r2 <= 0.0 or r2 * hinv * hinv >= 1.0:
        return acc
    M, sr, su, sv, sw, g, s, a, wref = acc
    r = math.sqrt(r2)
    w, c = kernel_w_f_inv(kid, r, hinv)
    c *= vol[j]
    cx = c * dx
    cy = c * dy
    cz = c * dz
    M = (M[0] + cx * dx, M[1] + cx * dy, M[2] + cx * dz,
         M[3] + cy * dy, M[4] + cy * dz, M[5] + cz * dz)
    d = rho[j] - rho[i]
    sr = (sr[0] + cx * d, sr[1] + cy * d, sr[2] + cz * d)
    d = v[j, 0] - v[i, 0]
    su = (su[0] + cx * d, su[1] + cy * d, su[2] + cz * d)
    d = v[j, 1] - v[i, 1]
    sv = (sv[0] + cx * d, sv[1] + cy * d, sv[2] + cz * d)
    d = v[j, 2] - v[i, 2]
    sw = (sw[0] + cx * d, sw[1] + cy * d, sw[2] + cz * d)
    q = w * wref
    q2 = q * q
    if DELTA_PLUS_N == 4:
        f = 1.0 + DELTA_PLUS_R * (q2 * q2)
    else:
        f = 1.0 + DELTA_PLUS_R * q ** DELTA_PLUS_N
    g = (g[0] + f * cx, g[1] + f * cy, g[2] + f * cz)
    s = (s[0] + cx, s[1] + cy, s[2] + cz)
    return M, sr, su, sv, sw, g, s, a + c * r, wref


@physics
def renormalisation_finish(acc, ins, outs, i, prm):
    """L_i = M_i^-1 (with the conditioning safeguard of physics.geometry.mls_inverse; kappa
    its condition number), <grad rho>^L, J = dv_a/dx_b (renormalised: first-order
    consistent), du_i and the kernel closure |sum_j grad_i W_ij V_j| / sum_j |grad_i W_ij|
    V_j (zero on a regular lattice; the disorder that the background pressure turns into
    force, as sum_j A_ij in WCMFM); L_i itself where the stress divergence is renormalised
    (otherwise the field is not written)."""
    x, H, h_inv, vol, rho, v = ins
    grho, J, kappa, du, closure, Lout = outs
    M, sr, su, sv, sw, g, s, a, wref = acc
    L, kap = mls_inverse_for(prm.kid, M)
    if prm.stress_divergence == OPERATOR_RENORMALISED:
        for c in range(6):
            Lout[i, c] = L[c]
    gr = mls_apply(L, sr)
    gu = mls_apply(L, su)
    gv = mls_apply(L, sv)
    gw = mls_apply(L, sw)
    for c in range(3):
        grho[i, c] = gr[c]
        J[i, c] = gu[c]
        J[i, 3 + c] = gv[c]
        J[i, 6 + c] = gw[c]
    kappa[i] = kap
    u = (0.0, 0.0, 0.0)
    if prm.shift_coefficient > 0.0:
        u = shift_velocity(g, H[i], prm.shift_coefficient, prm.shift_max)
    du[i, 0] = u[0]
    du[i, 1] = u[1]
    du[i, 2] = u[2]
    closure[i] = 0.0
    if a > 0.0:
        closure[i] = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]) / a


# -- rates: drho/dt, m du/dt, v_sig ------------------------------------------------------------
@physics
def particle_state(ins, k, prm):
    """(V, rho, p, vx, vy, vz, <grad rho>^L (3), mu, c, H) of particle k."""
    x, ids, H, vol, rho, v, grho, eta_sfs, m, J, du, L = ins
    r = rho[k]
    return (vol[k], r, barotropic_pressure(r, prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma),
            v[k, 0], v[k, 1], v[k, 2], grho[k, 0], grho[k, 1], grho[k, 2],
            prm.eta + eta_sfs[k], sound_speed(r, prm.rho_ref, prm.c_s, prm.gamma), H[k])


@physics
def delta_plus_pair(dx, dy, dz, r2, Si, Sj, prm, kid):
    """(drho_i/dt, F_i, v_sig) of particle i from neighbour j, x_ij = (dx, dy, dz) = x_j -
    x_i, 0 < r < H (module docstring; F = m du/dt).  Every operation is symmetric in (i, j)
    or changes sign exactly with x_ij and u_j - u_i (no fused multiply-add: jit.FASTMATH), so
    j's evaluation of the pair gives -F_i bit for bit: momentum is conserved to round-off
    without ordering the operands."""
    Vi, ri, pi_, ui, vi, wi, gix, giy, giz, mui, ci, Hi = Si
    Vj, rj, pj, uj, vj, wj, gjx, gjy, gjz, muj, cj, Hj = Sj
    r = math.sqrt(r2)
    rinv = 1.0 / r
    _, G = kernel_w_f_inv(kid, r, 2.0 / (Hi + Hj))
    gx = G * dx                      # grad_i W_ij
    gy = G * dy
    gz = G * dz
    dux = uj - ui
    duy = vj - vi
    duz = wj - wi
    div = dux * gx + duy * gy + duz * gz
    # delta term: psi_ij . grad_i W_ij with x_ij . grad_i W_ij = G r^2
    psi = 2.0 * (rj - ri) * G - ((gix + gjx) * gx + (giy + gjy) * gy + (giz + gjz) * gz)
    pair_div = ri * div
    if prm.divergence == OPERATOR_RENORMALISED:
        pair_div = 0.0                                           # -rho_i tr J_i: rates_finish
    d = (prm.delta * 0.25 * (Hi + Hj) * prm.c_s * psi - pair_div) * Vj
    pi = (dux * dx + duy * dy + duz * dz) / r2
    pair_p = pi_ + pj - 2.0 * prm.p_offset
    if prm.pressure_gradient == OPERATOR_RENORMALISED:
        pair_p = 0.0                                             # -V_i <grad p>^L: rates_finish
    coef = Vi * Vj * (prm.viscous_k * 0.5 * (mui + muj) * pi - pair_p)
    w = signal_velocity(dx, dy, dz, rinv, dux, duy, duz, ci + cj)
    return d, coef * gx, coef * gy, coef * gz, w


@physics
def rates_init(ins, i, prm):
    """(particle i's state, drho_i/dt, F_i, v_sig,i); a particle without neighbours: v_sig =
    2 c_i."""
    S = particle_state(ins, i, prm)
    return S, 0.0, 0.0, 0.0, 0.0, 2.0 * S[10]


# inlined, as are stress_pair and deviatoric_rate: out of line, the stress operator's
# arguments go through the stack per pair (2.5x the rates pass of the consistent set)
@physics(inline="always")
def rates_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    """Add neighbour j, r < max(H_i, H_j)."""
    x, ids, H, vol, rho, v, grho, eta_sfs, m, J, du, L = ins
    Si, d, fx, fy, fz, vs = acc
    hm = max(Si[11], H[j])
    if r2 <= 0.0 or r2 >= hm * hm:
        return acc
    Sj = particle_state(ins, j, prm)
    dd, px, py, pz, w = delta_plus_pair(dx, dy, dz, r2, Si, Sj, prm, kid)
    if prm.viscous_operator != VISCOUS_MONAGHAN_CLEARY:
        residual = prm.viscous_operator == VISCOUS_STRESS_RESIDUAL
        Li = (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)
        renormalised = prm.stress_divergence == OPERATOR_RENORMALISED
        if renormalised:
            Li = (L[i, 0], L[i, 1], L[i, 2], L[i, 3], L[i, 4], L[i, 5])
        sx, sy, sz, lx, ly, lz = stress_pair(dx, dy, dz, r2, Si, Sj, row9(J, i), row9(J, j),
                                             prm.viscous_k, residual, renormalised, Li, kid)
        px += sx
        py += sy
        pz += sz
        if residual:
            # the Monaghan-Cleary sum (in delta_plus_pair) acts on u_j - u_i less its
            # linear part: minus its value on (J_i + J_j)/2 . x_ij
            px -= lx
            py -= ly
            pz -= lz
    return Si, d + dd, fx + px, fy + py, fz + pz, max(vs, w)


@physics(inline="always")
def deviatoric_rate(J, mu):
    """tau = mu (J + J^T - 2/3 tr(J) I) as a row-major 9-tuple (J[3a+b] = dv_a/dx_b)."""
    t = (J[0] + J[4] + J[8]) * (2.0 / 3.0)
    return (mu * (2.0 * J[0] - t), mu * (J[1] + J[3]), mu * (J[2] + J[6]),
            mu * (J[3] + J[1]), mu * (2.0 * J[4] - t), mu * (J[5] + J[7]),
            mu * (J[6] + J[2]), mu * (J[7] + J[5]), mu * (2.0 * J[8] - t))


@physics(inline="always")
def stress_pair(dx, dy, dz, r2, Si, Sj, Ji, Jj, K, residual, renormalised, Li, kid):
    """The viscous force of ``scheme.viscous_operator = "stress"`` on i from j:
    V_i V_j (tau_i + tau_j) . grad_i W_ij, tau = mu (J + J^T - 2/3 tr J I) from the
    renormalised velocity gradients of the renormalisation pass (the symmetric SPH
    divergence of the stress, the form of the pressure term; first-order consistent
    gradients, so the operator is the continuum mu lap u + mu/3 grad div u up to the
    kernel-closure error and the lattice moment sum_j x_ij (x) grad_i W_ij V_j, 0.9954 I at
    N_ngb = 128: docs/method.md section 6d); where ``renormalised``
    (``scheme.stress_divergence``), V_i V_j (tau_j - tau_i) . L_i grad_i W_ij instead, with
    L_i (symmetric 6-tuple) of the renormalisation pass: the renormalised divergence, exact
    for a linear stress on any arrangement, not antisymmetric in (i, j); and, where
    ``residual`` ("stress_residual"), the Monaghan-Cleary pair term (constant K) evaluated
    on the velocity difference (J_i + J_j)/2 . x_ij of the mean gradient, which that
    option subtracts (zeros otherwise): the pair term then acts on what the linear field
    leaves, the particle-scale modes the stress term does not damp.  Symmetric in (i, j)
    but for x_ij and grad_i W_ij, which change sign exactly: j's evaluation gives the
    negatives bit for bit."""
    Vi, mui, Hi = Si[0], Si[9], Si[11]
    Vj, muj, Hj = Sj[0], Sj[9], Sj[11]
    r = math.sqrt(r2)
    _, g0 = kernel_w_f_inv(kid, r, 2.0 / (Hi + Hj))
    G = g0 * (Vi * Vj)
    gx = G * dx
    gy = G * dy
    gz = G * dz
    ti = deviatoric_rate(Ji, mui)
    tj = deviatoric_rate(Jj, muj)
    if renormalised:
        hx, hy, hz = mls_apply(Li, (gx, gy, gz))
        sx = (tj[0] - ti[0]) * hx + (tj[1] - ti[1]) * hy + (tj[2] - ti[2]) * hz
        sy = (tj[3] - ti[3]) * hx + (tj[4] - ti[4]) * hy + (tj[5] - ti[5]) * hz
        sz = (tj[6] - ti[6]) * hx + (tj[7] - ti[7]) * hy + (tj[8] - ti[8]) * hz
    else:
        sx = (ti[0] + tj[0]) * gx + (ti[1] + tj[1]) * gy + (ti[2] + tj[2]) * gz
        sy = (ti[3] + tj[3]) * gx + (ti[4] + tj[4]) * gy + (ti[5] + tj[5]) * gz
        sz = (ti[6] + tj[6]) * gx + (ti[7] + tj[7]) * gy + (ti[8] + tj[8]) * gz
    if not residual:
        return sx, sy, sz, 0.0, 0.0, 0.0
    lx = 0.5 * ((Ji[0] + Jj[0]) * dx + (Ji[1] + Jj[1]) * dy + (Ji[2] + Jj[2]) * dz)
    ly = 0.5 * ((Ji[3] + Jj[3]) * dx + (Ji[4] + Jj[4]) * dy + (Ji[5] + Jj[5]) * dz)
    lz = 0.5 * ((Ji[6] + Jj[6]) * dx + (Ji[7] + Jj[7]) * dy + (Ji[8] + Jj[8]) * dz)
    pi = (lx * dx + ly * dy + lz * dz) / r2
    coef = Vi * Vj * (K * 0.5 * (mui + muj) * pi)
    return sx, sy, sz, coef * (g0 * dx), coef * (g0 * dy), coef * (g0 * dz)


@physics
def rates_finish(acc, ins, outs, i, prm):
    """drho_i/dt, F_i, dv_i/dt = F_i / m_i and v_sig,i; with ``prm.shift_correction`` the
    rates along the shifted path x' = v + du: (du_i . grad) v_i = J_i du_i added to dv_i/dt
    (and m_i times it to F_i) and du_i . <grad rho>_i^L to drho_i/dt (docs/method.md
    section 6d)."""
    x, ids, H, vol, rho, v, grho, eta_sfs, m, J, du, L = ins
    drho, force, a, vsig = outs
    Si, d, fx, fy, fz, vs = acc
    if prm.divergence == OPERATOR_RENORMALISED:
        d -= Si[1] * (J[i, 0] + J[i, 4] + J[i, 8])
    if prm.pressure_gradient == OPERATOR_RENORMALISED:
        # grad p = c(rho_i)^2 <grad rho>^L (barotropic): first-order consistent
        s2 = Si[0] * Si[10] * Si[10]
        fx -= s2 * grho[i, 0]
        fy -= s2 * grho[i, 1]
        fz -= s2 * grho[i, 2]
    if prm.shift_correction:
        ux, uy, uz = du[i, 0], du[i, 1], du[i, 2]
        d += ux * grho[i, 0] + uy * grho[i, 1] + uz * grho[i, 2]
        mi = m[i]
        fx += mi * (J[i, 0] * ux + J[i, 1] * uy + J[i, 2] * uz)
        fy += mi * (J[i, 3] * ux + J[i, 4] * uy + J[i, 5] * uz)
        fz += mi * (J[i, 6] * ux + J[i, 7] * uy + J[i, 8] * uz)
    drho[i] = d
    force[i, 0] = fx
    force[i, 1] = fy
    force[i, 2] = fz
    s = 1.0 / m[i]
    a[i, 0] = fx * s
    a[i, 1] = fy * s
    a[i, 2] = fz * s
    vsig[i] = vs
