"""sphles: meshless Lagrangian LES with the weakly compressible meshless finite-mass method.

Okraschevski et al. (JFM 2026), "Evidence for the incompatibility of SPH and eddy viscosity
models for LES"; Hopkins (2015, MNRAS 450, 53).
"""
from .config import Config, ConfigError, load_config
from .integrate import Simulation, SimulationError

__version__ = "0.1.0"
__all__ = ["Config", "ConfigError", "load_config", "Simulation", "SimulationError"]
