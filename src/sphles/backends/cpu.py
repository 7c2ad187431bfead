"""Numba CPU backend: parallel loops (prange over particles) over the passes of
:mod:`sphles.physics.passes`, with a Verlet neighbour list.

Per-particle passes gather: each particle loops over its own neighbours and writes only its
own outputs.  The force pass evaluates each pair once, for the lower index, and scatters
+F / -F into per-chunk buffers (see ``force_loop``).  No atomics; results do not depend on the
thread count.  Every pair flux is evaluated with its operands ordered by particle id (as on
every backend), so the pair's exchange is one computation and antisymmetric bit for bit.
"""
from __future__ import annotations

import hashlib
import time

import numba
import numpy as np
from numba import prange

from .. import neighbours as nb
from ..jit import CACHE, FASTMATH, loop, physics, real_variant
from ..kernels import kernel_w_dw
from ..physics.geometry import face_area
from ..physics.passes import (conservative_kick, displacement_squared, drift, filter_width,
                              interacts, kick, particle_timestep, row3, row6, row9, separation,
                              store_row1_row3, summary_terms)
from ..schemes.wcmfm.passes import (H_CONVERGED, H_ITERATE, density_finish, density_init,
                                    density_pair, eulerian_correct, eulerian_predict,
                                    face_state, force_finish, force_pair, gradient_fields,
                                    gradient_finish, gradient_init, gradient_pair,
                                    particle_volume, store_forces, store_gradients)
from ..physics.eos import sound_speed
from ..physics.mitigation import (SHIFT_CLOSURE, SHIFT_NONE, ale_drift_velocity,
                                  closure_gradient, mitigation_pair, mitigation_state,
                                  shift_init, shift_pair, shift_reference_weight_inv,
                                  shift_velocity)
from ..schemes import SERIES_MAXS, SERIES_MINS, SERIES_SUMS, with_step
from .base import Backend, NeighbourRadiusError



# -- loops -------------------------------------------------------------------------------------
@loop
def density_loop(x, box, start, end, nbr, H, Hcap, ngb_factor, n_out, prm):
    """H solve of every particle with a list row in place (pass 'density'); returns the number
    of particles whose solution lies beyond their search radius or that did not converge."""
    n = start.shape[0]
    bad = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        h = min(H[i], Hcap[i])
        lo = 0.0
        hi = -1.0
        acc = (0.0, 0.0)
        status = H_ITERATE
        for it in range(prm.h_max_iter):
            acc = density_init(prm.kid, h)
            hinv = 1.0 / h
            for k in range(start[i], end[i]):
                _, _, _, r2 = separation(x, i, nbr[k], box)
                acc = density_pair(acc, prm.kid, r2, h, hinv)
            h, lo, hi, status = density_finish(acc, h, lo, hi, Hcap[i], prm.n_ngb,
                                               prm.h_tol, ngb_factor[i])
            if status != H_ITERATE:
                break
        H[i] = h
        n_out[i] = acc[0]
        if status != H_CONVERGED:
            bad[i] = 1
    return bad.sum()


@loop
def volume_loop(m, n, H, rho, vol, h_inv):
    for i in prange(m.shape[0]):
        rho[i], vol[i], h_inv[i] = particle_volume(m[i], n[i], H[i])


