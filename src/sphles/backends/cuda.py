"""CUDA backend (numba-cuda): the passes of the schemes (:mod:`sphles.schemes`) as GPU kernels.

- The state lives on the device between steps; the host sees the per-step reduction
  (``summary``: series.csv, dt, state checks) and full fields only for snapshots and
  checkpoints (``to_host``).
- Neighbours come from a cell grid built on the device: cell key per particle (Morton rank
  of its cell), counting sort (atomic histogram, exclusive scan, scatter, then each cell's
  segment sorted by previous index so the order is deterministic), and the particles
  themselves re-sorted into that order.  No neighbour list is stored: every pass walks the
  (2 CELL_SPLIT + 1)^3 cells (of width >= R / CELL_SPLIT) around the particle's cell,
  skipping those wholly beyond the search radius (visited_rank).  As on the CPU, the grid is kept
  while max H + 2 d_max < R (d_max: largest displacement since the build), so it is rebuilt
  only every few steps.
- Gather form, one thread per particle, no atomics on floating-point data.  Each pair's flux
  is evaluated with the particle of the lower id as 'a' (schemes.wcmfm.passes.force_pair), so the
  two particles of a pair compute it bit for bit identically (FMA contraction by NVVM
  included) and receive exact negatives.
- Kernels call the CPU-compiled physics functions; numba-cuda compiles them again as device
  functions.  Under the CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``) the kernels run as
  Python and call the CPU-compiled functions, so kernels unwrap the simulator's array
  proxies with :func:`raw` first.

Every kernel's argument types are declared in :data:`KERNELS` (checked at each launch under
the simulator, used to compile to PTX without a GPU in the tests).
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np
from numba import cuda, types

from .. import neighbours as nb
from ..jit import physics, real_variant, source_variant, used_constants
from ..physics.geometry import minimum_image
from ..physics.mitigation import (SHIFT_CLOSURE, SHIFT_NONE, ale_drift_velocity,
                                  closure_gradient, mitigation_pair, mitigation_state,
                                  shift_init, shift_pair, shift_reference_weight_inv,
                                  shift_velocity)
from ..physics.passes import (conservative_kick, displacement_squared, drift, filter_width,
                              interacts, kick, particle_timestep, row3, row9, separation,
                              store_row1_row3, summary_terms)
from ..schemes.wcmfm.passes import (H_CONVERGED, H_ITERATE, density_finish, density_init,
                                    density_pair, eulerian_correct, eulerian_predict,
                                    face_state, force_finish, force_pair, gradient_fields,
                                    gradient_finish, gradient_init, gradient_pair,
                                    particle_volume, store_forces, store_gradients)
from ..physics.eos import sound_speed
from ..physics.flux import FRAME_EULERIAN
from ..schemes import SERIES_MAXS, SERIES_MINS, SERIES_SUMS, real_params, with_step
from ..schemes.wcmfm.scheme import SchemeParams, mass_exchange
from .base import Backend, NeighbourRadiusError

SIMULATOR = bool(numba.config.ENABLE_CUDASIM)
#: Cells per search radius of the device grid: the walk visits (2 CELL_SPLIT + 1)^3 cells of
#: width >= R / CELL_SPLIT and skips those wholly beyond the cull radius (visited_rank).
#: The simulator calls a device function per visited cell from Python: coarser cells there.
CELL_SPLIT = 2 if SIMULATOR else 3
# The simulator runs every thread as a Python thread: small blocks keep it fast.
#: Threads per block of the particle kernels (a power of two: the reductions halve it).
TPB = 32 if SIMULATOR else 128
#: Blocks of the grid-stride reductions (partials copied to the host: REDUCE_BLOCKS rows).
REDUCE_BLOCKS = 2 if SIMULATOR else 256
#: Items per block of the exclusive scan (SCAN_TPB threads x 4).
SCAN_TPB = 32 if SIMULATOR else 256
SCAN_CHUNK = 4 * SCAN_TPB
N_SUMS, N_MINS, N_MAXS = len(SERIES_SUMS), len(SERIES_MINS), len(SERIES_MAXS)

if SIMULATOR:
    def raw(a):
        """The simulator's in-kernel array proxy -> the numpy array behind it, which the
        CPU-compiled physics functions accept."""
        item = a.__dict__.get("_item") if hasattr(a, "__dict__") else None
        return item._ary if item is not None else a
else:
    @cuda.jit(device=True)
    def raw(a):
        return a


# -- grid helpers (scalars only: shared by kernels, compiled like the physics) -------------
@physics
def visits(reach, nc):
    """Cells visited along one axis: all of them if the 2 reach + 1 window wraps onto
    itself."""
    return nc if 2 * reach + 1 >= nc else 2 * reach + 1


@physics
def visited_cell(q, cf, g):
    """Flat index of the q-th cell visited around flat cell cf; g = (n0, n1, n2, reach)."""
    n0, n1, n2, reach = g
    k1 = visits(reach, n1)
    k2 = visits(reach, n2)
    a = q // (k1 * k2)
    b = (q // k2) % k1
    e = q % k2
    c0 = cf // (n1 * n2)
    c1 = (cf // n2) % n1
    c2 = cf % n2
    ca = a if 2 * reach + 1 >= n0 else (c0 - reach + a + n0) % n0
    cb = b if 2 * reach + 1 >= n1 else (c1 - reach + b + n1) % n1
    ce = e if 2 * reach + 1 >= n2 else (c2 - reach + e + n2) % n2
    return (ca * n1 + cb) * n2 + ce


@physics
def cell_gap2(x0, x1, x2, cf, box, g):
    """Squared distance from the point x to the nearest point of the (periodic) cell cf."""
    n0, n1, n2, _ = g
    c0 = cf // (n1 * n2)
    c1 = (cf // n2) % n1
    c2 = cf % n2
    return (_axis_gap(x0, c0, n0, box[0]) ** 2 + _axis_gap(x1, c1, n1, box[1]) ** 2
            + _axis_gap(x2, c2, n2, box[2]) ** 2)


@physics
def _axis_gap(y, c, n, length):
    """Distance along one axis from y to the cell c of n (0 inside it)."""
    w = length / float(n)
    d = minimum_image(y - (float(c) + 0.5) * w, length)
    return max(abs(d) - 0.5 * w, 0.0)


@physics
def visited_rank(q, x, i, cell_flat, rank, box, g, cull2):
    """Rank (start index) of the q-th cell visited around particle i's build cell, or -1
    where the whole cell lies beyond the cull radius (squared: cull2) of x_i."""
    cq = visited_cell(q, cell_flat[i], g)
    if cell_gap2(x[i, 0], x[i, 1], x[i, 2], cq, box, g) >= cull2:
        return -1
    return rank[cq]


@physics
def visit_total(g):
    return visits(g[3], g[0]) * visits(g[3], g[1]) * visits(g[3], g[2])


@physics
def cell_of(x0, x1, x2, box, g):
    """Flat cell index of a position in [0, box)."""
    c0 = min(int(x0 / box[0] * g[0]), g[0] - 1)
    c1 = min(int(x1 / box[1] * g[1]), g[1] - 1)
    c2 = min(int(x2 / box[2] * g[2]), g[2] - 1)
    return (c0 * g[1] + c1) * g[2] + c2


# -- kernels: neighbour grid -------------------------------------------------------------------
def _k_cell_keys(x, box, g, rank, cell_flat, key, counts):
    x = raw(x); rank = raw(rank); cell_flat = raw(cell_flat); key = raw(key)
    i = cuda.grid(1)
    if i < x.shape[0]:
        cf = cell_of(x[i, 0], x[i, 1], x[i, 2], box, g)
        cell_flat[i] = cf
        key[i] = rank[cf]
        cuda.atomic.add(counts, rank[cf], 1)


def _k_block_scan(a, out, sums, n):
    """Exclusive scan of a[0:n] within blocks of SCAN_CHUNK items; sums[b] = block total."""
    tmp = cuda.shared.array(SCAN_TPB, types.int64)
    t = cuda.threadIdx.x
    b = cuda.blockIdx.x
    base = b * SCAN_CHUNK + 4 * t
    local = 0
    for q in range(4):
        if base + q < n:
            local += a[base + q]
    tmp[t] = local
    cuda.syncthreads()
    off = 1
    while off < SCAN_TPB:
        v = 0
        if t >= off:
            v = tmp[t - off]
        cuda.syncthreads()
        tmp[t] += v
        cuda.syncthreads()
        off *= 2
    run = tmp[t] - local
    for q in range(4):
        if base + q < n:
            v = a[base + q]
            out[base + q] = run
            run += v
    if t == SCAN_TPB - 1:
        sums[b] = tmp[t]


def _k_add_block_offsets(out, offsets, n):
    i = cuda.grid(1)
    if i < n:
        out[i] += offsets[i // SCAN_CHUNK]


def _k_scatter(key, start, cursor, perm):
    i = cuda.grid(1)
    if i < key.shape[0]:
        c = key[i]
        perm[start[c] + cuda.atomic.add(cursor, c, 1)] = i


def _k_sort_cells(start, perm):
    """Insertion sort of each cell's segment of perm (the scatter's atomics leave them in
    any order; the sort makes the particle order deterministic)."""
    c = cuda.grid(1)
    if c < start.shape[0] - 1:
        lo = start[c]
        hi = start[c + 1]
        for p in range(lo + 1, hi):
            v = perm[p]
            q = p - 1
            while q >= lo and perm[q] > v:
                perm[q + 1] = perm[q]
                q -= 1
            perm[q + 1] = v


def _k_gather1(src, perm, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        dst[i] = src[perm[i]]


def _k_gather2(src, perm, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        for c in range(dst.shape[1]):
            dst[i, c] = src[perm[i], c]


def _k_scatter1(src, idx, dst):
    """dst[idx[k]] = src[k] (ghost refresh: rows in receive order to their slots)."""
    i = cuda.grid(1)
    if i < src.shape[0]:
        dst[idx[i]] = src[i]


def _k_scatter2(src, idx, dst):
    i = cuda.grid(1)
    if i < src.shape[0]:
        for c in range(src.shape[1]):
            dst[idx[i], c] = src[i, c]


def _k_copy2(src, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        for c in range(dst.shape[1]):
            dst[i, c] = src[i, c]


def _k_upkeep_partials(x, x_built, H, box, partial):
    """Per-block maxima of |x - x_built|^2 and of H (grid-stride)."""
    x = raw(x); x_built = raw(x_built)
    sd = cuda.shared.array(TPB, types.float64)
    sh = cuda.shared.array(TPB, types.float64)
    t = cuda.threadIdx.x
    d2 = 0.0
    hm = 0.0
    i = cuda.grid(1)
    stride = cuda.gridsize(1)
    while i < x.shape[0]:
        d2 = max(d2, displacement_squared(x, x_built, i, box))
        hm = max(hm, H[i])
        i += stride
    sd[t] = d2
    sh[t] = hm
    cuda.syncthreads()
    s = TPB // 2
    while s > 0:
        if t < s:
            sd[t] = max(sd[t], sd[t + s])
            sh[t] = max(sh[t], sh[t + s])
        cuda.syncthreads()
        s //= 2
    if t == 0:
        partial[cuda.blockIdx.x, 0] = sd[0]
        partial[cuda.blockIdx.x, 1] = sh[0]


# -- kernels: passes -----------------------------------------------------------------------------
def _k_density(x, H, ngb_factor, n_out, bad, cell_flat, rank, start, box, g, cull2, h_cap,
               prm, owned):
    x = raw(x); cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
    h = min(H[i], h_cap)
    lo = 0.0
    hi = -1.0
    acc = (0.0, 0.0)
    status = H_ITERATE
    nv = visit_total(g)
    for it in range(prm.h_max_iter):
        acc = density_init(prm.kid, h)
        hinv = 1.0 / h
        for q in range(nv):
            c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
            if c < 0:
                continue
            for j in range(start[c], start[c + 1]):
                if j != i:
                    _, _, _, r2 = separation(x, i, j, box)
                    acc = density_pair(acc, prm.kid, r2, h, hinv)
        h, lo, hi, status = density_finish(acc, h, lo, hi, h_cap, prm.n_ngb, prm.h_tol,
                                           ngb_factor[i])
        if status != H_ITERATE:
            break
    H[i] = h
    n_out[i] = acc[0]
    if status != H_CONVERGED:
        cuda.atomic.add(bad, 0, 1)


def _k_count_pairs(x, H, cell_flat, rank, start, box, g, cull2, total, owned):
    """Ordered pairs with r_ij < max(H_i, H_j) (total[0]) and candidates looked at by the
    walk (total[1]): benchmark figures."""
    x = raw(x); cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
    cnt = 0
    seen = 0
    for q in range(visit_total(g)):
        c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
        if c < 0:
            continue
        for j in range(start[c], start[c + 1]):
            if j != i:
                seen += 1
                _, _, _, r2 = separation(x, i, j, box)
                if interacts(r2, H[i], H[j]):
                    cnt += 1
    cuda.atomic.add(total, 0, cnt)
    cuda.atomic.add(total, 1, seen)


def _k_volumes(m, n, H, rho, vol, h_inv):
    i = cuda.grid(1)
    if i < m.shape[0]:
        rho[i], vol[i], h_inv[i] = particle_volume(m[i], n[i], H[i])


def _k_gradients(x, H, rho, v, cell_flat, rank, start, box, g, cull2, prm, B, kappa, grho,
                 gp, J, fce, ngb_factor, owned):
    x = raw(x); v = raw(v); rho = raw(rho); cell_flat = raw(cell_flat); rank = raw(rank)
    start = raw(start); B = raw(B); kappa = raw(kappa); grho = raw(grho); gp = raw(gp)
    J = raw(J); fce = raw(fce); ngb_factor = raw(ngb_factor)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
    hi = H[i]
    hinv = 1.0 / hi
    fi = gradient_fields(rho, v, i)
    acc = gradient_init()
    nv = visit_total(g)
    for q in range(nv):
        c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
        if c < 0:
            continue
        for j in range(start[c], start[c + 1]):
            if j != i:
                dx, dy, dz, r2 = separation(x, i, j, box)
                acc = gradient_pair(acc, prm.kid, dx, dy, dz, r2, hi, hinv, H[j], fi,
                                    gradient_fields(rho, v, j))
    out = gradient_finish(acc, hi, rho[i], prm.alpha_factor, prm.s_v, prm.s_p, prm.rho_ref,
                          prm.p_ref, prm.c_s, prm.gamma)
    store_gradients(i, out, B, kappa, grho, gp, J, fce, ngb_factor)


def _make_eddy_viscosity_kernel(model):
    def _k_eddy_viscosity(J, rho, H, prm, out):
        J = raw(J)
        i = cuda.grid(1)
        if i < rho.shape[0]:
            out[i] = model(row9(J, i), rho[i], filter_width(H[i], prm.filter_width),
                           prm.sfs_constant)
    return _k_eddy_viscosity


def _k_eddy_viscosity_check(eta_sfs, bad_index, owned):
    """Smallest index with a non-finite or negative eddy viscosity (atomic min)."""
    i = cuda.grid(1)
    if i < eta_sfs.shape[0] and owned[i] != 0:
        e = eta_sfs[i]
        if not (math.isfinite(e) and e >= 0.0):
            cuda.atomic.min(bad_index, 0, i)


def _k_forces(x, ids, H, h_inv, vol, rho, v, B, grho, gp, J, eta_sfs, m, fce, cell_flat, rank,
              start, box, g, cull2, prm, force, vsig, mdot, acc, closure, face_sum, owned):
    x = raw(x); vol = raw(vol); H = raw(H); h_inv = raw(h_inv); rho = raw(rho); v = raw(v)
    B = raw(B)
    grho = raw(grho); gp = raw(gp); J = raw(J); eta_sfs = raw(eta_sfs); m = raw(m)
    fce = raw(fce)
    cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
    idi = ids[i]
    hi = H[i]
    fm = 0.0
    fx = 0.0
    fy = 0.0
    fz = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    aa = 0.0
    vs = 2.0 * sound_speed(rho[i], prm.rho_ref, prm.c_s, prm.gamma)
    nv = visit_total(g)
    for q in range(nv):
        c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
        if c < 0:
            continue
        for j in range(start[c], start[c + 1]):
            if j == i:
                continue
            dx, dy, dz, r2 = separation(x, i, j, box)
            if not interacts(r2, hi, H[j]):
                continue
            # operands in id order, one call site (one inlined copy of the flux); the two
            # states are loaded per pair by index (L1 hits for i), not kept in registers
            if idi < ids[j]:
                a, b, ex, ey, ez, sgn = i, j, dx, dy, dz, 1.0
            else:
                a, b, ex, ey, ez, sgn = j, i, -dx, -dy, -dz, -1.0
            Sa = face_state(a, vol, H, h_inv, rho, v, m, fce, B, grho, gp, J, eta_sfs,
                            prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
            Sb = face_state(b, vol, H, h_inv, rho, v, m, fce, B, grho, gp, J, eta_sfs,
                            prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
            Fm, Fx, Fy, Fz, w, Ax, Ay, Az, A = force_pair(ex, ey, ez, r2, Sa, Sb, prm)
            fm += sgn * Fm
            fx += sgn * Fx
            fy += sgn * Fy
            fz += sgn * Fz
            ax += sgn * Ax
            ay += sgn * Ay
            az += sgn * Az
            aa += A
            vs = max(vs, w)
    store_forces(i, fm, fx, fy, fz, vs, (ax, ay, az), aa, m, raw(force), raw(mdot), raw(vsig),
                 raw(acc), raw(closure), raw(face_sum))


def _k_shifting(x, H, h_inv, vol, face_sum, cell_flat, rank, start, box, g, cull2, prm, du,
                owned):
    """Pass 'shifting' (physics/mitigation.py): du_i of the law prm.shift_law."""
    x = raw(x); H = raw(H); h_inv = raw(h_inv); vol = raw(vol); face_sum = raw(face_sum)
    cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start); du = raw(du)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
    if prm.shift_law == SHIFT_CLOSURE:
        gs = closure_gradient(row3(face_sum, i), vol[i])
    else:
        hinv = h_inv[i]
        wref = shift_reference_weight_inv(prm.kid, vol[i], hinv)
        gs = shift_init()
        nv = visit_total(g)
        for q in range(nv):
            c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
            if c < 0:
                continue
            for j in range(start[c], start[c + 1]):
                if j != i:
                    dx, dy, dz, r2 = separation(x, i, j, box)
                    gs = shift_pair(gs, prm.shift_law, prm.kid, dx, dy, dz, r2, hinv, vol[j],
                                    wref)
    du[i, 0], du[i, 1], du[i, 2] = shift_velocity(gs, H[i], prm.shift_coefficient,
                                                        prm.shift_max)


def _k_mitigation(x, ids, H, h_inv, vol, rho, v, B, grho, du, J, m, cell_flat, rank, start, box,
                  g, cull2, prm, force, mdot, acc, owned):
    """Pass 'mitigation' (physics/mitigation.py): the shifting and density-diffusion
    exchange added to F_i and dm_i/dt; each pair in id order, i takes its side."""
    x = raw(x); H = raw(H); h_inv = raw(h_inv); vol = raw(vol); rho = raw(rho); v = raw(v)
    B = raw(B); grho = raw(grho); du = raw(du); J = raw(J); m = raw(m)
    cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start)
    force = raw(force); mdot = raw(mdot); acc = raw(acc)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
    idi = ids[i]
    hi = H[i]
    shifting = prm.shift_remap if prm.shift_law != SHIFT_NONE else 0
    ci = sound_speed(rho[i], prm.rho_ref, prm.c_s, prm.gamma)
    fm = 0.0
    fx = 0.0
    fy = 0.0
    fz = 0.0
    nv = visit_total(g)
    for q in range(nv):
        c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
        if c < 0:
            continue
        for j in range(start[c], start[c + 1]):
            if j == i:
                continue
            dx, dy, dz, r2 = separation(x, i, j, box)
            if not interacts(r2, hi, H[j]):
                continue
            if idi < ids[j]:
                a, b, ex, ey, ez, sgn = i, j, dx, dy, dz, 1.0
            else:
                a, b, ex, ey, ez, sgn = j, i, -dx, -dy, -dz, -1.0
            cs = max(ci, sound_speed(rho[j], prm.rho_ref, prm.c_s, prm.gamma))
            dm, px, py, pz = mitigation_pair(
                ex, ey, ez, r2, prm.kid, mitigation_state(a, vol, H, h_inv, rho, v, B, grho,
                                                          du, J),
                mitigation_state(b, vol, H, h_inv, rho, v, B, grho, du, J), shifting,
                prm.density_diffusion, cs)
            fm += sgn * dm
            fx += sgn * px
            fy += sgn * py
            fz += sgn * pz
    mdot[i] += fm
    force[i, 0] += fx
    force[i, 1] += fy
    force[i, 2] += fz
    acc[i, 0], acc[i, 1], acc[i, 2] = force_finish(force[i, 0], force[i, 1], force[i, 2], m[i])


def _k_ale_drift(x, v, du, dt, box):
    x = raw(x); v = raw(v); du = raw(du)
    i = cuda.grid(1)
    if i < x.shape[0]:
        x[i, 0], x[i, 1], x[i, 2] = drift(row3(x, i), ale_drift_velocity(row3(v, i), row3(du, i)),
                                          dt, box)


def _k_conservative_kick(m, v, F, mdot, h, m_out, v_out):
    m = raw(m); v = raw(v); F = raw(F); mdot = raw(mdot); m_out = raw(m_out); v_out = raw(v_out)
    i = cuda.grid(1)
    if i < m.shape[0]:
        store_row1_row3(i, conservative_kick(m[i], row3(v, i), row3(F, i), mdot[i], h), m_out,
                        v_out)


def _k_kick(v, a, h, out):
    v = raw(v); a = raw(a)
    i = cuda.grid(1)
    if i < v.shape[0]:
        out[i, 0], out[i, 1], out[i, 2] = kick(row3(v, i), row3(a, i), h)


def _k_drift(x, v, dt, box):
    x = raw(x); v = raw(v)
    i = cuda.grid(1)
    if i < x.shape[0]:
        x[i, 0], x[i, 1], x[i, 2] = drift(row3(x, i), row3(v, i), dt, box)


def _k_eulerian_predict(m, v, F, mdot, dt, m_pred, v_pred, m_half, P_half):
    v = raw(v); F = raw(F)
    i = cuda.grid(1)
    if i < m.shape[0]:
        mp, vp, mh, Ph = eulerian_predict(m[i], row3(v, i), row3(F, i), mdot[i], dt)
        store_row1_row3(i, (mp, vp), raw(m_pred), raw(v_pred))
        store_row1_row3(i, (mh, Ph), raw(m_half), raw(P_half))


def _k_eulerian_correct(m_half, P_half, F, mdot, dt, m, v, a):
    P_half = raw(P_half); F = raw(F)
    i = cuda.grid(1)
    if i < m.shape[0]:
        mi, vi, ai = eulerian_correct(m_half[i], row3(P_half, i), row3(F, i), mdot[i], dt)
        store_row1_row3(i, (mi, vi), raw(m), raw(v))
        for c in range(3):
            a[i, c] = ai[c]


def _k_summary(m, x, v, a, H, rho, vol, kappa, J, eta_sfs, vsig, closure, prm, sums, mins,
               maxs, owned):
    """Per-block partial sums/minima/maxima of physics.passes.summary_terms (grid-stride,
    then a shared-memory tree in a fixed order: deterministic)."""
    x = raw(x); v = raw(v); a = raw(a); J = raw(J)
    ss = cuda.shared.array((TPB, N_SUMS), types.float64)
    sl = cuda.shared.array((TPB, N_MINS), types.float64)
    sh = cuda.shared.array((TPB, N_MAXS), types.float64)
    t = cuda.threadIdx.x
    for q in range(N_SUMS):
        ss[t, q] = 0.0
    for q in range(N_MINS):
        sl[t, q] = math.inf
    for q in range(N_MAXS):
        sh[t, q] = -math.inf
    i = cuda.grid(1)
    stride = cuda.gridsize(1)
    while i < m.shape[0]:
        if owned[i] == 0:       # a ghost copy (distributed runs)
            i += stride
            continue
        dt = particle_timestep(vol[i], vsig[i], rho[i], eta_sfs[i], H[i], prm.courant,
                               prm.eta, prm.dt_diffusion)
        s, lo, hi = summary_terms(m[i], row3(x, i), row3(v, i), row3(a, i), H[i], rho[i],
                                  vol[i], kappa[i], row9(J, i), eta_sfs[i], dt, closure[i],
                                  prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
        for q in range(N_SUMS):
            ss[t, q] += s[q]
        for q in range(N_MINS):
            sl[t, q] = min(sl[t, q], lo[q])
        for q in range(N_MAXS):
            sh[t, q] = max(sh[t, q], hi[q])
        i += stride
    cuda.syncthreads()
    w = TPB // 2
    while w > 0:
        if t < w:
            for q in range(N_SUMS):
                ss[t, q] += ss[t + w, q]
            for q in range(N_MINS):
                sl[t, q] = min(sl[t, q], sl[t + w, q])
            for q in range(N_MAXS):
                sh[t, q] = max(sh[t, q], sh[t + w, q])
        cuda.syncthreads()
        w //= 2
    if t == 0:
        b = cuda.blockIdx.x
        for q in range(N_SUMS):
            sums[b, q] = ss[0, q]
        for q in range(N_MINS):
            mins[b, q] = sl[0, q]
        for q in range(N_MAXS):
            maxs[b, q] = sh[0, q]


# -- generic passes of a scheme (schemes.base.Pass with functions) ---------------------------
if SIMULATOR:
    def raw_all(t):
        """raw() of every array of a tuple argument (the simulator passes tuples as they
        are: their device arrays unwrapped to the numpy arrays behind them)."""
        return tuple(getattr(a, "_ary", a) for a in t)
else:
    @cuda.jit(device=True)
    def raw_all(t):
        return t


def _make_pair_pass_kernel(init, pair, finish, kid):
    """The gather kernel of a generic pair pass: one thread per particle, the cell walk of
    every pass, the scheme's init / pair / finish; the kernel id a compile-time constant (as
    on the CPU, backends/cpu.py: pair_pass_loop)."""
    KID = int(kid)

    def _k_pair_pass(x, cell_flat, rank, start, box, g, cull2, ins, outs, prm, owned):
        x = raw(x); cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start)
        ins = raw_all(ins); outs = raw_all(outs)
        i = cuda.grid(1)
        if i >= x.shape[0] or owned[i] == 0:
            return
        acc = init(ins, i, prm)
        for q in range(visit_total(g)):
            c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
            if c < 0:
                continue
            for j in range(start[c], start[c + 1]):
                if j != i:
                    dx, dy, dz, r2 = separation(x, i, j, box)
                    acc = pair(acc, ins, i, j, dx, dy, dz, r2, prm, KID)
        finish(acc, ins, outs, i, prm)
    return _k_pair_pass


def _make_particle_pass_kernel(finish):
    def _k_particle_pass(ins, outs, prm, owned):
        ins = raw_all(ins); outs = raw_all(outs)
        i = cuda.grid(1)
        if i < owned.shape[0] and owned[i] != 0:
            finish(None, ins, outs, i, prm)
    return _k_particle_pass


def _k_advance(base, rate, h, out):
    """out = base + rate h (a 1-component field)."""
    i = cuda.grid(1)
    if i < out.shape[0]:
        out[i] = base[i] + rate[i] * h


def _k_copy1(src, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        dst[i] = src[i]


def compile_ptx_all(real=np.float64, cc=(9, 0), sfs_functions=(), names=None, switches=()):
    """PTX of every kernel (or of those in ``names``) for particle data of type ``real``
    and the configuration ``switches`` ((name, value) pairs of SchemeParams'
    scheme.SWITCHES, the constants a run compiles its kernels with; none: the generic
    kernels).  No GPU needed (nested device functions ask numba-cuda for the current
    device, see tests/test_cuda.py).  Returns {name: ptx}."""
    out = {}
    for name, (fn, kinds) in KERNELS.items():
        if names and name not in names:
            continue
        out[name], _ = cuda.compile_ptx(kernel_source(fn, real, switches),
                                        signature(kinds, real), cc=cc)
    for model in sfs_functions:
        fn = kernel_source(_make_eddy_viscosity_kernel(model), real)
        out[f"eddy_viscosity[{model.__name__}]"], _ = cuda.compile_ptx(
            fn, signature(EDDY_VISCOSITY_KINDS, real), cc=cc)
    return out


# -- declared argument types ------------------------------------------------------------------
def _prm_type(real=np.float64):
    sample = SchemeParams(kid=0, n_ngb=1.0, h_tol=1.0, h_max_iter=1, alpha_factor=1.0, s_v=1.0,
                          s_p=1.0, psi1=1.0, psi2=1.0, p_cap_factor=1.0, rho_ref=1.0,
                          p_ref=1.0, c_s=1.0, eta=1.0,
                          visc_mode=0, visc_limit=0, riemann=0, frame=0, courant=1.0,
                          filter_width=1.0, sfs_constant=1.0, upwind_scale=1.0, upwind_switch=0,
                          upwind_threshold=1.0, p_offset=0.0, gamma=1.0, dt_inv=1.0)
    return numba.typeof(real_params(sample, np.dtype(real).type))


def kind_types(real):
    """Numba types of the argument kinds of :data:`KERNELS` for particle data of type
    ``real`` (float64 or float32)."""
    r = numba.from_dtype(np.dtype(real))
    return {
        "r1": types.Array(r, 1, "C"), "r2": types.Array(r, 2, "C"),
        "d2": types.Array(types.float64, 2, "C"),
        "i1": types.Array(types.int32, 1, "C"), "l1": types.Array(types.int64, 1, "C"),
        "box": types.UniTuple(r, 3), "grid": types.UniTuple(types.int64, 4),
        "f": r, "n": types.int64, "prm": _prm_type(real),
    }


#: name -> (python function, argument kinds)
KERNELS = {
    "cell_keys": (_k_cell_keys, ("r2", "box", "grid", "i1", "i1", "i1", "i1")),
    "block_scan": (_k_block_scan, ("i1", "i1", "i1", "n")),
    "add_block_offsets": (_k_add_block_offsets, ("i1", "i1", "n")),
    "scatter": (_k_scatter, ("i1", "i1", "i1", "i1")),
    "sort_cells": (_k_sort_cells, ("i1", "i1")),
    "gather1_r": (_k_gather1, ("r1", "i1", "r1")),
    "gather1_i": (_k_gather1, ("i1", "i1", "i1")),
    "gather1_l": (_k_gather1, ("l1", "i1", "l1")),
    "gather2_r": (_k_gather2, ("r2", "i1", "r2")),
    "scatter1_r": (_k_scatter1, ("r1", "i1", "r1")),
    "scatter2_r": (_k_scatter2, ("r2", "i1", "r2")),
    "copy2_r": (_k_copy2, ("r2", "r2")),
    "copy1_r": (_k_copy1, ("r1", "r1")),
    "advance": (_k_advance, ("r1", "r1", "f", "r1")),
    "upkeep_partials": (_k_upkeep_partials, ("r2", "r2", "r1", "box", "d2")),
    "density": (_k_density, ("r2", "r1", "r1", "r1", "l1", "i1", "i1", "i1", "box", "grid",
                             "f", "f", "prm", "i1")),
    "count_pairs": (_k_count_pairs, ("r2", "r1", "i1", "i1", "i1", "box", "grid", "f", "l1",
                                     "i1")),
    "volumes": (_k_volumes, ("r1", "r1", "r1", "r1", "r1", "r1")),
    "gradients": (_k_gradients, ("r2", "r1", "r1", "r2", "i1", "i1", "i1", "box", "grid",
                                 "f", "prm", "r2", "r1", "r2", "r2", "r2", "r1", "r1", "i1")),
    "eddy_viscosity_check": (_k_eddy_viscosity_check, ("r1", "l1", "i1")),
    "forces": (_k_forces, ("r2", "l1", "r1", "r1", "r1", "r1", "r2", "r2", "r2", "r2", "r2",
                           "r1", "r1", "r1", "i1", "i1", "i1", "box", "grid", "f", "prm", "r2",
                           "r1", "r1", "r2", "r1", "r2", "i1")),
    "shifting": (_k_shifting, ("r2", "r1", "r1", "r1", "r2", "i1", "i1", "i1", "box", "grid",
                               "f", "prm", "r2", "i1")),
    "mitigation": (_k_mitigation, ("r2", "l1", "r1", "r1", "r1", "r1", "r2", "r2", "r2", "r2",
                                   "r2", "r1", "i1", "i1", "i1", "box", "grid", "f", "prm", "r2",
                                   "r1", "r2", "i1")),
    "ale_drift": (_k_ale_drift, ("r2", "r2", "r2", "f", "box")),
    "conservative_kick": (_k_conservative_kick, ("r1", "r2", "r2", "r1", "f", "r1", "r2")),
    "kick": (_k_kick, ("r2", "r2", "f", "r2")),
    "drift": (_k_drift, ("r2", "r2", "f", "box")),
    "eulerian_predict": (_k_eulerian_predict, ("r1", "r2", "r2", "r1", "f", "r1", "r2", "r1",
                                               "r2")),
    "eulerian_correct": (_k_eulerian_correct, ("r1", "r2", "r2", "r1", "f", "r1", "r2",
                                               "r2")),
    "summary": (_k_summary, ("r1", "r2", "r2", "r2", "r1", "r1", "r1", "r1", "r2", "r1", "r1",
                             "r1", "prm", "d2", "d2", "d2", "i1")),
}
#: Argument kinds of the eddy-viscosity kernel (one kernel per SFS model).
EDDY_VISCOSITY_KINDS = ("r2", "r1", "r1", "prm", "r1")


def signature(kinds, real, prm=None):
    """Numba types of the argument kinds; ``prm`` the type of the run's parameter record
    (default: WCMFM's)."""
    t = kind_types(real)
    if prm is not None:
        t["prm"] = prm
    return tuple(t[k] for k in kinds)


def generic_pass_ptx(scheme, params, real=np.float64, cc=(9, 0)):
    """PTX of the generic pass kernels of ``scheme`` for particle data of type ``real`` and
    the parameter record ``params`` (no GPU needed).  Returns {"<scheme>.<pass>": ptx}."""
    kt = kind_types(real)
    rec = numba.typeof(real_params(params, np.dtype(real).type))

    def field_type(name):
        if name in ("velocity",):
            name = "v"
        if name == "mass":
            name = "m"
        fd = scheme.field_named(name)
        if fd.kind == "int":
            return kt["l1"]
        return kt["r1"] if fd.components == 1 else kt["r2"]

    out = {}
    for p in scheme.passes:
        if p.functions is None:
            continue
        ins = types.Tuple([field_type(k) for k in p.reads])
        outs = types.Tuple([field_type(k) for k in p.writes])
        if p.pair:
            fn = _make_pair_pass_kernel(*p.functions, params.kid)
            sig = (kt["r2"], kt["i1"], kt["i1"], kt["i1"], kt["box"], kt["grid"], kt["f"], ins,
                   outs, rec, kt["i1"])
        else:
            fn = _make_particle_pass_kernel(p.functions[2])
            sig = (ins, outs, rec, kt["i1"])
        out[f"{scheme.name}.{p.name}"], _ = cuda.compile_ptx(
            kernel_source(fn, real, scheme.switch_values(params)), sig, cc=cc)
    return out


def kernel_source(fn, real, switches=()):
    """The kernel function for particle data of type ``real``: as written for float64; for
    float32 recompiled with float32 constants and the physics functions' float32 variants,
    so that a float32 build computes in float32; with ``switches`` ((name, value) pairs)
    the record's switches ``prm.<name>`` are compile-time constants of the kernel and of
    the physics functions they reach (jit.source_variant), for a kernel that reads the
    record."""
    t = numba.from_dtype(np.dtype(real))
    switches = used_constants(fn, switches)
    if t == types.float64 and not switches:
        return fn
    return source_variant(fn, t, switches)


def _same_type(actual, declared):
    if isinstance(declared, types.Array):
        return (isinstance(actual, types.Array) and actual.dtype == declared.dtype
                and actual.ndim == declared.ndim)
    return actual == declared


# -- the backend ------------------------------------------------------------------------------
_COMPILED = {}


class CUDABackend(Backend):
    """Fields are device arrays in cell order; the cell grid is rebuilt on the device."""

    name = "cuda"

    def __init__(self, params, box, n, dtype, skin, sfs_function=None, threads=0, scheme=None):
        super().__init__(params, box, n, dtype, skin, sfs_function, scheme)
        # kernel arguments in the run's precision (kind_types): box, the record, scalars
        self.box = tuple(self._real(b) for b in self.box_array)
        self.kernel_params = real_params(params, self._real)
        if not SIMULATOR and not cuda.is_available():
            raise RuntimeError("run.backend = 'cuda' needs an NVIDIA GPU with a working "
                               "driver (or NUMBA_ENABLE_CUDASIM=1 for the simulator)")
        self._allocate(n, np.ones(n, np.int32))
        self.grid = None            # (n0, n1, n2, reach)
        self.R = 0.0                # search radius of the grid build
        self.h_cap = 0.0
        self._rank = None
        self._rank_key = None
        self.start = None
        self._reduce = cuda.device_array((REDUCE_BLOCKS, 2), np.float64)
        self._sums = cuda.device_array((REDUCE_BLOCKS, N_SUMS), np.float64)
        self._mins = cuda.device_array((REDUCE_BLOCKS, N_MINS), np.float64)
        self._maxs = cuda.device_array((REDUCE_BLOCKS, N_MAXS), np.float64)
        self._flag = cuda.device_array(1, np.int64)

    def _allocate(self, n, owned):
        """Device arrays for n particles (fields at their declared initial values);
        ``owned``: 1 for this process's particles, 0 for ghost copies (distributed runs)."""
        self.n = int(n)
        eulerian_only = {"m_half", "P_half"}
        self.f = {}
        fields = self.scheme.fields
        for fd in fields:
            if fd.name in eulerian_only and self.params.frame != FRAME_EULERIAN:
                continue
            if fd.name == "m_pred" and not mass_exchange(self.params):
                continue
            dt = np.int64 if fd.kind == "int" else self.dtype
            self.f[fd.name] = cuda.device_array(fd.shape(n), dtype=dt)
        # fields that may be read before they are written start from their declared value
        CUDABackend.upload(self, {fd.name: np.full(fd.shape(n), fd.initial) for fd in fields
                                  if fd.initial is not None and fd.name in self.f})
        self.owned = cuda.to_device(np.asarray(owned, np.int32))
        self.cell_flat = cuda.device_array(n, np.int32)
        self.key = cuda.device_array(n, np.int32)
        self.perm = cuda.device_array(n, np.int32)
        self.x_built = cuda.device_array((n, 3), self.dtype)
        self._spare = {}            # one re-sort buffer per (shape, dtype)

    def _real(self, value):
        """A scalar kernel argument in the run's precision."""
        return np.dtype(self.dtype).type(value)

    # -- launching --------------------------------------------------------------------------
    def _kernel(self, name):
        """The compiled kernel and its declared signature; compiled once per process for
        each precision (and SFS model), on first use."""
        model = self.sfs_function if name == "eddy_viscosity" else None
        # the configuration's switches that the kernel reads are constants of its build
        switches = () if model is not None else used_constants(
            KERNELS[name][0], self.scheme.switch_values(self.params))
        key = (name, np.dtype(self.dtype).str, model, type(self.params).__name__, switches)
        k = _COMPILED.get(key)
        if k is None:
            if model is not None:
                fn, kinds = _make_eddy_viscosity_kernel(model), EDDY_VISCOSITY_KINDS
            else:
                fn, kinds = KERNELS[name]
            fn = kernel_source(fn, self.dtype, switches)
            sig = signature(kinds, self.dtype, numba.typeof(self.kernel_params))
            if SIMULATOR:
                kernel = cuda.jit(fn)
            else:
                # on-disk cache for the module-level kernels (each process of a device check
                # would otherwise compile them again); the per-model closure is not cached
                try:
                    kernel = cuda.jit(sig, cache=model is None)(fn)
                except Exception:           # a cache that cannot be written: compile anew
                    kernel = cuda.jit(sig)(fn)
            k = (kernel, sig)
            _COMPILED[key] = k
        return k

    def _launch(self, name, n, *args, threads=TPB, blocks=None):
        kernel, sig = self._kernel(name)
        if SIMULATOR:
            for a, t in zip(args, sig):
                if not _same_type(numba.typeof(a), t):
                    raise TypeError(f"kernel {name}: argument of type {numba.typeof(a)} "
                                    f"where {t} is declared")
        if blocks is None:
            blocks = max(1, (n + threads - 1) // threads)
        kernel[blocks, threads](*args)

    def _timed(self, label, fn, *args):
        t0 = time.perf_counter()
        fn(*args)
        cuda.synchronize()
        self.add_time(label, time.perf_counter() - t0)

    # -- data ----------------------------------------------------------------------------------
    def upload(self, arrays):
        for k, a in arrays.items():
            d = self.f[k]
            d.copy_to_device(np.ascontiguousarray(np.asarray(a).reshape(d.shape),
                                                  dtype=d.dtype))

    def to_host(self, names):
        return {k: self.f[k].copy_to_host() for k in names}

    def array_bytes(self):
        arrays = list(self.f.values()) + [self.cell_flat, self.key, self.perm, self.x_built]
        arrays += list(self._spare.values())
        if self.start is not None:
            arrays += [self.start, self._rank]
        return int(sum(a.size * a.dtype.itemsize for a in arrays))

    # -- neighbours ----------------------------------------------------------------------------
    def _exclusive_scan(self, a, n):
        out = cuda.device_array(n, np.int32)
        nblocks = (n + SCAN_CHUNK - 1) // SCAN_CHUNK
        sums = cuda.device_array(nblocks, np.int32)
        self._launch("block_scan", n, a, out, sums, n, threads=SCAN_TPB, blocks=nblocks)
        if nblocks > 1:
            offsets = self._exclusive_scan(sums, nblocks)
            self._launch("add_block_offsets", n, out, offsets, n)
        return out

    def _spare_like(self, d):
        k = (d.shape, np.dtype(d.dtype).str)
        s = self._spare.get(k)
        if s is None:
            s = cuda.device_array(d.shape, d.dtype)
        return k, s

    def _permute(self, d):
        """d reordered by self.perm (new[k] = old[perm[k]]); returns the new array and keeps
        the old one as the spare buffer of its shape."""
        k, s = self._spare_like(d)
        kind = {np.dtype(np.int32).str: "i", np.dtype(np.int64).str: "l"}.get(
            np.dtype(d.dtype).str, "r")
        if d.ndim == 1:
            self._launch(f"gather1_{kind}", self.n, d, self.perm, s)
        else:
            self._launch("gather2_r", self.n, d, self.perm, s)
        self._spare[k] = d
        return s

    def _build(self, R):
        """Cell grid for search radius R at the current positions; particles re-sorted."""
        if 2.0 * R >= self.box_array.min():
            raise NeighbourRadiusError(R, self.box_array.min())
        t0 = time.perf_counter()
        ncell, reach = nb.cell_layout(self.box_array, R, split=CELL_SPLIT)
        key = tuple(int(c) for c in ncell)
        if key != self._rank_key:
            self._rank = cuda.to_device(nb.morton_cell_rank(ncell).astype(np.int32))
            self._rank_key = key
        g = (key[0], key[1], key[2], int(reach))
        ncells = key[0] * key[1] * key[2]
        counts = cuda.to_device(np.zeros(ncells + 1, np.int32))
        self._launch("cell_keys", self.n, self.f["x"], self.box, g, self._rank,
                     self.cell_flat, self.key, counts)
        start = self._exclusive_scan(counts, ncells + 1)
        cursor = cuda.to_device(np.zeros(ncells, np.int32))
        self._launch("scatter", self.n, self.key, start, cursor, self.perm)
        self._launch("sort_cells", ncells, start, self.perm)
        # Besides the fields that travel with a particle (scheme.sorted_fields), the integrator's
        # scratch: a rebuild inside the H solve happens after the predicted state was formed.
        scratch = self.scheme.with_role("scratch")
        for name in self.scheme.sorted_fields + tuple(k for k in scratch if k in self.f):
            self.f[name] = self._permute(self.f[name])
        self.cell_flat = self._permute(self.cell_flat)
        self.key = self._permute(self.key)
        self.owned = self._permute(self.owned)
        self._launch("copy2_r", self.n, self.f["x"], self.x_built)
        self.start = start
        self.grid = g
        self.R = float(R)
        self.h_cap = self.R
        self.list_builds += 1
        cuda.synchronize()
        self.add_time("neighbours", time.perf_counter() - t0)

    def _upkeep_maxima(self):
        self._launch("upkeep_partials", self.n, self.f["x"], self.x_built, self.f["H"],
                     self.box, self._reduce, blocks=REDUCE_BLOCKS)
        p = self._reduce.copy_to_host()
        return math.sqrt(float(p[:, 0].max())), float(p[:, 1].max())

    def update_neighbours(self, force=False):
        """Keep the grid while max H + 2 d_max < R (every interacting pair is then found in
        the cells around the particle's build cell), else rebuild and re-sort."""
        dmax, hmax = (self._max(v) for v in self._upkeep_maxima())
        if not force and self.grid is not None and \
                hmax * self.scheme.h_margin < self.R - 2.0 * dmax:
            self.h_cap = self.R - 2.0 * dmax
            return
        self._build(hmax * (1.0 + self.skin))

    def neighbour_state(self):
        """The grid's build radius and build positions: rebuilding at them restores the
        particle order and the grid exactly (bit-for-bit resume)."""
        if self.grid is None:
            return {"list_builds": self.list_builds}
        return {"R": np.array([self.R]), "x_built": self.x_built.copy_to_host(),
                "list_builds": self.list_builds}

    def _rebuild_at(self, R, x_built):
        """The grid of radius R built at the positions x_built (Backend.restore_neighbours)."""
        x_now = self.f["x"].copy_to_host()
        self.upload({"x": x_built})
        self._build(float(np.asarray(R).ravel()[0]))
        self.upload({"x": x_now})
        dmax, _ = self._upkeep_maxima()
        self.h_cap = self.R - 2.0 * self._max(dmax)

    # -- passes ----------------------------------------------------------------------------------
    def _walk(self):
        """The cell walk's arguments: cells, ranks, starts, box, grid and the squared cull
        radius R - d_max (a particle of a cell moved at most d_max since the build, and no
        pair interacts beyond h_cap = R - 2 d_max, so a cell farther than that from x_i holds
        no neighbour of i)."""
        cull = 0.5 * (self.R + self.h_cap)
        return (self.cell_flat, self._rank, self.start, self.box, self.grid,
                self._real(cull * cull))

    def solve_density(self):
        for _ in range(8):
            f = self.f
            self._refresh("density")
            self._flag.copy_to_device(np.zeros(1, np.int64))
            self._timed("smoothing_length", self._launch, "density", self.n, f["x"], f["H"],
                        f["ngb_factor"], f["n"], self._flag, *self._walk(), self._real(self.h_cap),
                        self.kernel_params, self.owned)
            bad = self._max(int(self._flag.copy_to_host()[0]))
            self._stale("density")
            if bad == 0:
                return 0
            _, hmax = self._upkeep_maxima()
            self._build(max(self.R, self._max(hmax)) * 1.25)
        return bad

    def volumes(self, mass):
        f = self.f
        self._launch("volumes", self.n, f[mass], f["n"], f["H"], f["rho"], f["vol"], f["h_inv"])
        self._stale("volumes", mass=mass)

    def gradients(self, velocity):
        self._refresh("gradients", velocity=velocity)
        f = self.f
        self._timed("gradients", self._launch, "gradients", self.n, f["x"], f["H"], f["rho"],
                    f[velocity], *self._walk(), self.kernel_params, f["B"], f["kappa"],
                    f["grad_rho"],
                    f["grad_p"], f["J"], f["fce"], f["ngb_factor"], self.owned)
        self._stale("gradients", velocity=velocity)

    def eddy_viscosity(self):
        f = self.f
        self._timed("sfs", self._launch, "eddy_viscosity", self.n, f["J"], f["rho"], f["H"],
                    self.kernel_params, f["eta_sfs"])
        self._stale("eddy_viscosity")

    def eddy_viscosity_problem(self):
        return self._first_problem(self._local_eddy_viscosity_problem())

    def _local_eddy_viscosity_problem(self):
        self._flag.copy_to_device(np.array([self.n], np.int64))
        self._launch("eddy_viscosity_check", self.n, self.f["eta_sfs"], self._flag, self.owned)
        i = int(self._flag.copy_to_host()[0])
        if i >= self.n:
            return None
        ids = self.f["ids"][i:i + 1].copy_to_host()
        e = self.f["eta_sfs"][i:i + 1].copy_to_host()
        return int(ids[0]), float(e[0])

    def forces(self, velocity, mass, dt=0.0):
        self._refresh("forces", velocity=velocity, mass=mass)
        f = self.f
        self._timed("forces", self._launch, "forces", self.n, f["x"], f["ids"], f["H"],
                    f["h_inv"], f["vol"], f["rho"], f[velocity], f["B"], f["grad_rho"], f["grad_p"],
                    f["J"], f["eta_sfs"], f[mass], f["fce"], *self._walk(),
                    real_params(with_step(self.params, float(dt)), self._real), f["force"],
                    f["vsig"], f["mdot"], f["acc"], f["closure"], f["face_sum"], self.owned)
        self._stale("forces", velocity=velocity, mass=mass)

    def shifting(self):
        self._refresh("shifting")
        f = self.f
        self._timed("shifting", self._launch, "shifting", self.n, f["x"], f["H"], f["h_inv"],
                    f["vol"], f["face_sum"], *self._walk(), self.kernel_params, f["du"],
                    self.owned)
        self._stale("shifting")

    def mitigation(self, velocity, mass):
        self._refresh("mitigation", velocity=velocity, mass=mass)
        f = self.f
        self._timed("mitigation", self._launch, "mitigation", self.n, f["x"], f["ids"], f["H"],
                    f["h_inv"], f["vol"], f["rho"], f[velocity], f["B"], f["grad_rho"], f["du"],
                    f["J"], f[mass], *self._walk(), self.kernel_params, f["force"], f["mdot"],
                    f["acc"], self.owned)
        self._stale("mitigation", velocity=velocity, mass=mass)

    # -- integrator (ghost copies are advanced too, harmlessly: refreshed before read) -------
    def kick(self, h, out="v"):
        f = self.f
        self._launch("kick", self.n, f["v"], f["acc"], self._real(h), f[out])
        self._stale(None, names=(out,))

    def drift(self, dt):
        f = self.f
        self._launch("drift", self.n, f["x"], f["v"], self._real(dt), self.box)
        self._stale(None, names=("x",))

    def ale_drift(self, dt):
        f = self.f
        self._launch("ale_drift", self.n, f["x"], f["v"], f["du"], self._real(dt), self.box)
        self._stale(None, names=("x",))

    def conservative_kick(self, h, out=("m", "v")):
        f = self.f
        self._launch("conservative_kick", self.n, f["m"], f["v"], f["force"], f["mdot"],
                     self._real(h), f[out[0]], f[out[1]])
        self._stale(None, names=out)

    def eulerian_predict(self, dt):
        f = self.f
        self._launch("eulerian_predict", self.n, f["m"], f["v"], f["force"], f["mdot"],
                     self._real(dt), f["m_pred"], f["v_pred"], f["m_half"], f["P_half"])
        self._stale(None, names=("m_pred", "v_pred", "m_half", "P_half"))

    def eulerian_correct(self, dt):
        f = self.f
        self._launch("eulerian_correct", self.n, f["m_half"], f["P_half"], f["force"],
                     f["mdot"], self._real(dt), f["m"], f["v"], f["acc"])
        self._stale(None, names=("m", "v", "acc"))

    def summary(self):
        return self.combine_summary(*self._summary_chunks())

    def _summary_chunks(self):
        f = self.f
        self._launch("summary", self.n, f["m"], f["x"], f["v"], f["acc"], f["H"], f["rho"],
                     f["vol"], f["kappa"], f["J"], f["eta_sfs"], f["vsig"], f["closure"],
                     self.kernel_params,
                     self._sums, self._mins, self._maxs, self.owned, blocks=REDUCE_BLOCKS)
        return (self._sums.copy_to_host(), self._mins.copy_to_host(),
                self._maxs.copy_to_host())

    def run_pass(self, name, velocity="v", mass="m"):
        """A generic pass of the scheme (schemes.base.Pass with ``functions``)."""
        p, ins, outs = self._pass_arrays(name, velocity, mass)
        prm = self.kernel_params
        sw = self.scheme.switch_values(self.params)
        key = ("pass", name, np.dtype(self.dtype).str, type(self.params).__name__,
               int(self.params.kid), sw)
        kernel = _COMPILED.get(key)
        if kernel is None:
            fn = (_make_pair_pass_kernel(*p.functions, self.params.kid) if p.pair
                  else _make_particle_pass_kernel(p.functions[2]))
            kernel = cuda.jit(kernel_source(fn, self.dtype, sw))
            _COMPILED[key] = kernel
        launch = kernel[max(1, (self.n + TPB - 1) // TPB), TPB]
        if p.pair:
            self._timed(name, launch, self.f["x"], *self._walk(), ins, outs, prm, self.owned)
        else:
            self._timed(name, launch, ins, outs, prm, self.owned)
        self._stale(name, velocity=velocity, mass=mass)

    def advance(self, out, base, rate=None, h=0.0):
        """out = base + rate h, or a copy of base (1-component fields)."""
        f = self.f
        if rate is None:
            self._launch("copy1_r", self.n, f[base], f[out])
        else:
            self._launch("advance", self.n, f[base], f[rate], self._real(h), f[out])
        self._stale(None, names=(out,))

    def interacting_pairs(self):
        """Ordered pairs with r_ij < max(H_i, H_j), counted on the device."""
        return self._pair_counts()[0]

    def candidate_pairs(self):
        """Ordered pairs (i, j) the cell walk looks at (distance computed)."""
        return self._pair_counts()[1]

    def _pair_counts(self):
        counts = cuda.to_device(np.zeros(2, np.int64))
        self._launch("count_pairs", self.n, self.f["x"], self.f["H"], *self._walk(), counts,
                     self.owned)
        return tuple(int(c) for c in counts.copy_to_host())
