"""The Lagrangian dynamic Smagorinsky model (Meneveau, Lund & Cabot 1996, J. Fluid Mech. 319;
docs/method.md section 5b; docs/sfs_models.md).

Smagorinsky's eta = rho C Delta^2 |S| with the coefficient from the Germano identity: with a
test filter ^ on top of the grid filter,

    L_ij = (v_i v_j)^ - v^_i v^_j,   M_ij = 2 Delta^2 ((|S| S)^ - alpha^2 |S^| S^),

(S the deviatoric strain rate, |S| = sqrt(2 S:S)), and C = <L:M> / <M:M>, the averages taken
along the fluid's paths.  In a particle code the paths are the particles: I_LM and I_MM are
carried fields, relaxed each step towards the instantaneous values,

    I^{n+1} = eps X^{n+1} + (1 - eps) I^n,  eps = (dt/T) / (1 + dt/T),
    T = theta Delta (|I_LM| I_MM)^(-1/8),   theta = 1.5 (the model's constant),

started from the instantaneous values at the first evaluation; C = max(0, I_LM / I_MM)
(clipped at zero: no backscatter).  The grid filter is SPH's own, the kernel (the paper's
coarse-graining at D_K); the test filter is the kernel filter <.>_K applied three times,
whose second moment is three times the kernel's, so that grid and test filter together are
twice the kernel's width (alpha = 2; second moments add under convolution).  Since
C Delta^2 follows from L and M / Delta^2 alone, the filter width f only enters T.
"""
import math

from ..engine import GATHER, PARTICLE, Field, Pass
from ..jit import define, physics
from ..physics.passes import filter_width, row9
from .filters import model_spec, neighbour_weight, self_weight

#: alpha^2: (grid + test filter width / grid filter width)^2 (module docstring)
ALPHA2 = 4.0
#: how often the kernel filter is applied to make the test filter
TEST_FILTER_PASSES = 3
#: columns of the test-filtered set: v (3), v v (6), |S| S (6), S (6) (symmetric xx xy xz yy yz zz)
COLUMNS = 21

FIELDS = (
    Field("germano_a", COLUMNS, "derived", doc="v, v v, |S| S, S; filtered in turn (dynamic)"),
    Field("germano_b", COLUMNS, "derived", doc="the same, filtered (dynamic)"),
    Field("lagrangian_lm", 2, "carried", initial=-1.0,
          doc="I_LM, I_MM of the Lagrangian dynamic model (negative: not yet started)"),
)


@physics
def deviatoric_strain(J):
    """S_d as a symmetric 6-tuple (xx, xy, xz, yy, yz, zz) and |S| = sqrt(2 S_d:S_d)."""
    tr = (J[0] + J[4] + J[8]) / 3.0
    s = (J[0] - tr, 0.5 * (J[1] + J[3]), 0.5 * (J[2] + J[6]), J[4] - tr, 0.5 * (J[5] + J[7]),
         J[8] - tr)
    ss = s[0] * s[0] + s[3] * s[3] + s[5] * s[5] + 2.0 * (s[1] * s[1] + s[2] * s[2]
                                                            + s[4] * s[4])
    return s, math.sqrt(2.0 * ss)


@physics
def sym_contract(a, b):
    """a:b of two symmetric 6-tuples."""
    return (a[0] * b[0] + a[3] * b[3] + a[5] * b[5]
            + 2.0 * (a[1] * b[1] + a[2] * b[2] + a[4] * b[4]))


@physics
def prepare_update(ins, outs, i, h, box, prm):
    """The set to test-filter: v, v v, |S| S, S of particle i."""
    v, J = ins
    (a,) = outs
    s, sn = deviatoric_strain(row9(J, i))
    u = (v[i, 0], v[i, 1], v[i, 2])
    vv = (u[0] * u[0], u[0] * u[1], u[0] * u[2], u[1] * u[1], u[1] * u[2], u[2] * u[2])
    for c in range(3):
        a[i, c] = u[c]
    for c in range(6):
        a[i, 3 + c] = vv[c]
        a[i, 9 + c] = sn * s[c]
        a[i, 15 + c] = s[c]


# The kernel filter of a 21-column field as one gather (init, pair, finish): generated, since a
# tuple of 21 sums is written out element by element.
_COLS = range(COLUMNS)
_FILTER_INIT = f"""
def filter_init(ins, i, prm):
    x, H, vol, f = ins
    w = self_weight(prm.kid, vol[i], H[i])
    return (w, {", ".join(f"w * f[i, {c}]" for c in _COLS)})
"""
_FILTER_PAIR = f"""
def filter_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    x, H, vol, f = ins
    w = neighbour_weight(kid, r2, vol[j], H[i])
    if w == 0.0:
        return acc
    return (acc[0] + w, {", ".join(f"acc[{c + 1}] + w * f[j, {c}]" for c in _COLS)})
"""
_FILTER_FINISH = f"""
def filter_finish(acc, ins, outs, i, prm):
    (g,) = outs
    q = 1.0 / acc[0]
{chr(10).join(f"    g[i, {c}] = q * acc[{c + 1}]" for c in _COLS)}
"""
# (one source per function: a generated function's variants are made from its own source)
_ns = {"self_weight": self_weight, "neighbour_weight": neighbour_weight, "__name__": __name__}
filter_init = physics(define(_FILTER_INIT, "filter_init", _ns, __file__))
filter_pair = physics(define(_FILTER_PAIR, "filter_pair", _ns, __file__), inline="always")
filter_finish = physics(define(_FILTER_FINISH, "filter_finish", _ns, __file__))


