"""Spectrum, particle-to-point mapping, implicit SFS and R-index, XDMF (issue 4)."""
import math
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from sphles.diagnostics.analyze import time_tags
from sphles.diagnostics.implicit_sfs import (full_tensor, implicit_sfs, implicit_sfs_pair,
                                             tau_norm_and_r)
from sphles.diagnostics.mapping import kernel_interpolate, nearest_particle
from sphles.diagnostics.slices import initial_positions, slice_map
from sphles.diagnostics.spectrum import energy_spectrum, kernel_wavenumber, shell_spectrum
from sphles.kernels import kernel_id

L = 2.0 * math.pi
WC4 = kernel_id("wendland_c4")


def lattice(n, box=L):
    dx = box / n
    ax = (np.arange(n) + 0.5) * dx
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def tgv(x):
    X, Y, Z = x[:, 0], x[:, 1], x[:, 2]
    return np.stack([np.sin(X) * np.cos(Y) * np.cos(Z), -np.cos(X) * np.sin(Y) * np.cos(Z),
                     np.zeros_like(X)], axis=1)


def snap_dict(x, v, m, rho=None, H=None, box=L):
    n = len(x)
    return {"Coordinates": x, "Velocities": v, "Masses": m,
            "Density": np.ones(n) if rho is None else rho,
            "SmoothingLength": np.full(n, 0.6) if H is None else H,
            "BoxLengths": np.array([box, box, box])}


def wendland_c4(r, H):
    """Independent transcription of docs/method.md section 1 for the hand computations."""
    q = r / H
    if q >= 1.0:
        return 0.0
    return 495.0 / (32.0 * math.pi * H ** 3) * (1 - q) ** 6 * (1 + 6 * q + 35.0 / 3.0 * q * q)


# ------------------------------------------------------------------------------ spectrum
@pytest.mark.parametrize("n", [12, 11])
def test_tgv_lattice_energy_in_sqrt3_shell(n):
    """Exact TGV velocity on a lattice (shuffled particle order, non-uniform masses): all
    energy in the shell of |k| = sqrt(3) (shell 2, [1.5, 2.5)), shell sum = e_v, shell
    [0.5, 1.5) empty."""
    rng = np.random.default_rng(3)
    x = lattice(n)
    perm = rng.permutation(len(x))
    x = x[perm]
    v = tgv(x)
    dx3 = (L / n) ** 3
    rho = 1.0 + 0.01 * np.cos(2 * x[:, 0])          # masses vary, like the TGV start
    m = rho * dx3
    sp = energy_spectrum(snap_dict(x, v, m, rho))
    e_v = 0.5 * np.sum(m * np.sum(v * v, axis=1)) / L ** 3
    assert sp["ng"] == n
    assert sp["dk"] == pytest.approx(1.0)
    assert np.sum(sp["E"]) * sp["dk"] == pytest.approx(e_v, rel=1e-13, abs=0)
    assert sp["e_v"] == pytest.approx(e_v, rel=1e-14)
    assert int(np.floor(math.sqrt(3) + 0.5)) == 2
    assert sp["E"][2] == pytest.approx(e_v, rel=1e-12)
    assert sp["E"][1] <= 1e-14 * e_v                 # the shell [0.5, 1.5) is empty
    others = np.delete(sp["E"], 2)
    assert np.all(others <= 1e-14 * e_v)
    # the grid energy itself is (1/2)<|v|^2> = 1/8 for the TGV
    assert sp["e_grid"] == pytest.approx(0.125, rel=1e-12)


def test_uniform_masses_mapping_ratio_is_one():
    n = 10
    x = lattice(n)
    m = np.full(len(x), (L / n) ** 3)
    sp = energy_spectrum(snap_dict(x, tgv(x), m))
    assert sp["mapping_ratio"] == pytest.approx(1.0, rel=1e-13)


