"""Pieces every scheme's passes share: array access, the time step, the kicks and drifts,
and the per-step summary (the series.csv columns).

A scheme's own passes (``sphles.schemes.<name>.passes``) are per-particle *init*, *pair* and
*finish* functions; a backend runs each the same way::

    acc = <pass>_init(...)                       # particle i's accumulator
    for j in neighbours(i):                      # the only thing a backend decides
        acc = <pass>_pair(acc, ..., x_ij, i's and j's values)
    out = <pass>_finish(acc, ...)                # i's outputs, stored by the backend

Everything here is a pure function of scalars, tuples and (for the loaders) arrays plus an
index, compiled with ``jit.physics`` for the CPU and, through numba-cuda, as device functions.
"""
import math

import numpy as np

from ..jit import physics
from .eos import barotropic_internal_energy
from .geometry import minimum_image, particle_spacing


# -- array access (shared by all backends) ---------------------------------------------------
@physics
def separation(x, i, j, box):
    """Minimum-image vector x_j - x_i and its squared length; separation(x, j, i) is the
    exact negative (negation and IEEE rounding are symmetric)."""
    dx = minimum_image(x[j, 0] - x[i, 0], box[0])
    dy = minimum_image(x[j, 1] - x[i, 1], box[1])
    dz = minimum_image(x[j, 2] - x[i, 2], box[2])
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@physics
def displacement_squared(x, x0, i, box):
    """|x_i - x0_i|^2 (minimum image): how far particle i moved since x0."""
    dx = minimum_image(x[i, 0] - x0[i, 0], box[0])
    dy = minimum_image(x[i, 1] - x0[i, 1], box[1])
    dz = minimum_image(x[i, 2] - x0[i, 2], box[2])
    return dx * dx + dy * dy + dz * dz


@physics
def interacts(r2, hi, hj):
    """Whether i and j share a face: r_ij < max(H_i, H_j) (docs/method.md section 2)."""
    hm = max(hi, hj)
    return r2 < hm * hm


@physics
def row3(a, i):
    return (a[i, 0], a[i, 1], a[i, 2])


@physics
def row6(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5])


@physics
def row9(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5], a[i, 6], a[i, 7], a[i, 8])


# -- eddy viscosity (paper eq. 4.4) ------------------------------------------------------------
@physics
def filter_width(H, f):
    """Delta_i = f D_K = 2 f H_i."""
    return f * 2.0 * H


# -- time step (docs/method.md section 6) --------------------------------------------------
@physics
def signal_velocity(dx, dy, dz, rinv, dvx, dvy, dvz, c_sum):
    """v_sig,ij = c_i + c_j - min(0, v_ij . x_ij / r) with v_ij = v_j - v_i and c_sum =
    c_i + c_j (2 c_s for the linear EOS; docs/method.md section 6); rinv = 1/r."""
    w = (dvx * dx + dvy * dy + dvz * dz) * rinv
    return c_sum - min(0.0, w)



@physics
def particle_timestep(vol, vsig, rho, eta_sfs, H, courant, eta, diffusion, kid):
    """dt_i = C dx_i / (v_sig,i / 2), limited by 0.25 dx_i^2 rho_i / (eta + eta_SFS,i);
    dx_i = V_i^(1/d) (d the dimension of kernel id ``kid``).  The run's step is the minimum
    over the particles.

    ``diffusion`` = Lambda delta > 0 (the Eulerian frame with density diffusion,
    docs/method.md section 6c): the Courant number becomes 1 / (1/C + Lambda delta h_i/dx_i),
    h_i = H_i/2 (v_sig/2 standing for c), the limit that keeps the kick-kick on m, whose
    predictor takes the last rates, as far inside its stability bound as C alone."""
    dx = particle_spacing(vol, kid)
    if diffusion > 0.0:
        dt = (dx / (0.5 * vsig)) / (1.0 / courant + diffusion * (0.5 * H) / dx)
    else:
        dt = courant * (dx / (0.5 * vsig))
    visc = eta + eta_sfs
    if visc > 0.0:
        dt = min(dt, 0.25 * (dx * dx) * rho / visc)
    return dt


# -- kick-drift-kick (docs/method.md section 6) ----------------------------------------------
@physics
def kick(v, a, h):
    """v + a h."""
    return v[0] + a[0] * h, v[1] + a[1] * h, v[2] + a[2] * h


@physics
def wrap_coordinate(y, box):
    """y folded into [0, box) (the floored modulo, as numpy's mod; a result that rounds to
    box itself becomes 0)."""
    r = y % box
    if r >= box:
        r = 0.0
    return r


@physics
def drift(x, v, dt, box):
    """x + v dt in the periodic box."""
    return (wrap_coordinate(x[0] + v[0] * dt, box[0]),
            wrap_coordinate(x[1] + v[1] * dt, box[1]),
            wrap_coordinate(x[2] + v[2] * dt, box[2]))


