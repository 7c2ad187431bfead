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
