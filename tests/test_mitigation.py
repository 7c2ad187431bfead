"""Noise mitigation (schemes/wcmfm/mitigation.py, docs/method.md section 6c): particle shifting in
an ALE frame and density diffusion.  Conservation, invariance, the linear-field correction,
what shifting does to a disordered arrangement and the 2-D Taylor-Green decay."""
import math

import numpy as np
import pytest

from sphles import Simulation
from sphles.cases import make_initial_state
from sphles.config import ConfigError
from sphles.schemes.wcmfm.mitigation import SHIFT_REMAP_DONOR as DONOR
from sphles.schemes.wcmfm.mitigation import SHIFT_REMAP_LINEAR as LINEAR
from sphles.schemes.wcmfm.mitigation import mitigation_pair
from sphles.schemes.wcmfm.scheme import make_params, mass_exchange
from sphles.sfs import get_model

from conftest import kinetic_energy, resumed_and_reference

LAWS = ("lind", "delta_plus", "closure")
VARIANTS = [("scheme.density_diffusion=0.1",)] + [(f"scheme.shifting={law}",) for law in LAWS] \
    + [("scheme.shifting=closure", "scheme.density_diffusion=0.1"),
       ("scheme.shifting=closure", "scheme.shifting_remap=donor")]


def _state(rng, n=1):
    """A random particle side of mitigation_pair."""
    B = rng.normal(size=6) * 0.1
    B[[0, 3, 5]] = 2.0 + rng.random(3)
    return (0.01 * (1 + rng.random()), 0.8 + 0.2 * rng.random(), 1.0, 1.0 + 0.05 * rng.normal(),
            tuple(rng.normal(size=3)), tuple(B), tuple(rng.normal(size=3) * 0.1),
            tuple(rng.normal(size=3) * 0.05), tuple(rng.normal(size=9) * 0.1))


def _with(S, H=None, rho=None, grad=None, du=None, J=None):
    V, H0, hi, r0, v, B, g, u, J0 = S
    H = H0 if H is None else H
    return (V, H, 1.0 / H, r0 if rho is None else rho, v, B, g if grad is None else grad,
            u if du is None else du, J0 if J is None else J)


def test_paper_configuration_has_no_mitigation(cfg_factory):
    p = make_params(cfg_factory(), None)
    assert p.shift_law == 0 and p.density_diffusion == 0.0 and not mass_exchange(p)


def test_shifting_in_the_eulerian_frame_is_refused(cfg_factory):
    with pytest.raises(ConfigError, match="scheme.shifting"):
        cfg_factory("scheme.frame=eulerian", "scheme.shifting=lind")


def test_pair_exchange_is_antisymmetric_bit_for_bit():
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = _with(_state(rng), H=1.0), _with(_state(rng), H=0.9)
        d = rng.normal(size=3)
        d *= 0.85 * rng.random() / np.linalg.norm(d)       # inside both supports
        r2 = float(d @ d)
        for shifting, delta in ((DONOR, 0.0), (LINEAR, 0.0), (0, 0.1), (LINEAR, 0.1)):
            ab = mitigation_pair(*d, r2, 3, a, b, shifting, delta, 5.0)
            ba = mitigation_pair(*(-d), r2, 3, b, a, shifting, delta, 5.0)
            assert ab == tuple(-q for q in ba)
            assert any(q != 0.0 for q in ab)


def test_density_diffusion_leaves_a_linear_density_alone():
    """rho = rho0 + g.x with its exact gradient: no exchange with the correction (the jump of
    the two midpoint reconstructions vanishes), an exchange without it."""
    rng = np.random.default_rng(2)
    g = np.array([0.3, -0.2, 0.1])
    for _ in range(50):
        xa, xb = rng.random(3), rng.random(3)
        d = xb - xa
        a = _with(_state(rng), H=2.0, rho=1.0 + g @ xa, grad=tuple(g))
        b = _with(_state(rng), H=2.0, rho=1.0 + g @ xb, grad=tuple(g))
        dm = mitigation_pair(*d, float(d @ d), 3, a, b, 0, 0.1, 5.0)[0]
        assert abs(dm) < 1e-15
        a0, b0 = _with(a, grad=(0.0, 0.0, 0.0)), _with(b, grad=(0.0, 0.0, 0.0))
        dm0 = mitigation_pair(*d, float(d @ d), 3, a0, b0, 0, 0.1, 5.0)[0]
        assert dm0 * (g @ d) > 0          # uncorrected: mass flows down the gradient to a


