"""The passes of WCMFM as per-particle *init*, *pair* and *finish* functions
(``scheme.PASSES`` lists what each reads and writes; the shared pieces are in
:mod:`sphles.physics.passes`).

Equations: docs/method.md sections 1-6 (Hopkins 2015; Okraschevski et al. 2026, eq. 4.2-4.4).
"""
import math

from ...engine import CONVERGED, ITERATE
from ...jit import physics
from ...kernels import kernel_w_dh, kernel_w_dh_inv, kernel_w_inv
from ...physics.eos import barotropic_pressure, sound_speed
from ...physics.geometry import mls_apply, mls_inverse_for
from ...physics.passes import (conservative_kick, row3, row6, row9, signal_velocity,
                               store_row1_row3)
from ...physics.shifting import shift_reference_weight_inv, shift_velocity
from .flux import FRAME_EULERIAN, eulerian_signal_velocity, pair_flux
from .geometry import (effective_neighbour_number, face_closure_error, neighbour_factor,
                       smoothing_length_update)
from .gradients import (gradient_limiter_factor, limiter_allowance, limiter_alpha, norm3,
                        positivity_factor)
from .mitigation import SHIFT_NONE, closure_gradient, mitigation_state, shift_init, shift_pair
from .mitigation import mitigation_pair as mitigation_exchange


# -- density: the H solve (docs/method.md section 1), an ITERATED pass ----------------------
#: Status of :func:`h_solve_step` (engine.ITERATE, engine.CONVERGED; capped: failed).
H_ITERATE, H_CONVERGED, H_CAPPED = ITERATE, CONVERGED, 2
#: Newton steps of the H solve before it counts as failed
H_MAX_ITERATIONS = 50


@physics
def number_density_self(kid, h):
    """The self term of n_i = sum_j W(r_ij, H_i) and of dn_i/dH_i."""
    return kernel_w_dh(kid, 0.0, h)


@physics
def number_density_add(acc, kid, r2, h, hinv):
    """Add neighbour j at squared distance r2 to (n_i, dn_i/dH_i); hinv = 1/h."""
    if r2 < h * h:
        w, dw = kernel_w_dh_inv(kid, math.sqrt(r2), hinv)
        return acc[0] + w, acc[1] + dw
    return acc


@physics
def h_solve_step(acc, h, lo, hi, h_cap, n_ngb, tol, factor, kid):
    """One iteration of the H solve (4 pi/3) H^3 n = factor N_ngb: (H_next, lo, hi, status);
    factor is the particle's ngb_factor (the tolerance scales with it).

    status H_CONVERGED: |N_eff - factor N_ngb| <= factor tol at h (H_next = h); H_CAPPED:
    the solution lies beyond the search radius h_cap (the neighbours must be searched
    further); H_ITERATE:
    evaluate again at H_next (a safeguarded Newton step, capped at h_cap).
    """
    nd, dn = acc
    n_ngb = n_ngb * factor
    err = effective_neighbour_number(h, nd, kid) - n_ngb
    if abs(err) <= tol * factor:
        return h, lo, hi, H_CONVERGED
    hn, lo, hi = smoothing_length_update(h, nd, dn, n_ngb, lo, hi, kid)
    if hn > h_cap:
        if h >= h_cap:
            return h, lo, hi, H_CAPPED
        hn = h_cap
    return hn, lo, hi, H_ITERATE


# the pass (reads x, H, ngb_factor; writes H, n): the iterate s = (H, lo, hi, 1/H) of the
# bracketed Newton solve, the accumulator (n_i, dn_i/dH_i)
@physics(inline="always")
def density_guess(ins, i, cap, prm):
    """The last H, within the neighbour search's reach."""
    x, H, ngb_factor = ins
    h = min(H[i], cap)
    return h, 0.0, -1.0, 1.0 / h


@physics(inline="always")
def density_init(ins, i, s, prm):
    return number_density_self(prm.kid, s[0])


@physics(inline="always")
def density_pair(acc, ins, i, j, dx, dy, dz, r2, s, prm, kid):
    return number_density_add(acc, kid, r2, s[0], s[3])


