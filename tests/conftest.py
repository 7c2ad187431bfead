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
