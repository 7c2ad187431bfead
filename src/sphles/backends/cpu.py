"""Numba CPU backend: parallel gather loops (prange over particles) over the physics functions.

Per-particle passes (H solve, gradients) gather: each particle loops over its own
neighbours and writes only its own outputs.  The force pass evaluates each pair once, for
the lower index, and scatters +F / -F into per-chunk buffers (see ``forces``).  No atomics;
results do not depend on the thread count.  Pair fluxes are evaluated with the operands
ordered by particle index, so the pair momentum exchange is antisymmetric bit for bit.
"""
import math

import numpy as np
from numba import prange

from ..jit import loop, physics
from ..kernels import kernel_w, kernel_w_dh, kernel_w_dw
from ..physics.eos import barotropic_pressure
from ..physics.flux import (FRAME_EULERIAN, eulerian_signal_velocity, pair_flux,
                            signal_velocity)
from ..physics.geometry import (effective_neighbour_number, face_area, minimum_image,
                                mls_inverse, smoothing_length_update)
from ..physics.gradients import gradient_limiter_factor, limiter_alpha, norm3


@physics
def separation(x, i, j, box):
    """Minimum-image vector x_j - x_i and its squared length (antisymmetric bit for bit)."""
    dx = minimum_image(x[j, 0] - x[i, 0], box[0])
    dy = minimum_image(x[j, 1] - x[i, 1], box[1])
    dz = minimum_image(x[j, 2] - x[i, 2], box[2])
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@loop
def solve_smoothing_lengths(x, box, start, end, nbr, H, Hs, n_out, kid, n_ngb, tol, max_iter):
    """Solve (4 pi/3) H_i^3 n_i = N_ngb per particle (METHOD.md section 1) in place.

    H holds the initial guess and receives the solution, n_out the number density
    n_i = sum_j W(r_ij, H_i) (self included).  H is capped at the search radius Hs.
    Returns the number of particles that did not converge within Hs (they need a larger
    search radius) or within max_iter iterations.
    """
    n = x.shape[0]
    bad = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        h = min(H[i], Hs[i])
        lo = 0.0
        hi = -1.0
        nd = 0.0
        ok = False
        for it in range(max_iter):
            w0, dw0 = kernel_w_dh(kid, 0.0, h)
            nd = w0
            dn = dw0
            for k in range(start[i], end[i]):
                j = nbr[k]
                dx, dy, dz, r2 = separation(x, i, j, box)
                if r2 < h * h:
                    w, dw = kernel_w_dh(kid, math.sqrt(r2), h)
                    nd += w
                    dn += dw
            err = effective_neighbour_number(h, nd) - n_ngb
            if abs(err) <= tol:
                ok = True
                break
            hn, lo, hi = smoothing_length_update(h, nd, dn, n_ngb, lo, hi)
            if hn > Hs[i]:
                if h >= Hs[i]:
                    break  # needs a larger search radius
                hn = Hs[i]
            h = hn
        H[i] = h
        n_out[i] = nd
        if not ok:
            bad[i] = 1
    return bad.sum()


