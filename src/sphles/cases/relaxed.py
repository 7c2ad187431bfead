"""The Taylor-Green vortex on a relaxed disordered arrangement (``case.relax_steps``).

The lattice start breaks up under the vortex's strain at t ~ 1-1.5, and that break-up is the
early dissipation burst of every WCMFM run from the lattice; a jittered start has no lattice
to break up but starts with particle noise (docs/noise_mitigation.md, docs/results.md). The
relaxed start has neither: the uniform fluid at rest on the jittered lattice is moved by the
scheme's own forces (in WCMFM the background pressure's p_ref sum_j A_ij, which vanishes
where the faces close) with the velocities damped after every step, and the vortex's velocity
and density are then sampled at the relaxed positions, with masses m_i = rho_TGV(x_i) V_i so
that the start's density is the vortex's at the particles.
"""
import sys
import time

import numpy as np

from ..config import ConfigError
from ..state import ParticleState


def relax(cfg, steps, damping, every=0, stream=None):
    """Damped relaxation of the uniform fluid at rest on ``cfg``'s jittered lattice (its
    fluid at eta = 0, its scheme, no SFS model; one process on the CPU backend, whose host
    arrays are the live ones): v <- damping v after each of ``steps`` steps.  Returns the
    Simulation and the progress rows (step, median face-closure error, relative spread of
    the particle volumes), printed to ``stream`` every ``every`` steps (0: no output)."""
    from ..integrate import Simulation      # integrate imports cases
    rest = cfg.replace(["case.name=uniform", "case.relax_steps=0", "fluid.eta=0.0",
                        "sfs.filter_width=0.0", "run.backend=cpu",
                        "case.velocity_offset=[0.0, 0.0, 0.0]"])
    sim = Simulation(rest)
    out = sys.stdout if stream is None else stream
    t0 = time.perf_counter()
    history = []
    for k in range(steps + 1):
        if k == steps or (every and k % every == 0):
            closure, vol = sim.host("closure", "vol")
            history.append((k, float(np.median(closure)), float(np.std(vol) / np.mean(vol))))
            if every:
                print(f"relax step {k:5d}/{steps}: closure median {history[-1][1]:.3e}, "
                      f"volume spread {history[-1][2]:.3e} ({time.perf_counter() - t0:.0f} s)",
                      file=out, flush=True)
        if k == steps:
            break
        sim.step()
        sim.host("v")[0][:] *= damping
    return sim, history


def taylor_green_on(sim, cfg):
    """ParticleState of the 3-D Taylor-Green vortex of ``cfg`` (cases.taylor_green_fields) at
    the particles of ``sim`` in the order of their ids: masses rho_TGV V_i from the particle
    volumes, the sampled field's net momentum (~1e-5 of sum |m v| at 24^3; the lattice has
    none) removed, then case.velocity_offset added."""
    from . import taylor_green_fields
    x, H, vol, ids = (a.copy() for a in sim.host("x", "H", "vol", "ids"))
    order = np.argsort(ids, kind="stable")
    x, H, vol, ids = x[order], H[order], vol[order], ids[order]
    v, rho = taylor_green_fields(cfg, x)
    m = rho * vol
    v -= (m[:, None] * v).sum(axis=0) / m.sum()
    v += np.asarray(cfg.case.velocity_offset, dtype=np.float64)[None, :]
    return ParticleState(np.ascontiguousarray(x), np.ascontiguousarray(v), m, H, ids,
                         np.asarray(sim.box, dtype=np.float64))


def relaxed_taylor_green(cfg, rows=None, stream=None):
    """The Taylor-Green start of ``cfg`` on the arrangement relaxed for case.relax_steps
    steps (progress every tenth of them).  One process only: MPI ranks (``rows``) get a
    ConfigError that names the snapshot route."""
    if rows is not None:
        raise ConfigError(f"case.relax_steps = {cfg.case.relax_steps}: the relaxation runs in "
                          f"one process; write the start with benchmarks/relaxed_start.py and "
                          f"run it with case.name = \"snapshot\"")
    c = cfg.case
    sim, _ = relax(cfg, c.relax_steps, c.relax_damping, every=max(1, c.relax_steps // 10),
                   stream=stream)
    return taylor_green_on(sim, cfg)
