"""CPU speed of two revisions of sphles measured in one run (the machines are noisy, so
only ratios measured side by side mean anything).

    python benchmarks/compare_revisions.py BASE_REV [--n 32] [--rounds 3] [--in-process]

Checks BASE_REV out into a temporary git worktree, then alternates the measurement of
``sphles bench`` (median seconds per step of 3 blocks; ``--set`` overrides the
configuration) for the base and for this working tree (ABAB...), each in its own process
with its own numba cache, and prints the medians of seconds per step and their ratio.

``--in-process`` imports the base revision as a second package (``sphles_base``: the
package uses relative imports only) into the same process as this tree, builds the same
Taylor-Green case with both and alternates single steps (base, head, head, base, ...):
the per-step and per-pass ratios then see the same machine state, which matters on shared
2-vCPU machines whose speed drifts by up to 1.6x between processes.  Both run their own
default configuration, as ``sphles bench`` does (the Taylor-Green case of ``--n``).
Printed: medians of
the paired per-step ratios head/base and of each pass's (a pass's over the steps that ran
it: ``neighbours`` over those with a list build), and the ratio of the total times, which
counts the list builds that the median step does not have.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


_BENCH = """
import json, statistics, sys, time
from sphles import load_config
from sphles.integrate import Simulation
sim = Simulation(load_config(None, {over!r}))
sim.step()
blocks, passes = [], []
for _ in range(3):
    sim.timings.clear()
    t0 = time.perf_counter()
    for _ in range({steps}):
        sim.step()
    blocks.append((time.perf_counter() - t0) / {steps})
    passes.append({{k: v / {steps} for k, v in sim.timings.items()}})
keys = sorted({{k for p in passes for k in p}})
json.dump({{"cases": [{{"seconds_per_step": statistics.median(blocks),
            "seconds_per_pass": {{k: statistics.median(p.get(k, 0.0) for p in passes)
                                 for k in keys}}}}]}}, open({out!r}, "w"))
"""


def bench(src, n, steps, out, overrides=()):
    """Median seconds per step (3 blocks of ``steps``) of the Taylor-Green case of ``n`` in
    a process of its own, the revision at ``src`` (``sphles bench``'s measurement; with
    ``overrides``, the configuration overrides)."""
    env = dict(os.environ, PYTHONPATH=str(src))
    over = [f"case.n={n}", *overrides]
    subprocess.run([sys.executable, "-c", _BENCH.format(over=over, steps=steps, out=str(out))],
                   env=env, check=True, stdout=subprocess.DEVNULL, cwd=src.parent)
    case = json.loads(Path(out).read_text())["cases"][0]
    return case["seconds_per_step"], case["seconds_per_pass"]


def in_process(base_src, n, rounds, steps, threads, overrides=()):
    """Alternate single steps of the base revision (imported as ``sphles_base``) and of this
    tree in one process; returns {name: [per-step seconds]} and per-pass lists."""
    import importlib
    import shutil
    import tempfile
    import time
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(base_src / "sphles", Path(tmp) / "sphles_base")
        sys.path.insert(0, tmp)
        sys.path.insert(1, str(ROOT / "src"))
        sims = {}
        for name in ("sphles_base", "sphles"):
            cfgm = importlib.import_module(name + ".config")
            integ = importlib.import_module(name + ".integrate")
            # each revision's own defaults, as `sphles bench` (the subprocess mode) runs
            cfg = cfgm.load_config(None, [f"case.n={n}", f"run.threads={threads}",
                                          *overrides])
            sims[name] = integ.Simulation(cfg)
            sims[name].step()                       # compile and warm up
        steps_t = {k: [] for k in sims}
        passes = {k: [] for k in sims}
        order = ("sphles_base", "sphles")
        for r in range(rounds * steps):
            for k in (order if r % 2 == 0 else order[::-1]):
                s = sims[k]
                s.timings.clear()
                t0 = time.perf_counter()
                s.step()
                steps_t[k].append(time.perf_counter() - t0)
                passes[k].append(dict(s.timings))
    return steps_t, passes


def main():
    p = argparse.ArgumentParser()
    p.add_argument("base")
    p.add_argument("--n", type=int, default=32)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=0, help="threads (in-process; 0: all)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="a configuration override for both revisions (e.g. "
                        "scheme.method=\"delta_plus_sph\"), repeatable")
    p.add_argument("--in-process", action="store_true",
                   help="both revisions in one process, single steps alternated")
    a = p.parse_args()
    if a.in_process:
        with tempfile.TemporaryDirectory() as tmp:
            wt = Path(tmp) / "base"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt),
                            a.base], check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            try:
                st, ps = in_process(wt / "src", a.n, a.rounds, a.steps, a.threads,
                                    a.set)
            finally:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(wt)], check=False)
        b, h = st["sphles_base"], st["sphles"]
        ratio = statistics.median(y / x for x, y in zip(b, h))
        print(f"{a.n}^3, {len(b)} steps each, alternated in one process: base {a.base} "
              f"median {statistics.median(b):.4f} s/step, head {statistics.median(h):.4f}; "
              f"head/base = {ratio:.3f} (median of paired ratios)")
        # the median is a step without a neighbour-list build; the totals include them
        print(f"  total time head/base = {sum(h) / sum(b):.3f} (list builds included: "
              f"{sum(1 for x in ps['sphles_base'] if x.get('neighbours'))} steps of the base "
              f"with one)")
        for k in sorted({k for d in ps["sphles"] for k in d}):
            pr = [y.get(k, 0.0) / x[k] for x, y in zip(ps["sphles_base"], ps["sphles"])
                  if x.get(k)]
            if pr:
                print(f"  {k:18s} head/base = {statistics.median(pr):.3f}  (base median "
                      f"{statistics.median(x.get(k, 0.0) for x in ps['sphles_base']):.4f} s)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), a.base],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            res = {"base": [], "head": []}
            for r in range(a.rounds):
                for name, src in (("base", wt / "src"), ("head", ROOT / "src")):
                    sps, passes = bench(src, a.n, a.steps, Path(tmp) / f"{name}{r}.json",
                                        a.set)
                    res[name].append(sps)
                    print(f"round {r}: {name} {sps:.4f} s/step  "
                          + "  ".join(f"{k} {v:.4f}" for k, v in sorted(passes.items())),
                          flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           check=False)
    b, h = statistics.median(res["base"]), statistics.median(res["head"])
    print(f"\n{a.n}^3: base {a.base} {b:.4f} s/step, head {h:.4f} s/step, "
          f"head/base = {h / b:.3f}")


if __name__ == "__main__":
    main()
