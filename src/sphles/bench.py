"""``sphles bench``: seconds per full step of the Taylor-Green vortex, with per-pass times.

A full step is everything ``Simulation.step`` does: kick, drift, neighbour-list upkeep
(amortised over the steps between rebuilds), H solve, gradients, eddy viscosity, forces,
kick and time step.  Reported per case: medians over ``repeats`` blocks of ``steps`` steps.
"""
from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import time

import numba
import numpy as np


def machine_description():
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numba": numba.__version__, "numpy": np.__version__}


def interacting_pairs(sim):
    """Ordered pairs (i, j) with r_ij < max(H_i, H_j) in the current list."""
    return sim.backend.interacting_pairs()


def simulation_bytes(sim):
    """Bytes held in the backend's per-particle arrays (fields, buffers, neighbour data)."""
    return sim.backend.array_bytes()


def device_memory(sim):
    """(bytes in use on the GPU, total) for the CUDA backend, else None.  numba keeps no
    peak counter; the figure is taken after the timed steps, when every field and the
    largest temporary buffers of the grid rebuild have been allocated."""
    if sim.backend.name != "cuda":
        return None
    from numba import cuda
    try:
        free, total = cuda.current_context().get_memory_info()
    except Exception:
        return None
    if not (np.isfinite(free) and np.isfinite(total)):
        return None                 # the simulator has no device memory to report
    return int(total - free), int(total)


def bench_case(n, n_ngb=128.0, precision="float64", threads=0, steps=5, repeats=3,
               extra=(), backend="cpu"):
    from .config import load_config
    from .integrate import Simulation
    over = [f"case.n={n}", f"scheme.n_ngb={n_ngb}", f"run.precision={precision}",
            f"run.threads={threads}", f"run.backend={backend}"] + list(extra)
    sim = Simulation(load_config(None, over))
    sim.step()                                   # compile and warm up
    blocks, passes = [], []
    for _ in range(repeats):
        sim.timings.clear()
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
        blocks.append((time.perf_counter() - t0) / steps)
        passes.append({k: v / steps for k, v in sim.timings.items()})
    sps = statistics.median(blocks)
    keys = sorted({k for p in passes for k in p})
    per_pass = {k: statistics.median(p.get(k, 0.0) for p in passes) for k in keys}
    pairs = interacting_pairs(sim)
    candidates = sim.backend.candidate_pairs()
    N = sim.n
    mem = device_memory(sim)
    return {
        "n": n, "N": N, "n_ngb": n_ngb, "precision": precision, "backend": backend,
        "gpu_memory_used_bytes": mem[0] if mem else None,
        "gpu_memory_total_bytes": mem[1] if mem else None,
        "threads": numba.get_num_threads(),
        "seconds_per_step": sps,
        "particle_updates_per_second": N / sps,
        "interacting_pairs_per_particle": pairs / N,
        "pair_evaluations_per_second": 2 * pairs / sps,   # gradient pass + force pass
        "seconds_per_pass": per_pass,
        "list_entries_per_particle": sim.pair_count / N,
        # distance checks of a pair pass per interacting pair (Verlet list entries on the
        # CPU, particles of the visited cells on the GPU)
        "candidates_per_interacting_pair": candidates / pairs if pairs else None,
        "array_bytes_per_particle": simulation_bytes(sim) / N,
        "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "step_medians_over": f"{repeats} x {steps} steps",
    }


def main(args):
    """``sphles bench``: run, print and (with --json) write the cases; exit code 0."""
    run_and_report(args)
    return 0


def run_and_report(args):
    """Run every (n, threads) case of ``args``, print the table, return the results dict."""
    results = {"machine": machine_description(), "cases": []}
    print(f"machine: {results['machine']}")
    threads = args.threads if isinstance(args.threads, list) else [args.threads]
    for n in args.n:
        for th in threads:
            r = bench_case(n, args.n_ngb, args.precision, th, args.steps, args.repeats,
                           backend=getattr(args, "backend", "cpu"))
            results["cases"].append(r)
            where = (f"{r['threads']} threads" if r["backend"] == "cpu"
                     else f"backend {r['backend']}")
            print(f"\n{n}^3 = {r['N']} particles, N_ngb = {r['n_ngb']:g}, {r['precision']}, "
                  f"{where}")
            print(f"  seconds per step        {r['seconds_per_step']:.4f}")
            print(f"  particle updates / s    {r['particle_updates_per_second'] / 1e6:.3f} M")
            print(f"  pair evaluations / s    {r['pair_evaluations_per_second'] / 1e6:.2f} M "
                  f"({r['interacting_pairs_per_particle']:.1f} interacting pairs per particle, "
                  f"2 pair passes)")
            if r["candidates_per_interacting_pair"]:
                print(f"  candidates / pair       {r['candidates_per_interacting_pair']:.2f} "
                      f"(distance checks per interacting pair)")
            for k, v in r["seconds_per_pass"].items():
                print(f"    {k:18s} {v:.4f} s  ({100 * v / r['seconds_per_step']:.0f} %)")
            print(f"  arrays                  {r['array_bytes_per_particle']:.0f} B per particle")
            print(f"  peak memory (process)   {r['peak_memory_mb']:.0f} MB")
            if r["gpu_memory_used_bytes"]:
                print(f"  GPU memory in use       {r['gpu_memory_used_bytes'] / 2**30:.2f} GiB "
                      f"of {r['gpu_memory_total_bytes'] / 2**30:.1f} "
                      f"({r['gpu_memory_used_bytes'] / r['N']:.0f} B per particle)")
    cases = results["cases"]
    for n in args.n:
        by_t = {c["threads"]: c for c in cases if c["n"] == n}
        if len(by_t) > 1:
            lo, hi = min(by_t), max(by_t)
            print(f"\n{n}^3 speed-up {lo} -> {hi} threads: "
                  f"{by_t[lo]['seconds_per_step'] / by_t[hi]['seconds_per_step']:.2f}x")
    for th in {c["threads"] for c in cases}:
        by_n = sorted((c for c in cases if c["threads"] == th), key=lambda c: c["N"])
        if len(by_n) > 1:
            a, b = by_n[0], by_n[-1]
            ratio = (b["seconds_per_step"] / b["N"]) / (a["seconds_per_step"] / a["N"])
            print(f"per-particle cost {b['n']}^3 / {a['n']}^3 ({th} threads): {ratio:.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"json: {args.json}")
    return results
