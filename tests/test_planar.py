"""The native 2-D mode (case.dimension = 2): the kernels' planar normalisations, the planar
MLS inverse, a lattice at rest, conservation and the Taylor-Green vortex's decay, and the
configuration's choices and refusals (docs/method.md section 7b)."""
import math

import numpy as np
import pytest

from sphles import Simulation, load_config
from sphles.config import ConfigError
from sphles.kernels import (KERNEL_IDS, PLANAR, kernel_dimension, kernel_id, kernel_w,
                            kernel_w_dh, kernel_w_dw, kernel_w_f_inv, planar_neighbour_number)
from sphles.physics.geometry import mls_apply, mls_inverse_for


@pytest.mark.parametrize("name", list(KERNEL_IDS))
def test_planar_kernels_are_normalised_in_two_dimensions(name):
    """int_0^H 2 pi r W(r, H) dr = 1 for the planar id (and 4 pi r^2 for the 3-D one), to the
    quadrature's 1e-9 (Simpson on 20 000 intervals of a C^2 polynomial piece)."""
    H = 1.7
    r = np.linspace(0.0, H, 20001)

    def simpson(f):
        h = r[1] - r[0]
        return h / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum())
    k2, k3 = kernel_id(name, 2), kernel_id(name, 3)
    assert kernel_dimension(k2) == 2 and kernel_dimension(k3) == 3 and k2 == k3 + PLANAR
    w2 = np.array([kernel_w(k2, float(q), H) for q in r])
    w3 = np.array([kernel_w(k3, float(q), H) for q in r])
    assert simpson(2.0 * math.pi * r * w2) == pytest.approx(1.0, abs=1e-9)
    assert simpson(4.0 * math.pi * r * r * w3) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("name", ["wendland_c4", "cubic_spline"])
def test_planar_kernel_derivatives(name):
    """dW/dr, -W'/r and dW/dH of the planar id against central differences of W (dW/dH =
    -(2 W + r dW/dr)/H in 2-D: the H solve's Newton derivative)."""
    kid, H, e = kernel_id(name, 2), 1.3, 1e-6
    for r in (0.2, 0.5, 0.9):
        w, dw = kernel_w_dw(kid, r, H)
        fd = (kernel_w(kid, r + e, H) - kernel_w(kid, r - e, H)) / (2 * e)
        assert dw == pytest.approx(fd, rel=1e-7)
        w_f, f = kernel_w_f_inv(kid, r, 1.0 / H)
        assert w_f == pytest.approx(w, rel=1e-14) and f == pytest.approx(-dw / r, rel=1e-12)
        _, dh = kernel_w_dh(kid, r, H)
        fd = (kernel_w(kid, r, H + e) - kernel_w(kid, r, H - e)) / (2 * e)
        assert dh == pytest.approx(fd, rel=1e-7)


def test_planar_mls_gradient_is_exact_for_a_linear_field():
    """The 2x2 MLS inverse of a planar neighbourhood (E's z row and column zero): grad f = B
    sum_j W x_ij (f_j - f_i) recovers a linear field's gradient on a random stencil to
    round-off; the 3-D inverse would have to regularise the singular E."""
    rng = np.random.default_rng(3)
    kid, H = kernel_id("wendland_c4", 2), 1.0
    p = rng.uniform(-0.9, 0.9, (40, 2))
    p = p[np.hypot(p[:, 0], p[:, 1]) < H]
    w = np.array([kernel_w(kid, float(np.hypot(*q)), H) for q in p])
    E = np.einsum("i,ij,ik->jk", w, p, p)
    g_true = np.array([0.7, -1.3])
    s = (w[:, None] * p * (p @ g_true)[:, None]).sum(axis=0)
    B, kappa = mls_inverse_for(kid, (E[0, 0], E[0, 1], 0.0, E[1, 1], 0.0, 0.0))
    g = mls_apply(B, (s[0], s[1], 0.0))
    assert np.allclose(g[:2], g_true, rtol=0, atol=1e-13) and g[2] == 0.0
    assert B[2] == B[4] == B[5] == 0.0 and 1.0 <= kappa < 1e4


