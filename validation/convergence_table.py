"""Convergence table of WCMFM against the pseudo-spectral reference (issue: low-Mach
dissipation; docs/results.md).

3-D: the viscous Taylor-Green vortex at Re = 100 (the paper's configuration with
fluid.eta = 0.01) at n^3 particles, e_v at t = 2, 5, 10 and the dissipation peak (time and
value of eps_t = -de_v/dt over a 0.2 window) against validation/reference/tgv_re100_n64.csv
(validation/spectral_tgv.py, converged to ~1e-4).  2-D: the decay-rate error of the 2-D
Taylor-Green vortex (exp(-4 nu t), benchmarks/viscous_limiter_2d.py's setup) at 16, 24, 32
particles per 2 pi.  Options go to every run with --set, so a variant is measured against
the paper configuration by running the script twice.

    python validation/convergence_table.py --n 16 24 32 [--set scheme.upwind_scale=0.5]
"""
from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PAPER = ROOT / "examples" / "taylor_green_paper.toml"
REFERENCE = HERE / "reference" / "tgv_re100_n64.csv"
TIMES = (2.0, 5.0, 10.0)


def reference():
    """{'t', 'e_v', 'eps'} of the spectral reference (columns t, e_v, eps; '#' header)."""
    d = np.loadtxt(REFERENCE, delimiter=",", comments="#", ndmin=2)
    return {"t": d[:, 0], "e_v": d[:, 1], "eps": d[:, 2]}


def peak(t, eps):
    """Time and value of the maximum of eps(t), refined by a parabola through the three
    samples around it."""
    i = int(np.nanargmax(eps))
    if 0 < i < len(t) - 1 and np.all(np.isfinite(eps[i - 1:i + 2])):
        c = np.polyfit(t[i - 1:i + 2], eps[i - 1:i + 2], 2)
        if c[0] < 0:
            tp = -c[1] / (2 * c[0])
            return float(tp), float(np.polyval(c, tp))
    return float(t[i]), float(eps[i])


def sphles_tgv(n, overrides, t_end=10.0):
    from sphles.config import load_config
    from sphles.io.series import read_series
    from sphles.plots import smooth_dissipation
    from sphles.runner import run
    out = ROOT / "runs" / "convergence" / (f"n{n}_" + ("_".join(overrides) or "paper")
                                           .replace('"', "").replace("=", "")
                                           .replace(".", "-").replace("/", "-"))
    cfg = load_config(PAPER, [f"case.n={n}", "fluid.eta=0.01", f"run.t_end={t_end}",
                              "run.snapshot_times=[]", "run.progress_interval=1000.0"]
                      + list(overrides))
    t0 = time.perf_counter()
    run(cfg, out, stream=io.StringIO())
    s = read_series(out / "series.csv")
    eps = smooth_dissipation(s["t"], s["e_v"], window=0.2)
    return s, eps, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[16, 24, 32])
    ap.add_argument("--n2d", type=int, nargs="+", default=[16, 24, 32])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--no-2d", action="store_true")
    a = ap.parse_args(argv)
    ref = reference()
    ref_e = [float(np.interp(t, ref["t"], ref["e_v"])) for t in TIMES]
    tp_ref, ep_ref = peak(ref["t"], ref["eps"])
    label = " ".join(a.set) or "paper configuration"
    print(f"# {label}")
    print("| n^3 | " + " | ".join(f"e_v({t:g})" for t in TIMES)
          + " | peak t | peak eps_t | wall |")
    print("|---|" + "---|" * (len(TIMES) + 3))
    print("| spectral 64^3 | " + " | ".join(f"{x:.4f}" for x in ref_e)
          + f" | {tp_ref:.2f} | {ep_ref:.5f} | |")
    for n in a.n:
        s, eps, wall = sphles_tgv(n, a.set)
        cells = []
        for t, r in zip(TIMES, ref_e):
            v = float(np.interp(t, s["t"], s["e_v"])) if s["t"][-1] >= t - 1e-9 else np.nan
            cells.append(f"{v:.4f} ({(v / r - 1) * 100:+.0f} %)")
        tp, ep = peak(s["t"], eps)
        print(f"| {n}^3 | " + " | ".join(cells) + f" | {tp:.2f} ({(tp / tp_ref - 1) * 100:+.0f} %)"
              f" | {ep:.5f} ({(ep / ep_ref - 1) * 100:+.0f} %) | {wall:.0f} s |", flush=True)
    if not a.no_2d:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from viscous_limiter_2d import decay_rate_error
        cfg_limiter = next((o.split("=", 1)[1].strip('"') for o in a.set
                            if o.startswith("scheme.viscous_limiter=")), "gizmo")
        extra = [o for o in a.set if not o.startswith("scheme.viscous_limiter=")]
        cells = [f"{100 * decay_rate_error(n, cfg_limiter, extra=extra):+.1f} %"
                 for n in a.n2d]
        print("\n| 2-D decay rate error | " + " | ".join(f"{n} per 2 pi" for n in a.n2d)
              + " |")
        print("|---|" + "---|" * len(a.n2d))
        print(f"| {label} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
