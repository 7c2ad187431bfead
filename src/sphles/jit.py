"""Compilation policy shared by all modules.

Physics functions are plain Python functions on scalars and tuples, compiled with
:func:`physics` (numba ``njit``) so that CPU loops can call them and numba-cuda device code
can compile the same Python source.  Loops in ``backends/`` use :func:`loop`.

``fastmath`` is restricted to flags that keep NaN/inf semantics (the Riemann solver's
fallbacks and the run's failure checks rely on ``isfinite``) and that keep each operation's
rounding independent of the order of its operands: no 'contract' (FMA) and no 'reassoc', so
a formula symmetric in particles i and j gives bit-for-bit (anti)symmetric results.
"""
import hashlib
import os
from pathlib import Path

import numba


#: Host-only modules (command line, orchestration, figures): no compiled function reaches
#: them, so editing them keeps the compiled cache.
HOST_ONLY = {"cli.py", "study.py", "report.py", "runner.py", "plots.py", "analysis_plots.py",
             "reference.py", "diagnostics/analyze.py", "io/yt_dataset.py", "parallel.py",
             "backends/distributed.py", "backends/distributed_cuda.py", "io/gather.py"}


def _source_hash():
    """Hash of the package's source files (but ``HOST_ONLY``): numba's on-disk cache only
    checks the file of the cached function itself, so a change in a physics function would
    otherwise leave stale machine code in the loops that call it."""
    h = hashlib.sha1()
    root = Path(__file__).resolve().parent
    for p in sorted(root.rglob("*.py")):
        if p.relative_to(root).as_posix() in HOST_ONLY:
            continue
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):
    _base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    numba.config.CACHE_DIR = str(_base / "sphles" / f"numba-{_source_hash()}")

#: LLVM fast-math flags allowed everywhere.
FASTMATH = {"nsz", "arcp", "afn"}


def physics(fn):
    """Compile a pure physics function (scalars/tuples in, scalars/tuples out)."""
    return numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy")(fn)


def loop(fn=None, *, parallel=True):
    """Compile a backend loop (``prange`` over particles when ``parallel``)."""
    def wrap(f):
        return numba.njit(cache=True, fastmath=FASTMATH, parallel=parallel,
                          error_model="numpy")(f)
    return wrap(fn) if fn is not None else wrap
