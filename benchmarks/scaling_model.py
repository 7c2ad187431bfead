"""The communication model of docs/scaling.md, from the measurements of bench_mpi.py.

    python benchmarks/scaling_model.py [docs/bench_mpi.json]

Measured inputs (from the JSON): bytes per ghost per step, the ghost shell thickness (2-rank
slabs of the largest halo run), the compute rate per thread, and the redundant pair work per
unit ghost share (2 ranks against 1 rank at the smallest N of the scaling runs).  Assumed:
compact domains (cubes of n_r particles), 12.5 GB/s per node, 2 us latency per rank and
exchange, 3 exchanges per step, one rank of 16 threads per node.  Prints a markdown table.
"""
import json
import sys
from pathlib import Path

BANDWIDTH = 12.5e9      # bytes/s per node (100 Gb/s InfiniBand)
LATENCY = 2e-6          # s per peer and exchange
EXCHANGES = 3           # halo refreshes per step
THREADS = 16            # threads per rank (one rank per node)


def measured(path):
    d = json.loads(Path(path).read_text())
    halo2 = [r for r in d["halo"] if r["ranks"] == 2]
    big = max(halo2, key=lambda r: r["N"])
    pr = big["per_rank"]
    ghosts = sum(p["n_ghost"] for p in pr)
    bytes_per_ghost = sum(p["halo_bytes_per_step"] for p in pr) / ghosts
    side = round(big["N"] ** (1 / 3))
    shell = ghosts / 2 / (2 * side * side)          # 2 ranks: slabs with two faces each
    sc = d["scaling"]
    rate = max(r["updates_per_s"] / (r["ranks"] * r["threads"]) for r in sc)
    n_small = min(r["n"] for r in sc)
    one = next(r for r in sc if r["n"] == n_small and r["ranks"] == 1)
    two = next(r for r in sc if r["n"] == n_small and r["ranks"] == 2)
    share = sum(p["n_ghost"] for p in two["per_rank"]) / sum(p["n_own"] for p in two["per_rank"])
    extra = max(two["wall_per_step"] / one["wall_per_step"] - 1.0, 0.0) / share
    return bytes_per_ghost, shell, rate, extra


def table(path):
    bpg, shell, rate, extra = measured(path)
    lines = [f"Measured: {bpg:.0f} B per ghost per step, shell {shell:.1f} dx, "
             f"{rate / 1e3:.1f} k particle updates/s per thread, redundant work "
             f"{extra:.3f} per unit ghost share.", "",
             "| N | ranks | particles / rank | ghosts / owned | MB / step / rank | compute s "
             "/ step | exchange s / step | communication share | redundant pair work |",
             "|---|---|---|---|---|---|---|---|---|"]
    for n in (256, 512):
        for ranks in (8, 16, 32, 64):
            nr = n ** 3 / ranks
            s = nr ** (1 / 3)
            g = (s + 2 * shell) ** 3 - s ** 3
            mb = g * bpg
            compute = nr / (rate * THREADS) * (1.0 + extra * g / nr)
            exch = mb / BANDWIDTH + EXCHANGES * ranks * LATENCY
            lines.append(f"| {n}^3 | {ranks} | {nr / 1e6:.2f} M | {g / nr:.2f} | "
                         f"{mb / 1e6:.0f} | {compute:.2f} | {exch:.4f} | "
                         f"{exch / (compute + exch):.1%} | {extra * g / nr:.1%} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(sys.argv[1] if len(sys.argv) > 1 else "docs/bench_mpi.json"))
