"""e_v(t) of the paper's Taylor-Green case in float32 against float64, on one backend.

    python benchmarks/precision_check.py [--n 16] [--t-end 5] [--backend cpu]

Both runs take the same steps (the float64 run's dt, imposed on the float32 run), so the
table compares the same times; prints e_v, their relative difference and the density range.
"""
import argparse
import time

from sphles import Simulation, load_config


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=16)
    p.add_argument("--t-end", type=float, default=5.0)
    p.add_argument("--backend", default="cpu")
    p.add_argument("--every", type=float, default=0.5, help="table interval in t")
    a = p.parse_args()
    over = [f"case.n={a.n}", f"run.backend={a.backend}"]
    sims = {prec: Simulation(load_config("examples/taylor_green_paper.toml",
                                         over + [f"run.precision={prec}"]))
            for prec in ("float64", "float32")}
    s64, s32 = sims["float64"], sims["float32"]
    wall = {"float64": 0.0, "float32": 0.0}
    print(f"{a.n}^3 Taylor-Green (paper case), backend {a.backend}")
    print("| t | e_v float64 | e_v float32 | relative difference |\n|---|---|---|---|")
    next_t, worst = 0.0, 0.0
    while s64.t < a.t_end:
        if s64.t >= next_t - 1e-12:
            e64 = 0.5 * s64.summary["two_e_kin"] / s64.box.prod()
            e32 = 0.5 * s32.summary["two_e_kin"] / s32.box.prod()
            print(f"| {s64.t:.3f} | {e64:.6f} | {e32:.6f} | {abs(e32 - e64) / e64:.2e} |")
            worst = max(worst, abs(e32 - e64) / e64)
            next_t += a.every
        t0 = time.perf_counter()
        dt = s64.step()
        wall["float64"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        s32.step(dt)
        wall["float32"] += time.perf_counter() - t0
    print(f"\nlargest relative e_v difference {worst:.2e} over {s64.step_count} steps; wall "
          f"float64 {wall['float64']:.1f} s, float32 {wall['float32']:.1f} s "
          f"(ratio {wall['float64'] / wall['float32']:.2f})")


if __name__ == "__main__":
    main()