@loop
def gradients(x, box, start, end, nbr, H, rho, v, kid, c_s, alpha_factor, s_v, s_p,
              B_out, kappa_out, grho_out, gp_out, J_out):
    """MLS matrix B_i, its condition number, and limited gradients of rho, p and v.

    grad f_i = B_i sum_{r<H_i} W(r, H_i) x_ij (f_j - f_i) (METHOD.md section 3); the
    per-particle limiter uses the extremes of f_j - f_i over r < max(H_i, H_j).  The pressure
    gradient is c_s^2 grad rho (barotropic EOS), limited with its own constant s_p.
    """
    n = x.shape[0]
    for i in prange(n):
        hi = H[i]
        ri = rho[i]
        ui, vi, wi = v[i, 0], v[i, 1], v[i, 2]
        e0 = e1 = e2 = e3 = e4 = e5 = 0.0
        sr0 = sr1 = sr2 = 0.0
        su0 = su1 = su2 = 0.0
        sv0 = sv1 = sv2 = 0.0
        sw0 = sw1 = sw2 = 0.0
        rmax = rmin = umax = umin = vmax = vmin = wmax = wmin = 0.0
        for k in range(start[i], end[i]):
            j = nbr[k]
            dx, dy, dz, r2 = separation(x, i, j, box)
            hm = max(hi, H[j])
            if r2 >= hm * hm:
                continue
            dr = rho[j] - ri
            du = v[j, 0] - ui
            dv = v[j, 1] - vi
            dw = v[j, 2] - wi
            rmax = max(rmax, dr); rmin = min(rmin, dr)
            umax = max(umax, du); umin = min(umin, du)
            vmax = max(vmax, dv); vmin = min(vmin, dv)
            wmax = max(wmax, dw); wmin = min(wmin, dw)
            if r2 < hi * hi:
                wk = kernel_w(kid, math.sqrt(r2), hi)
                wx = wk * dx
                wy = wk * dy
                wz = wk * dz
                e0 += wx * dx; e1 += wx * dy; e2 += wx * dz
                e3 += wy * dy; e4 += wy * dz; e5 += wz * dz
                sr0 += wx * dr; sr1 += wy * dr; sr2 += wz * dr
                su0 += wx * du; su1 += wy * du; su2 += wz * du
                sv0 += wx * dv; sv1 += wy * dv; sv2 += wz * dv
                sw0 += wx * dw; sw1 += wy * dw; sw2 += wz * dw
        Bm, kappa = mls_inverse((e0, e1, e2, e3, e4, e5))
        alpha = limiter_alpha(kappa, alpha_factor)
        for c in range(6):
            B_out[i, c] = Bm[c]
        kappa_out[i] = kappa
        # rho
        g0 = Bm[0] * sr0 + Bm[1] * sr1 + Bm[2] * sr2
        g1 = Bm[1] * sr0 + Bm[3] * sr1 + Bm[4] * sr2
        g2 = Bm[2] * sr0 + Bm[4] * sr1 + Bm[5] * sr2
        gn = norm3(g0, g1, g2)
        br = gradient_limiter_factor(gn, rmax, rmin, hi, alpha, 0.0)
        bp = gradient_limiter_factor(gn, rmax, rmin, hi, alpha, s_p)
        c2 = c_s * c_s
        grho_out[i, 0] = br * g0; grho_out[i, 1] = br * g1; grho_out[i, 2] = br * g2
        gp_out[i, 0] = bp * c2 * g0; gp_out[i, 1] = bp * c2 * g1; gp_out[i, 2] = bp * c2 * g2
        # velocity rows
        g0 = Bm[0] * su0 + Bm[1] * su1 + Bm[2] * su2
        g1 = Bm[1] * su0 + Bm[3] * su1 + Bm[4] * su2
        g2 = Bm[2] * su0 + Bm[4] * su1 + Bm[5] * su2
        b = gradient_limiter_factor(norm3(g0, g1, g2), umax, umin, hi, alpha, s_v)
        J_out[i, 0] = b * g0; J_out[i, 1] = b * g1; J_out[i, 2] = b * g2
        g0 = Bm[0] * sv0 + Bm[1] * sv1 + Bm[2] * sv2
        g1 = Bm[1] * sv0 + Bm[3] * sv1 + Bm[4] * sv2
        g2 = Bm[2] * sv0 + Bm[4] * sv1 + Bm[5] * sv2
        b = gradient_limiter_factor(norm3(g0, g1, g2), vmax, vmin, hi, alpha, s_v)
        J_out[i, 3] = b * g0; J_out[i, 4] = b * g1; J_out[i, 5] = b * g2
        g0 = Bm[0] * sw0 + Bm[1] * sw1 + Bm[2] * sw2
        g1 = Bm[1] * sw0 + Bm[3] * sw1 + Bm[4] * sw2
        g2 = Bm[2] * sw0 + Bm[4] * sw1 + Bm[5] * sw2
        b = gradient_limiter_factor(norm3(g0, g1, g2), wmax, wmin, hi, alpha, s_v)
        J_out[i, 6] = b * g0; J_out[i, 7] = b * g1; J_out[i, 8] = b * g2


