import math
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


def plane_wave_phase_speed(sim, t_end, k=2 * math.pi):
    """Phase speed of the x-velocity's Fourier mode k (a plane wave along x), from a linear
    fit of its unwrapped phase over the steps of ``sim`` to ``t_end``."""
    ts, ph = [], []
    while True:
        x, v = sim.state.x[:, 0], sim.state.v[:, 0]
        ts.append(sim.t)
        ph.append(math.atan2(-np.mean(v * np.cos(k * x)), np.mean(v * np.sin(k * x))))
        if sim.t >= t_end - 1e-12:
            break
        sim.step(min(sim.dt, t_end - sim.t))
    return np.polyfit(ts, np.unwrap(ph), 1)[0] / k
