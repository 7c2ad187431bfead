"""The relaxed Taylor-Green start (``case.relax_steps``, sphles.relaxation) written as a
snapshot, for reusing one start (several runs, or other rank counts, from one relaxation).

The uniform fluid at rest from a random position in each lattice cell (``--jitter 1``)
relaxed by the scheme's own forces with the velocities damped after every step, then the
Taylor-Green velocity and density sampled at the relaxed positions (docs/noise_mitigation.md):

    python benchmarks/relaxed_start.py --n 32 --steps 400 -o runs/relaxed32.h5
    sphles run examples/taylor_green_low_mach.toml --set case.name=snapshot \\
        --set case.file=runs/relaxed32.h5 --set fluid.eta=0.01 --set run.t_end=10

is the same start as ``--set case.jitter=1 --set case.relax_steps=400``: this script makes
that start in one process and writes it with the run's snapshot writer. Progress (every
tenth of the steps) is the median face-closure error |sum_j A_ij| / V_i^(2/3) and the
relative spread of the particle volumes.
"""
import argparse
from pathlib import Path

from sphles.config import load_config
from sphles.integrate import Simulation
from sphles.io.snapshots import write_snapshot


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
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="further configuration overrides of the relaxation")
    ap.add_argument("-o", "--output", required=True, help="snapshot file to write")
    a = ap.parse_args(argv)
    sets = [f"case.n={a.n}", f"case.jitter={a.jitter}", f"case.seed={a.seed}",
            f"case.relax_steps={a.steps}", f"case.relax_damping={a.damping}",
            f"run.threads={a.threads}", *a.set]
    sim = Simulation(load_config(a.config, sets))      # the in-run relaxed start
    Path(a.output).parent.mkdir(parents=True, exist_ok=True)
    write_snapshot(a.output, sim)
    print(f"wrote {a.output}: {sim.n} particles")


if __name__ == "__main__":
    main()