@physics(inline="always")
def density_step(acc, ins, i, s, cap, prm):
    x, H, ngb_factor = ins
    h, lo, hi, status = h_solve_step(acc, s[0], s[1], s[2], cap, prm.n_ngb, prm.h_tol,
                                     ngb_factor[i], prm.kid)
    return (h, lo, hi, 1.0 / h), status


@physics(inline="always")
def density_finish(acc, s, ins, outs, i, prm):
    H, n = outs
    H[i] = s[0]
    n[i] = acc[0]


# -- volumes (a PARTICLE pass) ------------------------------------------------------------------
@physics
def particle_volume(m, n, H):
    """rho_i = m_i n_i, V_i = 1/n_i (docs/method.md section 1) and 1/H_i (the pair loops'
    kernel evaluations multiply by it instead of dividing by H per pair)."""
    return m * n, 1.0 / n, 1.0 / H


@physics(inline="always")
def volumes_update(ins, outs, i, h, box, prm):
    """Reads mass, n, H; writes rho, vol, h_inv."""
    m, n, H = ins
    rho, vol, h_inv = outs
    rho[i], vol[i], h_inv[i] = particle_volume(m[i], n[i], H[i])


# -- gradients (docs/method.md sections 2-3) -------------------------------------------------
@physics
def gradient_init():
    """Accumulator: E_i (6), W x_ij (f_j - f_i) for rho, vx, vy, vz (4 x 3), the extremes
    max/min_j (f_j - f_i) of the four fields (8), sum_j W x_ij (3, the one-sided face
    closure) and the largest r_ij^2 of the limiter's stencil."""
    z = 0.0
    return ((z, z, z, z, z, z), (z, z, z), (z, z, z), (z, z, z), (z, z, z),
            (z, z, z, z, z, z, z, z), (z, z, z), z)


@physics
def gradient_pair(acc, kid, dx, dy, dz, r2, hi, hinv, hj, fi, fj):
    """Add neighbour j (fields f = (rho, vx, vy, vz)): the extremes over r < max(H_i, H_j),
    the MLS sums over r < H_i (hinv = 1/H_i)."""
    hm = max(hi, hj)
    if r2 >= hm * hm:
        return acc
    E, sr, su, sv, sw, ex, sx, d2 = acc
    dr = fj[0] - fi[0]
    du = fj[1] - fi[1]
    dv = fj[2] - fi[2]
    dw = fj[3] - fi[3]
    ex = (max(ex[0], dr), min(ex[1], dr), max(ex[2], du), min(ex[3], du),
          max(ex[4], dv), min(ex[5], dv), max(ex[6], dw), min(ex[7], dw))
    d2 = max(d2, r2)
    if r2 < hi * hi:
        wk = kernel_w_inv(kid, math.sqrt(r2), hinv)
        wx = wk * dx
        wy = wk * dy
        wz = wk * dz
        E = (E[0] + wx * dx, E[1] + wx * dy, E[2] + wx * dz,
             E[3] + wy * dy, E[4] + wy * dz, E[5] + wz * dz)
        sr = (sr[0] + wx * dr, sr[1] + wy * dr, sr[2] + wz * dr)
        su = (su[0] + wx * du, su[1] + wy * du, su[2] + wz * du)
        sv = (sv[0] + wx * dv, sv[1] + wy * dv, sv[2] + wz * dv)
        sw = (sw[0] + wx * dw, sw[1] + wy * dw, sw[2] + wz * dw)
        sx = (sx[0] + wx, sx[1] + wy, sx[2] + wz)
    return E, sr, su, sv, sw, ex, sx, d2


@physics
def limited(g, d_plus, d_minus, h, alpha, s):
    """Gradient g scaled by the per-particle limiter factor (Hopkins 2015, eq. B1-B3)."""
    b = gradient_limiter_factor(norm3(g[0], g[1], g[2]), d_plus, d_minus, h, alpha, s)
    return (b * g[0], b * g[1], b * g[2])


