"""The barotropic EOS: the paper's linear form (gamma = 1) and the Tait form (physics/eos.py)."""
import math

import numpy as np
import pytest

from sphles import Simulation
from sphles.cases import make_initial_state
from sphles.physics.eos import barotropic_density, barotropic_pressure, sound_speed

from conftest import plane_wave_phase_speed


@pytest.mark.parametrize("gamma", [1.001, 2.0, 4.0, 7.0])
def test_tait_pressure_sound_speed_and_inverse(gamma):
    """p(rho_ref) = p_ref, c^2 = dp/drho (central difference), c(rho_ref) = c_s, the inverse
    returns the density, and p_ref = rho_ref c_s^2 / gamma gives the polytrope K rho^gamma."""
    rho_ref, p_ref, c_s = 1.3, 2.0, 4.0
    args = (rho_ref, p_ref, c_s, gamma)
    assert barotropic_pressure(rho_ref, *args) == p_ref
    assert sound_speed(rho_ref, rho_ref, c_s, gamma) == pytest.approx(c_s, rel=1e-15)
    for rho in (0.8 * rho_ref, 1.1 * rho_ref, 1.5 * rho_ref):
        h = 1e-6 * rho
        dp = (barotropic_pressure(rho + h, *args) - barotropic_pressure(rho - h, *args)) / (2 * h)
        assert sound_speed(rho, rho_ref, c_s, gamma) ** 2 == pytest.approx(dp, rel=1e-8)
        p = barotropic_pressure(rho, *args)
        assert barotropic_density(p, *args) == pytest.approx(rho, rel=1e-13)
    K = c_s ** 2 / (gamma * rho_ref ** (gamma - 1.0))
    for rho in (0.9, 1.4):
        p = barotropic_pressure(rho, rho_ref, rho_ref * c_s ** 2 / gamma, c_s, gamma)
        assert p == pytest.approx(K * rho ** gamma, rel=1e-13)


def test_tait_tends_to_the_linear_eos_and_gamma_one_is_exactly_linear():
    rho_ref, p_ref, c_s = 1.0, 6.25, 5.0
    for rho in (0.97, 1.02):
        lin = p_ref + c_s ** 2 * (rho - rho_ref)
        assert barotropic_pressure(rho, rho_ref, p_ref, c_s, 1.0) == lin
        assert barotropic_pressure(rho, rho_ref, p_ref, c_s, 1.0 + 1e-7) == pytest.approx(
            lin, abs=1e-8)
    assert sound_speed(1.3, rho_ref, c_s, 1.0) == c_s
    assert math.isnan(barotropic_density(-20.0, rho_ref, p_ref, c_s, 4.0))   # no such density
    rho = np.array([0.99, 1.0, 1.01])
    np.testing.assert_array_equal(barotropic_pressure(rho, rho_ref, p_ref, c_s, 1.0),
                                  p_ref + c_s ** 2 * (rho - rho_ref))


def test_sound_travels_at_the_tait_sound_speed_of_the_background(cfg_factory):
    """A plane wave on a background of 1.21 rho_ref with gamma = 3 runs at
    c_s (1.21)^((gamma-1)/2) = 1.21 c_s (the linear EOS: c_s), within the 1 % that the
    scheme's phase error at 64 particles per wavelength leaves (test_dynamics)."""
    gamma, rho0 = 3.0, 1.21
    cfg = cfg_factory("case.name=sound_wave", "case.n=64", "case.layers=8",
                      "case.amplitude=1e-3", "fluid.c_s=1.0", "fluid.p_ref=1.0", "fluid.eta=0",
                      f"fluid.gamma={gamma}")
    st = make_initial_state(cfg)
    c0 = sound_speed(rho0, 1.0, 1.0, gamma)
    st.m *= rho0            # the same lattice at rho0: the wave rides on rho0 (1 + A sin)
    st.v *= c0              # a right-going wave of this background
    c = plane_wave_phase_speed(Simulation(cfg, state=st), 1.0 / c0)
    assert abs(c / c0 - 1.0) < 0.01


def test_pressure_band_check_uses_the_configured_eos(cfg_factory):
    """run.pressure_band is judged with the Tait pressure: a band that holds every particle's
    linear-EOS pressure but not the Tait one stops the run, naming the Tait value."""
    from sphles.integrate import SimulationError
    from sphles.runner import check_state
    base = ["case.n=8", "fluid.p_ref=6.25", "fluid.gamma=4"]
    sim = Simulation(cfg_factory(*base))
    rho = sim.fields["rho"]
    p_tait = barotropic_pressure(rho, 1.0, 6.25, 5.0, 4.0)
    p_lin = barotropic_pressure(rho, 1.0, 6.25, 5.0, 1.0)
    hi = 0.5 * (p_lin.max() + p_tait.max())       # above every linear value, below the Tait max
    assert p_lin.max() < hi < p_tait.max()
    band = f"run.pressure_band=[{min(p_lin.min(), p_tait.min()) - 1:.6f}, {hi:.6f}]"
    sim = Simulation(cfg_factory(*base, band))
    with pytest.raises(SimulationError, match=f"pressure {p_tait.max():.6g} at particle"):
        check_state(sim, sim.dt)
