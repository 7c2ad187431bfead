"""The SFS models with passes of their own (sphles.sfs_models; docs/sfs_models.md): what each
must do on fields whose answer is known, conservation, resume, and a user-written model."""
import math

import numpy as np
import pytest

from sphles import Simulation
from sphles.engine import GATHER, Field, Pass
from sphles.jit import physics
from sphles.kernels import kernel_id, kernel_w
from sphles.sfs import eddy_viscosity, register_sfs_model

from conftest import resumed_and_reference

A = np.array([[0.3, -0.7, 0.2], [0.5, 0.1, -0.4], [-0.6, 0.8, -0.2]])   # a generic 3-D gradient
SCHEMES = ("wcmfm", "delta_plus_sph")
JITTERED = ["case.jitter=0.3", "case.seed=3", "scheme.n_ngb=64"]


def _evaluated(cfg_factory, method, model, n, velocity, *over):
    """A simulation of ``model`` whose fields are evaluated on the velocity field
    ``velocity(x)`` (a jittered lattice)."""
    sim = Simulation(cfg_factory(f"case.n={n}", *JITTERED, f"scheme.method={method}",
                                 f"sfs.model={model}", "sfs.filter_width=1", *over))
    up = {"v": velocity(sim.state.x.copy(), sim.box[0])}
    if sim.scheme.has_field("lagrangian_lm"):      # start the averages afresh on this field
        up["lagrangian_lm"] = np.full((sim.n, 2), -1.0)
    sim.backend.upload(up)
    sim.evaluate("v")
    return sim


def _sigma_of_own_gradient(sim):
    """eta of plain sigma from each particle's gradient J (the model without the filter)."""
    J, rho, H = sim.fields["J"], sim.fields["rho"], sim.state.H
    return np.array([eddy_viscosity("sigma", J[i].reshape(3, 3), rho[i], 2 * H[i])
                     for i in range(len(H))])


def _interior(sim):
    """Particles whose neighbours' neighbours do not reach across the box's faces, where a
    linear field jumps (2 supports and the list margin)."""
    x, L, H = sim.state.x, sim.box[0], sim.state.H
    return np.minimum(x, L - x).min(axis=1) > 2.3 * H.max()


def _linear(x, L):
    return (x - 0.5 * L) @ A.T


def _mode(x, L):
    """One Fourier mode of wavenumber k = 1, three-dimensional (sigma does not vanish)."""
    return np.stack([np.sin(x[:, 1]), np.sin(x[:, 2]), np.sin(x[:, 0])], axis=1)


def _one_minus_kernel_transform(k, H):
    """1 - W^(k): the share of a mode of wavenumber k that the kernel filter removes
    (continuum; the 3-D Fourier transform of the radial kernel)."""
    r = np.linspace(1e-9, H, 20001)
    w = np.array([kernel_w(kernel_id("wendland_c4"), q, H) for q in r]) * 4 * np.pi * r * r
    return 1.0 - np.trapezoid(w * np.sinc(k * r / np.pi), r) / np.trapezoid(w, r)


@pytest.mark.parametrize("method", SCHEMES)
def test_high_pass_sigma_vanishes_on_a_linear_field(cfg_factory, method):
    """J' = J - <J>_K = 0 where J is exact (both schemes' gradients are for a linear field):
    eta' is zero to round-off where plain sigma is not, on a jittered arrangement."""
    sim = _evaluated(cfg_factory, method, "high_pass_sigma", 20, _linear)
    inner = _interior(sim)
    assert inner.sum() > 300
    eta_model = sim.host("eta_model")[0][inner]
    ref = _sigma_of_own_gradient(sim)[inner]
    assert ref.min() > 0.0
    assert np.max(eta_model) < 1e-12 * np.max(ref)
    assert np.all(sim.fields["eta_sfs"][inner] == eta_model)    # after the model's force pass


@pytest.mark.parametrize("method", SCHEMES)
def test_high_pass_sigma_on_a_resolved_mode(cfg_factory, method):
    """A mode at k = 1 <= k_kern / 4 (24^3, N_ngb = 64: k_kern = pi / H = 4.6-4.8): eta' is
    the share 1 - W^(k) of plain sigma's (D_sigma is homogeneous of degree one and
    <J>_K = W^(k) J for a mode); bound: 3 (1 - W^(k)), the continuum's 1.1-1.2 % with the
    jittered lattice's quadrature error of the filter (measured 2.1-2.5 times it)."""
    sim = _evaluated(cfg_factory, method, "high_pass_sigma", 24, _mode)
    H = float(sim.state.H.max())
    assert 1.0 <= math.pi / H / 4
    share = _one_minus_kernel_transform(1.0, H)
    ratio = np.max(sim.host("eta_model")[0]) / np.max(_sigma_of_own_gradient(sim))
    assert 0.0 < ratio < 3 * share, (ratio, share)


