"""A roofline model of one WCMFM step on a GPU, from the kernels' own instruction counts.

    python benchmarks/performance_model.py [--n 128 256] [--rows kernel_resources.json]
                                           [--bench bench_f64.json ...]

Per pass and particle: floating-point work = (interacting pairs x the kernel's float
instructions, counted statically in its PTX by benchmarks/kernel_resources.py: every branch
counted once, so an upper bound of the executed path) + (candidates x the distance check);
memory traffic = the particle data each pass reads and writes once per particle from DRAM
(neighbour data comes from L1/L2: the particles are in cell order and each cell is read by
the threads of its neighbourhood at about the same time).  Each instruction counts 2
flops for an FMA and 1 otherwise (an approximation: the count does not tell them apart, so
it takes 1.5).  The time of a pass is max(flops / peak, bytes / bandwidth): the model says
which bound applies and its fraction of the step.  With ``--bench`` (``sphles bench --json``
of a real device) the measured seconds per step are printed beside the model.

Peaks used (vendor figures, non-tensor): H100 SXM FP64 34 TFLOP/s, FP32 67 TFLOP/s, HBM3
3.35 TB/s; RTX 4090 FP64 1.3 TFLOP/s, FP32 82.6 TFLOP/s, 1.0 TB/s.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

GPUS = {
    "H100 SXM": {"float64": 34e12, "float32": 67e12, "bandwidth": 3.35e12},
    "RTX 4090": {"float64": 1.3e12, "float32": 82.6e12, "bandwidth": 1.0e12},
}
#: Reals each pass reads + writes per particle (its own data once; fields of scheme.PASSES):
#: density x3 H ngb_factor -> H n (x1-2 iterations: 1.3); gradients x3 H rho v3 -> B6 kappa
#: grho3 gp3 J9 fce ngb; forces x3 ids H h_inv vol rho v3 B6 grho3 gp3 J9 eta m fce ->
#: force3 mdot vsig acc3 closure; per-particle passes and the kicks about 40 reals in all.
PASS_REALS = {"density": 1.3 * (5 + 2), "gradients": 8 + 24, "forces": 35 + 9, "other": 40}
#: Kernel whose instruction count stands for each pair pass.
PAIR_KERNEL = {"density": "wcmfm.density", "gradients": "wcmfm.gradients", "forces": "wcmfm.forces"}
#: Interacting pairs per particle and pair evaluation (the gather walks visit both orders),
#: candidates per interacting pair of the device walk (measured, docs/performance.md).
INTERACTING = 128.0
CANDIDATES_PER_PAIR = 2.78
DISTANCE_CHECK_OPS = 10.0      # separation (3 sub, 3 min-image compares) + r^2
FLOPS_PER_OP = 1.5
DENSITY_ITERATIONS = 1.3


def kernel_rows(path=None):
    if path:
        return json.loads(Path(path).read_text())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rows.json"
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / "kernel_resources.py"),
                        "--json", str(out), "--kernels", *PAIR_KERNEL.values()], check=True,
                       stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())


def model(rows, n, precision, gpu):
    """{pass: (flops, bytes, seconds, bound)} and the step's seconds for n^3 particles."""
    N = float(n) ** 3
    size = 8 if precision == "float64" else 4
    by = {(r["kernel"], r["precision"]): r for r in rows}
    peak = GPUS[gpu][precision]
    bw = GPUS[gpu]["bandwidth"]
    out = {}
    for p, k in PAIR_KERNEL.items():
        r = by[(k, precision)]
        ops = r["f64_ops"] + r["f32_ops"]
        evals = DENSITY_ITERATIONS if p == "density" else 1.0
        flops = N * evals * FLOPS_PER_OP * (INTERACTING * ops + INTERACTING
                                            * CANDIDATES_PER_PAIR * DISTANCE_CHECK_OPS)
        nbytes = N * PASS_REALS[p] * size
        t_f, t_m = flops / peak, nbytes / bw
        out[p] = (flops, nbytes, max(t_f, t_m), "compute" if t_f >= t_m else "memory")
    nbytes = N * PASS_REALS["other"] * size
    out["other"] = (0.0, nbytes, nbytes / bw, "memory")
    return out, sum(v[2] for v in out.values())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[128, 256])
    ap.add_argument("--rows", help="kernel_resources.py --json output (default: compile now)")
    ap.add_argument("--bench", nargs="*", default=[], help="sphles bench --json files")
    a = ap.parse_args(argv)
    rows = kernel_rows(a.rows)
    measured = {}
    for f in a.bench:
        try:
            for c in json.loads(Path(f).read_text())["cases"]:
                measured[(c["n"], c["precision"])] = c["seconds_per_step"]
        except (OSError, ValueError, KeyError):
            print(f"(no bench results in {f})")
    print("model: s per step (pass shares; the bound of the largest pass); measured where "
          "given")
    for gpu in GPUS:
        for prec in ("float64", "float32"):
            for n in a.n:
                passes, t = model(rows, n, prec, gpu)
                top = max(passes, key=lambda p: passes[p][2])
                shares = ", ".join(f"{p} {100 * v[2] / t:.0f} %" for p, v in passes.items())
                m = measured.get((n, prec)) if gpu == "H100 SXM" else None
                meas = f"   measured {m:.4f} s ({t / m:.0%} of the model's speed)" if m else ""
                print(f"{gpu:9s} {prec} {n}^3: {t:.4f} s ({shares}; {top} {passes[top][3]}-"
                      f"bound){meas}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