def test_shift_flux_takes_the_mass_the_face_sweeps():
    """A face moving towards b takes b's state: dm_a = rho_b (du_f . A) and momentum
    dm_a v_b (donor remap), or b's limited linear reconstruction at the midpoint (linear);
    towards a it gives a's."""
    rng = np.random.default_rng(3)
    a, b = _state(rng), _state(rng)
    d = np.array([0.3, 0.0, 0.0])
    ga, gb = np.array(a[6]), np.array(b[6])
    Ja, Jb = np.array(a[8]).reshape(3, 3), np.array(b[8]).reshape(3, 3)

    def pair(u, remap):
        return mitigation_pair(*d, 0.09, 3, _with(a, H=1.0, du=u), _with(b, H=1.0, du=u),
                               remap, 0.0, 5.0)

    fwd, back = pair((0.1, 0, 0), DONOR), pair((-0.1, 0, 0), DONOR)
    assert fwd[0] > 0 > back[0]
    assert fwd[1] / fwd[0] == pytest.approx(b[4][0])
    assert back[1] / back[0] == pytest.approx(a[4][0])
    assert fwd[0] / b[3] == pytest.approx(-back[0] / a[3])
    fwd, back = pair((0.1, 0, 0), LINEAR), pair((-0.1, 0, 0), LINEAR)
    rho_b, rho_a = b[3] - 0.5 * gb @ d, a[3] + 0.5 * ga @ d
    assert fwd[0] / rho_b == pytest.approx(-back[0] / rho_a)
    assert np.allclose(np.array(fwd[1:]) / fwd[0], np.array(b[4]) - 0.5 * Jb @ d)
    assert np.allclose(np.array(back[1:]) / back[0], np.array(a[4]) + 0.5 * Ja @ d)


@pytest.mark.parametrize("variant", VARIANTS + [("scheme.frame=eulerian",
                                                  "scheme.density_diffusion=0.1")])
def test_mass_and_momentum_conserved(cfg_factory, variant):
    """Disordered flow with unequal masses: the masses change, their sum to round-off, and
    the momentum to round-off of the pair sums."""
    cfg = cfg_factory("case.name=uniform", "case.n=8", "scheme.n_ngb=64", "case.jitter=0.6",
                      "fluid.c_s=1.0", "fluid.p_ref=0.25", "fluid.eta=0.01", *variant)
    st = make_initial_state(cfg)
    rng = np.random.default_rng(7)
    st.v = rng.normal(size=st.v.shape) * 0.3
    st.m = st.m * (1.0 + 0.2 * rng.random(st.n))
    sim = Simulation(cfg, state=st)
    m0 = sim.state.m[np.argsort(sim.state.ids)].copy()
    M0 = float(np.sum(m0))
    p0 = (sim.state.m[:, None] * sim.state.v).sum(axis=0)
    scale = float(np.sum(sim.state.m * np.linalg.norm(sim.state.v, axis=1)))
    for _ in range(20):
        sim.step()
    m1 = sim.state.m[np.argsort(sim.state.ids)]
    assert np.max(np.abs(m1 - m0)) > 1e-6 * np.max(m0)          # mass did move
    assert abs(float(np.sum(m1)) - M0) < 1e-13 * M0
    p1 = (sim.state.m[:, None] * sim.state.v).sum(axis=0)
    assert np.max(np.abs(p1 - p0)) < 1e-13 * scale


