"""Conservation, invariance and accuracy of the full scheme on small particle numbers."""
import io
import math

import numpy as np
import pytest

from sphles import Simulation, load_config
from sphles.cases import make_initial_state

from conftest import galilean_differences, kinetic_energy, plane_wave_phase_speed


def _run_to(sim, T):
    ts, es = [sim.t], [kinetic_energy(sim)]
    while sim.t < T - 1e-12:
        sim.step(min(sim.dt, T - sim.t))
        ts.append(sim.t)
        es.append(kinetic_energy(sim))
    return np.array(ts), np.array(es)


def test_mass_exact_and_momentum_round_off_in_disordered_flow(cfg_factory):
    cfg = cfg_factory("case.name=uniform", "case.n=10", "case.jitter=0.8", "fluid.c_s=1.0",
                      "fluid.p_ref=0.25", "fluid.eta=0.01")
    st = make_initial_state(cfg)
    rng = np.random.default_rng(7)
    st.v = rng.normal(size=st.v.shape) * 0.3
    st.m = st.m * (1.0 + 0.2 * rng.random(st.n))       # unequal masses
    sim = Simulation(cfg, state=st)
    m0 = sim.state.m[np.argsort(sim.state.ids)].copy()
    p0 = (sim.state.m[:, None] * sim.state.v).sum(axis=0)
    scale = float(np.sum(sim.state.m * np.linalg.norm(sim.state.v, axis=1)))
    for _ in range(60):
        sim.step()
    p1 = (sim.state.m[:, None] * sim.state.v).sum(axis=0)
    assert np.array_equal(sim.state.m[np.argsort(sim.state.ids)], m0)   # every mass exact
    assert sim.list_builds > 1                       # particles were re-sorted meanwhile
    assert np.max(np.abs(p1 - p0)) < 1e-13 * scale
    assert kinetic_energy(sim) < 0.5 * float(np.sum(st.m * np.sum(st.v ** 2, 1))) / np.prod(sim.box)


def test_pair_forces_sum_to_zero(cfg_factory):
    cfg = cfg_factory("case.name=uniform", "case.n=9", "case.jitter=0.9", "fluid.eta=0.1")
    st = make_initial_state(cfg)
    st.v = np.random.default_rng(8).normal(size=st.v.shape)
    sim = Simulation(cfg, state=st)
    total = sim.force.sum(axis=0)
    assert np.max(np.abs(total)) < 1e-13 * np.abs(sim.force).sum()


@pytest.mark.parametrize("upwind", [(), ("scheme.upwind_scale=0.3",),
                                    ("scheme.upwind_scale=0.3", 'scheme.upwind_switch="jump"'),
                                    ('scheme.star_pressure="gizmo"', "fluid.gamma=1.001",
                                     "fluid.p_ref=24.975024975024975")])
def test_galilean_invariance_lagrangian(cfg_factory, upwind):
    """A uniform velocity added to the TGV leaves the comoving flow unchanged (to
    round-off, amplified only mildly over a few steps), also with the low-Mach options."""
    dv, dx = galilean_differences(cfg_factory("case.n=12", "fluid.eta=0.001", *upwind),
                                  np.array([0.7, -0.45, 0.3]))
    assert dv < 1e-11 and dx < 1e-11


def _sound_speed(cfg_factory, n):
    cfg = cfg_factory("case.name=sound_wave", f"case.n={n}", "case.layers=8",
                      "case.amplitude=1e-3", "fluid.c_s=1.0", "fluid.p_ref=1.0", "fluid.eta=0")
    return plane_wave_phase_speed(Simulation(cfg), 1.0)


def test_sound_wave_speed_and_convergence(cfg_factory):
    """Phase speed of a plane wave over one period (c_s = 1): within 1 % at 64 particles
    per wavelength, and the error falls at second order (measured 1.8 % -> 0.5 %)."""
    c32 = _sound_speed(cfg_factory, 32)
    c64 = _sound_speed(cfg_factory, 64)
    assert abs(c64 - 1.0) < 0.01
    order = math.log2(abs(c32 - 1.0) / abs(c64 - 1.0))
    assert order > 1.5


def _tgv2d_rate(cfg_factory, n, *extra):
    nu = 0.05
    cfg = cfg_factory("case.name=taylor_green_2d", f"case.n={n}", "case.layers=8",
                      "case.velocity=0.2", "fluid.c_s=2.0", "fluid.p_ref=1.0",
                      f"fluid.eta={nu}", *extra)
    ts, es = _run_to(Simulation(cfg), 1.0)
    m = ts > 0.1
    return -np.polyfit(ts[m], np.log(es[m]), 1)[0] / (4 * nu)


def test_viscous_2d_taylor_green_decay_rate(cfg_factory):
    """e_v of the 2-D TGV decays as exp(-4 nu k^2 t) (k = 1).  Ma = 0.1, nu = 0.05.
    The numerical part (mostly HLLC's upwind term, docs/results.md) is 13 % at 16 and
    1.9 % at 32 particles per 2 pi; we require < 6 % at 32 and that the error falls with
    resolution."""
    r16 = _tgv2d_rate(cfg_factory, 16)
    r32 = _tgv2d_rate(cfg_factory, 32)
    assert abs(r32 - 1.0) < 0.06
    assert abs(r32 - 1.0) < 0.5 * abs(r16 - 1.0)