@physics
def gradient_finish(acc, hi, rho_i, alpha_factor, s_v, s_p, rho_ref, p_ref, c_s, gamma, kid):
    """(B_i, kappa_i, grad rho_i, grad p_i, J_i, FCE_i, neighbour factor): B = E^-1 with its
    condition number, the limited gradients (grad p = c(rho_i)^2 grad rho, limited with s_p;
    both kept positivity-preserving over the stencil), the face closure error and the
    factor on N_ngb for the next H solve (docs/method.md sections 1-3)."""
    E, sr, su, sv, sw, ex, sx, d2 = acc
    Bm, kappa = mls_inverse_for(kid, E)
    alpha = limiter_alpha(kappa, alpha_factor)
    g = mls_apply(Bm, sr)
    gn = norm3(g[0], g[1], g[2])
    d_max = max(hi, math.sqrt(d2))     # GIZMO: max(H_i, largest neighbour distance)
    br = gradient_limiter_factor(gn, ex[0], ex[1], hi, alpha, 0.0)
    br = min(br, positivity_factor(rho_i, gn, ex[1], limiter_allowance(ex[0], ex[1], 0.0),
                                   d_max))
    c_i = sound_speed(rho_i, rho_ref, c_s, gamma)
    c2 = c_i * c_i
    bp = gradient_limiter_factor(gn, ex[0], ex[1], hi, alpha, s_p)
    bp = min(bp, positivity_factor(barotropic_pressure(rho_i, rho_ref, p_ref, c_s, gamma),
                                   c2 * gn,
                                   c2 * ex[1], c2 * limiter_allowance(ex[0], ex[1], s_p),
                                   d_max))
    grho = (br * g[0], br * g[1], br * g[2])
    gp = (bp * c2 * g[0], bp * c2 * g[1], bp * c2 * g[2])
    gu = limited(mls_apply(Bm, su), ex[2], ex[3], hi, alpha, s_v)
    gv = limited(mls_apply(Bm, sv), ex[4], ex[5], hi, alpha, s_v)
    gw = limited(mls_apply(Bm, sw), ex[6], ex[7], hi, alpha, s_v)
    J = (gu[0], gu[1], gu[2], gv[0], gv[1], gv[2], gw[0], gw[1], gw[2])
    fce = face_closure_error(Bm, sx, E, kid)
    return Bm, kappa, grho, gp, J, fce, neighbour_factor(kappa, fce)


@physics
def gradient_fields(rho, v, j):
    """The fields (rho, vx, vy, vz) whose gradients the pass computes, of particle j."""
    return (rho[j], v[j, 0], v[j, 1], v[j, 2])


@physics
def store_gradients(i, out, B, kappa, grho, gp, J, fce, ngb_factor):
    """Write gradient_finish's outputs for particle i."""
    Bm, kap, gr, gpi, Ji, fc, nf = out
    fce[i] = fc
    ngb_factor[i] = nf
    for c in range(6):
        B[i, c] = Bm[c]
    kappa[i] = kap
    for c in range(3):
        grho[i, c] = gr[c]
        gp[i, c] = gpi[c]
    for c in range(9):
        J[i, c] = Ji[c]


# -- forces (paper eq. 4.2; docs/method.md sections 2-5) -------------------------------------
@physics
def face_state(i, vol, H, h_inv, rho, v, m, fce, B, grho, gp, J, eta_sfs, rho_ref, p_ref, c_s,
               gamma):
    """Particle i's side of a face: ((V, H, rho, p, vx, vy, vz, m, FCE, c, 1/H), B,
    grad rho, grad p, J, eta_SFS), p and the sound speed c from the barotropic EOS (paper
    eq. 4.3; physics/eos.py)."""
    r = rho[i]
    return ((vol[i], H[i], r, barotropic_pressure(r, rho_ref, p_ref, c_s, gamma),
             v[i, 0], v[i, 1], v[i, 2], m[i], fce[i], sound_speed(r, rho_ref, c_s, gamma),
             h_inv[i]),
            row6(B, i), row3(grho, i), row3(gp, i), row9(J, i), eta_sfs[i])


