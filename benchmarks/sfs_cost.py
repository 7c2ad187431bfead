"""The cost of each SFS model's step against the same scheme's step without a model
(issue 46's target: at most 1.5x at 32^3), measured side by side in one process.

    python benchmarks/sfs_cost.py [--n 32] [--steps 5] [--rounds 3] [--threads 2]
        [--schemes wcmfm delta_plus_sph] [--models sigma high_pass_sigma ...]

For each scheme: one simulation without a model and one per model, all of the paper's
Taylor-Green case at t = 0, stepped with the same dt; the rounds alternate (each simulation
takes ``--steps`` steps per round), so every ratio compares the same machine state.  Printed:
the median seconds per step of each and its ratio to the run without a model, and the
model's own passes' share (``timings['sfs']``).
"""
from __future__ import annotations

import argparse
import statistics
import time

from sphles import Simulation, load_config

MODELS = ("sigma", "high_pass_sigma", "noise_drag", "lagrangian_dynamic", "delta_les")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--schemes", nargs="*", default=["wcmfm", "delta_plus_sph"])
    ap.add_argument("--models", nargs="*", default=list(MODELS))
    a = ap.parse_args(argv)
    for scheme in a.schemes:
        names = ["none"] + [m for m in a.models
                            if not (m == "delta_les" and scheme != "delta_plus_sph")]
        sims = {}
        for m in names:
            f = 0.25 if m == "delta_les" else (0.0 if m == "none" else 1.0)
            cfg = load_config("examples/taylor_green_paper.toml", [
                f"case.n={a.n}", f"scheme.method={scheme}", f"sfs.model={m}",
                f"sfs.filter_width={f}", f"run.threads={a.threads}",
                "run.progress_interval=1e9"])
            sims[m] = Simulation(cfg)
            sims[m].step()                      # compile
        times = {m: [] for m in names}
        sfs0 = {m: sims[m].timings.get("sfs", 0.0) for m in names}
        for _ in range(a.rounds):
            for m in names:
                sim = sims[m]
                for _ in range(a.steps):
                    t0 = time.perf_counter()
                    sim.step()
                    times[m].append(time.perf_counter() - t0)
        base = statistics.median(times["none"])
        print(f"{scheme} {a.n}^3, {a.threads} threads: without a model {base:.3f} s / step")
        for m in names[1:]:
            t = statistics.median(times[m])
            share = (sims[m].timings.get("sfs", 0.0) - sfs0[m]) / len(times[m])
            print(f"  {m:20s} {t:.3f} s / step   ratio {t / base:.3f}   its passes "
                  f"{share:.3f} s / step")


if __name__ == "__main__":
    main()
