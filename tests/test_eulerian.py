"""Eulerian frame, Kurganov-Tadmor flux and the tolerance-0 faces (paper App. A)."""

import numpy as np
import pytest

from sphles import Simulation
from sphles.cases import make_initial_state
from sphles.schemes.wcmfm.flux import _scaled_lab_jump, reconstruct_pair
from sphles.schemes.wcmfm.gradients import LIMITER_CONSTANTS
from sphles.schemes.wcmfm.riemann import UPWIND_CONSTANT, UPWIND_JUMP, hllc_lab_flux, kt_lab_flux

from conftest import kinetic_energy, plane_wave_phase_speed


def test_lab_fluxes_of_equal_states_are_the_exact_flux():
    rho, v, p, n = 1.1, np.array([0.3, -0.2, 0.5]), 6.4, np.array([0.6, 0.0, 0.8])
    exact = np.concatenate([[rho * v @ n], rho * (v @ n) * v + p * n])
    for flux in (hllc_lab_flux, kt_lab_flux):
        f = np.array(flux(rho, *v, p, rho, *v, p, *n, 5.0))
        assert np.allclose(f, exact, rtol=1e-14, atol=1e-14)


def test_tolerance_zero_clips_faces_between_particle_value_and_midpoint():
    """GIZMO's SLOPE_LIMITER_TOLERANCE 0: psi1 = psi2 = 0 in the pairwise limiter, so a face
    value lies in [f_a, fbar] (a side) and [fbar, f_b] (b side), and a linear field, whose
    extrapolations meet at fbar, keeps a jump-free face (first-order faces would not)."""
    psi1, psi2 = LIMITER_CONSTANTS[0][2:]
    rng = np.random.default_rng(0)
    for _ in range(200):
        fa, fb = rng.normal(size=2)
        ga, gb = tuple(rng.normal(size=3)), tuple(rng.normal(size=3))
        h = rng.normal(size=3)
        la, lb = reconstruct_pair(fa, fb, ga, gb, *h, psi1, psi2, False, False)
        fbar = 0.5 * (fa + fb)
        assert min(fa, fbar) <= la <= max(fa, fbar)
        assert min(fb, fbar) <= lb <= max(fb, fbar)
    # a linear field f = 1 + 2 x with the face at x = 0.25 between x = 0 and x = 0.5
    g = (2.0, 0.0, 0.0)
    la, lb = reconstruct_pair(1.0, 2.0, g, g, 0.25, 0.0, 0.0, psi1, psi2, True, False)
    assert la == lb == 1.5
    # the leaky-face safeguard gives the particle values
    assert reconstruct_pair(1.0, 2.0, g, g, 0.25, 0.0, 0.0, psi1, psi2, True, True) == (1.0, 2.0)
    psi1, psi2 = LIMITER_CONSTANTS[1][2:]
    assert reconstruct_pair(1.0, 2.0, (1.0, 0, 0), (1.0, 0, 0), 0.5, 0, 0, psi1, psi2,
                            False, False) == (1.5, 1.5)


#: the scheme of examples/taylor_green_low_mach_eulerian.toml beyond the frame
LOW_MACH_EULERIAN = ("scheme.upwind_scale=0.0", 'scheme.viscous_limiter="energy"')


@pytest.mark.parametrize("variant", [(), LOW_MACH_EULERIAN, ("fluid.gamma=4",)])
def test_eulerian_conserves_mass_and_momentum(cfg_factory, variant):
    cfg = cfg_factory("case.name=uniform", "case.n=10", "scheme.frame=eulerian",
                      "fluid.c_s=1.0", "fluid.p_ref=0.25", "fluid.eta=0.01", *variant)
    st = make_initial_state(cfg)
    rng = np.random.default_rng(5)
    st.v = rng.normal(size=st.v.shape) * 0.2
    st.m = st.m * (1 + 0.05 * rng.random(st.n))
    sim = Simulation(cfg, state=st)
    x0 = sim.state.x.copy()
    m0 = sim.state.m.sum()
    P0 = (sim.state.m[:, None] * sim.state.v).sum(0)
    for _ in range(40):
        sim.step()
    assert np.array_equal(sim.state.x, x0)                      # particles do not move
    assert abs(sim.state.m.sum() - m0) < 1e-14 * m0
    assert not np.allclose(sim.state.m, st.m)                   # but masses do change
    P1 = (sim.state.m[:, None] * sim.state.v).sum(0)
    assert np.max(np.abs(P1 - P0)) < 1e-13 * np.sum(sim.state.m * np.linalg.norm(sim.state.v, axis=1))


@pytest.mark.parametrize("variant", [(), LOW_MACH_EULERIAN])
def test_eulerian_free_stream_preservation(cfg_factory, variant):
    U = [0.4, -0.3, 0.2]
    cfg = cfg_factory("case.name=uniform", "case.n=10", "scheme.frame=eulerian",
                      f"case.velocity_offset=[{U[0]}, {U[1]}, {U[2]}]", "fluid.eta=0.01",
                      *variant)
    sim = Simulation(cfg)
    rho0 = sim.fields["rho"].copy()        # uniform (the lattice sum of W is 1.0019/dx^3)
    assert np.ptp(rho0) < 1e-13
    for _ in range(30):
        sim.step()
    assert np.max(np.abs(sim.state.v - U)) < 1e-13
    assert np.max(np.abs(sim.fields["rho"] - rho0)) < 1e-13


