"""CUDA backend (numba-cuda): one kernel per pass shape of :mod:`sphles.engine`, stamped out
per pass, over a cell grid on the device.

- The state lives on the device between steps; the host sees the per-step reduction
  (``summary``: series.csv, dt, state checks) and full fields only for snapshots and
  checkpoints (``to_host``).
- Neighbours come from a cell grid built on the device: cell key per particle (Morton rank
  of its cell), counting sort (atomic histogram, exclusive scan, scatter, then each cell's
  segment sorted by previous index so the order is deterministic), and the particles
  themselves re-sorted into that order.  No neighbour list is stored: every pair kernel walks
  the (2 CELL_SPLIT + 1)^3 cells (of width >= R / CELL_SPLIT) around the particle's cell,
  skipping those wholly beyond the search radius (visited_rank).  As on the CPU, the grid is
  kept while max H + 2 d_max < R (d_max: largest displacement since the build), so it is
  rebuilt only every few steps.
- Gather form, one thread per particle, no atomics on floating-point data.  An
  antisymmetric pass evaluates each pair from both sides, with the particle of the lower id
  as 'a' (engine: ``pair(..., Sa, Sb, ...)``), so the two particles of a pair compute it bit
  for bit identically (FMA contraction by NVVM included) and each takes its share.
- Kernels call the CPU-compiled physics functions; numba-cuda compiles them again as device
  functions.  Under the CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``) the kernels run as
  Python and call the CPU-compiled functions, so kernels unwrap the simulator's array
  proxies with :func:`raw` first.

The grid, gather, integrator and reduction kernels' argument types are declared in
:data:`KERNELS` (checked at each launch under the simulator, used to compile to PTX without a
GPU in the tests); the pass kernels' types follow from the scheme's fields
(:func:`pass_signature`).
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np
from numba import cuda, types

from .. import neighbours as nb
from ..neighbours import cell_of, visit_total, visited_rank
from ..engine import (ANTISYMMETRIC, CONVERGED, GATHER, ITERATE, ITERATED, PARTICLE,
                      SERIES_MAXS, SERIES_MINS, SERIES_SUMS, accumulate, column_names,
                      real_params, share_lines)
from ..jit import SPECIALISED_GLOBALS, define, source_variant, used_constants
from ..physics.passes import (displacement_squared, interacts, particle_timestep, row3, row9,
                              separation, summary_terms)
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


# -- kernels: counts and reductions ---------------------------------------------------------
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


def _k_first_invalid(a, bad_index, owned):
    """Smallest index of an owned particle whose value is negative or not finite (atomic
    min)."""
    i = cuda.grid(1)
    if i < a.shape[0] and owned[i] != 0:
        e = a[i]
        if not (math.isfinite(e) and e >= 0.0):
            cuda.atomic.min(bad_index, 0, i)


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
                               prm.eta, prm.dt_diffusion, prm.kid)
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


# -- the kernels of the pass shapes (engine.SHAPES), stamped out per pass ---------------------
if SIMULATOR:
    def raw_all(t):
        """raw() of every array of a tuple argument (the simulator passes tuples as they
        are: their device arrays unwrapped to the numpy arrays behind them)."""
        return tuple(getattr(a, "_ary", a) for a in t)
else:
    @cuda.jit(device=True)
    def raw_all(t):
        return t


_WALK = """
    for q in range(visit_total(g)):
        c = visited_rank(q, x, i, cell_flat, rank, box, g, cull2)
        if c < 0:
            continue
        for j in range(start[c], start[c + 1]):
            if j == i:
                continue
            dx, dy, dz, r2 = separation(x, i, j, box)
"""
_PROLOGUE = """
    x = raw(x); cell_flat = raw(cell_flat); rank = raw(rank); start = raw(start)
    ins = raw_all(ins); outs = raw_all(outs)
    i = cuda.grid(1)
    if i >= x.shape[0] or owned[i] == 0:
        return
