"""The CUDA backend against the CPU backend, on tiny N (numba's CUDA simulator in CI; the real
GPU when NUMBA_ENABLE_CUDASIM=0 on a machine with one, as benchmarks/gpu_check.sh runs it).

Both backends evaluate the same physics functions; they differ in neighbour search (Verlet
list vs. device cell grid), summation order, pair evaluation (scatter once vs. gather twice)
and, on a GPU, FMA contraction.  Each of these changes results at round-off only, so fields
must agree to 1e-12 relative to their largest magnitude (float64).
"""
import os

import h5py
import numpy as np
import pytest

from sphles import Simulation, load_config
from sphles.cli import main as cli_main

import numba

SIM = bool(numba.config.ENABLE_CUDASIM)


def _gpu_or_simulator():
    if SIM:
        return True
    from numba import cuda
    return cuda.is_available()


pytestmark = pytest.mark.skipif(not _gpu_or_simulator(),
                                reason="NUMBA_ENABLE_CUDASIM=0 and no CUDA device")

FIELDS = ("rho", "vol", "n", "kappa", "B", "grad_rho", "grad_p", "J", "eta_sfs", "vsig")
TOL = 1e-12

# 6^3 particles with N_ngb = 64 (the kernel's least): the simulator's cost is per candidate
# pair, 2.8x less than at 8^3.  At 6^3 nearly every particle is a candidate of every other, so
# the tests of the culled cell walk and of a grid rebuild run at 8^3 (CULL), where it culls.
# (The CPU side of a pair is a compiled run: its cost is compiling, the same at any N.)
BASE = ["case.n=6", "scheme.n_ngb=64", "case.jitter=0.3", "case.seed=4",
        "run.progress_interval=1000"]
CULL = ["case.n=8"]


def _pair(*over):
    cpu = Simulation(load_config(None, BASE + list(over) + ["run.backend=cpu"]))
    gpu = Simulation(load_config(None, BASE + list(over) + ["run.backend=cuda"]))
    return cpu, gpu


def _relative_differences(a, b):
    """{quantity: max |a - b| / max |a|} over every field and the state, matched by id."""
    ia, ib = np.argsort(a.state.ids), np.argsort(b.state.ids)
    out = {}
    arrays = [(k, getattr(a.state, k)[ia], getattr(b.state, k)[ib]) for k in ("x", "v", "m", "H")]
    arrays += [(k, a.fields[k][ia], b.fields[k][ib]) for k in FIELDS]
    arrays += [("acc", a.acc[ia], b.acc[ib]), ("force", a.force[ia], b.force[ib])]
    for k, A, B in arrays:
        scale = float(np.max(np.abs(A)))
        d = float(np.max(np.abs(A - B)))
        out[k] = d / scale if scale > 0 else d
    return out


def _assert_close(a, b, tol=TOL):
    d = _relative_differences(a, b)
    bad = {k: v for k, v in d.items() if not v <= tol}
    assert not bad, f"fields differ beyond {tol:g}: {bad}"


