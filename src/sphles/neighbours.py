"""Periodic cell grid, cell-sorted particle order and the neighbour list.

The list is symmetric: j is a neighbour of i iff r_ij < max(Hs_i, Hs_j), where Hs >= H is the
search radius (the support radius plus a skin, so the H solve can grow H without a rebuild).
Stored in CSR form (``offsets``, ``neighbours``), self excluded, ordered by the cell
traversal and, within a cell, by particle id: a row is the same sequence of particles
whatever the array order, so the per-particle sums of a pass are too (the basis of equal
results for any number of MPI ranks).
"""
import math
from dataclasses import dataclass

import numpy as np
import numba
from numba import prange

from .jit import loop, physics
from .physics.geometry import minimum_image


def cell_layout(box, cell_min, split=2, dimension=3):
    """Number of cells per dimension (>= 1) so that every cell is at least ``cell_min /
    split`` wide, and the reach m = split (cells to visit either side) so that m cells span
    the search radius ``cell_min``.  A planar run (``dimension`` 2: every z = 0, the box's
    third length 1) has one layer of cells."""
    box = np.asarray(box, dtype=np.float64)
    # Cells of half the search radius: 5^3 cells of (r/2)^3 hold 15.6 r^3 of candidates
    # against 27 r^3 for 3^3 cells of width r (1.7x fewer distance checks).  The CUDA walk
    # uses finer cells and skips those beyond the search radius (backends/cuda.py).
    ncell = np.maximum(1, np.floor(box / (cell_min / split))).astype(np.int64)
    if dimension == 2:
        ncell[2] = 1
    return ncell, int(split)


def periodic_length(box, dimension=3):
    """The smallest periodic length of the box along the run's ``dimension`` axes: a search
    radius must stay below half of it."""
    return float(np.min(np.asarray(box, dtype=np.float64)[:dimension]))


@loop(parallel=False)
def cell_indices(x, box, ncell):
    """Flat cell index of every particle (positions must lie in [0, box))."""
    n = x.shape[0]
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        c0 = min(int(x[i, 0] / box[0] * ncell[0]), ncell[0] - 1)
        c1 = min(int(x[i, 1] / box[1] * ncell[1]), ncell[1] - 1)
        c2 = min(int(x[i, 2] / box[2] * ncell[2]), ncell[2] - 1)
        cid[i] = (c0 * ncell[1] + c1) * ncell[2] + c2
    return cid


def _spread_bits(v):
    """Insert two zero bits between the bits of each entry (10-bit inputs)."""
    v = v.astype(np.uint64) & np.uint64(0x3FF)
    v = (v | (v << np.uint64(16))) & np.uint64(0x30000FF)
    v = (v | (v << np.uint64(8))) & np.uint64(0x300F00F)
    v = (v | (v << np.uint64(4))) & np.uint64(0x30C30C3)
    v = (v | (v << np.uint64(2))) & np.uint64(0x9249249)
    return v


_MORTON_CACHE = {}


def morton_cell_rank(ncell):
    """rank[c] of every flat cell index c along the Morton (Z-order) curve: sorting
    particles by it keeps spatial neighbours closer in memory than row-major cell order
    (smaller index windows for the neighbour gathers).  Falls back to row-major order for
    grids over 1024 cells per dimension."""
    key = tuple(int(c) for c in ncell)
    if key not in _MORTON_CACHE:
        n0, n1, n2 = key
        total = n0 * n1 * n2
        if max(key) > 1024:
            _MORTON_CACHE[key] = np.arange(total, dtype=np.int64)
        else:
            c = np.arange(total, dtype=np.int64)
            c0, c1, c2 = c // (n1 * n2), (c // n2) % n1, c % n2
            code = (_spread_bits(c0) << np.uint64(2)) | (_spread_bits(c1) << np.uint64(1)) \
                | _spread_bits(c2)
            rank = np.empty(total, dtype=np.int64)
            rank[np.argsort(code, kind="stable")] = np.arange(total)
            _MORTON_CACHE[key] = rank
    return _MORTON_CACHE[key]


@loop(parallel=False)
def counting_sort(cid, ncells_total):
    """Stable permutation sorting particles by cell, and cell_start (length ncells + 1)."""
    n = cid.shape[0]
    count = np.zeros(ncells_total + 1, dtype=np.int64)
    for i in range(n):
        count[cid[i] + 1] += 1
    for c in range(ncells_total):
        count[c + 1] += count[c]
    start = count.copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cid[i]
        order[start[c]] = i
        start[c] += 1
    return order, count


@numba.njit(cache=True, inline="always")
def _cell_range(c, m, nc):
    """(first offset, count, wrap) of the cells to visit along one dimension."""
    if 2 * m + 1 >= nc:
        return 0, nc, False
    return c - m, 2 * m + 1, True


