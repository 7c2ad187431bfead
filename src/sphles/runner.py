"""Running a configuration to its end time with output: series, snapshots, progress."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from .config import Config
from .diagnostics.energy import series_row
from .integrate import Simulation, SimulationError
from .io.atomic import write_text_atomic
from .io.series import SeriesWriter
from .io.snapshots import snapshot_name, write_snapshot


def check_state(sim):
    """Raise SimulationError naming time, step, particle and quantity if the state is not
    finite or the time step collapsed."""
    st, f = sim.state, sim.fields
    for name, arr in (("position", st.x), ("velocity", st.v), ("acceleration", sim.acc),
                      ("density", f["rho"]), ("smoothing length", st.H)):
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = int(np.argwhere(bad.reshape(arr.shape[0], -1).any(axis=1))[0, 0])
            raise SimulationError(f"t = {sim.t:.6g}, step {sim.step_count}: non-finite "
                                  f"{name} at particle id {int(st.ids[idx])}")
    if not (sim.dt > 1e-12 * max(sim.cfg.run.t_end, 1.0)):
        raise SimulationError(f"t = {sim.t:.6g}, step {sim.step_count}: time step collapsed "
                              f"to {sim.dt:.3g}")


class Progress:
    """Prints a progress line at most every ``interval`` seconds."""

    def __init__(self, sim, t_end, interval, stream=sys.stdout):
        self.sim, self.t_end, self.interval, self.stream = sim, t_end, interval, stream
        self.t0 = self.last = time.perf_counter()
        self.step0 = sim.step_count
        self.sim_t0 = sim.t

    def update(self, force=False):
        now = time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        s = self.sim
        wall = now - self.t0
        steps = s.step_count - self.step0
        rate = steps * s.state.n / wall if wall > 0 else 0.0
        frac = (s.t - self.sim_t0) / max(self.t_end - self.sim_t0, 1e-300)
        eta = wall * (1 - frac) / frac if frac > 0 else math.nan
        self.stream.write(f"t = {s.t:9.4f} / {self.t_end:g}  step {s.step_count:7d}  "
                          f"dt = {s.last_dt:.3e}  {rate / 1e6:6.3f} M particle-updates/s  "
                          f"wall {wall:8.1f} s  ETA {_hms(eta)}\n")
        self.stream.flush()


def _hms(sec):
    if not math.isfinite(sec):
        return "--:--:--"
    sec = int(sec)
    return f"{sec // 3600:02d}:{sec // 60 % 60:02d}:{sec % 60:02d}"


def run(cfg: Config, output_dir=None, stream=sys.stdout, sim: Simulation | None = None):
    """Run ``cfg`` to ``run.t_end``, writing ``config.toml``, ``series.csv`` and snapshots
    into ``output_dir`` (default ``run.output_dir``).  Returns the Simulation."""
    out = Path(output_dir if output_dir is not None else cfg.run.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.toml", cfg.to_toml())
    t_start = time.perf_counter()
    if sim is None:
        sim = Simulation(cfg)
    stream.write(f"sphles: {cfg.case.name}, N = {sim.state.n}, kernel {cfg.scheme.kernel}, "
                 f"N_ngb = {cfg.scheme.n_ngb:g}, t_end = {cfg.run.t_end:g}, output {out}\n")
    t_end = cfg.run.t_end
    snaps = sorted(set(float(t) for t in cfg.run.snapshot_times))
    snap_index = 0
    series = SeriesWriter(out / "series.csv", cfg.run.series_interval)
    progress = Progress(sim, t_end, cfg.run.progress_interval, stream)
    try:
        series.add(series_row(sim))
        while snaps and snaps[0] <= sim.t:
            write_snapshot(out / snapshot_name(snap_index), sim)
            snap_index += 1
            snaps.pop(0)
        while sim.t < t_end * (1.0 - 1e-12):
            target = min([t_end] + snaps)
            dt = sim.dt
            left = target - sim.t
            if dt >= left:
                dt = left                 # land exactly on the output time
            elif 1.5 * dt > left:
                dt = 0.5 * left           # two equal steps rather than a tiny last one
            sim.step(dt)
            if abs(sim.t - target) < 1e-9 * max(1.0, target):
                sim.t = target
            check_state(sim)
            series.add(series_row(sim))
            while snaps and snaps[0] <= sim.t * (1.0 + 1e-12):
                write_snapshot(out / snapshot_name(snap_index), sim)
                snap_index += 1
                snaps.pop(0)
            progress.update()
            if cfg.run.max_steps and sim.step_count >= cfg.run.max_steps:
                stream.write(f"stopping at run.max_steps = {cfg.run.max_steps}\n")
                break
    except SimulationError as e:
        series.close()
        stream.write(f"sphles: run failed: {e}\n")
        raise
    series.close()
    write_snapshot(out / snapshot_name(snap_index), sim)
    progress.update(force=True)
    wall = time.perf_counter() - t_start
    stream.write(f"done: {sim.step_count} steps in {wall:.1f} s wall; series {out / 'series.csv'}\n")
    return sim
