"""CPU speed of two revisions of sphles measured in one run (the machines are noisy, so
only ratios measured side by side mean anything).

    python benchmarks/compare_revisions.py BASE_REV [--n 32] [--rounds 3]

Checks BASE_REV out into a temporary git worktree, then alternates ``sphles bench --json``
of the base and of this working tree (ABAB...), each in its own process with its own numba
cache, and prints the medians of seconds per step and their ratio.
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


def bench(src, n, steps, out):
    env = dict(os.environ, PYTHONPATH=str(src))
    code = ("import sys; from sphles.cli import main; "
            f"sys.exit(main(['bench', '--n', '{n}', '--steps', '{steps}', '--repeats', '3', "
            f"'--json', '{out}']))")
    subprocess.run([sys.executable, "-c", code], env=env, check=True,
                   stdout=subprocess.DEVNULL, cwd=src.parent)
    case = json.loads(Path(out).read_text())["cases"][0]
    return case["seconds_per_step"], case["seconds_per_pass"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("base")
    p.add_argument("--n", type=int, default=32)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), a.base],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            res = {"base": [], "head": []}
            for r in range(a.rounds):
                for name, src in (("base", wt / "src"), ("head", ROOT / "src")):
                    sps, passes = bench(src, a.n, a.steps, Path(tmp) / f"{name}{r}.json")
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
