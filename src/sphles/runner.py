"""Running a configuration to its end time: series, snapshots, checkpoints, progress,
failure detection, signals and exact resume.

Under ``mpiexec -n R`` every rank runs this same code: rank 0 writes the text files and
prints, snapshots and checkpoints are gathered to it in chunks, and every decision that ends
or pauses the run (the state check, a signal, a due checkpoint) is taken collectively, so
all ranks stop at the same step with the same message and exit code.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .config import Config, ConfigError, load_config
from .diagnostics.energy import series_row
from .integrate import Simulation, SimulationError, collective, rank_rows
from .io.atomic import write_text_atomic
from .io.checkpoint import read_checkpoint, write_checkpoint
from .io.series import COLUMNS, SeriesWriter
from .io.snapshots import INITIAL_STATE, SnapshotError, snapshot_name, write_snapshot
from .io.xdmf import write_series_xdmf, write_snapshot_xdmf
from .parallel import world
from .physics.eos import barotropic_pressure

CHECKPOINT = "checkpoint.h5"
RUN_FILES = ("config.toml", "series.csv", CHECKPOINT)


class Interrupted(Exception):
    """The run stopped on a signal after writing a checkpoint."""

    def __init__(self, signum):
        super().__init__(f"stopped by signal {signum}")
        self.signum = signum


def check_state(sim, dt0):
    """Raise SimulationError naming time, step, particle and quantity if the state is not
    finite, leaves the configured density/pressure band, or the time step collapsed.  The
    reduction is global; under MPI the message is the first rank's (the same on all)."""
    run, fl, s = sim.cfg.run, sim.cfg.fluid, sim.summary
    lo, hi = (b * fl.rho_ref for b in run.density_band)
    p_lo = float(barotropic_pressure(s["rho_min"], fl.rho_ref, fl.p_ref, fl.c_s, fl.gamma))
    p_hi = float(barotropic_pressure(s["rho_max"], fl.rho_ref, fl.p_ref, fl.c_s, fl.gamma))
    if (s["non_finite"] == 0 and lo <= s["rho_min"] and s["rho_max"] <= hi
            and (not run.pressure_band
                 or (run.pressure_band[0] <= p_lo and p_hi <= run.pressure_band[1]))
            and sim.dt > run.dt_collapse * dt0):
        return          # the reduction says all is well: no fields copied to the host
    try:
        _check_local_state(sim, dt0, lo, hi)
        problem = None
    except SimulationError as e:
        problem = str(e)
    problem = next((m for m in sim.comm.allgather(problem) if m is not None), None)
    if problem is not None:
        raise SimulationError(problem)


def _check_local_state(sim, dt0, lo, hi):
    """The particle behind a failed global check, among this rank's particles."""
    run, fl = sim.cfg.run, sim.cfg.fluid
    st, f = sim.state, sim.fields
    if len(st.ids) == 0:
        return
    where = f"t = {sim.t:.6g}, step {sim.step_count}"
    for name, arr in (("position", st.x), ("velocity", st.v), ("acceleration", sim.acc),
                      ("density", f["rho"]), ("smoothing length", st.H)):
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise SimulationError(f"{where}: non-finite {name} at particle id "
                                  f"{int(st.ids[i])}")
    rho = f["rho"]
    for i, what in ((int(np.argmin(rho)), "below"), (int(np.argmax(rho)), "above")):
        if not lo <= rho[i] <= hi:
            raise SimulationError(f"{where}: density {rho[i]:.6g} at particle id "
                                  f"{int(st.ids[i])} outside run.density_band "
                                  f"[{lo:g}, {hi:g}] ({what})")
    if run.pressure_band:
        p = barotropic_pressure(np.asarray(rho, dtype=np.float64), fl.rho_ref, fl.p_ref,
                                fl.c_s, fl.gamma)
        plo, phi = run.pressure_band
        i = int(np.argmin(p)) if p.min() < plo else int(np.argmax(p))
        if not plo <= p[i] <= phi:
            raise SimulationError(f"{where}: pressure {p[i]:.6g} at particle id "
                                  f"{int(st.ids[i])} outside run.pressure_band "
                                  f"[{plo:g}, {phi:g}]")
    if not (sim.dt > run.dt_collapse * dt0):
        i = int(np.argmax(f["vsig"]))
        raise SimulationError(f"{where}: time step collapsed to {sim.dt:.3g} (< "
                              f"run.dt_collapse x initial dt {dt0:.3g}); largest signal "
                              f"velocity {f['vsig'][i]:.3g} at particle id {int(st.ids[i])}")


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
        rate = steps * s.n / wall if wall > 0 else 0.0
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


