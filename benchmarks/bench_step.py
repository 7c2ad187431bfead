"""Throughput of one full WCMFM step on the 32^3 Taylor-Green vortex (N_ngb = 128, float64).

Prints seconds per step, particle updates/s, pair evaluations/s and the time per pass, and
compares with GIZMO's MFM (about 1.3 s per step for this case on a 2-core machine of this kind,
2 MPI ranks, double precision; figure from the project's measurement, not re-run here).

    python benchmarks/bench_step.py [--n 32 64] [--threads 2] [--json out.json]
"""
import argparse
import sys

from sphles.bench import run_and_report

GIZMO_SECONDS_PER_STEP_32 = 1.3

if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, nargs="+", default=[32])
    p.add_argument("--n-ngb", type=float, default=128.0)
    p.add_argument("--precision", default="float64")
    p.add_argument("--threads", type=int, nargs="+", default=[0])
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json")
    args = p.parse_args()
    results = run_and_report(args)
    ours = [c for c in results["cases"] if c["n"] == 32]
    if ours:
        r = max(ours, key=lambda c: c["threads"])   # the measured case, not a rerun
        print(f"\nGIZMO MFM 32^3: {GIZMO_SECONDS_PER_STEP_32} s/step -> sphles "
              f"({r['threads']} threads) is "
              f"{GIZMO_SECONDS_PER_STEP_32 / r['seconds_per_step']:.2f}x faster")
    sys.exit(0)