@physics
def germano_terms(f, i):
    """(L:M, M:M) / Delta^2-free parts from the test-filtered set f (row i): L_ij =
    (v v)^ - v^ v^, M_ij / (2 Delta^2) = (|S| S)^ - alpha^2 |S^| S^."""
    u = (f[i, 0], f[i, 1], f[i, 2])
    L = (f[i, 3] - u[0] * u[0], f[i, 4] - u[0] * u[1], f[i, 5] - u[0] * u[2],
         f[i, 6] - u[1] * u[1], f[i, 7] - u[1] * u[2], f[i, 8] - u[2] * u[2])
    sh = (f[i, 15], f[i, 16], f[i, 17], f[i, 18], f[i, 19], f[i, 20])
    shn = math.sqrt(2.0 * sym_contract(sh, sh))
    m = (f[i, 9] - ALPHA2 * shn * sh[0], f[i, 10] - ALPHA2 * shn * sh[1],
         f[i, 11] - ALPHA2 * shn * sh[2], f[i, 12] - ALPHA2 * shn * sh[3],
         f[i, 13] - ALPHA2 * shn * sh[4], f[i, 14] - ALPHA2 * shn * sh[5])
    return sym_contract(L, m), sym_contract(m, m)


@physics
def coefficient_update(ins, outs, i, h, box, prm):
    """Relax I_LM, I_MM along the particle's path over the step h (module docstring), then
    eta_sfs_i = rho_i C Delta_i^2 |S_i|, C Delta^2 = max(0, I_LM / I_MM) / 2 from the
    Delta-free L:m, m:m (M = 2 Delta^2 m)."""
    f, rho, H, J = ins
    lm, eta_sfs = outs
    LM, MM = germano_terms(f, i)
    ilm, imm = lm[i, 0], lm[i, 1]
    delta = filter_width(H[i], prm.filter_width)
    if imm < 0.0:                        # the first evaluation: the instantaneous values
        ilm, imm = LM, MM
    elif h > 0.0:
        # the stored averages are of L:m and m:m (M = 2 Delta^2 m): I_LM I_MM = 8 Delta^6
        # i_LM i_MM
        prod = 8.0 * delta ** 6 * abs(ilm) * imm
        if prod > 0.0:
            t = prm.sfs_constant * delta * prod ** (-0.125)
            eps = (h / t) / (1.0 + h / t)
        else:
            eps = 1.0
        ilm = eps * LM + (1.0 - eps) * ilm
        imm = eps * MM + (1.0 - eps) * imm
    lm[i, 0] = ilm
    lm[i, 1] = imm
    c_delta2 = 0.0
    if imm > 0.0 and ilm > 0.0:
        c_delta2 = 0.5 * ilm / imm
    _, sn = deviatoric_strain(row9(J, i))
    eta_sfs[i] = rho[i] * c_delta2 * sn


_FILTER_READS = ("x", "H", "vol")
PASSES = (
    Pass("germano_set", ("velocity", "J"), ("germano_a",), shape=PARTICLE,
         update=prepare_update, timer="sfs"),
    Pass("test_filter_ab", _FILTER_READS + ("germano_a",), ("germano_b",), shape=GATHER,
         neighbour_reads=("x", "vol", "germano_a"), init=filter_init, pair=filter_pair,
         finish=filter_finish, timer="sfs"),
    Pass("test_filter_ba", _FILTER_READS + ("germano_b",), ("germano_a",), shape=GATHER,
         neighbour_reads=("x", "vol", "germano_b"), init=filter_init, pair=filter_pair,
         finish=filter_finish, timer="sfs"),
    Pass("lagrangian_coefficient", ("germano_b", "rho", "H", "J"), ("lagrangian_lm", "eta_sfs"),
         shape=PARTICLE, update=coefficient_update, timer="sfs"),
)

#: The model's registration (sphles.sfs.register_sfs_model, which sphles.sfs calls: the
#: models do not import sphles.sfs, so that the registry and they form no import circle).
MODEL = model_spec(
    "lagrangian_dynamic", 1.5,
    "Smagorinsky with the Germano-identity coefficient averaged along particle paths "
    "(Meneveau, Lund & Cabot 1996, J. Fluid Mech. 319, 353; constant: theta of the "
    "relaxation time T = theta Delta (I_LM I_MM)^(-1/8)); test filter: the kernel filter "
    "three times (alpha = 2); docs/method.md section 5b",
    fields=FIELDS, passes=PASSES,
    viscosity=("germano_set", "test_filter_ab", "test_filter_ba", "test_filter_ab",
               "lagrangian_coefficient"))
