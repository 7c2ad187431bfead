"""``sphles study STUDY.toml --output DIR``: a set of runs from one base configuration.

A study file names a base configuration and a list of runs, each an ordinary ``sphles run``
with its own overrides::

    [study]
    name = "paper_small"
    base = "../taylor_green_paper.toml"     # relative to the study file
    set = ["case.n=24"]                      # overrides for every run (optional)
    analyze = true                           # `sphles analyze` each finished run

    [[run]]
    name = "wcmfm_n24"                       # DIR/wcmfm_n24/ is its run directory
    label = "WCMFM, 24^3"                    # legend label in the report
    set = []                                 # this run's overrides
    figures = ["5", "6"]                     # report figures it appears in; or a table
                                             # {"7a" = "Delta = 0"} of figure -> label

Overrides apply in the order study ``set``, the run's ``set``, then ``--set`` on the command
line, so ``--set case.n=32`` rescales the whole study.  Every run is resolved and validated
before the first one starts.

Runs are resumable: a finished run (checkpoint at t_end) is skipped, an interrupted one
resumes from its checkpoint, and one whose configuration changed is an error (``--force``
redoes it).  A run that failed (exit 3: the state check stopped it) is not retried unless
named with ``--redo``.  ``--only PATTERN ...`` (shell-style names, e.g. ``'*_hi'``) runs
and analyses only the runs it matches and leaves the others as they are, so a large study can
be run in parts into one directory; the report shows every run with its status.  ``--jobs K``
runs K at a time, each with cores/K threads.  The
study's bookkeeping is ``DIR/study.json`` (definition, resolved configurations, status and
wall time of each run); each run's output goes to ``DIR/<name>/run.log``.
"""
from __future__ import annotations

import fnmatch
import json
import math
import os
import platform
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import h5py

from .config import ConfigError, load_config
from .io.atomic import write_text_atomic
from .runner import _hms

STUDY_FILE = "study.json"
LOG = "run.log"
#: Keys whose difference does not make an existing run directory a different run.
IGNORED_KEYS = {("run", "output_dir"), ("run", "threads"), ("run", "progress_interval"),
                ("run", "checkpoint_interval"), ("run", "max_steps")}
#: Figure names a run may be tagged with (``sphles report`` draws these).
FIGURES = ("4", "5", "6", "7a", "7b", "8a", "8b", "8c", "8d", "8e")


@dataclass
class StudyRun:
    name: str
    label: str
    overrides: list
    figures: dict                      # figure -> legend label
    config: object = None              # the validated Config
    config_toml: str = ""


@dataclass
class Study:
    name: str
    base: Path
    overrides: list
    analyze: bool
    runs: list = field(default_factory=list)
    source: Path | None = None


def _list_of_str(v, where):
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ConfigError(f"{where}: expected a list of strings \"section.key=value\"")
    return list(v)


