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

Then GIZMO's energy.txt e_v against its synchronised velocities, and sphles advanced from
GIZMO's t = 0 state with GIZMO's step against GIZMO's later states.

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


#: GIZMO's star pressure on top of its three behaviours (docs/gizmo_parity.md)
STAR = CONFIGS[3][1] + ["scheme.star_pressure=gizmo"]


def case_pairs(pairs, configs=(("GIZMO's three behaviours", CONFIGS[3][1]),
                               ("+ star_pressure = gizmo", STAR))):
    """Acceleration rows on GIZMO's equal-step pairs (``pairs``: (label, eta, previous,
    current) of files written just after consecutive force evaluations, so that every
    particle is evaluated with GIZMO's VelPred exactly)."""
    out = ["**GIZMO's later states, equal steps 10/1024** (exact evaluation velocity for every "
           "particle)", "",
           "| state | configuration | median | 99th pct | max | projection | note |",
           "|---|---|---|---|---|---|---|"]
    for label, eta, prev, cur in pairs:
        st = G.gizmo_state(cur, prev)
        dt = float(np.max(st["dt"]))
        for name, over in configs:
            o = G.sphles_fields(G.make_sim(st, over + [f"fluid.eta={eta}"]), dt,
                                unlimited=False)
            s = G.stats(o["acc"], st["file"]["Acceleration"])
            n = int(np.sum(G._relative(o["acc"], st["file"]["Acceleration"]) > 1e-3))
            out.append(f"| {label} (t_e = {st['t_e']:.6g}) | {name} | {s['median']:.2e} | "
                       f"{s['p99']:.2e} | {s['max']:.2e} | {s['projection']:.6f} | "
                       f"{n} particles > 1e-3 |")
    return out


def _row(name, s, extra=""):
    return (f"| {name} | {s['median']:.2e} | {s['p99']:.2e} | {s['max']:.2e} | "
            f"{s.get('projection', float('nan')):.6f} | {extra} |")


