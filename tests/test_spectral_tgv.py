"""Checks of the pseudo-spectral reference solver (validation/spectral_tgv.py) against exact
results: the 2-D Taylor-Green vortex, the energy balance, the t -> 0 series of the 3-D TGV,
incompressibility and resolution convergence."""
import numpy as np
import pytest

from conftest import load_script

spectral_tgv = load_script("validation/spectral_tgv.py")

RE = 100.0
NU = 1.0 / RE


def test_2d_taylor_green_decays_exactly():
    # u = (sin x cos y, -cos x sin y, 0): u.grad u is a gradient, so the projected
    # nonlinear term vanishes and u(t) = u(0) exp(-nu |k|^2 t) with |k|^2 = 2, i.e.
    # e_v(t) = e_v(0) exp(-4 nu t).  The integrating factor makes this exact for any step,
    # so only round-off (1e-15) remains; 1e-8 leaves room for it and nothing else.
    # A mis-scaled viscous term or a leaking nonlinear term would fail at 1e-4 or worse.
    r = spectral_tgv.run_tgv(16, RE, 5.0, initial="tgv2d", output_interval=0.25)
    assert r["e_v"][0] == pytest.approx(0.25, rel=1e-14)
    exact = r["e_v"][0] * np.exp(-4.0 * NU * r["t"])
    assert np.max(np.abs(r["e_v"] / exact - 1.0)) < 1e-8
    # eps = nu <|omega|^2> = nu |k|^2 <|u|^2> = 4 nu e_v for a single |k|^2 = 2 shell.
    assert np.max(np.abs(r["eps"] / (4.0 * NU * exact) - 1.0)) < 1e-8


def test_3d_initial_values_are_exact():
    # <sin^2 x cos^2 y cos^2 z> = 1/8, so e_v(0) = (1/8 + 1/8)/2 = 1/8.
    # omega(0) = (-cos x sin y sin z, -sin x cos y sin z, 2 sin x sin y cos z), so
    # <|omega|^2> = 1/8 + 1/8 + 4/8 = 3/4 and eps(0) = 3 nu / 4 (0.0075 at nu = 0.01).
    solver = spectral_tgv.SpectralNS(16, NU)
    assert solver.kinetic_energy() == pytest.approx(0.125, rel=1e-14)
    assert solver.dissipation() == pytest.approx(0.75 * NU, rel=1e-14)


def test_3d_early_time_series():
    # Taylor series of the TGV about t = 0 (derived in validation/README.md): the vortex
    # stretching <omega.S.omega> vanishes at t = 0 and the first-order velocity
    # u1 = -(1/8)(sin2x cos2z, sin2y cos2z, -sin2z (cos2x + cos2y)) gives
    # <|omega|^2>(t) = (3/4) exp(-6 nu t) + (5/64) t^2 + O(t^3), hence
    # e_v(t) = exp(-6 nu t)/8 - (5 nu/192) t^3 + O(t^4).
    # c(t) = [e_v - exp(-6 nu t)/8] / t^3 = c0 + c1 t + O(t^2); the Richardson value
    # 2 c(h) - c(2h) removes c1 and leaves O(h^2) (measured 1.2e-4 at h = 0.05; c1/c0 is
    # about -0.12 per time unit, so a c2/c0 of that order squared gives 3e-5 to 1e-4);
    # 1e-3 bounds it.
    # Without the cancellation at t^2 (a wrong viscous rate, a nonzero stretching term)
    # c(t) would diverge as 1/t.
    r = spectral_tgv.run_tgv(16, RE, 0.1, times=[0.0, 0.05, 0.1])
    t, e_v = r["t"], r["e_v"]
    c = (e_v[1:] - np.exp(-6.0 * NU * t[1:]) / 8.0) / t[1:] ** 3
    c0 = -5.0 * NU / 192.0
    assert (2.0 * c[0] - c[1]) / c0 == pytest.approx(1.0, abs=1e-3)
    # The O(t) correction itself is |c1/c0| t ~ 0.6e-2 and 1.2e-2 at these times.
    assert c / c0 == pytest.approx([1.0, 1.0], abs=3e-2)