"""
_GATHER_KERNEL = """
def {name}(x, cell_flat, rank, start, box, g, cull2, ins, outs, prm, owned):
{prologue}
    acc = init(ins, i, prm)
{walk}
            acc = pair(acc, ins, i, j, dx, dy, dz, r2, prm, KID)
    finish(acc, ins, outs, i, prm)
"""
_ITERATED_KERNEL = """
def {name}(x, cell_flat, rank, start, box, g, cull2, cap, ins, outs, prm, owned, bad):
{prologue}
    s = guess(ins, i, cap, prm)
    acc = init(ins, i, s, prm)
    status = ITERATE
    for it in range(ITERATIONS):
        acc = init(ins, i, s, prm)
{walk}
                acc = pair(acc, ins, i, j, dx, dy, dz, r2, s, prm, KID)
        s, status = step(acc, ins, i, s, cap, prm)
        if status != ITERATE:
            break
    finish(acc, s, ins, outs, i, prm)
    if status != CONVERGED:
        cuda.atomic.add(bad, 0, 1)
"""
_ANTISYMMETRIC_KERNEL = """
def {name}(x, cell_flat, rank, start, box, g, cull2, ids, support, ins, outs, prm, owned):
{prologue}
    support = raw(support)
    idi = ids[i]
    hi = support[i]
    ({accs},) = init(ins, i, side(ins, i, prm), prm)
{walk}
            if not interacts(r2, hi, support[j]):
                continue
            # operands in id order, one call site (one inlined copy of the pair); the two
            # sides are loaded per pair by index (L1 hits for i), not kept in registers
            if idi < ids[j]:
                a, b, ex, ey, ez, sg = i, j, dx, dy, dz, 1.0
            else:
                a, b, ex, ey, ez, sg = j, i, -dx, -dy, -dz, -1.0
            share = pair(ex, ey, ez, r2, side(ins, a, prm), side(ins, b, prm), prm, KID)
{add_own}
    finish(({accs},), ins, outs, i, prm)
"""
# every particle, ghost copies included (their values are refreshed before any pass reads
# them of neighbours): no load of ``owned`` per thread
_PARTICLE_KERNEL = """
def {name}(ins, outs, h, box, prm, n):
    ins = raw_all(ins); outs = raw_all(outs)
    i = cuda.grid(1)
    if i < n:
        update(ins, outs, i, h, box, prm)
