"""GIZMO parity (docs/method.md sections 1-5): the viscous flux and its limiter, the face
viscosity, the safeguards (positivity, more neighbours, leaky faces; the p* cap is in
test_riemann.py), the initial-state check and the energy budget of series.csv."""
import math
import os

import numpy as np
import pytest

from sphles import Simulation, load_config
from sphles.cases import make_initial_state
from sphles.config import ConfigError
from sphles.diagnostics.energy import series_row
from sphles.physics.eos import barotropic_internal_energy, barotropic_pressure
from sphles.schemes.wcmfm.flux import pair_flux
from sphles.schemes.wcmfm.geometry import face_closure_error, neighbour_factor
from sphles.schemes.wcmfm.gradients import positivity_factor
from sphles.physics.geometry import sym3_apply
from sphles.schemes.wcmfm.viscosity import deviatoric_stress, gizmo_viscous_face_force
from sphles.reference import GIZMO_RUNS, ensemble_mean, gizmo_series
from sphles.schemes.wcmfm.scheme import make_params

from conftest import load_script


def _gizmo(J, Jj, dv, x, eta, A, dt, m=0.02, c=5.0):
    r = float(np.linalg.norm(x))
    a = float(np.linalg.norm(A))
    return np.array(gizmo_viscous_face_force(tuple(J), tuple(Jj), *dv, *x, r, 1.0 / r, eta, *A,
                                             a, *(np.asarray(A) / a), 1.0, 1.0, m, m, c,
                                             1.0 / dt if dt > 0 else 0.0))


def test_paper_configuration_follows_gizmo():
    cfg = load_config("examples/taylor_green_paper.toml")
    assert cfg.scheme.viscosity_average == "harmonic"
    assert cfg.scheme.viscous_limiter == "gizmo"
    # older configurations with a boolean limiter still load
    assert load_config(None, ["scheme.viscous_limiter=true"]).scheme.viscous_limiter == "energy"


def test_gizmo_viscous_force_is_the_mean_gradient_flux_of_a_linear_field():
    """v = G x: both particles carry the exact gradient, the two-point estimate agrees, so no
    limiter acts and F = tau(G) . A exactly (the 'energy' mode's two-point corrected face
    gradient gives the same here, but differs on curved fields)."""
    G = np.array([[0.3, 1.2, -0.4], [0.1, -0.5, 0.7], [-0.2, 0.6, 0.2]])
    x = np.array([0.21, -0.08, 0.13])
    A = 0.05 * x / np.linalg.norm(x) + np.array([0.003, -0.002, 0.001])
    F = _gizmo(G.ravel(), G.ravel(), G @ x, x, 1e-2, A, 0.02)
    exact = np.array(sym3_apply(deviatoric_stress(tuple(G.ravel()), 1e-2), *A))
    assert np.allclose(F, exact, rtol=1e-13, atol=0)
    assert F @ (G @ x) > 0      # dissipative: pulls i towards j's velocity


def test_gizmo_viscous_force_never_does_positive_work_and_is_bounded():
    """Random gradients and velocity jumps (noise: J unrelated to dv): the limited pair force
    on i never has F . (v_j - v_i) < 0, and |F . dv| dt <= (m_i + m_j) |dv|^2 / 4."""
    rng = np.random.default_rng(3)
    dropped = 0
    for _ in range(3000):
        J, Jj = rng.normal(size=9), rng.normal(size=9)
        x = rng.normal(size=3) * 0.2
        dv = rng.normal(size=3) * 0.1
        A = rng.normal(size=3) * 0.02
        dt = 0.02
        F = _gizmo(J, Jj, dv, x, 0.05, A, dt)
        work = F @ dv
        assert work >= -1e-8 * np.linalg.norm(F) * np.linalg.norm(dv)
        assert abs(work) * dt <= 0.25 * 0.04 * (dv @ dv) * (1 + 1e-12)
        dropped += not F.any()
    assert dropped > 0           # the work test did act on some noisy pairs


def test_gizmo_viscous_component_against_the_two_point_flux_is_dropped():
    """Mean gradient says one thing, the particles' velocities the opposite: the x component
    of the flux, which opposes the two-point estimate, goes (the 'energy' mode would keep a
    part of it)."""
    G = np.zeros((3, 3))
    G[0, 1] = 1.0                       # dv_x/dy = +1 from the gradients
    x = np.array([0.0, 0.2, 0.0])
    dv = np.array([-0.2, 0.0, 0.0])     # but v_x falls from i to j
    A = np.array([0.0, 0.05, 0.0])
    F = _gizmo(G.ravel(), G.ravel(), dv, x, 1e-2, A, 0.02)
    assert F[0] == 0.0


