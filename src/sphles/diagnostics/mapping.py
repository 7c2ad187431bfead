"""Particles to points: nearest particle and kernel interpolation in a periodic box.

Both are gathers over a periodic cell grid of the particles (one numba ``prange`` over the
query points, no atomics), used for the spectrum grid (paper section 4, Bauer & Springel
2012) and for the slice images (paper figs. 4, 6, 8).

- :func:`nearest_particle`: index of the particle closest (minimum image) to each query
  point.  Ties are broken towards the smaller particle index, so the result does not depend
  on the search order or the number of threads.
- :func:`kernel_interpolate`: the Shepard-normalised kernel estimate
  f(y) = sum_j V_j f_j W(|y - x_j|, H_j) / sum_j V_j W(|y - x_j|, H_j), V_j = m_j / rho_j,
  a scatter-form SPH interpolant with each particle's own support radius H_j.  A point that
  no kernel reaches falls back to its nearest particle.

A planar run (``dimension`` 2, a planar kernel id: every z = 0, the box's third length 1)
bins its particles into one layer of cells, and its query points lie in the plane z = 0.
"""
from __future__ import annotations

import math

import numpy as np
import numba
from numba import prange

from ..jit import loop
from ..kernels import kernel_w
from ..neighbours import cell_indices, counting_sort
from ..physics.geometry import minimum_image


class CellGrid:
    """Particles binned into ``ncell`` cells per dimension, in cell order.

    ``xs`` are the positions wrapped into [0, box) in cell order, ``order[p]`` the original
    index of the particle at sorted position p, ``start`` the CSR cell offsets.
    """

    def __init__(self, x, box, ncell):
        box = np.asarray(box, dtype=np.float64)
        x = np.mod(np.asarray(x, dtype=np.float64), box)
        x = np.where(x >= box, 0.0, x)            # np.mod can round up to box itself
        self.box = box
        self.ncell = np.asarray(ncell, dtype=np.int64)
        cid = cell_indices(x, box, self.ncell)
        self.order, self.start = counting_sort(cid, int(np.prod(self.ncell)))
        self.xs = np.ascontiguousarray(x[self.order])


def _cells_for_spacing(box, n, per_cell=1.0, dimension=3):
    """Cells per dimension so that a cell holds about ``per_cell`` particles (one layer of
    cells in 2-D)."""
    box = np.asarray(box, dtype=np.float64)
    # a planar box is (L_x, L_y, 1): its product is the area
    w = (per_cell * float(np.prod(box)) / max(n, 1)) ** (1.0 / dimension)
    nc = np.maximum(1, np.floor(box / w)).astype(np.int64)
    if dimension == 2:
        nc[2] = 1
    return nc


@numba.njit(cache=True, inline="always")
def _cell_of(p, box, nc):
    return min(max(int(p / box * nc), 0), nc - 1)


@loop
def _nearest_loop(xs, order, start, box, ncell, q, out):
    nq = q.shape[0]
    bx, by, bz = box[0], box[1], box[2]
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    w0, w1, w2 = bx / n0, by / n1, bz / n2
    for iq in prange(nq):
        px = q[iq, 0] - math.floor(q[iq, 0] / bx) * bx
        py = q[iq, 1] - math.floor(q[iq, 1] / by) * by
        pz = q[iq, 2] - math.floor(q[iq, 2] / bz) * bz
        c0 = _cell_of(px, bx, n0)
        c1 = _cell_of(py, by, n1)
        c2 = _cell_of(pz, bz, n2)
        best = np.inf
        bj = -1
        k = 0
        while True:
            f0 = 2 * k + 1 >= n0
            f1 = 2 * k + 1 >= n1
            f2 = 2 * k + 1 >= n2
            # cells with Chebyshev offset < k were visited before (only when no axis wraps)
            skip_inner = k > 0 and not (f0 or f1 or f2)
            a0, m0 = (0, n0) if f0 else (c0 - k, 2 * k + 1)
            a1, m1 = (0, n1) if f1 else (c1 - k, 2 * k + 1)
            a2, m2 = (0, n2) if f2 else (c2 - k, 2 * k + 1)
            for ia in range(m0):
                oa = a0 + ia
                for ib in range(m1):
                    ob = a1 + ib
                    for ic in range(m2):
                        oc = a2 + ic
                        if skip_inner and abs(oa - c0) < k and abs(ob - c1) < k \
                                and abs(oc - c2) < k:
                            continue
                        c = ((oa % n0) * n1 + (ob % n1)) * n2 + (oc % n2)
                        for p in range(start[c], start[c + 1]):
                            dx = minimum_image(xs[p, 0] - px, bx)
                            dy = minimum_image(xs[p, 1] - py, by)
                            dz = minimum_image(xs[p, 2] - pz, bz)
                            d2 = dx * dx + dy * dy + dz * dz
                            j = order[p]
                            if d2 < best or (d2 == best and j < bj):
                                best = d2
                                bj = j
            if f0 and f1 and f2:
                break
            # distance from the point to the faces of the searched block of cells: no
            # unvisited particle can be closer than that
            g = np.inf
            if not f0:
                g = min(g, px - (c0 - k) * w0, (c0 + k + 1) * w0 - px)
            if not f1:
                g = min(g, py - (c1 - k) * w1, (c1 + k + 1) * w1 - py)
            if not f2:
                g = min(g, pz - (c2 - k) * w2, (c2 + k + 1) * w2 - pz)
            if bj >= 0 and best < g * g:
                break
            k += 1
        out[iq] = bj


