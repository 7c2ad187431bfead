"""sphles' passes on another code's particles: read an HDF5 snapshot in the GIZMO/GADGET
layout (GIZMO's own, e.g. with OUTPUT_ACCELERATION, OUTPUT_TIMESTEP, OUTPUT_GRADIENT_RHO,
OUTPUT_GRADIENT_VEL and OUTPUT_VORTICITY, or sphles'), evaluate sphles once on that state
and compare particle by particle (matched by ParticleIDs) what the file holds:
SmoothingLength, Density, DensityGradient, VelocityGradient (limited), Vorticity (from the
unlimited gradient), Pressure and Acceleration.  docs/gizmo_parity.md has the results.

GIZMO's files are not a synchronised state (docs/gizmo_parity.md, "Reading GIZMO's
snapshots"); :func:`gizmo_state` undoes what GIZMO did to them, per particle with its
TimeStep dt and its last force evaluation t_f = floor(Time / dt) dt:

- ``Velocities`` are half-kicked, v(t_f) + a dt/2: the synchronised velocity is
  Velocities - Acceleration dt/2;
- ``Coordinates`` are drifted with those velocities from t_f to Time;
- ``Density`` and ``SmoothingLength`` are predicted from t_f to Time with the kernel div v
  (``VelocityDivergence``): rho exp(-divv (Time - t_f)), H exp(divv (Time - t_f)/3), the
  exponent capped at 0.3 in magnitude as GIZMO's drift does.

Everything is brought back to the last synchronisation point t_e = max t_f (the particles
with t_f = t_e are the *active* ones, whose Acceleration, gradients, Density and H are
from t_e); inactive particles get GIZMO's predicted state at t_e.  GIZMO evaluated its
forces at t_e with the *predicted* velocity v(t_e - dt) + a_prev dt, not with the
synchronised one; with ``previous`` (the file of the preceding evaluation, e.g. the t = 0
file for the state after the first step) the comparison uses exactly that velocity, else
the synchronised one (an error of order |a - a_prev| dt / 2 in the velocities).

    python benchmarks/gizmo_snapshot_compare.py SNAPSHOT.hdf5 [--previous PREV.hdf5] \\
        --set fluid.p_ref=25.0 ...

The overrides must give sphles the run's physics (the EOS and viscosity of the GIZMO pair:
benchmarks/gizmo_compare.py PAIRS).  ``--raw`` compares the file as written (positions and
velocities as they are), as the script did before it read mid-step files.
"""
import argparse
import sys

import h5py
import numpy as np

from sphles import Simulation, load_config
from sphles.physics.eos import barotropic_pressure
from sphles.state import ParticleState

#: datasets compared, with the sphles field each one is
FIELDS = {"SmoothingLength": "H", "Density": "rho", "DensityGradient": "grad_rho",
          "VelocityGradient": "J", "Acceleration": "acc"}
#: GIZMO's cap on |divv dt| in the prediction of Density and H (its predict.c)
DIVV_CAP = 0.3
#: the datasets :func:`gizmo_state` needs to undo the half kick and the prediction
MIDSTEP = ("TimeStep", "Acceleration", "VelocityDivergence")


def _read(path):
    """(header attributes, {dataset: array}) of PartType0, rows sorted by ParticleIDs."""
    with h5py.File(path, "r") as h:
        head = dict(h["Header"].attrs)
        g = h["PartType0"]
        d = {k: g[k][()] for k in g}
    ids = d["ParticleIDs"].astype(np.int64)
    order = np.argsort(ids)
    out = {k: np.asarray(v)[order] for k, v in d.items()}
    out["ParticleIDs"] = ids[order]
    return head, out


def _box(head):
    b = head.get("BoxLengths", None)
    if b is None:
        b = [float(head["BoxSize"])] * 3
    return np.asarray(b, dtype=np.float64)


def last_force_time(time, dt):
    """t_f = floor(time / dt) dt per particle (GIZMO's steps are powers of two of its
    TimeMax: time / dt is exact to a few ulp; a relative 1e-9 guards the floor)."""
    return np.floor(time / dt * (1.0 + 1e-9)) * dt