def test_harmonic_face_viscosity_where_one_side_has_no_eddy_viscosity(cfg_factory):
    """The paper configuration's face viscosity is the harmonic mean of eta + eta_SFS: a pair
    with eta_SFS = 0 on one side sees at most 2 eta, not eta + eta_SFS/2."""
    from sphles.schemes.wcmfm.viscosity import VISCOSITY_AVERAGES, face_viscosity
    cfg = load_config("examples/taylor_green_paper.toml")
    mode = VISCOSITY_AVERAGES[cfg.scheme.viscosity_average]
    eta = cfg.fluid.eta
    assert face_viscosity(eta, 100 * eta, 0.0, mode) < 2 * eta


def test_positivity_factor_keeps_the_extrapolation_positive():
    """A steep density gradient (the plain limiter allows f - |g| d_max < 0 because
    lim / (alpha H) reaches 4 lim / H): limited, f - |g| d_max >= f_min / 2 >= 0."""
    f, d_minus, lim, d_max = 1.0, -0.9, 0.9, 1.0
    g = 3.0                                  # f - g d_max = -2 unlimited
    b = positivity_factor(f, g, d_minus, lim, d_max)
    assert b < 1
    assert f - b * g * d_max >= 0.5 * (f + d_minus) - 1e-15
    # a gentle gradient is untouched
    assert positivity_factor(1.0, 0.01, -0.01, 0.01, 1.0) == 1.0


def test_neighbour_factor():
    assert neighbour_factor(1.0, 0.0) == 1.0
    assert neighbour_factor(100.0, 0.35) == 1.0
    assert abs(neighbour_factor(1100.0, 0.0) - math.sqrt(2.0)) < 1e-15
    assert abs(neighbour_factor(1.0, 0.525) - 1.5) < 1e-15
    assert neighbour_factor(1e9, 5.0) == 2.0


def test_face_closure_error_vanishes_on_a_lattice_and_grows_near_a_hole(cfg_factory):
    """On the lattice FCE and |sum A|/sum|A| are round-off and the H solve keeps N_ngb; with
    two planes of particles removed, the particles at the edge of the gap have FCE and
    closure errors orders of magnitude above round-off."""
    cfg = cfg_factory("case.name=uniform", "case.n=12", "fluid.c_s=1.0", "fluid.p_ref=0.25",
                      "fluid.eta=0.0")
    sim = Simulation(cfg)
    fce, closure, nf = sim.host("fce", "closure", "ngb_factor")
    assert np.max(fce) < 1e-12 and np.max(closure) < 1e-12 and np.all(nf == 1.0)
    st = make_initial_state(cfg)
    keep = st.x[:, 0] > 2.0 * (2 * math.pi / 12)           # remove two planes of particles
    st.x, st.v, st.m, st.ids = st.x[keep], st.v[keep], st.m[keep], np.arange(keep.sum())
    st.H = np.zeros(keep.sum())
    sim = Simulation(cfg, state=st)
    fce, closure = sim.host("fce", "closure")
    assert fce.max() > 0.05 and closure.max() > 0.05


def test_more_neighbours_where_the_factor_asks_for_them(cfg_factory):
    """The H solve targets N_ngb * ngb_factor: particles given factor 1.5 end with
    N_eff = 192 +- 1.5 * tolerance, the others with 128; one pass later the factor is back at
    1 (a lattice is well conditioned and closed)."""
    cfg = cfg_factory("case.name=uniform", "case.n=12", "fluid.c_s=1.0", "fluid.p_ref=0.25",
                      "fluid.eta=0.0")
    sim = Simulation(cfg)
    f = np.ones(sim.n)
    f[::7] = 1.5
    sim.backend.upload({"ngb_factor": f})
    sim.evaluate("v")
    H, n, nf = sim.host("H", "n", "ngb_factor")
    n_eff = 4 * math.pi / 3 * H ** 3 * n
    tol = max(0.05, cfg.scheme.n_ngb / 640)
    assert np.all(np.abs(n_eff - cfg.scheme.n_ngb * f) <= tol * f + 1e-9)
    assert np.all(nf == 1.0)