@physics(inline="always")
def force_pair(dx, dy, dz, r2, Sa, Sb, prm):
    """(dm, Fx, Fy, Fz, v_sig, Ax, Ay, Az, |A|) of particle a from its face with b (b
    receives the exact negatives of the rates and of the face area A_ab); zero for
    r >= max(H_a, H_b).

    Backends call it with a the particle of the lower id, so that the pair's rates are one
    computation whichever particle gathers them (exact antisymmetry in any loop order).
    """
    Pa, Ba, gra, gpa, Ja, ea = Sa
    Pb, Bb, grb, gpb, Jb, eb = Sb
    hm = max(Pa[1], Pb[1])
    if r2 >= hm * hm:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    rinv = 1.0 / r
    Fm, Fx, Fy, Fz, Ax, Ay, Az, Aabs = pair_flux(dx, dy, dz, r, rinv, Pa, Ba, gra, gpa, Ja, ea,
                                                 Pb, Bb, grb, gpb, Jb, eb, prm)
    w = signal_velocity(dx, dy, dz, rinv, Pb[4] - Pa[4], Pb[5] - Pa[5], Pb[6] - Pa[6],
                        Pa[9] + Pb[9])
    if prm.frame == FRAME_EULERIAN:
        w = max(w, eulerian_signal_velocity(Pa[4], Pa[5], Pa[6], Pb[4], Pb[5], Pb[6],
                                            max(Pa[9], Pb[9])))
    return Fm, Fx, Fy, Fz, w, Ax, Ay, Az, Aabs


@physics
def force_finish(fx, fy, fz, m):
    """dv_i/dt = F_i / M_i."""
    return fx / m, fy / m, fz / m


@physics
def store_forces(i, fm, fx, fy, fz, vs, sa, sabs, m, force, mdot, vsig, acc, closure,
                 face_sum):
    """Write the force pass's outputs for particle i: F_i, dm_i/dt, v_sig,i, F_i / M_i,
    the face-closure vector sa = sum_j A_ij and the face closure error |sum_j A_ij| /
    sum_j |A_ij| (sabs = sum_j |A_ij|; zero on a regular lattice; docs/method.md
    section 2)."""
    face_sum[i, 0] = sa[0]
    face_sum[i, 1] = sa[1]
    face_sum[i, 2] = sa[2]
    closure[i] = 0.0
    if sabs > 0.0:
        closure[i] = math.sqrt(sa[0] * sa[0] + sa[1] * sa[1] + sa[2] * sa[2]) / sabs
    force[i, 0] = fx
    force[i, 1] = fy
    force[i, 2] = fz
    mdot[i] = fm
    vsig[i] = vs
    acc[i, 0], acc[i, 1], acc[i, 2] = force_finish(fx, fy, fz, m[i])


@physics
def eulerian_predict(m, v, F, mdot, dt):
    """Eulerian frame (paper App. A): kick-kick on m and P = m v.  Returns the predicted
    state (m + dm/dt dt, (P + F dt)/m_pred) at which the rates are re-evaluated, and the
    half-kicked (m + dm/dt dt/2, P + F dt/2)."""
    half = 0.5 * dt
    P = (m * v[0], m * v[1], m * v[2])
    m_pred = m + mdot * dt
    v_pred = ((P[0] + F[0] * dt) / m_pred, (P[1] + F[1] * dt) / m_pred,
              (P[2] + F[2] * dt) / m_pred)
    return m_pred, v_pred, m + mdot * half, (P[0] + F[0] * half, P[1] + F[1] * half,
                                             P[2] + F[2] * half)


@physics
def eulerian_correct(m_half, P_half, F, mdot, dt):
    """Second half kick of the Eulerian frame: (m, v, dv/dt) from the new rates."""
    half = 0.5 * dt
    m = m_half + mdot * half
    v = ((P_half[0] + F[0] * half) / m, (P_half[1] + F[1] * half) / m,
         (P_half[2] + F[2] * half) / m)
    return m, v, (F[0] / m, F[1] / m, F[2] / m)


