"""GIZMO's individual time steps, emulated on sphles' CPU backend (an experiment for the
GIZMO-parity study in docs/results.md, not a feature of the scheme).

GIZMO integrates every particle with kick-drift-kick on power-of-two time bins (Springel
2005, section 5; GIZMO's kicks.c / run.c): with MaxSizeTimestep 0.02 and TimeMax 10 the
longest bin is D = 10/512, and a particle whose Courant step 2 C V_i^(1/3) / v_sig,i is
shorter goes to D/2.  At the half step only the short-step particles are kicked, with
forces from neighbours drifted to that time, so the pair momentum exchange is not applied
to both partners at the same times.  sphles has one global step.  This script runs the
two-level hierarchy on sphles' own passes:

  T:         first half kicks (D/4 for short-step particles, D/2 for the others)
  T + D/2:   drift all; evaluate all with the predicted velocities v(T) + a(T) D/2;
             kick only the short-step particles (D/4 closing, D/4 opening)
  T + D:     drift all; evaluate; close every particle's step

(sphles recomputes every particle's density, gradients and H at the half step, where GIZMO
keeps the long-step particles' from T, drifted: a difference of this emulation; ``--stale``
puts their MLS matrices and gradients back to those of T before the half-step forces.)  With
``--mode global`` every particle takes the step D, which is sphles' own KDK with the fixed
step D (the control).  Writes runs/gizmo/<pair>_<name>/series.csv (t, e_v, fraction of
short-step particles) for benchmarks/gizmo_compare.py --table.

    python benchmarks/gizmo_block_steps.py --name blocks_s1 --seed 1 [--set key=value ...]
"""
import argparse
import sys
from pathlib import Path

import numpy as np

from sphles.config import load_config
from sphles.runner import make_simulation

#: the longest of GIZMO's bins in the Re = 100 reference runs: TimeMax / 2^9 <= MaxSizeTimestep
#: 0.02 with TimeMax 10 (14 / 1024 with TimeMax 14 at Re = 1e4: --long-step)
LONG_STEP = 10.0 / 512.0


def resorted(o, arrays, update):
    """Run ``update`` (a neighbour-list rebuild may re-sort the particles) and return the
    per-particle ``arrays`` (in the order before) in the order after."""
    ids = np.asarray(o("ids")).copy()
    by_id = []
    for a in arrays:
        b = np.empty_like(a)
        b[ids] = a
        by_id.append(b)
    update()
    new = np.asarray(o("ids"))
    return tuple(b[new] for b in by_id)


def short_step(o, courant, D):
    """Whether particle i's Courant step 2 C V_i^(1/3) / v_sig,i is below D."""
    return 2.0 * courant * o("vol") ** (1.0 / 3.0) / o("vsig") < D


def kinetic(o):
    """e_v = E_kin / M (GIZMO's energy.txt column 4 over the gas mass)."""
    m = o("m")
    return 0.5 * float(np.sum(m[:, None] * o("v") ** 2)) / float(m.sum())


def drift_smoothing_lengths(o, dt):
    """GIZMO's drift of the kernel size (predict.c): H_i *= exp(div v_i dt / 3), the start
    of the next H solve (which only iterates where N_eff left the tolerance band); div v_i
    is the trace of the limited MLS velocity gradient here (GIZMO: its SPH estimate)."""
    J = o("J")
    f = np.clip((J[:, 0] + J[:, 4] + J[:, 8]) * dt, -1.5, 1.5)
    o("H")[:] = o("H") * np.exp(f / 3.0)


#: what GIZMO's inactive (long-step) particles keep from their last active time at the half
#: step (--stale): the MLS matrix and the limited gradients (their density and H it drifts,
#: which the fresh values of the H solve approximate)
STALE_FIELDS = ("B", "kappa", "fce", "grad_rho", "grad_p", "J")


def evaluate_with_stale(sim, slow, saved, dt):
    """The scheme's evaluation with the gradient-pass results of the ``slow`` particles put
    back to ``saved`` right after the gradient pass (so before the force pass)."""
    be = sim.backend
    o = be.own
    gradients = be.gradients

    def stale_gradients(velocity):
        gradients(velocity)
        for k, old in zip(STALE_FIELDS, saved):
            o(k)[slow] = old[slow]
        be._stale(None, names=STALE_FIELDS)

    be.gradients = stale_gradients          # instance attribute: shadows the method
    try:
        sim.evaluate("v_pred", dt=dt)
    finally:
        del be.gradients


