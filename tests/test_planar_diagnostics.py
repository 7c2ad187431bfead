"""Planar (2-D) diagnostics and snapshots: the 2-D spectrum (Parseval, one Fourier mode),
e_v and eps_visc per unit area, snapshots in GIZMO's 2-D layout (write, read, start from,
mismatch), XDMF, and analyze / plot / report on a tiny planar run directory."""
import math
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from sphles import Simulation, load_config
from sphles.cases.snapshot import state_from_snapshot
from sphles.cli import main
from sphles.diagnostics.energy import kinetic_energy, series_row
from sphles.diagnostics.spectrum import energy_spectrum, velocity_grid
from sphles.io.snapshots import SnapshotError, read_snapshot, write_snapshot
from sphles.kernels import kernel_id

L = 2.0 * math.pi
KID2 = kernel_id("wendland_c4", 2)
PLANAR_TGV = ["case.name=taylor_green_2d", "run.progress_interval=1e9"]


def lattice_2d(n, velocity):
    """A snapshot dict of an n x n lattice in the (2 pi)^2 box, unit depth, uniform
    masses rho_ref dx^2 and velocities velocity(X, Y) -> (u, v)."""
    dx = L / n
    g = (np.arange(n) + 0.5) * dx
    X, Y = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    u, w = velocity(X, Y)
    return {"Coordinates": np.stack([X, Y, np.zeros_like(X)], axis=1),
            "Velocities": np.stack([u, w, np.zeros_like(X)], axis=1),
            "Masses": np.full(n * n, dx * dx), "Density": np.ones(n * n),
            "SmoothingLength": np.full(n * n, 2.2 * dx),
            "BoxLengths": np.array([L, L, 1.0]), "Dimension": 2}


