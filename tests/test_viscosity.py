import numpy as np

from sphles.schemes.wcmfm.viscosity import (deviatoric_stress, face_velocity_gradient,
                                      face_viscosity, limit_viscous_force,
                                      viscous_face_force)


def test_limited_force_never_increases_relative_velocity():
    """F.dv >= 0 after limiting: the pair's kinetic energy cannot rise and |v_j - v_i|
    cannot grow (force +F on i, -F on j)."""
    rng = np.random.default_rng(2)
    clipped = 0
    for _ in range(5000):
        F = rng.normal(size=3)
        dv = rng.normal(size=3)
        L = np.array(limit_viscous_force(*F, *dv, 1e-16))
        assert L @ dv >= -1e-14 * np.linalg.norm(F) * np.linalg.norm(dv)
        if F @ dv < 0:
            clipped += 1
            assert np.allclose(L, F - (F @ dv) / (dv @ dv) * dv, rtol=1e-12, atol=1e-14)
        else:
            assert np.array_equal(L, F)
        # rates for the pair (force +L on i, -L on j): dE/dt = L.(v_i - v_j) = -L.dv and
        # d|dv|^2/dt = -2 (1/m_i + 1/m_j) L.dv, both <= 0
        mi, mj = rng.random(2) + 0.1
        vi = rng.normal(size=3)
        vj = vi + dv
        tol = 1e-14 * np.linalg.norm(F) * np.linalg.norm(dv)
        assert L @ vi - L @ vj <= tol
        assert -2 * (1 / mi + 1 / mj) * (L @ dv) <= tol * 2 * (1 / mi + 1 / mj)
    assert clipped > 1000
    # continuous at dv = 0: a round-off-sized dv changes the force only by round-off
    F = np.array([1.0, -2.0, 0.5])
    for d in rng.normal(size=(100, 3)) * 1e-17:
        assert np.allclose(limit_viscous_force(*F, *d, 1e-16), F, rtol=0, atol=1e-15)


def test_face_gradient_exact_for_quadratic_fields():
    """The two-point correction vanishes for a quadratic field (both estimates equal the
    midpoint derivative), so the face gradient is the exact midpoint gradient."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    Q = rng.normal(size=(3, 3, 3))
    Q = 0.5 * (Q + Q.transpose(0, 2, 1))
    v = lambda x: A @ x + 0.5 * np.einsum("abc,b,c->a", Q, x, x)
    J = lambda x: A + np.einsum("abc,c->ab", Q, x)
    xi = rng.normal(size=3); xj = xi + rng.normal(size=3) * 0.3
    d = xj - xi; r = np.linalg.norm(d); e = d / r
    G = np.array(face_velocity_gradient(tuple(J(xi).ravel()), tuple(J(xj).ravel()),
                                        *(v(xj) - v(xi)), *e, r)).reshape(3, 3)
    assert np.allclose(G, J(0.5 * (xi + xj)), atol=1e-12)


def test_stress_and_face_viscosity():
    G = np.arange(9.0)
    t = np.array(deviatoric_stress(tuple(G), 2.0))
    Gm = G.reshape(3, 3)
    ref = 2.0 * (Gm + Gm.T - 2 / 3 * np.trace(Gm) * np.eye(3))
    assert np.allclose(t, ref[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]])
    assert face_viscosity(1e-4, 0.0, 0.0, 0) == 1e-4
    assert abs(face_viscosity(1e-4, 0.0, 0.0, 1) - 1e-4) < 1e-19
    assert face_viscosity(1.0, 2.0, 4.0, 0) == 4.0
    assert abs(face_viscosity(1.0, 2.0, 4.0, 1) - 2 * 3 * 5 / 8) < 1e-15
    F = viscous_face_force(tuple(np.zeros(9)), tuple(np.zeros(9)), 0.0, 0.0, 0.0,
                           1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, True, 1e-16)
    assert F == (0.0, 0.0, 0.0)
