"""sphles' passes on GIZMO's own particle states, pass by pass (docs/gizmo_parity.md): the
per-pass table of median / 99th percentile / max relative differences.

    python benchmarks/gizmo_parity_passes.py SNAPSHOT_DIR [--out table.md]

SNAPSHOT_DIR holds GIZMO's per-particle snapshots of the parity study (the shared reference
folder's snapshots/: re1e4_lattice_*, re100_jitter_1_*, re100_viscoff_jitter_1_*).  Cases:

- Re = 1e4 lattice after the first step (forces at t1 = 14/1024; GIZMO's evaluation velocity
  exactly, from the t = 0 file's accelerations: gizmo_snapshot_compare.gizmo_state);
- Re = 100 jittered start at t = 0, viscous (run 1) and inviscid (run 2) on the same
  particles: GIZMO's viscous acceleration is their difference, sphles' the difference of
  fluid.eta = 0.01 and 0.

Passes: the H solve (|N_eff - N_ngb| at GIZMO's H, and sphles' H solved from 1.01 H_GIZMO),
density, the limited density gradient, the unlimited velocity gradient (GIZMO's Vorticity),
the limited one (VelocityGradient), and the acceleration in four configurations: the paper's
(p_ref = 25, linear EOS), with GIZMO's EOS p = (c_s^2/gamma) rho^gamma, gamma = 1.001
(fluid.gamma = 1.001, fluid.p_ref = 24.975...), then with GIZMO's sign-preserving face
velocities (scheme.velocity_reconstruction = gizmo), then with GIZMO's lab-frame viscous cap
(scheme.viscous_limiter = gizmo_lab).  Differences are per particle |a - b| / |b| for
scalars and |a - b| / rms|b| for vectors and tensors.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gizmo_snapshot_compare as G  # noqa: E402

PAPER = ["fluid.p_ref=25.0"]
EOS = ["fluid.p_ref=24.975024975024975", "fluid.gamma=1.001"]
CONFIGS = (("paper configuration (p_ref 25, linear EOS)", PAPER),
           ("+ GIZMO's EOS (gamma 1.001)", EOS),
           ("+ velocity_reconstruction = gizmo", EOS + ["scheme.velocity_reconstruction=gizmo"]),
           ("+ viscous_limiter = gizmo_lab", EOS + ["scheme.velocity_reconstruction=gizmo",
                                                     "scheme.viscous_limiter=gizmo_lab"]))


def _row(name, s, extra=""):
    return (f"| {name} | {s['median']:.2e} | {s['p99']:.2e} | {s['max']:.2e} | "
            f"{s.get('projection', float('nan')):.6f} | {extra} |")


def _geometry_rows(st, ours, sim_h_solve):
    f = st["file"]
    rows = [f"| H solve: max abs(N_eff - 128) of sphles at GIZMO's H | "
            f"{np.median(np.abs(ours['N_eff'] - 128.0)):.2e} | "
            f"{np.percentile(np.abs(ours['N_eff'] - 128.0), 99):.2e} | "
            f"{np.max(np.abs(ours['N_eff'] - 128.0)):.2e} | | absolute, tolerance 0.2 |",
            _row("H solve from 1.01 H_GIZMO: H", G.stats(sim_h_solve, st["H"]), "relative"),
            _row("SmoothingLength (sphles keeps GIZMO's)", G.stats(ours["H"], st["H"])),
            _row("Density", G.stats(ours["rho"], st["rho"])),
            _row("DensityGradient (limited)", G.stats(ours["grad_rho"], f["DensityGradient"]))]
    if "Vorticity" in f:
        rows.append(_row("Vorticity (unlimited velocity gradient)",
                         G.stats(G.vorticity_gizmo(ours["J_unlimited"]), f["Vorticity"])))
    if "VelocityGradient" in f:
        lim = np.any(np.abs(ours["J"] - ours["J_unlimited"]) > 0.0, axis=1)
        rows.append(_row("VelocityGradient (limited)", G.stats(ours["J"], f["VelocityGradient"]),
                         f"limiter acts on {lim.sum()} particles"))
    return rows


def _h_from(st, overrides, factor=1.01):
    """sphles' H solved from factor * H_GIZMO (sorted by id)."""
    s2 = dict(st)
    s2["H"] = st["H"] * factor
    sim = G.make_sim(s2, overrides)
    return G.sphles_fields(sim, unlimited=False)["H"]