def _geometry_rows(st, ours, sim_h_solve):
    f = st["file"]
    rows = [f"| H solve: abs(N_eff - 128) of sphles at GIZMO's H | "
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


def case_states(d, steps_files, eta, configs=(CONFIGS[0], CONFIGS[3]), h_tol=None):
    """sphles advanced from GIZMO's t = 0 state with GIZMO's (long-bin) step, against
    GIZMO's state at its later synchronisation points: positions, synchronised velocities,
    accelerations, density, H; e_v of the synchronised velocities (h_tol: sphles' H-solve
    tolerance on N_eff, default the scheme's 0.2)."""
    s0 = G.gizmo_state(os.path.join(d, steps_files[0]))
    dt = float(np.max(s0["dt"]))
    out = [f"**States: sphles from GIZMO's t = 0 ({steps_files[0]}), fixed dt = {dt:g}, "
           f"fluid.eta = {eta}{'' if h_tol is None else f', H tolerance {h_tol}'}**", "",
           "| configuration | t | steps | median abs(dx) / lattice spacing | "
           "median abs(dv) / v_rms | "
           "max abs(dv) / v_rms | median abs(da) / a_rms | median abs(H/H_G - 1) | "
           "e_v(sphles) / e_v(GIZMO) - 1 |", "|---|---|---|---|---|---|---|---|---|"]
    for label, over in configs:
        sim = G.make_sim(s0, over + [f"fluid.eta={eta}"])
        if h_tol is not None:
            sim.params = sim.params._replace(h_tol=float(h_tol))
            sim.backend.params = sim.params
        n = 0
        for f in steps_files[1:]:
            st = G.gizmo_state(os.path.join(d, f))
            k = int(round(st["t_e"] / dt))
            while n < k:
                sim.step(dt)
                n += 1
            at = np.argsort(sim.state.ids.astype(np.int64))
            box = st["box"]
            act = st["active"]
            dx = (sim.state.x[at] - st["x"] + box / 2) % box - box / 2
            v = sim.state.v[at]
            acc = np.array(sim.host("acc")[0])[at]
            a_g = st["file"]["Acceleration"]
            vrms = np.sqrt(np.mean(np.sum(st["v_sync"] ** 2, axis=1)))
            arms = np.sqrt(np.mean(np.sum(a_g ** 2, axis=1)))
            dv = np.linalg.norm(v - st["v_sync"], axis=1)[act] / vrms
            m = st["m"][:, None]
            ev = float(np.sum(m * v ** 2) / np.sum(m * st["v_sync"] ** 2)) - 1.0
            out.append(f"| {label} | {st['t_e']:.6g} | {n} | "
                       f"{np.median(np.linalg.norm(dx, axis=1)[act]) / (box[0] / 24):.2e} | "
                       f"{np.median(dv):.2e} | {np.max(dv):.2e} | "
                       f"{np.median(np.linalg.norm(acc - a_g, axis=1)[act]) / arms:.2e} | "
                       f"{np.median(np.abs(sim.state.H[at] / st['H'] - 1)[act]):.2e} | "
                       f"{ev:+.2e} |")
    return out


def energy_file_bias(d):
    """GIZMO's energy.txt e_v against e_v of its synchronised velocities at the snapshots
    where every particle is active: energy_statistics (GIZMO's global.c) adds a (t -
    midpoint of the step) to Vel after the second half kick, i.e. a dt/2 to the
    synchronised velocity."""
    out = ["**GIZMO's energy.txt e_v at synchronisation points**", "",
           "| snapshot | t | energy.txt e_v | e_v(v_sync) | e_v(v_sync + a dt/2) | "
           "energy.txt / e_v(v_sync) - 1 | energy.txt / e_v(v_sync + a dt/2) - 1 |",
           "|---|---|---|---|---|---|---|"]
    for run, files in (("re100_jitter_1", ("003_t0.098", "004_t0.25", "005_t0.5", "009_t4")),
                       ("re100_viscoff_jitter_1", ("003_t0.098", "004_t0.25", "005_t0.5")),
                       ("re1e4_lattice", ("004_t0.5",))):
        ev = np.loadtxt(os.path.join(d, f"ev_{run}.txt"))
        for f in files:
            st = G.gizmo_state(os.path.join(d, f"{run}_{f}.hdf5"))
            if not np.all(st["active"]):
                continue
            k = int(np.argmin(np.abs(ev[:, 0] - st["t_e"])))
            if abs(ev[k, 0] - st["t_e"]) > 1e-9:
                continue
            m = st["m"][:, None]
            half = st["v_sync"] + st["file"]["Acceleration"] * st["dt"][:, None] / 2
            e_s = 0.5 * float(np.sum(m * st["v_sync"] ** 2) / np.sum(m))
            e_h = 0.5 * float(np.sum(m * half ** 2) / np.sum(m))
            out.append(f"| {run}_{f} | {st['t_e']:.8g} | {ev[k, 1]:.9f} | {e_s:.9f} | "
                       f"{e_h:.9f} | {ev[k, 1] / e_s - 1:+.2e} | {ev[k, 1] / e_h - 1:+.1e} |")
    return out


def energy_file_correction(t, e_v, dt=10.0 / 512.0):
    """GIZMO's energy.txt e_v (the kinetic energy of v + a dt/2, :func:`energy_file_bias`)
    corrected to first order: e_v - (de_v/dt) dt/2, de_v/dt by centred differences of the
    series; dt = GIZMO's long bin (10/512 in the Re = 100 runs)."""
    return e_v - np.gradient(e_v, t) * (0.5 * dt)


def ev_table(label, gizmo_names, run_dirs, times=(1, 2, 4, 6, 8, 10), gizmo_dt=10.0 / 512.0):
    """Rows sphles/GIZMO - 1 of the ensemble mean of ``run_dirs`` (sphles series.csv, or
    two-column text files) against the mean of the GIZMO runs ``gizmo_names``
    (sphles.reference), as filed and with :func:`energy_file_correction` at GIZMO's step
    ``gizmo_dt``."""
    import csv
    from sphles.reference import ensemble_mean, gizmo_series
    t = np.asarray(times, dtype=float)
    g = [gizmo_series(n) for n in gizmo_names]
    gm = ensemble_mean(g, t)
    gc = ensemble_mean([{"t": s["t"], "e_v": energy_file_correction(s["t"], s["e_v"],
                                                                    gizmo_dt)}
                        for s in g], t)
    runs = []
    for d in run_dirs:
        if os.path.isdir(d):
            with open(os.path.join(d, "series.csv")) as f:
                rows = list(csv.DictReader(f))
            runs.append({"t": np.array([float(r["t"]) for r in rows]),
                         "e_v": np.array([float(r["e_v"]) for r in rows])})
        else:
            a = np.loadtxt(d, comments="#")
            runs.append({"t": a[:, 0], "e_v": a[:, 1]})
    sm = ensemble_mean(runs, t)
    fmt = lambda r: " | ".join(f"{100 * x:+.2f} %" for x in r)  # noqa: E731
    return [f"| {label}, GIZMO as filed | {fmt(sm / gm - 1)} |",
            f"| {label}, GIZMO corrected | {fmt(sm / gc - 1)} |"]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("snapshots", help="folder of GIZMO's per-particle snapshots")
    p.add_argument("--out", default=None, help="also write the tables to this file")
    p.add_argument("--ev", nargs=3, action="append", default=[],
                   metavar=("KIND", "LABEL", "RUNS"),
                   help="only an e_v table: KIND viscous (GIZMO jitter 1-3), inviscid "
                        "(viscoff jitter 1-2), viscous_dt1024 or inviscid_dt1024 (GIZMO's "
                        "equal steps all at 10/1024, seeds 1-2: compare sphles at "
                        "run.dt_fixed = 0.009765625), RUNS comma-separated sphles run "
                        "directories or two-column files; repeatable")
    p.add_argument("--pair", nargs=4, action="append", default=[],
                   metavar=("LABEL", "ETA", "PREVIOUS", "CURRENT"),
                   help="only the acceleration table on GIZMO equal-step files written "
                        "after two consecutive force evaluations; repeatable")
    a = p.parse_args()
    d = a.snapshots
    if a.pair:
        sys.stdout.write("\n".join(case_pairs(a.pair)) + "\n")
        return
    if a.ev:
        names = {"viscous": [f"gizmo_re100_n24_p25_jitter_{k}" for k in (1, 2, 3)],
                 "inviscid": [f"gizmo_re100_n24_p25_viscoff_jitter_{k}" for k in (1, 2)],
                 "viscous_dt1024": [f"gizmo_re100_n24_p25_dt1024_jitter_{k}" for k in (1, 2)],
                 "inviscid_dt1024": [f"gizmo_re100_n24_p25_viscoff_dt1024_jitter_{k}"
                                     for k in (1, 2)]}
        steps = {"viscous_dt1024": 10.0 / 1024.0, "inviscid_dt1024": 10.0 / 1024.0}
        lines = ["| runs (sphles/GIZMO - 1) | t = 1 | 2 | 4 | 6 | 8 | 10 |",
                 "|---|---|---|---|---|---|---|"]
        for kind, label, runs in a.ev:
            lines += ev_table(label, names[kind], runs.split(","),
                              gizmo_dt=steps.get(kind, 10.0 / 512.0))
        sys.stdout.write("\n".join(lines) + "\n")
        return
    lines = (case_first_step(d) + [""] + case_t0(d) + [""] + energy_file_bias(d) + [""]
             + case_states(d, ("re1e4_lattice_000_t0.hdf5",
                               "re1e4_lattice_002_t0.01367191406.hdf5",
                               "re1e4_lattice_003_t0.1.hdf5", "re1e4_lattice_004_t0.5.hdf5"),
                           "1e-4")
             + [""] + case_states(d, ("re1e4_lattice_000_t0.hdf5",
                                      "re1e4_lattice_003_t0.1.hdf5",
                                      "re1e4_lattice_004_t0.5.hdf5"), "1e-4",
                                  configs=(CONFIGS[3],), h_tol=0.001)
             + [""] + case_states(d, ("re100_jitter_1_000_t0.hdf5",
                                      "re100_jitter_1_001_t0.02.hdf5",
                                      "re100_jitter_1_003_t0.098.hdf5",
                                      "re100_jitter_1_005_t0.5.hdf5"), "0.01"))
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
