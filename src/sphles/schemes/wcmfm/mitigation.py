"""Noise mitigation beyond the paper: particle shifting (an ALE frame) and density diffusion
for WCMFM (docs/method.md section 6c; the shifting velocity's law and cap, shared with
delta+-SPH: :mod:`sphles.physics.shifting`).

Both move mass across the faces of the MFM particles, so both are written as one antisymmetric
pairwise exchange of mass and momentum over the face A_ij (the *mitigation* pass, after the
force pass; its rates add to dm_i/dt and F_i):

- **shifting** (Xu et al. 2009; Lind et al. 2012; Sun et al. 2017): particle i moves with
  w_i = v_i + du_i instead of v_i.  The face then moves with the contact plus the mean shift
  du_f = (du_i + du_j)/2, and sweeps the mass rho_d (du_f . n) |A_ij| per unit time from the
  side it moves into (donor d; the first-order upwind state), with its momentum m v_d.  With
  du = 0 the scheme is MFM exactly.  The laws for du_i (:func:`shift_velocity`):
  ``lind`` du = -A H U g, g = sum_j V_j grad_i W_ij (Fickian, Lind et al. 2012, with the
  particle speed replaced by a constant U_ref so that the law is Galilean invariant);
  ``delta_plus`` the same with the anti-clustering weight 1 + R (W_ij / W(dx_i))^n, R = 0.2,
  n = 4 (Sun, Colagrossi, Marrone & Zhang 2017, eq. 12);
  ``closure`` g = sum_j A_ij / V_i, the face-closure vector of the last force pass: it
  vanishes where the faces close (a regular arrangement) and points where the background
  pressure pushes a particle whose faces do not close (the force -p sum_j A_ij that carries
  the implicit SFS noise, docs/results.md); the shift moves the particle that way without
  giving it momentum.
- **density diffusion** (Molteni & Colagrossi 2009; Antuono et al. 2010): the delta-SPH term
  delta h c sum_j psi_ij . grad W_ij V_j in MFM form, with V_i V_j grad_i W_ij -> A_ij / 2:
  dm_i/dt = delta c h_ij [(rho_j - rho_i)/r - (grad rho_i + grad rho_j) . e / 2] (e . A_ij),
  e = x_ij / r, h_ij = (H_i + H_j)/4 (the delta-SPH h is half the support).  The bracket is the
  jump of the two linear reconstructions at the midpoint over r: zero for a linear density
  (the renormalised correction of Antuono et al.).  The exchanged mass carries the mean
  velocity (v_i + v_j)/2: momentum is conserved and the term adds no velocity dissipation of
  its own at first order.

Both rates are antisymmetric in (i, j) bit for bit when evaluated with the operands in id
order, as the force pass does: mass and momentum are conserved to round-off.
"""
import math

from ...jit import physics
from ...kernels import PLANAR, kernel_w_dw, kernel_w_dw_inv
from ...physics.shifting import DELTA_PLUS_R
from .geometry import pair_face_area

SHIFT_NONE = 0
SHIFT_LIND = 1
SHIFT_DELTA_PLUS = 2
SHIFT_CLOSURE = 3
SHIFT_LAWS = {"none": SHIFT_NONE, "lind": SHIFT_LIND, "delta_plus": SHIFT_DELTA_PLUS,
              "closure": SHIFT_CLOSURE}
#: default A of each law (du = -A H U_ref g): the shift is an explicit diffusion of the
#: particle concentration with D = A H U_ref, stable for D dt <~ dx^2 / 6, i.e. A <~ 1 /
#: (6 Ma C (H/dx)^2 ...) ~ 0.5-0.8 at Ma = 0.2, C = 0.4; the defaults are the largest of
#: {0.1, 0.25, 0.5, 1, 2} that keep the face-closure error of a jittered lattice falling
#: (measured in docs/noise_mitigation.md; Lind's A = 2 and Sun's 2 overshoot there)
SHIFT_COEFFICIENTS = {SHIFT_NONE: 0.0, SHIFT_LIND: 0.5, SHIFT_DELTA_PLUS: 0.25,
                      SHIFT_CLOSURE: 0.25}
#: donor state of the mass a shifted face sweeps (scheme.shifting_remap)
SHIFT_REMAP_DONOR = 1
SHIFT_REMAP_LINEAR = 2
SHIFT_REMAPS = {"donor": SHIFT_REMAP_DONOR, "linear": SHIFT_REMAP_LINEAR}
def diffusion_eigenvalue(kid, H):
    """Lambda: the largest eigenvalue of the density-diffusion operator on a cubic lattice in
    units of c h / dx^2 (per unit delta; docs/method.md section 6c): the largest over the
    lattice's shortest waves k of 2 sum_j V_j G_ij (1 - cos k.x_ij), G = -W'(r)/r, for the
    kernel support H in lattice spacings (the SPH form of the MFM exchange,
    A_ij -> 2 V_i V_j grad W).  3.70 for Wendland C4 with the H of N_ngb = 128 (the
    checkerboard wave).  A planar kernel id sums over the square lattice."""
    reach = int(math.ceil(H))
    layers = range(-reach, reach + 1) if kid < PLANAR else (0,)
    waves = ((math.pi, math.pi, math.pi), (math.pi, 0.0, 0.0), (math.pi, math.pi, 0.0))
    sums = [0.0] * len(waves)
    for i in range(-reach, reach + 1):
        for j in range(-reach, reach + 1):
            for k in layers:
                r = math.sqrt(i * i + j * j + k * k)
                if r == 0.0 or r >= H:
                    continue
                g = -kernel_w_dw(kid, r, H)[1] / r
                for w, (a, b, c) in enumerate(waves):
                    sums[w] += 2.0 * g * (1.0 - math.cos(a * i + b * j + c * k))
    return max(sums)