def case_first_step(d):
    st = G.gizmo_state(os.path.join(d, "re1e4_lattice_002_t0.01367191406.hdf5"),
                       os.path.join(d, "re1e4_lattice_000_t0.hdf5"))
    dt = float(np.max(st["dt"]))
    out = [f"**Re = 1e4 lattice after the first step** (t_e = {st['t_e']:.9g}, dt = {dt:g}, "
           f"{int(st['exact_v'].sum())} of {len(st['ids'])} particles with GIZMO's evaluation "
           f"velocity exactly; fluid.eta = 1e-4)", "",
           "| pass | median | 99th pct | max | projection | note |", "|---|---|---|---|---|---|"]
    ours = None
    accs = []
    for label, over in CONFIGS:
        o = G.sphles_fields(G.make_sim(st, over + ["fluid.eta=1e-4"]), dt,
                            unlimited=ours is None)
        if ours is None:
            ours = o
            out += _geometry_rows(st, ours, _h_from(st, over + ["fluid.eta=1e-4"]))
        accs.append((label, o["acc"]))
    a_g = st["file"]["Acceleration"]
    for label, a in accs:
        out.append(_row(f"Acceleration, {label}", G.stats(a, a_g)))
    return out


def case_t0(d):
    s1 = G.gizmo_state(os.path.join(d, "re100_jitter_1_000_t0.hdf5"))
    s2 = G.gizmo_state(os.path.join(d, "re100_viscoff_jitter_1_000_t0.hdf5"))
    if np.max(np.abs(s1["x"] - s2["x"])) > 0 or np.max(np.abs(s1["v"] - s2["v"])) > 1e-15:
        raise ValueError("runs 1 and 2 do not start from the same particles")
    out = ["**Re = 100 jittered start, t = 0** (run 1 viscous, run 2 inviscid; the same "
           "particles, v(0) restored exactly)", "",
           "| pass | median | 99th pct | max | projection | note |", "|---|---|---|---|---|---|"]
    a1 = s1["file"]["Acceleration"]
    a2 = s2["file"]["Acceleration"]
    rms = float(np.sqrt(np.mean(np.sum(a1 * a1, axis=1))))
    first = True
    acc_rows = []
    for label, over in CONFIGS:
        ov = G.sphles_fields(G.make_sim(s1, over + ["fluid.eta=0.01"]), 0.0, unlimited=first)
        oi = G.sphles_fields(G.make_sim(s1, over + ["fluid.eta=0"]), 0.0, unlimited=False)
        if first:
            out += _geometry_rows(s1, ov, _h_from(s1, over + ["fluid.eta=0.01"]))
            first = False
        for what, a, b in (("total (run 1)", ov["acc"], a1), ("inviscid (run 2)", oi["acc"], a2),
                           ("viscous (run 1 - run 2)", ov["acc"] - oi["acc"], a1 - a2)):
            s = G.stats(a, b)
            # relative to the rms of the *total* acceleration, as for the other rows
            dd = np.sqrt(np.sum((a - b) ** 2, axis=1)) / rms
            s.update(median=float(np.median(dd)), p99=float(np.percentile(dd, 99)),
                     max=float(np.max(dd)))
            acc_rows.append(_row(f"Acceleration {what}, {label}", s,
                                 f"{int(np.sum(dd > 5e-3))} particles > 0.5 %"))
    return out + acc_rows


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("snapshots", help="folder of GIZMO's per-particle snapshots")
    p.add_argument("--out", default=None, help="also write the tables to this file")
    a = p.parse_args()
    lines = case_first_step(a.snapshots) + [""] + case_t0(a.snapshots)
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