@pytest.mark.parametrize("method", SCHEMES)
def test_noise_drag_rate_vanishes_on_a_linear_field_and_is_small_on_a_mode(cfg_factory,
                                                                          method):
    """The residual d_ij = v_j - v_i - (J_i + J_j)/2 x_ij is zero for a linear field with an
    exact gradient; for the mode (|v| = 1, k = 1) it is the trapezoid rule's error,
    |d| <= (k r)^3 / 12 |v|, so gamma / (C k) <= (k H)^2 / 12."""
    sim = _evaluated(cfg_factory, method, "noise_drag", 20, _linear)
    inner = _interior(sim)
    rate = sim.host("sfs_rate")[0]
    assert np.max(rate[inner]) < 1e-12 * np.max(np.abs(A))
    assert np.max(rate[~inner]) > 0.1          # the field's jump at the faces is noise to it
    sim = _evaluated(cfg_factory, method, "noise_drag", 24, _mode)
    H = float(sim.state.H.max())
    rate = sim.host("sfs_rate")[0]
    assert 0.0 < np.max(rate) < H * H / 12, (np.max(rate), H * H / 12)


def _shepard(x, H, vol, L, f):
    """<f>_i = sum_j W(r_ij, H_i) V_j f_j / sum_j W(r_ij, H_i) V_j over all j (i included),
    brute force over the pairs, minimum image."""
    kid = kernel_id("wendland_c4")
    out = np.empty_like(f)
    for i in range(len(x)):
        d = x - x[i]
        d -= L * np.round(d / L)
        r = np.sqrt(np.sum(d * d, axis=1))
        near = r < H[i]
        w = np.array([kernel_w(kid, q, H[i]) for q in r[near]]) * vol[near]
        out[i] = w @ f[near] / w.sum()
    return out


def test_dynamic_coefficient_is_the_germano_identity_by_hand(cfg_factory):
    """At the first evaluation I_LM = L:m and I_MM = m:m (the instantaneous values), with
    L = (v v)^ - v^ v^, m = (|S| S)^ - 4 |S^| S^, ^ the kernel filter three times: computed
    here with numpy from the run's own v and J and compared; eta_sfs = rho |S| max(0,
    L:m) / (2 m:m) (M = 2 Delta^2 m, C Delta^2 = <L:M> Delta^2 / <M:M>)."""
    def field(x, L):
        return np.stack([np.sin(x[:, 1]) + 0.3 * np.sin(2 * x[:, 2]), np.sin(x[:, 2]),
                         np.sin(x[:, 0]) * np.cos(x[:, 1])], axis=1)
    sim = _evaluated(cfg_factory, "wcmfm", "lagrangian_dynamic", 10, field)
    x, H, v = sim.state.x, sim.state.H, sim.state.v
    J, rho, vol = sim.fields["J"], sim.fields["rho"], sim.fields["vol"]
    Jm = J.reshape(-1, 3, 3)
    S = 0.5 * (Jm + Jm.transpose(0, 2, 1)) - np.eye(3) * np.trace(Jm, axis1=1, axis2=2)[:, None,
                                                                                    None] / 3
    norm = np.sqrt(2 * np.einsum("nab,nab->n", S, S))
    sym = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    f = np.concatenate([v, np.stack([v[:, a] * v[:, b] for a, b in sym], 1),
                        np.stack([norm * S[:, a, b] for a, b in sym], 1),
                        np.stack([S[:, a, b] for a, b in sym], 1)], axis=1)
    for _ in range(3):
        f = _shepard(x, H, vol, sim.box[0], f)
    w6 = np.array([1, 2, 2, 1, 2, 1.0])                          # a:b of symmetric 6-tuples
    L6 = f[:, 3:9] - np.stack([f[:, a] * f[:, b] for a, b in sym], 1)
    sh = f[:, 15:21]
    shn = np.sqrt(2 * (sh * sh) @ w6)
    m6 = f[:, 9:15] - 4.0 * shn[:, None] * sh
    LM, MM = (L6 * m6) @ w6, (m6 * m6) @ w6
    lm = sim.host("lagrangian_lm")[0]
    assert np.allclose(lm[:, 0], LM, rtol=1e-9, atol=1e-12 * np.abs(LM).max())
    assert np.allclose(lm[:, 1], MM, rtol=1e-9)
    eta = rho * norm * np.maximum(LM, 0) / (2 * MM)
    assert np.allclose(sim.fields["eta_sfs"], eta, rtol=1e-8, atol=1e-14)
    assert 0.0 < np.mean(LM > 0) < 1.0          # both signs: the clipping is exercised