@dataclass
class NeighbourList:
    """Neighbours of particle i are ``nbr[start[i]:end[i]]`` (rows may be padded)."""
    start: np.ndarray
    end: np.ndarray
    nbr: np.ndarray

    @property
    def entries(self):
        """Total number of (ordered) neighbour pairs."""
        return int(np.sum(self.end - self.start))

    def pairs(self):
        """(i, j) arrays of every entry, and the entry positions k in ``nbr``."""
        counts = self.end - self.start
        i = np.repeat(np.arange(len(counts)), counts)
        k = np.concatenate([np.arange(a, b) for a, b in zip(self.start, self.end)]) \
            if len(counts) else np.zeros(0, np.int64)
        return i, self.nbr[k].astype(np.int64), k


@numba.njit(cache=True, inline="always")
def _wrap(c, nc):
    """c mod nc for -nc <= c < 2 nc (a cell index one reach past either side)."""
    if c < 0:
        return c + nc
    if c >= nc:
        return c - nc
    return c


@numba.njit(cache=True, inline="always")
def _scan(p0, p1, i, xi, yi, zi, hi, x, Hs, bx, by, bz, order, out, fill, pos, limit, cnt):
    """Candidates order[p0:p1] of particle i: (pos, cnt) after adding those within
    max(Hs_i, Hs_j)."""
    for p in range(p0, p1):
        j = order[p]
        if j == i:
            continue
        dx = minimum_image(x[j, 0] - xi, bx)
        dy = minimum_image(x[j, 1] - yi, by)
        dz = minimum_image(x[j, 2] - zi, bz)
        h = max(hi, Hs[j])
        # branch-free: a quarter of the candidates are inside, a branch on it would be
        # mispredicted often; j goes to the next slot either way, kept only if inside
        inside = np.int64(dx * dx + dy * dy + dz * dz < h * h)
        if fill and pos < limit:
            out[pos] = j
            pos += inside
        cnt += inside
    return pos, cnt


@numba.njit(cache=True, inline="always")
def _gap(u, w, xi, tol):
    """Distance from coordinate xi to the cell [u w, (u + 1) w] (unwrapped index u), less
    tol (a particle's cell index is computed with rounding: the gap never overstates)."""
    return max(0.0, u * w - xi - tol, xi - (u + 1) * w - tol)


@loop
def _count_or_fill(x, Hs, box, ncell, reach, cell_start, order, offsets, out, fill,
                   capacity, counts):
    """The rows of the first counts.shape[0] particles (the others are only candidates).
    The cells of a row along the last dimension are consecutive in ``order`` (row-major
    cell order): each (a, b) column of cells is one range of candidates (two where it wraps
    around the box), in the order of the cell walk, trimmed to the cells that a sphere of
    the largest radius max(Hs) reaches and skipped where the column lies beyond it: the
    candidates left out are all farther, so the rows are those of the whole walk."""
    n = counts.shape[0]
    bx, by, bz = box[0], box[1], box[2]
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    wx, wy, wz = bx / n0, by / n1, bz / n2
    tol = 1e-6 * min(wx, wy, wz)
    hmax = 0.0
    for k in range(Hs.shape[0]):
        hmax = max(hmax, Hs[k])
    hmax2 = hmax * hmax
    for i in prange(n):
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        hi = Hs[i]
        c0 = min(int(xi / bx * n0), n0 - 1)
        c1 = min(int(yi / by * n1), n1 - 1)
        c2 = min(int(zi / bz * n2), n2 - 1)
        s0, k0, w0 = _cell_range(c0, reach, n0)
        s1, k1, w1 = _cell_range(c1, reach, n1)
        s2, k2, w2 = _cell_range(c2, reach, n2)
        cnt = 0
        pos = offsets[i] if fill else 0
        # the row's slots: capacity, or (exact rows: capacity 0) the first traversal's count
        limit = pos + (capacity if capacity > 0 else counts[i])
        for a in range(k0):
            gx = _gap(s0 + a, wx, xi, tol) if w0 else 0.0
            ca = _wrap(s0 + a, n0) if w0 else a
            for b in range(k1):
                gy = _gap(s1 + b, wy, yi, tol) if w1 else 0.0
                r2 = hmax2 - gx * gx - gy * gy
                if r2 <= 0.0:
                    continue                         # the column lies beyond hmax
                cb = _wrap(s1 + b, n1) if w1 else b
                base = (ca * n1 + cb) * n2
                lo, hi_, hi2 = 0, n2, 0              # cells [lo, hi_) and [0, hi2)
                if w2:
                    # unwrapped cells [u0, u1) with u0 < n2 and u1 >= 1 (the sphere holds
                    # z_i) and u1 - u0 <= k2 < n2: at most one end wraps
                    rz = math.sqrt(r2) + tol
                    u0 = max(s2, int(math.floor((zi - rz) / wz)))
                    u1 = min(s2 + k2, int(math.floor((zi + rz) / wz)) + 1)
                    lo, hi_ = u0, u1
                    if u0 < 0:
                        lo, hi_, hi2 = u0 + n2, n2, u1
                    elif u1 > n2:
                        hi_, hi2 = n2, u1 - n2
                pos, cnt = _scan(cell_start[base + lo], cell_start[base + hi_], i, xi, yi,
                                 zi, hi, x, Hs, bx, by, bz, order, out, fill, pos, limit,
                                 cnt)
                if hi2 > 0:
                    pos, cnt = _scan(cell_start[base], cell_start[base + hi2], i, xi, yi,
                                     zi, hi, x, Hs, bx, by, bz, order, out, fill, pos,
                                     limit, cnt)
        counts[i] = cnt


