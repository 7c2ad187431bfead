"""Runs across MPI ranks (``mpiexec -n R``) against the same run in one process.

Tolerances: one rank is the serial computation (bit for bit).  On 2 and 3 ranks the density
and gradient sums are in the serial order but the force pass accumulates pairs in another
order, so fields differ by round-off (observed ~1e-14 relative after 20 steps at 12^3); 1e-10
leaves room for 20 steps of growth of round-off while any real error (a missing ghost, a
stale halo field, a pair counted twice) shows at 1e-4 or more after one step.  Particle
masses never change in the Lagrangian frame, so they must be exactly equal.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
HELPER = HERE / "helpers" / "mpi_steps.py"
MPIEXEC = shutil.which("mpiexec", path=str(Path(sys.executable).parent)) or shutil.which(
    "mpiexec")

try:
    import mpi4py  # noqa: F401
    HAVE_MPI = MPIEXEC is not None
except ImportError:
    HAVE_MPI = False

pytestmark = pytest.mark.skipif(not HAVE_MPI, reason="mpi4py/mpiexec not installed "
                                "(pip install -e .[mpi])")

SMALL = ["case.n=12"]
ROUNDOFF = 1e-10


def _env(extra=None):
    env = dict(os.environ)
    env.pop("SPHLES_MPI", None)
    env["OMP_NUM_THREADS"] = "1"
    env.update(extra or {})
    return env


def mpirun(ranks, args, cwd=None, check=True, timeout=600, env=None):
    cmd = ([MPIEXEC, "-n", str(ranks)] if ranks else []) + [sys.executable] + args
    r = subprocess.run(cmd, cwd=cwd, env=_env(env), capture_output=True, text=True,
                       timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"{cmd} exited {r.returncode}\n{r.stdout}\n{r.stderr}")
    return r


def steps(tmp_path, ranks, n_steps, overrides, env=None):
    out = tmp_path / f"steps_{ranks}.npz"
    mpirun(ranks, [str(HELPER), str(out), str(n_steps)] + overrides, env=env)
    return dict(np.load(out))


def rel(a, b, periodic=None):
    d = np.abs(a - b)
    if periodic is not None:
        d = np.minimum(d, periodic - d)
    return float(d.max() / max(np.abs(a).max(), 1e-300))


@pytest.fixture(scope="module")
def tgv(tmp_path_factory):
    """20 steps of the 12^3 Taylor-Green case in one process and on 1, 2 and 3 ranks."""
    tmp = tmp_path_factory.mktemp("tgv")
    return {r: steps(tmp, r, 20, SMALL) for r in (0, 1, 2, 3)}


def test_one_rank_is_the_serial_run_bit_for_bit(tgv):
    s, one = tgv[0], tgv[1]
    for k in ("x", "v", "H", "rho", "acc"):
        assert np.array_equal(s[k], one[k]), k
    assert np.array_equal(s["series"], one["series"])


@pytest.mark.parametrize("ranks", [2, 3])
def test_ranks_match_the_serial_run(tgv, ranks):
    s, r = tgv[0], tgv[ranks]
    assert r["steps"] == s["steps"] == 20
    assert abs(float(r["t"]) - float(s["t"])) <= ROUNDOFF * float(s["t"])
    assert np.array_equal(s["ids"], r["ids"])           # every particle once
    assert np.array_equal(s["m"], r["m"])               # masses exact
    box = 2 * np.pi
    assert rel(s["x"], r["x"], periodic=box) < ROUNDOFF
    for k in ("v", "H", "rho", "acc"):
        assert rel(s[k], r[k]) < ROUNDOFF, (k, rel(s[k], r[k]))
    # the work really was shared: every rank owned particles and held ghosts
    assert len(np.unique(r["owner_last"])) == ranks
    assert np.all(r["ghosts"] > 0)
    # series sums agree to round-off; momentum stays at round-off of sum |m v|
    keys = list(s["series_keys"])
    S, R = dict(zip(keys, s["series"])), dict(zip(keys, r["series"]))
    for k in ("e_v", "e_int", "rho_min", "rho_max", "mass", "volume_ratio",
              "closure_median", "closure_max"):
        assert abs(S[k] - R[k]) <= ROUNDOFF * max(abs(S[k]), 1e-300), k
    scale = float(np.sum(r["m"] * np.linalg.norm(r["v"], axis=1)))
    for a in "xyz":
        assert abs(R[f"momentum_{a}"]) < 1e-13 * scale


def test_tait_eos_on_two_ranks_matches_the_serial_run(tmp_path):
    """fluid.gamma = 4 (sound speed per particle in the halo's face states): 2 ranks as one
    process, to round-off."""
    over = SMALL + ["fluid.gamma=4"]
    s, r = steps(tmp_path, 0, 5, over), steps(tmp_path, 2, 5, over)
    assert np.array_equal(s["ids"], r["ids"])
    for k in ("v", "rho", "acc"):
        assert rel(s[k], r[k]) < ROUNDOFF, (k, rel(s[k], r[k]))


def test_particles_cross_domains_and_the_periodic_box(tmp_path):
    """A uniform state translating diagonally: particles change rank and wrap around the
    box; the exact solution (uniform translation at the offset velocity, uniform density)
    holds on 3 ranks as in one process."""
    v0 = np.array([2.0, 1.5, -1.0])
    over = SMALL + ["case.name=uniform", "case.jitter=0.2",
                    f"case.velocity_offset=[{v0[0]}, {v0[1]}, {v0[2]}]"]
    s = steps(tmp_path, 0, 20, over)
    r = steps(tmp_path, 3, 20, over)
    moved = r["owner_first"] != r["owner_last"]
    assert moved.sum() > 50, moved.sum()                # migration happened
    box = 2 * np.pi
    shift = v0 * float(r["t"])
    unwrapped = (r["x"] - shift) % box + shift          # start + displacement, not wrapped
    wrapped = np.any((unwrapped >= box) | (unwrapped < 0), axis=1)
    assert wrapped.sum() > 50, wrapped.sum()            # and crossed the periodic box
    assert rel(s["x"], r["x"], periodic=box) < ROUNDOFF
    assert rel(s["v"], r["v"]) < ROUNDOFF
    # Galilean invariance of a jittered uniform state: velocities stay at the offset to
    # within the (small) jitter-driven flow, equally on 3 ranks and in one process
    assert np.abs(r["v"] - v0).max() == pytest.approx(np.abs(s["v"] - v0).max(), rel=1e-8)


def _cli(ranks, args, cwd, check=True):
    return mpirun(ranks, ["-m", "sphles.cli"] + args, cwd=cwd, check=check)


RUN = ["run", "--no-plot", "--set", "case.n=12", "--set", "run.threads=1",
       "--set", "run.progress_interval=1000", "--set", "run.snapshot_times=[0.3]"]


def _last_row(run_dir):
    return (Path(run_dir) / "series.csv").read_text().splitlines()[-1]


def test_snapshot_and_resume_with_another_rank_count(tmp_path):
    # uninterrupted: 2 ranks to t = 0.6
    _cli(2, RUN + ["--set", "run.t_end=0.6", "-o", "whole"], tmp_path)
    # 3 ranks to 0.3, then 2 ranks on to 0.6; and 2 then 2 (same count: bit for bit)
    _cli(3, RUN + ["--set", "run.t_end=0.3", "-o", "three_two"], tmp_path)
    shutil.copytree(tmp_path / "three_two", tmp_path / "two_two_src")
    _cli(2, RUN + ["--set", "run.t_end=0.3", "-o", "two_two"], tmp_path)
    _cli(2, ["run", "--no-plot", "--resume", "three_two", "--set", "run.t_end=0.6"],
         tmp_path)
    _cli(2, ["run", "--no-plot", "--resume", "two_two", "--set", "run.t_end=0.6"], tmp_path)
    # one process resumes a checkpoint written by 3 ranks
    _cli(0, ["run", "--no-plot", "--resume", "two_two_src", "--set", "run.t_end=0.6"],
         tmp_path)
    whole = _last_row(tmp_path / "whole")
    assert _last_row(tmp_path / "two_two") == whole       # same rank count: bit for bit
    for other in ("three_two", "two_two_src"):            # other counts: round-off
        a = np.array(whole.split(","), float)
        b = np.array(_last_row(tmp_path / other).split(","), float)
        assert a[1] == b[1]                               # same step count
        assert np.allclose(a, b, rtol=1e-9, atol=1e-13), other
    # the snapshot written by 2 ranks has the serial layout and id order
    with h5py.File(tmp_path / "whole" / "snapshot_0001.h5") as h:
        ids = h["PartType0/ParticleIDs"][()]
        assert np.array_equal(ids, np.arange(12 ** 3))
        assert h["Header"].attrs["NumPart_Total"][0] == 12 ** 3
        assert h["PartType0/VelocityGradient"].shape == (12 ** 3, 3, 3)
    with h5py.File(tmp_path / "whole" / "checkpoint.h5") as h:
        assert h.attrs["ranks"] == 2 and h["x"].shape == (12 ** 3, 3)


def test_a_failure_stops_every_rank_with_one_message(tmp_path):
    """The density band is left where a few particles (on some rank) pass it: every rank
    stops at the same step, exit code 3, one message naming the particle, the last
    checkpoint kept, as in one process."""
    args = RUN + ["--set", "run.t_end=1.0", "--set", "run.density_band=[0.9, 1.018]",
                  "--set", "run.checkpoint_interval=1e-9"]
    serial = _cli(0, args + ["-o", "serial"], tmp_path, check=False)
    par = _cli(3, args + ["-o", "par"], tmp_path, check=False)
    assert serial.returncode == 3 and par.returncode == 3, (par.stdout, par.stderr)
    msg = [ln for ln in par.stdout.splitlines() if "run failed" in ln]
    assert len(msg) == 1 and "outside run.density_band" in msg[0], par.stdout
    step = [ln for ln in serial.stdout.splitlines() if "run failed" in ln][0]
    assert step.split(":")[2] == msg[0].split(":")[2]      # "t = ..., step K" the same
    assert (tmp_path / "par" / "checkpoint.h5").exists()
    assert "last good checkpoint" in par.stdout


def test_cuda_backend_on_two_ranks_matches_one_process(tmp_path):
    """The CUDA backend (under numba's CUDA simulator, 6^3, 3 steps): 2 ranks with
    host-staged halos against one process, to round-off."""
    over = ["case.n=6", "scheme.n_ngb=64", "case.jitter=0.3", "case.seed=4",
            "run.backend=cuda"]
    env = {"NUMBA_ENABLE_CUDASIM": "1"}
    s = steps(tmp_path, 0, 3, over, env)
    r = steps(tmp_path, 2, 3, over, env)
    assert np.array_equal(s["ids"], r["ids"]) and np.array_equal(s["m"], r["m"])
    assert rel(s["x"], r["x"], periodic=2 * np.pi) < ROUNDOFF
    for k in ("v", "H", "rho", "acc"):
        assert rel(s[k], r[k]) < ROUNDOFF, (k, rel(s[k], r[k]))
    assert len(np.unique(r["owner_last"])) == 2 and np.all(r["ghosts"] > 0)


@pytest.mark.parametrize("option", [
    ["scheme.frame=eulerian"],
    ["sfs.model=sigma", "sfs.filter_width=1.0"],
    ["run.precision=float32"],
    # thin 3-D: without the GIZMO viscous limiter, whose switch on a pair's viscous work
    # (zero up to round-off along the thin z axis of a 2-D flow) turns round-off into 1e-7
    # of the z-force in one step; docs/parallel.md
    ["case.name=taylor_green_2d", "case.dimension=3", "case.n=16",
     "scheme.viscous_limiter=none"],
    # planar (case.dimension = 2): one layer of cells in the decomposition, both schemes
    ["case.name=taylor_green_2d", "case.n=20", "case.jitter=0.3"],
    ["case.name=taylor_green_2d", "case.n=20", "case.jitter=0.3",
     "scheme.method=delta_plus_sph"],
    # noise mitigation: the shifting and mitigation passes' halos, mass exchange
    ["scheme.shifting=closure", "scheme.density_diffusion=0.1"],
    ["scheme.shifting=delta_plus"],
    # the second scheme: its generic passes' halos, the evolved density migrating
    ["scheme.method=delta_plus_sph", "sfs.model=sigma", "sfs.filter_width=1.0"],
    ["scheme.method=delta_plus_sph", "scheme.shift_correction=true",
     "scheme.pressure_gradient=renormalised", "scheme.divergence=renormalised",
     "scheme.viscous_operator=stress_residual", "scheme.stress_divergence=renormalised"],
    # SFS models with passes of their own (sphles.sfs_models): their fields' halos, the
    # carried averages migrating, a model's own antisymmetric force across ranks
    ["sfs.model=lagrangian_dynamic", "sfs.filter_width=1.0"],
    ["sfs.model=noise_drag", "sfs.filter_width=1.0"],
    ["scheme.method=delta_plus_sph", "sfs.model=high_pass_sigma", "sfs.filter_width=1.0"],
    ["scheme.method=delta_plus_sph", "sfs.model=delta_les", "sfs.filter_width=0.25"],
], ids=["eulerian", "sigma", "float32", "2d_thin", "planar", "planar_delta_plus",
        "shifting_closure_dd", "shifting_delta_plus",
        "delta_plus_sph", "delta_plus_rate_options", "lagrangian_dynamic", "noise_drag",
        "delta_plus_high_pass_sigma", "delta_les"])
def test_options_work_on_two_ranks(tmp_path, option):
    """Options of the serial run give the serial result on 2 ranks (8 steps)."""
    s = steps(tmp_path, 0, 8, SMALL + option)
    r = steps(tmp_path, 2, 8, SMALL + option)
    tol = 1e-4 if "run.precision=float32" in option else ROUNDOFF
    assert np.array_equal(s["ids"], r["ids"])
    for k in ("v", "rho", "acc", "m"):
        assert rel(s[k], r[k]) < tol, (k, rel(s[k], r[k]))


def test_start_from_a_snapshot_on_two_ranks(tmp_path):
    """case.name = "snapshot": each rank reads its rows of the file; the run equals the
    one-process run from the same file."""
    _cli(0, RUN + ["--set", "run.t_end=0.3", "-o", "src"], tmp_path)
    snap = str(tmp_path / "src" / "snapshot_0001.h5")
    over = ["case.name=snapshot", f"case.file={snap}", "run.t_end=1.0"]
    s = steps(tmp_path, 0, 5, over)
    r = steps(tmp_path, 2, 5, over)
    assert np.array_equal(s["ids"], r["ids"]) and np.array_equal(s["m"], r["m"])
    for k in ("v", "rho", "acc"):
        assert rel(s[k], r[k]) < ROUNDOFF, (k, rel(s[k], r[k]))


@pytest.mark.parametrize("method", ["wcmfm", "delta_plus_sph"])
def test_relaxed_start_on_two_ranks_matches_the_serial_run(tmp_path, method):
    """case.relax_steps under MPI: the relaxation is a distributed run of the same ranks and
    each rank receives its rows of the relaxed particles; 2 steps after it the state is the
    one-process run's to round-off (was refused before: one process only)."""
    over = ["case.n=8", "scheme.n_ngb=64", "case.jitter=1.0", "case.relax_steps=10",
            "case.relax_damping=0.9", f"scheme.method={method}"]
    s = steps(tmp_path, 0, 2, over)
    r = steps(tmp_path, 2, 2, over)
    assert np.array_equal(s["ids"], r["ids"])
    assert rel(s["m"], r["m"]) < ROUNDOFF
    assert rel(s["x"], r["x"], periodic=2 * np.pi) < ROUNDOFF
    for k in ("v", "rho", "acc"):
        assert rel(s[k], r[k]) < ROUNDOFF, (k, rel(s[k], r[k]))
    assert len(np.unique(r["owner_first"])) == 2


def test_an_unexpected_error_on_one_rank_ends_every_rank(tmp_path):
    """Rank 0 cannot write a snapshot (its name is taken by a directory): it prints the
    traceback and aborts the job; no rank is left waiting in a collective."""
    out = tmp_path / "blocked"
    (out / "snapshot_0001.h5").mkdir(parents=True)
    r = mpirun(2, ["-m", "sphles.cli"] + RUN + ["--set", "run.t_end=0.6", "-o", str(out),
                                               "--force"], check=False, timeout=120)
    assert r.returncode != 0
    assert "IsADirectoryError" in r.stderr or "Is a directory" in r.stderr, r.stderr[-2000:]
