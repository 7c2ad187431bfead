"""sphles against GIZMO on the same 24^3 initial particles (../shared/reference/gizmo, copied to
``src/sphles/data/gizmo``): runs the paper configuration with the EOS and viscosity of one
GIZMO run plus any overrides, and tables e_v(t) and the relative difference.

    python benchmarks/gizmo_compare.py --pair p25_re100 --name base [--set scheme.x=y ...]
    python benchmarks/gizmo_compare.py --pair p25_re100_inviscid --name base --seeds 1 2
    python benchmarks/gizmo_compare.py --pair p25_re100 --table runs/gizmo/p25_re100_* [--windows]
    python benchmarks/gizmo_compare.py --pair p25_re100_inviscid --table A_s1,A_s2 B_s1,B_s2

Pairs: p25_re100 (GIZMO p = 24.975 rho^1.001, sphles p_ref = 25), gamma4_re100 (GIZMO
p = 6.25 rho^4, sphles p_ref = 6.25, the paper's EOS), tait4_re100 (the same GIZMO run,
sphles with GIZMO's EOS: fluid.gamma = 4) and the same at Re = 1e4; the ensembles of starts
perturbed by case.jitter = 1e-6 (data/gizmo/README.md): p25_re100_jitter (seeds 1-3),
p25_re100_inviscid (viscosity off in both codes, seeds 1-2) and its unperturbed start
p25_re100_inviscid_lattice.  For an ensemble pair the reference is the mean of the GIZMO
runs; ``--seeds`` runs one sphles start per seed (run names get ``_s<seed>``) and a
``--table`` argument of comma-separated run directories is tabled as their mean.
"""
import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

from sphles.io.series import read_series
from sphles.reference import ensemble_mean, gizmo_series

PAIRS = {
    "p25_re100": ("gizmo_re100_n24_p25", ["fluid.p_ref=25.0", "fluid.eta=0.01"], 10.0),
    "gamma4_re100": ("gizmo_re100_n24_gamma4", ["fluid.p_ref=6.25", "fluid.eta=0.01"], 10.0),
    "p25_re1e4": ("gizmo_re1e4_n24_p25", ["fluid.p_ref=25.0", "fluid.eta=1e-4"], 14.0),
    "gamma4_re1e4": ("gizmo_re1e4_n24_gamma4", ["fluid.p_ref=6.25", "fluid.eta=1e-4"], 14.0),
    # GIZMO's own EOS p = 6.25 rho^4 in sphles (fluid.gamma = 4, the Tait form with
    # p_ref = rho_ref c_s^2 / gamma): the like-for-like version of the gamma4 pairs
    "tait4_re100": ("gizmo_re100_n24_gamma4",
                    ["fluid.p_ref=6.25", "fluid.gamma=4", "fluid.eta=0.01"], 10.0),
    "tait4_re1e4": ("gizmo_re1e4_n24_gamma4",
                    ["fluid.p_ref=6.25", "fluid.gamma=4", "fluid.eta=1e-4"], 14.0),
}
_JITTER = ["fluid.p_ref=25.0", "case.jitter=1e-6"]
PAIRS.update({
    "p25_re100_jitter": (tuple(f"gizmo_re100_n24_p25_jitter_{s}" for s in (1, 2, 3)),
                         _JITTER + ["fluid.eta=0.01"], 10.0),
    "p25_re100_inviscid": (tuple(f"gizmo_re100_n24_p25_viscoff_jitter_{s}" for s in (1, 2)),
                           _JITTER + ["fluid.eta=0"], 10.0),
    "p25_re100_inviscid_lattice": ("gizmo_re100_n24_p25_viscoff",
                                   ["fluid.p_ref=25.0", "fluid.eta=0"], 10.0),
})
TIMES = {10.0: (1, 2, 4, 6, 8, 10), 14.0: (1, 2, 5, 9, 12, 14)}


#: windows of the decay-rate table (--windows): the smooth lattice, its deformation and
#: break-up, then the decay
WINDOWS = ((0.03, 0.3), (0.3, 0.6), (0.6, 0.9), (0.9, 1.2), (1.5, 2.5), (2.5, 4.0),
           (4.0, 6.0), (6.0, 8.0), (8.0, 10.0), (10.0, 12.0), (12.0, 14.0))


def value_at(t, e, when):
    return float(np.interp(when, t, e))


def windows_to(t_end):
    """The WINDOWS that end by t_end."""
    return [(a, b) for a, b in WINDOWS if b <= t_end + 1e-9]


def decay_rates(t, e, t_end):
    """-(e_v(b) - e_v(a)) / (b - a) over the windows that end by t_end."""
    return [-(value_at(t, e, b) - value_at(t, e, a)) / (b - a) for a, b in windows_to(t_end)]