"""
_PASS_KERNELS = {}


def pass_kernel(p, kid):
    """The kernel of pass ``p`` (a plain Python function, defined from its shape's template
    with the pass's functions and the kernel id as constants; cached per pass and kid):
    one thread per owned particle; the pair shapes walk the cells around it (the iterated
    one once per root-find step)."""
    key = (p.shape, p.functions, int(kid), p.mirror, p.maxima, p.iterations)
    fn = _PASS_KERNELS.get(key)
    if fn is None:
        walk = _WALK
        if p.shape == ITERATED:          # the walk inside the root-find loop
            walk = "\n".join("    " + ln if ln else ln for ln in _WALK.split("\n"))
        text = {GATHER: _GATHER_KERNEL, ITERATED: _ITERATED_KERNEL,
                ANTISYMMETRIC: _ANTISYMMETRIC_KERNEL, PARTICLE: _PARTICLE_KERNEL}[p.shape]
        text = text.replace("{prologue}", _PROLOGUE.strip("\n")).replace(
            "{walk}", walk.strip("\n"))
        if p.shape == ANTISYMMETRIC:
            text = text.replace("{accs}", column_names("a", p.columns)).replace(
                "{add_own}", share_lines(p, 12, "share", "sg", accumulate(p, "a")))
        name = f"_k_{p.shape}_{p.name}_{len(_PASS_KERNELS)}"
        ns = dict(globals(), KID=int(kid), ITERATIONS=int(p.iterations), ITERATE=ITERATE,
                  CONVERGED=CONVERGED)
        ns[SPECIALISED_GLOBALS] = ("KID",)      # the pass functions' kid: a constant
        ns.update(zip(("guess", "side", "init", "pair", "step", "finish", "update"),
                      (p.guess, p.side, p.init, p.pair, p.step, p.finish, p.update)))
        fn = define(text.replace("{name}", name), name, ns, __file__)
        _PASS_KERNELS[key] = fn
    return fn


def pass_signature(p, fields, params, real):
    """Numba types of the arguments of pass ``p``'s kernel (:func:`pass_kernel`): ``fields``
    maps a field name to its :class:`sphles.engine.Field` (``velocity`` and ``mass`` bound
    to v and m)."""
    kt = kind_types(real)
    rec = numba.typeof(real_params(params, np.dtype(real).type))

    def field_type(name):
        fd = fields[{"velocity": "v", "mass": "m"}.get(name, name)]
        if fd.kind == "int":
            return kt["l1"]
        return kt["r1"] if fd.components == 1 else kt["r2"]
    ins = types.Tuple([field_type(k) for k in p.reads])
    outs = types.Tuple([field_type(k) for k in p.writes])
    walk = (kt["r2"], kt["i1"], kt["i1"], kt["i1"], kt["box"], kt["grid"], kt["f"])
    return {GATHER: walk + (ins, outs, rec, kt["i1"]),
            ITERATED: walk + (kt["f"], ins, outs, rec, kt["i1"], kt["l1"]),
            ANTISYMMETRIC: walk + (kt["l1"], kt["r1"], ins, outs, rec, kt["i1"]),
            PARTICLE: (ins, outs, kt["f"], kt["box"], rec, kt["n"])}[p.shape]


# -- declared argument types ------------------------------------------------------------------
def kind_types(real):
    """Numba types of the argument kinds of :data:`KERNELS` (but the record, ``prm``: the
    run's) for particle data of type ``real`` (float64 or float32)."""
    r = numba.from_dtype(np.dtype(real))
    return {
        "r1": types.Array(r, 1, "C"), "r2": types.Array(r, 2, "C"),
        "d2": types.Array(types.float64, 2, "C"),
        "i1": types.Array(types.int32, 1, "C"), "l1": types.Array(types.int64, 1, "C"),
        "box": types.UniTuple(r, 3), "grid": types.UniTuple(types.int64, 4),
        "f": r, "n": types.int64,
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
    "upkeep_partials": (_k_upkeep_partials, ("r2", "r2", "r1", "box", "d2")),
    "count_pairs": (_k_count_pairs, ("r2", "r1", "i1", "i1", "i1", "box", "grid", "f", "l1",
                                     "i1")),
    "first_invalid": (_k_first_invalid, ("r1", "l1", "i1")),
    "summary": (_k_summary, ("r1", "r2", "r2", "r2", "r1", "r1", "r1", "r1", "r2", "r1", "r1",
                             "r1", "prm", "d2", "d2", "d2", "i1")),
}


def signature(kinds, real, prm):
    """Numba types of the argument kinds; ``prm`` the type of the run's parameter record."""
    t = kind_types(real)
    t["prm"] = prm
    return tuple(t[k] for k in kinds)


def kernel_source(fn, real, switches=()):
    """The kernel function for particle data of type ``real``: as written for float64; for
    float32 recompiled with float32 constants and the physics functions' float32 variants,
    so that a float32 build computes in float32; with ``switches`` ((name, value) pairs)
    the record's switches ``prm.<name>`` are compile-time constants of the kernel and of
    the physics functions they reach (jit.source_variant), for a kernel that reads the
    record; a pass kernel's kernel id reaches its pass functions as a constant too."""
    t = numba.from_dtype(np.dtype(real))
    switches = used_constants(fn, switches)
    if t == types.float64 and not switches and SPECIALISED_GLOBALS not in fn.__globals__:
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

    def __init__(self, params, box, n, dtype, skin, scheme, passes=None, threads=0):
        super().__init__(params, box, n, dtype, skin, scheme, passes)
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
        self.f = {}
        fields = self.scheme.allocated_fields(self.params)
        for fd in fields:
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
        """The compiled kernel of :data:`KERNELS` and its declared signature; compiled once
        per process for each precision, on first use."""
        key = (name, np.dtype(self.dtype).str, type(self.params).__name__)
        k = _COMPILED.get(key)
        if k is None:
            fn, kinds = KERNELS[name]
            fn = kernel_source(fn, self.dtype)
            sig = signature(kinds, self.dtype, numba.typeof(self.kernel_params))
            if SIMULATOR:
                kernel = cuda.jit(fn)
            else:
                # on-disk cache for the module-level kernels (each process of a device check
                # would otherwise compile them again)
                try:
                    kernel = cuda.jit(sig, cache=True)(fn)
                except Exception:           # a cache that cannot be written: compile anew
                    kernel = cuda.jit(sig)(fn)
            k = (kernel, sig)
            _COMPILED[key] = k
        return k

    def _pass_kernel(self, p):
        """The compiled kernel of pass ``p``: its shape's kernel (:func:`pass_kernel`) for
        the run's precision, with the scheme's switches that it reads as compile-time
        constants; compiled on first use (for the argument types it is launched with)."""
        sw = self.scheme.switch_values(self.params)
        key = ("pass", p.shape, p.functions, p.mirror, p.maxima, p.iterations,
               np.dtype(self.dtype).str, type(self.params).__name__, int(self.params.kid), sw)
        kernel = _COMPILED.get(key)
        if kernel is None:
            kernel = cuda.jit(kernel_source(pass_kernel(p, self.params.kid), self.dtype, sw))
            _COMPILED[key] = kernel
        return kernel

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
        box_min = nb.periodic_length(self.box_array, self.dimension)
        if 2.0 * R >= box_min:
            raise NeighbourRadiusError(R, box_min)
        t0 = time.perf_counter()
        ncell, reach = nb.cell_layout(self.box_array, R, split=CELL_SPLIT,
                                      dimension=self.dimension)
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

    def _widen_search(self):
        """The grid rebuilt 25 % beyond its radius and the largest H (an iterated pass's
        solution lay beyond its reach)."""
        _, hmax = self._upkeep_maxima()
        self._build(max(self.R, self._max(hmax)) * 1.25)

    def _run(self, p, ins, outs, h, params):
        prm = self.kernel_params if params is None else real_params(params, self._real)
        launch = self._pass_kernel(p)[max(1, (self.n + TPB - 1) // TPB), TPB]
        if p.shape == PARTICLE:
            launch(ins, outs, h, self.box, prm, self.n)
            return 0
        if p.shape == GATHER:
            launch(self.f["x"], *self._walk(), ins, outs, prm, self.owned)
        elif p.shape == ANTISYMMETRIC:
            launch(self.f["x"], *self._walk(), self.f["ids"], self.f[p.support], ins, outs,
                   prm, self.owned)
        else:
            self._flag.copy_to_device(np.zeros(1, np.int64))
            launch(self.f["x"], *self._walk(), self._real(self.h_cap), ins, outs, prm,
                   self.owned, self._flag)
            return int(self._flag.copy_to_host()[0])
        return 0

    def _synchronise(self):
        cuda.synchronize()

    def _local_first_invalid(self, name):
        self._flag.copy_to_device(np.array([self.n], np.int64))
        self._launch("first_invalid", self.n, self.f[name], self._flag, self.owned)
        i = int(self._flag.copy_to_host()[0])
        if i >= self.n:
            return None
        ids = self.f["ids"][i:i + 1].copy_to_host()
        e = self.f[name][i:i + 1].copy_to_host()
        return int(ids[0]), float(e[0])

    def _summary_chunks(self):
        f = self.f
        self._launch("summary", self.n, f["m"], f["x"], f["v"], f["acc"], f["H"], f["rho"],
                     f["vol"], f["kappa"], f["J"], f["eta_sfs"], f["vsig"], f["closure"],
                     self.kernel_params,
                     self._sums, self._mins, self._maxs, self.owned, blocks=REDUCE_BLOCKS)
        return (self._sums.copy_to_host(), self._mins.copy_to_host(),
                self._maxs.copy_to_host())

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
