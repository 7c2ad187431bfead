"""Every CUDA kernel through NVVM and ptxas for sm_90 (no GPU needed): registers within the
committed budget, no spills in either precision, and a float32 build whose pair kernels
compute in float32 (benchmarks/kernel_resources.py; docs/performance.md, "GPU kernels")."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Registers per thread (float64, float32) a kernel may use on sm_90.  Measured with
#: numba-cuda 0.30 / NVVM of CUDA 12.9; budgets are the measured counts rounded up to a
#: multiple of 8, none above the hand-written kernels before the one engine (cb4bd35:
#: forces 236 / 128 there).  A kernel that needs more is a decision to state in
#: docs/performance.md, not a surprise.  Pass kernels are '<scheme>.<pass>': their shape's
#: kernel (backends/cuda.py: pass_kernel) stamped out for the pass.
KERNEL_BUDGET = {
    "wcmfm.forces": (224, 120),
    "wcmfm.gradients": (136, 80),
    "wcmfm.density": (96, 64),
    "wcmfm.mitigation": (200, 96),
    "wcmfm.shifting": (72, 56),
    "wcmfm.eulerian_predict": (48, 32),
    "wcmfm.eulerian_correct": (48, 32),
    "summary": (128, 104),
    "count_pairs": (72, 56),
    "upkeep_partials": (48, 40),
    "eddy_viscosity[sigma_viscosity]": (40, 32),
    "eddy_viscosity[wale_viscosity]": (64, 32),
    "eddy_viscosity[vreman_viscosity]": (48, 32),
    "delta_plus_sph.renormalisation": (128, 80),
    "delta_plus_sph.rates": (136, 64),
    "delta_plus_sph.volumes": (32, 24),
    # the SFS models' own passes (sphles.sfs_models, issue 46)
    "high_pass_sigma.small_scales": (96, 64),
    "high_pass_sigma.small_scale_force": (96, 56),
    "noise_drag.noise_residual": (72, 56),
    "noise_drag.noise_drag": (152, 72),
    "lagrangian_dynamic.germano_set": (40, 32),
    "lagrangian_dynamic.test_filter_ab": (128, 72),
    "lagrangian_dynamic.test_filter_ba": (128, 72),
    "lagrangian_dynamic.lagrangian_coefficient": (48, 32),
    "delta_les.turbulent_density_diffusion": (80, 56),
}
#: Budget of every kernel not listed (grid build, gathers, kicks, particle passes).
DEFAULT_BUDGET = (40, 40)
#: Kernels that walk neighbours: their float32 build must compute in float32.
PAIR_KERNELS = ("wcmfm.density", "wcmfm.gradients", "wcmfm.forces", "count_pairs",
                "wcmfm.shifting", "wcmfm.mitigation", "delta_plus_sph.renormalisation",
                "delta_plus_sph.rates", "high_pass_sigma.small_scales",
                "high_pass_sigma.small_scale_force", "noise_drag.noise_residual",
                "noise_drag.noise_drag", "lagrangian_dynamic.test_filter_ab",
                "delta_les.turbulent_density_diffusion")
#: Largest share of float64 arithmetic in a float32 pair kernel.
MAX_F64_SHARE = 0.02


def _have_ptxas():
    try:
        import nvidia.cuda_nvcc  # noqa: F401
        return True
    except ImportError:
        import shutil
        return shutil.which("ptxas") is not None


@pytest.fixture(scope="module")
def resources(tmp_path_factory):
    pytest.importorskip("numba.cuda")
    if not _have_ptxas():
        pytest.skip("no ptxas (pip install -e '.[cuda]')")
    out = tmp_path_factory.mktemp("ptx") / "rows.json"
    # the kernels a run compiles: specialised on the default configuration's switches
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="0", SPHLES_SPECIALISE="1")
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "kernel_resources.py"),
                        "--json", str(out), "--all-models"], env=env, capture_output=True,
                       text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    print(r.stdout)
    return json.loads(out.read_text())


def test_every_kernel_compiles_in_both_precisions(resources):
    """The engine's kernels, every pass of both schemes, every built-in SFS model's
    eddy-viscosity pass and every pass of the models with passes of their own."""
    from sphles.backends.cuda import KERNELS
    from sphles.schemes import METHODS, get_scheme
    from sphles.sfs import get_model
    names = {(row["kernel"], row["precision"]) for row in resources}
    passes = [f"{sc.name}.{p.name}" for sc in map(get_scheme, METHODS) for p in sc.passes]
    assert "wcmfm.forces" in passes and "delta_plus_sph.rates" in passes
    for k in list(KERNELS) + passes + [f"eddy_viscosity[{m}_viscosity]"
                                       for m in ("sigma", "smagorinsky", "wale", "vreman")] + [
            f"{m}.{p.name}" for m in ("high_pass_sigma", "noise_drag", "lagrangian_dynamic",
                                      "delta_les") for p in get_model(m).passes]:
        assert (k, "float64") in names and (k, "float32") in names, k


def test_no_kernel_spills_and_each_fits_its_register_budget(resources):
    over = []
    for row in resources:
        budget = KERNEL_BUDGET.get(row["kernel"], DEFAULT_BUDGET)[row["precision"] == "float32"]
        if row["spill_stores"] or row["spill_loads"]:
            over.append(f"{row['kernel']} {row['precision']}: spills {row['spill_stores']} + "
                        f"{row['spill_loads']} B")
        if row["registers"] > budget:
            over.append(f"{row['kernel']} {row['precision']}: {row['registers']} registers, "
                        f"budget {budget}")
    assert not over, "; ".join(over)


def test_float32_pair_kernels_compute_in_float32(resources):
    for row in resources:
        if row["precision"] == "float32" and row["kernel"] in PAIR_KERNELS:
            total = row["f64_ops"] + row["f32_ops"]
            assert total > 0 and row["f64_ops"] <= MAX_F64_SHARE * total, row
