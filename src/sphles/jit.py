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
             "backends/distributed.py", "backends/distributed_cuda.py", "io/gather.py",
             "relaxation.py"}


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


def _log_compilations(path):
    """Append a line per outermost numba compilation to ``path``: seconds, process id,
    function and the pytest test that ran it (PYTEST_CURRENT_TEST, which subprocesses
    inherit): where a cold cache's time goes (docs/performance.md, the test suite)."""
    import time
    from numba.core import event

    class Log(event.Listener):
        depth = 0

        def on_start(self, ev):
            if self.depth == 0:
                self.t0 = time.perf_counter()
            self.depth += 1

        def on_end(self, ev):
            self.depth -= 1
            if self.depth == 0:
                name = ev.data["dispatcher"].py_func.__qualname__
                test = os.environ.get("PYTEST_CURRENT_TEST", "-").split(" ")[0]
                with open(path, "a") as f:
                    f.write(f"{time.perf_counter() - self.t0:.3f}\t{os.getpid()}\t{name}\t"
                            f"{test}\n")

    event.register("numba:compile", Log())


if os.environ.get("SPHLES_COMPILE_LOG"):
    _log_compilations(os.environ["SPHLES_COMPILE_LOG"])


#: SPHLES_JIT_CACHE=0 compiles without the on-disk cache (for ``inspect_asm``,
#: ``parallel_diagnostics`` and the like, which cached code does not support).
CACHE = os.environ.get("SPHLES_JIT_CACHE", "1") != "0"

#: LLVM fast-math flags allowed everywhere.
FASTMATH = {"nsz", "arcp", "afn"}


def physics(fn=None, *, inline="never", cache=True):
    """Compile a pure physics function (scalars/tuples in, scalars/tuples out).

    ``inline="always"`` merges the function into its callers at numba's IR level (and in
    its variants, :func:`real_variant`): LLVM keeps a large callee out of line, and a call
    passes every tuple element through the stack (the pair flux: ~80 scalars per pair).
    numba cannot inline a call with more than 30 arguments (CPython >= 3.11 compiles such
    a call as f(*args), which numba's inliner refuses): an inlined function takes at most
    30 parameters (pass the scheme's record, not its fields).  ``cache=False``: never kept
    in numba's on-disk cache (a function generated around a plugin's code, which the
    cache directory's source hash does not cover)."""
    def wrap(f):
        d = numba.njit(cache=CACHE and cache, fastmath=FASTMATH, error_model="numpy",
                       inline=inline)(f)
        _PHYSICS[f] = d
        return d
    return wrap(fn) if fn is not None else wrap


def loop(fn=None, *, parallel=True):
    """Compile a backend loop (``prange`` over particles when ``parallel``)."""
    def wrap(f):
        _LOOPS[f] = parallel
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
#: py_func -> the ``parallel`` flag of every loop compiled with :func:`loop`.
_LOOPS = {}
#: (function, type name, constants) -> variant (a dispatcher for physics functions and loops,
#: a plain Python function for kernels).
_VARIANTS = {}
_MATH_FLOATS = {"pi", "e", "tau", "inf", "nan"}


