"""Device checks of the CUDA backend against the CPU backend (run by gpu_check.sh).

    python benchmarks/gpu_check.py compare --n 32 --steps 20 [--json out.json]
    python benchmarks/gpu_check.py series --n 128 --seconds 120 --cpu-steps 10 [--json ...]

``compare``: the same case on both backends for ``steps`` steps; the largest relative
difference of every field (matched by particle id), and the time per step of each.
``series``: the GPU runs for about ``seconds`` of wall time; the CPU runs ``cpu-steps``
steps; their series (e_v, eps_visc, rho range, dt) are compared at equal steps.
"""
import argparse
import json
import time

import numpy as np

from sphles import Simulation, load_config
from sphles.diagnostics.energy import series_row

FIELDS = ("rho", "vol", "kappa", "B", "grad_rho", "grad_p", "J", "eta_sfs", "vsig")


def make(n, backend, extra=()):
    return Simulation(load_config("examples/taylor_green_paper.toml",
                                  [f"case.n={n}", f"run.backend={backend}"] + list(extra)))


def field_differences(a, b):
    ia, ib = np.argsort(a.state.ids), np.argsort(b.state.ids)
    pairs = [(k, getattr(a.state, k)[ia], getattr(b.state, k)[ib]) for k in ("x", "v", "H")]
    pairs += [(k, a.fields[k][ia], b.fields[k][ib]) for k in FIELDS]
    pairs += [("acc", a.acc[ia], b.acc[ib])]
    out = {}
    for k, A, B in pairs:
        s = float(np.max(np.abs(A)))
        out[k] = float(np.max(np.abs(A - B))) / s if s > 0 else float(np.max(np.abs(A - B)))
    return out


def timed_steps(sim, steps):
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return (time.perf_counter() - t0) / max(steps, 1)


def compare(a):
    cpu, gpu = make(a.n, "cpu", a.set), make(a.n, "cuda", a.set)
    t_cpu, t_gpu = timed_steps(cpu, a.steps), timed_steps(gpu, a.steps)
    d = field_differences(cpu, gpu)
    print(f"{a.n}^3, {a.steps} steps: s/step CPU {t_cpu:.4f}, GPU {t_gpu:.4f} (incl. first-call "
          f"compilation); t = {cpu.t:.6g} / {gpu.t:.6g}")
    for k, v in d.items():
        print(f"  {k:9s} max rel. difference {v:.3e}")
    worst = max(d.values())
    print(f"worst field difference after {a.steps} steps: {worst:.3e} "
          f"({'OK' if worst <= a.tol else 'ABOVE'} tolerance {a.tol:g})")
    return {"n": a.n, "steps": a.steps, "cpu_s_per_step": t_cpu, "gpu_s_per_step": t_gpu,
            "differences": d, "worst": worst}


def series(a):
    gpu = make(a.n, "cuda", a.set)
    rows_gpu = [series_row(gpu)]
    gpu.step()                                   # compile outside the timing
    rows_gpu.append(series_row(gpu))
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < a.seconds:
        gpu.step()
        rows_gpu.append(series_row(gpu))
    t_gpu = (time.perf_counter() - t0) / max(len(rows_gpu) - 2, 1)
    print(f"GPU {a.n}^3: {len(rows_gpu) - 1} steps to t = {gpu.t:.4f}, {t_gpu:.4f} s/step "
          f"-> t = 20 in about {20.0 / max(gpu.t, 1e-12) * t_gpu * (len(rows_gpu) - 1) / 60:.1f} min")
    cpu = make(a.n, "cpu", a.set + [f"run.threads={a.threads}"])
    rows_cpu = [series_row(cpu)]
    t0 = time.perf_counter()
    for _ in range(min(a.cpu_steps, len(rows_gpu) - 1)):
        cpu.step()
        rows_cpu.append(series_row(cpu))
    t_cpu = (time.perf_counter() - t0) / max(len(rows_cpu) - 1, 1)
    print(f"CPU {a.n}^3: {len(rows_cpu) - 1} steps, {t_cpu:.3f} s/step; GPU/CPU speed "
          f"{t_cpu / t_gpu:.1f}x")
    worst = {}
    for rc, rg in zip(rows_cpu, rows_gpu):
        for k in ("e_v", "eps_visc", "rho_min", "rho_max", "dt", "t"):
            s = max(abs(rc[k]), 1e-300)
            worst[k] = max(worst.get(k, 0.0), abs(rc[k] - rg[k]) / s)
    print("largest relative series difference at equal steps: "
          + ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
    ev = [(r["t"], r["e_v"]) for r in rows_gpu[:: max(1, len(rows_gpu) // 10)]]
    print("GPU e_v(t): " + ", ".join(f"{t:.3f}: {e:.6f}" for t, e in ev))
    return {"n": a.n, "gpu_steps": len(rows_gpu) - 1, "gpu_s_per_step": t_gpu,
            "cpu_steps": len(rows_cpu) - 1, "cpu_s_per_step": t_cpu, "series_worst": worst,
            "gpu_series": rows_gpu, "t_reached": gpu.t}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("what", choices=("compare", "series"))
    p.add_argument("--n", type=int, default=32)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--seconds", type=float, default=120.0)
    p.add_argument("--cpu-steps", type=int, default=10)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--tol", type=float, default=1e-10)
    p.add_argument("--set", action="append", default=[], help="configuration override")
    p.add_argument("--json")
    a = p.parse_args()
    res = compare(a) if a.what == "compare" else series(a)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
