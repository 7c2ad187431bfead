"""The relaxed Taylor-Green start (``case.relax_steps``, sphles.cases.relaxed) written as a
snapshot, for MPI runs (the relaxation itself runs in one process) and for reusing one start.

The uniform fluid at rest from a random position in each lattice cell (``--jitter 1``)
relaxed by the scheme's own forces with the velocities damped after every step, then the
Taylor-Green velocity and density sampled at the relaxed positions (docs/noise_mitigation.md):

    python benchmarks/relaxed_start.py --n 32 --steps 400 -o runs/relaxed32.h5
    sphles run examples/taylor_green_low_mach.toml --set case.name=snapshot \\
        --set case.file=runs/relaxed32.h5 --set fluid.eta=0.01 --set run.t_end=10

is the same start as ``--set case.jitter=1 --set case.relax_steps=400`` (the state to
round-off; the snapshot stores positions, velocities, masses, H and ids). Progress is the
median face-closure error |sum_j A_ij| / V_i^(2/3) and the relative spread of the particle
volumes, printed every ``--every`` steps.
"""
import argparse
from pathlib import Path

import h5py
import numpy as np

from sphles.cases.relaxed import relax, taylor_green_on
from sphles.config import load_config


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
    ap.add_argument("--steps", type=int, default=400, help="relaxation steps")
    ap.add_argument("--damping", type=float, default=0.95,
                    help="velocity factor after every relaxation step (0: quench; below 1)")
    ap.add_argument("--every", type=int, default=25, help="progress every this many steps")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="further configuration overrides of the relaxation")
    ap.add_argument("-o", "--output", required=True, help="snapshot file to write")
    a = ap.parse_args(argv)
    sets = [f"case.n={a.n}", f"case.jitter={a.jitter}", f"case.seed={a.seed}",
            f"run.threads={a.threads}", *a.set]
    cfg = load_config(a.config, sets)
    sim, history = relax(cfg, a.steps, a.damping, every=a.every)
    st = taylor_green_on(sim, cfg)
    write(a.output, st.x, st.v, st.m, st.H, st.ids, st.box)
    print(f"wrote {a.output}: {st.n} particles, mass {st.m.sum():.6f} "
          f"(lattice {cfg.fluid.rho_ref * float(np.prod(st.box)):.6f} x mean TGV density)")
    return history


if __name__ == "__main__":
    main()
