"""Run STEPS steps of the default configuration with OVERRIDES on however many ranks this
process belongs to, and save (rank 0) the fields in id order, the series row, and which rank
owned each particle after the first and the last step: ``python mpi_steps.py OUT STEPS
[OVERRIDE ...]`` (under ``mpiexec -n R`` or alone)."""
import sys

import numpy as np

from sphles import load_config
from sphles.runner import make_simulation
from sphles.diagnostics.energy import series_row
from sphles.parallel import world

NAMES = ("x", "v", "m", "H", "rho", "acc", "ids")


def gathered(sim, comm):
    parts = comm.allgather(dict(zip(NAMES, sim.host(*NAMES))))
    full = {k: np.concatenate([p[k] for p in parts]) for k in NAMES}
    owner = np.concatenate([np.full(len(p["ids"]), r) for r, p in enumerate(parts)])
    o = np.argsort(full["ids"])
    return {k: v[o] for k, v in full.items()}, owner[o]


def main():
    out, steps = sys.argv[1], int(sys.argv[2])
    cfg = load_config(None, ["run.progress_interval=1000", "run.threads=1"] + sys.argv[3:])
    comm = world()
    sim = make_simulation(cfg)
    sim.step()
    _, owner_first = gathered(sim, comm)
    for _ in range(steps - 1):
        sim.step()
    fields, owner_last = gathered(sim, comm)
    row = series_row(sim)
    ghosts = comm.allgather(getattr(sim.backend, "n_ghost", 0))
    if comm.rank == 0:
        np.savez(out, t=sim.t, steps=sim.step_count, owner_first=owner_first,
                 owner_last=owner_last, ghosts=np.array(ghosts),
                 series=np.array([row[k] for k in sorted(row)]),
                 series_keys=np.array(sorted(row)), **fields)


if __name__ == "__main__":
    main()
