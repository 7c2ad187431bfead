"""sphles' passes on another code's particles: read an HDF5 snapshot in the GIZMO/GADGET
layout (GIZMO's own, e.g. its t = 0 output with OUTPUT_ACCELERATION, or sphles'), evaluate
sphles once at those positions, velocities and masses (case.name = "snapshot", the file's
SmoothingLength as the start of the H solve), and compare particle by particle (matched by
ParticleIDs) what the file holds: SmoothingLength, Density, Pressure and Acceleration.

This is the per-particle test the GIZMO-parity study asks for (docs/results.md, "GIZMO parity
with the perturbed ensembles"): if the forces on GIZMO's own particles agree, the residual is
in the time integration; if not, the passes that differ can be found on one state.

    python benchmarks/gizmo_snapshot_compare.py SNAPSHOT.hdf5 --set fluid.p_ref=25.0 ...

The overrides must give sphles the run's physics (the EOS and viscosity of the GIZMO pair:
benchmarks/gizmo_compare.py PAIRS).  An acceleration evaluated at a synchronisation point
after t = 0 used the code's predicted velocity there, not the snapshot's: compare t = 0
snapshots, or expect differences of order dt |da/dt|.
"""
import argparse
import sys

import h5py
import numpy as np

from sphles import load_config
from sphles.physics.eos import barotropic_pressure
from sphles.runner import make_simulation

#: datasets compared, with the sphles field each one is
FIELDS = {"SmoothingLength": "H", "Density": "rho", "Acceleration": "acc"}


def _relative(a, b):
    """Per-particle |a - b| / |b| (vectors: over the rms magnitude of b)."""
    if a.ndim == 2:
        scale = float(np.sqrt(np.mean(np.sum(b * b, axis=1))))
        return np.sqrt(np.sum((a - b) ** 2, axis=1)) / scale
    return np.abs(a - b) / np.abs(b)


def compare(path, overrides=(), base="examples/taylor_green_paper.toml"):
    """{dataset: {'median', 'p99', 'max', ...}} of sphles' values against the file's on the
    particles of ``path``; Acceleration also gets the systematic part: the ratio of the
    projections sum a_sphles . a_file / sum |a_file|^2."""
    cfg = load_config(base, ["case.name=snapshot", f'case.file="{path}"',
                             "run.snapshot_times=[]", "run.checkpoint_interval=0",
                             "run.progress_interval=1e9", *overrides])
    sim = make_simulation(cfg)
    with h5py.File(path, "r") as h:
        g = h["PartType0"]
        ids = g["ParticleIDs"][()].astype(np.int64)
        ref = {k: g[k][()].astype(np.float64) for k in FIELDS if k in g}
        if "Pressure" in g:
            ref["Pressure"] = g["Pressure"][()].astype(np.float64)
    order = np.argsort(ids)
    mine = sim.state.ids.astype(np.int64)
    if not np.array_equal(np.sort(mine), ids[order]):
        raise ValueError(f"{path}: the particles sphles read are not the file's")
    at = np.argsort(mine)
    out = {}
    for k, arr in ref.items():
        if k == "Pressure":
            fl = cfg.fluid
            ours = barotropic_pressure(sim.host("rho")[0][at], fl.rho_ref, fl.p_ref, fl.c_s,
                                       fl.gamma)
        else:
            ours = sim.host(FIELDS[k])[0][at]
        theirs = arr[order]
        d = _relative(ours, theirs)
        out[k] = {"median": float(np.median(d)), "p99": float(np.percentile(d, 99)),
                  "max": float(np.max(d))}
        if k == "Acceleration":
            out[k]["projection"] = float(np.sum(ours * theirs) / np.sum(theirs * theirs))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("snapshot")
    p.add_argument("--set", action="append", default=[], help="config override")
    p.add_argument("--config", default="examples/taylor_green_paper.toml")
    a = p.parse_args()
    res = compare(a.snapshot, a.set, a.config)
    if not res:
        sys.exit(f"{a.snapshot}: none of {', '.join(FIELDS)} or Pressure to compare")
    print("| dataset | median | 99th percentile | max | sum a.a_file / sum a_file^2 |")
    print("|---|---|---|---|---|")
    for k, s in res.items():
        proj = f"{s['projection']:.6f}" if "projection" in s else ""
        print(f"| {k} | {s['median']:.3e} | {s['p99']:.3e} | {s['max']:.3e} | {proj} |")


if __name__ == "__main__":
    main()
