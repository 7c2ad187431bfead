"""Where the numerical dissipation of WCMFM comes from: each candidate switched or
scaled in turn over a short window, from the same state, at t = 0 and t = 2.

The viscous Taylor-Green vortex at Re = 100 (the paper's configuration with
fluid.eta = 0.01: c_s = 5, p_ref = 6.25, N_ngb = 128).  Over [t0, t0 + window] the
numerical dissipation is

    eps_num = (e_v(t0) - e_v(t0 + window)) / window - <eta <|curl v|^2>>,

the measured decay minus the physical dissipation of the particle velocity gradients
(series.csv eps_visc, averaged over the window).  The variants (docs/results.md):

- upwind_scale = 0: no velocity-jump (upwind) term in the Riemann problem's p*;
- slope_limiter_tolerance = 2 / 0: looser / stricter slope limiters;
- viscous_limiter = none: the viscous pair force unlimited;
- p_ref = 1.5 / 25: the background pressure that couples to the kernel-sum and
  face-closure errors of the particle arrangement;
- n_ngb = 200: more neighbours (smaller kernel-sum bias).

    python validation/dissipation_sources.py --n 24 --window 0.25 --out runs/dissipation
"""
from __future__ import annotations

import argparse
import io
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "taylor_green_paper.toml"

VARIANTS = {
    "baseline": [],
    "upwind_scale=0": ["scheme.upwind_scale=0.0"],
    "upwind_scale=0.5": ["scheme.upwind_scale=0.5"],
    "tolerance 2 (looser limiter)": ["scheme.slope_limiter_tolerance=2"],
    "tolerance 0 (stricter limiter)": ["scheme.slope_limiter_tolerance=0"],
    "viscous_limiter = none": ['scheme.viscous_limiter="none"'],
    "p_ref = 1.5": ["fluid.p_ref=1.5"],
    "p_ref = 25": ["fluid.p_ref=25.0"],
    "N_ngb = 200": ["scheme.n_ngb=200"],
}


def window_rates(series, t0, t1):
    """(eps_t over [t0, t1] from e_v, mean eps_visc over the window's rows)."""
    t, e = series["t"], series["e_v"]
    i0 = int(np.argmin(np.abs(t - t0)))
    i1 = int(np.argmin(np.abs(t - t1)))
    eps_t = (e[i0] - e[i1]) / (t[i1] - t[i0])
    sel = slice(i0, i1 + 1)
    w = np.diff(t[sel])
    ev = series["eps_visc"][sel]
    eps_visc = float(np.sum(0.5 * (ev[1:] + ev[:-1]) * w) / np.sum(w))
    return float(eps_t), eps_visc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=24)
    ap.add_argument("--eta", type=float, default=0.01)
    ap.add_argument("--window", type=float, default=0.25)
    ap.add_argument("--t0", type=float, nargs="+", default=[0.0, 2.0])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--out", default="runs/dissipation")
    a = ap.parse_args(argv)
    from sphles.config import load_config
    from sphles.io.series import read_series
    from sphles.runner import resume, run

    out = Path(a.out)
    base = [f"case.n={a.n}", f"fluid.eta={a.eta}", "run.snapshot_times=[]",
            "run.progress_interval=1000.0", "run.checkpoint_interval=0.0"]
    quiet = io.StringIO()
    rows = []
    for t0 in a.t0:
        start = None
        if t0 > 0:
            start = out / f"start_t{t0:g}"
            if not (start / "checkpoint.h5").exists():
                t = time.perf_counter()
                run(load_config(PAPER, base + [f"run.t_end={t0}"]), start, stream=quiet)
                print(f"# state at t = {t0:g}: {time.perf_counter() - t:.0f} s", flush=True)
        for name in a.variants:
            ov = VARIANTS[name]
            d = out / f"t{t0:g}_{name.replace(' ', '_').replace('=', '')}"
            t = time.perf_counter()
            if start is None:
                run(load_config(PAPER, base + ov + [f"run.t_end={a.window}"]), d,
                    stream=quiet)
            else:
                if d.exists():
                    shutil.rmtree(d)
                shutil.copytree(start, d)
                resume(d, ov + [f"run.t_end={t0 + a.window}"], stream=quiet)
            s = read_series(d / "series.csv")
            eps_t, eps_visc = window_rates(s, t0, t0 + a.window)
            rows.append((t0, name, eps_t, eps_visc, eps_t - eps_visc,
                         time.perf_counter() - t))
            print(f"t0 = {t0:g}  {name:32s} eps_t {eps_t:.5f}  eps_visc {eps_visc:.5f}  "
                  f"eps_num {eps_t - eps_visc:.5f}  ({rows[-1][-1]:.0f} s)", flush=True)
    print(f"\n| t0 | variant | eps_t | eps_visc | eps_num | eps_num / baseline |")
    print("|---|---|---|---|---|---|")
    for t0, name, et, ev, en, _ in rows:
        b = next(r[4] for r in rows if r[0] == t0 and r[1] == "baseline") \
            if any(r[0] == t0 and r[1] == "baseline" for r in rows) else np.nan
        print(f"| {t0:g} | {name} | {et:.5f} | {ev:.5f} | {en:.5f} | {en / b:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
