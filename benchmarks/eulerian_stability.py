"""Linear stability of the Eulerian frame's kick-kick on m and P = m v, with and without
density diffusion (docs/noise_mitigation.md, "The Eulerian frame with density diffusion").

A fluid at rest on a periodic lattice (the paper's c_s = 5, p_ref = 6.25) gets random mass
noise of 1e-9; it is stepped at a fixed dt = f x the run's own step, and the growth per step
of the noise's acoustic energy, sqrt(mean(c^2 (dm/m)^2 + |v|^2)), over the last third of the
steps says whether the step is stable.  ``--bisect`` finds the critical f for each delta;
``--rest-step`` measures against the plain Courant step of the fluid at rest (C dx / c, what
the scheme used before its diffusion limit) instead of the run's own step.

    python benchmarks/eulerian_stability.py --bisect --rest-step      # the table of the docs
    python benchmarks/eulerian_stability.py --delta 0.1 0.2 --f 1.0  # at the run's own step
"""
import argparse
import math

import numpy as np

from sphles import Simulation, load_config
from sphles.cases import make_initial_state


def growth(delta, f, n=12, steps=60, rest_step=False, extra=()):
    """(growth per step, dt) of the noise at dt = f x (the run's step, or C dx / c)."""
    over = ["case.name=uniform", f"case.n={n}", "scheme.frame=eulerian", "fluid.c_s=5.0",
            "fluid.p_ref=6.25", "fluid.eta=1e-4", f"scheme.density_diffusion={delta}",
            "run.progress_interval=1e9", *extra]
    cfg = load_config(None, over)
    st = make_initial_state(cfg)
    st.m[:] *= 1.0 + 1e-9 * np.random.default_rng(1).standard_normal(st.n)
    sim = Simulation(cfg, state=st)
    c = cfg.fluid.c_s
    base = cfg.scheme.courant * float(np.mean(sim.host("vol")[0])) ** (1.0 / 3.0) / c \
        if rest_step else sim.dt
    dt = f * base
    amp = []
    for _ in range(steps):
        sim.step(dt)
        m, v = sim.state.m, sim.state.v
        amp.append(math.sqrt(np.mean(c * c * ((m - m.mean()) / m.mean()) ** 2
                                     + np.sum(v * v, axis=1))))
    k = steps // 3
    g = (amp[-1] / amp[-1 - k]) ** (1.0 / k)
    return (g if math.isfinite(g) else math.inf), dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--delta", nargs="+", type=float, default=[0.0, 0.02, 0.05, 0.1, 0.2])
    ap.add_argument("--f", nargs="+", type=float, default=[0.8, 1.0, 1.2])
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--bisect", action="store_true", help="the critical f of each delta")
    ap.add_argument("--rest-step", action="store_true",
                    help="f in units of C dx / c (the plain Courant step at rest)")
    ap.add_argument("--set", nargs="*", default=[], help="more config overrides")
    a = ap.parse_args(argv)
    unit = "C dx/c" if a.rest_step else "the run's step"
    if a.bisect:
        print(f"| delta | critical dt / ({unit}) | critical C = c dt/dx |")
        print("|---|---|---|")
        for d in a.delta:
            lo, hi = 0.3, 1.5
            for _ in range(7):
                mid = 0.5 * (lo + hi)
                g, dt = growth(d, mid, a.n, rest_step=a.rest_step, extra=a.set)
                lo, hi = (mid, hi) if g < 1.0 else (lo, mid)
            scale = 0.4 if a.rest_step else float("nan")
            print(f"| {d:g} | {lo:.3f}-{hi:.3f} | {scale * lo:.3f}-{scale * hi:.3f} |",
                  flush=True)
        return
    print(f"| delta | dt / ({unit}) | dt | growth of the noise per step |")
    print("|---|---|---|---|")
    for d in a.delta:
        for f in a.f:
            g, dt = growth(d, f, a.n, rest_step=a.rest_step, extra=a.set)
            print(f"| {d:g} | {f:g} | {dt:.5f} | {g:.4f} |", flush=True)


if __name__ == "__main__":
    main()
