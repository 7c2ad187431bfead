"""The compile policy's precision variants (jit.real_variant): a float32 build computes in
float32, the float64 build is the function as written."""
import math

import numba
import numpy as np
import pytest

from sphles.jit import real_variant
from sphles.kernels import WENDLAND_C4, kernel_w_dw_inv
from sphles.physics.passes import summary_terms
from sphles.schemes.wcmfm.viscosity import hll_viscous_weight


def test_float64_variant_is_the_function_itself():
    assert real_variant(kernel_w_dw_inv, numba.float64) is kernel_w_dw_inv


def test_float32_variant_computes_in_float32():
    """Float literals (0.2, 1.0, 495/32 pi), module constants and nested physics calls are
    of the argument's type: float32 in, float32 out, equal to float64 to float32 round-off."""
    k32 = real_variant(kernel_w_dw_inv, numba.float32)
    f32 = np.float32
    for r in (0.0, 0.13, 0.5, 0.97):
        w32, dw32 = k32(WENDLAND_C4, f32(r), f32(2.0))
        w64, dw64 = kernel_w_dw_inv(WENDLAND_C4, float(f32(r)), 2.0)
        assert float(f32(w32)) == w32 and float(f32(dw32)) == dw32    # float32 values
        assert abs(w32 - w64) <= 4e-7 * abs(w64) + 1e-30
        assert abs(dw32 - dw64) <= 4e-7 * abs(dw64) + 1e-30
    assert _return_type(k32, (WENDLAND_C4, f32(0.5), f32(2.0))) == numba.types.UniTuple(
        numba.float32, 2)
    args = (f32(5.2), f32(1.0), f32(0.1), f32(1e-4))
    h32 = real_variant(hll_viscous_weight, numba.float32)
    h32(*args)
    assert _return_type(h32, args) == numba.float32
    # the float64 build is untouched: a float32 argument meets float64 literals there
    hll_viscous_weight(*args)
    assert _return_type(hll_viscous_weight, args) == numba.float64


def _return_type(dispatcher, args):
    """Return type of the dispatcher's compilation for these arguments' types."""
    key = tuple(numba.typeof(a) for a in args)
    return dispatcher.overloads[key].signature.return_type


def test_float32_summary_keeps_float64_accumulators():
    """summary_terms casts explicitly (np.float64): the variant still returns float64."""
    f32 = np.float32
    v3 = (f32(0.1), f32(-0.2), f32(0.3))
    J = tuple(f32(0.01 * k) for k in range(9))
    args = (f32(0.002), v3, v3, v3, f32(0.4), f32(1.001), f32(0.002), f32(1.5), J, f32(0.0),
            f32(0.01), f32(0.0), f32(1.0), f32(6.25), f32(5.0), f32(1.0))
    v = real_variant(summary_terms, numba.float32)
    s32, lo32, hi32 = v(*args)
    s64, _, _ = summary_terms(*args)
    ret = _return_type(v, args)
    assert all(t.dtype == numba.float64 for t in ret.types), ret
    assert np.allclose(s32, s64, rtol=1e-6, atol=0)


# -- configuration variants (jit.source_variant with constants) -------------------------------
def _pair_args(frame, riemann, kid, visc_limit):
    """Arguments of flux.pair_flux for one disordered pair (a and b within each other's H)."""
    from sphles.schemes.wcmfm.scheme import SchemeParams
    rng = np.random.default_rng(3)
    def state(v):
        return (2e-3 + 1e-4 * v, 0.6, 1.0 + 0.01 * v, 6.25 + 0.25 * v, 0.1 * v, -0.2, 0.05,
                2e-3, 1e-3, 5.0, 1.0 / 0.6)
    def tup(k):
        return tuple(rng.normal(size=k) * 0.1)
    B = (300.0, 2.0, -1.0, 280.0, 0.5, 310.0)
    dx, dy, dz = 0.05, -0.03, 0.02
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    prm = SchemeParams(kid=kid, n_ngb=128.0, h_tol=0.2, alpha_factor=1.0,
                       s_v=1.0, s_p=1.0, psi1=0.5, psi2=0.25, p_cap_factor=1.0, rho_ref=1.0,
                       p_ref=6.25, c_s=5.0, eta=1e-2, visc_mode=1, visc_limit=visc_limit,
                       riemann=riemann, frame=frame, courant=0.4, filter_width=1.0,
                       sfs_constant=1.5, dt_inv=10.0)
    return (dx, dy, dz, r, 1.0 / r,
            state(1.0), B, tup(3), tup(3), tup(9), 1e-3,
            state(-1.0), B, tup(3), tup(3), tup(9), 2e-3, prm)


