import math

import numpy as np
import pytest

from sphles import Simulation
from sphles.sfs import eddy_viscosity, register_model, sigma_operator

from conftest import kinetic_energy


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def test_sigma_reference_value():
    assert sigma_operator(np.diag([3.0, -1.0, -2.0])) == pytest.approx(1 / 9, rel=1e-14)


@pytest.mark.parametrize("J", [
    np.zeros((3, 3)),
    [[0, 1.3, 0], [0, 0, 0], [0, 0, 0]],                 # pure shear
    [[0, -2.0, 0], [2.0, 0, 0], [0, 0, 0]],              # solid-body rotation
    [[0.3, 1.1, 0], [-0.7, -0.3, 0], [0, 0, 0]],         # 2-D gradient
    np.diag([1.0, 1.0, -2.0]), np.diag([-0.5, -0.5, 1.0]),   # axisymmetric strain
])
def test_sigma_known_zeros(J):
    assert abs(sigma_operator(J)) < 1e-14 * (1 + np.abs(J).max())


def test_sigma_zero_for_random_2d_gradients_and_rotated():
    rng = np.random.default_rng(0)
    for _ in range(200):
        J = np.zeros((3, 3))
        J[:2, :2] = rng.normal(size=(2, 2))
        R = _rotation(rng)
        assert abs(sigma_operator(R @ J @ R.T)) < 1e-12 * np.abs(J).max()


def test_sigma_homogeneous_and_rotation_invariant():
    rng = np.random.default_rng(1)
    for _ in range(200):
        J = rng.normal(size=(3, 3))
        d = sigma_operator(J)
        assert np.isfinite(d) and d >= 0
        lam = rng.random() * 10 + 0.01
        assert sigma_operator(lam * J) == pytest.approx(lam * d, rel=1e-10, abs=1e-14)
        R = _rotation(rng)
        assert sigma_operator(R @ J @ R.T) == pytest.approx(d, rel=1e-9, abs=1e-13)


def test_sigma_nearly_2d_keeps_relative_accuracy():
    """s3/s1 = 1e-9: D_sigma ~ s3 must keep its relative accuracy (the plain eigenvalue
    formula would lose s3 entirely)."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        s = np.array([2.0, 0.7, 2e-9])
        U, V = _rotation(rng), _rotation(rng)
        J = U @ np.diag(s) @ V.T
        exact = s[2] * (s[0] - s[1]) * (s[1] - s[2]) / s[0] ** 2
        assert sigma_operator(J) == pytest.approx(exact, rel=1e-5)


def test_sigma_never_nan():
    rng = np.random.default_rng(3)
    for scale in (1e-300, 1e-150, 1e-8, 1.0, 1e8, 1e150):
        for _ in range(50):
            assert math.isfinite(sigma_operator(rng.normal(size=(3, 3)) * scale))
    for J in (np.eye(3), -np.eye(3), np.ones((3, 3)), np.diag([1, 0, 0.0])):
        assert math.isfinite(sigma_operator(J))


def test_smagorinsky_wale_vreman_hand_values():
    shear = np.array([[0, 2.0, 0], [0, 0, 0], [0, 0, 0]])   # du/dy = 2
    # |S| = sqrt(2 S:S) = 2 for du/dy = 2 (S_xy = S_yx = 1)
    assert eddy_viscosity("smagorinsky", shear, 1.5, 0.4, C=0.2) == pytest.approx(
        1.5 * (0.2 * 0.4) ** 2 * 2.0)
    # WALE vanishes in pure shear (Nicoud & Ducros 1999)
    assert eddy_viscosity("wale", shear, 1.0, 1.0) == 0.0
    # WALE for pure rotation-free strain diag(1, -1, 0): J^2 = diag(1,1,0), Sd = diag(1/3,1/3,-2/3),
    # Sd:Sd = 2/3, S:S = 2 -> OP = (2/3)^1.5 / (2^2.5 + (2/3)^1.25)
    strain = np.diag([1.0, -1.0, 0.0])
    op = (2 / 3) ** 1.5 / (2 ** 2.5 + (2 / 3) ** 1.25)
    assert eddy_viscosity("wale", strain, 1.0, 2.0, C=0.5) == pytest.approx(1.0 * 1.0 * op)
    # Vreman for the shear du/dy = 2: alpha_yx = 2, beta_xx = D^2 * 4, others 0 -> B = 0
    assert eddy_viscosity("vreman", shear, 1.0, 1.0) == 0.0
    # Vreman for diag(1,-1,0): beta = D^2 diag(1,1,0), B = D^4, alpha:alpha = 2
    assert eddy_viscosity("vreman", strain, 2.0, 0.5, C=0.07) == pytest.approx(
        2.0 * 0.07 * math.sqrt(0.5 ** 4 / 2.0))


def test_tgv_initial_field_has_zero_sigma_viscosity(cfg_factory):
    sim = Simulation(cfg_factory("case.n=12", "sfs.model=sigma", "sfs.filter_width=1"))
    assert np.all(sim.fields["eta_sfs"] == 0.0)


@pytest.mark.parametrize("model", ["sigma", "smagorinsky", "wale", "vreman"])
def test_sfs_only_removes_energy(cfg_factory, model):
    """Short 12^3 TGV: with the model on, e_v stays below the run without it, step by step."""
    off = Simulation(cfg_factory("case.n=12"))
    on = Simulation(cfg_factory("case.n=12", f"sfs.model={model}", "sfs.filter_width=1"))
    removed = 0.0
    for _ in range(12):
        dt = min(off.dt, on.dt)
        off.step(dt)
        on.step(dt)
        assert kinetic_energy(on) <= kinetic_energy(off) + 1e-15
        removed = kinetic_energy(off) - kinetic_energy(on)
    assert removed > 0


def test_user_model_through_the_registry(cfg_factory):
    calls = {}

    @register_model("test_constant_nu", constant=0.02, replace=True)
    def constant_nu(J, rho, delta, C):
        return rho * C

    sim = Simulation(cfg_factory("case.n=10", "sfs.model=test_constant_nu",
                                 "sfs.filter_width=1"))
    calls["eta"] = sim.fields["eta_sfs"].copy()
    assert np.allclose(calls["eta"], 0.02 * sim.fields["rho"])
    sim.step()
    assert np.all(np.isfinite(sim.state.v))
