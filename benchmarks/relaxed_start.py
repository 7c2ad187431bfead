"""A Taylor-Green start on a relaxed disordered arrangement (a "glass") instead of the lattice.

The lattice start of the paper breaks up at t ~ 1-1.5 under the vortex's strain, and that
break-up is the dissipation burst that keeps the Re = 100 peak at t ~ 1.4 instead of the DNS's
4.9 with every scheme option tried (docs/noise_mitigation.md, docs/results.md). A jittered
start removes the break-up but starts with particle noise (peak at t = 0.15). This script
makes a start with neither: the uniform fluid at rest from a fully random position in each
lattice cell (``--jitter 1``) relaxed by the scheme's own forces with the velocity damped
after every step (v <- damping v; 0 quenches: an over-damped descent of the background pressure's energy, whose
force p_ref sum_j A_ij vanishes where the faces close), then the Taylor-Green velocity and
density set at the relaxed positions (masses m_i = rho_TGV(x_i) V_i with the particle
volumes V_i of the relaxed state). The result is a snapshot for ``case.name = "snapshot"``:

    python benchmarks/relaxed_start.py --n 24 --steps 300 -o runs/glass24.h5
    sphles run examples/taylor_green_paper.toml --set case.name=snapshot \\
        --set case.file=runs/glass24.h5 --set case.n=24 --set fluid.eta=0.01 ...

The relaxation runs on the CPU backend in one process; the snapshot starts a run on any
backend. Progress is the median face-closure error |sum_j A_ij| / V_i^(2/3) and the relative spread of
the particle volumes, printed every ``--every`` steps.
"""
import argparse
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from sphles.cases import taylor_green_fields
from sphles.config import load_config
from sphles.integrate import Simulation


def relax(cfg, steps, every, damping=0.0, stream=sys.stdout):
    """Damped relaxation of ``cfg``'s uniform case (v <- damping v after every step; 0 quenches):
    returns the Simulation at the end and the progress rows (step, median face-closure error,
    relative spread of the volumes)."""
    sim = Simulation(cfg)
    t0 = time.perf_counter()
    history = []
    for k in range(steps + 1):
        if k % every == 0 or k == steps:
            closure, vol = sim.host("closure", "vol")
            spread = float(np.std(vol) / np.mean(vol))
            history.append((k, float(np.median(closure)), spread))
            print(f"relax step {k:5d}: closure median {np.median(closure):.3e} "
                  f"max {closure.max():.3e}, volume spread {spread:.3e} "
                  f"({time.perf_counter() - t0:.0f} s)", file=stream, flush=True)
        if k == steps:
            break
        sim.step()
        sim.host("v")[0][:] *= damping      # the live host array on the CPU backend
    return sim, history


def taylor_green_on(sim, cfg):
    """(x, v, m, H) of the 3-D Taylor-Green vortex of ``cfg`` (cases.taylor_green_fields) at
    the particles of ``sim``, the masses from their volumes."""
    x, H, vol = (a.copy() for a in sim.host("x", "H", "vol"))
    v, rho = taylor_green_fields(cfg, x)
    m = rho * vol
    # the sampled field's net momentum (~1e-5 of |m v| on 24^3) removed: the lattice has none
    v -= (m[:, None] * v).sum(axis=0) / m.sum()
    return x, v, m, H


def write(path, x, v, m, H, ids, box):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as h:
        hd = h.create_group("Header")
        hd.attrs["Time"] = 0.0
        hd.attrs["BoxSize"] = float(box[0])
        hd.attrs["BoxLengths"] = np.asarray(box, dtype=np.float64)
        hd.attrs["NumPart_ThisFile"] = np.array([len(m), 0, 0, 0, 0, 0])
        hd.attrs["NumPart_Total"] = np.array([len(m), 0, 0, 0, 0, 0])
        g = h.create_group("PartType0")
        g["Coordinates"] = x
        g["Velocities"] = v
        g["Masses"] = m
        g["SmoothingLength"] = H
        g["ParticleIDs"] = ids


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="examples/taylor_green_paper.toml",
                    help="the run's configuration (fluid and scheme of the relaxation)")
    ap.add_argument("--n", type=int, default=24, help="particles per dimension")
    ap.add_argument("--jitter", type=float, default=1.0,
                    help="displacement of the starting lattice (1: anywhere in its cell)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=int, default=300, help="quenched relaxation steps")
    ap.add_argument("--damping", type=float, default=0.0,
                    help="velocity factor after every relaxation step (0: quench; below 1)")
    ap.add_argument("--every", type=int, default=25, help="progress every this many steps")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="further configuration overrides of the relaxation")
    ap.add_argument("-o", "--output", required=True, help="snapshot file to write")
    a = ap.parse_args(argv)
    sets = [f"case.name=uniform", f"case.n={a.n}", f"case.jitter={a.jitter}",
            f"case.seed={a.seed}", "fluid.eta=0.0", f"run.threads={a.threads}", *a.set,
            "run.backend=cpu"]      # the quench writes the CPU backend's live velocities
    cfg = load_config(a.config, sets)
    sim, history = relax(cfg, a.steps, a.every, a.damping)
    x, v, m, H = taylor_green_on(sim, cfg)
    ids = sim.host("ids")[0].copy()
    write(a.output, x, v, m, H, ids, sim.box)
    print(f"wrote {a.output}: {len(m)} particles, mass {m.sum():.6f} "
          f"(lattice {cfg.fluid.rho_ref * float(np.prod(sim.box)):.6f} x mean TGV density)")
    return history


if __name__ == "__main__":
    main()