def _planar(*over):
    return load_config(None, ["run.progress_interval=1e9", "case.dimension=2", *over])


@pytest.mark.parametrize("method", ["wcmfm", "delta_plus_sph"])
def test_planar_lattice_at_rest_stays_at_rest(method):
    """A 16^2 lattice of uniform density at rest: the forces cancel by symmetry, so after 20
    steps every velocity is below 1e-12 of the sound speed (round-off) and the particles
    keep z = 0 and v_z = 0 exactly; the density stays uniform; the H solve finds the
    lattice H of N_ngb neighbours."""
    cfg = _planar("case.name=uniform", "case.n=16", f"scheme.method={method}")
    sim = Simulation(cfg)
    dx = 2.0 * math.pi / 16
    H = math.sqrt(cfg.scheme.n_ngb / math.pi) * dx
    assert np.allclose(sim.state.H, H, rtol=2e-3)
    for _ in range(20):
        sim.step()
    st = sim.state
    assert float(np.abs(st.v).max()) < 1e-12 * cfg.fluid.c_s
    assert np.all(st.x[:, 2] == 0.0) and np.all(st.v[:, 2] == 0.0)
    rho = sim.fields["rho"]        # uniform; the kernel sum's lattice error is O(0.2 %)
    assert np.ptp(rho) < 1e-12 and abs(rho[0] - cfg.fluid.rho_ref) < 1e-2


@pytest.mark.parametrize("method", ["wcmfm", "delta_plus_sph"])
def test_planar_run_conserves_mass_and_momentum(method):
    """A jittered 20^2 vortex with a Galilean boost: total mass exact, momentum to round-off
    of sum |m v| after 15 steps (both schemes' pair forces are antisymmetric bit for bit)."""
    sim = Simulation(_planar("case.name=taylor_green_2d", "case.n=20", "case.jitter=0.5",
                             "case.velocity_offset=[0.3, -0.2, 0.0]",
                             f"scheme.method={method}"))
    st = sim.state
    m0, p0 = float(st.m.sum()), (st.m[:, None] * st.v).sum(axis=0)
    for _ in range(15):
        sim.step()
    st = sim.state
    scale = float(np.sum(st.m * np.linalg.norm(st.v, axis=1)))
    assert float(st.m.sum()) == pytest.approx(m0, rel=1e-14)
    assert np.max(np.abs((st.m[:, None] * st.v).sum(axis=0) - p0)) < 1e-13 * scale
    assert np.all(st.v[:, 2] == 0.0)


def test_planar_vortex_decays_at_the_viscous_rate():
    """The 2-D Taylor-Green vortex (delta+-SPH, 32^2, Re = 10, Ma = 0.1, to t = 2): e_v decays
    as exp(-4 nu t); the fitted rate within 5 % of 4 nu (measured +1.6 % at 32^2 with the
    planar default N_ngb = 50.27, -1.4 % at 30.70; the 3-D Monaghan-Cleary K = 10 in place of
    the planar 8 makes it +26.5 %), its velocity error against the exact field below 4 %
    (measured 1.5 %)."""
    re, t_end = 10.0, 2.0
    cfg = _planar("case.name=taylor_green_2d", "case.n=32", "scheme.method=delta_plus_sph",
                  "fluid.c_s=10", "fluid.p_ref=25", f"fluid.eta={1.0 / re}")
    sim = Simulation(cfg)
    ts, es = [], []
    while sim.t < t_end:
        sim.step()
        st = sim.state
        ts.append(sim.t)
        es.append(float(np.sum(st.m * np.sum(st.v ** 2, axis=1))))
    ts, es = np.array(ts), np.array(es)
    rate = -np.polyfit(ts[ts > 0.2], np.log(es[ts > 0.2]), 1)[0]
    assert rate == pytest.approx(4.0 / re, rel=0.05)
    st = sim.state
    a = math.exp(-2.0 * sim.t / re)
    ue = a * np.sin(st.x[:, 0]) * np.cos(st.x[:, 1])
    ve = -a * np.cos(st.x[:, 0]) * np.sin(st.x[:, 1])
    err = math.sqrt(np.sum((st.v[:, 0] - ue) ** 2 + (st.v[:, 1] - ve) ** 2)
                    / np.sum(ue ** 2 + ve ** 2))
    assert err < 0.04


