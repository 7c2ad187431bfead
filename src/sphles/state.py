"""Particle state: structure of arrays with one dtype policy.

Positions ``x`` (N, 3) lie in [0, box); velocities ``v`` (N, 3); masses ``m``; smoothing
lengths ``H`` (support radius); ``ids`` are the particles' permanent labels (their lattice
index at t = 0), kept through the cell re-sorting.
"""
from dataclasses import dataclass

import numpy as np

DTYPES = {"float64": np.float64, "float32": np.float32}


@dataclass
class ParticleState:
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    H: np.ndarray
    ids: np.ndarray
    box: np.ndarray

    @property
    def n(self):
        return self.x.shape[0]
