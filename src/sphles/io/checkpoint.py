"""Checkpoints: one HDF5 file with all the state needed to continue a run bit for bit."""
import json
from pathlib import Path

import h5py
import numpy as np

from ..scheme import CHECKPOINT_FIELDS
from .atomic import atomic_path
from .snapshots import SnapshotError

FORMAT = "sphles-checkpoint-1"
ARRAYS = CHECKPOINT_FIELDS + ("box",)
#: The CPU backend's Verlet-list build state (radii and positions at the build), needed to
#: resume bit for bit on the CPU; absent in checkpoints of backends that keep no list.
OPTIONAL_ARRAYS = ("R", "x_built")
#: Checkpointed fields that older checkpoints lack.
LATER_FIELDS = ("ngb_factor",)
SCALARS = ("t", "step_count", "dt", "last_dt", "list_builds")


def write_checkpoint(path, sim_state: dict, runner_state: dict, config_toml: str):
    """Write ``Simulation.checkpoint_state()`` plus the runner's bookkeeping atomically."""
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h:
            h.attrs["format"] = FORMAT
            h.attrs["config"] = config_toml
            h.attrs["runner"] = json.dumps(runner_state)
            h.attrs["backend"] = sim_state.get("backend", "cpu")
            for k in SCALARS:
                h.attrs[k] = sim_state[k]
            for k in ARRAYS:
                h[k] = np.asarray(sim_state[k])
            for k in OPTIONAL_ARRAYS:
                if sim_state.get(k) is not None:
                    h[k] = np.asarray(sim_state[k])
    return Path(path)


def read_checkpoint(path):
    """(sim_state, runner_state, config_toml) of a checkpoint; SnapshotError if the file is
    missing, truncated or not a sphles checkpoint."""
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
            st = {k: h[k][()] for k in ARRAYS if k in h or k not in LATER_FIELDS}
            st.update({k: h[k][()] for k in OPTIONAL_ARRAYS if k in h})
            st["backend"] = str(h.attrs.get("backend", "cpu"))
            for k in SCALARS:
                st[k] = h.attrs[k].item() if hasattr(h.attrs[k], "item") else h.attrs[k]
            runner = json.loads(h.attrs["runner"])
            cfg = str(h.attrs["config"])
        except (KeyError, OSError) as e:
            raise SnapshotError(f"{path}: incomplete checkpoint ({e})") from None
    return st, runner, cfg
