"""Input validation, output-directory safety, checkpoints and exact restart, atomic files,
failure handling, and starting from a snapshot (issue: robust runs)."""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from sphles.cli import main
from sphles.io.series import read_series
from sphles.io.snapshots import SnapshotError, read_snapshot, write_snapshot

SMALL = ["--set", "case.n=10", "--set", "run.progress_interval=100", "--no-plot"]


def _cli(args, capsys):
    rc = main(args)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


BAD_OVERRIDES = [
    "case.nn=4", "nosection.x=1", "case.n=3", "case.n=2.5", "case.n=\"ten\"",
    "fluid.c_s=0", "fluid.c_s=-1", "fluid.rho_ref=0", "fluid.eta=-1e-4",
    "scheme.n_ngb=10", "scheme.n_ngb=5000", "scheme.kernel=\"gauss\"", "scheme.courant=0",
    "scheme.courant=1.5", "scheme.slope_limiter_tolerance=3", "scheme.riemann=\"roe\"",
    "sfs.model=\"dynamic\"", "sfs.filter_width=-1", "run.t_end=0", "run.t_end=-2",
    "run.backend=\"fpga\"", "run.precision=\"float16\"",
    "run.snapshot_times=[-1.0]", "run.snapshot_times=5", "run.density_band=[2.0, 1.0]",
    "case.velocity_offset=[1.0]", "run.threads=-1", "case.name=\"vortex\"",
    "case.name=\"snapshot\"", "scheme.viscous_limiter=1", "run.series_interval=0",
    "case=1", "run.t_end=[1, 2]", "sfs.plugin=\"no_such_module_xyz\"",
    "run.dt_fixed=-0.01", "scheme.h_tolerance=-1", "scheme.star_pressure=\"exact\"",
]


@pytest.mark.parametrize("override", BAD_OVERRIDES)
def test_bad_input_is_a_clean_one_line_error(override, tmp_path, capsys):
    out = tmp_path / "out"
    rc, so, se = _cli(["run", "--set", override, "-o", str(out)] + SMALL[2:], capsys)
    assert rc == 2
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("sphles: error:"), se
    assert "Traceback" not in se
    key = override.split("=")[0]
    if "." in key:
        assert key.split(".")[-1] in lines[0] or key.split(".")[0] in lines[0]
    assert not out.exists()


def test_snapshot_times_beyond_t_end_are_dropped_with_a_warning(tmp_path, capsys):
    out = tmp_path / "out"
    rc, so, se = _cli(["run", "--set", "run.snapshot_times=[0.0, 0.02, 6.0, 14.0]", "--set",
                       "run.t_end=0.03", "-o", str(out)] + SMALL[2:], capsys)
    assert rc == 0
    warn = [ln for ln in se.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "6, 14" in warn[0] and "t_end = 0.03" in warn[0], se
    from sphles.config import load_config
    assert load_config(out / "config.toml").run.snapshot_times == [0.0, 0.02]
    # 0 and 0.02 requested, plus the final one
    assert len(list(out.glob("snapshot_*.h5"))) == 3


def test_malformed_files(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[case\nn = 3\n")
    rc, _, se = _cli(["run", str(bad), "-o", str(tmp_path / "o1")], capsys)
    assert rc == 2 and "malformed TOML" in se
    rc, _, se = _cli(["run", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "o2")],
                     capsys)
    assert rc == 2 and "cannot read" in se
    # initial-condition file with a missing dataset
    ic = tmp_path / "ic.h5"
    with h5py.File(ic, "w") as h:
        h.create_group("Header").attrs["BoxSize"] = 1.0
        h.create_group("PartType0")["Coordinates"] = np.zeros((5, 3))
    rc, _, se = _cli(["run", "--set", "case.name=snapshot", "--set", f"case.file=\"{ic}\"",
                      "-o", str(tmp_path / "o3")], capsys)
    assert rc == 2 and "Velocities" in se and len(se.strip().splitlines()) == 1
    # mismatched dataset lengths
    with h5py.File(ic, "w") as h:
        h.create_group("Header").attrs["BoxSize"] = 1.0
        g = h.create_group("PartType0")
        g["Coordinates"] = np.zeros((5, 3))
        g["Velocities"] = np.zeros((4, 3))
        g["Masses"] = np.ones(5)
    rc, _, se = _cli(["run", "--set", "case.name=snapshot", "--set", f"case.file=\"{ic}\"",
                      "-o", str(tmp_path / "o4")], capsys)
    assert rc == 2 and "rows" in se
    assert not any((tmp_path / f"o{k}").exists() for k in (1, 2, 3, 4))


def test_existing_output_directory_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "--set", "run.t_end=0.05", "-o", str(out)] + SMALL
    assert _cli(args, capsys)[0] == 0
    before = (out / "series.csv").read_bytes()
    rc, _, se = _cli(args, capsys)
    assert rc == 2 and "--force" in se and "--resume" in se
    assert (out / "series.csv").read_bytes() == before
    assert _cli(args + ["--force"], capsys)[0] == 0


def _start(args, cwd):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "sphles.cli"] + args, cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_sigterm_checkpoint_and_exact_resume(tmp_path):
    common = ["--set", "case.n=10", "--set", "run.t_end=2.5", "--set",
              "run.snapshot_times=[1.0]", "--set", "run.progress_interval=100", "--no-plot"]
    ref = tmp_path / "ref"
    p = _start(["run", "-o", str(ref)] + common, tmp_path)
    assert p.wait(timeout=300) == 0, p.stdout.read()
    run = tmp_path / "killed"
    p = _start(["run", "-o", str(run)] + common, tmp_path)
    series = run / "series.csv"
    deadline = time.time() + 200
    while time.time() < deadline:
        if series.exists() and len(series.read_text().splitlines()) > 15:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    rc = p.wait(timeout=120)
    log = p.stdout.read()
    assert rc == 128 + signal.SIGTERM, log
    assert "checkpoint written" in log
    rows_at_kill = len(series.read_text().splitlines())
    assert 15 < rows_at_kill < len((ref / "series.csv").read_text().splitlines())
    p = _start(["run", "--resume", str(run), "--no-plot"], tmp_path)
    assert p.wait(timeout=300) == 0, p.stdout.read()
    assert (run / "series.csv").read_bytes() == (ref / "series.csv").read_bytes()
    snaps = sorted(f.name for f in ref.glob("snapshot_*.h5"))
    assert snaps == ["snapshot_0000.h5", "snapshot_0001.h5"]        # t = 1 and the end
    assert sorted(f.name for f in run.glob("snapshot_*.h5")) == snaps
    for snap in snaps:
        a, b = read_snapshot(ref / snap), read_snapshot(run / snap)
        assert a["Time"] == b["Time"]
        for k in ("Coordinates", "Velocities", "Masses", "Density", "SmoothingLength",
                  "ParticleIDs"):
            assert np.array_equal(a[k], b[k]), (snap, k)


