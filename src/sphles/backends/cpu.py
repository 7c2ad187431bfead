"""Numba CPU backend: one parallel loop (prange over blocks of particles) per pass shape of
:mod:`sphles.engine`, stamped out per pass, over a Verlet neighbour list.

- gather and iterated passes: each particle loops over its own neighbours and writes only
  its own outputs;
- antisymmetric passes: each pair is evaluated once, by the particle of the lower id (its
  operands in id order, as on every backend), its own share kept and its partner's added
  into a per-chunk buffer (``antisymmetric_loop``), the chunks summed in chunk order;
- particle passes: the update per particle.

No atomics; results do not depend on the thread count.
"""
from __future__ import annotations

import hashlib
import inspect
import time

import numba
import numpy as np
from numba import prange

from .. import neighbours as nb
from ..engine import (ANTISYMMETRIC, CONVERGED, GATHER, ITERATE, ITERATED, PARTICLE, SERIES_MAXS,
                      SERIES_MINS, SERIES_SUMS, accumulate, column_names, share_lines)
from ..jit import CACHE, FASTMATH, define, loop, physics, real_variant
from ..physics.passes import (displacement_squared, interacts, particle_timestep, row3, row9,
                              separation, summary_terms)
from .base import Backend, NeighbourRadiusError


#: Particles per call of a loop's body: a prange iteration hands a block of particles to the
#: compiled per-particle code (one call per block, not per particle: a call passes every
#: array of the pass by value).
BLOCK = 64
#: Fixed number of particle chunks of the antisymmetric passes.  Each chunk accumulates into
#: its own buffer and the buffers are summed in chunk order, so the results are bit for bit
#: the same for any thread count (and any threading layer's scheduling).
CHUNKS = 8


@physics
def chunk_total(buf, i, q):
    """sum_c buf[c, i, q] in chunk order (the same for any thread count)."""
    s = 0.0
    for c in range(buf.shape[0]):
        s += buf[c, i, q]
    return s


@physics
def chunk_maximum(buf, i, q):
    """max_c buf[c, i, q]."""
    s = -np.inf
    for c in range(buf.shape[0]):
        s = max(s, buf[c, i, q])
    return s


#: Fixed number of chunks of the summary reduction (deterministic for any thread count).
SUMMARY_CHUNKS = 16