@pytest.mark.parametrize("frame,riemann,visc_limit", [(0, 0, 2), (1, 1, 1), (0, 1, 0)])
def test_configuration_variant_is_the_generic_function_at_those_switches(frame, riemann,
                                                                         visc_limit):
    """A variant with the record's (frame, riemann, kid, visc_limit) as constants returns
    bit for bit what the generic function returns for those switch values, and ignores the
    run-time values of the switches it was specialised on (so the constants, not the
    arguments, decide)."""
    from sphles.kernels import KERNEL_IDS
    from sphles.schemes.wcmfm import flux
    kid = KERNEL_IDS["wendland_c4"]
    consts = (("prm.frame", frame), ("prm.riemann", riemann), ("prm.kid", kid),
              ("prm.visc_limit", visc_limit))
    v = real_variant(flux.pair_flux, numba.float64, consts)
    assert v is not flux.pair_flux
    generic = flux.pair_flux(*_pair_args(frame, riemann, kid, visc_limit))
    assert v(*_pair_args(frame, riemann, kid, visc_limit)) == generic
    other = _pair_args(1 - frame, 1 - riemann, KERNEL_IDS["cubic_spline"], (visc_limit + 1) % 3)
    assert flux.pair_flux(*other) != generic          # the switches matter ...
    assert v(*other) == generic                       # ... but the variant's are constants


def test_constants_reach_the_callees_they_are_passed_to():
    """The kernel id given to pair_flux's variant reaches the kernel functions it calls as a
    constant of their own variants (the variant registry holds them)."""
    from sphles import jit
    from sphles.kernels import KERNEL_IDS, kernel_w_dw_inv
    from sphles.schemes.wcmfm import flux
    kid = KERNEL_IDS["cubic_spline"]
    real_variant(flux.pair_flux, numba.float64, (("prm.kid", kid),))
    assert any(key[:3] == (kernel_w_dw_inv.py_func, "float64", (("kid", kid),))
               for key in jit._VARIANTS)


def test_a_specialised_parameter_must_not_be_assigned():
    from sphles.jit import source_variant

    def f(kid, r):
        kid = kid + 1
        return kid * r
    with pytest.raises(ValueError, match="assigned"):
        source_variant(f, None, (("kid", 1),))


def test_a_pass_is_specialised_on_the_switches_it_reads_only():
    """The H solve's functions read prm.kid only (themselves and through the functions they
    pass the record to: the kernel, and in the Newton step the dimension it carries), or
    none: the other switches are dropped from their variants; the force pass's pair reaches
    all five through force_pair, the volumes' update none."""
    from sphles.jit import used_constants
    from sphles.schemes.wcmfm import passes as P
    sw = (("prm.frame", 0), ("prm.kid", 3), ("prm.riemann", 0), ("prm.visc_limit", 2),
          ("prm.visc_mode", 1))
    assert used_constants(P.density_init.py_func, sw) == (("prm.kid", 3),)
    assert used_constants(P.density_step.py_func, sw) == (("prm.kid", 3),)
    assert used_constants(P.volumes_update.py_func, sw) == ()
    assert used_constants(P.forces_pair.py_func, sw) == sw


def test_inlined_physics_functions_take_at_most_30_parameters_and_variants_keep_inlining():
    """numba inlines a call (jit.physics(inline="always")) only if it has at most 30
    arguments (CPython >= 3.11 compiles a longer call as f(*args), which numba's inliner
    refuses); the configuration variants of an inlined function are inlined too."""
    import inspect
    from sphles import jit
    from sphles.schemes.wcmfm import flux
    import sphles.schemes.wcmfm.passes  # noqa: F401  (registers force_pair)
    inlined = [f for f, d in jit._PHYSICS.items() if d.targetoptions.get("inline") == "always"]
    assert flux.pair_flux.py_func in inlined
    for f in inlined:
        n = len(inspect.signature(f).parameters)
        assert n <= 30, f"{f.__name__} is inlined but takes {n} parameters"
    v = real_variant(flux.pair_flux, numba.float64, (("prm.frame", 0),))
    assert v.targetoptions.get("inline") == "always"


@pytest.mark.parametrize("backend,method,steps", [("cpu", "wcmfm", 3),
                                                  ("cpu", "delta_plus_sph", 3),
                                                  ("cuda", "wcmfm", 1)])
def test_a_specialised_run_is_the_generic_run_bit_for_bit(cfg_factory, monkeypatch, backend,
                                                          method, steps):
    """What a run compiles (its loops and kernels with the configuration's switches as
    constants, schemes.base.SPECIALISE) against the generic build the rest of the suite
    runs (tests/conftest.py): the same particles after some steps, bit for bit."""
    from sphles import Simulation
    from sphles.schemes import base
    cfg = cfg_factory("case.n=6", "scheme.n_ngb=64", "case.jitter=0.3",
                      f'run.backend="{backend}"', f'scheme.method="{method}"')
    out = {}
    for specialise in (False, True):
        monkeypatch.setattr(base, "SPECIALISE", specialise)
        sim = Simulation(cfg)
        assert bool(sim.scheme.switch_values(sim.params)) == specialise
        for _ in range(steps):
            sim.step()
        o = np.argsort(sim.state.ids)
        out[specialise] = (sim.state.x[o], sim.state.v[o], sim.acc[o], sim.dt)
    for a, b in zip(out[False], out[True]):
        assert np.array_equal(a, b)
