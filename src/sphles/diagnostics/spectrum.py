"""Kinetic-energy spectrum E(k) of a particle snapshot (paper section 4, fig. 5c,d).

Method (Bauer & Springel 2012, MNRAS 423, 2558; Durran, Weyn & Menchaca 2017, MWR 145, 3901):

1. Map the particle velocities to an N_g^3 grid of cell centres y_g = (g + 1/2) L / N_g:
   ``method="nearest"`` takes the velocity of the nearest particle (the default, as Bauer &
   Springel); ``method="kernel"`` the Shepard-normalised kernel interpolant
   sum_j V_j v_j W(|y - x_j|, H_j) / sum_j V_j W(|y - x_j|, H_j).  N_g = round(N^(1/3)) by
   default.
2. Discrete Fourier coefficients u_hat(k) = N_g^-3 sum_g u(y_g) exp(-i k . y_g) for
   k = (2 pi / L) m, m integer in the first Brillouin zone.  Parseval:
   (1/N_g^3) sum_g |u(y_g)|^2 = sum_k |u_hat(k)|^2.
3. Integer shells: shell n holds every k with n - 1/2 <= |k| / dk < n + 1/2, dk = 2 pi / L
   (for the 2 pi box: |k| in [n - 1/2, n + 1/2)).  The grid spectrum
   E_g(k_n) = (1 / dk) sum_{k in shell n} |u_hat(k)|^2 / 2  satisfies
   sum_n E_g(k_n) dk = e_g = (1/2) <|u|^2>_grid exactly (every mode lies in one shell,
   including the corners |k| > k_Nyquist).
4. Normalisation: E(k_n) = E_g(k_n) e_v / e_g, so that sum_n E(k_n) dk = e_v exactly, where
   e_v = (1/V_box) sum_i m_i |v_i|^2 / 2 is the mass-weighted particle energy of
   series.csv (the density is in e_v, not in E_g).  The factor e_v / (rho_mean e_g) is
   reported as ``mapping_ratio``: 1 when the grid samples the particles faithfully (exactly 1
   for uniform masses on a lattice with N_g^3 = N), a measure of the mapping error otherwise.

The shape of E comes from the grid field, its integral from the particles.  The paper plots
E(k) / (e_v L_c) with L_c = 1, which integrates to one.

Planar runs (``dimension`` 2; docs/running.md, "Planar (2-D) runs: output"): the same four
steps in the plane z = 0 with d = 2: an N_g^2 grid of cell centres (N_g = round(N^(1/2))),
the in-plane velocity (u, v) (w = 0 in a planar run), u_hat(k) = N_g^-2 sum_g u(y_g)
exp(-i k . y_g) with Parseval (1/N_g^2) sum_g |u|^2 = sum_k |u_hat|^2, integer shells in
|k| = (k_x^2 + k_y^2)^(1/2), and the normalisation to e_v = (1/A) sum_i m_i |v_i|^2 / 2 with
A = L_x L_y the area (prod(box) with the unit depth), so again sum_n E(k_n) dk = e_v exactly
and ``mapping_ratio`` is exactly 1 for uniform masses on a lattice with N_g^2 = N.  The
kernel mapping uses the planar kernel id (its 2-D normalisation).  The dimension is the
caller's (``dimension``, else the snapshot's Dimension, else the dimension of ``kid``), never
guessed from the coordinates.
"""
from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel_dimension
from .energy import kinetic_energy
from .mapping import kernel_interpolate, nearest_particle


def default_grid_size(n_particles, dimension=3):
    """N_g = N^(1/d), rounded to the nearest integer."""
    if dimension == 2:
        return max(2, int(round(n_particles ** 0.5)))
    return max(2, int(round(n_particles ** (1.0 / 3.0))))


