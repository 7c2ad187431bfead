"""Reading GIZMO's mid-step snapshots (benchmarks/gizmo_snapshot_compare.py, docs/gizmo_parity.md)
and GIZMO's two frame-dependent limiters as options (scheme.velocity_reconstruction = gizmo,
scheme.viscous_limiter = gizmo_lab)."""
import os

import h5py
import numpy as np
import pytest

from sphles import Simulation
from sphles.schemes.wcmfm.viscosity import lab_frame_cap

from conftest import load_script

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
BASE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                    "examples", "taylor_green_paper.toml")


def _cmp():
    return load_script("benchmarks/gizmo_snapshot_compare.py")


def test_gizmo_excerpt_undoes_the_half_kick_and_drift_of_gizmos_own_files():
    """64 particles of GIZMO's Re = 1e4 lattice run (tests/data, from the shared reference
    snapshots): at t = 0 the Velocities minus a dt/2 are sphles' initial TGV velocities; the
    file after the first step is drifted from the t = 0 positions with the half-kicked
    velocities (KDK, one global step dt = 14/1024), and with the t = 0 file as ``previous``
    the evaluation velocity is GIZMO's VelPred = v(0) + a(0) dt exactly."""
    G = _cmp()
    s0 = G.gizmo_state(os.path.join(DATA, "gizmo_re1e4_t0_excerpt.hdf5"))
    t1 = os.path.join(DATA, "gizmo_re1e4_t1_excerpt.hdf5")
    s1 = G.gizmo_state(t1, os.path.join(DATA, "gizmo_re1e4_t0_excerpt.hdf5"))
    dt = 14.0 / 1024.0
    assert s0["t_e"] == 0.0 and np.all(s0["active"]) and np.all(s0["exact_v"])
    x, y, z = s0["x"].T
    tgv = np.stack([np.sin(x) * np.cos(y) * np.cos(z), -np.cos(x) * np.sin(y) * np.cos(z),
                    0.0 * x], axis=1)
    assert np.max(np.abs(s0["v"] - tgv)) < 1e-14
    vel0 = s0["file"]["Velocities"]
    assert np.max(np.abs(vel0 - tgv)) > 1e-4         # the file's Velocities are half-kicked
    assert abs(s1["t_e"] - dt) < 1e-15 and np.all(s1["active"]) and np.all(s1["exact_v"])
    assert np.all(s1["dt"] == dt) and s1["time"] > s1["t_e"]
    box = s1["box"]
    drift = (s1["x"] - (s0["x"] + vel0 * dt) + box / 2) % box - box / 2
    assert np.max(np.abs(drift)) < 1e-14
    # the file's positions themselves are 3.9e-8 further along: not at t1
    raw = (s1["file"]["Coordinates"] - (s0["x"] + vel0 * dt) + box / 2) % box - box / 2
    assert np.max(np.abs(raw)) > 1e-9
    a0 = s0["file"]["Acceleration"]
    assert np.max(np.abs(s1["v"] - (s0["v"] + a0 * dt))) < 1e-15
    # the synchronised velocity is VelPred plus (a1 - a0) dt / 2, not VelPred itself
    a1 = s1["file"]["Acceleration"]
    assert np.max(np.abs(s1["v_sync"] - (s1["v"] + (a1 - a0) * dt / 2))) < 1e-15
    assert np.max(np.abs(s1["v_sync"] - s1["v"])) > 1e-5


def _write(path, time, x, v, a, m, H, rho, divv, dt, ids, box):
    with h5py.File(path, "w") as h:
        hd = h.create_group("Header")
        hd.attrs["Time"] = time
        hd.attrs["BoxSize"] = box
        g = h.create_group("PartType0")
        for k, val in (("Coordinates", np.mod(x, box)), ("Velocities", v), ("Acceleration", a),
                       ("Masses", m), ("SmoothingLength", H), ("Density", rho),
                       ("VelocityDivergence", divv), ("TimeStep", np.full(len(m), dt)),
                       ("ParticleIDs", ids + 1)):
            g.create_dataset(k, data=val)


def test_mid_step_file_of_sphles_own_step_is_read_back_to_its_state(tmp_path):
    """sphles' own step written as GIZMO writes it: velocities half-kicked, positions
    drifted 0.3 dt past the step, density and H predicted with a div v.  Read back, the
    state at the step is sphles' to round-off, and sphles re-evaluated there (with the
    previous file's accelerations: the predicted velocity of the step) gives its own
    accelerations; the file as written gives different ones (the comparison can fail)."""
    G = _cmp()
    over = ["case.n=8", "scheme.n_ngb=64", "case.jitter=0.3", "case.seed=4", "fluid.eta=0.01"]
    cfg = G.load_config(BASE, over + ["run.progress_interval=1000"])
    sim = Simulation(cfg)
    D = 0.02
    box = float(sim.box[0])

    def snap():
        at = np.argsort(sim.state.ids)
        acc, rho, J = (np.array(a)[at] for a in sim.host("acc", "rho", "J"))
        return (sim.state.x[at].copy(), sim.state.v[at].copy(), acc, rho,
                sim.state.H[at].copy(), sim.state.m[at].copy(), J[:, 0] + J[:, 4] + J[:, 8],
                sim.state.ids[at].astype(np.int64))

    x0, v0, a0, rho0, H0, m, divv0, ids = snap()
    sim.step(D)
    x1, v1, a1, rho1, H1, _, divv1, _ = snap()
    prev, cur = str(tmp_path / "t0.hdf5"), str(tmp_path / "t1.hdf5")
    _write(prev, 0.0, x0, v0 + a0 * D / 2, a0, m, H0, rho0, divv0, D, ids, box)
    tau = 0.3 * D
    vel = v1 + a1 * D / 2
    _write(cur, D + tau, x1 + vel * tau, vel, a1, m, H1 * np.exp(divv1 * tau / 3),
           rho1 * np.exp(-divv1 * tau), divv1, D, ids, box)
    st = G.gizmo_state(cur, prev)
    assert abs(st["t_e"] - D) < 1e-15 and np.all(st["exact_v"])
    dx = (st["x"] - x1 + box / 2) % box - box / 2
    assert np.max(np.abs(dx)) < 1e-14
    assert np.max(np.abs(st["v_sync"] - v1)) < 1e-14
    assert np.max(np.abs(st["v"] - (v0 + a0 * D))) < 1e-14       # sphles' own v_pred
    assert np.max(np.abs(st["rho"] / rho1 - 1)) < 1e-14
    assert np.max(np.abs(st["H"] / H1 - 1)) < 1e-14
    same = G.compare(cur, over, BASE, previous=prev)
    assert same["Acceleration"]["max"] < 1e-9, same["Acceleration"]
    assert same["Density"]["max"] < 1e-12 and same["SmoothingLength"]["max"] < 1e-12
    raw = G.compare(cur, over, BASE, raw=True)
    assert raw["Acceleration"]["median"] > 1e-3, raw["Acceleration"]


