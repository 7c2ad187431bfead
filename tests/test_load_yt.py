"""sphles.io.load_yt: snapshots open in yt in SI units (skipped without yt)."""
import math

import numpy as np
import pytest

from sphles.cli import main
from sphles.io import load_yt
from sphles.io.snapshots import read_snapshot


def test_load_yt_gives_si_units(tmp_path):
    yt = pytest.importorskip("yt")
    out = tmp_path / "run"
    assert main(["run", "--set", "case.n=8", "--set", "run.t_end=0.02", "--set",
                 "run.progress_interval=100", "-o", str(out), "--no-plot"]) == 0
    snap = sorted(out.glob("snapshot_*.h5"))[-1]
    ds = load_yt(snap)
    assert not ds.cosmological_simulation
    np.testing.assert_allclose(ds.domain_width.to("m").value, 2 * math.pi, rtol=1e-12)
    ad = ds.all_data()
    # the paper's box: rho_ref = 1 kg/m^3 in (2 pi m)^3
    assert float(ad["PartType0", "Masses"].sum().to("kg")) == pytest.approx(
        (2 * math.pi) ** 3, rel=1e-12)
    s = read_snapshot(snap)
    assert float(ds.current_time.to("s")) == pytest.approx(0.02, rel=1e-12)
    v = ad["PartType0", "Velocities"].to("m/s").value
    ids = ad["PartType0", "ParticleIDs"].value.astype(np.int64)
    order = np.argsort(s["ParticleIDs"])
    np.testing.assert_allclose(v[np.argsort(ids)], s["Velocities"][order], rtol=1e-12)
    assert isinstance(yt.__version__, str)


def test_load_yt_missing_file(tmp_path):
    pytest.importorskip("yt")
    with pytest.raises(FileNotFoundError):
        load_yt(tmp_path / "nope.h5")
