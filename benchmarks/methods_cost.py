"""Step cost of delta+-SPH against WCMFM on the same particles, alternated in one process.

    python benchmarks/methods_cost.py --n 32 --steps 10

Both start from the paper configuration's Taylor-Green vortex (Re = 1e4; --set adds
overrides to both); after a warm-up step each, single steps alternate and the medians of
the step time and of each pass's time are printed, with the ratio of the step medians (the
machines are noisy: compare within one run only).  The median is a step without a
neighbour-list build (the paper case rebuilds every ~3 steps); the means, also printed with
the builds and their time per step, are what a run costs: take enough steps (>= 20) for
them.
"""
import argparse
import time

import numpy as np

from sphles import Simulation, load_config


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--set", nargs="*", default=[])
    a = ap.parse_args(argv)
    over = [f"case.n={a.n}", "run.progress_interval=1e9"] + a.set
    sims = {m: Simulation(load_config("examples/taylor_green_paper.toml",
                                      over + [f'scheme.method="{m}"']))
            for m in ("wcmfm", "delta_plus_sph")}
    times = {m: [] for m in sims}
    passes = {m: {} for m in sims}
    for m, s in sims.items():
        s.step()
    builds_before = {m: s.backend.list_builds for m, s in sims.items()}
    for _ in range(a.steps):
        for m, s in sims.items():
            before = dict(s.timings)
            t0 = time.perf_counter()
            s.step()
            times[m].append(time.perf_counter() - t0)
            for k, v in s.timings.items():
                passes[m].setdefault(k, []).append(v - before.get(k, 0.0))
    builds_after = {m: s.backend.list_builds for m, s in sims.items()}
    med = {m: float(np.median(t)) for m, t in times.items()}
    mean = {m: float(np.mean(t)) for m, t in times.items()}
    print(f"{a.n}^3, {a.steps} steps each, alternated; dt: wcmfm {sims['wcmfm'].dt:.4g}, "
          f"delta_plus_sph {sims['delta_plus_sph'].dt:.4g}")
    for m, s in sims.items():
        parts = "  ".join(f"{k} {np.median(v):.4f}" for k, v in sorted(passes[m].items()))
        builds = builds_after[m] - builds_before[m]
        print(f"  {m:15s} median {med[m]:.4f} s/step  ({parts})")
        print(f"  {'':15s} mean   {mean[m]:.4f} s/step  (neighbour-list builds: {builds} in "
              f"{a.steps} steps, {np.sum(passes[m].get('neighbours', 0.0)) / a.steps:.4f} "
              f"s/step)")
    print(f"delta_plus_sph / wcmfm = {med['delta_plus_sph'] / med['wcmfm']:.3f} per step "
          f"(medians: a step without a list build), "
          f"{mean['delta_plus_sph'] / mean['wcmfm']:.3f} (means: list builds included)")


if __name__ == "__main__":
    main()
