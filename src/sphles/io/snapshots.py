"""HDF5 snapshots in the GIZMO/GADGET layout.

``Header`` attributes: Time, BoxSize, NumPart_ThisFile, NumPart_Total, NumPart_Total_HighWord,
MassTable, NumFilesPerSnapshot, Redshift, Flag_DoublePrecision, plus sphles' own
(BoxLengths for non-cubic boxes, Step, Dimension: the run's spatial dimension).
``PartType0`` datasets: Coordinates, Velocities, Masses, Density, SmoothingLength (the kernel
support radius H, as in GIZMO), ParticleIDs, Pressure, and the sphles fields Acceleration, EddyViscosity, ConditionNumber, VelocityGradient:
every field of the run's scheme (``scheme.fields``) that names a dataset.  Particles are
written in ParticleIDs order; a run on several MPI ranks writes the same file (rank 0, in
gathered chunks: :mod:`sphles.io.gather`).

Planar runs (``case.dimension = 2``) are written in GIZMO's 2-D layout (GIZMO built with
``BOX_SPATIAL_DIMENSION=2`` writes two-column Coordinates, Velocities and Acceleration):
every (N, 3) vector dataset has two columns (the z column, exactly 0 in a planar run, is
dropped), and VelocityGradient is the in-plane 2x2 block (N, 2, 2) of the 3x3 gradient (its
z row and column vanish in a planar run: no z velocity, no z separation), ``Dimension = 2``.
BoxLengths keeps its three entries (L_x, L_y, 1): the unit depth makes the masses rho * area
and prod(BoxLengths) the area.  :func:`read_snapshot` pads a 2-D file back to three columns
(z = 0) and 3x3 gradients, so readers see one layout; a file's dimension is its Dimension
attribute, else its number of coordinate columns (GIZMO's files have no Dimension).
"""
from pathlib import Path

import h5py
import numpy as np

from ..physics.eos import barotropic_pressure
from .atomic import atomic_path
from .gather import gather_chunks, id_rows

REQUIRED = ("Coordinates", "Velocities", "Masses")


class SnapshotError(ValueError):
    """A file is not a readable snapshot (missing, truncated, foreign or inconsistent)."""


def _planar_block(a, components):
    """The 2-D layout of one field's rows: two columns of a vector, the 2x2 block of a
    flattened 3x3 tensor; other fields as they are."""
    if components == 3:
        return a[:, :2]
    if components == 9:
        return a.reshape(-1, 3, 3)[:, :2, :2]
    return a


def write_snapshot(path, sim):
    """Write the simulation's current state to ``path`` atomically (collective under MPI:
    every rank calls it, rank 0 writes)."""
    comm = sim.comm
    shown = sim.scheme.snapshot_fields
    names = [fd.name for fd in shown]
    arrays = dict(zip(names, sim.host(*names)))
    rows, n = id_rows(comm, arrays["ids"])
    if comm.rank != 0:
        gather_chunks(comm, rows, arrays, n, None)
        return Path(path)
    fl = sim.cfg.fluid
    dim = int(sim.cfg.case.dimension)
    planar = dim == 2
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h:
            hd = h.create_group("Header")
            hd.attrs["Time"] = float(sim.t)
            hd.attrs["BoxSize"] = float(sim.box.max())
            hd.attrs["BoxLengths"] = np.asarray(sim.box, dtype=np.float64)
            npart = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
            hd.attrs["NumPart_ThisFile"] = npart
            hd.attrs["NumPart_Total"] = npart
            hd.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint32)
            hd.attrs["MassTable"] = np.zeros(6)
            hd.attrs["NumFilesPerSnapshot"] = 1
            hd.attrs["Redshift"] = 0.0
            hd.attrs["Flag_DoublePrecision"] = int(arrays["x"].dtype == np.float64)
            hd.attrs["Step"] = int(sim.step_count)
            hd.attrs["Dimension"] = dim
            g = h.create_group("PartType0")
            for fd in shown:
                a = arrays[fd.name]
                shape = (n, 3, 3) if fd.components == 9 else (n,) + a.shape[1:]
                if planar and fd.components in (3, 9):
                    shape = (n, 2) if fd.components == 3 else (n, 2, 2)
                g.create_dataset(fd.snapshot, shape=shape,
                                 dtype=np.uint64 if fd.name == "ids" else a.dtype)
            g.create_dataset("Pressure", shape=(n,), dtype=arrays["rho"].dtype)

            def write_block(a, b, block):
                for fd in shown:
                    v = block[fd.name]
                    if planar:
                        g[fd.snapshot][a:b] = _planar_block(v, fd.components)
                    else:
                        g[fd.snapshot][a:b] = (v.reshape(b - a, 3, 3) if fd.components == 9
                                               else v)
                # the run's EOS (the Tait form too), not the linear one alone
                g["Pressure"][a:b] = barotropic_pressure(
                    np.asarray(block["rho"], dtype=np.float64), fl.rho_ref, fl.p_ref,
                    fl.c_s, fl.gamma)

            gather_chunks(comm, rows, arrays, n, write_block)
    return Path(path)


