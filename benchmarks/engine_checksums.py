"""Checksums of short runs on every backend: what a change that must not move results is held to.

    python benchmarks/engine_checksums.py [--src SRC] [--backends cpu cuda mpi2]
        [--cases wcmfm delta_plus ...] [--n 16] [--steps 30] [--json out.json]

Runs ``sphles run`` (from ``--src``, default this tree's ``src``: point it at a worktree of
another revision to compare) for each case and backend: ``cpu``; ``cuda`` under numba's CUDA
simulator (``NUMBA_ENABLE_CUDASIM=1``, or the real device with ``--real-gpu``); ``mpi2``: the
CPU backend on two MPI ranks, one thread each.  Printed per run: the SHA-256 of series.csv
(every column in full precision), of the final particle state (positions, velocities,
masses, H ordered by id), of every dataset of the final snapshot (accelerations, density,
gradients, ... ordered by id) and the last row's e_v, so two revisions compare bit for bit
and, where they differ, by how much.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: name -> configuration overrides (the Taylor-Green default case of each)
CASES = {
    "wcmfm": [],
    "delta_plus": ['scheme.method="delta_plus_sph"'],
    # noise mitigation: shifting (closure law, linear remap) and density diffusion
    "wcmfm_noise": ['scheme.shifting="closure"', "scheme.density_diffusion=0.1",
                    'scheme.viscous_limiter="gizmo"', 'scheme.viscosity_average="harmonic"'],
    # the gather form of the shifting pass (a law that sums over the neighbours)
    "wcmfm_lind": ['scheme.shifting="lind"'],
    "wcmfm_eulerian": ['scheme.frame="eulerian"'],
    "wcmfm_sigma": ['sfs.model="sigma"', "sfs.filter_width=1.0"],
    "delta_plus_sigma": ['scheme.method="delta_plus_sph"', 'sfs.model="sigma"',
                         "sfs.filter_width=1.0"],
}


def run_case(src, case, backend, n, steps, workdir, real_gpu=False):
    out = Path(workdir) / f"{case}_{backend}"
    over = CASES[case] + [f"case.n={n}", f"run.max_steps={steps}", "run.t_end=100.0",
                          "run.snapshot_times=[]", "run.progress_interval=1000.0"]
    env = dict(os.environ, PYTHONPATH=str(src), OMP_NUM_THREADS="1")
    env.pop("SPHLES_SPECIALISE", None)
    cmd = [sys.executable, "-m", "sphles.cli", "run", "-o", str(out), "--no-plot", "--force"]
    if backend == "cuda":
        env["NUMBA_ENABLE_CUDASIM"] = "0" if real_gpu else "1"
        over.append('run.backend="cuda"')
    elif backend == "mpi2":
        mpiexec = shutil.which("mpiexec", path=str(Path(sys.executable).parent)) or "mpiexec"
        cmd = [mpiexec, "-n", "2"] + cmd
        over.append("run.threads=1")
    for o in over:
        cmd += ["--set", o]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=workdir)
    if r.returncode != 0:
        raise RuntimeError(f"{case} {backend}: exit {r.returncode}\n{r.stderr[-3000:]}")
    return out


def digest(run_dir):
    """(sha256 of series.csv, of the final state by id, of every dataset of the final
    snapshot by id, last e_v, rows)."""
    import h5py
    import numpy as np
    series = (run_dir / "series.csv").read_bytes()
    rows = list(csv.DictReader(series.decode().splitlines()))
    ev = rows[-1].get("e_v") or rows[-1].get("ev") or ""
    snaps = sorted(run_dir.glob("snapshot_*.h5"))
    h, every = hashlib.sha256(), hashlib.sha256()
    if snaps:
        with h5py.File(snaps[-1], "r") as f:
            p = f["PartType0"]
            o = np.argsort(p["ParticleIDs"][...])
            for k in ("Coordinates", "Velocities", "Masses", "SmoothingLength"):
                h.update(np.ascontiguousarray(p[k][...][o]).tobytes())
            for k in sorted(p):
                every.update(k.encode() + np.ascontiguousarray(p[k][...][o]).tobytes())
    return (hashlib.sha256(series).hexdigest()[:16], h.hexdigest()[:16],
            every.hexdigest()[:16], ev, len(rows))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--src", default=str(ROOT / "src"), help="the package's source directory")
    p.add_argument("--backends", nargs="*", default=["cpu", "mpi2", "cuda"])
    p.add_argument("--cases", nargs="*", default=list(CASES))
    p.add_argument("--n", type=int, default=16)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--real-gpu", action="store_true", help="cuda on the device, not simulated")
    p.add_argument("--json", help="append the rows to this JSON file")
    a = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for backend in a.backends:
            for case in a.cases:
                d = run_case(Path(a.src).resolve(), case, backend, a.n, a.steps, tmp,
                             a.real_gpu)
                s, st, snap, ev, nrow = digest(d)
                row = {"case": case, "backend": backend, "n": a.n, "steps": a.steps,
                       "series": s, "state": st, "snapshot": snap, "e_v": ev, "rows": nrow}
                rows.append(row)
                print(f"{case:16s} {backend:5s} series {s} state {st} snapshot {snap} "
                      f"rows {nrow} e_v(last) {ev}", flush=True)
    if a.json:
        path = Path(a.json)
        old = json.loads(path.read_text()) if path.exists() else []
        path.write_text(json.dumps(old + rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
