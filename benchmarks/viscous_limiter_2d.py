"""The 2-D viscous Taylor-Green decay rate per viscous limiter (docs/results.md): e_v decays
as exp(-4 nu t) (k = 1); the table gives the measured rate / exact - 1 at 16, 24, 32
particles per 2 pi (nu = 0.05, V0 = 0.2, c_s = 2, p_ref = 1, 8 layers, to t = 1), the setup
of tests/test_dynamics.py.

    python benchmarks/viscous_limiter_2d.py [--n 16 24 32] [--limiters gizmo energy none]
"""
import argparse

import numpy as np

from sphles import Simulation, load_config


def decay_rate_error(n, limiter, nu=0.05, T=1.0, extra=()):
    cfg = load_config(None, ["case.name=\"taylor_green_2d\"", f"case.n={n}", "case.layers=8",
                             "case.velocity=0.2", "fluid.c_s=2.0", "fluid.p_ref=1.0",
                             f"fluid.eta={nu}", f"scheme.viscous_limiter=\"{limiter}\""]
                      + list(extra))
    sim = Simulation(cfg)
    V = float(np.prod(sim.box))
    ts, es = [], []
    while True:
        ts.append(sim.t)
        es.append(0.5 * sim.summary["two_e_kin"] / V)
        if sim.t >= T - 1e-12:
            break
        sim.step(min(sim.dt, T - sim.t))
    ts, es = np.array(ts), np.array(es)
    m = ts > 0.1
    return -np.polyfit(ts[m], np.log(es[m]), 1)[0] / (4 * nu) - 1.0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="+", default=[16, 24, 32])
    p.add_argument("--limiters", nargs="+", default=["gizmo", "energy", "none"])
    a = p.parse_args()
    print("| viscous_limiter | " + " | ".join(f"{n} per 2 pi" for n in a.n) + " |")
    print("|---|" + "---|" * len(a.n))
    for lim in a.limiters:
        cells = [f"{100 * decay_rate_error(n, lim):+.1f} %" for n in a.n]
        print(f"| {lim} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
