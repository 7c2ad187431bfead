"""The CPU backend across MPI ranks: domain decomposition, migration and ghost copies.

Each rank owns a contiguous range of the cells along the Morton curve of the neighbour grid
(cells of half the global search radius), balanced by particle count.  At every list build
(the same decision on every rank, see ``CPUBackend.update_neighbours``):

1. the global search radius fixes the cell grid; every rank histograms its particles over
   Morton buckets, the histograms are summed and cut into ``size`` ranges of equal count;
2. particles migrate to the rank owning their cell (every field that is not recomputed by
   the evaluation travels: ``migrated_fields``), and are sorted along the curve, by id
   within a cell (the same order a single process uses);
3. every particle whose cell is within the search reach of another rank's cell is sent to
   that rank as a ghost (positions, ids, search radii); the ghost set is fixed until the
   next build, which the Verlet criterion makes sufficient (a pair that interacts now was
   within the search radius at the build);
4. the list is built over owned + ghost particles with rows for the owned ones, on the
   global grid, ordered within cells by id, so a row holds the same particles in the same
   order as on one process: the sums of a gather pass are bit-for-bit those of a single
   process.  An antisymmetric pass evaluates a pair with a ghost on both ranks, with operands
   in id order (bit-for-bit antisymmetric); its accumulation order differs from one
   process's, so its results agree to round-off.

Before each pass the ghost copies of exactly the fields the pass reads of neighbours
(the pass's ``neighbour_reads``) are refreshed if anything wrote them since their last
refresh; periodic images need nothing special (minimum-image separations on the global box).
"""
from __future__ import annotations

import time

import numpy as np

from .. import neighbours as nb
from .base import NeighbourRadiusError
from .cpu import CPUBackend


def migrated_fields(scheme):
    """Fields carried to a particle's new rank: all but those every evaluation recomputes."""
    return scheme.with_role("conserved", "carried", "scratch")


#: At most 2^BUCKET_BITS Morton buckets in the load-balancing histogram.
BUCKET_BITS = 20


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


class Layout:
    """The decomposition of one list build: the cell grid of the global search radius
    ``hmax`` and the Morton-bucket ranges of the ranks."""

    def __init__(self, comm, box, hmax, x, dimension=3):
        """Cut the Morton buckets of the grid into equal-count ranges (collective)."""
        box_min = nb.periodic_length(box, dimension)
        if 2.0 * hmax >= box_min:
            raise NeighbourRadiusError(hmax, box_min)
        self.box, self.hmax, self.dimension = box, hmax, dimension
        self.ncell, self.reach = nb.cell_layout(box, hmax, dimension=dimension)
        total = int(np.prod(self.ncell))
        self.shift = max(0, int(total - 1).bit_length() - BUCKET_BITS)
        self.rank_of_cell = nb.morton_cell_rank(self.ncell)
        bucket = self.rank_of_cell[self.cells(x)] >> self.shift
        counts = comm.sum_counts(np.bincount(bucket, minlength=((total - 1) >> self.shift) + 1))
        cum = np.cumsum(counts)
        targets = (np.arange(1, comm.size) * int(cum[-1])) // comm.size
        self.bounds = np.searchsorted(cum, targets, side="right")

    def cells(self, x):
        return nb.cell_indices(x, self.box.astype(x.dtype), self.ncell)

    def owner(self, cells):
        """Rank owning each (flat) cell."""
        return np.searchsorted(self.bounds, self.rank_of_cell[cells] >> self.shift,
                               side="right")

    def ghost_sends(self, comm, x):
        """(indices, counts per destination rank) of this rank's particles (positions x)
        that lie in cells within the search reach of another rank's cells."""
        cid = self.cells(x)
        cells, inv = np.unique(cid, return_inverse=True)
        near = self.owner(neighbour_cells(cells, self.ncell, self.reach))
        send = [np.zeros(0, dtype=np.int64) if r == comm.rank
                else np.nonzero((near == r).any(axis=1)[inv])[0] for r in range(comm.size)]
        return (np.concatenate(send).astype(np.int64),
                np.array([len(q) for q in send], dtype=np.int64))