class _Variant(_ast.NodeTransformer):
    """Wrap float constants in ``_real_(...)`` (unless ``real`` is None: the float64 build);
    replace the parameters named in ``consts`` ("name") and the attributes of record
    parameters ("record.attr") by their values; direct calls of physics functions to their
    variants, with the constants that reach their parameters."""

    def __init__(self, namespace, real, consts, params):
        self.ns = namespace
        self.real = real
        self.params = params
        self.scalars = {k: v for k, v in consts.items() if "." not in k}
        self.records = {}
        for k, v in consts.items():
            if "." in k:
                rec, attr = k.split(".", 1)
                self.records.setdefault(rec, {})[attr] = v
        self.aliases = {}

    def _cast(self, node):
        if self.real is None:
            return node
        return _ast.copy_location(_ast.Call(_ast.Name("_real_", _ast.Load()), [node], []),
                                  node)

    def _const(self, value, node):
        c = _ast.copy_location(_ast.Constant(value), node)
        if isinstance(value, float):
            c = self._cast(c)           # a real of the run's type
        c.sphles_specialised = True     # propagated into the callee it is passed to
        c.sphles_value = value
        return c

    def _alias(self, name, consts):
        key = (name, consts)
        if key not in self.aliases:
            alias = f"_v{len(self.aliases)}_{name}"
            self.aliases[key] = alias
            self.ns[alias] = real_variant(self.ns[name], self.real or numba.float64, consts)
        return self.aliases[key]

    def _passed(self, param, a):
        """Constants of the callee's parameter ``param`` given the argument node ``a``."""
        if getattr(a, "sphles_specialised", False):
            return [(param, a.sphles_value)]
        if isinstance(a, _ast.Name) and a.id in self.records and a.id in self.params:
            return [(f"{param}.{k}", v) for k, v in self.records[a.id].items()]
        return []

    def visit_Constant(self, node):
        if isinstance(node.value, float):
            return self._cast(node)
        return node

    def visit_Call(self, node):
        node.args = [self.visit(a) for a in node.args]
        node.keywords = [self.visit(k) for k in node.keywords]
        f = node.func
        if isinstance(f, _ast.Name) and _physics_callee(self.ns.get(f.id)):
            given = [c for q, a in _bound_arguments(node, self.ns[f.id])
                     for c in self._passed(q, a)]
            node.func = _ast.copy_location(
                _ast.Name(self._alias(f.id, tuple(sorted(given))), _ast.Load()), f)
            return node
        # float(x): "x in the run's real type" (an int or a float64 made a real)
        if isinstance(f, _ast.Name) and f.id == "float" and self.real is not None:
            node.func = _ast.copy_location(_ast.Name("_real_", _ast.Load()), f)
            return node
        node.func = self.visit(f)
        return node

    def visit_Name(self, node):
        if isinstance(node.ctx, _ast.Load):
            if node.id in self.scalars and node.id in self.params:
                return self._const(self.scalars[node.id], node)
            if node.id in self.ns.get(SPECIALISED_GLOBALS, ()):
                return self._const(self.ns[node.id], node)
            if _physics_callee(self.ns.get(node.id)):
                return _ast.copy_location(_ast.Name(self._alias(node.id, ()), _ast.Load()),
                                          node)
            if isinstance(self.ns.get(node.id), float):
                return self._cast(node)
        return node

    def visit_Attribute(self, node):
        v = node.value
        if isinstance(v, _ast.Name):
            if (v.id in self.records and v.id in self.params
                    and node.attr in self.records[v.id] and isinstance(node.ctx, _ast.Load)):
                return self._const(self.records[v.id][node.attr], node)
            if self.ns.get(v.id) is _math and node.attr in _MATH_FLOATS:
                return self._cast(node)
        return self.generic_visit(node)


def _source(fn):
    """The source of ``fn``: its file's lines, or the text it was defined from
    (:func:`define`)."""
    text = getattr(fn, "_sphles_source", None)
    return text if text is not None else _textwrap.dedent(_inspect.getsource(fn))


def define(source, name, namespace, filename):
    """The plain Python function ``name`` defined by the text ``source``, its globals
    ``namespace`` (a copy is used), compiled under ``filename`` (the module that generates
    it: numba's on-disk cache locates a function by its file); its source is kept, so that
    :func:`source_variant` can make its precision and configuration variants.  Loops and
    kernels stamped out per pass (backends) and per-model functions (sfs) are defined
    this way."""
    ns = dict(namespace)
    exec(compile(source, filename, "exec"), ns)
    fn = ns[name]
    fn._sphles_source = source
    return fn


#: A generated function's global of this name lists the globals that its variants treat as
#: specialised constants (propagated into the physics functions they are passed to, as a
#: substituted parameter is): a stamped-out kernel's kernel id.
SPECIALISED_GLOBALS = "_sphles_specialised_globals"


def _physics_callee(value):
    return getattr(value, "py_func", None) in _PHYSICS


def _namespace(fn):
    """The names ``fn``'s body resolves: its globals and its closure variables."""
    ns = dict(fn.__globals__)
    if fn.__closure__:
        ns.update(zip(fn.__code__.co_freevars, (c.cell_contents for c in fn.__closure__)))
    return ns


def _bound_arguments(call, callee):
    """(parameter name, argument node) of each argument of the Call node ``call`` to the
    physics function ``callee`` (a dispatcher), positional and keyword."""
    names = list(_inspect.signature(callee.py_func).parameters)
    return ([(names[k], a) for k, a in enumerate(call.args) if k < len(names)]
            + [(kw.arg, kw.value) for kw in call.keywords])


def _name_part(value):
    """A constant as part of an identifier (1.5 -> 1p5, -2 -> m2)."""
    return repr(value).replace(".", "p").replace("-", "m").replace("+", "")