def check_output_dir(out: Path, force: bool):
    """Refuse to write into a directory holding a previous run unless ``force``."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"output {out} exists and is not a directory")
    if out.is_dir() and not force and any((out / f).exists() for f in RUN_FILES):
        raise ConfigError(f"output directory {out} already holds a run; use --force to "
                          f"overwrite it or --resume {out} to continue it")


class Runner:
    """Drives a Simulation to ``run.t_end`` with all output (see :func:`run`)."""

    def __init__(self, cfg: Config, out: Path, sim: Simulation, stream, runner_state=None):
        self.cfg, self.out, self.sim, self.stream = cfg, out, sim, stream
        rs = runner_state or {}
        self.snap_index = rs.get("snap_index", 0)
        self.snaps = sorted(t for t in set(float(t) for t in cfg.run.snapshot_times)
                            if t > rs.get("t_snap_done", -math.inf))
        self.dt0 = rs.get("dt0", sim.dt)
        self.comm = sim.comm
        self.root = self.comm.rank == 0
        # other ranks compute the same rows (collectives) and write them nowhere
        self.series = SeriesWriter(out / "series.csv" if self.root else os.devnull,
                                   cfg.run.series_interval, append=runner_state is not None)
        if runner_state is not None:
            self.series.prev = rs["series_prev"]
            self.series.pending = rs["series_pending"]
        self.t_snap_done = rs.get("t_snap_done", -math.inf)
        self.steps_over_stable = rs.get("steps_over_stable", 0)   # run.dt_fixed > stable dt
        self._signal = None

    def state(self):
        return {"snap_index": self.snap_index, "t_snap_done": self.t_snap_done,
                "dt0": self.dt0, "steps_over_stable": self.steps_over_stable,
                "series_prev": self.series.prev,
                "series_pending": self.series.pending}

    def checkpoint(self):
        write_checkpoint(self.out / CHECKPOINT, self.sim.checkpoint_state(), self.state(),
                         self.cfg.to_toml(), comm=self.comm)

    def _write_snapshot(self):
        """Snapshot plus its XDMF description (ParaView opens the .xmf directly)."""
        path = write_snapshot(self.out / snapshot_name(self.snap_index), self.sim)
        if self.root:
            write_snapshot_xdmf(path)
            write_series_xdmf(self.out, sorted(self.out.glob("snapshot_*.h5")))
        self.snap_index += 1

    def _signal_seen(self):
        """The signal any rank received (0: none): a collective decision under MPI."""
        return self.comm.max(self._signal or 0)

    def _checkpoint_due(self, last_ck):
        """Rank 0's clock decides for all."""
        return self.comm.bcast(time.perf_counter() - last_ck >= self.cfg.run.checkpoint_interval)

    def _snapshot_due(self):
        while self.snaps and self.snaps[0] <= self.sim.t * (1.0 + 1e-12):
            self._write_snapshot()
            self.t_snap_done = self.snaps.pop(0)

    def _on_signal(self, signum, frame):
        self._signal = signum

    def run(self, fresh: bool):
        sim, cfg = self.sim, self.cfg
        t_end = cfg.run.t_end
        progress = Progress(sim, t_end, cfg.run.progress_interval, self.stream)
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        last_ck = time.perf_counter()
        try:
            if fresh:
                self.series.add(series_row(sim))
                snaps_before = self.snap_index
                self._snapshot_due()
                if cfg.case.relax_steps > 0 and self.snap_index == snaps_before:
                    write_snapshot(self.out / INITIAL_STATE, sim)
            while sim.t < t_end * (1.0 - 1e-12):
                target = min([t_end] + self.snaps)
                dt = self._step_size()
                left = target - sim.t
                if dt >= left:
                    dt = left                 # land exactly on the output time
                elif 1.5 * dt > left:
                    dt = 0.5 * left           # two equal steps rather than a tiny last one
                sim.step(dt)
                if abs(sim.t - target) < 1e-9 * max(1.0, target):
                    sim.t = target
                check_state(sim, self.dt0)
                self.series.add(series_row(sim))
                self._snapshot_due()
                progress.update()
                sig = self._signal_seen()
                if sig:
                    self._signal = sig
                    self.checkpoint()
                    self.series.fh.flush()
                    self.stream.write(f"sphles: signal {self._signal} at t = {sim.t:.6g}, "
                                      f"step {sim.step_count}: checkpoint written; continue "
                                      f"with `sphles run --resume {self.out}`\n")
                    raise Interrupted(self._signal)
                if cfg.run.checkpoint_interval > 0 and self._checkpoint_due(last_ck):
                    self.checkpoint()
                    last_ck = time.perf_counter()
                if cfg.run.max_steps and sim.step_count >= cfg.run.max_steps:
                    self.stream.write(f"stopping at run.max_steps = {cfg.run.max_steps}\n")
                    break
        except SimulationError as e:
            self.series.close()
            self.stream.write(f"sphles: run failed: {e}\n")
            self.stream.write(f"sphles: series so far in {self.out / 'series.csv'}"
                              + (f"; last good checkpoint {self.out / CHECKPOINT}"
                                 if (self.out / CHECKPOINT).exists() else "") + "\n")
            raise
        except Interrupted:
            self.series.fh.close()
            raise
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        self.checkpoint()
        self.series.close()
        self._write_snapshot()
        progress.update(force=True)
        if self.steps_over_stable:
            self.stream.write(f"sphles: {self.steps_over_stable} of {sim.step_count} steps "
                              f"at run.dt_fixed = {cfg.run.dt_fixed:g} exceeded the stable "
                              f"step\n")
        return sim

    def _step_size(self):
        """run.dt_fixed, or the stable step sim.dt (0: none fixed).  A fixed step over the
        stable one is counted and warned about at its first occurrence."""
        fixed, stable = self.cfg.run.dt_fixed, self.sim.dt
        if fixed <= 0.0:
            return stable
        if fixed > stable * (1.0 + 1e-12):
            if self.steps_over_stable == 0:
                self.stream.write(f"sphles: warning: run.dt_fixed = {fixed:g} exceeds the "
                                  f"stable step {stable:.6g} at t = {self.sim.t:.6g}; "
                                  f"continuing (such steps are counted)\n")
            self.steps_over_stable += 1
        return fixed


