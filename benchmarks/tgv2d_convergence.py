"""2-D Taylor-Green vortex against the exact Navier-Stokes solution, for each scheme.

v = V0 exp(-2 nu t) (sin x cos y, -cos x sin y) on [0, 2 pi)^2 (thin periodic z, 8 layers),
so e_v decays as exp(-4 nu t).  Prints per run: the decay rate from a fit of ln e_v over
t > t_end/10 against 4 nu, and the relative L2 velocity error at t_end (particles at their
positions against the exact field there), with the observed order between resolutions.

    python benchmarks/tgv2d_convergence.py --re 100 --n 25 50 100 --t-end 2
    python benchmarks/tgv2d_convergence.py --methods delta_plus_sph --set scheme.n_ngb=268
"""
import argparse
import math
import time

import numpy as np

from sphles import Simulation, load_config


def run(method, n, re, t_end, mach, extra):
    nu = 1.0 / re                        # V0 = 1, k = 1
    c_s = 1.0 / mach
    cfg = load_config(None, ["run.progress_interval=1e9", "case.name=taylor_green_2d",
                             f"case.n={n}", "case.layers=8", "case.velocity=1.0",
                             f"fluid.c_s={c_s}", f"fluid.p_ref={0.25 * c_s * c_s}",
                             f"fluid.eta={nu}", f'scheme.method="{method}"', *extra])
    sim = Simulation(cfg)
    vol = float(np.prod(sim.box))
    ts, es = [0.0], [0.5 * float(np.sum(sim.state.m * np.sum(sim.state.v ** 2, 1))) / vol]
    t0 = time.perf_counter()
    while sim.t < t_end - 1e-12:
        sim.step(min(sim.dt, t_end - sim.t))
        ts.append(sim.t)
        es.append(0.5 * float(np.sum(sim.state.m * np.sum(sim.state.v ** 2, 1))) / vol)
    wall = time.perf_counter() - t0
    ts, es = np.array(ts), np.array(es)
    m = ts > 0.1 * t_end
    rate = -np.polyfit(ts[m], np.log(es[m]), 1)[0] / (4.0 * nu)
    x, v = sim.state.x, sim.state.v
    a = math.exp(-2.0 * nu * sim.t)
    ue = a * np.sin(x[:, 0]) * np.cos(x[:, 1])
    ve = -a * np.cos(x[:, 0]) * np.sin(x[:, 1])
    err = math.sqrt(np.sum((v[:, 0] - ue) ** 2 + (v[:, 1] - ve) ** 2 + v[:, 2] ** 2)
                    / np.sum(ue ** 2 + ve ** 2))
    return rate, err, sim.step_count, wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", nargs="+", default=["wcmfm", "delta_plus_sph"])
    ap.add_argument("--n", nargs="+", type=int, default=[25, 50, 100])
    ap.add_argument("--re", type=float, default=100.0)
    ap.add_argument("--mach", type=float, default=0.1, help="V0 / c_s")
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--set", nargs="*", default=[], help="more config overrides")
    a = ap.parse_args(argv)
    print(f"2-D TGV, Re = {a.re:g}, Ma = {a.mach:g}, t_end = {a.t_end:g}, "
          f"overrides {a.set}")
    print("| method | n | decay rate / 4 nu - 1 | L2 velocity error | order | steps | wall s |")
    print("|---|---|---|---|---|---|---|")
    for method in a.methods:
        prev = None
        for n in a.n:
            rate, err, steps, wall = run(method, n, a.re, a.t_end, a.mach, a.set)
            order = "" if prev is None else f"{math.log(prev[1] / err) / math.log(n / prev[0]):.2f}"
            print(f"| {method} | {n} | {rate - 1.0:+.4f} | {err:.3e} | {order} | {steps} | "
                  f"{wall:.1f} |", flush=True)
            prev = (n, err)


if __name__ == "__main__":
    main()