def migrate(comm, layout, arrays):
    """Send every particle (rows of the arrays in ``arrays``, which include 'x' and 'ids')
    to the rank owning its cell; returns the arrays of the particles now owned, sorted
    along the Morton curve, by id within a cell, and the bytes this rank sent."""
    dest = layout.owner(layout.cells(arrays["x"]))
    order = np.argsort(dest, kind="stable")
    counts = np.bincount(dest, minlength=comm.size)
    moved, sent = {}, 0
    for k, a in arrays.items():
        moved[k], _ = comm.exchange(a[order], counts)
        # bytes that leave this rank (the rows it keeps are copied locally)
        sent += a.nbytes // max(len(a), 1) * int(len(a) - counts[comm.rank])
    perm, _ = nb.morton_order(moved["x"], moved["ids"], layout.box, layout.hmax,
                              layout.dimension)
    return {k: np.ascontiguousarray(a[perm]) for k, a in moved.items()}, sent


class HaloExchange:
    """What the distributed backends share: collective decisions, the ghost bookkeeping
    (which fields are stale in the ghost copies) and the refresh protocol; the backend
    supplies ``_ghost_rows(names)`` (the packed rows it sends) and ``_set_ghosts(names,
    recv)``."""

    def _init_halo(self, comm, n_total):
        self.comm = comm
        self.n_total = int(n_total)
        self.n_ghost = 0
        self._send_counts = np.zeros(comm.size, dtype=np.int64)
        self._stale_names = set()
        #: halo statistics: bytes this rank sent in ghost refreshes, in builds (migration and
        #: the ghost set), and the number of refreshes
        self.halo_bytes = 0
        self.build_bytes = 0
        self.halo_refreshes = 0

    def _max(self, value):
        return self.comm.max(value)

    def _all(self, flag):
        return self.comm.all(flag)

    def _first_problem(self, problem):
        return next((p for p in self.comm.allgather(problem) if p is not None), None)

    def summary(self):
        return self._combine_ranks(*self._summary_chunks())

    def interacting_pairs(self):
        return int(self.comm.sum(super().interacting_pairs()))

    def candidate_pairs(self):
        return int(self.comm.sum(super().candidate_pairs()))

    def _combine_ranks(self, sums, mins, maxs):
        """Per-chunk partial reductions of this rank -> the global summary (rank order)."""
        s = np.zeros(sums.shape[1])
        for row in sums:
            s += row
        rows = self.comm.allgather((s, mins.min(axis=0), maxs.max(axis=0)))
        return self.combine_summary(np.array([r[0] for r in rows]),
                                    np.array([r[1] for r in rows]),
                                    np.array([r[2] for r in rows]))

    def _decompose(self, R, x, ids, arrays):
        """Layout for the global max of R, migration of ``arrays`` (and R), ghost sends and
        the ghosts' positions, ids and radii.  Returns (layout, moved, gx, gids, gR)."""
        layout = Layout(self.comm, self.box_array, self.comm.max(float(R.max(initial=0.0))), x,
                        self.dimension)
        arrays = dict(arrays, x=x, ids=ids, R=np.asarray(R))
        moved, sent = migrate(self.comm, layout, arrays)
        self.build_bytes += sent
        self._send, self._send_counts = layout.ghost_sends(self.comm, moved["x"])
        s = self._send
        gx, _ = self.comm.exchange(moved["x"][s], self._send_counts)
        gids, _ = self.comm.exchange(moved["ids"][s], self._send_counts)
        gR, _ = self.comm.exchange(moved["R"][s], self._send_counts)
        self.build_bytes += (moved["x"].itemsize * 4 + 8) * len(s)
        self.n_ghost = len(gx)
        self._stale_names = {fd.name for fd in self.scheme.fields} - {"x", "ids"}
        return layout, moved, gx, gids, gR

    def _refresh(self, pass_name, velocity="v", mass="m"):
        """Bring the ghosts' copies of what ``pass_name`` reads of neighbours up to date."""
        p = self.pass_named(pass_name)
        names = [k for k in p.bound(p.neighbour_reads, velocity, mass)
                 if k in self._stale_names]
        if not names:
            return
        t0 = time.perf_counter()
        buf = self._ghost_rows(names)
        recv, _ = self.comm.exchange(buf, self._send_counts)
        self._set_ghosts(names, recv)
        self._stale_names.difference_update(names)
        self.halo_bytes += buf.nbytes
        self.halo_refreshes += 1
        self.add_time("halo", time.perf_counter() - t0)

    def _stale(self, pass_name, velocity="v", mass="m", names=()):
        if pass_name is not None:
            p = self.pass_named(pass_name)
            names = tuple(names) + p.bound(p.writes, velocity, mass)
        self._stale_names.update(names)


