"""Slices through a particle snapshot (paper figs. 4, 6, 8d): the plane x = pi by default.

A slice image is sampled by the nearest particle (periodic minimum image, in 3-D) to every
pixel centre of the plane, so each pixel shows one particle's value and particle-scale
structure is not smoothed away.  The same pixel-to-particle map serves every field of a
snapshot.

Image convention: ``image[row, col]`` with columns along the first in-plane axis and rows
along the second (for the plane x = x0: columns y, rows z), row 0 at the lower edge, to be
drawn with ``origin="lower"`` and ``extent``.

A planar run's slice is its plane z = 0 itself (``axis = "z"``, ``position = 0``: columns x,
rows y), found with one layer of cells (``dimension`` 2).
"""
from __future__ import annotations

import numpy as np

from .mapping import nearest_particle

AXES = "xyz"


def plane_axes(axis):
    """(normal axis index, first in-plane index, second in-plane index)."""
    a = AXES.index(axis) if isinstance(axis, str) else int(axis)
    u, w = [d for d in range(3) if d != a]
    return a, u, w


def plane_points(box, axis=0, position=None, npix=256):
    """Pixel centres of the plane {x_axis = position} (default: the box centre, x = pi for
    the Taylor-Green box).  Returns (points (rows*cols, 3), (rows, cols), extent) with
    extent = (u_min, u_max, w_min, w_max) for imshow; ``npix`` pixels along the longer
    in-plane side."""
    box = np.asarray(box, dtype=np.float64)
    a, u, w = plane_axes(axis)
    pos = 0.5 * box[a] if position is None else float(position)
    lu, lw = box[u], box[w]
    if lu >= lw:
        cols, rows = npix, max(1, int(round(npix * lw / lu)))
    else:
        rows, cols = npix, max(1, int(round(npix * lu / lw)))
    cu = (np.arange(cols) + 0.5) * (lu / cols)
    cw = (np.arange(rows) + 0.5) * (lw / rows)
    W, U = np.meshgrid(cw, cu, indexing="ij")      # (rows, cols)
    pts = np.empty((rows * cols, 3))
    pts[:, a] = pos
    pts[:, u] = U.ravel()
    pts[:, w] = W.ravel()
    return pts, (rows, cols), (0.0, lu, 0.0, lw)


def slice_map(x, box, axis=0, position=None, npix=256, dimension=3):
    """Nearest-particle index per pixel, shape (rows, cols), and the image extent."""
    pts, shape, extent = plane_points(box, axis, position, npix)
    return nearest_particle(x, box, pts, dimension=dimension).reshape(shape), extent


def initial_positions(ids, x0, ids0):
    """Initial positions of the particles ``ids`` given the initial state (x0, ids0)."""
    ids0 = np.asarray(ids0)
    order = np.argsort(ids0, kind="stable")
    k = np.searchsorted(ids0[order], ids)
    k = np.clip(k, 0, len(order) - 1)
    found = ids0[order][k] == ids
    out = np.full((len(ids), 3), np.nan)
    out[found] = np.asarray(x0)[order][k[found]]
    return out
