"""The CPU backend across MPI ranks: domain decomposition, migration and ghost copies.

Each rank owns a contiguous range of the cells along the Morton curve of the neighbour grid
(cells of half the global search radius), balanced by particle count.  At every list build
(the same decision on every rank, see ``CPUBackend.update_neighbours``):

1. the global search radius fixes the cell grid; every rank histograms its particles over
   Morton buckets, the histograms are summed and cut into ``size`` ranges of equal count;
2. particles migrate to the rank owning their cell (every field that is not recomputed by
   the evaluation travels: ``MIGRATED_FIELDS``), and are sorted along the curve, by id
   within a cell (the same order a single process uses);
3. every particle whose cell is within the search reach of another rank's cell is sent to
   that rank as a ghost (positions, ids, search radii); the ghost set is fixed until the
   next build, which the Verlet criterion makes sufficient (a pair that interacts now was
   within the search radius at the build);
4. the list is built over owned + ghost particles with rows for the owned ones, on the
   global grid, ordered within cells by id, so a row holds the same particles in the same
   order as on one process: the density and gradient sums are bit-for-bit those of a single
   process.  The force pass evaluates a pair with a ghost on both ranks, with operands in id
   order (bit-for-bit antisymmetric); its accumulation order differs from one process's, so
   forces agree to round-off.

Before each pass the ghost copies of exactly the fields the pass reads of neighbours
(``scheme.PASSES[...].neighbour_reads``) are refreshed if anything wrote them since their last
refresh; periodic images need nothing special (minimum-image separations on the global box).
"""
from __future__ import annotations

import time

import numpy as np

from .. import neighbours as nb
from ..scheme import FIELDS, PASSES, fields_with_role
from .base import NeighbourRadiusError
from .cpu import FORCE_CHUNKS, FORCE_COLUMNS, CPUBackend, morton_order

#: Fields carried to a particle's new rank: all but those every evaluation recomputes.
MIGRATED_FIELDS = fields_with_role("conserved", "carried", "scratch")
#: At most 2^BUCKET_BITS Morton buckets in the load-balancing histogram.
BUCKET_BITS = 20
_PASS = {p.name: p for p in PASSES}