def test_energy_balance():
    # The 2/3-rule Galerkin system conserves energy in its nonlinear term, so
    # de_v/dt = -eps exactly up to the time-step error (RK4, dt <= h: O(dt^4), ~1e-12 here).
    # The central difference of samples h apart carries -(h^2/6) e_v''' and, with
    # e_v' = -eps, e_v''' = -eps'', so eps_t - eps = (h^2/6) eps'' + O(h^4).  The test
    # bounds the residual by 1.5 times that leading term (eps'' from second differences of
    # the eps samples, not from e_v) plus 1e-12 of round-off and time-step error, then
    # checks the residual is that leading term.
    # A wrong factor in eps (e.g. 2 nu <|omega|^2>) or a non-conservative nonlinear term
    # would leave a residual of order eps.
    h = 0.01
    r = spectral_tgv.run_tgv(16, RE, 2.0, output_interval=h)
    eps_t, eps = r["eps_t"][1:-1], r["eps"]
    eps_second = (eps[2:] - 2.0 * eps[1:-1] + eps[:-2]) / h ** 2
    leading = h ** 2 / 6.0 * eps_second
    assert np.max(np.abs(eps_t - eps[1:-1])) < 1.5 * np.max(np.abs(leading)) + 1e-12
    # With the leading term removed, what is left is O(h^4) = 1e-8 times higher time
    # derivatives of eps, which are of the size of eps'' (~1.6e-3 here, time scale ~1):
    # ~1e-11, so 1e-10 (1e-8 of eps) bounds it (measured 3.5e-13).
    assert np.max(np.abs(eps_t - eps[1:-1] - leading)) < 1e-10


def test_divergence_free_after_steps():
    # u x omega is not solenoidal; only the Leray projection keeps div u at round-off
    # (relative to |grad u| ~ 1, double precision with n^3 sums gives ~1e-15).
    solver = spectral_tgv.SpectralNS(16, NU)
    for _ in range(5):
        solver.step(0.05)
    assert solver.max_divergence() < 1e-13
    # The check itself is sensitive: an unprojected nonlinear update creates divergence.
    u_hat = solver.velocity_hat.copy()
    solver.velocity_hat = u_hat + 0.05 * np.fft.rfftn(
        np.cross(solver.to_physical(u_hat), solver.to_physical(solver.curl_hat(u_hat)),
                 axis=0), axes=(1, 2, 3)) * solver.retained
    assert solver.max_divergence() > 1e-3


def test_resolution_convergence():
    # N = 16 retains |k_i| <= 5; N = 32 retains |k_i| <= 10.  The N = 16 run cannot
    # represent what the N = 32 run holds at max_i |k_i| >= 16/3, so the fraction of the
    # N = 32 energy (enstrophy) in those modes at t = 2 is the size of the truncation error
    # expected in e_v (eps) at N = 16; the difference must not exceed it.
    t_end = 2.0
    coarse = spectral_tgv.run_tgv(16, RE, t_end)
    fine = spectral_tgv.run_tgv(32, RE, t_end)
    s = fine["solver"]
    k_max = np.maximum(np.maximum(np.abs(s.k[0]), np.abs(s.k[1])), np.abs(s.k[2]))
    unresolved = k_max >= 16 / 3
    energy = s.weight * np.abs(s.velocity_hat) ** 2
    enstrophy = s.weight * np.abs(s.curl_hat(s.velocity_hat)) ** 2
    energy_tail = float(np.sum(energy * unresolved) / np.sum(energy))
    enstrophy_tail = float(np.sum(enstrophy * unresolved) / np.sum(enstrophy))
    assert spectral_tgv.max_relative_difference(coarse["e_v"], fine["e_v"]) < energy_tail
    assert spectral_tgv.max_relative_difference(coarse["eps"], fine["eps"]) < enstrophy_tail
    # Spectral convergence: at t = 2 these tails are small (measured 1.3e-3 and 1.5e-2).
    assert energy_tail < 5e-3 and enstrophy_tail < 5e-2


def test_parabolic_peak_recovers_a_known_maximum():
    t = np.linspace(0.0, 10.0, 201)
    y = 0.01 - 1e-3 * (t - 4.937) ** 2
    assert spectral_tgv.parabolic_peak(t, y) == pytest.approx((4.937, 0.01), rel=1e-10)