@pytest.mark.parametrize("ng,box", [(12, L), (11, L), (8, 3.0)])
def test_parseval_random_field(ng, box):
    rng = np.random.default_rng(ng)
    u = rng.normal(size=(3, ng, ng, ng)) + 0.3
    k, Eg, dk = shell_spectrum(u, np.array([box, box, box]))
    assert dk == pytest.approx(2 * math.pi / box)
    assert np.sum(Eg) * dk == pytest.approx(0.5 * np.mean(np.sum(u * u, axis=0)), rel=1e-12)
    # mean flow in shell 0: E_0 dk = |<u>|^2 / 2
    assert Eg[0] * dk == pytest.approx(0.5 * np.sum(u.mean(axis=(1, 2, 3)) ** 2), rel=1e-12)


def test_shells_match_brute_force_full_fft():
    """The rfft weights give the same shell energies as the full complex FFT."""
    ng = 6
    rng = np.random.default_rng(0)
    u = rng.normal(size=(2, ng, ng, ng))
    k, Eg, dk = shell_spectrum(u, np.array([L, L, L]))
    m = np.fft.fftfreq(ng, 1.0 / ng)
    kk = np.sqrt(m[:, None, None] ** 2 + m[None, :, None] ** 2 + m[None, None, :] ** 2)
    ref = np.zeros_like(Eg)
    for c in range(2):
        p = np.abs(np.fft.fftn(u[c]) / ng ** 3) ** 2
        for s, val in zip(np.floor(kk + 0.5).astype(int).ravel(), p.ravel()):
            ref[s] += 0.5 * val
    np.testing.assert_allclose(Eg, ref, rtol=1e-12, atol=1e-16)


def test_single_mode_lands_in_its_shell():
    ng = 16
    ax = (np.arange(ng) + 0.5) * L / ng
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    u = np.stack([np.cos(3 * X + 4 * Z), np.zeros_like(X), np.zeros_like(X)])
    k, Eg, dk = shell_spectrum(u, np.array([L, L, L]))
    assert np.argmax(Eg) == 5 and Eg[5] == pytest.approx(0.25, rel=1e-12)


def test_kernel_interpolated_spectrum():
    n = 12
    x = lattice(n)
    m = np.full(len(x), (L / n) ** 3)
    H = np.full(len(x), 3.126 * L / n)
    sp = energy_spectrum(snap_dict(x, tgv(x), m, H=H), method="kernel", kid=WC4)
    assert np.sum(sp["E"]) * sp["dk"] == pytest.approx(sp["e_v"], rel=1e-13)
    assert sp["E"][1] <= 1e-12 * sp["e_v"]
    assert sp["E"][2] > 0.99 * sp["e_v"]
    assert sp["mapping_ratio"] > 1.0          # the kernel smooths: the grid loses energy


def test_kernel_wavenumber():
    assert kernel_wavenumber(np.array([0.5, 0.5])) == pytest.approx(2 * math.pi)


# ------------------------------------------------------------------------------ mapping
def _brute_nearest(x, box, q):
    d = q[:, None, :] - x[None, :, :]
    d -= box * np.round(d / box)
    d2 = np.sum(d * d, axis=2)
    return np.argmin(d2, axis=1)               # first minimum: the smaller index on ties


@pytest.mark.parametrize("npart", [1, 7, 300])
def test_nearest_particle_matches_brute_force(npart):
    rng = np.random.default_rng(npart)
    box = np.array([2.0, 3.0, 1.5])
    x = rng.random((npart, 3)) * box
    q = rng.random((500, 3)) * box * 1.2 - 0.1 * box      # some outside the box
    np.testing.assert_array_equal(nearest_particle(x, box, q), _brute_nearest(x, box, q))


def test_nearest_particle_ties_take_smaller_index():
    box = np.array([4.0, 4.0, 4.0])
    x = np.array([[3.0, 2.0, 2.0], [1.0, 2.0, 2.0]])
    assert nearest_particle(x, box, np.array([[2.0, 2.0, 2.0]]))[0] == 0
    assert nearest_particle(x[::-1], box, np.array([[2.0, 2.0, 2.0]]))[0] == 0


def test_kernel_interpolation_of_a_constant_is_exact():
    rng = np.random.default_rng(1)
    n = 8
    x = np.mod(lattice(n) + 0.2 * rng.normal(size=(n ** 3, 3)) * L / n, L)
    vol = np.full(len(x), (L / n) ** 3)
    H = np.full(len(x), 3.0 * L / n)
    f = np.full((len(x), 2), [1.5, -2.0])
    out = kernel_interpolate(x, np.array([L, L, L]), rng.random((50, 3)) * L, f, vol, H, WC4)
    np.testing.assert_allclose(out, np.broadcast_to([1.5, -2.0], out.shape), rtol=1e-13)