def _boost_difference(cfg, U, D=0.01):
    """Max |a_boosted - a| after one step of D of the run and of the run boosted by U."""
    a, b = Simulation(cfg), Simulation(cfg.replace([f"case.velocity_offset=[{U[0]}, {U[1]}, "
                                                    f"{U[2]}]"]))
    a.step(D)
    b.step(D)
    ia, ib = np.argsort(a.state.ids), np.argsort(b.state.ids)
    return float(np.max(np.abs(b.acc[ib] - a.acc[ia])))


@pytest.mark.parametrize("option", ["scheme.velocity_reconstruction=gizmo",
                                    "scheme.viscous_limiter=gizmo_lab"])
def test_gizmos_lab_frame_limiters_are_options_that_break_galilean_invariance(cfg_factory,
                                                                             option):
    """Both GIZMO behaviours depend on the frame (docs/gizmo_parity.md): after one step the
    accelerations of the jittered TGV boosted by a uniform velocity differ from the
    unboosted run's beyond round-off with the option, and not without it (the default is
    Galilean invariant to round-off).  A small jitter keeps pairs whose mean velocity
    nearly vanishes (symmetric about the TGV's stagnation points): there the lab-frame cap
    acts, at eta = 0.5 on 8^3 particles."""
    base = ["case.n=8", "scheme.n_ngb=64", "case.jitter=0.01", "case.seed=3", "fluid.eta=0.5",
            "scheme.viscous_limiter=gizmo"]
    U = (0.7, -0.4, 0.3)
    assert _boost_difference(cfg_factory(*base), U) < 1e-12
    assert _boost_difference(cfg_factory(*base, option), U) > 1e-3


def test_lab_frame_cap_bounds_the_face_energy_flux():
    """|F'.u| <= (m_i + m_j)|u|^2 / (4 dt), F' parallel to F; no cap before the first step
    and none where the bound holds."""
    F = (0.3, -0.2, 0.1)
    u = (0.01, 0.02, -0.005)
    m, dt_inv = 0.02, 50.0
    Fl = np.array(lab_frame_cap(*F, *u, m, m, dt_inv))
    cap = 0.25 * 2 * m * float(np.dot(u, u)) * dt_inv
    assert abs(abs(Fl @ np.array(u)) - cap) < 1e-15
    assert np.allclose(np.cross(Fl, F), 0.0, atol=1e-16)
    assert lab_frame_cap(*F, *u, m, m, 0.0) == F
    small = tuple(1e-6 * f for f in F)
    assert lab_frame_cap(*small, *u, m, m, dt_inv) == small


GIZMO_BEHAVIOURS = ["fluid.p_ref=24.975024975024975", "fluid.gamma=1.001",
                    "scheme.velocity_reconstruction=gizmo", "scheme.viscous_limiter=gizmo_lab"]


def test_star_pressure_gizmo_matches_gizmos_accelerations_on_its_own_t1_state():
    """GIZMO's whole state at its force evaluation at t = 1.005859375 and the one before
    (Re = 100 jittered start, viscosity off, every step 10/1024: tests/data
    gizmo_eq1024_inv_t1_*.hdf5, docs/gizmo_parity.md): with GIZMO's three behaviours and
    scheme.star_pressure = gizmo, sphles' accelerations equal GIZMO's to 1e-5 of the rms
    at the 99th percentile and 3e-4 at most (measured 4.3e-7 median, 3.5e-6, 1.0e-4).
    With sphles' own star pressure the 128 particles at faces whose HLLC p* exceeds GIZMO's
    bound differ by up to 0.99 of the rms (measured; docs/gizmo_parity.md)."""
    G = _cmp()
    cur = os.path.join(DATA, "gizmo_eq1024_inv_t1_001.hdf5")
    prev = os.path.join(DATA, "gizmo_eq1024_inv_t1_000.hdf5")
    info = {}
    res = G.compare(cur, GIZMO_BEHAVIOURS + ["fluid.eta=0", "scheme.star_pressure=gizmo",
                                             "run.threads=1"], BASE, previous=prev, info=info)
    assert info["active"] == 13824 and info["exact_v"] == 13824
    assert res["Density"]["max"] < 1e-14
    a = res["Acceleration"]
    assert a["median"] < 2e-6 and a["p99"] < 1e-5 and a["max"] < 3e-4, a