# -- the gradients pass (GATHER): reads x, H, rho, velocity ----------------------------------
# the accumulator carries gradient_init's sums and i's H, 1/H and fields
@physics(inline="always")
def gradients_init(ins, i, prm):
    x, H, rho, v = ins
    hi = H[i]
    return gradient_init(), hi, 1.0 / hi, gradient_fields(rho, v, i)


@physics(inline="always")
def gradients_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    x, H, rho, v = ins
    a, hi, hinv, fi = acc
    return (gradient_pair(a, kid, dx, dy, dz, r2, hi, hinv, H[j], fi,
                          gradient_fields(rho, v, j)), hi, hinv, fi)


@physics(inline="always")
def gradients_finish(acc, ins, outs, i, prm):
    """Writes B, kappa, grad_rho, grad_p, J, fce, ngb_factor."""
    x, H, rho, v = ins
    B, kappa, grho, gp, J, fce, ngb_factor = outs
    a, hi, hinv, fi = acc
    store_gradients(i, gradient_finish(a, hi, rho[i], prm.alpha_factor, prm.s_v, prm.s_p,
                                       prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma, prm.kid),
                    B, kappa, grho, gp, J, fce, ngb_factor)


# -- the forces pass (ANTISYMMETRIC): reads x, ids, H, h_inv, vol, rho, velocity, B,
# grad_rho, grad_p, J, eta_sfs, mass, fce; a's share: F (3), dm/dt, A_ab (3), |A_ab| (sums)
# and v_sig (a maximum); b's the negatives but for |A| and v_sig
FORCE_MIRROR = "-------++"


@physics(inline="always")
def forces_side(ins, k, prm):
    x, ids, H, h_inv, vol, rho, v, B, grho, gp, J, eta_sfs, m, fce = ins
    return face_state(k, vol, H, h_inv, rho, v, m, fce, B, grho, gp, J, eta_sfs,
                      prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)


@physics(inline="always")
def forces_init(ins, i, Si, prm):
    """Zeros; v_sig = 2 c_i (a particle without neighbours)."""
    z = 0.0
    return z, z, z, z, z, z, z, z, 2.0 * Si[0][9]


@physics(inline="always")
def forces_pair(dx, dy, dz, r2, Sa, Sb, prm, kid):
    Fm, Fx, Fy, Fz, w, Ax, Ay, Az, A = force_pair(dx, dy, dz, r2, Sa, Sb, prm)
    return Fx, Fy, Fz, Fm, Ax, Ay, Az, A, w


@physics(inline="always")
def forces_finish(acc, ins, outs, i, prm):
    """Writes force, mdot, vsig, acc, closure, face_sum."""
    m = ins[12]
    force, mdot, vsig, a, closure, face_sum = outs
    store_forces(i, acc[3], acc[0], acc[1], acc[2], acc[8], (acc[4], acc[5], acc[6]), acc[7],
                 m, force, mdot, vsig, a, closure, face_sum)


# -- shifting: du_i of the law prm.shift_law (schemes/wcmfm/mitigation.py) --------------------------
# 'shifting' (GATHER: the lind and delta_plus laws, a sum over the neighbours within H_i):
# reads x, H, h_inv, vol; 'closure_shifting' (PARTICLE: the closure law, from sum_j A_ij of the
# force pass): reads H, vol, face_sum; both write du
@physics(inline="always")
def shifting_init(ins, i, prm):
    x, H, h_inv, vol = ins
    hinv = h_inv[i]
    return shift_init(), hinv, shift_reference_weight_inv(prm.kid, vol[i], hinv)


@physics(inline="always")
def shifting_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    x, H, h_inv, vol = ins
    g, hinv, wref = acc
    return shift_pair(g, prm.shift_law, kid, dx, dy, dz, r2, hinv, vol[j], wref), hinv, wref


@physics(inline="always")
def shifting_finish(acc, ins, outs, i, prm):
    x, H, h_inv, vol = ins
    (du,) = outs
    du[i, 0], du[i, 1], du[i, 2] = shift_velocity(acc[0], H[i], prm.shift_coefficient,
                                                    prm.shift_max)