def test_slice_map_and_initial_positions():
    n = 8
    x = lattice(n)
    idx, extent = slice_map(x, np.array([L, L, L]), axis="x", position=(3 + 0.5) * L / n,
                            npix=n)
    assert idx.shape == (n, n) and extent == (0.0, L, 0.0, L)
    # pixel (row r, col c) sits at y = (c+1/2) dx, z = (r+1/2) dx on the layer i = 3
    i, j, k = np.unravel_index(idx, (n, n, n))
    assert np.all(i == 3)
    np.testing.assert_array_equal(j, np.broadcast_to(np.arange(n)[None, :], (n, n)))
    np.testing.assert_array_equal(k, np.broadcast_to(np.arange(n)[:, None], (n, n)))
    ids0 = np.arange(len(x))[::-1].copy()
    x0 = initial_positions(np.array([0, 5, 999]), x, ids0)
    np.testing.assert_array_equal(x0[0], x[-1])
    np.testing.assert_array_equal(x0[1], x[len(x) - 6])
    assert np.all(np.isnan(x0[2]))


# ------------------------------------------------------------------------------ implicit SFS
def test_tau_imp_zero_for_uniform_motion():
    rng = np.random.default_rng(2)
    n = 6
    x = np.mod(lattice(n) + 0.3 * rng.normal(size=(n ** 3, 3)), L)
    v = np.broadcast_to([0.3, -1.2, 2.0], x.shape).copy()
    m = rng.random(len(x)) + 0.5
    H = np.full(len(x), 2.5)
    tau = implicit_sfs(x, v, m, H, np.array([L, L, L]), WC4)
    assert np.all(tau == 0.0)
    tn, R = tau_norm_and_r(tau, np.ones(len(x)), v)
    assert np.all(tn == 0.0) and np.all(R == 0.0)


def test_minus_tau_imp_positive_semidefinite_and_r_in_unit_interval():
    rng = np.random.default_rng(4)
    n = 6
    x = np.mod(lattice(n) + 0.3 * rng.normal(size=(n ** 3, 3)), L)
    v = rng.normal(size=x.shape)
    m = rng.random(len(x)) + 0.5
    H = 2.0 + rng.random(len(x))
    tau = implicit_sfs(x, v, m, H, np.array([L, L, L]), WC4)
    T = full_tensor(tau)
    np.testing.assert_array_equal(T, np.transpose(T, (0, 2, 1)))
    ev = np.linalg.eigvalsh(-T)
    scale = np.abs(ev).max()
    assert scale > 0
    assert ev.min() >= -1e-12 * scale
    # Galilean invariance: a uniform boost leaves tau unchanged (to round-off)
    tau2 = implicit_sfs(x, v + np.array([5.0, -3.0, 1.0]), m, H, np.array([L, L, L]), WC4)
    np.testing.assert_allclose(tau2, tau, rtol=1e-9, atol=1e-12 * scale)
    rho = 0.5 + rng.random(len(x))
    tn, R = tau_norm_and_r(tau, rho, v)
    assert np.all((R >= 0.0) & (R <= 1.0))
    np.testing.assert_allclose(tn, np.linalg.norm(T, axis=(1, 2)), rtol=1e-13)
    np.testing.assert_allclose(R / (1 - R), tn / (rho * np.sum(v * v, axis=1)), rtol=1e-10)