def test_face_closure_error_of_a_one_sided_stencil_triggers_the_safeguards():
    """Neighbours only in a half-space (a free surface): FCE is large enough to ask for more
    neighbours; a full stencil gives zero."""
    from sphles.kernels import kernel_id, kernel_w
    from sphles.physics.geometry import mls_inverse
    from sphles.schemes.wcmfm.geometry import FCE_MORE_NEIGHBOURS
    kid, H = kernel_id("wendland_c4"), 3.1
    g = np.arange(-3, 4, dtype=float)
    pts = np.array([(a, b, c) for a in g for b in g for c in g if 0 < a * a + b * b + c * c])
    def fce_of(p):
        w = np.array([kernel_w(kid, float(np.linalg.norm(q)), H) for q in p])
        E = np.einsum("i,ij,ik->jk", w, p, p)
        s = (w[:, None] * p).sum(axis=0)
        E6 = (E[0, 0], E[0, 1], E[0, 2], E[1, 1], E[1, 2], E[2, 2])
        B, _ = mls_inverse(E6)
        return face_closure_error(B, tuple(s), E6, kid)
    assert fce_of(pts) < 1e-12
    corner = pts[(pts[:, 0] >= 0) & (pts[:, 1] >= 0) & (pts[:, 2] >= 0)]
    assert neighbour_factor(1.0, fce_of(corner)) > 1.0
    assert fce_of(corner) > FCE_MORE_NEIGHBOURS


def test_leaky_face_uses_first_order_states():
    """0.5 (FCE_a + FCE_b) > 1: the pair's flux is the one of zero gradients."""
    P = lambda rho, vx, fce: (0.01, 1.0, rho, 6.25 + 25 * (rho - 1), vx, 0.0, 0.0, 0.01, fce,
                              5.0, 1.0)
    B = (100.0, 0.0, 0.0, 100.0, 0.0, 100.0)
    g = (3.0, 0.0, 0.0)
    J = (1.0,) + (0.0,) * 8
    z3, z9 = (0.0,) * 3, (0.0,) * 9
    args = (0.3, 0.0, 0.0, 0.3, 1.0 / 0.3)
    prm = make_params(load_config(None, ["fluid.eta=0"]), None)
    leaky = pair_flux(*args, P(1.0, 0.0, 1.5), B, g, g, J, 0.0,
                      P(1.01, 0.1, 1.5), B, g, g, J, 0.0, prm)
    first = pair_flux(*args, P(1.0, 0.0, 0.0), B, z3, z3, z9, 0.0,
                      P(1.01, 0.1, 0.0), B, z3, z3, z9, 0.0, prm)
    second = pair_flux(*args, P(1.0, 0.0, 0.0), B, g, g, J, 0.0,
                       P(1.01, 0.1, 0.0), B, g, g, J, 0.0, prm)
    assert leaky == first and leaky != second


def test_initial_state_that_cannot_work_is_refused(cfg_factory):
    cfg = load_config("examples/taylor_green_paper.toml", ["fluid.c_s=0.05", "case.n=8"])
    with pytest.raises(ConfigError, match="positive densities need fluid.c_s > "):
        make_initial_state(cfg)


def test_energy_budget_columns(cfg_factory):
    """e_int = (1/V) sum m u(rho), e_tot = e_v + e_int, volume_ratio = sum V / V_box, the
    closure error columns: compared with the fields."""
    cfg = cfg_factory("case.n=10", "fluid.eta=0.01")
    sim = Simulation(cfg)
    sim.step()
    row = series_row(sim)
    V = float(np.prod(sim.box))
    m, rho, vol, closure = sim.host("m", "rho", "vol", "closure")
    fl = cfg.fluid
    e_int = sum(mi * barotropic_internal_energy(r, fl.rho_ref, fl.p_ref, fl.c_s, fl.gamma)
                for mi, r in zip(m, rho)) / V
    assert abs(row["e_int"] - e_int) < 1e-12 * max(abs(e_int), 1e-12)
    assert abs(row["e_tot"] - row["e_v"] - row["e_int"]) < 1e-15
    assert abs(row["volume_ratio"] - vol.sum() / V) < 1e-13
    assert row["closure_median"] == np.median(closure)
    assert row["closure_max"] == closure.max() > 0
    # the lattice bias of the kernel sum: sum V_i slightly below V_box at N_ngb = 128
    assert 0.99 < row["volume_ratio"] < 1.0


@pytest.mark.parametrize("gamma", [1.0, 1.001, 4.0, 7.0])
def test_internal_energy_is_the_work_of_compression(gamma):
    """du/drho = p/rho^2 (finite difference) and u(rho_ref) = 0, for the linear EOS and the
    Tait form."""
    args = (1.0, 6.25, 5.0, gamma)
    assert barotropic_internal_energy(1.0, *args) == 0.0
    for rho in (0.9, 1.0, 1.07):
        h = 1e-6
        du = (barotropic_internal_energy(rho + h, *args)
              - barotropic_internal_energy(rho - h, *args)) / (2 * h)
        p = barotropic_pressure(rho, *args)
        assert abs(du - p / rho ** 2) < 1e-7 * max(1.0, abs(p))