def nearest_particle(x, box, points, grid: CellGrid | None = None, dimension=3):
    """Index of the nearest particle (periodic minimum image) to each point (M, 3);
    ``dimension`` 2: a planar run (one layer of cells)."""
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    if grid is None:
        grid = CellGrid(x, box, _cells_for_spacing(box, len(x), dimension=dimension))
    out = np.empty(points.shape[0], dtype=np.int64)
    _nearest_loop(grid.xs, grid.order, grid.start, grid.box, grid.ncell, points, out)
    return out


@numba.njit(cache=True, inline="always")
def _cell_range(c, m, nc):
    """(first cell, count) of the cells within m of cell c along one axis (all if they wrap)."""
    if 2 * m + 1 >= nc:
        return 0, nc
    return c - m, 2 * m + 1


@loop
def _interp_loop(xs, order, start, box, ncell, reach, Hs, Vs, fs, kid, q, out, wsum):
    nq = q.shape[0]
    nf = fs.shape[1]
    bx, by, bz = box[0], box[1], box[2]
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    for iq in prange(nq):
        px = q[iq, 0] - math.floor(q[iq, 0] / bx) * bx
        py = q[iq, 1] - math.floor(q[iq, 1] / by) * by
        pz = q[iq, 2] - math.floor(q[iq, 2] / bz) * bz
        s0, k0 = _cell_range(_cell_of(px, bx, n0), reach, n0)
        s1, k1 = _cell_range(_cell_of(py, by, n1), reach, n1)
        s2, k2 = _cell_range(_cell_of(pz, bz, n2), reach, n2)
        sw = 0.0
        for a in range(k0):
            ca = (s0 + a) % n0
            for b in range(k1):
                cb = (s1 + b) % n1
                for e in range(k2):
                    c = (ca * n1 + cb) * n2 + (s2 + e) % n2
                    for p in range(start[c], start[c + 1]):
                        dx = minimum_image(xs[p, 0] - px, bx)
                        dy = minimum_image(xs[p, 1] - py, by)
                        dz = minimum_image(xs[p, 2] - pz, bz)
                        r2 = dx * dx + dy * dy + dz * dz
                        h = Hs[p]
                        if r2 < h * h:
                            w = Vs[p] * kernel_w(kid, math.sqrt(r2), h)
                            sw += w
                            for f in range(nf):
                                out[iq, f] += w * fs[p, f]
        wsum[iq] = sw
        if sw > 0.0:
            for f in range(nf):
                out[iq, f] /= sw


def kernel_interpolate(x, box, points, fields, vol, H, kid):
    """Shepard-normalised kernel interpolation of ``fields`` (N, F) to ``points`` (M, 3)
    (see the module docstring); returns (M, F).  A planar ``kid`` (the run's kernel id)
    gives the 2-D kernel and one layer of cells."""
    from ..kernels import kernel_dimension
    from ..neighbours import cell_layout
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    fields = np.asarray(fields, dtype=np.float64)
    squeeze = fields.ndim == 1
    fields = fields.reshape(len(x), -1)
    H = np.asarray(H, dtype=np.float64)
    dim = kernel_dimension(int(kid))
    ncell, reach = cell_layout(box, float(H.max()), dimension=dim)
    grid = CellGrid(x, box, ncell)
    o = grid.order
    out = np.zeros((points.shape[0], fields.shape[1]))
    wsum = np.zeros(points.shape[0])
    _interp_loop(grid.xs, o, grid.start, grid.box, grid.ncell, reach,
                 np.ascontiguousarray(H[o]), np.ascontiguousarray(np.asarray(vol, float)[o]),
                 np.ascontiguousarray(fields[o]), int(kid), points, out, wsum)
    empty = wsum <= 0.0
    if empty.any():
        out[empty] = fields[nearest_particle(x, box, points[empty], dimension=dim)]
    return out[:, 0] if squeeze else out