def test_upwind_switch_cuts_the_numerical_dissipation_of_the_2d_decay(cfg_factory):
    """The low-Mach option (upwind_switch = jump, floor 0.4 as in
    examples/taylor_green_low_mach.toml; docs/results.md): at 16 particles per 2 pi the paper
    configuration decays 13 % too fast, the option within 5 % (measured -0.9 %); the error
    must shrink by more than half."""
    paper = _tgv2d_rate(cfg_factory, 16) - 1.0
    low_mach = _tgv2d_rate(cfg_factory, 16, 'scheme.upwind_switch="jump"',
                           "scheme.upwind_scale=0.4") - 1.0
    assert abs(low_mach) < 0.05
    assert abs(low_mach) < 0.5 * abs(paper)


def test_taylor_green_3d_short_run(cfg_factory):
    cfg = cfg_factory("case.n=16")
    sim = Simulation(cfg)
    assert abs(kinetic_energy(sim) - 0.125) < 1e-14
    ts, es = _run_to(sim, 0.3)
    assert np.all(np.isfinite(sim.state.v)) and np.all(np.isfinite(sim.fields["rho"]))
    rate = np.diff(es) / np.diff(ts)
    assert np.all(rate < 0)                          # monotone decay
    # smooth: the dissipation rate changes by < 1 % of itself from step to step
    assert np.max(np.abs(np.diff(rate))) < 0.01 * np.max(np.abs(rate))
    assert 0.85 < es[-1] / es[0] < 1.0
    assert np.max(np.abs(sim.fields["rho"] - 1.0)) < 0.05


JITTER = 0.2   # at 0.4 the p* bound and the positivity limiter act: forces differ by 6 %


def test_relative_flux_pressure_removes_the_p_ref_force(cfg_factory):
    """scheme.flux_pressure = "relative" (p* - p_ref in the momentum flux): on a jittered
    state whose faces do not close, the forces no longer depend on p_ref (they do, by
    p_ref sum_j A_ij, with the absolute pressure), and momentum stays conserved."""
    def forces(p_ref, mode):
        cfg = cfg_factory("case.name=uniform", "case.n=9", f"case.jitter={JITTER}",
                          "fluid.eta=0.01", f"fluid.p_ref={p_ref}",
                          f"scheme.flux_pressure={mode}")
        st = make_initial_state(cfg)
        st.v = np.random.default_rng(3).normal(size=st.v.shape) * 0.1
        sim = Simulation(cfg, state=st)
        return sim.force[np.argsort(sim.state.ids)], sim.force.sum(axis=0)
    lo, _ = forces(6.25, "relative")
    hi, total = forces(25.0, "relative")
    scale = float(np.abs(lo).max())
    assert np.abs(hi - lo).max() < 1e-10 * scale
    assert np.abs(total).max() < 1e-13 * float(np.abs(hi).sum())
    a_lo, _ = forces(6.25, "absolute")
    a_hi, _ = forces(25.0, "absolute")
    assert np.abs(a_hi - a_lo).max() > 1e-3 * scale     # the closure-error force is there


def test_relaxed_start_orders_a_random_arrangement_and_samples_the_vortex(tmp_path):
    """case.relax_steps (sphles.relaxation): the damped relaxation of a random arrangement
    (each particle anywhere in its lattice cell) lowers the median face-closure error by more
    than 10x in 40 steps (measured at 8^3, N_ngb = 64: 0.12 -> ~0.005); the run's start has
    the Taylor-Green density at the particles (masses rho_TGV V_i: to the density solve's
    tolerance) and no net momentum; benchmarks/relaxed_start.py's snapshot is the same start."""
    from pathlib import Path
    from conftest import load_script
    from sphles.cases import taylor_green_fields
    from sphles.relaxation import relax
    from sphles.runner import make_simulation
    root = Path(__file__).resolve().parents[1]
    paper = root / "examples/taylor_green_paper.toml"
    sets = ["case.n=8", "scheme.n_ngb=64", "case.jitter=1.0", "run.threads=1",
            "run.progress_interval=1000"]
    cfg = load_config(paper, sets + ["case.relax_steps=40", "case.relax_damping=0.9"])
    _, history = relax(Simulation, cfg, 40, 0.9, every=20)
    assert history[-1][1] < 0.1 * history[0][1]
    sim = Simulation(cfg)
    st = sim.state
    _, rho = taylor_green_fields(cfg, st.x)
    assert np.max(np.abs(sim.fields["rho"] / rho - 1.0)) < 1e-6
    assert np.max(np.abs((st.m[:, None] * st.v).sum(axis=0))) < 1e-12 * np.sum(st.m)

    out = tmp_path / "relaxed.h5"
    load_script("benchmarks/relaxed_start.py").main(
        ["--config", str(paper), "--n", "8", "--steps", "40", "--damping", "0.9",
         "--threads", "1", "--set", "scheme.n_ngb=64", "-o", str(out)])
    snap = make_simulation(load_config(paper, sets + ["case.name=snapshot",
                                                      f"case.file={out}"])).state
    i, j = np.argsort(st.ids), np.argsort(snap.ids)
    for a, b in ((st.x, snap.x), (st.v, snap.v), (st.m, snap.m)):
        assert np.max(np.abs(a[i] - b[j])) < 1e-12


