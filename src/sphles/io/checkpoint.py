"""Checkpoints: one HDF5 file with all the state needed to continue a run bit for bit.

Under MPI every rank passes its own particles and rank 0 writes them, rank after rank, in
gathered chunks; a run on any number of ranks (or one process) reads its share of the rows
back (``read_checkpoint(path, part=(rank, size))``) and rebuilds the decomposition itself.
"""
import json
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_path
from .gather import SERIAL, gather_chunks, rank_offset
from .snapshots import SnapshotError

FORMAT = "sphles-checkpoint-1"
#: The CPU backend's Verlet-list build state (radii and positions at the build), needed to
#: resume bit for bit on the CPU; absent in checkpoints of backends that keep no list.
OPTIONAL_ARRAYS = ("R", "x_built")
#: Checkpointed fields that older checkpoints lack.
LATER_FIELDS = ("ngb_factor",)
#: The fields of checkpoints written before the scheme named them (all WCMFM's).
WCMFM_FIELDS = ("x", "v", "m", "ids", "H", "acc", "force", "mdot", "du", "ngb_factor")
SCALARS = ("t", "step_count", "dt", "last_dt", "list_builds")


def write_checkpoint(path, sim_state: dict, runner_state: dict, config_toml: str,
                     comm=SERIAL):
    """Write ``Simulation.checkpoint_state()`` plus the runner's bookkeeping atomically
    (collective under MPI: each rank passes its particles, in rank order in the file)."""
    n_local = len(sim_state["x"])
    fields = tuple(sim_state.get("fields", WCMFM_FIELDS))
    arrays = {k: np.asarray(sim_state[k]) for k in fields + OPTIONAL_ARRAYS
              if sim_state.get(k) is not None}
    # the build state of a backend may be one value (the CUDA grid's radius): written whole
    whole = {k: a for k, a in arrays.items() if a.ndim == 0 or a.shape[0] != n_local}
    per_particle = {k: a for k, a in arrays.items() if k not in whole}
    offset, n = rank_offset(comm, len(per_particle["x"]))
    rows = offset + np.arange(len(per_particle["x"]))
    if comm.rank != 0:
        gather_chunks(comm, rows, per_particle, n, None)
        return Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h:
            h.attrs["format"] = FORMAT
            h.attrs["config"] = config_toml
            h.attrs["runner"] = json.dumps(runner_state)
            h.attrs["backend"] = sim_state.get("backend", "cpu")
            h.attrs["ranks"] = comm.size
            h.attrs["fields"] = json.dumps(list(fields))
            for k in SCALARS:
                h.attrs[k] = sim_state[k]
            h["box"] = np.asarray(sim_state["box"])
            for k, a in whole.items():
                h[k] = a
            for k, a in per_particle.items():
                h.create_dataset(k, shape=(n,) + a.shape[1:], dtype=a.dtype)

            def write_block(a, b, block):
                for k, v in block.items():
                    h[k][a:b] = v

            gather_chunks(comm, rows, per_particle, n, write_block)
    return Path(path)


def read_checkpoint(path, part=(0, 1)):
    """(sim_state, runner_state, config_toml) of a checkpoint; SnapshotError if the file is
    missing, truncated or not a sphles checkpoint.  ``part = (rank, size)``: only that
    rank's share of the particle rows (``integrate.rank_rows``); ``sim_state["n_total"]``
    is the particle count of the file."""
    rank, size = part
    path = Path(path)
    try:
        h = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise SnapshotError(f"{path}: not a readable checkpoint ({e})") from None
    with h:
        if h.attrs.get("format") != FORMAT:
            raise SnapshotError(f"{path}: not a sphles checkpoint")
        try:
            # fields added to the scheme later than a checkpoint was written start from
            # their allocation value
            n = h["x"].shape[0]
            a, b = n * rank // size, n * (rank + 1) // size
            fields = (json.loads(h.attrs["fields"]) if "fields" in h.attrs
                      else WCMFM_FIELDS)
            st = {k: h[k][a:b] for k in fields if k in h or k not in LATER_FIELDS}
            st["box"] = h["box"][()]
            st.update({k: h[k][a:b] if h[k].shape[0] == n else h[k][()]
                       for k in OPTIONAL_ARRAYS if k in h})
            st["n_total"] = n
            st["backend"] = str(h.attrs.get("backend", "cpu"))
            for k in SCALARS:
                st[k] = h.attrs[k].item() if hasattr(h.attrs[k], "item") else h.attrs[k]
            runner = json.loads(h.attrs["runner"])
            cfg = str(h.attrs["config"])
        except (KeyError, OSError) as e:
            raise SnapshotError(f"{path}: incomplete checkpoint ({e})") from None
    return st, runner, cfg