def snapshot_dimension(hd, coords_shape):
    """The spatial dimension of a file: its Header/Dimension, else the number of columns of
    its Coordinates (2 or 3)."""
    if "Dimension" in hd:
        return int(hd["Dimension"])
    return int(coords_shape[1]) if len(coords_shape) == 2 else 3


def file_dimension(path):
    """The spatial dimension of the snapshot file ``path`` (:func:`snapshot_dimension`)."""
    with h5py.File(path, "r") as h:
        return snapshot_dimension(h["Header"].attrs, h["PartType0/Coordinates"].shape)


def _pad(a, dim):
    """A dataset of a 2-D file in the 3-D layout: (N, 2) -> (N, 3) and (N, 2, 2) -> (N, 3, 3)
    with zeros in the z entries; anything else unchanged."""
    if dim != 2:
        return a
    if a.ndim == 2 and a.shape[1] == 2:
        out = np.zeros((a.shape[0], 3), dtype=a.dtype)
        out[:, :2] = a
        return out
    if a.ndim == 3 and a.shape[1:] == (2, 2):
        out = np.zeros((a.shape[0], 3, 3), dtype=a.dtype)
        out[:, :2, :2] = a
        return out
    return a


def read_snapshot(path, rows=None, dimension=None):
    """Read a snapshot into a dict: 'Time', 'BoxLengths' (3 entries; (L, L, 1) for a 2-D
    file with only BoxSize), 'NumPart' (rows in the file), 'Dimension' (2 or 3, see
    :func:`snapshot_dimension`) and the PartType0 datasets (``rows = (a, b)``: only rows
    a..b-1 of each, e.g. one MPI rank's share), those of a 2-D file padded to the 3-D
    layout (z = 0; module docstring).

    ``dimension``: the dimension the caller runs in (``case.dimension``); a file of
    another dimension is refused.  Raises :class:`SnapshotError` for a missing, truncated,
    foreign or mismatched file.
    """
    path = Path(path)
    try:
        h = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise SnapshotError(f"{path}: not a readable HDF5 file ({e})") from None
    with h:
        if "Header" not in h or "PartType0" not in h:
            raise SnapshotError(f"{path}: not a GADGET/GIZMO snapshot (no Header or PartType0)")
        hd = h["Header"].attrs
        g = h["PartType0"]
        missing = [k for k in REQUIRED if k not in g]
        if missing:
            raise SnapshotError(f"{path}: PartType0 lacks {', '.join(missing)}")
        out = {"Time": float(hd.get("Time", 0.0))}
        dim = snapshot_dimension(hd, g["Coordinates"].shape)
        if dim not in (2, 3) or g["Coordinates"].shape[1:] != (dim,):
            raise SnapshotError(f"{path}: Coordinates of shape {g['Coordinates'].shape} in a "
                                f"file of dimension {dim} (expected (N, {dim}))")
        if dimension is not None and int(dimension) != dim:
            raise SnapshotError(
                f"{path}: a {dim}-D snapshot (Header/Dimension or its {dim}-column "
                f"Coordinates) for a {int(dimension)}-D run: set case.dimension = {dim}")
        out["Dimension"] = dim
        box = hd.get("BoxLengths", None)
        if box is None:
            b = float(hd["BoxSize"])
            box = np.array([b, b, b] if dim == 3 else [b, b, 1.0])
        box = np.asarray(box, dtype=np.float64).reshape(-1)
        if dim == 2 and box.shape == (2,):
            box = np.append(box, 1.0)
        out["BoxLengths"] = box
        n = g["Coordinates"].shape[0]
        out["NumPart"] = n
        for k in g:
            if g[k].shape[:1] != (n,):
                raise SnapshotError(f"{path}: dataset {k} has {g[k].shape[0]} rows, "
                                    f"Coordinates has {n}")
        a, b = (0, n) if rows is None else rows
        try:
            for k in g:
                out[k] = _pad(g[k][a:b], dim)
        except (OSError, KeyError) as e:
            raise SnapshotError(f"{path}: truncated or corrupt dataset ({e})") from None
    return out


def snapshot_name(index):
    return f"snapshot_{index:04d}.h5"


# The start a run keeps when its initial state is costly to rebuild (case.relax_steps > 0)
# and no snapshot is due at t = 0: analysis reads it instead of re-running the relaxation.
INITIAL_STATE = "initial_state.h5"
