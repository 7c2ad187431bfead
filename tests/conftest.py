import os

# The CUDA backend's tests run under numba's CUDA simulator unless a run asks for the real
# device (NUMBA_ENABLE_CUDASIM=0, as benchmarks/gpu_check.sh does).  numba reads the
# variable when it is first imported, so it is set before anything imports numba.
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")

import numpy as np
import pytest

from sphles import load_config


@pytest.fixture
def cfg_factory():
    """load_config(None, overrides) with short progress output."""
    def make(*overrides):
        return load_config(None, ["run.progress_interval=1000"] + list(overrides))
    return make


def kinetic_energy(sim):
    return 0.5 * float(np.sum(sim.state.m * np.sum(sim.state.v ** 2, axis=1))) / np.prod(sim.box)
