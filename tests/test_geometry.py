import math

import numpy as np
import pytest

from sphles import Simulation
from sphles.config import ConfigError
from sphles.physics.geometry import FOUR_PI_3, mls_inverse
from sphles.schemes.wcmfm.geometry import face_area, pair_face_area
from sphles.physics.passes import separation


def _sim(cfg_factory, *over):
    return Simulation(cfg_factory("case.name=uniform", "fluid.eta=0", *over))


def _neff(sim):
    return FOUR_PI_3 * sim.state.H ** 3 * sim.fields["n"]


def test_smoothing_length_hits_n_ngb_on_jittered_lattice(cfg_factory):
    sim = _sim(cfg_factory, "case.n=12", "case.jitter=0.6", "scheme.n_ngb=100")
    tol = max(0.05, 100 / 640)
    assert np.max(np.abs(_neff(sim) - 100)) <= tol
    assert np.std(sim.state.H) > 0  # disorder really changes H


def test_h_tolerance_option_sets_the_solve_tolerance(cfg_factory):
    """scheme.h_tolerance: the H solve meets |N_eff - N_ngb| <= the given tolerance; at the
    default (0.2 at 128) the same disorder leaves errors well above 0.002."""
    default = _sim(cfg_factory, "case.n=12", "case.jitter=0.6")
    tight = _sim(cfg_factory, "case.n=12", "case.jitter=0.6", "scheme.h_tolerance=0.002")
    assert tight.params.h_tol == 0.002 and default.params.h_tol == 0.2
    assert np.max(np.abs(_neff(tight) - 128)) <= 0.002
    assert np.max(np.abs(_neff(default) - 128)) > 0.01
    with pytest.raises(ConfigError, match="h_tolerance"):
        cfg_factory("scheme.method=\"delta_plus_sph\"", "scheme.h_tolerance=0.1")
    with pytest.raises(ConfigError, match="star_pressure"):
        cfg_factory("scheme.method=\"delta_plus_sph\"", 'scheme.star_pressure="gizmo"')


def test_smoothing_length_on_32_cubed_lattice(cfg_factory):
    """docs/method.md section 1: H = 3.126 dx on a 32^3 lattice with N_ngb = 128 (Wendland C4).

    3.1263 dx is the continuum value (3 N_ngb / 4 pi)^(1/3); the exact root on the lattice is
    3.1244 dx (the lattice sum of W exceeds 1/dx^3 by 0.18 %).  The solver's tolerance
    |N_eff - N_ngb| <= 0.2 allows H/dx to move by 3.126 * 0.2 / (3 * 128) = 0.0016.
    """
    sim = _sim(cfg_factory, "case.n=32")
    dx = 2 * math.pi / 32
    h = sim.state.H / dx
    assert np.allclose(h, 3.126, atol=0.002)
    assert np.ptp(h) < 1e-12           # identical for every lattice particle
    assert np.allclose(_neff(sim), 128, atol=0.2)


def _interior(sim):
    """Particles whose whole support stays inside the box (no periodic wrap)."""
    x, h = sim.state.x, sim.state.H.max()
    return np.all((x > h) & (x < sim.box - h), axis=1)


def test_gradients_exact_for_linear_fields_on_jittered_lattice(cfg_factory):
    sim = _sim(cfg_factory, "case.n=14", "case.jitter=0.8", "case.seed=3")
    st = sim.state
    rng = np.random.default_rng(0)
    g_rho = rng.normal(size=3) * 0.01
    G = rng.normal(size=(3, 3))
    rho = 1.0 + st.x @ g_rho
    v = np.ascontiguousarray(st.x @ G.T)
    # the gradients pass as a run evaluates it, on the linear fields, with the limiters off
    # (alpha_factor -> 0 and s = 1 leave every limiter factor at one)
    be = sim.backend
    be.upload({"rho": rho, "v": v})
    prm = sim.params._replace(c_s=5.0, alpha_factor=1e-12, s_v=1.0, s_p=1.0)
    be.run_pass("gradients", params=prm)
    gr, gp, J = (be.to_host([k])[k] for k in ("grad_rho", "grad_p", "J"))
    inside = _interior(sim)
    assert inside.sum() > 20
    assert np.max(np.abs(gr[inside] - g_rho)) < 1e-12
    assert np.max(np.abs(gp[inside] - 25.0 * g_rho)) < 1e-10
    assert np.max(np.abs(J[inside] - G.ravel())) < 1e-11


def _face_areas(sim):
    """A_ij of every list entry, as the force pass evaluates it: for the ordered pair (a, b),
    a < b, negated on b's side; zero where r >= max(H_i, H_j)."""
    st, f = sim.state, sim.fields
    nl = sim.neighbours
    hinv = 1.0 / st.H
    row, col, pos = nl.pairs()
    A = np.zeros((len(nl.nbr), 3))
    for i, j, k in zip(row.tolist(), col.tolist(), pos.tolist()):
        a, b = min(i, j), max(i, j)
        dx, dy, dz, r2 = separation(st.x, a, b, sim.backend.box)
        if r2 < max(st.H[a], st.H[b]) ** 2:
            Aab = pair_face_area(sim.kid, dx, dy, dz, math.sqrt(r2), f["vol"][a], st.H[a],
                                 hinv[a], tuple(f["B"][a]), f["vol"][b], st.H[b], hinv[b],
                                 tuple(f["B"][b]))
            A[k] = Aab if a == i else tuple(-c for c in Aab)
    return nl, A


def test_face_areas_antisymmetric_bit_for_bit(cfg_factory):
    sim = _sim(cfg_factory, "case.n=10", "case.jitter=0.7")
    nl, A = _face_areas(sim)
    row, col, pos = nl.pairs()
    index = {(int(i), int(j)): int(k) for i, j, k in zip(row, col, pos)}
    nonzero = 0
    for (i, j), k in index.items():
        kk = index[(j, i)]
        assert np.array_equal(A[k], -A[kk])
        nonzero += bool(np.any(A[k] != 0))
    assert nonzero > 0.5 * len(index)


def test_face_area_function_antisymmetric():
    """The pure function itself: swapping the particles and negating x_ij negates A."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        d = rng.normal(size=3)
        r = float(np.linalg.norm(d))
        Bi = tuple(rng.normal(size=6)); Bj = tuple(rng.normal(size=6))
        Vi, Wi, dWi, Vj, Wj, dWj = rng.random(6)
        a = face_area(d[0], d[1], d[2], r, Vi, Wi, -dWi, Bi, Vj, Wj, -dWj, Bj)
        b = face_area(-d[0], -d[1], -d[2], r, Vj, Wj, -dWj, Bj, Vi, Wi, -dWi, Bi)
        assert a == tuple(-c for c in b)


def test_face_areas_close_on_perfect_lattice(cfg_factory):
    sim = _sim(cfg_factory, "case.n=10")
    nl, A = _face_areas(sim)
    row, _, pos = nl.pairs()
    total = np.zeros((sim.state.n, 3))
    np.add.at(total, row, A[pos])
    typical = np.mean(np.linalg.norm(A[pos], axis=1))
    assert np.max(np.abs(total)) < 1e-13 * typical * 170


def test_mls_inverse_regularises_singular_matrix():
    B, kappa = mls_inverse((1.0, 0.0, 0.0, 1.0, 0.0, 0.0))   # rank 2
    assert all(math.isfinite(b) for b in B) and kappa < 1e4
    B, kappa = mls_inverse((2.0, 0.0, 0.0, 2.0, 0.0, 2.0))
    assert np.allclose(B, (0.5, 0, 0, 0.5, 0, 0.5)) and kappa == pytest.approx(1.0)