def run(cfg: Config, output_dir=None, stream=None, sim: Simulation | None = None,
        force=True):
    """Run ``cfg`` to ``run.t_end``, writing ``config.toml``, ``series.csv``, snapshots and
    ``checkpoint.h5`` into ``output_dir`` (default ``run.output_dir``).  Nothing is written
    before the configuration and the initial state have been built without error.
    Returns the Simulation."""
    comm = world()
    stream = _rank_stream(comm, stream)
    out = Path(output_dir if output_dir is not None else cfg.run.output_dir)
    check_output_dir(out, force)
    t_start = time.perf_counter()
    if sim is None:
        sim = make_simulation(cfg)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        for f in list(out.glob("snapshot_*.h5")) + list(out.glob("*.xmf")):
            f.unlink()
        (out / INITIAL_STATE).unlink(missing_ok=True)
        if (out / "analysis").is_dir():
            shutil.rmtree(out / "analysis")   # analysis of the run being replaced
        (out / CHECKPOINT).unlink(missing_ok=True)
        write_text_atomic(out / "config.toml", cfg.to_toml())
    comm.barrier()
    ranks = f", {comm.size} MPI ranks" if comm.parallel else ""
    stream.write(f"sphles: {cfg.case.name}, N = {sim.n}{ranks}, kernel {cfg.scheme.kernel}, "
                 f"N_ngb = {cfg.scheme.n_ngb:g}, t_end = {cfg.run.t_end:g}, output {out}\n")
    Runner(cfg, out, sim, stream).run(fresh=True)
    stream.write(f"done: {sim.step_count} steps in {time.perf_counter() - t_start:.1f} s "
                 f"wall; series {out / 'series.csv'}\n")
    return sim