def source_variant(fn, real=None, consts=(), extra=None):
    """A plain Python function: ``fn`` recompiled from its source with float constants of
    type ``real`` (a numba type, e.g. ``numba.float32``; None or float64: as written), the
    constants ``consts`` ((key, value) pairs: key "name" a parameter, "record.attr" an
    attribute of the parameter ``record``, e.g. "prm.frame") in place of what they name,
    and physics calls directed to their variants: of the same type, with the constants that
    reach their parameters (a substituted value passed on, or the record passed on whole).
    ``extra``: names to resolve in place of ``fn``'s globals/closure (a factory's closure
    variables).

    The constants are configuration switches (frame, Riemann solver, kernel id, ...): as
    compile-time constants their branches fold away, so the pair functions of one
    configuration are the code that configuration runs and nothing else."""
    if real == numba.float64:
        real = None
    consts = dict(consts)
    ns = _namespace(fn)
    ns.update(extra or {})
    tree = _ast.parse(_source(fn))
    fdef = tree.body[0]
    a = fdef.args
    params = {p.arg for p in a.posonlyargs + a.args + a.kwonlyargs}
    stored = {n.id for n in _ast.walk(fdef) if isinstance(n, _ast.Name)
              and isinstance(n.ctx, _ast.Store)}
    named = {k.split(".", 1)[0] for k in consts} & params
    if stored & named:
        raise ValueError(f"{fn.__name__}: a specialised parameter is assigned to: "
                         f"{sorted(stored & named)}")
    fdef.decorator_list = []
    tree = _ast.fix_missing_locations(_Variant(ns, real, consts, params).visit(tree))
    # a name of its own: numba's on-disk cache indexes a function by file and name
    fdef.name = f"{fdef.name}__{real or 'float64'}" + "".join(
        f"__{k.replace('.', '_')}{_name_part(v)}" for k, v in sorted(consts.items()))
    ns["_real_"] = real
    exec(compile(tree, fn.__code__.co_filename, "exec"), ns)
    out = ns[fdef.name]
    if hasattr(fn, "_sphles_source"):
        out._sphles_source = _ast.unparse(tree)
    return out


_RECORD_USES = {}


def record_uses(fn, record):
    """The attributes of ``fn``'s parameter ``record`` that ``fn`` reads, itself or in the
    physics functions it passes the record to (a set; ``fn`` a plain Python function)."""
    key = (fn, record)
    if key in _RECORD_USES:
        return _RECORD_USES[key]
    _RECORD_USES[key] = set()               # a recursion sees nothing more
    ns = _namespace(fn)
    uses = set()
    for node in _ast.walk(_ast.parse(_source(fn))):
        if (isinstance(node, _ast.Attribute) and isinstance(node.value, _ast.Name)
                and node.value.id == record):
            uses.add(node.attr)
        elif (isinstance(node, _ast.Call) and isinstance(node.func, _ast.Name)
              and _physics_callee(ns.get(node.func.id))):
            callee = ns[node.func.id]
            for q, a in _bound_arguments(node, callee):
                if isinstance(a, _ast.Name) and a.id == record:
                    uses |= record_uses(callee.py_func, q)
    _RECORD_USES[key] = uses
    return uses


def used_constants(fn, consts):
    """``consts`` less the record attributes ``fn`` never reads (see :func:`record_uses`):
    a loop that reads only ``prm.kid`` has one variant per kernel, not one per
    configuration."""
    out = []
    for k, v in consts:
        if "." in k:
            rec, attr = k.split(".", 1)
            if attr not in record_uses(fn, rec):
                continue
        out.append((k, v))
    return tuple(sorted(out))


def real_variant(fn, real, consts=(), inline=None):
    """The variant of a physics function or loop (a dispatcher) for particle data of numba
    type ``real`` and the configuration constants ``consts`` ((name, value) pairs, see
    :func:`source_variant`; those it never reads are dropped): ``fn`` itself for float64
    without constants.  ``inline``: numba's inline option of the variant in place of
    ``fn``'s ("always": merged into its caller, e.g. a particle pass's update into the
    loop over particles that calls it once per particle)."""
    consts = used_constants(fn.py_func, consts)
    own = fn.targetoptions.get("inline", "never")
    inline = own if inline is None else inline
    if real == numba.float64 and not consts and inline == own:
        return fn
    key = (fn.py_func, str(real), consts, inline)
    v = _VARIANTS.get(key)
    if v is None:
        # a loop's parallel flag, a physics function's inline option (jit.physics)
        v = numba.njit(cache=CACHE, fastmath=FASTMATH, error_model="numpy",
                       parallel=bool(_LOOPS.get(fn.py_func)), inline=inline)(
            source_variant(fn.py_func, real, consts))
        _VARIANTS[key] = v
    return v