def test_atomic_snapshot_and_truncated_file(tmp_path, monkeypatch):
    from sphles import load_config, Simulation
    sim = Simulation(load_config(None, ["case.n=8", "scheme.n_ngb=64"]))
    good = write_snapshot(tmp_path / "good.h5", sim)
    data = good.read_bytes()
    # a crash while writing leaves nothing under the final name
    import sphles.io.snapshots as snaps

    def boom(*a, **k):
        raise RuntimeError("disk full")
    monkeypatch.setattr(snaps.np, "argsort", boom)
    with pytest.raises(RuntimeError):
        write_snapshot(tmp_path / "crash.h5", sim)
    monkeypatch.undo()
    assert not (tmp_path / "crash.h5").exists()
    assert not list(tmp_path.glob(".crash.h5.tmp*"))
    # truncated and foreign files give a clear error
    (tmp_path / "trunc.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(SnapshotError, match="trunc.h5"):
        read_snapshot(tmp_path / "trunc.h5")
    with h5py.File(tmp_path / "foreign.h5", "w") as h:
        h["something"] = np.zeros(3)
    with pytest.raises(SnapshotError, match="not a GADGET"):
        read_snapshot(tmp_path / "foreign.h5")


def test_non_finite_state_stops_with_a_named_particle(tmp_path, capsys):
    plugin = tmp_path / "nan_model_plugin.py"
    plugin.write_text(
        "import math\nfrom sphles.sfs import register_model\n"
        "@register_model('nan_after_t', constant=1.0, replace=True)\n"
        "def f(J, rho, delta, C):\n"
        "    # dw/dz is exactly 0 in the initial TGV and grows later: NaN mid-run\n"
        "    return math.nan if abs(J[8]) > 0.05 else 0.0\n")
    sys.path.insert(0, str(tmp_path))
    try:
        out = tmp_path / "fail"
        rc, so, se = _cli(["run", "--set", "sfs.plugin=\"nan_model_plugin\"", "--set",
                           "sfs.model=nan_after_t", "--set", "sfs.filter_width=1", "--set",
                           "run.t_end=2.0", "--set", "run.checkpoint_interval=0", "-o",
                           str(out)] + SMALL, capsys)
    finally:
        sys.path.remove(str(tmp_path))
    assert rc == 3
    assert "run failed" in so and "particle id" in so and "step" in so and "t = " in so
    assert "non-finite" in so
    s = read_series(out / "series.csv")
    assert len(s["t"]) >= 2 and np.all(np.isfinite(s["e_v"]))


def test_density_band_stop(tmp_path, capsys):
    out = tmp_path / "band"
    rc, so, _ = _cli(["run", "--set", "run.density_band=[0.999, 1.001]", "--set",
                      "run.t_end=1.0", "-o", str(out)] + SMALL, capsys)
    assert rc == 3 and "density" in so and "run.density_band" in so


def test_start_from_snapshot(tmp_path, capsys):
    out = tmp_path / "first"
    assert _cli(["run", "--set", "run.t_end=0.1", "-o", str(out)] + SMALL, capsys)[0] == 0
    snap = out / "snapshot_0000.h5"
    d = read_snapshot(snap)
    # every snapshot comes with its XDMF description, and the run with the time series
    assert (out / "snapshot_0000.xmf").exists() and (out / "snapshots.xmf").exists()
    assert "snapshot_0000.h5:/PartType0/Coordinates" in (out / "snapshot_0000.xmf").read_text()
    out2 = tmp_path / "second"
    rc, so, se = _cli(["run", "--set", "case.name=snapshot", "--set", f"case.file=\"{snap}\"",
                       "--set", "run.t_end=0.2", "-o", str(out2)] + SMALL, capsys)
    assert rc == 0, se
    s = read_series(out2 / "series.csv")
    assert s["t"][0] == pytest.approx(d["Time"]) and s["t"][-1] == pytest.approx(0.2)
    assert s["e_v"][0] == pytest.approx(
        0.5 * np.sum(d["Masses"] * np.sum(d["Velocities"] ** 2, 1)) / (2 * np.pi) ** 3,
        rel=1e-12)
    # a GIZMO-style file with only the required datasets and a scalar BoxSize
    gz = tmp_path / "gizmo.h5"
    with h5py.File(gz, "w") as h:
        h.create_group("Header").attrs["BoxSize"] = 2 * np.pi
        h["Header"].attrs["Time"] = 0.0
        g = h.create_group("PartType0")
        g["Coordinates"] = d["Coordinates"]
        g["Velocities"] = d["Velocities"].astype(np.float32)
        g["Masses"] = d["Masses"]
    rc, so, se = _cli(["run", "--set", "case.name=snapshot", "--set", f"case.file=\"{gz}\"",
                       "--set", "run.t_end=0.05", "-o", str(tmp_path / "third")] + SMALL,
                      capsys)
    assert rc == 0, se


@pytest.mark.parametrize("gamma", [1.0, 4.0])
def test_snapshot_pressure_is_the_runs_eos(tmp_path, gamma):
    """The Pressure dataset is p(rho) of the run's EOS (docs/method.md section 0): the
    linear form for gamma = 1 and the Tait form otherwise, checked against the closed form."""
    from sphles import load_config, Simulation
    sim = Simulation(load_config(None, ["case.n=8", "scheme.n_ngb=64",
                                        f"fluid.gamma={gamma}", "fluid.p_ref=6.25"]))
    sim.step()  # a density field that is not uniform
    d = read_snapshot(write_snapshot(tmp_path / "s.h5", sim))
    rho = d["Density"].astype(np.float64)
    assert np.ptp(rho) > 1e-6
    fl = sim.cfg.fluid
    B = fl.rho_ref * fl.c_s ** 2 / gamma
    expected = fl.p_ref + B * ((rho / fl.rho_ref) ** gamma - 1.0)
    np.testing.assert_allclose(d["Pressure"], expected, rtol=1e-12, atol=0)


def test_fixed_time_step(tmp_path, capsys):
    """run.dt_fixed: every step is the given dt (the last one shortened to land on t_end);
    a fixed step over the stable one is warned about once and counted."""
    rc, so, _ = _cli(["run", "--set", "run.t_end=1.0", "--set", "run.max_steps=1",
                      "-o", str(tmp_path / "cfl")] + SMALL, capsys)
    assert rc == 0
    t = read_series(tmp_path / "cfl" / "series.csv")["t"]
    stable = float(t[1] - t[0])
    fixed, t_end = 0.37 * stable, 2.2 * stable
    rc, so, _ = _cli(["run", "--set", f"run.t_end={t_end!r}", "--set",
                      f"run.dt_fixed={fixed!r}", "-o", str(tmp_path / "fixed")] + SMALL, capsys)
    assert rc == 0 and "warning" not in so and "exceeded" not in so
    steps = np.diff(read_series(tmp_path / "fixed" / "series.csv")["t"])
    assert len(steps) == 6           # five of 0.37 and the rest of 2.2 in one
    np.testing.assert_allclose(steps[:-1], fixed, rtol=1e-12)
    np.testing.assert_allclose(steps[-1], t_end - 5 * fixed, rtol=1e-9)
    rc, so, _ = _cli(["run", "--set", "run.t_end=1.0", "--set",
                      f"run.dt_fixed={1.3 * stable!r}", "--set", "run.max_steps=3",
                      "-o", str(tmp_path / "over")] + SMALL, capsys)
    assert rc == 0
    assert so.count("warning: run.dt_fixed") == 1, so
    assert "3 of 3 steps" in so and "exceeded the stable step" in so, so