def gizmo_state(path, previous=None):
    """GIZMO's snapshot ``path`` brought back to its last synchronisation point t_e.

    Returns a dict (rows sorted by id): 'ids', 'x', 'v' (the velocity of GIZMO's
    evaluation at t_e, see the module docstring), 'v_sync' (synchronised at t_e; the
    predicted velocity for inactive particles), 'm', 'H', 'rho' (at t_e), 'active' (the
    particles whose last evaluation was at t_e), 'dt', 't_f', 't_e', 'time', 'box',
    'exact_v' (True where 'v' is GIZMO's evaluation velocity exactly: everywhere at
    t = 0, and where ``previous`` holds the preceding evaluation), 'file' (the file's
    datasets) and 'path'.  Files without TimeStep/Acceleration (sphles' own) are taken as
    synchronised.
    """
    head, d = _read(path)
    time = float(head.get("Time", 0.0))
    box = _box(head)
    x = d["Coordinates"].astype(np.float64)
    vel = d["Velocities"].astype(np.float64)
    n = len(x)
    H = d.get("SmoothingLength", np.zeros(n)).astype(np.float64)
    rho = d.get("Density", np.zeros(n)).astype(np.float64)
    out = {"ids": d["ParticleIDs"], "m": d["Masses"].astype(np.float64), "time": time,
           "box": box, "file": d, "path": str(path)}
    if not all(k in d for k in MIDSTEP):
        out.update(x=np.mod(x, box), v=vel, v_sync=vel, H=H, rho=rho,
                   active=np.ones(n, bool), dt=np.zeros(n), t_f=np.full(n, time),
                   t_e=time, exact_v=np.ones(n, bool))
        return out
    dt = d["TimeStep"].astype(np.float64)
    a = d["Acceleration"].astype(np.float64)
    divv = d["VelocityDivergence"].astype(np.float64)
    t_f = last_force_time(time, dt)
    t_e = float(np.max(t_f))
    active = np.abs(t_f - t_e) <= 1e-12 * max(1.0, t_e)
    tau = time - t_e                        # the drift since the last sync point
    x_e = np.mod(x - vel * tau, box)
    f = np.clip(divv * tau, -DIVV_CAP, DIVV_CAP)
    rho_e = rho * np.exp(f)
    H_e = H * np.exp(-f / 3.0)
    v_sync = vel - a * (0.5 * dt)[:, None]
    # inactive particles: GIZMO's VelPred, v(t_f) + a (t_e - t_f)
    v_sync = v_sync + a * (t_e - t_f)[:, None] * (~active)[:, None]
    v_eval = v_sync.copy()
    exact = np.full(n, t_e == 0.0)          # at t = 0 the evaluation used v(0)
    if previous is not None and t_e > 0.0:
        _, p = _read(previous)
        if not np.array_equal(p["ParticleIDs"], d["ParticleIDs"]):
            raise ValueError(f"{previous}: not the particles of {path}")
        pt = float(h5py.File(previous, "r")["Header"].attrs.get("Time", 0.0))
        p_tf = last_force_time(pt, p["TimeStep"].astype(np.float64))
        # the previous evaluation of an active particle was at t_e - dt
        hit = active & (np.abs(p_tf - (t_e - dt)) <= 1e-12 * max(1.0, t_e))
        a_prev = p["Acceleration"].astype(np.float64)
        # VelPred(t_e) = v(t_e - dt) + a_prev dt = v_sync + (a_prev - a) dt / 2
        v_eval[hit] = v_sync[hit] + (a_prev[hit] - a[hit]) * (0.5 * dt[hit])[:, None]
        exact |= hit
    out.update(x=x_e, v=v_eval, v_sync=v_sync, H=H_e, rho=rho_e, active=active, dt=dt,
               t_f=t_f, t_e=t_e, exact_v=exact)
    return out


def make_sim(st, overrides=(), base="examples/taylor_green_paper.toml"):
    """A sphles Simulation on the state ``st`` of :func:`gizmo_state` (evaluated once with
    dt = 0, as at a start)."""
    cfg = load_config(base, ["case.name=snapshot", 'case.file="' + st["path"] + '"',
                             "run.snapshot_times=[]", "run.checkpoint_interval=0",
                             "run.progress_interval=1e9", "run.t_end=1e9", *overrides])
    ps = ParticleState(np.ascontiguousarray(st["x"]), np.ascontiguousarray(st["v"]),
                       st["m"].copy(), st["H"].copy(), st["ids"].copy(), st["box"])
    return Simulation(cfg, state=ps, t0=st["t_e"])


def sphles_fields(sim, dt=0.0, unlimited=True):
    """{sphles field: array sorted by id} after an evaluation with step dt (GIZMO's
    viscous limiter uses max(dt_i, dt_j); sphles' one dt: pass the active bin's), plus
    'J_unlimited' (the velocity gradient with the per-particle limiter switched off:
    alpha -> 0 in its allowance lim / (alpha H |grad v|)) and 'N_eff'."""
    if dt > 0.0:
        sim.evaluate(dt=dt)
    at = np.argsort(sim.state.ids.astype(np.int64))
    names = ("H", "rho", "n", "grad_rho", "J", "acc", "kappa")
    out = {k: np.array(v)[at] for k, v in zip(names, sim.host(*names))}
    out["N_eff"] = 4.0 * np.pi / 3.0 * out["H"] ** 3 * out["n"]
    if unlimited:
        be = sim.backend
        be.run_pass("gradients", params=sim.params._replace(alpha_factor=1e-200))
        sim._invalidate()
        out["J_unlimited"] = np.array(sim.host("J")[0])[at]
        be.run_pass("gradients")            # back to the limited gradients
        sim._invalidate()
    return out