def load_study(path, cli_overrides=()) -> Study:
    """Read and validate a study file; every run's configuration is resolved (base, study
    ``set``, run ``set``, ``cli_overrides``) and checked."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"cannot read study {str(path)!r}: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: malformed TOML: {e}") from None
    unknown = set(data) - {"study", "run"}
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) {sorted(unknown)}; expected [study] "
                          "and [[run]]")
    st = data.get("study", {})
    bad = set(st) - {"name", "base", "set", "analyze", "description"}
    if bad:
        raise ConfigError(f"{path}: unknown key(s) in [study]: {sorted(bad)}")
    if "base" not in st:
        raise ConfigError(f"{path}: [study] needs base = \"CONFIG.toml\"")
    base = (path.parent / st["base"]).resolve()
    if not base.is_file():
        raise ConfigError(f"{path}: study.base = {st['base']!r}: no such file ({base})")
    study = Study(name=str(st.get("name", path.stem)), base=base,
                  overrides=_list_of_str(st.get("set", []), "study.set"),
                  analyze=bool(st.get("analyze", True)), source=path)
    runs = data.get("run", [])
    if not isinstance(runs, list) or not runs:
        raise ConfigError(f"{path}: no [[run]] entries")
    seen = set()
    for k, r in enumerate(runs):
        where = f"{path}: run {k + 1}"
        bad = set(r) - {"name", "label", "set", "figures"}
        if bad:
            raise ConfigError(f"{where}: unknown key(s) {sorted(bad)}")
        name = r.get("name")
        if not isinstance(name, str) or not name or not all(
                c.isalnum() or c in "_-." for c in name) or name.startswith("."):
            raise ConfigError(f"{where}: name = {name!r}: expected a directory name "
                              "(letters, digits, _ - .)")
        if name in seen:
            raise ConfigError(f"{where}: run name {name!r} used twice")
        seen.add(name)
        label = str(r.get("label", name))
        figs = r.get("figures", [])
        if isinstance(figs, list):
            figs = {str(f): label for f in figs}
        elif isinstance(figs, dict):
            figs = {str(f): str(lab) for f, lab in figs.items()}
        else:
            raise ConfigError(f"{where}: figures: expected a list or a table")
        unknown = set(figs) - set(FIGURES)
        if unknown:
            raise ConfigError(f"{where}: figures {sorted(unknown)}: expected among "
                              f"{', '.join(FIGURES)}")
        sr = StudyRun(name, label, _list_of_str(r.get("set", []), f"{where} set"), figs)
        ov = study.overrides + sr.overrides + list(cli_overrides)
        try:
            sr.config = load_config(base, ov)
        except ConfigError as e:
            raise ConfigError(f"run {name!r}: {e}") from None
        sr.config_toml = sr.config.to_toml()
        study.runs.append(sr)
    return study


def config_differences(old_toml: str, new_toml: str):
    """[(section.key, old, new)] between two resolved configurations, ignoring
    ``IGNORED_KEYS``."""
    a, b = tomllib.loads(old_toml), tomllib.loads(new_toml)
    out = []
    for sec in sorted(set(a) | set(b)):
        sa, sb = a.get(sec, {}), b.get(sec, {})
        for k in sorted(set(sa) | set(sb)):
            if (sec, k) in IGNORED_KEYS:
                continue
            if sa.get(k) != sb.get(k):
                out.append((f"{sec}.{k}", sa.get(k), sb.get(k)))
    return out


def checkpoint_time(run_dir):
    """Simulation time of ``run_dir/checkpoint.h5`` (None if there is none or it is
    unreadable)."""
    p = Path(run_dir) / "checkpoint.h5"
    if not p.exists():
        return None
    try:
        with h5py.File(p, "r") as h:
            return float(h.attrs["t"])
    except (OSError, KeyError, ValueError):
        return None


def series_time(run_dir):
    """Last time in ``run_dir/series.csv`` (0 if there is none)."""
    p = Path(run_dir) / "series.csv"
    try:
        with open(p, "rb") as fh:
            fh.seek(max(0, p.stat().st_size - 4096))
            lines = fh.read().decode(errors="replace").strip().splitlines()
        return float(lines[-1].split(",")[0]) if len(lines) > 1 else 0.0
    except (OSError, ValueError, IndexError):
        return 0.0


def run_cost(cfg):
    """Relative cost of a run: N x N_ngb x number of steps (dt ~ H ~ 1/n) ~ n^(d+1) N_ngb t
    (d the dimension; particle_count's N for the thin cases)."""
    from .cases import particle_count
    n = cfg.case.n
    try:
        N = float(particle_count(cfg))
    except KeyError:                      # a snapshot start: its n stands for the lattice's
        N = float(n) ** cfg.case.dimension
    return (N * n * cfg.scheme.n_ngb / 128.0 * cfg.run.t_end / 20.0
            / 24.0 ** 4)


def machine_info():
    """A line on this machine for the report."""
    cpu = platform.processor() or ""
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.startswith("model name"):
                cpu = ln.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"host": platform.node(), "cpu": cpu, "cores": _cores(),
            "python": platform.python_version(), "platform": platform.platform()}