def neighbour_cells(cells, ncell, reach):
    """Flat indices of the cells within ``reach`` of each cell (periodic; all cells along an
    axis with fewer than 2 reach + 1 of them), shape (len(cells), K)."""
    c = np.asarray(cells, dtype=np.int64)
    n0, n1, n2 = (int(v) for v in ncell)
    coords = (c // (n1 * n2), (c // n2) % n1, c % n2)
    axes = []
    for a, nc in zip(coords, (n0, n1, n2)):
        if 2 * reach + 1 >= nc:
            axes.append(np.broadcast_to(np.arange(nc), (len(c), nc)))
        else:
            axes.append((a[:, None] + np.arange(-reach, reach + 1)[None, :]) % nc)
    a, b, e = axes
    flat = (a[:, :, None, None] * n1 + b[:, None, :, None]) * n2 + e[:, None, None, :]
    return flat.reshape(len(c), -1)


class DistributedCPUBackend(CPUBackend):
    """:class:`CPUBackend` on this rank's particles plus ghost copies (module docstring)."""

    name = "cpu"

    def __init__(self, params, box, n, dtype, skin, sfs_function=None, threads=0, comm=None,
                 n_total=None):
        super().__init__(params, box, n, dtype, skin, sfs_function, threads)
        self.comm = comm
        self.n_own = int(n)
        self.n = int(n_total)
        self.n_ghost = 0
        self._send = np.zeros(0, dtype=np.int64)
        self._send_counts = np.zeros(comm.size, dtype=np.int64)
        self._stale_names = set()
        #: halo statistics: bytes this rank sent in ghost refreshes, in builds (migration and
        #: the ghost set), and the number of refreshes
        self.halo_bytes = 0
        self.build_bytes = 0
        self.halo_refreshes = 0

    # -- collective decisions ----------------------------------------------------------------
    def _max(self, value):
        return self.comm.max(value)

    def _all(self, flag):
        return self.comm.all(flag)

    def _first_problem(self, problem):
        return next((p for p in self.comm.allgather(problem) if p is not None), None)

    def summary(self):
        sums, mins, maxs = self._summary_chunks()
        s = np.zeros(sums.shape[1])
        for row in sums:
            s += row
        rows = self.comm.allgather((s, mins.min(axis=0), maxs.max(axis=0)))
        return self.combine_summary(np.array([r[0] for r in rows]),
                                    np.array([r[1] for r in rows]),
                                    np.array([r[2] for r in rows]))

    def interacting_pairs(self):
        return int(self.comm.sum(super().interacting_pairs()))

    # -- decomposition and ghosts -------------------------------------------------------------
    def _sort(self, hmax):
        """Nothing: particles are sorted when they have migrated (in :meth:`_build`)."""

    def _owners(self, bucket_of_cell, bounds):
        return np.searchsorted(bounds, bucket_of_cell, side="right")

    def _build(self, R, carry=None):
        """Decompose, migrate, exchange ghosts and build the list for search radii ``R`` of
        the owned particles; ``carry``: more per-particle arrays to migrate (returned)."""
        comm = self.comm
        t0 = time.perf_counter()
        hmax = comm.max(float(R.max(initial=0.0)))
        if 2.0 * hmax >= self.box_array.min():
            raise NeighbourRadiusError(hmax, self.box_array.min())
        ncell, reach = nb.cell_layout(self.box_array, hmax)
        total = int(np.prod(ncell))
        shift = max(0, int(total - 1).bit_length() - BUCKET_BITS)
        rank_of_cell = nb.morton_cell_rank(ncell)
        o = self.n_own
        x = self.own("x")
        key = rank_of_cell[nb.cell_indices(x, self.box_array.astype(x.dtype), ncell)]
        # 1. equal-count ranges of Morton buckets
        counts = comm.sum_array(np.bincount(key >> shift, minlength=((total - 1) >> shift) + 1))
        cum = np.cumsum(counts)
        targets = (np.arange(1, comm.size) * int(cum[-1])) // comm.size
        bounds = np.searchsorted(cum, targets, side="right")
        # 2. migration
        dest = self._owners(key >> shift, bounds)
        order = np.argsort(dest, kind="stable")
        send_counts = np.bincount(dest, minlength=comm.size)
        moved = {}
        arrays = {k: self.f[k][:o] for k in MIGRATED_FIELDS}
        arrays["R"] = np.asarray(R)
        arrays.update(carry or {})
        for k, a in arrays.items():
            moved[k], _ = comm.exchange(a[order], send_counts)
            # bytes that leave this rank (the rows it keeps are copied locally)
            self.build_bytes += a.nbytes // max(len(a), 1) * int(len(a) - send_counts[comm.rank])
        o = len(moved["x"])
        perm, key = morton_order(moved["x"], moved["ids"], self.box_array, hmax)
        moved = {k: np.ascontiguousarray(a[perm]) for k, a in moved.items()}
        key = key[perm]
        # 3. ghosts: my particles in cells within reach of another rank's cells
        x = moved["x"]
        cid = nb.cell_indices(x, self.box_array.astype(x.dtype), ncell)
        cells, inv = np.unique(cid, return_inverse=True)
        near = self._owners(rank_of_cell[neighbour_cells(cells, ncell, reach)] >> shift,
                            bounds)
        send = []
        for r in range(comm.size):
            if r == comm.rank:
                send.append(np.zeros(0, dtype=np.int64))
                continue
            send.append(np.nonzero((near == r).any(axis=1)[inv])[0])
        self._send_counts = np.array([len(s) for s in send], dtype=np.int64)
        self._send = np.concatenate(send).astype(np.int64)
        gx, _ = comm.exchange(x[self._send], self._send_counts)
        gids, _ = comm.exchange(moved["ids"][self._send], self._send_counts)
        gR, _ = comm.exchange(moved["R"][self._send], self._send_counts)
        self.build_bytes += (x.itemsize * 4 + 8) * len(self._send)
        g = len(gx)
        # 4. arrays: owned (migrated) then ghosts
        f = {}
        for fd in FIELDS:
            a = np.full(fd.shape(o + g), fd.initial or 0,
                        np.int64 if fd.kind == "int" else self.dtype)
            if fd.name in moved:
                a[:o] = moved[fd.name]
            f[fd.name] = a
        f["x"][o:] = gx
        f["ids"][o:] = gids
        self.f = f
        self.n_own, self.n_ghost = o, g
        self._fbuf = np.zeros((FORCE_CHUNKS, o, FORCE_COLUMNS), self.dtype)
        self._vbuf = np.zeros((FORCE_CHUNKS, o), self.dtype)
        self._stale_names = {fd.name for fd in FIELDS} - {"x", "ids"}
        Rown = moved["R"].astype(self.dtype)
        cap = int(1.15 * self._max_row) + 8 if self._max_row else 0
        self.neighbours = nb.neighbour_list(f["x"], np.concatenate([Rown, gR]),
                                            self.box_array, cap, ids=f["ids"], rows=o,
                                            hmax=hmax)
        nl = self.neighbours
        self._max_row = int(np.max(nl.end - nl.start, initial=0))
        self._R = Rown
        self._x_built = f["x"][:o].copy()
        self._cap = Rown.copy()
        self.list_builds += 1
        self.add_time("neighbours", time.perf_counter() - t0)
        return {k: moved[k] for k in (carry or {})}

    def restore_neighbours(self, state):
        """Rebuild decomposition, ghosts and list from the build radii and positions of a
        checkpoint (rows in any order, from any rank count)."""
        if state.get("R") is None or state.get("x_built") is None:
            self.update_neighbours(force=True)
            return
        x_now = self.own("x").copy()
        self.own("x")[...] = state["x_built"]
        back = self._build(np.asarray(state["R"], dtype=self.dtype), carry={"x_now": x_now})
        self.own("x")[...] = back["x_now"]
        self._stale_names.add("x")

    # -- ghost refresh --------------------------------------------------------------------------
    @staticmethod
    def _names(names, velocity, mass):
        sub = {"velocity": velocity, "mass": mass}
        return [sub.get(k, k) for k in names]

    def _refresh(self, pass_name, velocity="v", mass="m"):
        names = [k for k in self._names(_PASS[pass_name].neighbour_reads, velocity, mass)
                 if k in self._stale_names]
        if not names:
            return
        t0 = time.perf_counter()
        o, s = self.n_own, self._send
        cols = [self.f[k][:o][s].reshape(len(s), -1) for k in names]
        buf = np.concatenate(cols, axis=1) if len(cols) > 1 else cols[0]
        recv, _ = self.comm.exchange(buf, self._send_counts)
        c = 0
        for k in names:
            a = self.f[k]
            w = 1 if a.ndim == 1 else a.shape[1]
            a[o:] = recv[:, c] if a.ndim == 1 else recv[:, c:c + w]
            c += w
        self._stale_names.difference_update(names)
        self.halo_bytes += buf.nbytes
        self.halo_refreshes += 1
        self.add_time("halo", time.perf_counter() - t0)

    def _stale(self, pass_name, velocity="v", mass="m", names=()):
        if pass_name is not None:
            names = tuple(names) + tuple(self._names(_PASS[pass_name].writes, velocity, mass))
        self._stale_names.update(names)