@pytest.mark.parametrize("variant", VARIANTS)
def test_galilean_invariance(cfg_factory, variant):
    U = np.array([0.7, -0.45, 0.3])
    base = cfg_factory("case.n=10", "scheme.n_ngb=64", "fluid.eta=0.001", *variant)
    boosted = base.replace([f"case.velocity_offset=[{U[0]}, {U[1]}, {U[2]}]"])
    a, b = Simulation(base), Simulation(boosted)
    for _ in range(6):
        dt = a.dt
        a.step(dt)
        b.step(dt)
    ia, ib = np.argsort(a.state.ids), np.argsort(b.state.ids)
    L = b.box
    dx = (b.state.x[ib] - U * b.t - a.state.x[ia] + 0.5 * L) % L - 0.5 * L
    assert np.max(np.abs(b.state.v[ib] - U - a.state.v[ia])) < 1e-11
    assert np.max(np.abs(dx)) < 1e-11
    assert np.max(np.abs(b.state.m[ib] - a.state.m[ia])) < 1e-13 * np.max(a.state.m)


@pytest.mark.parametrize("variant", VARIANTS)
def test_uniform_flow_on_a_lattice_stays_uniform_and_the_lattice_stays_put(cfg_factory,
                                                                           variant):
    U = np.array([0.3, 0.2, -0.1])
    cfg = cfg_factory("case.name=uniform", "case.n=8", "scheme.n_ngb=64", "fluid.eta=0.01",
                      f"case.velocity_offset=[{U[0]}, {U[1]}, {U[2]}]", *variant)
    sim = Simulation(cfg)
    i0 = np.argsort(sim.state.ids)
    x0, m0 = sim.state.x[i0].copy(), sim.state.m[i0].copy()
    for _ in range(10):
        sim.step()
    i = np.argsort(sim.state.ids)
    L = sim.box
    dx = (sim.state.x[i] - U * sim.t - x0 + 0.5 * L) % L - 0.5 * L
    assert np.max(np.abs(sim.state.v[i] - U)) < 1e-12
    assert np.max(np.abs(dx)) < 1e-12
    assert np.max(np.abs(sim.state.m[i] - m0)) < 1e-14 * np.max(m0)


def _closure_median(sim):
    return float(np.median(sim.host("closure")[0]))


@pytest.mark.parametrize("law", LAWS)
def test_shifting_orders_a_jittered_lattice_at_rest(cfg_factory, law):
    """Fluid at rest on a jittered lattice (uniform pressure): the only force is p sum_j A_ij
    of the faces that do not close, which orders the particles by setting them in motion
    (noise).  With each law, after 10 steps the median face-closure error and the kinetic
    energy the disorder made are lower than without shifting (measured: closure 0.0047-0.0053
    against 0.0068, energy 0.11-0.12 against 0.17), and the closure keeps falling to step 20
    (a shift that overshoots makes it grow again)."""
    def run(*extra):
        cfg = cfg_factory("case.name=uniform", "case.n=10", "scheme.n_ngb=64",
                          "case.jitter=0.4", "fluid.c_s=1.0", "fluid.p_ref=1.0",
                          "fluid.eta=0.01", "case.velocity=0.2", *extra)
        sim = Simulation(cfg)
        c0 = _closure_median(sim)
        for _ in range(10):
            sim.step()
        c10, e10 = _closure_median(sim), kinetic_energy(sim)
        for _ in range(10):
            sim.step()
        return c0, c10, e10, _closure_median(sim)

    c0, plain, e_plain, _ = run()
    _, shifted, e_shifted, c20 = run(f"scheme.shifting={law}")
    assert plain < 0.1 * c0
    assert shifted < 0.85 * plain
    assert e_shifted < 0.8 * e_plain
    assert c20 < shifted


def _tgv2d_rate(cfg_factory, n, *extra):
    nu = 0.05
    cfg = cfg_factory("case.name=taylor_green_2d", f"case.n={n}", "case.layers=8",
                      "case.velocity=0.2", "fluid.c_s=2.0", "fluid.p_ref=1.0",
                      f"fluid.eta={nu}", *extra)
    sim = Simulation(cfg)
    ts, es = [sim.t], [kinetic_energy(sim)]
    while sim.t < 1.0 - 1e-12:
        sim.step(min(sim.dt, 1.0 - sim.t))
        ts.append(sim.t)
        es.append(kinetic_energy(sim))
    ts, es = np.array(ts), np.array(es)
    m = ts > 0.1
    return -np.polyfit(ts[m], np.log(es[m]), 1)[0] / (4 * nu)


