"""The compile policy's precision variants (jit.real_variant): a float32 build computes in
float32, the float64 build is the function as written."""
import numba
import numpy as np

from sphles.jit import real_variant
from sphles.kernels import WENDLAND_C4, kernel_w_dw_inv
from sphles.physics.passes import summary_terms
from sphles.physics.viscosity import hll_viscous_weight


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
