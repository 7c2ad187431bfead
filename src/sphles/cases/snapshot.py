"""Initial condition from an HDF5 snapshot in the GIZMO/GADGET layout (sphles' own or
GIZMO's): PartType0/Coordinates, Velocities, Masses required; SmoothingLength (the kernel
support radius, as GIZMO writes it) and ParticleIDs used when present; the box from
Header/BoxLengths or BoxSize.

A 2-D file (GIZMO's ``BOX_SPATIAL_DIMENSION=2`` layout or a planar sphles run: two-column
vectors, ``Header/Dimension = 2``; :mod:`sphles.io.snapshots`) starts a planar run with
z = 0 and the box (L_x, L_y, 1); a file whose dimension differs from the run's
case.dimension is refused."""
import h5py
import numpy as np

from ..io.snapshots import SnapshotError, read_snapshot
from ..state import ParticleState


def snapshot_size(path):
    """Number of particles in the snapshot ``path``."""
    with h5py.File(path, "r") as h:
        return int(h["PartType0/Coordinates"].shape[0])


def state_from_snapshot(path, rows=None, dimension=None):
    """(ParticleState, time) read from ``path`` (``rows = (a, b)``: those rows only, for an
    MPI rank; the uniqueness of the ids is then checked from the ids alone); SnapshotError
    for unusable files and for a file whose dimension is not ``dimension`` (the run's
    case.dimension; None: not checked)."""
    d = read_snapshot(path, rows, dimension)
    x = np.asarray(d["Coordinates"], dtype=np.float64)
    n = x.shape[0]
    v = np.asarray(d["Velocities"], dtype=np.float64)
    m = np.asarray(d["Masses"], dtype=np.float64).reshape(-1)
    if x.ndim != 2 or x.shape[1] != 3 or v.shape != (n, 3) or m.shape != (n,):
        raise SnapshotError(f"{path}: Coordinates/Velocities must be (N, 3) and Masses (N,), "
                            f"got {x.shape}, {v.shape}, {m.shape}")
    if d["NumPart"] == 0:
        raise SnapshotError(f"{path}: no particles")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v)) and np.all(m > 0)):
        raise SnapshotError(f"{path}: non-finite coordinates/velocities or non-positive masses")
    box = np.asarray(d["BoxLengths"], dtype=np.float64)
    if box.shape != (3,) or not np.all(box > 0):
        raise SnapshotError(f"{path}: invalid box {box}")
    H = np.asarray(d.get("SmoothingLength", np.zeros(n)), dtype=np.float64).reshape(-1)
    if H.shape != (n,):
        raise SnapshotError(f"{path}: SmoothingLength has {H.shape[0]} entries for {n} particles")
    first = 0 if rows is None else rows[0]
    ids = np.asarray(d.get("ParticleIDs", np.arange(first, first + n)),
                     dtype=np.int64).reshape(-1)
    if rows is not None and "ParticleIDs" in d:
        with h5py.File(path, "r") as h:
            everything = h["PartType0/ParticleIDs"][()]
        unique = len(np.unique(everything)) == len(everything)
    else:
        unique = len(np.unique(ids)) == n
    if not unique:
        raise SnapshotError(f"{path}: ParticleIDs are not unique")
    return ParticleState(np.ascontiguousarray(np.mod(x, box)), np.ascontiguousarray(v), m,
                         np.where(H > 0, H, 0.0), ids, box), float(d["Time"])
