"""Initial conditions.  Each case returns a :class:`~sphles.state.ParticleState` (float64).

- ``taylor_green``: the 3-D Taylor-Green vortex of the paper (section 4; docs/method.md section 7).
- ``taylor_green_2d``: the 2-D Taylor-Green vortex, an exact Navier-Stokes solution: planar
  (case.dimension = 2, the default) or on a thin periodic third dimension (3).
- ``double_shear_layer``: the doubly periodic shear layer of Bell, Colella & Glaz (1989) and
  Minion & Brown (1997), planar.
- ``sound_wave``: a small-amplitude plane sound wave travelling in +x (thin y, z; planar:
  thin y).
- ``uniform``: uniform density, at rest (plus ``velocity_offset``), in 3-D or 2-D.

A planar case (case.dimension = 2) has positions (x, y, 0) and velocities (u, v, 0) in
the same three columns as a 3-D one (every pass function is the same), the box (L_x, L_y,
1) (unit depth: masses rho dA) and the planar kernel id (kernels.kernel_id), which makes
the passes 2-D.

Every case can build a share of its particles alone (``rows = (a, b)``: the particles with
lattice ids a..b-1, jitter included, identical to those rows of the whole state), so that
MPI ranks never build the whole state.
"""
import math

import numpy as np

from ..config import ConfigError
from ..physics.eos import barotropic_density
from ..state import ParticleState


def lattice(counts, spacing, rng=None, jitter=0.0, rows=None):
    """Cell-centred lattice positions ((i + 1/2) dx per axis) and their integer ids (row-major
    lattice index); ``rows = (a, b)``: only ids a..b-1."""
    a, b = (0, int(np.prod(counts))) if rows is None else rows
    ids = np.arange(a, b, dtype=np.int64)
    idx = np.unravel_index(ids, tuple(int(c) for c in counts))
    x = np.stack([(i + 0.5) * s for i, s in zip(idx, spacing)], axis=1).astype(np.float64)
    return jittered(x, ids, rng, jitter, spacing), ids


def jittered(x0, ids, rng, jitter, spacing):
    """Lattice positions x0 (of the particles ``ids``, consecutive) displaced by up to
    jitter/2 spacings per axis, with the random draws of those rows of the whole state."""
    if not jitter > 0.0:
        return x0
    first = int(ids[0]) if len(ids) else 0
    return x0 + (uniform_rows(rng, x0.shape, first) - 0.5) * jitter * np.asarray(spacing)


def uniform_rows(rng, shape, first_row):
    """Rows first_row.. of ``rng.random((N, 3))`` without drawing the rows before them
    (the generator is advanced: one 64-bit draw per double)."""
    if first_row:
        rng.bit_generator.advance(int(first_row) * int(np.prod(shape[1:])))
    return rng.random(shape)


def _finish(x, v, rho, cell_volume, box, offset, ids):
    box = np.asarray(box, dtype=np.float64)
    x = np.mod(x, box)
    v = v + np.asarray(offset, dtype=np.float64)[None, :]
    m = rho * cell_volume
    H = np.zeros(x.shape[0])
    return ParticleState(np.ascontiguousarray(x), np.ascontiguousarray(v), m, H, ids, box)


def taylor_green(cfg, rows=None):
    """3-D TGV: v = V0 (sin x cos y cos z, -cos x sin y cos z, 0) on [0, 2 pi)^3,
    p = p_ref + rho_ref V0^2/16 (cos 2x + cos 2y)(cos 2z + 2), rho from the EOS."""
    c = cfg.case
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    x0, ids = lattice((n, n, n), (dx, dx, dx), rows=rows)
    v, rho = taylor_green_fields(cfg, x0)
    x = jittered(x0, ids, rng, c.jitter, (dx, dx, dx))
    return _finish(x, v, rho, dx ** 3, (L, L, L), c.velocity_offset, ids)


def taylor_green_fields(cfg, x):
    """(v, rho) of the 3-D TGV of :func:`taylor_green` at the positions ``x`` (N, 3)."""
    f = cfg.fluid
    X, Y, Z = x[:, 0], x[:, 1], x[:, 2]
    V0 = cfg.case.velocity
    v = np.stack([V0 * np.sin(X) * np.cos(Y) * np.cos(Z),
                  -V0 * np.cos(X) * np.sin(Y) * np.cos(Z),
                  np.zeros_like(X)], axis=1)
    rho = _tgv_density(cfg, f.rho_ref * V0 ** 2 / 16.0
                       * (np.cos(2 * X) + np.cos(2 * Y)) * (np.cos(2 * Z) + 2.0),
                       6.0 * f.rho_ref * V0 ** 2 / 16.0)
    return v, rho