def test_planar_configuration_choices_and_refusals():
    """case.dimension = 0 is the case's own; N_ngb = 0 is 128 in 3-D, in 2-D WCMFM's planar
    counterpart of it and delta+-SPH's pi 4^2; a 3-D case, sigma (which vanishes in 2-D flows), a model of 3-D
    passes and a z velocity are refused in 2-D with messages that say why."""
    c = load_config(None, ["case.name=taylor_green_2d"])
    assert c.case.dimension == 2
    assert c.scheme.n_ngb == pytest.approx(planar_neighbour_number(128.0), rel=1e-4)
    assert planar_neighbour_number(128.0) == pytest.approx(30.7065, abs=1e-3)
    dp = load_config(None, ["case.name=taylor_green_2d", "scheme.method=delta_plus_sph"])
    assert dp.scheme.n_ngb == pytest.approx(16.0 * math.pi, rel=1e-5)
    c3 = load_config(None, [])
    assert c3.case.dimension == 3 and c3.scheme.n_ngb == 128.0
    # replace resolves the automatic values afresh
    assert c3.replace(["case.name=uniform", "case.dimension=2"]).scheme.n_ngb == c.scheme.n_ngb
    thin = load_config(None, ["case.name=taylor_green_2d", "case.dimension=3"])
    assert thin.case.dimension == 3 and thin.scheme.n_ngb == 128.0
    with pytest.raises(ConfigError, match="three-dimensional"):
        load_config(None, ["case.name=taylor_green", "case.dimension=2"])
    with pytest.raises(ConfigError, match="vanishes identically"):
        load_config(None, ["case.name=taylor_green_2d", "sfs.model=sigma"])
    with pytest.raises(ConfigError, match="3-D only"):
        load_config(None, ["case.name=taylor_green_2d", "sfs.model=noise_drag"])
    with pytest.raises(ConfigError, match="no z velocity"):
        load_config(None, ["case.name=taylor_green_2d", "case.velocity_offset=[0, 0, 1]"])
    with pytest.raises(ConfigError, match="2-D"):
        load_config(None, ["case.name=taylor_green_2d", "scheme.n_ngb=128"])
    load_config(None, ["case.name=taylor_green_2d", "sfs.model=smagorinsky"])


def test_snapshot_start_takes_the_files_dimension(tmp_path):
    """case.name = "snapshot" with case.dimension = 0 is the file's dimension (Header/
    Dimension of a planar snapshot: 2), the start continues the planar state, and an
    explicit case.dimension = 3 for a planar file is refused with a ConfigError."""
    from sphles.io.snapshots import write_snapshot
    from sphles.runner import make_simulation
    sim = Simulation(_planar("case.name=taylor_green_2d", "case.n=16"))
    for _ in range(2):
        sim.step()
    path = tmp_path / "planar.h5"
    write_snapshot(path, sim)
    cfg = load_config(None, ["case.name=snapshot", f"case.file={path}", "run.t_end=1",
                             "run.progress_interval=1e9"])
    assert cfg.case.dimension == 2 and cfg.scheme.n_ngb == pytest.approx(30.7065, abs=1e-3)
    start = make_simulation(cfg)
    ia, ib = np.argsort(sim.state.ids), np.argsort(start.state.ids)
    assert np.array_equal(sim.state.x[ia], start.state.x[ib])
    assert np.array_equal(sim.state.v[ia], start.state.v[ib])
    assert start.backend.dimension == 2
    bad = load_config(None, ["case.name=snapshot", f"case.file={path}", "case.dimension=3",
                             "run.t_end=1"])
    with pytest.raises(ConfigError, match="dimension"):
        make_simulation(bad)