def test_tau_imp_hand_computation_three_particles():
    """Three particles (one pair across the periodic boundary), unequal H and masses:
    tau_i = -sum_j (v_j - v_i)(v_j - v_i)^T W(r_ij, H_i) m_j by hand."""
    box = np.array([10.0, 10.0, 10.0])
    x = np.array([[0.2, 5.0, 5.0],       # 0
                  [9.7, 5.0, 5.0],       # 1: 0.5 from 0 across x = 0
                  [0.2, 5.3, 5.4]])      # 2: 0.5 from 0, 0.7071 from 1
    v = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.5, -1.0, 3.0]])
    m = np.array([1.0, 2.0, 0.5])
    H = np.array([1.0, 0.55, 0.9])
    tau = full_tensor(implicit_sfs(x, v, m, H, box, WC4))
    r01 = 0.5
    r02 = 0.5
    r12 = math.sqrt(0.5 ** 2 + 0.3 ** 2 + 0.4 ** 2)      # 0.7071 > H_1: 1 does not see 2
    assert r12 > H[1] and r12 < H[2]

    def term(i, j, r):
        d = v[j] - v[i]
        return -np.outer(d, d) * wendland_c4(r, H[i]) * m[j]

    ref0 = term(0, 1, r01) + term(0, 2, r02)
    ref1 = term(1, 0, r01)
    ref2 = term(2, 0, r02) + term(2, 1, r12)
    for got, ref in zip(tau, (ref0, ref1, ref2)):
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)
    # the pair function is the same formula
    d = v[1] - v[0]
    p = implicit_sfs_pair(d[0], d[1], d[2], 0.7, 2.0)
    np.testing.assert_allclose(p, -0.7 * 2.0 * np.outer(d, d)[np.triu_indices(3)])
    # R by hand for particle 0
    tn, R = tau_norm_and_r(full_to_six(ref0)[None], np.array([1.3]), v[:1])
    fro = np.linalg.norm(ref0)
    assert R[0] == pytest.approx(fro / (fro + 1.3 * np.dot(v[0], v[0])), rel=1e-14)


def full_to_six(T):
    return np.array([T[0, 0], T[0, 1], T[0, 2], T[1, 1], T[1, 2], T[2, 2]])


def test_tau_imp_two_particles_symmetric_pair():
    box = np.array([5.0, 5.0, 5.0])
    x = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.4]])
    v = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    H = np.array([1.0, 1.0])
    tau = full_tensor(implicit_sfs(x, v, np.ones(2), H, box, WC4))
    w = wendland_c4(0.4, 1.0)
    expect = np.zeros((3, 3))
    expect[1, 1] = -w
    np.testing.assert_allclose(tau[0], expect, rtol=1e-14)
    np.testing.assert_allclose(tau[1], expect, rtol=1e-14)
    tn, R = tau_norm_and_r(full_to_six_rows(tau), np.ones(2), v)
    assert R[0] == 1.0                     # at rest but sheared: all implicit stress
    assert R[1] == pytest.approx(w / (w + 1.0))


def full_to_six_rows(T):
    return np.stack([full_to_six(t) for t in T])


def test_time_tags_distinguish_times():
    assert time_tags([0.0, 6.0, 14.0]) == ["t0.00", "t6.00", "t14.00"]
    tags = time_tags([0.001, 0.004, 0.004])
    assert tags[0] != tags[1] and tags[1] == tags[2]


# ------------------------------------------------------------------------------ XDMF
def test_xdmf_references_existing_datasets(tmp_path):
    from sphles.io.xdmf import write_series_xdmf, write_snapshot_xdmf
    n = 20
    snaps = []
    for s in range(2):
        p = tmp_path / f"snapshot_{s:04d}.h5"
        with h5py.File(p, "w") as h:
            h.create_group("Header").attrs["Time"] = float(s)
            g = h.create_group("PartType0")
            g["Coordinates"] = np.zeros((n, 3))
            g["Velocities"] = np.zeros((n, 3), dtype=np.float32)
            g["Density"] = np.ones(n)
            g["ParticleIDs"] = np.arange(n, dtype=np.uint64)
            g["VelocityGradient"] = np.zeros((n, 3, 3))
        snaps.append(p)
    (tmp_path / "analysis").mkdir()
    with h5py.File(tmp_path / "analysis" / "analysis.h5", "w") as h:
        h["snapshot_0001/RIndex"] = np.zeros(n)
        h["snapshot_0001/ParticleIDs"] = np.arange(n)
        h["snapshot_0001/spectrum/k"] = np.zeros(3)
    a = tmp_path / "analysis" / "analysis.h5"
    for p in snaps:
        write_snapshot_xdmf(p, a)
    series = write_series_xdmf(tmp_path, snaps, a)
    for xmf in [p.with_suffix(".xmf") for p in snaps] + [series]:
        root = ET.parse(xmf).getroot()
        grids = [g for g in root.iter("Grid") if g.get("GridType") == "Uniform"]
        assert grids
        for g in grids:
            names = {at.get("Name") for at in g.iter("Attribute")}
            assert {"Velocities", "Density", "ParticleIDs", "VelocityGradient"} <= names
            assert ("RIndex" in names) == (g.get("Name") == "snapshot_0001")
            assert g.find("Topology").get("NumberOfElements") == str(n)
        for item in root.iter("DataItem"):
            fname, dset = item.text.strip().split(":")
            with h5py.File(xmf.parent / fname, "r") as h:
                shape = h[dset].shape
            assert item.get("Dimensions") == " ".join(map(str, shape))
    times = [float(t.get("Value")) for t in ET.parse(series).getroot().iter("Time")]
    assert times == [0.0, 1.0]