def pack_columns(arrays):
    """Rows of several fields side by side (one buffer per exchange)."""
    cols = [a.reshape(len(a), int(np.prod(a.shape[1:], dtype=np.int64))) for a in arrays]
    return np.concatenate(cols, axis=1) if len(cols) > 1 else np.ascontiguousarray(cols[0])


def unpack_columns(recv, shapes):
    """The inverse of :func:`pack_columns`: one array per entry of ``shapes`` (components)."""
    out, c = [], 0
    for w in shapes:
        out.append(recv[:, c] if w == 1 else recv[:, c:c + w])
        c += w
    return out


class DistributedCPUBackend(HaloExchange, CPUBackend):
    """:class:`CPUBackend` on this rank's particles plus ghost copies (module docstring)."""

    name = "cpu"

    def __init__(self, params, box, n, dtype, skin, scheme, passes=None, threads=0, comm=None,
                 n_total=None):
        CPUBackend.__init__(self, params, box, n, dtype, skin, scheme, passes, threads)
        self._init_halo(comm, n_total)
        self.n_own = int(n)
        self.n = int(n_total)

    def _sort(self, hmax):
        """Nothing: particles are sorted when they have migrated (in :meth:`_build`)."""

    def _build(self, R, carry=None):
        """Decompose, migrate, exchange ghosts and build the list for search radii ``R`` of
        the owned particles; ``carry``: more per-particle arrays to migrate (returned)."""
        t0 = time.perf_counter()
        o = self.n_own
        arrays = {k: self.f[k][:o] for k in migrated_fields(self.scheme)
                  if k not in ("x", "ids")}
        arrays.update(carry or {})
        layout, moved, gx, gids, gR = self._decompose(R, self.f["x"][:o], self.f["ids"][:o],
                                                      arrays)
        o, g = len(moved["x"]), self.n_ghost
        f = {}
        for fd in self.scheme.fields:
            a = np.full(fd.shape(o + g), fd.initial or 0,
                        np.int64 if fd.kind == "int" else self.dtype)
            if fd.name in moved:
                a[:o] = moved[fd.name]
            f[fd.name] = a
        f["x"][o:] = gx
        f["ids"][o:] = gids
        self.f = f
        self.n_own = o
        self._allocate_buffers(o)
        Rown = moved["R"].astype(self.dtype)
        self._build_list(Rown, np.concatenate([Rown, gR]), layout.hmax)
        self.add_time("neighbours", time.perf_counter() - t0)
        return {k: moved[k] for k in (carry or {})}

    def _rebuild_at(self, R, x_built):
        """Decomposition, ghosts and list from the build radii R and positions x_built of a
        checkpoint (rows in any order, from any rank count)."""
        x_now = self.own("x").copy()
        self.own("x")[...] = x_built
        back = self._build(np.asarray(R, dtype=self.dtype), carry={"x_now": x_now})
        self.own("x")[...] = back["x_now"]
        self._stale_names.add("x")

    # -- ghost rows ------------------------------------------------------------------------------
    def _ghost_rows(self, names):
        return pack_columns([self.f[k][self._send] for k in names])

    def _set_ghosts(self, names, recv):
        o = self.n_own
        widths = [1 if self.f[k].ndim == 1 else self.f[k].shape[1] for k in names]
        for k, block in zip(names, unpack_columns(recv, widths)):
            self.f[k][o:] = block
