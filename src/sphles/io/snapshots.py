"""HDF5 snapshots in the GIZMO/GADGET layout.

``Header`` attributes: Time, BoxSize, NumPart_ThisFile, NumPart_Total, NumPart_Total_HighWord,
MassTable, NumFilesPerSnapshot, Redshift, Flag_DoublePrecision, plus sphles' own
(BoxLengths for non-cubic boxes, Step).  ``PartType0`` datasets: Coordinates, Velocities,
Masses, Density, SmoothingLength (the kernel support radius H, as in GIZMO), ParticleIDs,
Pressure, and the sphles fields Acceleration, EddyViscosity, ConditionNumber, VelocityGradient:
every field of the run's scheme (``scheme.fields``) that names a dataset.  Particles are
written in ParticleIDs order; a run on several MPI ranks writes the same file (rank 0, in
gathered chunks: :mod:`sphles.io.gather`).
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
            g = h.create_group("PartType0")
            for fd in shown:
                a = arrays[fd.name]
                shape = (n, 3, 3) if fd.components == 9 else (n,) + a.shape[1:]
                g.create_dataset(fd.snapshot, shape=shape,
                                 dtype=np.uint64 if fd.name == "ids" else a.dtype)
            g.create_dataset("Pressure", shape=(n,), dtype=arrays["rho"].dtype)

            def write_block(a, b, block):
                for fd in shown:
                    v = block[fd.name]
                    g[fd.snapshot][a:b] = v.reshape(b - a, 3, 3) if fd.components == 9 else v
                # the run's EOS (the Tait form too), not the linear one alone
                g["Pressure"][a:b] = barotropic_pressure(
                    np.asarray(block["rho"], dtype=np.float64), fl.rho_ref, fl.p_ref,
                    fl.c_s, fl.gamma)

            gather_chunks(comm, rows, arrays, n, write_block)
    return Path(path)


def read_snapshot(path, rows=None):
    """Read a snapshot into a dict: 'Time', 'BoxLengths', 'NumPart' (rows in the file) and
    the PartType0 datasets (``rows = (a, b)``: only rows a..b-1 of each, e.g. one MPI
    rank's share).

    Raises :class:`SnapshotError` for a missing, truncated or foreign file.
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
        box = hd.get("BoxLengths", None)
        if box is None:
            b = float(hd["BoxSize"])
            box = np.array([b, b, b])
        out["BoxLengths"] = np.asarray(box, dtype=np.float64)
        n = g["Coordinates"].shape[0]
        out["NumPart"] = n
        for k in g:
            if g[k].shape[:1] != (n,):
                raise SnapshotError(f"{path}: dataset {k} has {g[k].shape[0]} rows, "
                                    f"Coordinates has {n}")
        a, b = (0, n) if rows is None else rows
        try:
            for k in g:
                out[k] = g[k][a:b]
        except (OSError, KeyError) as e:
            raise SnapshotError(f"{path}: truncated or corrupt dataset ({e})") from None
    return out


def snapshot_name(index):
    return f"snapshot_{index:04d}.h5"


# The start a run keeps when its initial state is costly to rebuild (case.relax_steps > 0)
# and no snapshot is due at t = 0: analysis reads it instead of re-running the relaxation.
INITIAL_STATE = "initial_state.h5"