def _tgv_density(cfg, dp, dp_max):
    """rho of the pressure perturbation dp from the barotropic EOS; ConfigError if the
    density of the field's extreme -dp_max (|dp| <= dp_max everywhere, reached on the
    lattice's scale) is not positive (where c_s^2 < gamma dp_max / rho_ref): such a run cannot
    start.  Judged from dp_max, not from the particles at hand, so every share of the
    particles (MPI ranks) decides alike.  (A positive density outside run.density_band
    stops the run after its first step.)"""
    f = cfg.fluid
    if cfg.case.initial_pressure == "uniform":
        return np.full(dp.shape, f.rho_ref)
    rho = barotropic_density(f.p_ref + dp, f.rho_ref, f.p_ref, f.c_s, f.gamma)
    lo, hi = (float(barotropic_density(f.p_ref + s * dp_max, f.rho_ref, f.p_ref, f.c_s,
                                       f.gamma))
              for s in (-1.0, 1.0))
    if not (math.isfinite(lo) and lo > 0.0):
        need = math.sqrt(f.gamma * dp_max / f.rho_ref)
        law = ("rho = rho_ref + (p - p_ref)/c_s^2" if f.gamma == 1.0 else
               "rho = rho_ref (1 + gamma (p - p_ref)/(rho_ref c_s^2))^(1/gamma)")
        raise ConfigError(
            f"initial state: the Taylor-Green pressure field (|p - p_ref| up to "
            f"{dp_max:.4g}) gives, with fluid.c_s = {f.c_s:g}, densities from "
            f"{lo:.4g} to {hi:.4g} ({law}); "
            f"positive densities need fluid.c_s > {need:.3g} (well above it for a weakly "
            f"compressible run), or case.initial_pressure = \"uniform\"")
    return rho


def planar_lattice(counts, spacing, rng=None, jitter=0.0, rows=None):
    """:func:`lattice` in 2-D (``counts``, ``spacing``: two entries) with a third column of
    zeros: the positions (x, y, 0) of a planar run."""
    x, ids = lattice(counts, spacing, rng, jitter, rows)
    return np.ascontiguousarray(np.column_stack([x, np.zeros(len(x))])), ids


def resolved_lattice(c, counts, dx, rows):
    """The lattice of a case resolved along ``counts`` (two entries) with spacing dx: planar
    (case.dimension = 2) or with case.layers layers along a thin z.  Returns (x0, ids, the
    jitter's spacings, the cell volume, the box's z length)."""
    if c.dimension == 2:
        x0, ids = planar_lattice(counts, (dx, dx), rows=rows)
        return x0, ids, (dx, dx, 0.0), dx * dx, 1.0
    x0, ids = lattice(tuple(counts) + (c.layers,), (dx, dx, dx), rows=rows)
    return x0, ids, (dx, dx, dx), dx ** 3, c.layers * dx