def test_eulerian_sound_wave_speed(cfg_factory):
    cfg = cfg_factory("case.name=sound_wave", "case.n=64", "case.layers=8",
                      "case.amplitude=1e-3", "fluid.c_s=1.0", "fluid.p_ref=1.0",
                      "fluid.eta=0", "scheme.frame=eulerian")
    speed = plane_wave_phase_speed(Simulation(cfg), 1.0)
    assert abs(speed - 1.0) < 0.01


def _eulerian_tgv2d_rate(cfg_factory, n, *extra):
    nu = 0.05
    cfg = cfg_factory("case.name=taylor_green_2d", f"case.n={n}", "case.layers=8",
                      "case.velocity=0.2", "fluid.c_s=2.0", "fluid.p_ref=1.0",
                      f"fluid.eta={nu}", "scheme.frame=eulerian", *extra)
    sim = Simulation(cfg)
    ts, es = [], []
    while sim.t < 1.0 - 1e-12:
        ts.append(sim.t)
        es.append(kinetic_energy(sim))
        sim.step(min(sim.dt, 1.0 - sim.t))
    ts, es = np.array(ts), np.array(es)
    m = ts > 0.1
    return -np.polyfit(ts[m], np.log(es[m]), 1)[0] / (4 * nu)


def test_eulerian_viscous_2d_taylor_green_decay(cfg_factory):
    """Exact rate 4 nu k^2 (k = 1), Ma = 0.1, nu = 0.05.  Measured error: 16 % at 16 and
    2.0 % at 32 particles per 2 pi (numerical dissipation of the Riemann solver and the
    viscous limiter); we require < 6 % at 32 and that the error falls with resolution."""
    r16 = _eulerian_tgv2d_rate(cfg_factory, 16)
    r32 = _eulerian_tgv2d_rate(cfg_factory, 32)
    assert abs(r32 - 1.0) < 0.06
    assert abs(r32 - 1.0) < 0.5 * abs(r16 - 1.0)


def test_kt_more_dissipative_than_hllc(cfg_factory):
    res = {}
    for r in ("hllc", "kt"):
        for frame in ("lagrangian", "eulerian"):
            sim = Simulation(cfg_factory("case.n=12", f"scheme.riemann={r}",
                                         f"scheme.frame={frame}"))
            while sim.t < 0.3:
                sim.step()
            res[r, frame] = kinetic_energy(sim)
    assert res["kt", "eulerian"] < res["hllc", "eulerian"]
    assert res["kt", "lagrangian"] < res["hllc", "lagrangian"]


def test_eulerian_upwind_scaling_of_the_lab_flux():
    """The Eulerian face's velocity jump scaled about its mean, every component (Thornber
    et al. 2008): identity at z = 1 (the paper's default, bit for bit); for a weak symmetric
    collision the HLLC normal momentum flux carries z rho c u, the O(c) upwind term, up to
    HLLC's second-order error."""
    n = (0.6, 0.0, 0.8)
    vL, vR = (0.3, -0.2, 0.5), (0.1, 0.4, -0.3)
    va, vb = (0.35, -0.25, 0.6), (0.05, 0.45, -0.4)
    same = _scaled_lab_jump(*va, *vb, *vL, *vR, *n, 1.0, UPWIND_CONSTANT, 1.0)
    assert same == (*vL, *vR)
    for z in (0.0, 0.3):
        s = np.array(_scaled_lab_jump(*va, *vb, *vL, *vR, *n, z, UPWIND_CONSTANT, 1.0))
        assert np.allclose(0.5 * (s[:3] + s[3:]), 0.5 * (np.add(vL, vR)), atol=1e-15)
        assert np.allclose(s[:3] - s[3:], z * np.subtract(vL, vR), atol=1e-15)
    rho, p, c, u = 1.0, 6.25, 5.0, 1e-3
    nv = np.array(n)
    for z in (0.0, 0.25, 1.0):
        s = _scaled_lab_jump(*(u * nv), *(-u * nv), *(u * nv), *(-u * nv), *n, z,
                             UPWIND_CONSTANT, 1.0)
        f = np.array(hllc_lab_flux(rho, *s[:3], p, rho, *s[3:], p, *n, c))
        assert abs(f[1:] @ nv - p - z * rho * c * u) <= 3.0 * rho * u * u
    # the jump switch: a face jump larger than the pair's own difference keeps z = 1 (noise),
    # one a tenth of it gets the floor
    mid, half = 0.5 * np.add(vL, vR), 0.5 * np.subtract(vL, vR)
    close = (*(mid + 0.5 * half), *(mid - 0.5 * half))
    assert _scaled_lab_jump(*close, *vL, *vR, *n, 0.0, UPWIND_JUMP, 1.0) == (*vL, *vR)
    far = (*(mid + 10 * half), *(mid - 10 * half))
    s = np.array(_scaled_lab_jump(*far, *vL, *vR, *n, 0.2, UPWIND_JUMP, 1.0))
    assert np.allclose(s[:3] - s[3:], 0.2 * np.subtract(vL, vR), atol=1e-15)


def test_eulerian_low_mach_variant_cuts_the_numerical_dissipation_of_the_2d_decay(cfg_factory):
    """examples/taylor_green_low_mach_eulerian.toml's scheme (no velocity upwind term and
    the two-point viscous face gradient; docs/results.md): at 16 particles per 2 pi the
    Eulerian paper scheme decays 16 % too fast, the variant within 5 % (measured -1.3 %)."""
    paper = _eulerian_tgv2d_rate(cfg_factory, 16) - 1.0
    low_mach = _eulerian_tgv2d_rate(cfg_factory, 16, *LOW_MACH_EULERIAN) - 1.0
    assert abs(low_mach) < 0.05
    assert abs(low_mach) < 0.5 * abs(paper)