# ------------------------------------------------------------------------------ spectrum
def test_2d_spectrum_parseval_and_mapping_ratio():
    rng = np.random.default_rng(3)
    n = 32
    snap = lattice_2d(n, lambda X, Y: (rng.normal(size=X.size), rng.normal(size=X.size)))
    e_v = kinetic_energy(snap["Masses"], snap["Velocities"], L * L)
    sp = energy_spectrum(snap, dimension=2)
    assert sp["ng"] == n and sp["dimension"] == 2                # N_g = sqrt(N)
    assert np.sum(sp["E"]) * sp["dk"] == pytest.approx(e_v, rel=1e-12)
    assert sp["e_v"] == pytest.approx(e_v, rel=1e-14)
    # nearest-particle grid = the particles: Parseval alone gives e_grid = e_v
    assert sp["mapping_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert sp["e_grid"] == pytest.approx(e_v, rel=1e-12)
    # the kernel mapping: sum E_grid dk is the grid's own (1/2) <|u|^2> (Parseval)
    sk = energy_spectrum(snap, method="kernel", kid=KID2)
    u = velocity_grid(snap["Coordinates"], snap["Velocities"], snap["BoxLengths"], n,
                      "kernel", vol=snap["Masses"], H=snap["SmoothingLength"], kid=KID2)
    assert u.shape == (2, n, n)
    assert sk["e_grid"] == pytest.approx(0.5 * np.mean(np.sum(u ** 2, axis=0)), rel=1e-12)
    assert np.sum(sk["E"]) * sk["dk"] == pytest.approx(e_v, rel=1e-12)
    assert sk["mapping_ratio"] > 1.0         # smoothing white noise loses grid energy


@pytest.mark.parametrize("method", ["nearest", "kernel"])
def test_2d_taylor_green_mode_in_shell_one(method):
    """sin x cos y: its four modes (+-1, +-1) have |k| = sqrt(2), shell 1."""
    snap = lattice_2d(24, lambda X, Y: (np.sin(X) * np.cos(Y), -np.cos(X) * np.sin(Y)))
    sp = energy_spectrum(snap, method=method, kid=KID2)
    assert sp["dimension"] == 2 and sp["ng"] == 24
    assert sp["E"][1] * sp["dk"] == pytest.approx(sp["e_v"], rel=1e-12)
    assert sp["e_v"] == pytest.approx(0.25, rel=1e-12)
    others = np.delete(sp["E"], 1)
    assert np.all(others < 1e-14 * sp["E"][1])


def test_spectrum_dimension_is_explicit():
    snap = lattice_2d(8, lambda X, Y: (np.sin(X), np.zeros_like(X)))
    with pytest.raises(ValueError, match="3-D"):
        energy_spectrum(snap, kid=kernel_id("wendland_c4"))    # 2-D snapshot, 3-D kernel
    snap.pop("Dimension")
    # without a dimension, the 3-D path (no guessing from z): a 2-D spectrum only on demand
    assert energy_spectrum(snap, dimension=2)["ng"] == 8
    assert energy_spectrum(snap, kid=KID2)["dimension"] == 2


# ------------------------------------------------------------------------------ energy
def test_planar_series_energy_and_enstrophy():
    eta = 0.01
    sim = Simulation(load_config(None, PLANAR_TGV + ["case.n=32", f"fluid.eta={eta}"]))
    x, v, m = sim.state.x, sim.state.v, sim.state.m
    row = series_row(sim)
    assert np.prod(sim.box) == pytest.approx(L * L)          # the area (unit depth)
    assert row["e_v"] == pytest.approx(kinetic_energy(m, v, L * L), rel=1e-12)
    assert row["e_v"] == pytest.approx(0.25, rel=1e-3)        # rho V0^2 / 4
    # only omega_z: the gradient's z row and column vanish; eta <omega_z^2> = eta V0^2
    J = sim.host("J")[0].reshape(-1, 3, 3)
    assert np.all(J[:, 2, :] == 0.0) and np.all(J[:, :, 2] == 0.0)
    assert row["eps_visc"] == pytest.approx(eta, rel=0.1)
    assert np.all(x[:, 2] == 0.0)


# ------------------------------------------------------------------------------ snapshots
@pytest.fixture(scope="module")
def planar_snapshot(tmp_path_factory):
    sim = Simulation(load_config(None, PLANAR_TGV + ["case.n=16"]))
    sim.step()
    sim.step()
    path = write_snapshot(tmp_path_factory.mktemp("snap") / "snapshot_0000.h5", sim)
    return sim, path


def _by_id(ids, a):
    return np.asarray(a)[np.argsort(ids)]


def test_planar_snapshot_layout_and_round_trip(planar_snapshot):
    sim, path = planar_snapshot
    n = sim.n
    with h5py.File(path, "r") as h:
        assert int(h["Header"].attrs["Dimension"]) == 2
        np.testing.assert_array_equal(h["Header"].attrs["BoxLengths"], [L, L, 1.0])
        g = h["PartType0"]
        for name in ("Coordinates", "Velocities", "Acceleration"):
            assert g[name].shape == (n, 2)
        assert g["VelocityGradient"].shape == (n, 2, 2)
    d = read_snapshot(path, dimension=2)
    assert d["Dimension"] == 2 and d["Coordinates"].shape == (n, 3)
    assert d["VelocityGradient"].shape == (n, 3, 3)
    st = sim.state
    for name, a in (("Coordinates", st.x), ("Velocities", st.v), ("Masses", st.m),
                    ("SmoothingLength", st.H)):
        np.testing.assert_array_equal(_by_id(d["ParticleIDs"], d[name]), _by_id(st.ids, a))
    J = sim.host("J")[0].reshape(-1, 3, 3)
    np.testing.assert_array_equal(_by_id(d["ParticleIDs"], d["VelocityGradient"]),
                                  _by_id(st.ids, J))


def test_snapshot_start_equals_the_run(planar_snapshot, tmp_path):
    from sphles.runner import make_simulation
    sim, path = planar_snapshot
    cfg = load_config(None, ["case.name=snapshot", f"case.file='{path}'", "case.dimension=2",
                             "run.t_end=1.0", "run.progress_interval=1e9"])
    new = make_simulation(cfg)
    assert new.backend.dimension == 2 and new.t == pytest.approx(sim.t, rel=1e-15)
    np.testing.assert_array_equal(new.box, sim.box)
    a, b = new.state, sim.state
    for f in ("x", "v", "m", "H"):
        np.testing.assert_array_equal(_by_id(a.ids, getattr(a, f)), _by_id(b.ids, getattr(b, f)))
    st, t = state_from_snapshot(path, dimension=2)
    assert t == sim.t and np.all(st.x[:, 2] == 0.0) and st.box.tolist() == [L, L, 1.0]


def test_dimension_mismatch_is_refused(planar_snapshot, tmp_path):
    _, path = planar_snapshot
    with pytest.raises(SnapshotError, match="2-D snapshot.*3-D run.*case.dimension = 2"):
        read_snapshot(path, dimension=3)
    with pytest.raises(SnapshotError, match="case.dimension = 2"):
        state_from_snapshot(path, dimension=3)
    # a 3-D file (three columns, no Dimension, as GIZMO writes) for a planar run
    p3 = tmp_path / "three.h5"
    with h5py.File(p3, "w") as h:
        h.create_group("Header").attrs["BoxSize"] = L
        g = h.create_group("PartType0")
        g["Coordinates"] = np.full((4, 3), 1.0)
        g["Velocities"] = np.zeros((4, 3))
        g["Masses"] = np.ones(4)
    assert read_snapshot(p3)["Dimension"] == 3
    with pytest.raises(SnapshotError, match="3-D snapshot.*2-D run"):
        state_from_snapshot(p3, dimension=2)


def test_gizmo_2d_file_reads_padded(tmp_path):
    """GIZMO's BOX_SPATIAL_DIMENSION=2 layout: two columns, BoxSize only, no Dimension."""
    p = tmp_path / "gizmo2d.h5"
    with h5py.File(p, "w") as h:
        h.create_group("Header").attrs["BoxSize"] = L
        g = h.create_group("PartType0")
        g["Coordinates"] = np.array([[1.0, 2.0], [3.0, 4.0]])
        g["Velocities"] = np.array([[0.5, -0.5], [0.1, 0.2]])
        g["Acceleration"] = np.zeros((2, 2))
        g["Masses"] = np.ones(2)
    d = read_snapshot(p)
    assert d["Dimension"] == 2
    np.testing.assert_array_equal(d["BoxLengths"], [L, L, 1.0])
    np.testing.assert_array_equal(d["Coordinates"], [[1.0, 2.0, 0.0], [3.0, 4.0, 0.0]])
    assert d["Acceleration"].shape == (2, 3)
    st, _ = state_from_snapshot(p, dimension=2)
    np.testing.assert_array_equal(st.v, [[0.5, -0.5, 0.0], [0.1, 0.2, 0.0]])


def test_planar_xdmf(planar_snapshot):
    from sphles.io.xdmf import write_snapshot_xdmf
    sim, path = planar_snapshot
    root = ET.parse(write_snapshot_xdmf(path)).getroot()
    geo = next(root.iter("Geometry"))
    assert geo.get("GeometryType") == "XY"
    assert geo.find("DataItem").get("Dimensions") == f"{sim.n} 2"
    kinds = {a.get("Name"): (a.get("AttributeType"), a.find("DataItem").get("Dimensions"))
             for a in root.iter("Attribute")}
    assert kinds["Velocities"] == ("Vector", f"{sim.n} 2")
    assert kinds["VelocityGradient"] == ("Matrix", f"{sim.n} 2 2")


# ------------------------------------------------------------------------------ CLI
@pytest.fixture(scope="module")
def planar_run(tmp_path_factory):
    study = tmp_path_factory.mktemp("study")
    rd = study / "tg2d"
    assert main(["run", "-o", str(rd), "--no-plot", "--set", 'case.name="taylor_green_2d"',
                 "--set", "case.n=16", "--set", "run.t_end=0.04", "--set", "fluid.eta=0.01",
                 "--set", "run.snapshot_times=[0.0]", "--set",
                 "run.progress_interval=1000"]) == 0
    assert main(["analyze", str(rd), "--pixels", "32"]) == 0
    return study, rd


def test_analyze_planar_run(planar_run):
    from sphles.diagnostics.spectrum import read_spectrum_csv
    _, rd = planar_run
    a = rd / "analysis"
    k, E = read_spectrum_csv(a / "spectrum_t0.00.csv")
    assert E[1] > 0.999 * E.sum()                          # the TGV's shell |k| = sqrt(2)
    with h5py.File(a / "analysis.h5", "r") as h:
        g = h["snapshot_0000"]
        assert int(g.attrs["dimension"]) == 2 and int(g.attrs["grid_size"]) == 16
        assert g.attrs["mapping_ratio"] == pytest.approx(1.0, abs=1e-12)
        assert np.sum(g["spectrum/E"][()]) == pytest.approx(g.attrs["e_v"], rel=1e-12)
        assert g.attrs["slice_axes"] == "xy" and g.attrs["slice_position"] == 0.0
        tau = g["ImplicitSFS"][()]
        assert np.all(tau[:, [2, 4, 5]] == 0.0) and np.any(tau[:, 0] != 0.0)
    for f in ("R", "speed", "tracer_y0"):
        assert (a / f"{f}_t0.00.png").stat().st_size > 1000
    xmf = ET.parse(rd / "snapshots.xmf").getroot()
    assert {g.get("GeometryType") for g in xmf.iter("Geometry")} == {"XY"}


def test_plot_and_report_planar_run(planar_run, capsys):
    study, rd = planar_run
    assert main(["plot", str(rd)]) == 0
    out = capsys.readouterr().out
    assert "no DNS reference" in out and (rd / "energy.png").stat().st_size > 1000
    assert list(rd.glob("spectrum_t*.png"))
    assert main(["report", str(study)]) == 0
    page = (study / "report" / "index.html").read_text()
    assert "Planar (2-D) runs: tg2d" in page and "16²" in page
