import math
import os

# The CUDA backend's tests run under numba's CUDA simulator unless a run asks for the real
# device (NUMBA_ENABLE_CUDASIM=0, as benchmarks/gpu_check.sh does).  numba reads the
# variable when it is first imported, so it is set before anything imports numba.
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")
# The suite runs many configurations on a cold cache: compile the generic loops (switches
# read at run time, schemes.base.SPECIALISE) so that one force loop serves them all
# instead of one build per configuration (about 50 s each).  The results are bit for bit
# those of the specialised loops a run compiles: tests/test_jit.py runs both.
os.environ.setdefault("SPHLES_SPECIALISE", "0")

import numpy as np
import pytest

from sphles import load_config


def load_script(relative_path):
    """Import a script of the repository that is not part of the package (benchmarks/,
    validation/) as a module, by its path relative to the repository root."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / relative_path
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def cfg_factory():
    """load_config(None, overrides) with short progress output."""
    def make(*overrides):
        return load_config(None, ["run.progress_interval=1000"] + list(overrides))
    return make


def galilean_differences(base, U, steps=8):
    """Max |dv| and |dx| between the run of config ``base`` and the same run boosted by the
    uniform velocity U (comoving frame, minimum image), stepping both with the same dt (the
    time steps must agree to 1e-12)."""
    from sphles import Simulation
    boosted = base.replace([f"case.velocity_offset=[{U[0]}, {U[1]}, {U[2]}]"])
    a, b = Simulation(base), Simulation(boosted)
    for _ in range(steps):
        dt = a.dt
        assert abs(b.dt - dt) < 1e-12 * dt
        a.step(dt)
        b.step(dt)
    ia, ib = np.argsort(a.state.ids), np.argsort(b.state.ids)
    dv = b.state.v[ib] - U - a.state.v[ia]
    L = b.box
    dx = (b.state.x[ib] - U * b.t - a.state.x[ia] + 0.5 * L) % L - 0.5 * L
    return float(np.max(np.abs(dv))), float(np.max(np.abs(dx)))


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


def resumed_and_reference(cfg, before=2, after=2):
    """(a run of ``before + after`` steps, the same run checkpointed in memory after
    ``before`` steps, rebuilt from the checkpoint and stepped ``after`` more, the
    checkpoint): a carried field that a checkpoint misses makes the two differ."""
    from sphles import Simulation
    ref = Simulation(cfg)
    for _ in range(before + after):
        ref.step()
    first = Simulation(cfg)
    for _ in range(before):
        first.step()
    ck = {k: (np.array(v) if isinstance(v, np.ndarray) else v)
          for k, v in first.checkpoint_state().items()}
    resumed = Simulation.from_checkpoint(cfg, ck)
    for _ in range(after):
        resumed.step()
    return ref, resumed, ck