def block_step(sim, blocks, D=LONG_STEP, h_drift=False, stale=False):
    """One step of D with the two-level hierarchy (module docstring); returns the fraction
    of short-step particles.  ``h_drift``: predict H as GIZMO's drift does; ``stale``: the
    long-step particles keep their MLS matrix and gradients at the half step (GIZMO)."""
    be = sim.backend
    o = be.own
    d = 0.5 * D
    fast = short_step(o, sim.params.courant, D) if blocks else np.zeros(len(o("m")), bool)
    F = fast[:, None]
    aT = o("acc").copy()
    vT = o("v").copy()
    o("v")[:] = vT + aT * np.where(F, 0.5 * d, 0.5 * D)
    vpred = vT + aT * d
    be.run_pass("drift", h=d)
    if h_drift:
        drift_smoothing_lengths(o, d)
    if fast.any():
        saved = tuple(o(k).copy() for k in STALE_FIELDS) if stale else ()
        got = resorted(o, (vpred, aT, fast) + saved, sim.update_neighbours)
        vpred, aT, fast, saved = got[0], got[1], got[2], got[3:]
        F = fast[:, None]
        o("v_pred")[:] = vpred
        be._stale(None, names=("v_pred",))
        if stale:
            evaluate_with_stale(sim, ~fast, saved, d)
        else:
            sim.evaluate("v_pred", dt=d)
        a1 = o("acc").copy()
        v = o("v")
        v[fast] += a1[fast] * d                    # close the first short step, open the second
        vpred[fast] = v[fast] - 0.5 * d * a1[fast]  # their synchronised v(T + d)
        a_drift = np.where(F, a1, aT)
    else:
        a_drift = aT
    be.run_pass("drift", h=d)
    if h_drift:
        drift_smoothing_lengths(o, d)
    vpred = vpred + a_drift * d
    vpred, fast = resorted(o, (vpred, fast), sim.update_neighbours)
    F = fast[:, None]
    o("v_pred")[:] = vpred
    be._stale(None, names=("v_pred",))
    sim.evaluate("v_pred", dt=D)
    o("v")[:] = o("v") + o("acc") * np.where(F, 0.5 * d, 0.5 * D)
    be._stale(None, names=("v",))
    sim._invalidate()
    sim.t += D
    sim.step_count += 1
    return float(fast.mean())


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--name", required=True, help="run name (runs/gizmo/<pair>_<name>)")
    p.add_argument("--pair", default="p25_re100_inviscid",
                   help="label of the GIZMO pair the run is for (prefix of the run name)")
    p.add_argument("--mode", choices=("blocks", "global"), default="blocks")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--jitter", type=float, default=1e-6)
    p.add_argument("--eta", type=float, default=0.0)
    p.add_argument("--t-end", type=float, default=4.0)
    p.add_argument("--stale", action="store_true",
                   help="long-step particles keep B and their gradients at the half step")
    p.add_argument("--h-drift", action="store_true",
                   help="predict H before each H solve as GIZMO's drift does")
    p.add_argument("--long-step", type=float, default=LONG_STEP,
                   help="GIZMO's longest bin D (10/512 at Re = 100, 14/1024 at Re = 1e4)")
    p.add_argument("--set", action="append", default=[], help="extra override")
    a = p.parse_args()
    sets = ["case.n=24", "fluid.p_ref=25.0", f"fluid.eta={a.eta}", f"case.jitter={a.jitter}",
            f"case.seed={a.seed}", "run.snapshot_times=[]"] + a.set
    cfg = load_config("examples/taylor_green_paper.toml", sets)
    if cfg.run.backend != "cpu" or cfg.scheme.frame != "lagrangian":
        sys.exit("gizmo_block_steps.py: the CPU backend and the Lagrangian frame only")
    sim = make_simulation(cfg)
    o = sim.backend.own
    rows = [(0.0, kinetic(o), 0.0)]
    while sim.t < a.t_end - 1e-12:
        frac = block_step(sim, a.mode == "blocks", a.long_step, a.h_drift, a.stale)
        rows.append((sim.t, kinetic(o), frac))
        if len(rows) % 25 == 0:
            print(f"t = {sim.t:.3f}  e_v = {rows[-1][1]:.6f}  short-step fraction {frac:.3f}",
                  flush=True)
    out = Path("runs/gizmo") / f"{a.pair}_{a.name}"
    out.mkdir(parents=True, exist_ok=True)
    np.savetxt(out / "series.csv", np.array(rows), delimiter=",", comments="",
               header="t,e_v,short_step_fraction", fmt="%.12g")
    print(f"wrote {out / 'series.csv'}")


if __name__ == "__main__":
    main()