@loop
def summary_loop(m, x, v, a, H, rho, vol, kappa, J, eta_sfs, vsig, closure, prm, sums, mins,
                 maxs):
    """Per-chunk sums, minima and maxima of physics.passes.summary_terms (chunk c in row c)."""
    n = m.shape[0]
    T = sums.shape[0]
    for c in prange(T):
        for q in range(sums.shape[1]):
            sums[c, q] = 0.0
        for q in range(mins.shape[1]):
            mins[c, q] = np.inf
        for q in range(maxs.shape[1]):
            maxs[c, q] = -np.inf
        for i in range(c * n // T, (c + 1) * n // T):
            dt = particle_timestep(vol[i], vsig[i], rho[i], eta_sfs[i], H[i], prm.courant,
                                   prm.eta, prm.dt_diffusion, prm.kid)
            s, lo, hi = summary_terms(m[i], row3(x, i), row3(v, i), row3(a, i), H[i], rho[i],
                                      vol[i], kappa[i], row9(J, i), eta_sfs[i], dt,
                                      closure[i], prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
            for q in range(len(s)):
                sums[c, q] += s[q]
            for q in range(len(lo)):
                mins[c, q] = min(mins[c, q], lo[q])
            for q in range(len(hi)):
                maxs[c, q] = max(maxs[c, q], hi[q])


# -- the loops of the pass shapes (engine.SHAPES), stamped out per pass -----------------------
_GENERATED = {}


def _tag(fn):
    """module_name of a compiled function (a dispatcher): part of a generated loop's name."""
    f = fn.py_func
    return f"{f.__module__.replace('.', '_')}__{f.__name__}"


def _generated_loop(name, template, namespace, body=None):
    """njit(parallel) of the loop ``template`` (source with ``{name}``), its names resolved
    in ``namespace``: compiled under this file's name and a name that says what it calls, so
    that numba's on-disk cache (which indexes a function by file and name) keeps it across
    processes, as it keeps the other loops.  Only when every compiled function of
    ``namespace`` is sphles' own (whose source the cache directory's hash covers,
    jit._source_hash): a plugin's function could change under a kept loop.

    ``body``: {name: source} of the functions the loop calls per block of particles (by that
    name), compiled without ``parallel``: the pass's functions are inlined there, never
    into the parfor (numba's parfor analysis fails on some tuple code of inlined functions,
    and silently drops an inlined function's stores through a tuple of arrays), and a
    block's work has nothing to parallelise."""
    if name not in _GENERATED:
        # the cache's file names hold the function's name: a digest of it, for length
        short = f"{name.split('__', 1)[0]}_{hashlib.sha1(name.encode()).hexdigest()[:16]}"
        ns = {"__name__": __name__, "np": np, "prange": prange, "BLOCK": BLOCK,
              "separation": separation,
              "interacts": interacts, "chunk_total": chunk_total,
              "chunk_maximum": chunk_maximum, **namespace}
        cache = CACHE and all(f.py_func.__module__.startswith("sphles.")
                              for f in namespace.values() if hasattr(f, "py_func"))
        for key, text in (body or {}).items():
            ns[key] = numba.njit(fastmath=FASTMATH, error_model="numpy", cache=cache)(
                define(text.format(name=f"{short}_{key}"), f"{short}_{key}", ns, __file__))
        fn = define(template.format(name=short), short, ns, __file__)
        _GENERATED[name] = numba.njit(parallel=True, fastmath=FASTMATH, error_model="numpy",
                                      cache=cache)(fn)
    return _GENERATED[name]


def _parameters(fn):
    """The parameter names of a compiled function."""
    return inspect.signature(fn.py_func).parameters


def _loop_name(shape, functions, kid=None):
    tail = "" if kid is None else f"__kid{int(kid)}"
    return f"{shape}_pass__" + "__".join(_tag(f) for f in functions) + tail


_GATHER_BODY = """
def {name}(x, box, start, end, nbr, ins, outs, prm, lo, hi):
    for p in range(lo, hi):
        i = np.int64(p)         # signed: the pair functions mix i and j
        acc = init(ins, i, prm)
        for k in range(start[i], end[i]):
            j = np.int64(nbr[k])
            dx, dy, dz, r2 = separation(x, i, j, box)
            acc = pair(acc, ins, i, j, dx, dy, dz, r2, prm, KID)
        finish(acc, ins, outs, i, prm)
"""
_GATHER_LOOP = """
def {name}(x, box, start, end, nbr, ins, outs, prm):
    n = start.shape[0]
    for b in prange((n + BLOCK - 1) // BLOCK):
        body(x, box, start, end, nbr, ins, outs, prm, b * BLOCK, min(n, (b + 1) * BLOCK))
"""


def gather_loop(init, pair, finish, kid):
    """The compiled loop of a GATHER pass (one per pass and kernel): for every owned
    particle i, ``acc = init``, ``pair`` over i's list, ``finish`` stores i's outputs.
    The kernel id reaches ``pair`` as a compile-time constant: with a run-time id the
    kernel's branches keep LLVM from vectorising the neighbour loop (measured 3-4x slower
    for a gather of kernel-gradient moments)."""
    return _generated_loop(_loop_name(GATHER, (init, pair, finish), kid), _GATHER_LOOP,
                           {"init": init, "pair": pair, "finish": finish, "KID": int(kid)},
                           {"body": _GATHER_BODY})


_ITERATED_BODY = """
def {name}(x, box, start, end, nbr, cap, ins, outs, prm, bad, lo, hi):
    for p in range(lo, hi):
        i = np.int64(p)
        s = guess(ins, i, cap[i], prm)
        status = ITERATE
        for it in range(ITERATIONS):
            acc = init(ins, i, s, prm)
            for k in range(start[i], end[i]):
                j = nbr[k]
                dx, dy, dz, r2 = separation(x, i, j, box)
                acc = pair(acc, ins, i, j, dx, dy, dz, r2, s, prm, KID)
            s, status = step(acc, ins, i, s, cap[i], prm)
            if status != ITERATE:
                break
        finish(acc, s, ins, outs, i, prm)
        if status != CONVERGED:
            bad[i] = 1
"""
_ITERATED_LOOP = """
def {name}(x, box, start, end, nbr, cap, ins, outs, prm):
    n = start.shape[0]
    bad = np.zeros(n, dtype=np.int64)
    for b in prange((n + BLOCK - 1) // BLOCK):
        body(x, box, start, end, nbr, cap, ins, outs, prm, bad, b * BLOCK,
             min(n, (b + 1) * BLOCK))
    return bad.sum()
"""


def iterated_loop(guess, init, pair, step, finish, kid, iterations):
    """The compiled loop of an ITERATED pass (the H solve): returns the number of particles
    whose root find did not converge (within the list's reach ``cap``)."""
    name = _loop_name(ITERATED, (guess, init, pair, step, finish), kid) + f"__it{iterations}"
    return _generated_loop(name, _ITERATED_LOOP,
                           {"guess": guess, "init": init, "pair": pair, "step": step,
                            "finish": finish, "KID": int(kid), "ITERATIONS": int(iterations),
                            "ITERATE": ITERATE, "CONVERGED": CONVERGED},
                           {"body": _ITERATED_BODY})


_ANTISYMMETRIC_BODY = """
def {name}(x, box, start, end, nbr, ids, support, ins, outs, prm, sbuf, mbuf, c):
    n = start.shape[0]
    T = sbuf.shape[0]
    for i in range(sbuf.shape[1]):
{clear}
    for i in range(c * n // T, (c + 1) * n // T):
        Si = side(ins, i, prm)
        idi = ids[i]
        ({accs},) = init(ins, i, Si, prm)
        for k in range(start[i], end[i]):
            j = np.int64(nbr[k])
            ghost = j >= n
            if ids[j] <= idi and not ghost:
                continue        # the particle of the lower id evaluates the pair
            dx, dy, dz, r2 = separation(x, i, j, box)
            if not interacts(r2, support[i], support[j]):
                continue
            Sj = side(ins, j, prm)
            # operands in id order: i's, but for a ghost of lower id (its order, i's side
            # negated where the share is antisymmetric); one call site (the pair inlined)
            swap = ids[j] < idi
            sg = -1.0 if swap else 1.0
            own = pair(sg * dx, sg * dy, sg * dz, r2, Sj if swap else Si,
                       Si if swap else Sj, prm, KID)
{add_own}
            if ghost:
                continue
{scatter}
{merge}
"""
_ANTISYMMETRIC_LOOP = """
def {name}(x, box, start, end, nbr, ids, support, ins, outs, prm, sbuf, mbuf):
    n = start.shape[0]
    for c in prange(sbuf.shape[0]):
        body(x, box, start, end, nbr, ids, support, ins, outs, prm, sbuf, mbuf, c)
    for b in prange((n + BLOCK - 1) // BLOCK):
        total(sbuf, mbuf, ins, outs, prm, b * BLOCK, min(n, (b + 1) * BLOCK))
"""
_ANTISYMMETRIC_TOTAL = """
def {name}(sbuf, mbuf, ins, outs, prm, lo, hi):
    for p in range(lo, hi):
        i = np.int64(p)
        finish(({totals},), ins, outs, i, prm)
"""


def antisymmetric_loop(p, side, init, pair, finish, kid):
    """The compiled loop of the ANTISYMMETRIC pass ``p`` (engine): each pair evaluated
    once, by the particle of the lower id (so with the operands in id order, as on every
    backend), i's share added to its own scalars and j's (``p.mirror``: minus or plus
    i's) to chunk c's buffer rows: sbuf
    (CHUNKS, N, >= sums) for the sums, mbuf (CHUNKS, N, >= maxima) for the maxima; then
    the chunks' rows reduced in chunk order and ``finish``ed.  Half the pair evaluations of
    a gather.  Particles beyond the list's rows (index >= N = len(start)) are ghost copies
    of another rank's particles: a pair with a ghost is evaluated here whatever the ids (in
    id order, so bit for bit as its owner evaluates it) and only i's share kept."""
    sums = p.columns - p.maxima

    def col(q):         # (buffer, column) of share column q
        return ("sbuf", q) if q < sums else ("mbuf", q - sums)

    def scatter_to_j(q, v):
        b, k = col(q)
        if b == "mbuf":
            return f"    mbuf[c, j, {k}] = max(mbuf[c, j, {k}], {v})"
        return f"    sbuf[c, j, {k}] {'-=' if p.mirror[q] == '-' else '+='} {v}"
    clear = "\n".join(f"        {b}[c, i, {k}] = {'0.0' if b == 'sbuf' else '-np.inf'}"
                      for b, k in map(col, range(p.columns)))
    scatter = "\n".join("        " + scatter_to_j(q, f"v{q}") for q in range(p.columns))
    merge = "\n".join(
        f"        {b}[c, i, {k}] += a{q}" if b == "sbuf" else
        f"        {b}[c, i, {k}] = max({b}[c, i, {k}], a{q})"
        for q, (b, k) in enumerate(map(col, range(p.columns))))
    totals = ", ".join(f"chunk_total(sbuf, i, {k})" if b == "sbuf" else
                       f"chunk_maximum(mbuf, i, {k})" for b, k in map(col, range(p.columns)))
    body = _ANTISYMMETRIC_BODY.replace("{accs}", column_names("a", p.columns)).replace(
        "{add_own}", share_lines(p, 12, "own", "sg", accumulate(p, "a"))).replace(
        "{scatter}", scatter).replace("{merge}", merge).replace("{clear}", clear)
    name = (_loop_name(ANTISYMMETRIC, (side, init, pair, finish), kid)
            + f"__{p.mirror.replace('-', 'a').replace('+', 's')}m{p.maxima}")
    return _generated_loop(name, _ANTISYMMETRIC_LOOP, {"side": side, "init": init, "pair": pair,
                                            "finish": finish, "KID": int(kid)},
                           {"body": body,
                            "total": _ANTISYMMETRIC_TOTAL.replace("{totals}", totals)})


_PARTICLE_BODY = """
def {name}(ins, outs, h, box, prm, lo, hi):
    for p in range(lo, hi):
        update(ins, outs, np.int64(p), h, box, prm)
"""
_PARTICLE_LOOP = """
def {name}(n, ins, outs, h, box, prm):
    for b in prange((n + BLOCK - 1) // BLOCK):
        body(ins, outs, h, box, prm, b * BLOCK, min(n, (b + 1) * BLOCK))
"""


def particle_loop(update):
    """The compiled loop of a PARTICLE pass: ``update(ins, outs, i, h, box, prm)``."""
    return _generated_loop(f"particle_pass__{_tag(update)}", _PARTICLE_LOOP,
                           {"update": update}, {"body": _PARTICLE_BODY})


@loop
def max_displacement(x, x_built, box):
    """Largest minimum-image distance |x_i - x_built,i| since the list was built."""
    n = x.shape[0]
    d = np.zeros(n, dtype=np.float64)
    for i in prange(n):
        d[i] = displacement_squared(x, x_built, i, box)
    return np.sqrt(d.max()) if n else 0.0


@loop
def count_interacting(x, box, start, end, nbr, H):
    """Number of list entries with r_ij < max(H_i, H_j) (ordered pairs), for benchmarks."""
    n = start.shape[0]
    cnt = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        c = 0
        for k in range(start[i], end[i]):
            j = nbr[k]
            _, _, _, r2 = separation(x, i, j, box)
            if interacts(r2, H[i], H[j]):
                c += 1
        cnt[i] = c
    return cnt.sum()


# -- the backend ---------------------------------------------------------------------------------
class CPUBackend(Backend):
    """Fields are numpy arrays in particle (cell) order; a Verlet list with skin.

    The first ``n_own`` entries of every array are this process's particles; a distributed
    run (:mod:`sphles.backends.distributed`) appends ghost copies of other ranks' particles
    behind them, which the loops read as neighbours but never update.
    """

    name = "cpu"

    def __init__(self, params, box, n, dtype, skin, scheme, passes=None, threads=0):
        super().__init__(params, box, n, dtype, skin, scheme, passes)
        numba.set_num_threads(min(threads or numba.config.NUMBA_NUM_THREADS,
                                  numba.config.NUMBA_NUM_THREADS))
        self.f = {f.name: np.full(f.shape(n), f.initial or 0,
                                  np.int64 if f.kind == "int" else dtype) for f in self.scheme.fields}
        self.n_own = self.n
        antisymmetric = [p for p in self.passes.values() if p.shape == ANTISYMMETRIC]
        self._buffer_columns = (max((p.columns - p.maxima for p in antisymmetric), default=0),
                                max((p.maxima for p in antisymmetric), default=0))
        self._allocate_buffers(n)
        self.neighbours = None
        self.list_builds = 0
        self._max_row = 0
        self._R = self._x_built = self._cap = None
        self._loops = {}

    def _allocate_buffers(self, n):
        """The antisymmetric passes' chunk buffers for n owned particles (sums, maxima)."""
        s, m = self._buffer_columns
        self._sbuf = np.zeros((CHUNKS, n, s), self.dtype)
        self._mbuf = np.zeros((CHUNKS, n, m), self.dtype)

    # -- data ----------------------------------------------------------------------------------
    def upload(self, arrays):
        for k, a in arrays.items():
            self.f[k][:self.n_own] = a

    def to_host(self, names):
        return {k: self.own(k) for k in names}

    def own(self, name):
        """The owned part of a field (a view)."""
        return self.f[name][:self.n_own]

    def array_bytes(self):
        arrays = list(self.f.values()) + [self._sbuf, self._mbuf, self._R, self._x_built,
                                          self._cap]
        nl = self.neighbours
        if nl is not None:
            arrays += [nl.start, nl.end, nl.nbr]
        return int(sum(a.nbytes for a in arrays if a is not None))

    # -- neighbours ------------------------------------------------------------------------------
    def neighbour_state(self):
        return {"R": self._R, "x_built": self._x_built, "list_builds": self.list_builds}

    def _rebuild_at(self, R, x_built):
        """The list of radii R built at the positions x_built (Backend.restore_neighbours)."""
        x_now = self.f["x"].copy()
        self.f["x"][...] = x_built
        self._build(np.array(R, dtype=self.dtype))
        self.f["x"][...] = x_now

    def _sort(self, hmax):
        """Re-sort particles into cell order (Morton curve of the cell grid), by id within a
        cell: the order is a function of the positions alone, as on every rank count."""
        x = self.f["x"]
        order = nb.morton_order(x, self.f["ids"], self.box_array, hmax, self.dimension)[0]
        for k in self.scheme.sorted_fields:
            self.f[k] = np.ascontiguousarray(self.f[k][order])

    def _build(self, R):
        hmax = float(R.max(initial=0.0))
        box_min = nb.periodic_length(self.box_array, self.dimension)
        if 2.0 * hmax >= box_min:
            raise NeighbourRadiusError(hmax, box_min)
        t0 = time.perf_counter()
        self._build_list(R, R, hmax)
        self.add_time("neighbours", time.perf_counter() - t0)

    def _build_list(self, R_own, R_all, hmax):
        """The list of the owned particles over all particles held (search radii R_all, the
        owned ones R_own first), on the grid of search radius hmax, and its build state."""
        cap = int(1.15 * self._max_row) + 8 if self._max_row else 0
        self.neighbours = nb.neighbour_list(self.f["x"], R_all, self.box_array, cap,
                                            ids=self.f["ids"], rows=self.n_own, hmax=hmax,
                                            dimension=self.dimension)
        nl = self.neighbours
        self._max_row = int(np.max(nl.end - nl.start, initial=0))
        self._R = R_own
        self._x_built = self.own("x").copy()
        self._cap = R_own.copy()
        self.list_builds += 1

    def update_neighbours(self, force=False):
        """Keep the list while it provably holds every pair that can interact, else re-sort
        and rebuild it.  A pair with r < max(H_i, H_j) now was within max(R_i, R_j) at the
        build if H_i + 2 d_max <= R_i for all i (d_max: the largest displacement since the
        build); the H solve is capped at R_i - 2 d_max."""
        H = self.own("H")
        if not force and self.neighbours is not None:
            dmax = self._max(float(max_displacement(self.own("x"), self._x_built, self.box)))
            cap = self._R - 2.0 * dmax
            if self._all(np.all(H * self.scheme.h_margin < cap)):
                self._cap = cap.astype(H.dtype)
                return
        skin = 1.0 + self.skin
        self._sort(float(H.max(initial=0.0)) * skin)
        self._build(self.own("H") * skin)     # H of the sorted order

    def _widen_search(self):
        """The list rebuilt 25 % beyond every particle's radius and H (an iterated pass's
        solution lay beyond the list's reach)."""
        H = self.own("H")
        self._build((np.maximum(self._R, H) * 1.25).astype(H.dtype))

    # -- passes ------------------------------------------------------------------------------------
    def _loop(self, p):
        """The compiled loop of pass ``p``: its shape's loop over the variants of its
        functions with the scheme's switches that they read as compile-time constants."""
        lp = self._loops.get(p.name)
        if lp is None:
            sw = self.scheme.switch_values(self.params)
            kid = self.params.kid
            # the kernel id, a constant of the loop, is one of the functions' too; a
            # particle pass's update is merged into the loop (a call per particle would
            # pass every array of the pass)
            inline = "always" if p.shape == PARTICLE else None
            fns = tuple(real_variant(f, numba.float64,
                                     sw + ((("kid", int(kid)),) if "kid" in _parameters(f)
                                           else ()), inline) for f in p.functions)
            if p.shape == GATHER:
                lp = gather_loop(*fns, kid)
            elif p.shape == ITERATED:
                lp = iterated_loop(*fns, kid, p.iterations)
            elif p.shape == ANTISYMMETRIC:
                lp = antisymmetric_loop(p, *fns, kid)
            else:
                lp = particle_loop(*fns)
            self._loops[p.name] = lp
        return lp

    def _run(self, p, ins, outs, h, params):
        """One run of pass ``p`` over the owned particles; an iterated pass's failures."""
        lp, f, prm = self._loop(p), self.f, self.params if params is None else params
        if not p.pair_pass:
            lp(self.n_own, ins, outs, h, self.box, prm)
            return 0
        nl = self.neighbours
        self.pair_count = nl.entries
        if p.shape == GATHER:
            lp(f["x"], self.box, nl.start, nl.end, nl.nbr, ins, outs, prm)
        elif p.shape == ITERATED:
            return int(lp(f["x"], self.box, nl.start, nl.end, nl.nbr, self._cap, ins, outs,
                          prm))
        else:
            lp(f["x"], self.box, nl.start, nl.end, nl.nbr, f["ids"], f[p.support], ins, outs,
               prm, self._sbuf, self._mbuf)
        return 0

    # -- integrator (owned particles only) ------------------------------------------------------
    def scale(self, name, factor):
        """field *= factor (owned particles; the relaxation's damping of the velocities)."""
        self.own(name)[...] *= factor
        self._stale(None, names=(name,))

    # -- reductions ------------------------------------------------------------------------------
    def _local_first_invalid(self, name):
        e = self.own(name)
        bad = ~np.isfinite(e) | (e < 0)
        if bad.any():
            i = int(np.argmax(bad))
            return int(self.f["ids"][i]), float(e[i])
        return None

    def _summary_chunks(self):
        o = self.own
        sums = np.zeros((SUMMARY_CHUNKS, len(SERIES_SUMS)))
        mins = np.zeros((SUMMARY_CHUNKS, len(SERIES_MINS)))
        maxs = np.zeros((SUMMARY_CHUNKS, len(SERIES_MAXS)))
        summary_loop(o("m"), o("x"), o("v"), o("acc"), o("H"), o("rho"), o("vol"), o("kappa"),
                     o("J"), o("eta_sfs"), o("vsig"), o("closure"), self.params, sums, mins,
                     maxs)
        return sums, mins, maxs

    def candidate_pairs(self):
        """Ordered pairs the pair loops look at: the list's entries."""
        return int(self.neighbours.entries)

    def interacting_pairs(self):
        nl = self.neighbours
        return int(count_interacting(self.f["x"], self.box, nl.start, nl.end, nl.nbr,
                                     self.f["H"]))
