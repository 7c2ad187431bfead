"""Writing per-particle tables held by several ranks into one file, in chunks.

Every rank knows the global row of each of its particles; rank 0 receives the rows of one
chunk at a time (``CHUNK_ROWS``) from all ranks, assembles it and writes it, so no rank ever
holds the whole state.  On one process the same code writes the same file.
"""
from __future__ import annotations

import numpy as np

from ..parallel import Serial

#: Rows per gathered chunk (about 50 MB for a snapshot's fields in float64).
CHUNK_ROWS = 1 << 18


def rank_offset(comm, n_local):
    """(first global row of this rank's particles, total) when ranks are concatenated."""
    counts = comm.allgather(int(n_local))
    return sum(counts[:comm.rank]), sum(counts)


def id_rows(comm, ids):
    """Global row of each local particle in ParticleIDs order (the snapshot layout).  Ids
    0..N-1 (every case's lattice labels) are their own rows; other labels are ranked on
    rank 0 (their ids only)."""
    ids = np.asarray(ids, dtype=np.int64)
    ranges = comm.allgather((len(ids), int(ids.min()), int(ids.max())) if len(ids)
                            else (0, None, None))
    n_total = sum(r[0] for r in ranges)
    lo = min((r[1] for r in ranges if r[0]), default=0)
    hi = max((r[2] for r in ranges if r[0]), default=-1)
    if lo == 0 and hi == n_total - 1:
        return ids, n_total
    parts = comm.allgather(ids)
    everything = np.concatenate(parts)
    rank = np.empty(len(everything), dtype=np.int64)
    rank[np.argsort(everything, kind="stable")] = np.arange(len(everything))
    off = sum(len(p) for p in parts[:comm.rank])
    return rank[off:off + len(ids)], n_total


def gather_chunks(comm, rows, arrays, n_total, write_block, chunk=CHUNK_ROWS):
    """Call ``write_block(a, b, {name: rows a..b-1})`` on rank 0 for consecutive chunks
    covering rows 0..n_total-1; ``rows``: the global row of each local particle, ``arrays``:
    local per-particle arrays.  Collective: every rank must call it."""
    rows = np.asarray(rows, dtype=np.int64)
    perm = np.argsort(rows, kind="stable")
    srows = rows[perm]
    for a in range(0, max(n_total, 1), chunk):
        b = min(n_total, a + chunk)
        lo, hi = np.searchsorted(srows, a), np.searchsorted(srows, b)
        sel = perm[lo:hi]
        part = (srows[lo:hi] - a, {k: v[sel] for k, v in arrays.items()})
        parts = comm.gather(part)
        if comm.rank != 0:
            continue
        block = {}
        for k, v in arrays.items():
            out = np.empty((b - a,) + v.shape[1:], dtype=v.dtype)
            for r, d in parts:
                out[r] = d[k]
            block[k] = out
        write_block(a, b, block)


SERIAL = Serial()