def test_bands_split_a_spectrum_at_fixed_multiples_of_k_kern():
    from sphles.diagnostics.bands import band_energies, withdrawn
    k = np.arange(1, 21, dtype=float)
    E = 1.0 / k ** 2
    b = band_energies(k, E, k_kern=8.0)              # resolved k <= 4, deficit 4 < k <= 8
    assert b["resolved"] == pytest.approx(sum(1 / q ** 2 for q in range(1, 5)))
    assert b["deficit"] == pytest.approx(sum(1 / q ** 2 for q in range(5, 9)))
    assert b["noise"] == pytest.approx(sum(1 / q ** 2 for q in range(9, 21)))
    assert sum(b.values()) == pytest.approx(E.sum())
    # the model's withdrawal per band; an empty band has no share
    a = {"resolved": 0.0, "deficit": 2.0, "noise": 1.0}
    d = withdrawn(a, {"resolved": 0.0, "deficit": 0.5, "noise": 0.25})
    assert d["deficit"] == (1.5, 0.75) and d["noise"] == (0.75, 0.75)
    assert d["resolved"][1] is None


def test_peculiar_velocity_is_mass_weighted():
    from sphles.diagnostics.bands import peculiar_velocity
    tau = np.array([4.0, 1.0]) * 2.0                  # |tau_imp| = rho u_pec^2, rho = 2
    mean, p95 = peculiar_velocity(tau, np.array([2.0, 2.0]), np.array([3.0, 1.0]))
    assert mean == pytest.approx((3 * 2.0 + 1 * 1.0) / 4)
    assert p95 == pytest.approx(np.percentile([2.0, 1.0], 95))


def test_sfs_pairs_match_runs_that_differ_only_in_the_model():
    from sphles.diagnostics.bands import sfs_pairs

    def cfg(n, model="none", f=0.0, out="a"):
        return (f'[case]\nn = {n}\n[sfs]\nmodel = "{model}"\nfilter_width = {f}\n'
                f'[run]\noutput_dir = "{out}"\n')
    pairs = sfs_pairs({"w": cfg(32), "w_f1": cfg(32, "sigma", 1.0, "b"),
                       "w_f05": cfg(32, "sigma", 0.5, "c"), "w48": cfg(48, out="d"),
                       "w48_f1": cfg(48, "sigma", 1.0, "e"), "lone": cfg(24, "sigma", 1.0)})
    assert pairs == [("w", "w_f1", 1.0), ("w", "w_f05", 0.5), ("w48", "w48_f1", 1.0)]


def test_sfs_pairs_fill_in_options_a_run_did_not_write():
    """A run written before an option existed pairs with a run that writes its default, and
    not with one that sets another value."""
    from sphles.diagnostics.bands import sfs_pairs
    old = '[case]\nn = 32\n[scheme]\nmethod = "wcmfm"\n[sfs]\nmodel = "none"\n'
    new = ('[case]\nn = 32\n[scheme]\nmethod = "wcmfm"\nvelocity_reconstruction = "{}"\n'
           '[sfs]\nmodel = "sigma"\nfilter_width = 1.0\n')
    assert sfs_pairs({"old": old, "new": new.format("invariant")}) == [("old", "new", 1.0)]
    assert sfs_pairs({"old": old, "new": new.format("gizmo")}) == []
