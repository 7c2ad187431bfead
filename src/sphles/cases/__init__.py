"""Initial conditions.  Each case returns a :class:`~sphles.state.ParticleState` (float64).

- ``taylor_green``: the 3-D Taylor-Green vortex of the paper (section 4; docs/method.md section 7).
- ``taylor_green_2d``: the 2-D Taylor-Green vortex, an exact Navier-Stokes solution, on a
  thin periodic third dimension.
- ``sound_wave``: a small-amplitude plane sound wave travelling in +x (thin y, z).
- ``uniform``: uniform density, at rest (plus ``velocity_offset``).
"""
import math

import numpy as np

from ..config import ConfigError
from ..physics.eos import barotropic_density
from ..state import ParticleState


def lattice(counts, spacing, rng=None, jitter=0.0):
    """Cell-centred lattice positions ((i + 1/2) dx per axis) and their integer ids."""
    axes = [(np.arange(c) + 0.5) * s for c, s in zip(counts, spacing)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    if jitter > 0.0:
        x += (rng.random(x.shape) - 0.5) * jitter * np.asarray(spacing)
    return x, np.arange(x.shape[0], dtype=np.int64)


def _finish(x, v, rho, cell_volume, box, offset):
    box = np.asarray(box, dtype=np.float64)
    x = np.mod(x, box)
    v = v + np.asarray(offset, dtype=np.float64)[None, :]
    m = rho * cell_volume
    H = np.zeros(x.shape[0])
    return ParticleState(np.ascontiguousarray(x), np.ascontiguousarray(v), m, H,
                         np.arange(x.shape[0], dtype=np.int64), box)


def taylor_green(cfg):
    """3-D TGV: v = V0 (sin x cos y cos z, -cos x sin y cos z, 0) on [0, 2 pi)^3,
    p = p_ref + rho_ref V0^2/16 (cos 2x + cos 2y)(cos 2z + 2), rho from the EOS."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    x0, _ = lattice((n, n, n), (dx, dx, dx))
    X, Y, Z = x0[:, 0], x0[:, 1], x0[:, 2]
    V0 = c.velocity
    v = np.stack([V0 * np.sin(X) * np.cos(Y) * np.cos(Z),
                  -V0 * np.cos(X) * np.sin(Y) * np.cos(Z),
                  np.zeros_like(X)], axis=1)
    rho = _tgv_density(cfg, f.rho_ref * V0 ** 2 / 16.0
                       * (np.cos(2 * X) + np.cos(2 * Y)) * (np.cos(2 * Z) + 2.0))
    x = x0 + ((rng.random(x0.shape) - 0.5) * c.jitter * dx if c.jitter > 0 else 0.0)
    return _finish(x, v, rho, dx ** 3, (L, L, L), c.velocity_offset)


def _tgv_density(cfg, dp):
    """rho of the pressure perturbation dp from the barotropic EOS; ConfigError if that
    density is not positive (where c_s^2 < |dp| / rho_ref): such a run cannot start.  (A
    positive density outside run.density_band stops the run after its first step.)"""
    f = cfg.fluid
    if cfg.case.initial_pressure == "uniform":
        return np.full(dp.shape, f.rho_ref)
    rho = barotropic_density(f.p_ref + dp, f.rho_ref, f.p_ref, f.c_s)
    if not (np.all(np.isfinite(rho)) and rho.min() > 0.0):
        need = math.sqrt(float(np.max(np.abs(dp))) / f.rho_ref)
        raise ConfigError(
            f"initial state: the Taylor-Green pressure field (|p - p_ref| up to "
            f"{np.max(np.abs(dp)):.4g}) gives, with fluid.c_s = {f.c_s:g}, densities from "
            f"{rho.min():.4g} to {rho.max():.4g} (rho = rho_ref + (p - p_ref)/c_s^2); "
            f"positive densities need fluid.c_s > {need:.3g} (well above it for a weakly "
            f"compressible run), or case.initial_pressure = \"uniform\"")
    return rho


def taylor_green_2d(cfg):
    """2-D TGV: v = V0 (sin x cos y, -cos x sin y, 0), p = p_ref + rho V0^2/4 (cos 2x + cos 2y)
    on [0, 2 pi)^2 x [0, layers dx).  Exact solution of the Navier-Stokes equations with
    amplitude exp(-2 nu t) (k = 1), so the kinetic energy decays as exp(-4 nu t)."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    x0, _ = lattice((n, n, c.layers), (dx, dx, dx))
    X, Y = x0[:, 0], x0[:, 1]
    V0 = c.velocity
    v = np.stack([V0 * np.sin(X) * np.cos(Y), -V0 * np.cos(X) * np.sin(Y), np.zeros_like(X)],
                 axis=1)
    rho = _tgv_density(cfg, f.rho_ref * V0 ** 2 / 4.0 * (np.cos(2 * X) + np.cos(2 * Y)))
    x = x0 + ((rng.random(x0.shape) - 0.5) * c.jitter * dx if c.jitter > 0 else 0.0)
    return _finish(x, v, rho, dx ** 3, (L, L, c.layers * dx), c.velocity_offset)


def sound_wave(cfg):
    """Right-going plane sound wave on [0, 1) x thin y, z: rho = rho_ref (1 + A sin 2 pi x),
    v_x = c_s A sin 2 pi x (linear acoustics of the barotropic EOS)."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    dx = 1.0 / n
    rng = np.random.default_rng(c.seed)
    x0, _ = lattice((n, c.layers, c.layers), (dx, dx, dx))
    s = np.sin(2.0 * math.pi * x0[:, 0])
    A = c.amplitude
    rho = f.rho_ref * (1.0 + A * s)
    v = np.zeros_like(x0)
    v[:, 0] = f.c_s * A * s
    x = x0 + ((rng.random(x0.shape) - 0.5) * c.jitter * dx if c.jitter > 0 else 0.0)
    return _finish(x, v, rho, dx ** 3, (1.0, c.layers * dx, c.layers * dx), c.velocity_offset)


def uniform(cfg):
    """Uniform density rho_ref at rest on [0, 2 pi)^3 (plus velocity_offset)."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    x, _ = lattice((n, n, n), (dx, dx, dx), rng, c.jitter)
    return _finish(x, np.zeros_like(x), np.full(x.shape[0], f.rho_ref), dx ** 3, (L, L, L),
                   c.velocity_offset)


CASES = {"taylor_green": taylor_green, "taylor_green_2d": taylor_green_2d,
         "sound_wave": sound_wave, "uniform": uniform}


def make_initial_state(cfg):
    """The initial particles of ``cfg.case.name``."""
    return CASES[cfg.case.name](cfg)
