"""The CUDA backend across MPI ranks (one GPU per rank): the decomposition and ghost
protocol of :mod:`sphles.backends.distributed`, staged through the host.

At each grid build the owned particles are copied to the host, migrated and sorted there
(``distributed.migrate``), the ghost copies are received, and owned + ghosts are uploaded and
sorted into cell order on the device with the ghosts flagged (``CUDABackend.owned = 0``):
every kernel walks them as neighbours and skips them as particles.  The device order of the
owned particles and of the ghost slots is kept from the sort's permutation, so a halo
refresh is a device gather of the rows to send, one host exchange, and a device scatter of the
received rows into the ghost slots.
"""
from __future__ import annotations

import os

import numpy as np
from numba import cuda

from .cuda import CUDABackend
from .distributed import HaloExchange, migrated_fields, pack_columns, unpack_columns


def select_device():
    """One GPU per rank on a node: the node-local rank modulo the GPUs (under the simulator
    there is one fake device)."""
    local = os.environ.get("MPI_LOCALRANKID") or os.environ.get("OMPI_COMM_WORLD_LOCAL_RANK")
    try:
        count = len(cuda.gpus)
        if local is not None and count > 1:
            cuda.select_device(int(local) % count)
    except Exception:       # the simulator or a single device: nothing to choose
        pass


class DistributedCUDABackend(HaloExchange, CUDABackend):
    """:class:`CUDABackend` on this rank's particles plus flagged ghost copies."""

    name = "cuda"

    def __init__(self, params, box, n, dtype, skin, scheme, passes=None, threads=0, comm=None,
                 n_total=None):
        select_device()
        CUDABackend.__init__(self, params, box, n, dtype, skin, scheme, passes, threads)
        self._init_halo(comm, n_total)
        self.n_own = int(n)
        self._own_pos = np.arange(n)            # device row of each owned particle
        self._send = np.zeros(0, dtype=np.int64)
        self._send_pos = self._ghost_pos = None

    # -- data: owned rows in their canonical order ---------------------------------------------
    def upload(self, arrays):
        for k, a in arrays.items():
            full = self.f[k].copy_to_host()
            full[self._own_pos] = np.asarray(a).reshape((len(self._own_pos),) + full.shape[1:])
            self.f[k].copy_to_device(full)

    def to_host(self, names):
        return {k: self.f[k].copy_to_host()[self._own_pos] for k in names}

    # -- decomposition -----------------------------------------------------------------------
    def _build(self, R, carry=None):
        """Migrate, receive ghosts, upload and sort on the device for search radius R (the
        same on every rank); ``carry``: more owned per-particle arrays to migrate."""
        R = self.comm.max(float(R))
        names = [k for k in migrated_fields(self.scheme) if k in self.f]
        host = self.to_host(names)
        arrays = {k: host[k] for k in names if k not in ("x", "ids")}
        arrays.update(carry or {})
        _, moved, gx, gids, _ = self._decompose(np.full(self.n_own, R), host["x"],
                                                host["ids"], arrays)
        o, g = len(moved["x"]), self.n_ghost
        self._allocate(o + g, np.concatenate([np.ones(o, np.int32), np.zeros(g, np.int32)]))
        full = {}
        for k in names:
            a = np.zeros((o + g,) + moved[k].shape[1:], dtype=moved[k].dtype)
            a[:o] = moved[k]
            full[k] = a
        full["x"][o:] = gx
        full["ids"][o:] = gids
        CUDABackend.upload(self, full)
        CUDABackend._build(self, R)
        perm = self.perm.copy_to_host()         # new[k] = old[perm[k]]
        pos = np.empty(o + g, dtype=np.int64)
        pos[perm] = np.arange(o + g)
        self.n_own = o
        self._own_pos = pos[:o]
        self._send_pos = cuda.to_device(self._own_pos[self._send].astype(np.int32))
        self._ghost_pos = cuda.to_device(pos[o:].astype(np.int32))
        return {k: moved[k] for k in (carry or {})}

    def neighbour_state(self):
        if self.grid is None:
            return {"list_builds": self.list_builds}
        return {"R": np.array([self.R]), "x_built": self.x_built.copy_to_host()[self._own_pos],
                "list_builds": self.list_builds}

    def _rebuild_at(self, R, x_built):
        """Decomposition and grid at the checkpoint's build radius R and positions x_built."""
        x_now = self.to_host(["x"])["x"]
        self.upload({"x": x_built})
        back = self._build(float(np.asarray(R).ravel()[0]), carry={"x_now": x_now})
        self.upload({"x": back["x_now"]})
        self._stale_names.add("x")
        dmax, _ = self._upkeep_maxima()
        self.h_cap = self.R - 2.0 * self._max(dmax)

    # -- ghost rows ------------------------------------------------------------------------------
    def _ghost_rows(self, names):
        ns = len(self._send)
        cols = []
        for k in names:
            d = self.f[k]
            buf = cuda.device_array((ns,) + d.shape[1:], d.dtype)
            if ns:
                self._launch("gather1_r" if d.ndim == 1 else "gather2_r", ns, d,
                             self._send_pos, buf)
            cols.append(buf.copy_to_host())
        return pack_columns(cols)

    def _set_ghosts(self, names, recv):
        if self.n_ghost == 0:
            return
        for k, block in zip(names, unpack_columns(recv, [1 if self.f[k].ndim == 1
                                                         else self.f[k].shape[1]
                                                         for k in names])):
            d = self.f[k]
            src = cuda.to_device(np.ascontiguousarray(block, dtype=d.dtype))
            self._launch("scatter1_r" if d.ndim == 1 else "scatter2_r", self.n_ghost, src,
                         self._ghost_pos, d)
