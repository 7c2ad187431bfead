"""The relaxed start: a phase the driver runs before the vortex is set
(``case.relax_steps``), the Taylor-Green vortex then sampled on the relaxed arrangement.

The lattice start breaks up under the vortex's strain at t ~ 1-1.5, and that break-up is the
early dissipation burst of every WCMFM run from the lattice; a jittered start has no lattice
to break up but starts with particle noise (docs/noise_mitigation.md, docs/results.md). The
relaxed start has neither: the uniform fluid at rest on the jittered lattice is moved by the
scheme's own forces (in WCMFM the background pressure's p_ref sum_j A_ij, which vanishes
where the faces close; in delta+-SPH its particle shifting, which vanishes where the kernel
closes) with the velocities damped after every step, and the vortex's velocity and density
are then sampled at the relaxed positions, with masses m_i = rho_TGV(x_i) V_i (V_i: the
scheme's ``start_volume``) so that the start's density is the vortex's at the particles.

Under MPI the relaxation is itself a distributed run of the same ranks, and every rank then
receives the relaxed particles of its rows of ids (the rows every rank starts with).

The relaxation steps a simulation of the class it is given (``integrate.Simulation``, which
runs this phase when a configuration asks for it): this module imports neither the driver
nor is it imported by the cases, so the cases build initial conditions only.
"""
import sys
import time

import numpy as np

from .backends.distributed import pack_columns, unpack_columns
from .cases import taylor_green_fields
from .parallel import global_median, rank_rows
from .state import ParticleState


def relax(simulation, cfg, steps, damping, every=0, stream=None):
    """Damped relaxation of the uniform fluid at rest on ``cfg``'s jittered lattice (its
    fluid at eta = 0, its scheme, no SFS model, the CPU backend; on every MPI rank of the
    run when there are several), a run of the class ``simulation`` (``integrate.
    Simulation``): v <- damping v after each of ``steps`` steps.  Returns the simulation and
    the progress rows (step, median face-closure error, relative spread of the particle
    volumes), printed (by rank 0) to ``stream`` every ``every`` steps (0: no output)."""
    rest = cfg.replace(["case.name=uniform", "case.relax_steps=0", "fluid.eta=0.0",
                        "sfs.filter_width=0.0", "run.backend=cpu",
                        "case.velocity_offset=[0.0, 0.0, 0.0]"])
    sim = simulation(rest)
    comm = sim.comm
    out = sys.stdout if stream is None else stream
    t0 = time.perf_counter()
    history = []
    for k in range(steps + 1):
        if k == steps or (every and k % every == 0):
            closure, vol = sim.host("closure", "vol")
            n = comm.sum(len(vol))
            mean = comm.sum(float(np.sum(vol))) / n
            spread = np.sqrt(comm.sum(float(np.sum((vol - mean) ** 2))) / n) / mean
            history.append((k, global_median(comm, closure), float(spread)))
            if every and comm.rank == 0:
                print(f"relax step {k:5d}/{steps}: closure median {history[-1][1]:.3e}, "
                      f"volume spread {history[-1][2]:.3e} ({time.perf_counter() - t0:.0f} s)",
                      file=out, flush=True)
        if k == steps:
            break
        sim.step()
        sim.backend.scale("v", damping)
    return sim, history


def _own_rows(sim, rows, names):
    """The arrays ``names`` (ids last) of the particles whose ids lie in ``rows`` = (a, b),
    routed from whichever rank holds them after the relaxation (one process: all of them)."""
    arrays = [np.asarray(a) for a in sim.host(*names)]
    comm = sim.comm
    if not comm.parallel:
        return arrays
    ids = arrays[-1]
    firsts = np.array([rank_rows(sim.n, r, comm.size)[0] for r in range(1, comm.size)])
    dest = np.searchsorted(firsts, ids, side="right")
    order = np.argsort(dest, kind="stable")
    send = pack_columns([a.astype(np.float64) for a in arrays])[order]   # ids exact < 2^53
    recv, _ = comm.exchange(send, np.bincount(dest, minlength=comm.size))
    widths = [1 if a.ndim == 1 else a.shape[1] for a in arrays]
    out = [p.astype(a.dtype) for a, p in zip(arrays, unpack_columns(recv, widths))]
    assert len(out[-1]) == rows[1] - rows[0]
    return out


def taylor_green_on(sim, cfg, rows=None):
    """ParticleState of the 3-D Taylor-Green vortex of ``cfg`` (cases.taylor_green_fields) at
    the particles of ``sim`` in the order of their ids (``rows = (a, b)``: ids a..b-1 only,
    under MPI): masses rho_TGV V_i with V_i the scheme's ``start_volume``, the sampled
    field's net momentum (~1e-5 of sum |m v| at 24^3; the lattice has none) removed, then
    case.velocity_offset added."""
    x, H, vol, ids = _own_rows(sim, rows, ("x", "H", "vol", "ids"))
    order = np.argsort(ids, kind="stable")
    x, H, vol, ids = x[order], H[order], vol[order], ids[order]
    if sim.scheme.start_volume == "lattice":
        vol = np.full(len(ids), float(np.prod(sim.box)) / sim.n)
    v, rho = taylor_green_fields(cfg, x)
    m = rho * vol
    comm = sim.comm
    v -= comm.sum((m[:, None] * v).sum(axis=0)) / comm.sum(float(m.sum()))
    v += np.asarray(cfg.case.velocity_offset, dtype=np.float64)[None, :]
    return ParticleState(np.ascontiguousarray(x), np.ascontiguousarray(v), m, H, ids,
                         np.asarray(sim.box, dtype=np.float64))


def relaxed_taylor_green(simulation, cfg, rows=None, stream=None):
    """The Taylor-Green start of ``cfg`` on the arrangement relaxed for case.relax_steps
    steps (progress every tenth of them) by a run of the class ``simulation``; ``rows``:
    this MPI rank's ids."""
    c = cfg.case
    sim, _ = relax(simulation, cfg, c.relax_steps, c.relax_damping,
                   every=max(1, c.relax_steps // 10), stream=stream)
    return taylor_green_on(sim, cfg, rows)