def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


class StudyRunner:
    """Plans, runs and records a study (see the module docstring)."""

    def __init__(self, study: Study, out: Path, jobs=1, force=False, redo=(),
                 progress_interval=30.0, stream=None, cli_overrides=(), only=()):
        self.study, self.out, self.jobs = study, Path(out), max(1, int(jobs))
        self.force, self.redo, self.only = force, set(redo), list(only)
        self.progress_interval = progress_interval
        self.stream = sys.stdout if stream is None else stream
        self.cli_overrides = list(cli_overrides)
        names = [r.name for r in study.runs]
        unknown = self.redo - set(names)
        if unknown:
            raise ConfigError(f"--redo {sorted(unknown)}: no such run in the study")
        matches = {p: [n for n in names if fnmatch.fnmatchcase(n, p)] for p in self.only}
        unmatched = [p for p, m in matches.items() if not m]
        if unmatched:
            raise ConfigError(f"--only {unmatched}: matches no run of the study "
                              f"({', '.join(names)})")
        #: the runs --only selects (all without it)
        self.selected = set().union(*matches.values()) if self.only else set(names)
        self.record = self._read_record()
        self.machine = machine_info()

    # ---------------------------------------------------------------- bookkeeping
    def _read_record(self):
        p = self.out / STUDY_FILE
        if p.exists():
            try:
                rec = json.loads(p.read_text())
                if isinstance(rec, dict) and isinstance(rec.get("runs"), dict):
                    return rec
            except (OSError, ValueError):
                pass
        return {"runs": {}}

    def _save(self):
        st = self.study
        self.record.update({
            "name": st.name, "source": str(st.source) if st.source else "",
            "base": str(st.base), "set": st.overrides, "cli_set": self.cli_overrides,
            "analyze": st.analyze, "machine": self.machine,
            "order": [r.name for r in st.runs],
            "definition": {r.name: {"label": r.label, "set": r.overrides,
                                    "figures": r.figures, "config": r.config_toml}
                           for r in st.runs}})
        write_text_atomic(self.out / STUDY_FILE, json.dumps(self.record, indent=1))

    def _add_wall(self, name, kind, t0):
        rec = self._status(name)
        rec["wall_" + kind] = rec.get("wall_" + kind, 0.0) + (time.perf_counter() - t0)
        return rec

    def _status(self, name):
        return self.record["runs"].setdefault(name, {"status": "pending", "wall_run": 0.0,
                                                     "wall_analyze": 0.0})

    # ---------------------------------------------------------------- planning
    def plan(self):
        """[(run, action, detail)] with action in done, analyze, resume, run, skip-failed,
        not-selected (outside --only)."""
        plan = []
        for r in self.study.runs:
            d = self.out / r.name
            rec = self._status(r.name)
            if r.name not in self.selected:
                plan.append((r, "not-selected", "not in --only"))
                continue
            t_end = r.config.run.t_end
            if r.name in self.redo or self.force or not (d / "config.toml").exists():
                plan.append((r, "run", ""))
                continue
            diffs = config_differences((d / "config.toml").read_text(), r.config_toml)
            t_ck = checkpoint_time(d)
            extend = [x for x in diffs if x[0] in ("run.t_end", "run.snapshot_times")]
            if [x for x in diffs if x not in extend]:
                raise ConfigError(
                    f"{d} holds a run with another configuration ("
                    + "; ".join(f"{k}: {a!r} there, {b!r} now" for k, a, b in diffs[:4])
                    + "); use --force to redo the study's runs, --redo "
                    f"{r.name} for this one, or another --output")
            if rec.get("status") == "failed":
                plan.append((r, "skip-failed", f"failed earlier (exit {rec.get('exit')}); "
                             f"see {d / LOG}; --redo {r.name} runs it again"))
            elif t_ck is not None and t_ck >= t_end * (1 - 1e-12):
                if self.study.analyze and not (d / "analysis" / "analysis.h5").exists():
                    plan.append((r, "analyze", ""))
                else:
                    plan.append((r, "done", ""))
            elif t_ck is not None:
                plan.append((r, "resume", f"from t = {t_ck:.4g}"))
            else:
                plan.append((r, "run", "restarted (no checkpoint)"))
        return plan

    # ---------------------------------------------------------------- execution
    def _commands(self, r, action):
        py = [sys.executable, "-m", "sphles.cli"]
        d = self.out / r.name
        ov = self.study.overrides + r.overrides + self.cli_overrides
        sets = [a for o in ov for a in ("--set", o)]
        cmds = []
        if action == "run":
            cmds.append(("run", py + ["run", str(self.study.base), "-o", str(d), "--force",
                                      "--no-plot"] + sets))
        elif action == "resume":
            times = "[" + ", ".join(repr(float(t)) for t in r.config.run.snapshot_times) + "]"
            cmds.append(("run", py + ["run", "--resume", str(d), "--no-plot", "--set",
                                      f"run.t_end={r.config.run.t_end!r}", "--set",
                                      f"run.snapshot_times={times}", "--set",
                                      f"run.max_steps={r.config.run.max_steps}"]))
        if self.study.analyze:
            cmds.append(("analyze", py + ["analyze", str(d)]))
        return cmds

    def run(self):
        """Execute the plan; returns the exit code (0 all done, 3 some run failed,
        130/143 interrupted)."""
        self.out.mkdir(parents=True, exist_ok=True)
        plan = self.plan()
        self._save()
        todo = [(r, a) for r, a, _ in plan if a in ("run", "resume", "analyze")]
        w = self.stream.write
        w(f"study {self.study.name}: {len(plan)} runs in {self.out} "
          f"({sum(a == 'done' for _, a, _ in plan)} done, {len(todo)} to do, "
          f"{sum(a == 'skip-failed' for _, a, _ in plan)} failed earlier"
          + (f", {sum(a == 'not-selected' for _, a, _ in plan)} not selected"
             if self.only else "") + "); "
          f"{self.jobs} at a time\n")
        for r, a, detail in plan:
            w(f"  {r.name:28s} {a:12s} {detail}\n")
        self.stream.flush()
        cost = {r.name: run_cost(r.config) for r in self.study.runs}
        frac0 = {r.name: self._fraction(r, a) for r, a in todo}
        total = sum(cost[r.name] * (1 - frac0[r.name]) for r, _ in todo)
        threads = max(1, _cores() // self.jobs)
        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
        queue = list(todo)
        active = {}                         # name -> (run, proc, kind, rest, t0, logfh)
        t_start, last_line = time.perf_counter(), -math.inf
        failed, interrupted = [], None

        def start(r, cmds):
            kind, cmd = cmds[0]
            log = open(self.out / r.name / LOG, "a")
            log.write(f"\n$ {' '.join(cmd)}\n")
            log.flush()
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                    start_new_session=True)
            active[r.name] = (r, proc, kind, cmds[1:], time.perf_counter(), log)
            self._status(r.name)["status"] = "running"
            self._save()
            w(f"study: start {r.name} ({kind})\n")
            self.stream.flush()

        def on_term(signum, frame):
            raise KeyboardInterrupt
        old_term = signal.signal(signal.SIGTERM, on_term)
        try:
            while queue or active:
                while queue and len(active) < self.jobs:
                    r, a = queue.pop(0)
                    (self.out / r.name).mkdir(parents=True, exist_ok=True)
                    start(r, self._commands(r, a))
                time.sleep(0.5)
                for name in list(active):
                    r, proc, kind, rest, t0, log = active[name]
                    rc = proc.poll()
                    if rc is None:
                        continue
                    log.close()
                    rec = self._add_wall(name, kind, t0)
                    del active[name]
                    if rc == 0 and rest:
                        start(r, rest)
                        continue
                    if rc == 0:
                        rec["status"] = "done"
                        rec.pop("exit", None)
                        w(f"study: {name} done (run {_hms(rec['wall_run'])}, analysis "
                          f"{_hms(rec['wall_analyze'])})\n")
                    else:
                        rec["status"] = "failed" if kind == "run" and rc == 3 else "error"
                        rec["exit"] = rc
                        failed.append(name)
                        w(f"study: {name} {kind} stopped with exit {rc}; see "
                          f"{self.out / name / LOG}\n")
                    rec["t"] = series_time(self.out / name)
                    self._save()
                    self.stream.flush()
                now = time.perf_counter()
                if now - last_line >= self.progress_interval and (active or queue):
                    last_line = now
                    w(self._progress_line(todo, cost, frac0, total, now - t_start, active))
                    self.stream.flush()
        except KeyboardInterrupt:
            interrupted = signal.SIGINT
        finally:
            signal.signal(signal.SIGTERM, old_term)
        if interrupted is not None:
            for name, (r, proc, kind, rest, t0, log) in active.items():
                proc.send_signal(signal.SIGTERM)     # the run checkpoints and exits 143
            for name, (r, proc, kind, rest, t0, log) in active.items():
                try:
                    proc.wait(timeout=120)
                except subprocess.TimeoutExpired:
                    proc.kill()
                log.close()
                self._add_wall(name, kind, t0)["status"] = "interrupted"
            self._save()
            w(f"study: interrupted; run `sphles study` again to continue\n")
            return 130
        w(f"study {self.study.name}: finished in {_hms(time.perf_counter() - t_start)}"
          + (f"; failed: {', '.join(failed)}" if failed else "") + "\n")
        return 3 if failed or any(a == "skip-failed" for _, a, _ in plan) else 0

    def _fraction(self, r, action):
        """Fraction of run r already done when it starts: its checkpoint's time over t_end
        for a resume, none for a (re)start, even where a series of an earlier attempt
        without checkpoint is left in the directory, all of it for an analysis."""
        if action == "analyze":
            return 1.0
        if action == "resume":
            return min(1.0, (checkpoint_time(self.out / r.name) or 0.0) / r.config.run.t_end)
        return 0.0

    def _progress_line(self, todo, cost, frac0, total, wall, active):
        done = 0.0
        for r, _ in todo:
            rec = self._status(r.name)
            f = 1.0 if rec.get("status") in ("done", "failed", "error") else \
                min(1.0, series_time(self.out / r.name) / r.config.run.t_end)
            done += cost[r.name] * max(0.0, f - frac0[r.name])
        eta = wall * (total - done) / done if done > 0 else math.nan
        finished = sum(self._status(r.name).get("status") in ("done", "failed", "error")
                       for r, _ in todo)
        running = ", ".join(
            f"{n} t = {series_time(self.out / n):.3g}/{a[0].config.run.t_end:g}"
            if a[2] == "run" else f"{n} analysis" for n, a in active.items())
        return (f"study: {finished}/{len(todo)} runs done, {total and done / total:.0%} of "
                f"the work; running {running or '-'}; wall {_hms(wall)}, ETA {_hms(eta)}\n")


def main_study(args):
    """``sphles study`` (see build_parser in cli.py): (exit code, study directory to report
    on, or None).  The report itself is drawn by the caller (cli._cmd_study), so that this
    module does not import the report module, which imports it."""
    if args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}: expected at least 1")
    study = load_study(args.study, args.set or [])
    out = Path(args.output or Path("runs") / "studies" / study.name)
    runner = StudyRunner(study, out, jobs=args.jobs, force=args.force, redo=args.redo or (),
                         progress_interval=args.progress_interval,
                         cli_overrides=args.set or [], only=args.only or ())
    if args.dry_run:
        print(f"study {study.name}: base {study.base}; output {out}")
        for r, a, detail in runner.plan():
            print(f"{r.name:28s} {a:12s} {detail}")
            print(f"    sphles run {study.base} -o {out / r.name} " + " ".join(
                f"--set '{o}'" for o in study.overrides + r.overrides + (args.set or [])))
        return 0, None
    rc = runner.run()
    return rc, (out if not args.no_report and rc != 130 else None)
