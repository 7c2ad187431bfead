import math

import numpy as np

from sphles.schemes.wcmfm.riemann import (hllc_star, interface_pressure, kt_momentum_flux,
                                    pressure_cap, scaled_jump_velocities,
                                    upwind_factor, UPWIND_CONSTANT, UPWIND_JUMP)


def test_hllc_equal_states():
    for rho, v, p in [(1.0, 0.0, 6.25), (1.2, 0.3, 2.0), (0.8, -2.0, 10.0)]:
        ps, ss = hllc_star(rho, v, p, rho, v, p, 5.0)
        assert abs(ps - p) <= 1e-14 * p
        assert abs(ss - v) <= 1e-14 * max(1.0, abs(v))
    ps, ss = hllc_star(1.0, 0.0, 6.25, 1.0, 0.0, 6.25, 5.0)
    assert ps == 6.25 and ss == 0.0


def test_hllc_weak_symmetric_collision_is_linear_acoustics():
    """Two streams colliding at +-u: linear acoustics gives p* = p + rho c u, S* = 0;
    HLLC's error is second order in u/c (p* = p + rho (c + 2u) u)."""
    rho, p, c = 1.0, 6.25, 5.0
    for u in (1e-2, 1e-3, 1e-4):
        ps, ss = hllc_star(rho, u, p, rho, -u, p, c)
        assert abs(ss) < 1e-15
        assert abs((ps - p) - rho * c * u) <= 3.0 * rho * u * u
        # and expansion: p* = p - rho c u
        ps, _ = hllc_star(rho, -u, p, rho, u, p, c)
        assert abs((ps - p) + rho * c * u) <= 3.0 * rho * u * u


def test_kt_equal_states():
    ps, g = kt_momentum_flux(1.1, 0.2, 7.0, 1.1, 0.2, 7.0, 5.0)
    assert abs(ps - 7.0) < 1e-14 * 7.0


def test_interface_pressure_never_nan_or_negative():
    rng = np.random.default_rng(4)
    for _ in range(2000):
        rl, rr = rng.random(2) * 2
        vl, vr = rng.normal(size=2) * 20
        pl, pr = rng.normal(size=2) * 5
        ps = interface_pressure(rl, vl, pl, rr, vr, pr, rl, vl, abs(pl), rr, vr, abs(pr), 1.0,
                                10.0)
        assert math.isfinite(ps) and ps >= 0.0