@pytest.mark.parametrize("extra, says", [
    (["case.jitter=0.0"], "case.jitter > 0"),
    (["case.jitter=1.0", "case.name=sound_wave"], "only the taylor_green case"),
])
def test_relaxed_start_refuses_what_it_cannot_do(extra, says):
    from sphles.config import ConfigError
    with pytest.raises(ConfigError, match=says):
        load_config(None, ["case.relax_steps=10", *extra])


def test_relaxed_start_of_delta_plus_sph_is_its_shifting_equilibrium():
    """delta+-SPH relaxes by its own particle shifting (docs/noise_mitigation.md): the median
    kernel closure of a random arrangement falls by more than 3x in 40 steps (measured at
    12^3: 0.091 -> 0.025, its level to 200 steps); its start carries the Taylor-Green density
    exactly (masses rho_TGV V_box / N, initial_fields' rho = m / (V_box / N)) with no net
    momentum, and the particles are the relaxed ones, not the jittered lattice."""
    from sphles.cases import taylor_green_fields
    from sphles.relaxation import relax
    sets = ["case.n=12", "scheme.method=delta_plus_sph", "case.jitter=1.0", "run.threads=1",
            "run.progress_interval=1000", "case.relax_damping=0.9"]
    cfg = load_config(None, sets + ["case.relax_steps=40"])
    _, history = relax(Simulation, cfg, 40, 0.9, every=40, stream=io.StringIO())
    assert history[-1][1] < history[0][1] / 3.0
    sim = Simulation(cfg)
    st = sim.state
    _, rho = taylor_green_fields(cfg, st.x)
    assert np.max(np.abs(sim.host("rho")[0] / rho - 1.0)) < 1e-14
    assert np.max(np.abs((st.m[:, None] * st.v).sum(axis=0))) < 1e-12 * np.sum(st.m)
    jittered = Simulation(load_config(None, sets + ["case.relax_steps=0"])).state
    i, j = np.argsort(st.ids), np.argsort(jittered.ids)
    d = np.abs(st.x[i] - jittered.x[j])
    d = np.minimum(d, 2 * np.pi - d)
    assert np.median(d) > 1e-3 * (2 * np.pi / 12)


def test_a_relaxed_run_keeps_its_start_for_analysis(tmp_path, monkeypatch):
    """A run with case.relax_steps and no snapshot at t = 0 writes initial_state.h5 (the
    relaxed start); analysis takes the initial positions from it and never rebuilds the
    start (which would re-run the relaxation: minutes at 32^3, hours at 128^3)."""
    import sphles.cases
    from sphles.diagnostics.analyze import _initial_state, list_snapshots
    from sphles.io.snapshots import INITIAL_STATE, read_snapshot
    from sphles.runner import run
    sets = ["case.n=8", "scheme.n_ngb=64", "case.jitter=1.0", "case.relax_steps=4",
            "run.threads=1", "run.max_steps=2", "run.t_end=1.0", "run.snapshot_times=[]",
            "run.progress_interval=1000"]
    cfg = load_config(None, sets)
    sim = run(cfg, tmp_path / "relaxed", stream=io.StringIO())
    start = Simulation(load_config(None, sets)).state        # the same start, rebuilt
    kept = read_snapshot(tmp_path / "relaxed" / INITIAL_STATE)
    i, j = np.argsort(start.ids), np.argsort(kept["ParticleIDs"])
    assert np.max(np.abs(start.x[i] - kept["Coordinates"][j])) < 1e-12
    assert sim.step_count == 2

    def no_rebuild(cfg):
        raise AssertionError("analysis rebuilt the start")
    monkeypatch.setattr(sphles.cases, "make_initial_state", no_rebuild)
    rd = tmp_path / "relaxed"
    x0, ids0 = _initial_state(rd, list_snapshots(rd), cfg)
    assert np.array_equal(np.asarray(ids0), kept["ParticleIDs"])
    # a relaxed run without the file (written before it was kept): no tracer, no rebuild
    (rd / INITIAL_STATE).unlink()
    said = io.StringIO()
    assert _initial_state(rd, list_snapshots(rd), cfg, said) is None
    assert "re-run the relaxation" in said.getvalue()

    # with a snapshot at t = 0 the start is there already: nothing extra is written
    run(load_config(None, sets[:-2] + ["run.snapshot_times=[0.0]"]), tmp_path / "snap0",
        stream=io.StringIO())
    assert not (tmp_path / "snap0" / INITIAL_STATE).exists()
    assert list_snapshots(tmp_path / "snap0")