@loop
def gradient_loop(x, box, start, end, nbr, H, rho, v, prm, B, kappa, grho, gp, J, fce,
                  ngb_factor):
    """Pass 'gradients': B_i, kappa_i and the limited gradients of rho, p and v."""
    for i in prange(start.shape[0]):
        hi = H[i]
        hinv = 1.0 / hi
        fi = gradient_fields(rho, v, i)
        acc = gradient_init()
        for k in range(start[i], end[i]):
            j = nbr[k]
            dx, dy, dz, r2 = separation(x, i, j, box)
            acc = gradient_pair(acc, prm.kid, dx, dy, dz, r2, hi, hinv, H[j], fi,
                                (rho[j], v[j, 0], v[j, 1], v[j, 2]))
        out = gradient_finish(acc, hi, rho[i], prm.alpha_factor, prm.s_v, prm.s_p,
                              prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
        store_gradients(i, out, B, kappa, grho, gp, J, fce, ngb_factor)


_EDDY_VISCOSITY_LOOP = """
def {name}(J, rho, H, prm, out):
    for i in prange(J.shape[0]):
        out[i] = model(row9(J, i), rho[i], filter_width(H[i], prm.filter_width),
                       prm.sfs_constant)
"""


def eddy_viscosity_loop(model):
    """Pass 'eddy_viscosity': eta_SFS_i = model(J_i, rho_i, Delta_i, C), the loop built for
    ``model`` (a global of its build, not an argument: numba's on-disk cache cannot keep a
    loop that takes a function as an argument, so every process compiled it again)."""
    return _generated_loop(f"eddy_viscosity_loop__{_tag(model)}", _EDDY_VISCOSITY_LOOP,
                           {"model": model, "row9": row9, "filter_width": filter_width})


#: Fixed number of particle chunks of the force pass.  Each chunk accumulates into its own
#: buffer and the buffers are summed in chunk order, so forces are bit-for-bit the same for
#: any thread count (and any threading layer's scheduling).
FORCE_CHUNKS = 8
#: Columns of the force pass's chunk buffers: F (3), dm/dt, sum_j A_ij (3), sum_j |A_ij|.
FORCE_COLUMNS = 8


@physics
def clear_chunk(buf, c, columns):
    """Zero the first ``columns`` columns of chunk c of a (chunks, N, columns) buffer."""
    for i in range(buf.shape[1]):
        for q in range(columns):
            buf[c, i, q] = 0.0


@physics
def chunk_total(buf, i, q):
    """sum_c buf[c, i, q] in chunk order (the same for any thread count)."""
    s = 0.0
    for c in range(buf.shape[0]):
        s += buf[c, i, q]
    return s


@loop
def force_loop(x, box, start, end, nbr, ids, H, h_inv, vol, rho, v, B, grho, gp, J, eta_sfs, m,
               fce, prm, fbuf, vbuf, force, vsig, mdot, acc, closure, face_sum):
    """Pass 'forces': F_i, dm_i/dt, v_sig,i and dv_i/dt = F_i / m_i.

    Each pair is evaluated once, by the particle of the lower id (so with the operands in id
    order, as on every backend), and its flux added to it and subtracted from the other
    (half the work of a gather).  fbuf (FORCE_CHUNKS, N, 8) and vbuf (FORCE_CHUNKS, N) are
    scratch buffers.  Particles beyond the list's rows (index >= N = len(start)) are ghost
    copies of another rank's particles: a pair with a ghost is evaluated here whatever the
    ids (in id order, so bit for bit as its owner evaluates it) and only i's side kept.
    """
    n = start.shape[0]
    T = fbuf.shape[0]
    for c in prange(T):
        clear_chunk(fbuf, c, FORCE_COLUMNS)
        for i in range(n):
            vbuf[c, i] = 0.0
        for i in range(c * n // T, (c + 1) * n // T):
            Si = face_state(i, vol, H, h_inv, rho, v, m, fce, B, grho, gp, J, eta_sfs,
                            prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
            idi = ids[i]
            fm = fx = fy = fz = ax = ay = az = aa = 0.0
            vs = 2.0 * Si[0][9]     # a particle without neighbours: v_sig = 2 c_i
            for k in range(start[i], end[i]):
                j = np.int64(nbr[k])
                ghost = j >= n
                if ids[j] <= idi and not ghost:
                    continue        # the particle of the lower id evaluates the pair
                dx, dy, dz, r2 = separation(x, i, j, box)
                if not interacts(r2, Si[0][1], H[j]):
                    continue
                Sj = face_state(j, vol, H, h_inv, rho, v, m, fce, B, grho, gp, J, eta_sfs,
                                prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
                # operands in id order: i's, but for a ghost of lower id (its order, i's
                # side negated); one call site (the flux is inlined: one copy of its code)
                swap = ids[j] < idi
                sg = -1.0 if swap else 1.0
                Fm, Fx, Fy, Fz, w, Ax, Ay, Az, A = force_pair(
                    sg * dx, sg * dy, sg * dz, r2, Sj if swap else Si, Si if swap else Sj, prm)
                Fm, Fx, Fy, Fz = sg * Fm, sg * Fx, sg * Fy, sg * Fz
                Ax, Ay, Az = sg * Ax, sg * Ay, sg * Az
                fx += Fx
                fy += Fy
                fz += Fz
                fm += Fm
                ax += Ax
                ay += Ay
                az += Az
                aa += A
                vs = max(vs, w)
                if ghost:
                    continue
                fbuf[c, j, 0] -= Fx
                fbuf[c, j, 1] -= Fy
                fbuf[c, j, 2] -= Fz
                fbuf[c, j, 3] -= Fm
                fbuf[c, j, 4] -= Ax
                fbuf[c, j, 5] -= Ay
                fbuf[c, j, 6] -= Az
                fbuf[c, j, 7] += A
                vbuf[c, j] = max(vbuf[c, j], w)
            fbuf[c, i, 0] += fx
            fbuf[c, i, 1] += fy
            fbuf[c, i, 2] += fz
            fbuf[c, i, 3] += fm
            fbuf[c, i, 4] += ax
            fbuf[c, i, 5] += ay
            fbuf[c, i, 6] += az
            fbuf[c, i, 7] += aa
            vbuf[c, i] = max(vbuf[c, i], vs)
    for i in prange(n):
        vm = 0.0
        for c in range(T):
            vm = max(vm, vbuf[c, i])
        store_forces(i, chunk_total(fbuf, i, 3), chunk_total(fbuf, i, 0),
                     chunk_total(fbuf, i, 1), chunk_total(fbuf, i, 2), vm,
                     (chunk_total(fbuf, i, 4), chunk_total(fbuf, i, 5),
                      chunk_total(fbuf, i, 6)), chunk_total(fbuf, i, 7), m, force, mdot, vsig,
                     acc, closure, face_sum)


@loop
def shifting_loop(x, box, start, end, nbr, H, h_inv, vol, face_sum, prm, du):
    """Pass 'shifting': the shifting velocity du_i of the law prm.shift_law
    (physics/mitigation.py): from sum_j A_ij of the force pass (closure) or from a sum over
    the neighbours within H_i (lind, delta_plus)."""
    for i in prange(start.shape[0]):
        if prm.shift_law == SHIFT_CLOSURE:
            g = closure_gradient(row3(face_sum, i), vol[i])
        else:
            hinv = h_inv[i]
            wref = shift_reference_weight_inv(prm.kid, vol[i], hinv)
            g = shift_init()
            for k in range(start[i], end[i]):
                j = nbr[k]
                dx, dy, dz, r2 = separation(x, i, j, box)
                g = shift_pair(g, prm.shift_law, prm.kid, dx, dy, dz, r2, hinv, vol[j], wref)
        du[i, 0], du[i, 1], du[i, 2] = shift_velocity(g, H[i], prm.shift_coefficient,
                                                        prm.shift_max)


@loop
def mitigation_loop(x, box, start, end, nbr, ids, H, h_inv, vol, rho, v, B, grho, du, J, m,
                    prm, fbuf, force, mdot, acc):
    """Pass 'mitigation': adds the shifting and density-diffusion exchange of mass and
    momentum (physics/mitigation.py) to F_i and dm_i/dt, then dv_i/dt = F_i / m_i.  As the
    force loop: each pair evaluated once, by the particle of the lower id (operands in id
    order), its exchange added to it and subtracted from the other in per-chunk buffers
    (fbuf, columns 0-3); a pair with a ghost is evaluated in id order and only i's side
    kept.  Antisymmetric bit for bit, independent of the thread count."""
    n = start.shape[0]
    T = fbuf.shape[0]
    shifting = prm.shift_remap if prm.shift_law != SHIFT_NONE else 0
    for c in prange(T):
        clear_chunk(fbuf, c, 4)
        for i in range(c * n // T, (c + 1) * n // T):
            Si = mitigation_state(i, vol, H, h_inv, rho, v, B, grho, du, J)
            idi = ids[i]
            ci = sound_speed(rho[i], prm.rho_ref, prm.c_s, prm.gamma)
            fm = fx = fy = fz = 0.0
            for k in range(start[i], end[i]):
                j = np.int64(nbr[k])
                ghost = j >= n
                if ids[j] <= idi and not ghost:
                    continue        # the particle of the lower id evaluates the pair
                dx, dy, dz, r2 = separation(x, i, j, box)
                if not interacts(r2, H[i], H[j]):
                    continue
                Sj = mitigation_state(j, vol, H, h_inv, rho, v, B, grho, du, J)
                cs = max(ci, sound_speed(rho[j], prm.rho_ref, prm.c_s, prm.gamma))
                if ids[j] < idi:
                    dm, px, py, pz = mitigation_pair(-dx, -dy, -dz, r2, prm.kid, Sj, Si,
                                                     shifting, prm.density_diffusion, cs)
                    dm, px, py, pz = -dm, -px, -py, -pz
                else:
                    dm, px, py, pz = mitigation_pair(dx, dy, dz, r2, prm.kid, Si, Sj, shifting,
                                                     prm.density_diffusion, cs)
                fm += dm
                fx += px
                fy += py
                fz += pz
                if ghost:
                    continue
                fbuf[c, j, 0] -= px
                fbuf[c, j, 1] -= py
                fbuf[c, j, 2] -= pz
                fbuf[c, j, 3] -= dm
            fbuf[c, i, 0] += fx
            fbuf[c, i, 1] += fy
            fbuf[c, i, 2] += fz
            fbuf[c, i, 3] += fm
    for i in prange(n):
        mdot[i] += chunk_total(fbuf, i, 3)
        force[i, 0] += chunk_total(fbuf, i, 0)
        force[i, 1] += chunk_total(fbuf, i, 1)
        force[i, 2] += chunk_total(fbuf, i, 2)
        acc[i, 0], acc[i, 1], acc[i, 2] = force_finish(force[i, 0], force[i, 1], force[i, 2],
                                                       m[i])


@loop
def ale_drift_loop(x, v, du, dt, box):
    for i in prange(x.shape[0]):
        x[i, 0], x[i, 1], x[i, 2] = drift(row3(x, i), ale_drift_velocity(row3(v, i), row3(du, i)),
                                          dt, box)


@loop
def conservative_kick_loop(m, v, F, mdot, h, m_out, v_out):
    for i in prange(m.shape[0]):
        store_row1_row3(i, conservative_kick(m[i], row3(v, i), row3(F, i), mdot[i], h), m_out,
                        v_out)


@loop
def kick_loop(v, a, h, out):
    for i in prange(v.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = kick(row3(v, i), row3(a, i), h)


@loop
def drift_loop(x, v, dt, box):
    for i in prange(x.shape[0]):
        x[i, 0], x[i, 1], x[i, 2] = drift(row3(x, i), row3(v, i), dt, box)


@loop
def eulerian_predict_loop(m, v, F, mdot, dt, m_pred, v_pred, m_half, P_half):
    for i in prange(m.shape[0]):
        mp, vp, mh, Ph = eulerian_predict(m[i], row3(v, i), row3(F, i), mdot[i], dt)
        store_row1_row3(i, (mp, vp), m_pred, v_pred)
        store_row1_row3(i, (mh, Ph), m_half, P_half)


@loop
def eulerian_correct_loop(m_half, P_half, F, mdot, dt, m, v, a):
    for i in prange(m.shape[0]):
        mi, vi, ai = eulerian_correct(m_half[i], row3(P_half, i), row3(F, i), mdot[i], dt)
        store_row1_row3(i, (mi, vi), m, v)
        for c in range(3):
            a[i, c] = ai[c]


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
                                   prm.eta, prm.dt_diffusion)
            s, lo, hi = summary_terms(m[i], row3(x, i), row3(v, i), row3(a, i), H[i], rho[i],
                                      vol[i], kappa[i], row9(J, i), eta_sfs[i], dt,
                                      closure[i], prm.rho_ref, prm.p_ref, prm.c_s, prm.gamma)
            for q in range(len(s)):
                sums[c, q] += s[q]
            for q in range(len(lo)):
                mins[c, q] = min(mins[c, q], lo[q])
            for q in range(len(hi)):
                maxs[c, q] = max(maxs[c, q], hi[q])


# -- the generic loops of a scheme's passes (schemes.base.Pass.functions) ----------------------
_GENERATED = {}


def _tag(fn):
    """module_name of a compiled function (a dispatcher): part of a generated loop's name."""
    f = fn.py_func
    return f"{f.__module__.replace('.', '_')}__{f.__name__}"


def _generated_loop(name, template, namespace):
    """njit(parallel) of the loop ``template`` (source with ``{name}``), its names resolved
    in ``namespace``: compiled under this file's name and a name that says what it calls, so
    that numba's on-disk cache (which indexes a function by file and name) keeps it across
    processes, as it keeps the other loops.  Only when every compiled function of
    ``namespace`` is sphles' own (whose source the cache directory's hash covers,
    jit._source_hash): a plugin's function could change under a kept loop."""
    if name not in _GENERATED:
        # the cache's file names hold the function's name: a digest of it, for length
        short = f"{name.split('__', 1)[0]}_{hashlib.sha1(name.encode()).hexdigest()[:16]}"
        ns = {"__name__": __name__, "np": np, "prange": prange, "separation": separation,
              **namespace}
        exec(compile(template.format(name=short), __file__, "exec"), ns)
        cache = CACHE and all(f.py_func.__module__.startswith("sphles.")
                              for f in namespace.values() if hasattr(f, "py_func"))
        _GENERATED[name] = numba.njit(parallel=True, fastmath=FASTMATH, error_model="numpy",
                                      cache=cache)(ns[short])
    return _GENERATED[name]


_PAIR_PASS_LOOP = """
def {name}(x, box, start, end, nbr, ins, outs, prm):
    for p in prange(start.shape[0]):
        i = np.int64(p)         # signed: the pair functions mix i and j
        acc = init(ins, i, prm)
        for k in range(start[i], end[i]):
            j = np.int64(nbr[k])
            dx, dy, dz, r2 = separation(x, i, j, box)
            acc = pair(acc, ins, i, j, dx, dy, dz, r2, prm, KID)
        finish(acc, ins, outs, i, prm)
"""
_PARTICLE_PASS_LOOP = """
def {name}(n, ins, outs, prm):
    for i in prange(n):
        finish(None, ins, outs, i, prm)
"""


def pair_pass_loop(init, pair, finish, kid):
    """The compiled gather loop of a generic pair pass (one per pass and kernel): for every
    owned particle i, ``acc = init``, ``pair`` over i's list, ``finish`` stores i's outputs.
    The kernel id reaches ``pair`` as a compile-time constant: with a run-time id the
    kernel's branches keep LLVM from vectorising the neighbour loop (measured 3-4x slower
    for delta+-SPH's renormalisation pass)."""
    name = f"pair_pass__{_tag(init)}__{_tag(pair)}__{_tag(finish)}__kid{int(kid)}"
    return _generated_loop(name, _PAIR_PASS_LOOP, {"init": init, "pair": pair,
                                                   "finish": finish, "KID": int(kid)})


def particle_pass_loop(finish):
    """The compiled loop of a generic particle pass: ``finish(None, ins, outs, i, prm)``."""
    return _generated_loop(f"particle_pass__{_tag(finish)}", _PARTICLE_PASS_LOOP,
                           {"finish": finish})


@loop
def max_displacement(x, x_built, box):
    """Largest minimum-image distance |x_i - x_built,i| since the list was built."""
    n = x.shape[0]
    d = np.zeros(n, dtype=np.float64)
    for i in prange(n):
        d[i] = displacement_squared(x, x_built, i, box)
    return np.sqrt(d.max()) if n else 0.0


@loop
def face_areas(x, box, start, end, nbr, H, vol, B, kid, out):
    """A_ij for every neighbour-list entry (out has shape (len(nbr), 3)), computed as the
    force loop does: for the ordered pair (a, b), a < b, and negated on b's side; zero for
    entries with r >= max(H_i, H_j).  A diagnostic for tests."""
    n = start.shape[0]
    for i in prange(n):
        for k in range(start[i], end[i]):
            j = nbr[k]
            ia = np.int64(min(i, j))
            ib = np.int64(max(i, j))
            dx, dy, dz, r2 = separation(x, ia, ib, box)
            hm = max(H[ia], H[ib])
            ax = ay = az = 0.0
            if r2 < hm * hm:
                r = np.sqrt(r2)
                Wa = dWa = Wb = dWb = 0.0
                if r < H[ia]:
                    Wa, dWa = kernel_w_dw(kid, r, H[ia])
                if r < H[ib]:
                    Wb, dWb = kernel_w_dw(kid, r, H[ib])
                ax, ay, az = face_area(dx, dy, dz, r, vol[ia], Wa, dWa, row6(B, ia),
                                       vol[ib], Wb, dWb, row6(B, ib))
                if ia != i:
                    ax = -ax
                    ay = -ay
                    az = -az
            out[k, 0] = ax
            out[k, 1] = ay
            out[k, 2] = az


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
            hm = max(H[i], H[j])
            if r2 < hm * hm:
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

    def __init__(self, params, box, n, dtype, skin, sfs_function=None, threads=0, scheme=None):
        super().__init__(params, box, n, dtype, skin, sfs_function, scheme)
        numba.set_num_threads(min(threads or numba.config.NUMBA_NUM_THREADS,
                                  numba.config.NUMBA_NUM_THREADS))
        self.f = {f.name: np.full(f.shape(n), f.initial or 0,
                                  np.int64 if f.kind == "int" else dtype) for f in self.scheme.fields}
        self.n_own = self.n
        self._fbuf = np.zeros((FORCE_CHUNKS, n, FORCE_COLUMNS), dtype)
        self._vbuf = np.zeros((FORCE_CHUNKS, n), dtype)
        self.neighbours = None
        self.list_builds = 0
        self._max_row = 0
        self._R = self._x_built = self._cap = None
        # the scheme's loops with the configuration's switches as compile-time constants
        sw = self.scheme.switch_values(params)
        self._density_loop = real_variant(density_loop, numba.float64, sw)
        self._gradient_loop = real_variant(gradient_loop, numba.float64, sw)
        self._force_loop = real_variant(force_loop, numba.float64, sw)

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
        arrays = list(self.f.values()) + [self._fbuf, self._vbuf, self._R, self._x_built,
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
        order = morton_order(x, self.f["ids"], self.box_array, hmax)[0]
        for k in self.scheme.sorted_fields:
            self.f[k] = np.ascontiguousarray(self.f[k][order])

    def _build(self, R):
        hmax = float(R.max(initial=0.0))
        if 2.0 * hmax >= self.box_array.min():
            raise NeighbourRadiusError(hmax, self.box_array.min())
        t0 = time.perf_counter()
        self._build_list(R, R, hmax)
        self.add_time("neighbours", time.perf_counter() - t0)

    def _build_list(self, R_own, R_all, hmax):
        """The list of the owned particles over all particles held (search radii R_all, the
        owned ones R_own first), on the grid of search radius hmax, and its build state."""
        cap = int(1.15 * self._max_row) + 8 if self._max_row else 0
        self.neighbours = nb.neighbour_list(self.f["x"], R_all, self.box_array, cap,
                                            ids=self.f["ids"], rows=self.n_own, hmax=hmax)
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

    # -- passes ------------------------------------------------------------------------------------
    def solve_density(self):
        for _ in range(8):
            f, nl = self.f, self.neighbours
            self._refresh("density")
            t1 = time.perf_counter()
            bad = self._density_loop(f["x"], self.box, nl.start, nl.end, nl.nbr, f["H"],
                                     self._cap, f["ngb_factor"], f["n"], self.params)
            self.add_time("smoothing_length", time.perf_counter() - t1)
            bad = self._max(int(bad))          # any rank's failure makes all ranks retry
            self._stale("density")
            if bad == 0:
                return 0
            # H must grow beyond the list's reach: rebuild larger.
            H = self.own("H")
            self._build((np.maximum(self._R, H) * 1.25).astype(H.dtype))
        return int(bad)

    def volumes(self, mass):
        volume_loop(self.own(mass), self.own("n"), self.own("H"), self.own("rho"),
                    self.own("vol"), self.own("h_inv"))
        self._stale("volumes", mass=mass)

    def gradients(self, velocity):
        self._refresh("gradients", velocity=velocity)
        f, nl = self.f, self.neighbours
        t0 = time.perf_counter()
        self._gradient_loop(f["x"], self.box, nl.start, nl.end, nl.nbr, f["H"], f["rho"],
                            f[velocity], self.params, f["B"], f["kappa"], f["grad_rho"],
                            f["grad_p"], f["J"], f["fce"], f["ngb_factor"])
        self.add_time("gradients", time.perf_counter() - t0)
        self._stale("gradients", velocity=velocity)

    def eddy_viscosity(self):
        t0 = time.perf_counter()
        eddy_viscosity_loop(self.sfs_function)(self.own("J"), self.own("rho"), self.own("H"),
                                               self.params, self.own("eta_sfs"))
        self.add_time("sfs", time.perf_counter() - t0)
        self._stale("eddy_viscosity")

    def eddy_viscosity_problem(self):
        return self._first_problem(self._local_eddy_viscosity_problem())

    def _local_eddy_viscosity_problem(self):
        e = self.own("eta_sfs")
        bad = ~np.isfinite(e) | (e < 0)
        if bad.any():
            i = int(np.argmax(bad))
            return int(self.f["ids"][i]), float(e[i])
        return None

    def forces(self, velocity, mass, dt=0.0):
        self._refresh("forces", velocity=velocity, mass=mass)
        f, nl = self.f, self.neighbours
        t0 = time.perf_counter()
        self._force_loop(f["x"], self.box, nl.start, nl.end, nl.nbr, f["ids"], f["H"],
                         f["h_inv"], f["vol"], f["rho"], f[velocity], f["B"], f["grad_rho"],
                         f["grad_p"], f["J"], f["eta_sfs"], f[mass], f["fce"],
                         with_step(self.params, float(dt)), self._fbuf, self._vbuf,
                         f["force"], f["vsig"], f["mdot"], f["acc"], f["closure"],
                         f["face_sum"])
        self.add_time("forces", time.perf_counter() - t0)
        self._stale("forces", velocity=velocity, mass=mass)
        self.pair_count = nl.entries

    def shifting(self):
        self._refresh("shifting")
        f, nl = self.f, self.neighbours
        t0 = time.perf_counter()
        shifting_loop(f["x"], self.box, nl.start, nl.end, nl.nbr, f["H"], f["h_inv"], f["vol"],
                      f["face_sum"], self.params, f["du"])
        self.add_time("shifting", time.perf_counter() - t0)
        self._stale("shifting")

    def mitigation(self, velocity, mass):
        self._refresh("mitigation", velocity=velocity, mass=mass)
        f, nl = self.f, self.neighbours
        t0 = time.perf_counter()
        mitigation_loop(f["x"], self.box, nl.start, nl.end, nl.nbr, f["ids"], f["H"],
                        f["h_inv"], f["vol"], f["rho"], f[velocity], f["B"], f["grad_rho"],
                        f["du"], f["J"], f[mass], self.params, self._fbuf, f["force"],
                        f["mdot"], f["acc"])
        self.add_time("mitigation", time.perf_counter() - t0)
        self._stale("mitigation", velocity=velocity, mass=mass)

    def run_pass(self, name, velocity="v", mass="m"):
        """A generic pass of the scheme (schemes.base.Pass with ``functions``)."""
        p, ins, outs = self._pass_arrays(name, velocity, mass)
        t0 = time.perf_counter()
        # the scheme's switches that the pass's functions read are constants of their build
        sw = self.scheme.switch_values(self.params)
        fns = tuple(f if f is None else real_variant(f, numba.float64, sw) for f in p.functions)
        if p.pair:
            nl = self.neighbours
            pair_pass_loop(*fns, self.params.kid)(
                self.f["x"], self.box, nl.start, nl.end, nl.nbr, ins, outs, self.params)
            self.pair_count = nl.entries
        else:
            particle_pass_loop(fns[2])(self.n_own, ins, outs, self.params)
        self.add_time(name, time.perf_counter() - t0)
        self._stale(name, velocity=velocity, mass=mass)

    def advance(self, out, base, rate=None, h=0.0):
        """out = base + rate h (owned particles; a field evolved by its rate), or a copy of
        base without a rate."""
        if rate is None:
            self.own(out)[...] = self.own(base)
        else:
            np.add(self.own(base), self.own(rate) * h, out=self.own(out))
        self._stale(None, names=(out,))

    def scale(self, name, factor):
        """field *= factor (owned particles; the relaxation's damping of the velocities)."""
        self.own(name)[...] *= factor
        self._stale(None, names=(name,))

    # -- integrator (owned particles only) ------------------------------------------------------
    def kick(self, h, out="v"):
        kick_loop(self.own("v"), self.own("acc"), h, self.own(out))
        self._stale(None, names=(out,))

    def drift(self, dt):
        drift_loop(self.own("x"), self.own("v"), dt, self.box)
        self._stale(None, names=("x",))

    def ale_drift(self, dt):
        o = self.own
        ale_drift_loop(o("x"), o("v"), o("du"), dt, self.box)
        self._stale(None, names=("x",))

    def conservative_kick(self, h, out=("m", "v")):
        o = self.own
        conservative_kick_loop(o("m"), o("v"), o("force"), o("mdot"), h, o(out[0]), o(out[1]))
        self._stale(None, names=out)

    def eulerian_predict(self, dt):
        o = self.own
        eulerian_predict_loop(o("m"), o("v"), o("force"), o("mdot"), dt, o("m_pred"),
                              o("v_pred"), o("m_half"), o("P_half"))
        self._stale(None, names=("m_pred", "v_pred", "m_half", "P_half"))

    def eulerian_correct(self, dt):
        o = self.own
        eulerian_correct_loop(o("m_half"), o("P_half"), o("force"), o("mdot"), dt, o("m"),
                              o("v"), o("acc"))
        self._stale(None, names=("m", "v", "acc"))

    def summary(self):
        return self.combine_summary(*self._summary_chunks())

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


def morton_order(x, ids, box, hmax):
    """(order, Morton cell rank of every particle) on the cell grid for search radius hmax:
    particles sorted along the Morton curve of the cells, by id within a cell."""
    ncell, _ = nb.cell_layout(box, hmax)
    cid = nb.cell_indices(x, np.asarray(box, dtype=x.dtype), ncell)
    key = nb.morton_cell_rank(ncell)[cid]
    return np.lexsort((ids, key)), key