MODELS = [("wcmfm", "high_pass_sigma"), ("wcmfm", "noise_drag"), ("wcmfm", "lagrangian_dynamic"),
          ("delta_plus_sph", "high_pass_sigma"), ("delta_plus_sph", "noise_drag"),
          ("delta_plus_sph", "lagrangian_dynamic"), ("delta_plus_sph", "delta_les")]


@pytest.mark.parametrize("method,model", MODELS)
def test_models_conserve_mass_and_momentum(cfg_factory, method, model):
    """Six steps of the Taylor-Green vortex (8^3, jittered), with the model acting (it
    changes the velocities): total mass exact, total momentum to round-off.  (delta_les at
    f = 0.25: at f = 1 its density diffusion is beyond the explicit step's stability,
    docs/sfs_models.md.)"""
    f = 0.25 if model == "delta_les" else 1
    over = ["case.n=8", *JITTERED, f"scheme.method={method}", f"sfs.filter_width={f}"]
    on = Simulation(cfg_factory(*over, f"sfs.model={model}"))
    off = Simulation(cfg_factory(*over))
    m0 = on.state.m.sum()
    scale = float(np.sum(on.state.m * np.linalg.norm(on.state.v, axis=1)))
    for _ in range(6):
        dt = min(on.dt, off.dt)
        on.step(dt)
        off.step(dt)
    st = on.state
    assert st.m.sum() == pytest.approx(m0, rel=1e-14)
    assert np.max(np.abs((st.m[:, None] * st.v).sum(axis=0))) < 1e-13 * scale
    io, ia = np.argsort(on.state.ids), np.argsort(off.state.ids)
    assert np.max(np.abs(on.state.v[io] - off.state.v[ia])) > 1e-8   # the model acts


def test_delta_les_is_refused_for_wcmfm(cfg_factory):
    from sphles.config import ConfigError
    with pytest.raises(ConfigError, match="delta_plus_sph"):
        cfg_factory("sfs.model=delta_les", "sfs.filter_width=1")


def test_resume_with_the_carried_averages_is_bit_for_bit(cfg_factory):
    """The Lagrangian averages I_LM, I_MM are carried: a run resumed from a checkpoint
    continues bit for bit."""
    cfg = cfg_factory("case.n=8", *JITTERED, "sfs.model=lagrangian_dynamic",
                      "sfs.filter_width=1")
    ref, resumed, ck = resumed_and_reference(cfg)
    assert "lagrangian_lm" in ck
    for k in ("x", "v", "m", "H"):
        assert np.array_equal(getattr(ref.state, k), getattr(resumed.state, k)), k
    assert np.array_equal(ref.host("lagrangian_lm")[0], resumed.host("lagrangian_lm")[0])


# -- a user-written model with one pass of its own (docs/extending.md, "A new SFS model") ------
@physics
def neighbour_mean_init(ins, i, prm):
    return 0.0, 0.0


@physics
def neighbour_mean_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    H, rho = ins
    if r2 * (1.0 / (H[i] * H[i])) >= 1.0:
        return acc
    return acc[0] + rho[j], acc[1] + 1.0


@physics
def neighbour_mean_finish(acc, ins, outs, i, prm):
    """eta_sfs_i = C times the mean density of i's neighbours within H_i."""
    H, rho = ins
    eta_sfs, count = outs
    eta_sfs[i] = prm.sfs_constant * acc[0] / acc[1]
    count[i] = acc[1]


def test_user_model_with_a_pass_of_its_own(cfg_factory):
    register_sfs_model(
        "test_neighbour_mean", 0.01, "a test",
        fields=(Field("ngb_count", 1, "derived", initial=0.0),),
        passes=(Pass("neighbour_mean", ("H", "rho"), ("eta_sfs", "ngb_count"), shape=GATHER,
                     neighbour_reads=("rho",), init=neighbour_mean_init,
                     pair=neighbour_mean_pair, finish=neighbour_mean_finish),),
        viscosity=("neighbour_mean",), replace=True)
    sim = Simulation(cfg_factory("case.n=8", *JITTERED, "sfs.model=test_neighbour_mean",
                                 "sfs.filter_width=1"))
    x, H, rho = sim.state.x, sim.state.H, sim.fields["rho"]
    L = sim.box[0]
    for i in (0, 100, 300):
        d = x - x[i]
        d -= L * np.round(d / L)
        r2 = np.sum(d * d, axis=1)
        near = (r2 > 0) & (r2 < H[i] ** 2)
        assert sim.host("ngb_count")[0][i] == near.sum()
        assert sim.fields["eta_sfs"][i] == pytest.approx(0.01 * rho[near].mean(), rel=1e-12)
    sim.step()
    assert np.all(np.isfinite(sim.state.v))
