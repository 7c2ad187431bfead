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
"""
from __future__ import annotations

import math

import numpy as np

from .energy import kinetic_energy
from .mapping import kernel_interpolate, nearest_particle


def default_grid_size(n_particles):
    """N_g = N^(1/3), rounded to the nearest integer."""
    return max(2, int(round(n_particles ** (1.0 / 3.0))))


def grid_points(box, ng):
    """Cell centres (ng^3, 3) of an ng^3 grid in the box, C order (x slowest)."""
    box = np.asarray(box, dtype=np.float64)
    axes = [(np.arange(ng) + 0.5) * (box[d] / ng) for d in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def velocity_grid(x, v, box, ng, method="nearest", vol=None, H=None, kid=None):
    """The particle velocity on the ng^3 cell centres, shape (3, ng, ng, ng)."""
    pts = grid_points(box, ng)
    if method == "nearest":
        u = np.asarray(v, dtype=np.float64)[nearest_particle(x, box, pts)]
    elif method == "kernel":
        if vol is None or H is None or kid is None:
            raise ValueError("kernel interpolation needs the particle volumes, H and kernel")
        u = kernel_interpolate(x, box, pts, v, vol, H, kid)
    else:
        raise ValueError(f"unknown grid mapping {method!r}; allowed: nearest, kernel")
    return np.ascontiguousarray(u.T.reshape(3, ng, ng, ng))


def shell_spectrum(u, box):
    """(k_n, E_g(k_n), dk) of a periodic grid field u (C, ng, ng, ng) on a cubic box:
    integer shells n = 0 .. n_max of width dk = 2 pi / L, E_g = sum_shell |u_hat|^2 / (2 dk),
    so that sum E_g dk = (1/2) <|u|^2> (Parseval, to round-off)."""
    box = np.asarray(box, dtype=np.float64)
    if not np.allclose(box, box[0], rtol=1e-12):
        raise ValueError(f"the spectrum needs a cubic box, got {box.tolist()}")
    u = np.asarray(u, dtype=np.float64)
    ng = u.shape[-1]
    if u.shape[-3:] != (ng, ng, ng):
        raise ValueError(f"expected a cubic grid, got shape {u.shape}")
    dk = 2.0 * math.pi / box[0]
    m = np.fft.fftfreq(ng, 1.0 / ng)                 # integer wave numbers, full axes
    mz = np.fft.rfftfreq(ng, 1.0 / ng)               # non-negative, last (halved) axis
    kmag = np.sqrt(m[:, None, None] ** 2 + m[None, :, None] ** 2 + mz[None, None, :] ** 2)
    shell = np.floor(kmag + 0.5).astype(np.int64)
    # rfft keeps kz >= 0: the modes kz and -kz (0 < kz < Nyquist) are counted twice
    weight = np.full(mz.shape, 2.0)
    weight[0] = 1.0
    if ng % 2 == 0:
        weight[-1] = 1.0
    nshell = int(shell.max()) + 1
    power = np.zeros(kmag.shape)
    for c in range(u.shape[0]):
        uh = np.fft.rfftn(u[c]) / ng ** 3
        power += uh.real ** 2 + uh.imag ** 2
    power *= weight[None, None, :]
    E = 0.5 * np.bincount(shell.ravel(), weights=power.ravel(), minlength=nshell) / dk
    return np.arange(nshell) * dk, E, dk


def energy_spectrum(snap, ng=None, method="nearest", kid=None):
    """Spectrum of a snapshot dict (``sphles.io.snapshots.read_snapshot``).

    Returns a dict: k, E (normalised so that sum E dk = e_v), E_grid (un-normalised,
    sum E_grid dk = e_grid), dk, e_v, e_grid, mapping_ratio = e_v / (rho_mean e_grid), ng,
    method.  ``kid`` (kernel id) is needed for ``method="kernel"``.
    """
    x, v, m = snap["Coordinates"], snap["Velocities"], snap["Masses"]
    box = np.asarray(snap["BoxLengths"], dtype=np.float64)
    n = len(m)
    ng = default_grid_size(n) if ng is None else int(ng)
    vol = None
    if method == "kernel":
        vol = np.asarray(m, float) / np.asarray(snap["Density"], float)
    u = velocity_grid(x, v, box, ng, method, vol=vol, H=snap.get("SmoothingLength"), kid=kid)
    k, Eg, dk = shell_spectrum(u, box)
    V = float(np.prod(box))
    e_v = kinetic_energy(np.asarray(m, float), np.asarray(v, float), V)
    e_grid = float(np.sum(Eg) * dk)
    scale = e_v / e_grid if e_grid > 0 else 0.0
    rho_mean = float(np.sum(m)) / V
    return {"k": k, "E": Eg * scale, "E_grid": Eg, "dk": dk, "e_v": e_v, "e_grid": e_grid,
            "mapping_ratio": e_v / (rho_mean * e_grid) if e_grid > 0 else math.nan,
            "ng": ng, "method": method}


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