def test_every_pass_matches_cpu_at_the_first_evaluation():
    """H solve, volumes, gradients, eddy viscosity, forces and dt on a jittered lattice
    (Smagorinsky: the sigma model vanishes on the initial, two-dimensional TGV)."""
    cpu, gpu = _pair(*CULL, "sfs.model=smagorinsky", "sfs.filter_width=1")
    assert np.max(gpu.fields["eta_sfs"]) > 0          # the model really acts here
    _assert_close(cpu, gpu)
    assert gpu.dt == pytest.approx(cpu.dt, rel=TOL)
    for k, v in cpu.summary.items():
        assert gpu.summary[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k
    # the culled cell walk finds every interacting pair the CPU's list holds
    pairs = cpu.backend.interacting_pairs()
    assert gpu.backend.interacting_pairs() == pairs
    assert gpu.backend.candidate_pairs() >= pairs
    assert cpu.backend.candidate_pairs() >= pairs


@pytest.mark.parametrize("variant", [(), ("fluid.gamma=4",),    # the linear EOS; Tait
                                     # GIZMO's star pressure with its chain exercised: at
                                     # p_ref = 0.5 it moves every particle's force (2.4 %
                                     # median, 31 % at most, against the default)
                                     ('scheme.star_pressure="gizmo"', "fluid.p_ref=0.5")])
def test_three_steps_match_cpu_and_conserve_mass_and_momentum(variant):
    cpu, gpu = _pair(*variant)
    m0 = gpu.state.m[np.argsort(gpu.state.ids)].copy()
    p0 = (gpu.state.m[:, None] * gpu.state.v).sum(axis=0)
    scale = float(np.sum(gpu.state.m * np.linalg.norm(gpu.state.v, axis=1)))
    for _ in range(3):
        cpu.step()
        gpu.step()
        assert gpu.last_dt == pytest.approx(cpu.last_dt, rel=TOL)
    _assert_close(cpu, gpu)
    assert np.array_equal(gpu.state.m[np.argsort(gpu.state.ids)], m0)
    p1 = (gpu.state.m[:, None] * gpu.state.v).sum(axis=0)
    assert np.max(np.abs(p1 - p0)) < 1e-13 * scale
    # gather form: every pair is computed by both particles, bit for bit the same
    assert np.max(np.abs(gpu.force.sum(axis=0))) < 1e-13 * np.abs(gpu.force).sum()


def test_a_grid_rebuild_inside_the_step_keeps_the_predicted_state_in_order():
    """The H solve may rebuild (and re-sort) the grid after the predicted velocity was formed;
    the step must come out as without the rebuild."""
    cpu, gpu = _pair(*CULL)
    be = gpu.backend
    dt = cpu.dt
    cpu.step(dt)
    half = 0.5 * dt
    be.run_pass("kick", h=half)
    be.run_pass("drift", h=dt)
    gpu.update_neighbours()
    be.run_pass("kick", velocity="v_pred", h=half)
    x_before = be.to_host(["x"])["x"].copy()
    be._build(be.R * 1.25)                  # what the H solve does when H is capped
    assert not np.array_equal(be.to_host(["x"])["x"], x_before)   # the particles moved
    gpu.evaluate("v_pred")
    be.run_pass("kick", h=half)
    gpu._invalidate()
    _assert_close(cpu, gpu)


def test_resume_on_cuda_is_bit_for_bit(tmp_path, in_repo):
    ref = _run(tmp_path, "ref", "run.max_steps=4", "run.backend=cuda")
    out = _run(tmp_path, "split", "run.max_steps=2", "run.backend=cuda")
    assert cli_main(["run", "--resume", str(out), "--set", "run.max_steps=4"]) == 0
    (sa, _), (sb, _) = _last_snapshot(ref), _last_snapshot(out)
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k
    assert (ref / "series.csv").read_text() == (out / "series.csv").read_text()


@pytest.mark.parametrize("variant", [
    (), ("scheme.upwind_scale=0.0", 'scheme.viscous_limiter="energy"'),
    ('scheme.upwind_switch="jump"', "scheme.upwind_scale=0.2")])
def test_eulerian_frame_step_matches_cpu(variant):
    cpu, gpu = _pair("scheme.frame=eulerian", *variant)
    cpu.step()
    gpu.step()
    _assert_close(cpu, gpu)
    assert np.array_equal(np.sort(gpu.state.x, axis=0), np.sort(cpu.state.x, axis=0))


@pytest.mark.parametrize("variant", [("scheme.shifting=lind", "scheme.density_diffusion=0.1"),
                                     ("scheme.shifting=closure",),
                                     ("scheme.shifting=delta_plus",)])
def test_noise_mitigation_steps_match_cpu_and_conserve(variant):
    """Shifting (ALE) and density diffusion: the shifting and mitigation kernels and the
    conservative kicks give the CPU's step; mass and momentum are conserved."""
    cpu, gpu = _pair(*variant)
    M0 = float(np.sum(gpu.state.m))
    for _ in range(2):
        cpu.step()
        gpu.step()
    _assert_close(cpu, gpu)
    ia, ib = np.argsort(cpu.state.ids), np.argsort(gpu.state.ids)
    du_c, du_g = cpu.host("du")[0][ia], gpu.host("du")[0][ib]
    assert np.max(np.abs(du_c)) > 0
    assert np.max(np.abs(du_c - du_g)) <= TOL * np.max(np.abs(du_c))
    assert np.max(np.abs(cpu.state.m[ia] - gpu.state.m[ib])) <= TOL * np.max(cpu.state.m)
    assert abs(float(np.sum(gpu.state.m)) - M0) < 1e-13 * M0
    scale = float(np.sum(gpu.state.m * np.linalg.norm(gpu.state.v, axis=1)))
    p1 = (gpu.state.m[:, None] * gpu.state.v).sum(axis=0)
    assert np.max(np.abs(p1)) < 1e-13 * scale


def test_float32_on_both_backends_against_float64():
    cpu32, gpu32 = _pair("run.precision=float32")
    ref = Simulation(load_config(None, BASE + ["run.backend=cpu"]))
    assert gpu32.state.x.dtype == np.float32
    for s in (cpu32, gpu32, ref):
        s.step()
    ev = {k: 0.5 * s.summary["two_e_kin"] for k, s in
          (("cpu32", cpu32), ("gpu32", gpu32), ("ref", ref))}
    assert abs(ev["gpu32"] - ev["cpu32"]) < 1e-6 * ev["ref"]
    assert abs(ev["gpu32"] - ev["ref"]) < 1e-5 * ev["ref"]
    d = _relative_differences(cpu32, gpu32)
    assert max(d.values()) < 1e-4, d


def _run(tmp_path, name, *over):
    out = tmp_path / name
    # the pairs' particles (BASE): the comparisons do not need the paper's N_ngb = 128
    rc = cli_main(["run", "examples/taylor_green_paper.toml", "--output", str(out), "--force",
                   "--set", "case.n=6", "--set", "scheme.n_ngb=64",
                   "--set", "run.progress_interval=1000"]
                  + [a for o in over for a in ("--set", o)])
    assert rc == 0
    return out


def _last_snapshot(run_dir):
    with h5py.File(sorted(run_dir.glob("snapshot_*.h5"))[-1], "r") as h:
        return {k: h["PartType0"][k][()] for k in h["PartType0"]}, dict(h["Header"].attrs)


@pytest.fixture
def in_repo(monkeypatch):
    monkeypatch.chdir(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_command_line_run_on_cuda_gives_the_cpu_snapshot(tmp_path, in_repo):
    a = _run(tmp_path, "cpu", "run.max_steps=3", "run.backend=cpu")
    b = _run(tmp_path, "cuda", "run.max_steps=3", "run.backend=cuda")
    (sa, ha), (sb, hb) = _last_snapshot(a), _last_snapshot(b)
    assert ha["Time"] == pytest.approx(hb["Time"], rel=1e-13) and hb["Step"] == 3
    assert set(sa) == set(sb)
    assert np.array_equal(sa["ParticleIDs"], sb["ParticleIDs"])
    for k in sa:
        scale = max(float(np.max(np.abs(sa[k]))), 1e-300)
        assert np.max(np.abs(sa[k] - sb[k])) <= TOL * scale, k
    for p in (b / "series.csv", b / "checkpoint.h5", b / "snapshots.xmf"):
        assert p.exists()
    ca = np.genfromtxt(a / "series.csv", delimiter=",", names=True)
    cb = np.genfromtxt(b / "series.csv", delimiter=",", names=True)
    assert np.allclose(ca["e_v"], cb["e_v"], rtol=1e-12, atol=0)


@pytest.mark.parametrize("first,second", [("cuda", "cpu"), ("cpu", "cuda")])
def test_checkpoint_resumes_on_the_other_backend(tmp_path, in_repo, first, second):
    ref = _run(tmp_path, "ref", "run.max_steps=4", "run.backend=cpu")
    out = _run(tmp_path, "split", "run.max_steps=2", f"run.backend={first}")
    rc = cli_main(["run", "--resume", str(out), "--set", "run.max_steps=4",
                   "--set", f"run.backend={second}"])
    assert rc == 0
    (sa, _), (sb, hb) = _last_snapshot(ref), _last_snapshot(out)
    assert hb["Step"] == 4
    for k in ("Coordinates", "Velocities", "Density", "SmoothingLength"):
        scale = float(np.max(np.abs(sa[k])))
        assert np.max(np.abs(sa[k] - sb[k])) <= TOL * scale, k


def test_delta_plus_sph_steps_match_cpu_and_conserve():
    """The second scheme's generic passes as kernels (backends/cuda.py: run_pass) and its
    density kick (advance): three steps with sigma give the CPU's state and fields; momentum
    is conserved."""
    # at 8^3: at 6^3 the accelerations differ by 2.4e-12 of their largest (the kernel then
    # spans 0.8 of the box, and the pair terms cancel more)
    over = [*CULL, 'scheme.method="delta_plus_sph"', "fluid.eta=0.01", 'sfs.model="sigma"',
            "sfs.filter_width=1.0"]
    _steps_match_and_conserve(*_pair(*over), 3, ("rho", "drho", "acc", "force", "J",
                                                 "grad_rho", "du", "eta_sfs", "vsig", "kappa",
                                                 "closure"))


def _steps_match_and_conserve(cpu, gpu, steps, fields):
    """``steps`` steps of both at the CPU's dt: positions, velocities and ``fields`` within
    TOL of the largest, every one nonzero; the GPU's momentum conserved."""
    p0 = (gpu.state.m[:, None] * gpu.state.v).sum(axis=0)
    for _ in range(steps):
        cpu.step()
        gpu.step(cpu.last_dt)
    ia, ib = np.argsort(cpu.state.ids), np.argsort(gpu.state.ids)
    pairs = [(k, getattr(cpu.state, k)[ia], getattr(gpu.state, k)[ib]) for k in ("x", "v")]
    pairs += [(k, cpu.host(k)[0][ia], gpu.host(k)[0][ib]) for k in fields]
    for k, A, B in pairs:
        scale = float(np.max(np.abs(A)))
        assert scale > 0, k
        assert float(np.max(np.abs(A - B))) <= TOL * scale, (k, np.max(np.abs(A - B)) / scale)
    scale = float(np.sum(gpu.state.m * np.linalg.norm(gpu.state.v, axis=1)))
    p1 = (gpu.state.m[:, None] * gpu.state.v).sum(axis=0)
    assert np.max(np.abs(p1 - p0)) < 1e-13 * scale


def test_delta_plus_sph_rate_options_match_cpu():
    """scheme.shift_correction's rates (J du, du . grad rho), the renormalised pressure
    gradient and divergence and the stress viscous operator on the residual with its
    renormalised divergence (L_i written by the renormalisation kernel, read by the rates
    kernel) in the generic rates kernel: the first evaluation on a jittered lattice gives
    the CPU's rates."""
    cpu, gpu = _pair(*CULL, 'scheme.method="delta_plus_sph"', "scheme.shift_correction=true",
                     'scheme.pressure_gradient="renormalised"',
                     'scheme.divergence="renormalised"',
                     'scheme.viscous_operator="stress_residual"',
                     'scheme.stress_divergence="renormalised"')
    ia, ib = np.argsort(cpu.state.ids), np.argsort(gpu.state.ids)
    for k in ("drho", "acc", "force", "du"):
        A, B = cpu.host(k)[0][ia], gpu.host(k)[0][ib]
        scale = float(np.max(np.abs(A)))
        assert scale > 0, k
        assert float(np.max(np.abs(A - B))) <= TOL * scale, k


def test_delta_plus_sph_float32_kernels_against_float64():
    """The generic pass kernels' float32 variants (jit.source_variant of the factory
    closures): three steps agree with the float64 CPU run to float32 round-off (measured
    4e-7 of the velocity scale)."""
    over = ['scheme.method="delta_plus_sph"', "fluid.eta=0.01"]
    cpu = Simulation(load_config(None, BASE + over))
    gpu = Simulation(load_config(None, BASE + over + ["run.backend=cuda",
                                                      "run.precision=float32"]))
    for _ in range(3):
        cpu.step()
        gpu.step(cpu.last_dt)
    assert gpu.state.v.dtype == np.float32
    ia, ib = np.argsort(cpu.state.ids), np.argsort(gpu.state.ids)
    dv = np.max(np.abs(cpu.state.v[ia] - gpu.state.v[ib])) / np.max(np.abs(cpu.state.v))
    assert dv < 1e-5


@pytest.mark.parametrize("method,model,fields", [
    ("wcmfm", "high_pass_sigma", ("v_small", "eta_model", "eta_sfs")),
    ("wcmfm", "lagrangian_dynamic", ("lagrangian_lm", "germano_b", "eta_sfs")),
    ("delta_plus_sph", "noise_drag", ("sfs_rate",)),
    ("delta_plus_sph", "delta_les", ("eta_sfs", "drho")),
])
def test_sfs_models_with_passes_match_cpu(method, model, fields):
    """A model's own passes (sphles.sfs_models: gathers of up to 21 columns, antisymmetric
    forces, carried averages) as kernels: two steps give the CPU's state and the model's
    fields; momentum is conserved."""
    f = 0.25 if model == "delta_les" else 1.0
    cpu, gpu = _pair(f'scheme.method="{method}"', f'sfs.model="{model}"',
                     f"sfs.filter_width={f}")
    _steps_match_and_conserve(cpu, gpu, 2, ("acc",) + fields)


@pytest.mark.parametrize("method", ["wcmfm", "delta_plus_sph"])
def test_planar_run_matches_cpu(method):
    """A planar run (case.dimension = 2: the planar kernel id, one layer of cells in the
    device grid, the 2x2 MLS inverse) on a jittered 12^2 vortex: three steps give the CPU's
    state and fields; momentum is conserved and v_z stays zero."""
    over = ["case.name=taylor_green_2d", "case.dimension=2", "case.n=12", "scheme.n_ngb=0",
            f'scheme.method="{method}"']
    fields = (("rho", "acc", "J", "kappa", "vsig") if method == "wcmfm" else
              ("rho", "drho", "acc", "J", "du", "vsig"))
    cpu, gpu = _pair(*over)
    assert gpu.backend.dimension == 2
    _steps_match_and_conserve(cpu, gpu, 3, fields)
    assert np.all(gpu.state.v[:, 2] == 0.0)
