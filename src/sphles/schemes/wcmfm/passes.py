"""The passes of WCMFM as per-particle *init*, *pair* and *finish* functions
(``scheme.PASSES`` lists what each reads and writes; the shared pieces are in
:mod:`sphles.physics.passes`).

Equations: docs/method.md sections 1-6 (Hopkins 2015; Okraschevski et al. 2026, eq. 4.2-4.4).
"""
import math

from ...jit import physics
from ...kernels import kernel_w_dh, kernel_w_dh_inv, kernel_w_inv
from ...physics.eos import barotropic_pressure, sound_speed
from ...physics.flux import FRAME_EULERIAN, eulerian_signal_velocity, pair_flux, signal_velocity
from ...physics.geometry import (effective_neighbour_number, face_closure_error, mls_apply,
                                 mls_inverse, neighbour_factor, smoothing_length_update)
from ...physics.gradients import (gradient_limiter_factor, limiter_allowance, limiter_alpha,
                                  norm3, positivity_factor)
from ...physics.passes import row3, row6, row9


# -- density: the H solve (docs/method.md section 1) -----------------------------------------
#: Status of :func:`density_finish`.
H_ITERATE, H_CONVERGED, H_CAPPED = 0, 1, 2


@physics
def density_init(kid, h):
    """The self term of n_i = sum_j W(r_ij, H_i) and of dn_i/dH_i."""
    return kernel_w_dh(kid, 0.0, h)


@physics
def density_pair(acc, kid, r2, h, hinv):
    """Add neighbour j at squared distance r2 to (n_i, dn_i/dH_i); hinv = 1/h."""
    if r2 < h * h:
        w, dw = kernel_w_dh_inv(kid, math.sqrt(r2), hinv)
        return acc[0] + w, acc[1] + dw
    return acc


@physics
def density_finish(acc, h, lo, hi, h_cap, n_ngb, tol, factor):
    """One iteration of the H solve (4 pi/3) H^3 n = factor N_ngb: (H_next, lo, hi, status);
    factor is the particle's ngb_factor (the tolerance scales with it).

    status H_CONVERGED: |N_eff - factor N_ngb| <= factor tol at h (H_next = h); H_CAPPED:
    the solution lies beyond the search radius h_cap (the neighbours must be searched
    further); H_ITERATE:
    evaluate again at H_next (a safeguarded Newton step, capped at h_cap).
    """
    nd, dn = acc
    n_ngb = n_ngb * factor
    err = effective_neighbour_number(h, nd) - n_ngb
    if abs(err) <= tol * factor:
        return h, lo, hi, H_CONVERGED
    hn, lo, hi = smoothing_length_update(h, nd, dn, n_ngb, lo, hi)
    if hn > h_cap:
        if h >= h_cap:
            return h, lo, hi, H_CAPPED
        hn = h_cap
    return hn, lo, hi, H_ITERATE


@physics
def particle_volume(m, n, H):
    """rho_i = m_i n_i, V_i = 1/n_i (docs/method.md section 1) and 1/H_i (the pair loops'
    kernel evaluations multiply by it instead of dividing by H per pair)."""
    return m * n, 1.0 / n, 1.0 / H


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
def gradient_finish(acc, hi, rho_i, alpha_factor, s_v, s_p, rho_ref, p_ref, c_s, gamma):
    """(B_i, kappa_i, grad rho_i, grad p_i, J_i, FCE_i, neighbour factor): B = E^-1 with its
    condition number, the limited gradients (grad p = c(rho_i)^2 grad rho, limited with s_p;
    both kept positivity-preserving over the stencil), the face closure error and the
    factor on N_ngb for the next H solve (docs/method.md sections 1-3)."""
    E, sr, su, sv, sw, ex, sx, d2 = acc
    Bm, kappa = mls_inverse(E)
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
    fce = face_closure_error(Bm, sx, E)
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