def _relative(a, b):
    """Per-particle |a - b| / |b| (vectors and tensors: over the rms magnitude of b)."""
    if a.ndim == 2:
        scale = float(np.sqrt(np.mean(np.sum(b * b, axis=1))))
        return np.sqrt(np.sum((a - b) ** 2, axis=1)) / scale
    return np.abs(a - b) / np.abs(b)


def stats(ours, theirs, mask=None):
    """{'median', 'p99', 'max', 'n'} of :func:`_relative` over ``mask`` (default all);
    vectors also 'projection' = sum ours.theirs / sum theirs^2 (their systematic ratio)."""
    if mask is not None:
        ours, theirs = ours[mask], theirs[mask]
    d = _relative(ours, theirs)
    s = {"median": float(np.median(d)), "p99": float(np.percentile(d, 99)),
         "max": float(np.max(d)), "n": int(len(d))}
    if ours.ndim == 2:
        s["projection"] = float(np.sum(ours * theirs) / np.sum(theirs * theirs))
    return s


def vorticity_gizmo(J):
    """GIZMO's Vorticity from a row-major gradient J[3a+b] = dv_a/dx_b: (J_yz - J_zy,
    J_zx - J_xz, J_xy - J_yx), i.e. -curl v."""
    return np.stack([J[:, 5] - J[:, 7], J[:, 6] - J[:, 2], J[:, 1] - J[:, 3]], axis=1)


def compare(path, overrides=(), base="examples/taylor_green_paper.toml", previous=None,
            raw=False, mask_active=True, info=None):
    """{dataset: stats} of sphles' values against the file's on the particles of ``path``
    (:func:`gizmo_state`; ``raw``: the file as written).  Only the active particles are
    compared (``mask_active``); Vorticity against the unlimited sphles gradient.  ``info``
    (a dict) receives 'N_eff_dev_max' (max |N_eff - N_ngb| of sphles at the compared H),
    't_e', 'active' and 'exact_v' (counts)."""
    st = gizmo_state(path, previous)
    if raw:
        d = st["file"]
        st.update(x=np.mod(d["Coordinates"].astype(np.float64), st["box"]),
                  v=d["Velocities"].astype(np.float64),
                  H=d.get("SmoothingLength", st["H"]).astype(np.float64), t_e=st["time"])
    sim = make_sim(st, overrides, base)
    dt = float(np.max(st["dt"][st["active"]])) if st["t_e"] > 0 and not raw else 0.0
    ours = sphles_fields(sim, dt, unlimited="Vorticity" in st["file"])
    mask = st["active"] if mask_active else None
    ref = st["file"]
    out = {}
    for k, f in FIELDS.items():
        if k not in ref:
            continue
        theirs = ref[k].astype(np.float64)
        if theirs.ndim > 2:                 # sphles writes VelocityGradient as (N, 3, 3)
            theirs = theirs.reshape(len(theirs), -1)
        if k == "Density":
            theirs = st["rho"] if not raw else theirs
        elif k == "SmoothingLength":
            theirs = st["H"] if not raw else theirs
        out[k] = stats(ours[f], theirs, mask)
    if "Vorticity" in ref:
        out["Vorticity"] = stats(vorticity_gizmo(ours["J_unlimited"]),
                                 ref["Vorticity"].astype(np.float64), mask)
    if "Pressure" in ref:
        fl = sim.cfg.fluid
        p = barotropic_pressure(ours["rho"], fl.rho_ref, fl.p_ref, fl.c_s, fl.gamma)
        out["Pressure"] = stats(p, ref["Pressure"].astype(np.float64), mask)
    if info is not None:
        info.update(N_eff_dev_max=float(np.max(np.abs(ours["N_eff"] - sim.params.n_ngb))),
                    t_e=st["t_e"], active=int(st["active"].sum()),
                    exact_v=int(st["exact_v"].sum()))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("snapshot")
    p.add_argument("--previous", default=None,
                   help="GIZMO file of the preceding force evaluation (exact VelPred)")
    p.add_argument("--raw", action="store_true", help="compare the file as written")
    p.add_argument("--set", action="append", default=[], help="config override")
    p.add_argument("--config", default="examples/taylor_green_paper.toml")
    a = p.parse_args()
    info = {}
    res = compare(a.snapshot, a.set, a.config, a.previous, a.raw, info=info)
    if not res:
        sys.exit(f"{a.snapshot}: none of {', '.join(FIELDS)} or Pressure to compare")
    print(f"t_e = {info['t_e']:.12g}: {info['active']} active particles, "
          f"{info['exact_v']} with GIZMO's evaluation velocity exactly; "
          f"max |N_eff - N_ngb| of sphles at the compared H: {info['N_eff_dev_max']:.3g}")
    print("| dataset | particles | median | 99th percentile | max | sum a.a_file / "
          "sum a_file^2 |")
    print("|---|---|---|---|---|---|")
    for k, s in res.items():
        proj = f"{s['projection']:.6f}" if "projection" in s else ""
        print(f"| {k} | {s['n']} | {s['median']:.3e} | {s['p99']:.3e} | {s['max']:.3e} | "
              f"{proj} |")


if __name__ == "__main__":
    main()
