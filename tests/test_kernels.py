import math

import numpy as np
import pytest

from sphles.kernels import KERNEL_IDS, kernel_w, kernel_w_dh, kernel_w_dw, kernel_w_f_inv


@pytest.mark.parametrize("name", list(KERNEL_IDS))
def test_kernel_normalised_to_one(name):
    kid = KERNEL_IDS[name]
    H = 1.7
    # Gauss-Legendre on [0, H] split at the spline knots (H/3, H/2, 2H/3).
    knots = [0.0, H / 3, H / 2, 2 * H / 3, H]
    xg, wg = np.polynomial.legendre.leggauss(40)
    total = 0.0
    for a, b in zip(knots[:-1], knots[1:]):
        r = 0.5 * (b - a) * xg + 0.5 * (a + b)
        total += sum(0.5 * (b - a) * w * 4 * math.pi * ri ** 2 * kernel_w(kid, ri, H)
                     for ri, w in zip(r, wg))
    assert abs(total - 1.0) < 1e-12


@pytest.mark.parametrize("name", list(KERNEL_IDS))
def test_kernel_derivative_matches_finite_differences(name):
    kid = KERNEL_IDS[name]
    H = 0.9
    h = 1e-6
    for r in np.linspace(0.01, 0.99, 37) * H:
        _, dw = kernel_w_dw(kid, r, H)
        fd = (kernel_w(kid, r + h, H) - kernel_w(kid, r - h, H)) / (2 * h)
        assert abs(dw - fd) <= 1e-6 * max(1.0, abs(fd))
        _, dwdh = kernel_w_dh(kid, r, H)
        fdh = (kernel_w(kid, r, H + h) - kernel_w(kid, r, H - h)) / (2 * h)
        assert abs(dwdh - fdh) <= 1e-6 * max(1.0, abs(fdh))


@pytest.mark.parametrize("name", list(KERNEL_IDS))
def test_kernel_compact_positive_monotone(name):
    kid = KERNEL_IDS[name]
    H = 1.0
    assert kernel_w(kid, 1.0, H) == 0.0 and kernel_w(kid, 1.5, H) == 0.0
    w = np.array([kernel_w(kid, r, H) for r in np.linspace(0, 0.999, 200)])
    assert np.all(w > 0) and np.all(np.diff(w) <= 0)


@pytest.mark.parametrize("name", list(KERNEL_IDS))
def test_kernel_gradient_factor_is_minus_derivative_over_r(name):
    """kernel_w_f_inv's (W, -W'/r), the Wendland kernels' without a division, against
    kernel_w_dw: to round-off inside the support (including r -> 0, where -W'/r stays
    finite), zero outside."""
    kid = KERNEL_IDS[name]
    H = 1.3
    for r in np.concatenate([[1e-7 * H], np.linspace(0.003, 0.999, 61) * H]):
        w, f = kernel_w_f_inv(kid, r, 1.0 / H)
        w0, dw = kernel_w_dw(kid, r, H)
        assert abs(w - w0) <= 1e-13 * abs(w0)
        assert abs(f + dw / r) <= 1e-12 * abs(dw / r) + 1e-14, (r, f, -dw / r)
    assert kernel_w_f_inv(kid, H, 1.0 / H) == (0.0, 0.0)
    assert kernel_w_f_inv(kid, 1.2 * H, 1.0 / H) == (0.0, 0.0)