@physics
def shift_init():
    """Accumulator of g_i = sum_j w_ij V_j grad_i W(r_ij, H_i)."""
    return (0.0, 0.0, 0.0)


@physics
def shift_pair(acc, law, kid, dx, dy, dz, r2, hinv, vol_j, w_ref_inv):
    """Add neighbour j (x_ij = (dx, dy, dz) = x_j - x_i, within H_i) to g_i.

    grad_i W_ij = -dW/dr x_ij / r.  delta_plus weights it by 1 + R (W_ij / W(dx_i))^n,
    w_ref_inv = 1 / W(dx_i, H_i)."""
    if r2 <= 0.0 or r2 * hinv * hinv >= 1.0:
        return acc
    r = math.sqrt(r2)
    w, dw = kernel_w_dw_inv(kid, r, hinv)
    c = -dw * vol_j / r
    if law == SHIFT_DELTA_PLUS:
        q = w * w_ref_inv
        q2 = q * q
        c *= 1.0 + DELTA_PLUS_R * (q2 * q2)
    return (acc[0] + c * dx, acc[1] + c * dy, acc[2] + c * dz)


@physics
def closure_gradient(face_sum, vol):
    """g_i of the closure law: sum_j A_ij / V_i."""
    s = 1.0 / vol
    return (face_sum[0] * s, face_sum[1] * s, face_sum[2] * s)


@physics(inline="always")
def mitigation_pair(dx, dy, dz, r2, kid, Sa, Sb, shifting, delta, c_s):
    """(dm, Fx, Fy, Fz) of particle a (the lower id) from the mitigation fluxes over its face
    with b; b receives the exact negatives.  Zero for r >= max(H_a, H_b).

    S = (V, H, 1/H, rho, (vx, vy, vz), B, grad rho, du, J): the particle's side (see
    :func:`mitigation_state`).  ``shifting``: 0 (du does not move the faces), or the donor
    state of the swept mass: SHIFT_REMAP_DONOR (the particle's values) or
    SHIFT_REMAP_LINEAR (its limited linear reconstruction at the face midpoint);
    ``delta``: the density-diffusion coefficient (0: off); c_s the larger sound speed."""
    Va, Ha, hia, ra, va, Ba, ga, ua, Ja = Sa
    Vb, Hb, hib, rb, vb, Bb, gb, ub, Jb = Sb
    hm = max(Ha, Hb)
    if r2 >= hm * hm or r2 <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    Ax, Ay, Az = pair_face_area(kid, dx, dy, dz, r, Va, Ha, hia, Ba, Vb, Hb, hib, Bb)
    dm = 0.0
    px = 0.0
    py = 0.0
    pz = 0.0
    if shifting > 0:
        # mass swept by the face moving with du_f: rho_d (du_f . A), donor d the side ahead,
        # its state at the face: the particle's own (shifting = 1) or its limited linear
        # reconstruction at the midpoint (2)
        s = 0.5 * ((ua[0] + ub[0]) * Ax + (ua[1] + ub[1]) * Ay + (ua[2] + ub[2]) * Az)
        if s > 0.0:
            hx = -0.5 * dx
            hy = -0.5 * dy
            hz = -0.5 * dz
            rd, vd, gd, Jd = rb, vb, gb, Jb
        else:
            hx = 0.5 * dx
            hy = 0.5 * dy
            hz = 0.5 * dz
            rd, vd, gd, Jd = ra, va, ga, Ja
        vfx = vd[0]
        vfy = vd[1]
        vfz = vd[2]
        if shifting == SHIFT_REMAP_LINEAR:
            rd = rd + gd[0] * hx + gd[1] * hy + gd[2] * hz
            vfx += Jd[0] * hx + Jd[1] * hy + Jd[2] * hz
            vfy += Jd[3] * hx + Jd[4] * hy + Jd[5] * hz
            vfz += Jd[6] * hx + Jd[7] * hy + Jd[8] * hz
        dm = rd * s
        px = dm * vfx
        py = dm * vfy
        pz = dm * vfz
    if delta > 0.0:
        rinv = 1.0 / r
        ex = dx * rinv
        ey = dy * rinv
        ez = dz * rinv
        jump = (rb - ra) * rinv - 0.5 * ((ga[0] + gb[0]) * ex + (ga[1] + gb[1]) * ey
                                         + (ga[2] + gb[2]) * ez)
        m_d = delta * c_s * 0.25 * (Ha + Hb) * jump * (ex * Ax + ey * Ay + ez * Az)
        dm += m_d
        h = 0.5 * m_d
        px += h * (va[0] + vb[0])
        py += h * (va[1] + vb[1])
        pz += h * (va[2] + vb[2])
    return dm, px, py, pz


@physics
def mitigation_state(i, vol, H, h_inv, rho, v, B, grho, du, J):
    """Particle i's side of :func:`mitigation_pair`."""
    return (vol[i], H[i], h_inv[i], rho[i], (v[i, 0], v[i, 1], v[i, 2]),
            (B[i, 0], B[i, 1], B[i, 2], B[i, 3], B[i, 4], B[i, 5]),
            (grho[i, 0], grho[i, 1], grho[i, 2]), (du[i, 0], du[i, 1], du[i, 2]),
            (J[i, 0], J[i, 1], J[i, 2], J[i, 3], J[i, 4], J[i, 5], J[i, 6], J[i, 7], J[i, 8]))
