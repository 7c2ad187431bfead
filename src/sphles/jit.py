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

#: SPHLES_JIT_CACHE=0 compiles without the on-disk cache (for ``inspect_asm``,
#: ``parallel_diagnostics`` and the like, which cached code does not support).
CACHE = os.environ.get("SPHLES_JIT_CACHE", "1") != "0"

#: LLVM fast-math flags allowed everywhere.
FASTMATH = {"nsz", "arcp", "afn"}


def physics(fn):
    """Compile a pure physics function (scalars/tuples in, scalars/tuples out)."""
    d = numba.njit(cache=CACHE, fastmath=FASTMATH, error_model="numpy")(fn)
    _PHYSICS[fn] = d
    return d


def loop(fn=None, *, parallel=True):
    """Compile a backend loop (``prange`` over particles when ``parallel``)."""
    def wrap(f):
        return numba.njit(cache=CACHE, fastmath=FASTMATH, parallel=parallel,
                          error_model="numpy")(f)
    return wrap(fn) if fn is not None else wrap


# -- precision variants ---------------------------------------------------------------------
# A float literal (0.5), a float module constant (KAPPA_MAX, math.pi) or a float64 record
# field is float64 in numba, and float32 * float64 is float64: without help a float32 build
# computes in float64.  For a float32 build (the CUDA backend's run.precision = "float32")
# each physics function and kernel is compiled from its own source with every float constant
# cast to the run's type, and every call to another physics function directed to that
# function's variant.  The float64 build compiles the source as written, so its results do
# not change.  float(n) of an int means "n as a real of the run's type" (float32 there).
# Accumulators that must stay float64 say so explicitly (np.float64(x), a float64 array),
# which the transform leaves alone.
import ast as _ast
import inspect as _inspect
import math as _math
import textwrap as _textwrap

#: py_func -> dispatcher of every function compiled with :func:`physics`.
_PHYSICS = {}
#: (function, type name) -> variant (a dispatcher for physics functions, a plain Python
#: function for kernels).
_VARIANTS = {}
_MATH_FLOATS = {"pi", "e", "tau", "inf", "nan"}


class _RealConstants(_ast.NodeTransformer):
    """Wrap float constants in ``_real_(...)``; rename calls of physics functions."""

    def __init__(self, namespace, rename):
        self.ns = namespace
        self.rename = rename

    def _cast(self, node):
        return _ast.copy_location(_ast.Call(_ast.Name("_real_", _ast.Load()), [node], []),
                                  node)

    def visit_Constant(self, node):
        if isinstance(node.value, float):
            return self._cast(node)
        return node

    def visit_Call(self, node):
        # float(x): "x in the run's real type" (an int or a float64 made a real)
        if isinstance(node.func, _ast.Name) and node.func.id == "float":
            node.func = _ast.copy_location(_ast.Name("_real_", _ast.Load()), node.func)
        return self.generic_visit(node)

    def visit_Name(self, node):
        if isinstance(node.ctx, _ast.Load):
            if node.id in self.rename:
                return _ast.copy_location(_ast.Name(self.rename[node.id], _ast.Load()), node)
            if isinstance(self.ns.get(node.id), float):
                return self._cast(node)
        return node

    def visit_Attribute(self, node):
        if (isinstance(node.value, _ast.Name) and self.ns.get(node.value.id) is _math
                and node.attr in _MATH_FLOATS):
            return self._cast(node)
        return self.generic_visit(node)


def _physics_callee(value):
    return getattr(value, "py_func", None) in _PHYSICS


def real_source_variant(fn, real, extra=None):
    """A plain Python function: ``fn`` recompiled from its source with float constants of
    type ``real`` (a numba type, e.g. ``numba.float32``) and physics calls directed to their
    variants.  ``extra``: names to resolve in place of ``fn``'s globals/closure (a factory's
    closure variables)."""
    ns = dict(fn.__globals__)
    if fn.__closure__:
        ns.update(zip(fn.__code__.co_freevars, (c.cell_contents for c in fn.__closure__)))
    ns.update(extra or {})
    tree = _ast.parse(_textwrap.dedent(_inspect.getsource(fn)))
    fdef = tree.body[0]
    used = {n.id for n in _ast.walk(fdef) if isinstance(n, _ast.Name)}
    rename = {}
    for name in sorted(used):
        if _physics_callee(ns.get(name)):
            alias = f"_real_{name}"
            rename[name] = alias
            ns[alias] = real_variant(ns[name], real)
    fdef.decorator_list = []
    tree = _ast.fix_missing_locations(_RealConstants(ns, rename).visit(tree))
    # a name of its own: numba's on-disk cache indexes a function by file and name
    fdef.name = f"{fdef.name}__{real}"
    ns["_real_"] = real
    exec(compile(tree, _inspect.getsourcefile(fn), "exec"), ns)
    return ns[fdef.name]


def real_variant(fn, real):
    """The variant of a physics function (a dispatcher) for particle data of numba type
    ``real``: ``fn`` itself for float64."""
    if real == numba.float64:
        return fn
    key = (fn.py_func, str(real))
    v = _VARIANTS.get(key)
    if v is None:
        v = numba.njit(cache=CACHE, fastmath=FASTMATH, error_model="numpy")(
            real_source_variant(fn.py_func, real))
        _VARIANTS[key] = v
    return v
