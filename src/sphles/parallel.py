"""Processes of a run: one (the default) or MPI ranks (``mpiexec -n R sphles run ...``).

The serial path never imports mpi4py.  :func:`world` returns a :class:`Serial` stand-in
unless the process was started by an MPI launcher with more than one rank (detected from the
launchers' environment variables), in which case mpi4py is required (``pip install
sphles[mpi]``) and its COMM_WORLD is wrapped in :class:`Ranks`.  Both offer the few
collectives the driver needs, all with results identical on every rank.
"""
from __future__ import annotations

import os

import numpy as np

#: Environment variables by which MPI launchers announce the number of ranks
#: (MPICH/Hydra and Intel MPI, Open MPI, PMIx).
_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE")


class MPIUnavailable(RuntimeError):
    """Started with several ranks, but mpi4py cannot be imported."""


def launched_ranks():
    """Number of ranks the launcher announced (1 if none)."""
    for k in _SIZE_VARIABLES:
        v = os.environ.get(k)
        if v and v.isdigit():
            return int(v)
    return 1


class Serial:
    """One process: every collective is the identity."""
    rank = 0
    size = 1
    parallel = False

    def allgather(self, obj):
        return [obj]

    def gather(self, obj):
        """Every rank's obj on rank 0 (a list there, None elsewhere)."""
        return [obj]

    def bcast(self, obj):
        return obj

    def barrier(self):
        pass

    def max(self, value):
        return value

    def sum(self, value):
        return value

    def all(self, flag):
        return bool(flag)


class Ranks(Serial):
    """MPI ranks (an mpi4py communicator).  Reductions of scalars go through ``allgather``
    and are combined in rank order, so every rank gets the identical result."""
    parallel = True

    def __init__(self, comm):
        self.comm = comm
        self.rank = comm.Get_rank()
        self.size = comm.Get_size()

    def allgather(self, obj):
        return self.comm.allgather(obj)

    def gather(self, obj):
        return self.comm.gather(obj, root=0)

    def bcast(self, obj):
        return self.comm.bcast(obj, root=0)

    def barrier(self):
        self.comm.Barrier()

    def max(self, value):
        return max(self.allgather(value))

    def sum(self, value):
        out = None
        for v in self.allgather(value):
            out = v if out is None else out + v
        return out

    def all(self, flag):
        return all(self.allgather(bool(flag)))

    # -- arrays --------------------------------------------------------------------------------
    def exchange(self, send, counts):
        """All-to-all of rows: ``send`` holds the rows for rank 0, then rank 1, ...
        (``counts[r]`` of them); returns the received rows ordered by source rank, and the
        number from each source."""
        from mpi4py import MPI
        counts = np.ascontiguousarray(counts, dtype=np.int64)
        rcounts = np.empty(self.size, dtype=np.int64)
        self.comm.Alltoall(counts, rcounts)
        send = np.ascontiguousarray(send)
        row = send.dtype.itemsize * int(np.prod(send.shape[1:], dtype=np.int64))
        recv = np.empty((int(rcounts.sum()),) + send.shape[1:], dtype=send.dtype)
        sc, rc = counts * row, rcounts * row
        sd = np.concatenate([[0], np.cumsum(sc)[:-1]])
        rd = np.concatenate([[0], np.cumsum(rc)[:-1]])
        self.comm.Alltoallv([send.view(np.uint8).reshape(-1), sc, sd, MPI.BYTE],
                            [recv.view(np.uint8).reshape(-1), rc, rd, MPI.BYTE])
        return recv, rcounts

    def sum_counts(self, a):
        """Element-wise sum over ranks of an integer array (Allreduce: exact)."""
        from mpi4py import MPI
        a = np.ascontiguousarray(a, dtype=np.int64)
        out = np.empty_like(a)
        self.comm.Allreduce(a, out, op=MPI.SUM)
        return out


def threads_per_rank(threads, comm):
    """``run.threads`` for this rank: as given, or for 0 (all cores) the cores of this node
    shared among the ranks on it (MPICH's MPI_LOCALNRANKS, Open MPI's local size; else all
    ranks), so that ranks do not oversubscribe the cores."""
    if threads or not comm.parallel:
        return threads
    local = (os.environ.get("MPI_LOCALNRANKS") or os.environ.get("OMPI_COMM_WORLD_LOCAL_SIZE")
             or str(comm.size))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // max(1, int(local)))


_WORLD = None


def world():
    """The run's processes (cached): :class:`Ranks` under an MPI launcher with more than one
    rank (or ``SPHLES_MPI=1``), else :class:`Serial`."""
    global _WORLD
    if _WORLD is None:
        if launched_ranks() > 1 or os.environ.get("SPHLES_MPI") == "1":
            try:
                from mpi4py import MPI
            except ImportError:
                raise MPIUnavailable(
                    f"started as one of {launched_ranks()} MPI ranks, but mpi4py is not "
                    f"installed: pip install 'sphles[mpi]' (brings mpi4py and MPICH; use "
                    f"the environment's own bin/mpiexec), or run without mpiexec") from None
            _WORLD = Ranks(MPI.COMM_WORLD)
        else:
            _WORLD = Serial()
    return _WORLD


def global_median(comm, a):
    """The median of the union of every rank's ``a`` (as numpy.median: the mean of the two
    middle values for an even count), found by bisection on the order of the values
    (exact for finite non-negative float64 data: their bit patterns sort as the values)."""
    a = np.asarray(a, dtype=np.float64)
    if not comm.parallel:
        return float(np.median(a)) if a.size else float("nan")
    local = np.sort(a[np.isfinite(a)])
    n = comm.sum(local.size)
    if n == 0:
        return float("nan")
    bits = local.view(np.int64)
    ends = [e for e in comm.allgather((int(bits[0]), int(bits[-1])) if bits.size else None)
            if e is not None]
    first, last = min(e[0] for e in ends), max(e[1] for e in ends)

    def kth(k):
        # smallest bit pattern b with count(bits <= b) > k
        lo, hi = first, last
        while lo < hi:
            mid = lo + (hi - lo) // 2
            if comm.sum(int(np.searchsorted(bits, mid, side="right"))) > k:
                hi = mid
            else:
                lo = mid + 1
        return float(np.array([lo], dtype=np.int64).view(np.float64)[0])

    if n % 2:
        return kth(n // 2)
    return 0.5 * (kth(n // 2 - 1) + kth(n // 2))


def rank_rows(n, rank, size):
    """Rows [a, b) of an n-row table that rank ``rank`` of ``size`` reads or starts with."""
    return n * rank // size, n * (rank + 1) // size