class _Discard:
    """A text stream that drops what is written (no file handle to leak or close)."""

    def write(self, text):
        return len(text)

    def flush(self):
        pass


def _rank_stream(comm, stream):
    """Rank 0 prints (to ``stream``, default stdout); the other ranks' output goes nowhere."""
    if comm.rank != 0:
        return _Discard()
    return sys.stdout if stream is None else stream


def make_simulation(cfg: Config) -> Simulation:
    """The initial Simulation of ``cfg`` (from a snapshot file for ``case.name = snapshot``)."""
    if cfg.case.name == "snapshot":
        from .cases.snapshot import snapshot_size, state_from_snapshot
        comm = world()

        def read():
            try:
                if not comm.parallel:
                    return state_from_snapshot(cfg.case.file,
                                               dimension=cfg.case.dimension), None
                n = snapshot_size(cfg.case.file)    # each rank reads its rows only
                return state_from_snapshot(cfg.case.file, rank_rows(n, comm.rank, comm.size),
                                           dimension=cfg.case.dimension), n
            except (SnapshotError, OSError, KeyError) as e:
                raise ConfigError(f"case.file = {cfg.case.file!r}: {e}") from None

        (st, t0), n_total = collective(comm, read)
        if t0 >= cfg.run.t_end:
            raise ConfigError(f"run.t_end = {cfg.run.t_end:g} must exceed the snapshot's "
                              f"time {t0:g}")
        return _initial(cfg, st, t0, n_total)
    return _initial(cfg, None, 0.0)


def _initial(cfg, state, t0, n_total=None):
    try:
        return Simulation(cfg, state=state, t0=t0, _n_total=n_total)
    except SimulationError as e:
        # The initial state cannot even be evaluated: a configuration problem (exit 2).
        raise ConfigError(f"initial state: {e}") from None


def resume(run_dir, overrides=(), stream=None):
    """Continue the run in ``run_dir`` from its checkpoint (bit for bit the same as an
    uninterrupted run).  ``overrides`` may change e.g. run.t_end."""
    comm = world()
    stream = _rank_stream(comm, stream)
    out = Path(run_dir)
    ck_path = out / CHECKPOINT
    if not ck_path.exists():
        raise ConfigError(f"{out}: no {CHECKPOINT} to resume from")
    try:
        sim_state, runner_state, cfg_text = read_checkpoint(ck_path, (comm.rank, comm.size))
    except SnapshotError as e:
        raise ConfigError(str(e)) from None
    cfg_file = out / "config.toml"
    cfg = load_config(cfg_file, overrides)
    if sim_state["t"] >= cfg.run.t_end * (1.0 - 1e-12):
        raise ConfigError(f"{out}: the run already reached run.t_end = {cfg.run.t_end:g}; "
                          f"pass --set run.t_end=... to extend it")
    sim = Simulation.from_checkpoint(cfg, sim_state)
    comm.barrier()          # every rank has read the files before rank 0 rewrites them
    if comm.rank == 0:
        _truncate_series(out / "series.csv", sim.step_count)
        if overrides:
            write_text_atomic(cfg_file, cfg.to_toml())
    comm.barrier()
    stream.write(f"sphles: resuming {out} at t = {sim.t:.6g}, step {sim.step_count}\n")
    t_start = time.perf_counter()
    Runner(cfg, out, sim, stream, runner_state).run(fresh=False)
    stream.write(f"done: {sim.step_count} steps in {time.perf_counter() - t_start:.1f} s "
                 f"wall; series {out / 'series.csv'}\n")
    return sim


def _truncate_series(path, step):
    """Drop rows written after the checkpoint's step (their successors will be rewritten)."""
    lines = Path(path).read_text().splitlines(keepends=True)
    k = COLUMNS.index("step")
    keep = [lines[0]] + [ln for ln in lines[1:] if ln.strip() and int(ln.split(",")[k]) < step]
    write_text_atomic(path, "".join(keep))