def test_interface_pressure_respects_the_gizmo_cap():
    """Reconstructed states whose HLLC p* exceeds 1.4 times GIZMO's bound
    1.1 (p + rho w^2) fall back to the first-order states' p*; below it they are kept
    (today's code ignored the bound)."""
    rho, p, c = 1.0, 1.0, 5.0
    cap = pressure_cap(rho, p, rho, p, -0.2, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    assert abs(cap - 1.1 * (p + 0.04)) < 1e-12
    face, _ = hllc_star(rho, 1.0, p, rho, -1.0, p, c)      # reconstruction overshoots
    first, _ = hllc_star(rho, 0.1, p, rho, -0.1, p, c)
    assert face > 1.4 * cap
    assert interface_pressure(rho, 1.0, p, rho, -1.0, p, rho, 0.1, p, rho, -0.1, p, c,
                              cap) == first
    # between the bound and 1.4 times it the reconstructed p* stays
    mid, _ = hllc_star(rho, 0.11, p, rho, -0.11, p, c)
    assert cap < mid <= 1.4 * cap
    assert interface_pressure(rho, 0.11, p, rho, -0.11, p, rho, 0.1, p, rho, -0.1, p, c,
                              cap) == mid
    # a failed first-order retry ends at the velocity-free estimate
    assert interface_pressure(rho, 1.0, p, rho, -1.0, p, rho, 1.0, -50.0, rho, -1.0, 2.0, c,
                              cap) == max(0.0, (-50.0 + 2.0) / 2)


def test_scaled_jump_scales_the_upwind_term_of_p_star():
    """Thornber et al. (2008) scaling: z = 1 is the identity (bit for bit), z keeps the
    mean velocity and scales the jump, and the HLLC p* of a weak collision carries
    z rho c u (the O(c) upwind term) up to HLLC's second-order error."""
    assert scaled_jump_velocities(0.3, -0.7, 1.0) == (0.3, -0.7)
    for z in (0.0, 0.1, 0.5):
        a, b = scaled_jump_velocities(0.3, -0.7, z)
        assert abs(0.5 * (a + b) - (-0.2)) < 1e-15
        assert abs((a - b) - z * 1.0) < 1e-15
    rho, p, c, u = 1.0, 6.25, 5.0, 1e-3
    for z in (0.0, 0.25, 1.0):
        vl, vr = scaled_jump_velocities(u, -u, z)
        ps, _ = hllc_star(rho, vl, p, rho, vr, p, c)
        assert abs((ps - p) - z * rho * c * u) <= 3.0 * rho * u * u
    # z = 0: no velocity jump left, p* is the mean of equal-density states
    vl, vr = scaled_jump_velocities(0.02, -0.01, 0.0)
    ps, _ = hllc_star(1.0, vl, 6.0, 1.0, vr, 6.5, c)
    assert abs(ps - 6.25) < 1e-12


def test_upwind_jump_switch():
    """The jump sensor: full upwinding where the face jump is as large as the pair's
    difference (noise), the floor where the reconstruction explains the pair (smooth)."""
    assert upwind_factor(0.1, -0.1, 0.2, 0.3, UPWIND_CONSTANT, 1.0) == 0.3
    assert upwind_factor(0.1, -0.1, 0.2, 0.3, UPWIND_JUMP, 1.0) == 1.0     # jump = pair diff
    assert upwind_factor(0.0, 0.0, 0.0, 0.3, UPWIND_JUMP, 1.0) == 1.0      # no scale: no change
    assert upwind_factor(0.01, -0.01, 0.2, 0.3, UPWIND_JUMP, 1.0) == 0.3   # smooth: the floor
    assert abs(upwind_factor(0.05, -0.05, 0.2, 0.0, UPWIND_JUMP, 1.0) - 0.5) < 1e-15
    assert upwind_factor(0.05, -0.05, -0.2, 0.0, UPWIND_JUMP, 1.0) == upwind_factor(
        -0.05, 0.05, 0.2, 0.0, UPWIND_JUMP, 1.0)                            # sign-blind


def test_upwind_jump_switch_threshold():
    """A threshold below 1 reaches full upwinding at a smaller jump, one above 1 at a
    larger."""
    assert abs(upwind_factor(0.05, -0.05, 0.2, 0.0, UPWIND_JUMP, 1.0) - 0.5) < 1e-15
    assert upwind_factor(0.05, -0.05, 0.2, 0.0, UPWIND_JUMP, 0.5) == 1.0
    assert abs(upwind_factor(0.02, -0.02, 0.2, 0.0, UPWIND_JUMP, 0.5) - 0.4) < 1e-15
    # above 1 the switch is weakened: a face jump equal to the pair's difference gets 1/4
    assert abs(upwind_factor(0.1, -0.1, 0.2, 0.0, UPWIND_JUMP, 4.0) - 0.25) < 1e-15
    assert upwind_factor(0.5, -0.5, 0.2, 0.0, UPWIND_JUMP, 4.0) == 1.0


# -- scheme.star_pressure = "gizmo" ------------------------------------------------------------
from sphles.physics.eos import barotropic_pressure, sound_speed, state_sound_speed  # noqa: E402
from sphles.schemes.wcmfm.riemann import (bounded_star_pressure,  # noqa: E402
                                          exact_barotropic_pressure, interface_pressure_gizmo,
                                          linearised_pressure, roe_hllc_pressure)

#: GIZMO's faces of its particle 27 (ParticleIDs; sphles id 26) at its force evaluation at
#: t = 1.005859375 (Re = 100 jittered start, viscosity off, equal steps 10/1024; a debug
#: print of a scratch build, outside the repository, docs/gizmo_parity.md): face states in
#: sphles' orientation (L = particle 27),
#: GIZMO's bound p_max, the stage GIZMO's solver ended at (10 Roe-bounded HLLC,
#: 11 linearised, 111 exact) and its star pressure P_M.
GIZMO_FACES = [
    # rho_L, v_L, p_L, rho_R, v_R, p_R, p_max, stage, P_M
    (1.021499048098, 0.941799598226, 25.512506021050, 1.017350992118, -0.828974500928,
     25.408805440610, 29.8546972810, 111, 30.391002205650),
    (1.020361924570, 1.016800529113, 25.484078237080, 1.020386126344, -1.016875581983,
     25.484683293640, 31.6643176640, 11, 30.672208782290),
    (1.019559658698, 0.706339463097, 25.464021194920, 1.019936491255, -0.431900475095,
     25.473442605680, 28.9081523230, 10, 28.700857820360),
    (1.020598349715, 0.768122869000, 25.489988985660, 1.020791426593, -0.451465529095,
     25.494816005500, 28.8188789050, 11, 28.604503477970),
    (1.019503217462, 0.805308069139, 25.462610136880, 1.020210209996, -0.552432499145,
     25.480285297750, 29.1109445130, 11, 28.933233835350),
    (1.022699348013, 0.904292456615, 25.542514373260, 1.016760435097, -0.828814806672,
     25.394041604510, 29.5944600760, 111, 30.286071089320),
]


def _gizmo_eos():
    return 1.0, 24.975024975024975, 5.0, 1.001      # rho_ref, p_ref, c_s, gamma


def test_state_sound_speed_is_the_eos_one_on_the_curve_and_gizmos_for_the_polytrope():
    for rho_ref, p_ref, c_s, gamma in ((1.0, 6.25, 5.0, 1.0), (1.0, 24.975024975024975, 5.0,
                                       1.001), (1000.0, 0.0, 30.0, 7.0)):
        for rho in (0.9 * rho_ref, rho_ref, 1.07 * rho_ref):
            p = barotropic_pressure(rho, rho_ref, p_ref, c_s, gamma)
            assert abs(state_sound_speed(p, rho, rho_ref, p_ref, c_s, gamma)
                       - sound_speed(rho, rho_ref, c_s, gamma)) < 1e-12 * c_s
    # the polytrope p = K rho^gamma (p_ref = rho_ref c_s^2 / gamma): sqrt(gamma p / rho) for
    # any (p, rho), on the curve or off it
    rho_ref, p_ref, c_s, gamma = _gizmo_eos()
    for p, rho in ((26.04468517181386, 1.0385100300640422), (25.5, 1.03)):
        assert abs(state_sound_speed(p, rho, rho_ref, p_ref, c_s, gamma)
                   - math.sqrt(gamma * p / rho)) < 1e-13


def _isothermal_two_shock(p, rho, u, c):
    """Exact p* of two equal streams colliding at +-u in an isothermal gas (p = c^2 rho):
    u = c (x - 1/x), x = sqrt(p*/p)."""
    x = 0.5 * (u / c + math.sqrt((u / c) ** 2 + 4.0))
    return p * x * x


def test_exact_barotropic_pressure_against_closed_forms():
    """Linear EOS with p_ref = rho_ref c^2 (isothermal): a symmetric collision has the closed
    form of two isothermal shocks, a symmetric expansion p* = p exp(-u/c) (the Riemann
    invariant c ln rho); Tait gamma = 7: the expansion's 2 (c* - c)/(gamma - 1) = -u."""
    c = 5.0
    for u in (0.01, 0.3, 1.0, 3.0):
        ps = exact_barotropic_pressure(1.0, u, 25.0, c, 1.0, -u, 25.0, c, 1.0, 25.0, c, 1.0)
        assert abs(ps - _isothermal_two_shock(25.0, 1.0, u, c)) < 1e-11 * ps
        ps = exact_barotropic_pressure(1.0, -u, 25.0, c, 1.0, u, 25.0, c, 1.0, 25.0, c, 1.0)
        assert abs(ps - 25.0 * math.exp(-u / c)) < 1e-11 * 25.0
    rho_ref, c_s, gamma = 1000.0, 30.0, 7.0
    p_ref = rho_ref * c_s ** 2 / gamma          # the polytrope: p > 0 for every rho > 0
    for u in (0.5, 5.0):
        ps = exact_barotropic_pressure(rho_ref, -u, p_ref, c_s, rho_ref, u, p_ref, c_s,
                                       rho_ref, p_ref, c_s, gamma)
        c_star = c_s - 0.5 * (gamma - 1.0) * u
        rho_star = rho_ref * (c_star / c_s) ** (2.0 / (gamma - 1.0))
        assert abs(ps - barotropic_pressure(rho_star, rho_ref, p_ref, c_s, gamma)) < 1e-11 * p_ref
    # two rarefactions that empty the middle (linear EOS reaches rho = 0): vacuum, p* = 0
    assert exact_barotropic_pressure(1.0, -40.0, 6.25, c, 1.0, 40.0, 6.25, c, 1.0, 6.25, c,
                                     1.0) == 0.0


def test_linearised_and_roe_pressures_agree_with_hllc_for_weak_waves():
    rho, p, c = 1.0, 25.0, 5.0
    for u in (1e-3, 1e-2):
        h, _ = hllc_star(rho, u, p, rho, -u, p, c)
        lin = linearised_pressure(rho, u, p, c, rho, -u, p, c)
        roe = roe_hllc_pressure(rho, u, p, c, rho, -u, p, c)
        assert abs(lin - (p + rho * c * u)) < 1e-12
        assert abs(roe - h) <= 3.0 * rho * u * u and abs(lin - h) <= 3.0 * rho * u * u


def test_bounded_star_pressure_reproduces_gizmos_faces():
    """GIZMO's star pressures on its own faces (GIZMO_FACES): every stage of its chain, to
    2e-6 relative (the Roe sound speed and the exact solver's shock curve are GIZMO's ideal
    gas's, 4e-7 of p* apart here); the HLLC p* of each face is above the bound, so sphles'
    default (interface_pressure) keeps a p* 1-7 % higher."""
    rho_ref, p_ref, c_s, gamma = _gizmo_eos()
    stages = set()
    for rl, vl, pl, rr, vr, pr, pmax, stage, pm in GIZMO_FACES:
        ps = bounded_star_pressure(rl, vl, pl, rr, vr, pr, pmax, rho_ref, p_ref, c_s, gamma)
        assert abs(ps - pm) < 2e-6 * pm, (stage, ps, pm)
        full = interface_pressure_gizmo(rl, vl, pl, rr, vr, pr, rl, vl, pl, rr, vr, pr, pmax,
                                        rho_ref, p_ref, c_s, gamma)
        assert full == ps
        c = max(sound_speed(rl, rho_ref, c_s, gamma), sound_speed(rr, rho_ref, c_s, gamma))
        hllc, _ = hllc_star(rl, vl, pl, rr, vr, pr, c)
        assert hllc > pmax and hllc > 1.01 * pm
        assert interface_pressure(rl, vl, pl, rr, vr, pr, rl, vl, pl, rr, vr, pr, c,
                                  pmax) == hllc
        stages.add(stage)
    assert stages == {10, 11, 111}


def test_interface_pressure_gizmo_never_nan_or_negative():
    rng = np.random.default_rng(5)
    rho_ref, p_ref, c_s, gamma = _gizmo_eos()
    for _ in range(500):
        rl, rr = 0.5 + rng.random(2)
        vl, vr = rng.normal(size=2) * 5
        pl, pr = 25.0 + rng.normal(size=2) * 5
        ps = interface_pressure_gizmo(rl, vl, pl, rr, vr, pr, rl, 0.1 * vl, abs(pl), rr,
                                      0.1 * vr, abs(pr), 27.5, rho_ref, p_ref, c_s, gamma)
        assert math.isfinite(ps) and ps >= 0.0