def build_neighbour_list(x, Hs, box, ncell, reach, cell_start, order, capacity=0, rows=None):
    """Neighbour list (see module docstring) of the first ``rows`` particles (default: all;
    the others are candidates only, e.g. ghost copies); ``order``/``cell_start`` from
    :func:`cell_order` of the particles' cell indices.

    With ``capacity`` > 0 the list is filled in one traversal into rows of that many slots
    (padded layout); if any particle has more neighbours, it falls back to counting first
    (exact rows, two traversals).  Requires the cell width times ``reach`` to be >= max(Hs).
    """
    n = x.shape[0] if rows is None else int(rows)
    counts = np.empty(n, dtype=np.int64)
    if capacity > 0:
        start = np.arange(n, dtype=np.int64) * capacity
        nbr = np.empty(n * capacity, dtype=np.int32)
        _count_or_fill(x, Hs, box, ncell, reach, cell_start, order, start, nbr, True,
                       capacity, counts)
        if counts.max(initial=0) <= capacity:
            return NeighbourList(start, start + counts, nbr)
    dummy = np.empty(0, dtype=np.int64)
    _count_or_fill(x, Hs, box, ncell, reach, cell_start, order, dummy, dummy, False, 0,
                   counts)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    nbr = np.empty(offsets[-1], dtype=np.int32)
    _count_or_fill(x, Hs, box, ncell, reach, cell_start, order, offsets, nbr, True, 0,
                   counts)
    return NeighbourList(offsets[:-1], offsets[1:], nbr)


def cell_order(cid, ncells_total, ids=None):
    """(order, cell_start) as :func:`counting_sort`, but within a cell by ``ids`` when given
    (a canonical order, independent of the array order)."""
    if ids is None:
        return counting_sort(cid, ncells_total)
    order = np.lexsort((ids, cid)).astype(np.int64)
    start = np.zeros(ncells_total + 1, dtype=np.int64)
    np.cumsum(np.bincount(cid, minlength=ncells_total), out=start[1:])
    return order, start


def neighbour_list(x, R, box, capacity=0, ids=None, rows=None, hmax=None, dimension=3):
    """Neighbour list of positions ``x`` (in [0, box)) with search radii ``R``: every j with
    r_ij < max(R_i, R_j).  Builds the cell grid itself (see :func:`build_neighbour_list`),
    of cells for the search radius ``hmax`` (default max R; all ranks of a run pass the
    global one), ordered within cells by ``ids`` if given; rows for the first ``rows``;
    ``dimension`` 2: a planar run (cell_layout)."""
    box = np.asarray(box, dtype=x.dtype)
    hmax = float(np.max(R)) if hmax is None else float(hmax)
    if 2.0 * hmax >= periodic_length(box, dimension):
        raise ValueError(f"search radius {hmax:.4g} exceeds half the smallest box length "
                         f"{periodic_length(box, dimension):.4g}")
    ncell, reach = cell_layout(box, hmax, dimension=dimension)
    cid = cell_indices(x, box, ncell)
    order, cell_start = cell_order(cid, int(np.prod(ncell)), ids)
    return build_neighbour_list(x, R, box, ncell, reach, cell_start, order, capacity, rows)


def morton_order(x, ids, box, hmax, dimension=3):
    """(order, Morton cell rank of every particle) on the cell grid for search radius hmax:
    particles sorted along the Morton curve of the cells, by id within a cell."""
    ncell, _ = cell_layout(box, hmax, dimension=dimension)
    cid = cell_indices(x, np.asarray(box, dtype=x.dtype), ncell)
    key = morton_cell_rank(ncell)[cid]
    return np.lexsort((ids, key)), key


# -- the walk of a cell grid without a list (the CUDA backend's) ------------------------------
# Scalar functions, compiled like the physics (a kernel calls them per particle): the cells
# around a particle's build cell, g = (n0, n1, n2, reach), culled by their distance.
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