def gizmo_reference(ref):
    """(label, {'t', 'e_v'}) of one GIZMO run, or of the mean of an ensemble of runs on the
    union of their time rows."""
    if isinstance(ref, str):
        return f"GIZMO ({ref})", gizmo_series(ref)
    runs = [gizmo_series(r) for r in ref]
    t = np.unique(np.concatenate([r["t"] for r in runs]))
    return f"GIZMO, mean of {len(runs)} ({ref[0][:-2]}_*)", {"t": t, "e_v": ensemble_mean(runs, t)}


def run_series(spec):
    """(label, {'t', 'e_v'}) of a run directory, or of the mean of comma-separated ones (on
    the rows of the first, up to the shortest run's end)."""
    dirs = [Path(d) for d in spec.split(",")]
    runs = [read_series(d / "series.csv") for d in dirs]
    if len(runs) == 1:
        return dirs[0].name, runs[0]
    t_end = min(r["t"][-1] for r in runs)
    t = runs[0]["t"][runs[0]["t"] <= t_end + 1e-12]
    return f"mean of {', '.join(d.name for d in dirs)}", {"t": t, "e_v": ensemble_mean(runs, t)}


def window_table(pair, run_dirs, stream=sys.stdout):
    ref, _, t_end = PAIRS[pair]
    label, g = gizmo_reference(ref)
    heads = [f"{a:g}–{b:g}" for a, b in windows_to(t_end)]
    stream.write("| run | " + " | ".join(heads) + " |\n|---|" + "---|" * len(heads) + "\n")
    stream.write(f"| {label} | " + " | ".join(
        f"{r:.5f}" for r in decay_rates(g["t"], g["e_v"], t_end)) + " |\n")
    for rd in run_dirs:
        name, s = run_series(rd)
        stream.write(f"| {name} | " + " | ".join(
            f"{r:.5f}" for r in decay_rates(s["t"], s["e_v"], min(t_end, s["t"][-1])))
            + " |\n")


def table(pair, run_dirs, stream=sys.stdout):
    ref, _, t_end = PAIRS[pair]
    label, g = gizmo_reference(ref)
    times = TIMES[t_end]
    stream.write("| run | " + " | ".join(f"t = {w:g}" for w in times) + " |\n")
    stream.write("|---|" + "---|" * len(times) + "\n")
    stream.write(f"| {label} | " + " | ".join(
        f"{value_at(g['t'], g['e_v'], w):.4f}" for w in times) + " |\n")
    for rd in run_dirs:
        name, s = run_series(rd)
        cells = []
        for w in times:
            if w > s["t"][-1] + 1e-9:
                cells.append("–")
                continue
            ev = value_at(s["t"], s["e_v"], w)
            gv = value_at(g["t"], g["e_v"], w)
            cells.append(f"{ev:.4f} ({100 * (ev / gv - 1):+.2f} %)")
        stream.write(f"| {name} | " + " | ".join(cells) + " |\n")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pair", choices=sorted(PAIRS), default="p25_re100")
    p.add_argument("--name", help="run name (runs/gizmo/<pair>_<name>)")
    p.add_argument("--set", action="append", default=[], help="extra override")
    p.add_argument("--seeds", type=int, nargs="*",
                   help="one run per case.seed (names get _s<seed>; the table shows their "
                        "mean)")
    p.add_argument("--config", default="examples/taylor_green_paper.toml")
    p.add_argument("--table", nargs="*", help="only table these run directories")
    p.add_argument("--windows", action="store_true",
                   help="also table the decay rates -de_v/dt over time windows")
    a = p.parse_args()
    if a.table is not None:
        table(a.pair, a.table)
        if a.windows:
            window_table(a.pair, a.table)
        return
    if not a.name:
        p.error("--name is required to run (or give --table)")
    ref, sets, t_end = PAIRS[a.pair]
    seeds = a.seeds or [None]
    outs = []
    for seed in seeds:
        out = Path("runs/gizmo") / (f"{a.pair}_{a.name}" + (f"_s{seed}" if seed else ""))
        cmd = [str(Path(sys.executable).parent / "sphles"), "run", a.config, "--force",
               "--no-plot", "-o", str(out), "--set", "case.n=24", "--set",
               f"run.t_end={t_end}", "--set", "run.snapshot_times=[]", "--set",
               "run.checkpoint_interval=0"]
        for s in sets + a.set + ([f"case.seed={seed}"] if seed else []):
            cmd += ["--set", s]
        subprocess.run(cmd, check=True)
        outs.append(str(out))
    rows = outs + ([",".join(outs)] if len(outs) > 1 else [])
    table(a.pair, rows)
    if a.windows:
        window_table(a.pair, rows)


if __name__ == "__main__":
    main()