#: Fixed number of particle chunks of the force pass.  Each chunk accumulates into its own
#: buffer and the buffers are summed in chunk order, so forces are bit-for-bit the same for
#: any thread count (and any threading layer's scheduling).
FORCE_CHUNKS = 8


@loop
def forces(x, box, start, end, nbr, H, vol, rho, v, B, grho, gp, J, eta_sfs, kid,
           rho_ref, p_ref, c_s, eta, visc_mode, visc_limit, psi1, psi2, riemann, frame,
           fbuf, vbuf, force_out, vsig_out, dm_out):
    """Total MFM force on every particle (paper eq. 4.2), its mass change rate (Eulerian
    frame; zero in the Lagrangian frame) and its largest signal velocity.

    Each pair with r < max(H_i, H_j) is evaluated once, by its lower index i < j, and its
    flux added to i and subtracted from j (exact antisymmetry, half the work of a gather).
    fbuf (FORCE_CHUNKS, N, 4: mass, momentum) and vbuf (FORCE_CHUNKS, N) are scratch
    buffers.
    """
    n = x.shape[0]
    T = fbuf.shape[0]
    for c in prange(T):
        for i in range(n):
            fbuf[c, i, 0] = 0.0
            fbuf[c, i, 1] = 0.0
            fbuf[c, i, 2] = 0.0
            fbuf[c, i, 3] = 0.0
            vbuf[c, i] = 2.0 * c_s
        for i in range(c * n // T, (c + 1) * n // T):
            hi = H[i]
            Pa = (vol[i], hi, rho[i], barotropic_pressure(rho[i], rho_ref, p_ref, c_s),
                  v[i, 0], v[i, 1], v[i, 2])
            Ba = (B[i, 0], B[i, 1], B[i, 2], B[i, 3], B[i, 4], B[i, 5])
            gra = (grho[i, 0], grho[i, 1], grho[i, 2])
            gpa = (gp[i, 0], gp[i, 1], gp[i, 2])
            Ja = (J[i, 0], J[i, 1], J[i, 2], J[i, 3], J[i, 4], J[i, 5], J[i, 6], J[i, 7],
                  J[i, 8])
            fm = fx = fy = fz = 0.0
            vs = 2.0 * c_s
            for k in range(start[i], end[i]):
                j = np.int64(nbr[k])
                if j <= i:
                    continue
                dx, dy, dz, r2 = separation(x, i, j, box)
                hm = max(hi, H[j])
                if r2 >= hm * hm:
                    continue
                r = math.sqrt(r2)
                Fm, Fx, Fy, Fz = pair_flux(
                    dx, dy, dz, r, kid, Pa, Ba, gra, gpa, Ja, eta_sfs[i],
                    (vol[j], H[j], rho[j], barotropic_pressure(rho[j], rho_ref, p_ref, c_s),
                     v[j, 0], v[j, 1], v[j, 2]),
                    (B[j, 0], B[j, 1], B[j, 2], B[j, 3], B[j, 4], B[j, 5]),
                    (grho[j, 0], grho[j, 1], grho[j, 2]), (gp[j, 0], gp[j, 1], gp[j, 2]),
                    (J[j, 0], J[j, 1], J[j, 2], J[j, 3], J[j, 4], J[j, 5], J[j, 6], J[j, 7],
                     J[j, 8]),
                    eta_sfs[j], c_s, eta, visc_mode, visc_limit, psi1, psi2, riemann, frame)
                fx += Fx
                fy += Fy
                fz += Fz
                fm += Fm
                fbuf[c, j, 0] -= Fx
                fbuf[c, j, 1] -= Fy
                fbuf[c, j, 2] -= Fz
                fbuf[c, j, 3] -= Fm
                w = signal_velocity(dx, dy, dz, r, v[j, 0] - v[i, 0], v[j, 1] - v[i, 1],
                                    v[j, 2] - v[i, 2], c_s)
                if frame == FRAME_EULERIAN:
                    w = max(w, eulerian_signal_velocity(v[i, 0], v[i, 1], v[i, 2],
                                                        v[j, 0], v[j, 1], v[j, 2], c_s))
                vs = max(vs, w)
                vbuf[c, j] = max(vbuf[c, j], w)
            fbuf[c, i, 0] += fx
            fbuf[c, i, 1] += fy
            fbuf[c, i, 2] += fz
            fbuf[c, i, 3] += fm
            vbuf[c, i] = max(vbuf[c, i], vs)
    for i in prange(n):
        sx = sy = sz = sm = 0.0
        vm = 0.0
        for c in range(T):
            sx += fbuf[c, i, 0]
            sy += fbuf[c, i, 1]
            sz += fbuf[c, i, 2]
            sm += fbuf[c, i, 3]
            vm = max(vm, vbuf[c, i])
        force_out[i, 0] = sx
        force_out[i, 1] = sy
        force_out[i, 2] = sz
        dm_out[i] = sm
        vsig_out[i] = vm


@loop
def face_areas(x, box, start, end, nbr, H, vol, B, kid, out):
    """A_ij for every neighbour-list entry (out has shape (len(nbr), 3)), computed as the
    force loop does: for the ordered pair (a, b), a < b, and negated on b's side; zero for
    entries with r >= max(H_i, H_j)."""
    n = x.shape[0]
    for i in prange(n):
        for k in range(start[i], end[i]):
            j = nbr[k]
            ia = np.int64(min(i, j))
            ib = np.int64(max(i, j))
            dx, dy, dz, r2 = separation(x, ia, ib, box)
            hm = max(H[ia], H[ib])
            ax = ay = az = 0.0
            if r2 < hm * hm:
                r = math.sqrt(r2)
                Wa = dWa = Wb = dWb = 0.0
                if r < H[ia]:
                    Wa, dWa = kernel_w_dw(kid, r, H[ia])
                if r < H[ib]:
                    Wb, dWb = kernel_w_dw(kid, r, H[ib])
                ax, ay, az = face_area(dx, dy, dz, r, vol[ia], Wa, dWa,
                                       (B[ia, 0], B[ia, 1], B[ia, 2], B[ia, 3], B[ia, 4], B[ia, 5]),
                                       vol[ib], Wb, dWb,
                                       (B[ib, 0], B[ib, 1], B[ib, 2], B[ib, 3], B[ib, 4], B[ib, 5]))
                if ia != i:
                    ax = -ax; ay = -ay; az = -az
            out[k, 0] = ax
            out[k, 1] = ay
            out[k, 2] = az


@loop
def eddy_viscosities(J, rho, H, filter_width, C, model, out):
    """eta_SFS_i = model(J_i, rho_i, Delta_i, C) with Delta_i = filter_width * 2 H_i."""
    n = J.shape[0]
    for i in prange(n):
        out[i] = model((J[i, 0], J[i, 1], J[i, 2], J[i, 3], J[i, 4], J[i, 5], J[i, 6],
                        J[i, 7], J[i, 8]), rho[i], filter_width * 2.0 * H[i], C)


@loop
def count_interacting(x, box, start, end, nbr, H):
    """Number of list entries with r_ij < max(H_i, H_j) (ordered pairs), for benchmarks."""
    n = x.shape[0]
    cnt = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        c = 0
        for k in range(start[i], end[i]):
            j = nbr[k]
            _, _, _, r2 = separation(x, i, j, box)
            hm = max(H[i], H[j])
            if r2 < hm * hm:
                c += 1
        cnt[i] = c
    return cnt.sum()
