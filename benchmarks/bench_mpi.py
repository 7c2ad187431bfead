"""MPI scaling on this machine: 1 rank x T threads against R ranks x T/R threads, and the
halo (ghost count, bytes per step) against N and R.

    python benchmarks/bench_mpi.py [--n 32 48] [--steps 10] [--cores 2] [--halo-n 16 24 32]
                                   [--halo-ranks 2 3 4] [--json out.json]

Each measurement is a separate ``mpiexec -n R`` launch of this script in worker mode
(Taylor-Green, paper configuration, 2 warm-up steps, then --steps timed steps).  Prints a
table; figures are ratios measured in one run of this script.  docs/scaling.md holds the
results and the model built from them.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def worker(n, threads, steps, warmup, out):
    import numpy as np
    from sphles import Simulation, load_config
    from sphles.parallel import world
    comm = world()
    cfg = load_config(Path(__file__).resolve().parent.parent / "examples"
                      / "taylor_green_paper.toml",
                      [f"case.n={n}", f"run.threads={threads}", "run.progress_interval=1e9"])
    t0 = time.perf_counter()
    sim = Simulation(cfg)
    init = time.perf_counter() - t0
    for _ in range(warmup):
        sim.step()
    be = sim.backend
    b0 = getattr(be, "halo_bytes", 0)
    r0 = getattr(be, "halo_refreshes", 0)
    h0 = be.timings.get("halo", 0.0)
    builds0 = sim.list_builds
    comm.barrier()
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    comm.barrier()
    wall = time.perf_counter() - t0
    row = {"n_own": int(sim.n_local), "n_ghost": int(getattr(be, "n_ghost", 0)),
           "halo_bytes_per_step": (getattr(be, "halo_bytes", 0) - b0) / steps,
           "refreshes_per_step": (getattr(be, "halo_refreshes", 0) - r0) / steps,
           "halo_s_per_step": (be.timings.get("halo", 0.0) - h0) / steps,
           "build_bytes": int(getattr(be, "build_bytes", 0))}
    rows = comm.allgather(row)
    if comm.rank == 0:
        res = {"n": n, "N": int(sim.n), "ranks": comm.size, "threads": threads,
               "steps": steps, "wall_per_step": wall / steps, "init_s": init,
               "builds": sim.list_builds - builds0,
               "updates_per_s": sim.n * steps / wall, "per_rank": rows}
        Path(out).write_text(json.dumps(res))


def launch(ranks, n, threads, steps, warmup, tmp):
    out = Path(tmp) / f"r{ranks}_n{n}_t{threads}.json"
    exe = shutil.which("mpiexec", path=str(Path(sys.executable).parent)) or "mpiexec"
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads))
    cmd = [exe, "-n", str(ranks), sys.executable, __file__, "--worker", str(n), str(threads),
           str(steps), str(warmup), str(out)]
    subprocess.run(cmd, check=True, env=env)
    return json.loads(out.read_text())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[32, 48])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--halo-n", type=int, nargs="+", default=[16, 24, 32])
    ap.add_argument("--halo-ranks", type=int, nargs="+", default=[2, 3, 4])
    ap.add_argument("--json")
    ap.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        n, threads, steps, warmup, out = a.worker
        worker(int(n), int(threads), int(steps), int(warmup), out)
        return
    results = {"scaling": [], "halo": [], "cores": a.cores}
    with tempfile.TemporaryDirectory() as tmp:
        print(f"scaling at {a.cores} cores: 1 rank x {a.cores} threads vs {a.cores} ranks x 1")
        print(f"{'N':>8} {'ranks':>5} {'thr':>4} {'s/step':>8} {'M upd/s':>8} {'ghosts/own':>10}"
              f" {'halo MB/step':>12} {'halo share':>10}")
        for n in a.n:
            base = None
            for ranks, threads in ((1, a.cores), (a.cores, 1)):
                r = launch(ranks, n, threads, a.steps, 2, tmp)
                results["scaling"].append(r)
                pr = r["per_rank"]
                g = sum(p["n_ghost"] for p in pr) / max(sum(p["n_own"] for p in pr), 1)
                mb = sum(p["halo_bytes_per_step"] for p in pr) / 1e6
                share = max(p["halo_s_per_step"] for p in pr) / r["wall_per_step"]
                base = base or r["wall_per_step"]
                print(f"{n ** 3:8d} {ranks:5d} {threads:4d} {r['wall_per_step']:8.3f} "
                      f"{r['updates_per_s'] / 1e6:8.3f} {g:10.3f} {mb:12.3f} {share:10.1%}"
                      f"   speed ratio {base / r['wall_per_step']:.2f}")
        print("\nhalo against N and R (1 thread per rank, 1 timed step)")
        print(f"{'N':>8} {'ranks':>5} {'ghosts/rank':>11} {'ghost/own':>9} {'kB/step/rank':>12}")
        for n in a.halo_n:
            for ranks in a.halo_ranks:
                r = launch(ranks, n, 1, 1, 1, tmp)
                results["halo"].append(r)
                pr = r["per_rank"]
                ghosts = sum(p["n_ghost"] for p in pr) / ranks
                own = sum(p["n_own"] for p in pr) / ranks
                kb = sum(p["halo_bytes_per_step"] for p in pr) / ranks / 1e3
                print(f"{n ** 3:8d} {ranks:5d} {ghosts:11.0f} {ghosts / own:9.3f} {kb:12.1f}")
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