@physics(inline="always")
def closure_shifting_update(ins, outs, i, h, box, prm):
    H, vol, face_sum = ins
    (du,) = outs
    g = closure_gradient(row3(face_sum, i), vol[i])
    du[i, 0], du[i, 1], du[i, 2] = shift_velocity(g, H[i], prm.shift_coefficient,
                                                    prm.shift_max)


# -- the mitigation pass (ANTISYMMETRIC): the shifting and density-diffusion exchange added
# to F_i and dm_i/dt (schemes/wcmfm/mitigation.py); reads x, ids, H, h_inv, vol, rho, velocity, B,
# grad_rho, du, J, mass, force, mdot; a's share: the momentum (3) and mass exchanged, b's
# their negatives
MITIGATION_MIRROR = "----"


@physics(inline="always")
def mitigation_side(ins, k, prm):
    x, ids, H, h_inv, vol, rho, v, B, grho, du, J, m, force, mdot = ins
    return mitigation_state(k, vol, H, h_inv, rho, v, B, grho, du, J)


@physics(inline="always")
def mitigation_init(ins, i, Si, prm):
    return 0.0, 0.0, 0.0, 0.0


@physics(inline="always")
def mitigation_pair(dx, dy, dz, r2, Sa, Sb, prm, kid):
    """The exchange with the larger sound speed of the two, c(max(rho_a, rho_b)) (c rises
    with rho for gamma >= 1, falls for gamma < 1: one EOS evaluation per pair); the donor
    state of a shifted face from prm.shift_remap (none without shifting)."""
    shifting = prm.shift_remap if prm.shift_law != SHIFT_NONE else 0
    rho_c = max(Sa[3], Sb[3]) if prm.gamma >= 1.0 else min(Sa[3], Sb[3])
    dm, px, py, pz = mitigation_exchange(dx, dy, dz, r2, prm.kid, Sa, Sb, shifting,
                                         prm.density_diffusion,
                                         sound_speed(rho_c, prm.rho_ref, prm.c_s, prm.gamma))
    return px, py, pz, dm


@physics(inline="always")
def mitigation_finish(acc, ins, outs, i, prm):
    """Writes force, mdot (added to the force pass's) and acc = F / m."""
    m = ins[11]
    force, mdot, a = outs
    mdot[i] += acc[3]
    force[i, 0] += acc[0]
    force[i, 1] += acc[1]
    force[i, 2] += acc[2]
    a[i, 0], a[i, 1], a[i, 2] = force_finish(force[i, 0], force[i, 1], force[i, 2], m[i])


# -- the integrator's WCMFM kicks (PARTICLE passes; h the step) -------------------------------
@physics(inline="always")
def conservative_kick_update(ins, outs, i, h, box, prm):
    """Reads m, v, force, mdot; writes mass, velocity (m, v or the predicted m_pred, v_pred)."""
    m, v, F, mdot = ins
    m_out, v_out = outs
    store_row1_row3(i, conservative_kick(m[i], row3(v, i), row3(F, i), mdot[i], h), m_out,
                    v_out)


@physics(inline="always")
def eulerian_predict_update(ins, outs, i, h, box, prm):
    """Reads m, v, force, mdot; writes m_pred, v_pred, m_half, P_half (h = dt)."""
    m, v, F, mdot = ins
    m_pred, v_pred, m_half, P_half = outs
    mp, vp, mh, Ph = eulerian_predict(m[i], row3(v, i), row3(F, i), mdot[i], h)
    store_row1_row3(i, (mp, vp), m_pred, v_pred)
    store_row1_row3(i, (mh, Ph), m_half, P_half)


@physics(inline="always")
def eulerian_correct_update(ins, outs, i, h, box, prm):
    """Reads m_half, P_half, force, mdot; writes m, v, acc (h = dt)."""
    m_half, P_half, F, mdot = ins
    m, v, a = outs
    mi, vi, ai = eulerian_correct(m_half[i], row3(P_half, i), row3(F, i), mdot[i], h)
    store_row1_row3(i, (mi, vi), m, v)
    for c in range(3):
        a[i, c] = ai[c]