def test_gizmo_reference_series_ship_with_the_package():
    g = gizmo_series("gizmo_re100_n24_p25")
    assert g["t"][0] == 0.0 and abs(g["e_v"][0] - 0.125) < 1e-12
    with pytest.raises(ValueError):
        gizmo_series("nonsense")
    for name in GIZMO_RUNS:                 # every listed run loads and starts at e_v = 1/8
        s = gizmo_series(name)
        assert s["t"][0] == 0.0 and abs(s["e_v"][0] - 0.125) < 1e-9, name
        assert np.all(np.diff(s["t"]) > 0) and s["t"][-1] >= 10.0 - 1e-9, name
    runs = [gizmo_series(f"gizmo_re100_n24_p25_jitter_{k}") for k in (1, 2, 3)]
    t = np.linspace(0.0, 10.0, 101)
    mean = ensemble_mean(runs, t)
    each = np.array([np.interp(t, r["t"], r["e_v"]) for r in runs])
    assert np.all(each.min(axis=0) <= mean) and np.all(mean <= each.max(axis=0))
    assert abs(mean[10] - np.mean(each[:, 10])) < 1e-15


def _benchmark(name):
    """benchmarks/<name>.py as a module."""
    return load_script(f"benchmarks/{name}.py")


def test_snapshot_comparison_finds_a_run_equal_to_itself_and_a_changed_one_not(tmp_path):
    """benchmarks/gizmo_snapshot_compare.py on sphles' own t = 0 snapshot of a jittered
    lattice (GIZMO's layout): H, density and acceleration agree to round-off with the same
    physics; with p_ref 25 instead of 6.25 the closure force p_ref sum_j A_ij of the jittered
    faces changes the accelerations well beyond it (the comparison can fail)."""
    from sphles.cli import main as cli_main
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    over = ["case.n=8", "scheme.n_ngb=64", "case.jitter=0.3", "case.seed=5", "fluid.eta=0.01"]
    out = tmp_path / "run"
    args = ["run", os.path.join(root, "examples/taylor_green_paper.toml"), "--output",
            str(out), "--force", "--no-plot", "--set", "run.max_steps=1", "--set",
            "run.snapshot_times=[0.0]", "--set", "run.progress_interval=1000"]
    assert cli_main(args + [a for o in over for a in ("--set", o)]) == 0
    snap = str(sorted(out.glob("snapshot_*.h5"))[0])
    cmp = _benchmark("gizmo_snapshot_compare")
    base = os.path.join(root, "examples/taylor_green_paper.toml")
    same = cmp.compare(snap, over, base)
    assert set(same) >= {"SmoothingLength", "Density", "Acceleration"}
    for k, st in same.items():
        assert st["max"] < 1e-10, (k, st)
    assert abs(same["Acceleration"]["projection"] - 1.0) < 1e-12
    other = cmp.compare(snap, over + ["fluid.p_ref=25.0"], base)
    assert other["Acceleration"]["median"] > 1e-4
    assert other["SmoothingLength"]["max"] < 1e-10       # geometry does not see p_ref


def test_block_step_emulation_without_short_steps_is_the_fixed_step_leapfrog(cfg_factory):
    """benchmarks/gizmo_block_steps.py: with every particle on the long bin (--mode global) a
    block step is sphles' own kick-drift-kick with that fixed step, to round-off, also across
    the neighbour-list rebuilds that re-sort the particles (the order of the ids changes)."""
    bs = _benchmark("gizmo_block_steps")
    over = ["case.n=8", "scheme.n_ngb=64", "case.jitter=0.3", "case.seed=2", "fluid.eta=0"]
    D = 0.05
    a, b = Simulation(cfg_factory(*over)), Simulation(cfg_factory(*over))
    ids0 = b.backend.own("ids").copy()
    for _ in range(12):
        a.step(D)
        bs.block_step(b, False, D)
    assert not np.array_equal(b.backend.own("ids"), ids0)     # a re-sort happened
    ia, ib = np.argsort(a.state.ids), np.argsort(b.state.ids)
    for k in ("x", "v"):
        A, B = getattr(a.state, k)[ia], getattr(b.state, k)[ib]
        assert np.max(np.abs(A - B)) < 1e-12 * np.max(np.abs(A)), k
    assert abs(b.t - a.t) < 1e-15