@physics
def ale_drift_velocity(v, du):
    """w = v + du: the velocity a shifted particle drifts with (docs/method.md section 6c)."""
    return (v[0] + du[0], v[1] + du[1], v[2] + du[2])


@physics
def conservative_kick(m, v, F, mdot, h):
    """A kick of m and P = m v by h: (m + dm/dt h, (m v + F h) / (m + dm/dt h)) (the
    Lagrangian frame with mass exchange, docs/method.md section 6c)."""
    m_new = m + mdot * h
    s = 1.0 / m_new
    return m_new, ((m * v[0] + F[0] * h) * s, (m * v[1] + F[1] * h) * s,
                   (m * v[2] + F[2] * h) * s)


# -- the integrator's particle updates (engine.PARTICLE: ins, outs, i, h, box, prm) --------
@physics
def kick_update(ins, outs, i, h, box, prm):
    """Reads v, acc; writes the velocity v + acc h."""
    v, a = ins
    (out,) = outs
    out[i, 0], out[i, 1], out[i, 2] = kick(row3(v, i), row3(a, i), h)


# the drifts update x in place (x is their only output and not one of their inputs: the
# kernel then holds one descriptor of it)
@physics
def drift_update(ins, outs, i, h, box, prm):
    """Reads v; x -> x + v h in the box."""
    (v,) = ins
    (x,) = outs
    x[i, 0], x[i, 1], x[i, 2] = drift(row3(x, i), row3(v, i), h, box)


@physics
def ale_drift_update(ins, outs, i, h, box, prm):
    """Reads v, du; x -> x + (v + du) h in the box (a shifted particle's drift)."""
    v, du = ins
    (x,) = outs
    x[i, 0], x[i, 1], x[i, 2] = drift(row3(x, i), ale_drift_velocity(row3(v, i), row3(du, i)),
                                      h, box)


@physics
def advance_update(ins, outs, i, h, box, prm):
    """Reads base and rate (one component each); writes base + rate h."""
    base, rate = ins
    (out,) = outs
    out[i] = base[i] + rate[i] * h


@physics
def copy_update(ins, outs, i, h, box, prm):
    """Reads a one-component field; writes its copy."""
    (out,) = outs
    out[i] = ins[0][i]


@physics
def store_row1_row3(i, pair, a1, a3):
    """a1[i], a3[i, :] = pair (a scalar and a 3-tuple)."""
    a1[i] = pair[0]
    for c in range(3):
        a3[i, c] = pair[1][c]


# -- the per-step summary: series.csv columns and the state checks ---------------------------
#: An explicit cast to float64 (a float literal would be of the run's type in a float32 build,
#: see jit.real_variant).
f64 = np.float64

@physics
def vorticity_squared(J):
    """|curl v|^2 from J (J[3a+b] = dv_a/dx_b)."""
    wx = J[7] - J[5]
    wy = J[2] - J[6]
    wz = J[3] - J[1]
    return wx * wx + wy * wy + wz * wz


@physics
def deviatoric_strain_squared(J):
    """2 S_d : S_d, S_d the deviatoric strain rate."""
    tr = (J[0] + J[4] + J[8]) / 3.0
    d0 = J[0] - tr
    d1 = J[4] - tr
    d2 = J[8] - tr
    s01 = 0.5 * (J[1] + J[3])
    s02 = 0.5 * (J[2] + J[6])
    s12 = 0.5 * (J[5] + J[7])
    return 2.0 * (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (s01 * s01 + s02 * s02 + s12 * s12))


@physics
def _finite3(a):
    return math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])


@physics
def summary_terms(m, x, v, a, H, rho, vol, kappa, J, eta_sfs, dt, closure, rho_ref, p_ref,
                  c_s, gamma):
    """Particle i's share of the step summary (order of schemes.SERIES_SUMS, _MINS, _MAXS):
    sums (m, m |v|^2, m v, V |curl v|^2, V eta_SFS 2 S_d:S_d, non-finite flag, m u(rho), V),
    minima (rho, H, dt_i), maxima (rho, |v|, kappa, H, face closure error)."""
    bad = 0.0
    if not (_finite3(x) and _finite3(v) and _finite3(a) and math.isfinite(rho)
            and math.isfinite(H)):
        bad = 1.0
    v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    # float64 throughout (f64 promotes float32: the reductions accumulate over N
    # particles, and u(rho) cancels to O(rho - rho_ref)), so that the three tuples are
    # homogeneous in any precision.
    sums = (f64(m), f64(m * v2), f64(m * v[0]), f64(m * v[1]), f64(m * v[2]),
            f64(vol * vorticity_squared(J)),
            f64(vol * eta_sfs * deviatoric_strain_squared(J)), f64(bad),
            f64(m) * barotropic_internal_energy(f64(rho), f64(rho_ref), f64(p_ref),
                                                  f64(c_s), f64(gamma)), f64(vol))
    return (sums, (f64(rho), f64(H), f64(dt)),
            (f64(rho), f64(math.sqrt(v2)), f64(kappa), f64(H), f64(closure)))