@pytest.mark.parametrize("variant", VARIANTS)
def test_2d_taylor_green_decay_with_each_option(cfg_factory, variant):
    """The 2-D viscous decay exp(-4 nu k^2 t) at 24 particles per 2 pi: the paper scheme's
    rate is within a few per cent (docs/method.md section 5: +3.6 %); each option must stay
    within 10 % of the exact rate (measured: docs/noise_mitigation.md)."""
    rate = _tgv2d_rate(cfg_factory, 24, *variant)
    assert abs(rate - 1.0) < 0.10, rate


def test_checkpoint_resume_with_shifting_is_bit_for_bit(cfg_factory):
    """du is carried: a run resumed from a checkpoint continues bit for bit."""
    cfg = cfg_factory("case.n=8", "scheme.n_ngb=64", "case.jitter=0.3",
                      "scheme.shifting=closure", "scheme.density_diffusion=0.1")
    ref, resumed, _ = resumed_and_reference(cfg)
    for k in ("x", "v", "m", "H"):
        assert np.array_equal(getattr(ref.state, k), getattr(resumed.state, k)), k
    assert np.array_equal(ref.host("du")[0], resumed.host("du")[0])


def test_diffusion_eigenvalue_is_the_largest_of_the_lattice_operator():
    """diffusion_eigenvalue against the spectrum of the operator it bounds, built as a matrix
    on a periodic 8^3 lattice (N_ngb = 64: the support stays within half the box): the
    largest eigenvalue of 2 sum_j V_j G_ij (rho_j - rho_i) in units of 1/dx^2."""
    from sphles.kernels import kernel_id, kernel_w_dw
    from sphles.schemes.wcmfm.mitigation import diffusion_eigenvalue
    kid, n, n_ngb = kernel_id("wendland_c4"), 8, 64
    H = (3.0 * n_ngb / (4.0 * math.pi)) ** (1.0 / 3.0)
    idx = np.array(np.meshgrid(*[np.arange(n)] * 3, indexing="ij")).reshape(3, -1).T
    d = idx[None, :, :] - idx[:, None, :]
    d = (d + n // 2) % n - n // 2                       # minimum image
    r = np.sqrt(np.sum(d * d, axis=2))
    G = np.zeros_like(r)
    for i, j in zip(*np.nonzero((r > 0) & (r < H))):
        G[i, j] = -kernel_w_dw(kid, float(r[i, j]), H)[1] / r[i, j]
    L = 2.0 * G - np.diag(2.0 * G.sum(axis=1))            # rho -> d rho / dt per c h delta
    lam = float(np.max(-np.linalg.eigvalsh(L)))
    assert diffusion_eigenvalue(kid, H) == pytest.approx(lam, rel=1e-9)


@pytest.mark.parametrize("delta", [0.1, 0.2])
def test_eulerian_density_diffusion_is_stable_at_its_own_step(cfg_factory, delta):
    """Fixed particles kick m with the rates of the last predicted state, which is stable
    only for (Courant number)(a + Lambda delta h/dx) < 1 (docs/noise_mitigation.md): a fluid
    at rest with random 1e-9 mass noise must lose the noise's acoustic energy at the run's
    own time step.  Without the diffusion limit of particle_timestep it grows by 1.29 per
    step at delta = 0.1 (measured)."""
    cfg = cfg_factory("case.name=uniform", "case.n=12", "scheme.frame=eulerian",
                      "fluid.c_s=5.0", "fluid.p_ref=6.25", "fluid.eta=1e-4",
                      f"scheme.density_diffusion={delta}")
    st = make_initial_state(cfg)
    st.m[:] *= 1.0 + 1e-9 * np.random.default_rng(1).standard_normal(st.n)
    sim = Simulation(cfg, state=st)
    c = cfg.fluid.c_s

    def noise():
        m, v = sim.state.m, sim.state.v
        return math.sqrt(np.mean(c * c * ((m - m.mean()) / m.mean()) ** 2
                                 + np.sum(v * v, axis=1)))
    amp = []
    for _ in range(60):
        sim.step()
        amp.append(noise())
    assert amp[-1] < amp[39] < amp[19]