def taylor_green_2d(cfg, rows=None):
    """2-D TGV: v = V0 (sin x cos y, -cos x sin y, 0), p = p_ref + rho V0^2/4 (cos 2x + cos 2y)
    on [0, 2 pi)^2 x [0, layers dx).  Exact solution of the Navier-Stokes equations with
    amplitude exp(-2 nu t) (k = 1), so the kinetic energy decays as exp(-4 nu t)."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    x0, ids, spacing, cell, depth = resolved_lattice(c, (n, n), dx, rows)
    X, Y = x0[:, 0], x0[:, 1]
    V0 = c.velocity
    v = np.stack([V0 * np.sin(X) * np.cos(Y), -V0 * np.cos(X) * np.sin(Y), np.zeros_like(X)],
                 axis=1)
    rho = _tgv_density(cfg, f.rho_ref * V0 ** 2 / 4.0 * (np.cos(2 * X) + np.cos(2 * Y)),
                       2.0 * f.rho_ref * V0 ** 2 / 4.0)
    x = jittered(x0, ids, rng, c.jitter, spacing)
    return _finish(x, v, rho, cell, (L, L, depth), c.velocity_offset, ids)


def double_shear_layer(cfg, rows=None):
    """The doubly periodic shear layer (Bell, Colella & Glaz 1989, J. Comput. Phys. 85, 257;
    Minion & Brown 1997, J. Comput. Phys. 138, 734), on [0, 2 pi)^2 (their unit box scaled
    by 2 pi): u = V0 tanh(rho_w (y - pi/2) / (2 pi)) for y <= pi, V0 tanh(rho_w (3 pi/2 - y)
    / (2 pi)) above, v = delta V0 sin x, rho_w = case.shear_thickness (80: the thin layer of
    Minion & Brown, 30 the thick), delta = case.perturbation (0.05); p = p_ref, rho =
    rho_ref.  Their t = 1 is t = 2 pi / V0 here, their Re = V0 / nu that of eta = rho_ref V0
    2 pi / Re."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    x0, ids = planar_lattice((n, n), (dx, dx), rows=rows)
    X, Y = x0[:, 0], x0[:, 1]
    V0, k = c.velocity, c.shear_thickness / L
    u = np.where(Y <= math.pi, np.tanh(k * (Y - 0.5 * math.pi)),
                 np.tanh(k * (1.5 * math.pi - Y)))
    v = np.stack([V0 * u, c.perturbation * V0 * np.sin(X), np.zeros_like(X)], axis=1)
    rho = np.full(len(X), f.rho_ref)
    x = jittered(x0, ids, rng, c.jitter, (dx, dx, 0.0))
    return _finish(x, v, rho, dx * dx, (L, L, 1.0), c.velocity_offset, ids)


def sound_wave(cfg, rows=None):
    """Right-going plane sound wave on [0, 1) x thin y, z: rho = rho_ref (1 + A sin 2 pi x),
    v_x = c_s A sin 2 pi x (linear acoustics of the barotropic EOS)."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    dx = 1.0 / n
    rng = np.random.default_rng(c.seed)
    x0, ids, spacing, cell, depth = resolved_lattice(c, (n, c.layers), dx, rows)
    s = np.sin(2.0 * math.pi * x0[:, 0])
    A = c.amplitude
    rho = f.rho_ref * (1.0 + A * s)
    v = np.zeros_like(x0)
    v[:, 0] = f.c_s * A * s
    x = jittered(x0, ids, rng, c.jitter, spacing)
    return _finish(x, v, rho, cell, (1.0, c.layers * dx, depth), c.velocity_offset, ids)


def uniform(cfg, rows=None):
    """Uniform density rho_ref at rest on [0, 2 pi)^3, or [0, 2 pi)^2 in 2-D (plus
    velocity_offset)."""
    c, f = cfg.case, cfg.fluid
    n = c.n
    L = 2.0 * math.pi
    dx = L / n
    rng = np.random.default_rng(c.seed)
    if c.dimension == 2:
        x, ids = planar_lattice((n, n), (dx, dx), rng, c.jitter, rows=rows)
        return _finish(x, np.zeros_like(x), np.full(x.shape[0], f.rho_ref), dx * dx,
                       (L, L, 1.0), c.velocity_offset, ids)
    x, ids = lattice((n, n, n), (dx, dx, dx), rng, c.jitter, rows=rows)
    return _finish(x, np.zeros_like(x), np.full(x.shape[0], f.rho_ref), dx ** 3, (L, L, L),
                   c.velocity_offset, ids)


CASES = {"taylor_green": taylor_green, "taylor_green_2d": taylor_green_2d,
         "double_shear_layer": double_shear_layer, "sound_wave": sound_wave,
         "uniform": uniform}


def particle_count(cfg):
    """Number of particles of the lattice case ``cfg.case.name``."""
    c = cfg.case
    thin = 1 if c.dimension == 2 else c.layers        # the planar cases have one layer
    return {"taylor_green": c.n ** 3, "taylor_green_2d": c.n * c.n * thin,
            "double_shear_layer": c.n * c.n, "sound_wave": c.n * c.layers * thin,
            "uniform": c.n ** (c.dimension)}[c.name]


def make_initial_state(cfg, rows=None):
    """The initial particles of ``cfg.case.name`` (``rows = (a, b)``: ids a..b-1 only), on
    the lattice: a relaxed start (case.relax_steps > 0) is a run's first phase
    (:mod:`sphles.relaxation`, which ``integrate.Simulation`` runs)."""
    return CASES[cfg.case.name](cfg, rows)
