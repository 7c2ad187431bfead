"""`sphles analyze` and `sphles plot` on tiny run directories write every promised file."""
import struct

import h5py
import numpy as np
import pytest

from sphles.analysis_plots import SLICE_SIZE_PX, SPECTRUM_SIZE_PX, panel_size_px
from sphles.cli import main
from sphles.diagnostics.spectrum import read_spectrum_csv

COMMON = ["--set", "case.n=8", "--set", "run.t_end=0.05", "--set", "run.snapshot_times=[0.0]",
          "--set", "run.progress_interval=1000", "--no-plot"]


def png_size(path):
    """(width, height) from the PNG header; asserts the file is a non-empty PNG."""
    data = path.read_bytes()
    assert len(data) > 1000, f"{path} is (nearly) empty"
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    nosfs, sigma = base / "nosfs", base / "sigma"
    assert main(["run", "-o", str(nosfs)] + COMMON) == 0
    assert main(["run", "-o", str(sigma), "--set", 'sfs.model="sigma"',
                 "--set", "sfs.filter_width=1.0"] + COMMON) == 0
    for rd in (nosfs, sigma):
        assert main(["analyze", str(rd), "--pixels", "64"]) == 0
    return nosfs, sigma


def _snapshots(rd):
    out = []
    for p in sorted(rd.glob("snapshot_*.h5")):
        with h5py.File(p, "r") as h:
            out.append((p, float(h["Header"].attrs["Time"])))
    return out


def test_analyze_writes_every_file(runs):
    for rd in runs:
        snaps = _snapshots(rd)
        assert [t for _, t in snaps] == [0.0, pytest.approx(0.05)]
        a = rd / "analysis"
        for tag in ("t0.00", "t0.05"):
            k, E = read_spectrum_csv(a / f"spectrum_{tag}.csv")
            assert (a / f"spectrum_{tag}.csv").read_text().startswith("k,E\n")
            np.testing.assert_array_equal(k, np.arange(len(k)))
            assert np.all(E >= 0) and E[2] > 0.9 * E.sum()
            fields = ["R", "speed", "tracer_id", "tracer_z0"]
            if rd.name == "sigma":
                fields.append("eta_star")
            for f in fields:
                assert png_size(a / f"{f}_{tag}.png") == SLICE_SIZE_PX
        if rd.name == "nosfs":
            assert not list(a.glob("eta_star_*.png"))
        for p, _ in snaps:
            assert p.with_suffix(".xmf").stat().st_size > 0
        assert (rd / "snapshots.xmf").stat().st_size > 0


def test_analysis_h5_contents(runs):
    rd = runs[1]
    with h5py.File(rd / "analysis" / "analysis.h5", "r") as h:
        assert sorted(h) == ["snapshot_0000", "snapshot_0001"]
        for name, snap in zip(sorted(h), _snapshots(rd)):
            g = h[name]
            n = 8 ** 3
            assert g["ImplicitSFS"].shape == (n, 6)
            assert g["ImplicitSFSNorm"].shape == (n,)
            R = g["RIndex"][()]
            assert R.shape == (n,) and np.all((R >= 0) & (R <= 1)) and R.max() > 0
            with h5py.File(snap[0], "r") as s:
                np.testing.assert_array_equal(g["ParticleIDs"][()], s["PartType0/ParticleIDs"])
                m = s["PartType0/Masses"][()]
                v = s["PartType0/Velocities"][()]
            e_v = 0.5 * np.sum(m * np.sum(v * v, axis=1)) / (2 * np.pi) ** 3
            assert g.attrs["e_v"] == pytest.approx(e_v, rel=1e-12)
            assert np.sum(g["spectrum/E"][()]) == pytest.approx(e_v, rel=1e-12)
            assert g.attrs["k_kern"] == pytest.approx(np.pi / g.attrs["H_mean"])
            assert g["slices/R"].shape == (64, 64)
            assert g.attrs["eta"] == pytest.approx(1e-4)


def test_reanalyse_one_time_keeps_other_groups(runs):
    rd = runs[0]
    assert main(["analyze", str(rd), "--time", "0", "--no-slices", "--no-xdmf"]) == 0
    with h5py.File(rd / "analysis" / "analysis.h5", "r") as h:
        assert sorted(h) == ["snapshot_0000", "snapshot_0001"]
        assert "slices" not in h["snapshot_0000"] and "slices" in h["snapshot_0001"]
    assert main(["analyze", str(rd), "--pixels", "64"]) == 0      # restore for other tests


def test_plot_overlays_runs(runs, tmp_path):
    out = tmp_path / "figs"
    rc = main(["plot", str(runs[0]), str(runs[1]), "--labels", "WCMFM", "WCMFM + SIGMA",
               "-o", str(out / "energy.png"), "--slices", "R", "eta_star"])
    assert rc == 0
    assert png_size(out / "energy.png")[0] > 0
    assert png_size(out / "spectrum_t0.05.png") == SPECTRUM_SIZE_PX
    assert png_size(out / "R_compare_t0.05.png") == panel_size_px(2)
    assert png_size(out / "eta_star_compare_t0.05.png") == panel_size_px(1)
    rc = main(["plot", str(runs[0]), "-o", str(out / "e0.png"), "--time", "0", "0.05",
               "--slices"])
    assert rc == 0
    assert png_size(out / "spectrum_t0.00.png") == SPECTRUM_SIZE_PX
    assert not (out / "R_compare_t0.00.png").exists()


def test_analyze_errors(tmp_path, capsys):
    assert main(["analyze", str(tmp_path)]) == 2
    assert "no snapshot" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "missing")]) == 2