def grid_points(box, ng, dimension=3):
    """Cell centres (ng^d, 3) of an ng^d grid in the box, C order (x slowest); in 2-D in the
    plane z = 0 of the particles."""
    box = np.asarray(box, dtype=np.float64)
    if dimension == 2:
        axes = [(np.arange(ng) + 0.5) * (box[d] / ng) for d in range(2)]
        X, Y = np.meshgrid(*axes, indexing="ij")
        return np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    axes = [(np.arange(ng) + 0.5) * (box[d] / ng) for d in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def _dimension(dimension, kid):
    """The explicit ``dimension``, else that of the kernel id, else 3; a contradiction is
    an error."""
    if dimension is None:
        return 3 if kid is None else kernel_dimension(int(kid))
    dimension = int(dimension)
    if dimension not in (2, 3):
        raise ValueError(f"dimension = {dimension}: expected 2 or 3")
    if kid is not None and kernel_dimension(int(kid)) != dimension:
        raise ValueError(f"kernel id {kid} is {kernel_dimension(int(kid))}-D, the spectrum "
                         f"was asked for in {dimension}-D")
    return dimension


def velocity_grid(x, v, box, ng, method="nearest", vol=None, H=None, kid=None,
                  dimension=None):
    """The particle velocity on the ng^d cell centres: shape (3, ng, ng, ng) in 3-D, the
    in-plane components (2, ng, ng) in 2-D (``dimension``, else that of ``kid``)."""
    dim = _dimension(dimension, kid)
    pts = grid_points(box, ng, dim)
    if method == "nearest":
        u = np.asarray(v, dtype=np.float64)[nearest_particle(x, box, pts, dimension=dim)]
    elif method == "kernel":
        if vol is None or H is None or kid is None:
            raise ValueError("kernel interpolation needs the particle volumes, H and kernel")
        u = kernel_interpolate(x, box, pts, v, vol, H, kid)
    else:
        raise ValueError(f"unknown grid mapping {method!r}; allowed: nearest, kernel")
    if dim == 2:
        return np.ascontiguousarray(u[:, :2].T.reshape(2, ng, ng))
    return np.ascontiguousarray(u.T.reshape(3, ng, ng, ng))


def _shell_sum(u, dk, d):
    """(k_n, E_g(k_n), dk) of the d-dimensional grid field u (C, ng, ..., ng): the rfft over
    the last axis keeps its non-negative half, so its modes 0 < k < Nyquist count twice."""
    ng = u.shape[-1]
    m = np.fft.fftfreq(ng, 1.0 / ng)                 # integer wave numbers, full axes
    ml = np.fft.rfftfreq(ng, 1.0 / ng)               # non-negative, last (halved) axis
    axes = np.meshgrid(*([m] * (d - 1) + [ml]), indexing="ij", sparse=True)
    kmag = np.sqrt(sum(a ** 2 for a in axes))
    shell = np.floor(kmag + 0.5).astype(np.int64)
    weight = np.full(ml.shape, 2.0)
    weight[0] = 1.0
    if ng % 2 == 0:
        weight[-1] = 1.0
    nshell = int(shell.max()) + 1
    power = np.zeros(kmag.shape)
    for c in range(u.shape[0]):
        uh = np.fft.rfftn(u[c]) / ng ** d
        power += uh.real ** 2 + uh.imag ** 2
    power *= weight
    E = 0.5 * np.bincount(shell.ravel(), weights=power.ravel(), minlength=nshell) / dk
    return np.arange(nshell) * dk, E, dk


def shell_spectrum(u, box, dimension=3):
    """(k_n, E_g(k_n), dk) of a periodic grid field u (C, ng, ng, ng) on a cubic box (in
    2-D: u (C, ng, ng) on a square box (L, L, 1)): integer shells n = 0 .. n_max of width
    dk = 2 pi / L, E_g = sum_shell |u_hat|^2 / (2 dk), so that sum E_g dk = (1/2) <|u|^2>
    (Parseval, to round-off)."""
    box = np.asarray(box, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    ng = u.shape[-1]
    if dimension == 2:
        if not abs(box[1] - box[0]) <= 1e-12 * box[0]:
            raise ValueError(f"the 2-D spectrum needs a square box, got {box.tolist()}")
        if u.ndim != 3 or u.shape[-2:] != (ng, ng):
            raise ValueError(f"expected a square grid (C, ng, ng), got shape {u.shape}")
    else:
        if not np.allclose(box, box[0], rtol=1e-12):
            raise ValueError(f"the spectrum needs a cubic box, got {box.tolist()}")
        if u.shape[-3:] != (ng, ng, ng):
            raise ValueError(f"expected a cubic grid, got shape {u.shape}")
    return _shell_sum(u, 2.0 * math.pi / box[0], 2 if dimension == 2 else 3)


def energy_spectrum(snap, ng=None, method="nearest", kid=None, dimension=None):
    """Spectrum of a snapshot dict (``sphles.io.snapshots.read_snapshot``).

    Returns a dict: k, E (normalised so that sum E dk = e_v), E_grid (un-normalised,
    sum E_grid dk = e_grid), dk, e_v, e_grid, mapping_ratio = e_v / (rho_mean e_grid), ng,
    method, dimension.  ``kid`` (kernel id; planar for a planar run) is needed for
    ``method="kernel"``.  ``dimension``: 2 or 3, else the snapshot's 'Dimension' entry, else
    that of ``kid``, else 3 (a ``kid`` of another dimension is an error).
    """
    x, v, m = snap["Coordinates"], snap["Velocities"], snap["Masses"]
    box = np.asarray(snap["BoxLengths"], dtype=np.float64)
    if dimension is None:
        dimension = snap.get("Dimension")
    dim = _dimension(dimension, kid)
    n = len(m)
    ng = default_grid_size(n, dim) if ng is None else int(ng)
    vol = None
    if method == "kernel":
        vol = np.asarray(m, float) / np.asarray(snap["Density"], float)
    u = velocity_grid(x, v, box, ng, method, vol=vol, H=snap.get("SmoothingLength"), kid=kid,
                      dimension=dim)
    k, Eg, dk = shell_spectrum(u, box, dim)
    V = float(np.prod(box))
    e_v = kinetic_energy(np.asarray(m, float), np.asarray(v, float), V)
    e_grid = float(np.sum(Eg) * dk)
    scale = e_v / e_grid if e_grid > 0 else 0.0
    rho_mean = float(np.sum(m)) / V
    return {"k": k, "E": Eg * scale, "E_grid": Eg, "dk": dk, "e_v": e_v, "e_grid": e_grid,
            "mapping_ratio": e_v / (rho_mean * e_grid) if e_grid > 0 else math.nan,
            "ng": ng, "method": method, "dimension": dim}


def kernel_wavenumber(H):
    """k_kern = 2 pi / D_K with the kernel diameter D_K = 2 <H> (H the support radius)."""
    return 2.0 * math.pi / (2.0 * float(np.mean(H)))


def write_spectrum_csv(path, k, E):
    """CSV with the header ``k,E`` and one row per shell."""
    from ..io.atomic import write_text_atomic
    rows = "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(k, E))
    write_text_atomic(path, "k,E\n" + rows)


def read_spectrum_csv(path):
    """(k, E) arrays from a spectrum CSV."""
    d = np.atleast_2d(np.loadtxt(path, delimiter=",", skiprows=1))
    return d[:, 0], d[:, 1]
