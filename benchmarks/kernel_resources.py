"""Registers, spills and float64 arithmetic of every CUDA kernel, without a GPU.

    python benchmarks/kernel_resources.py [--cc 9.0] [--json out.json] [--kernels forces ...]

Each kernel of ``sphles.backends.cuda`` (the engine's grid, gather, integrator and reduction
kernels; the kernel of every pass of both schemes and of the SFS models' eddy-viscosity
pass, each its shape's kernel stamped out for the pass) is lowered to PTX through NVVM
(numba-cuda) for both
precisions and assembled with ``ptxas -v`` (shipped by the ``[cuda]`` extra's
nvidia-cuda-nvcc); printed per kernel and precision: registers per thread, spill stores and
loads (bytes), the stack frame, and the float32 build's float64 and float32 arithmetic
instructions in the PTX (add/sub/mul/div/fma/sqrt/min/max/abs/neg/rcp/setp, conversions
excluded), so that a float32 build that computes in float64 shows.  The budget that
tests/test_kernel_resources.py holds the kernels to is ``KERNEL_BUDGET`` there.

A run compiles its kernels with its configuration's switches (WCMFM: kernel, frame, Riemann
solver, viscous limiter and average, ``SWITCHES`` of schemes/wcmfm/scheme.py; delta+-SPH:
its operators) as constants; measured are the kernels of the default configuration, of the
one ``--set`` names (``--set scheme.frame=eulerian``), or with ``--generic`` the kernels with
every code path (no run compiles those).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: PTX arithmetic opcodes counted as floating-point work.
FLOAT_OPS = ("add", "sub", "mul", "div", "fma", "sqrt", "min", "max", "abs", "neg", "rcp",
             "setp", "mad", "rsqrt", "ex2", "lg2", "sin", "cos")
_OP = re.compile(r"^\s*(?:@!?%p\d+\s+)?(" + "|".join(FLOAT_OPS) + r")(?:\.[a-z0-9]+)*\.(f32|f64)\b",
                 re.M)


def ptxas_path():
    """ptxas of the nvidia-cuda-nvcc wheel, else the one on PATH; None if neither."""
    try:
        import nvidia.cuda_nvcc as nv                      # the [cuda] extra
        for base in list(getattr(nv, "__path__", [])):
            p = Path(base) / "bin" / "ptxas"
            if p.exists():
                return str(p)
    except ImportError:
        pass
    return shutil.which("ptxas")


def float_ops(ptx):
    """(float64, float32) arithmetic instruction counts of a PTX text."""
    n64 = n32 = 0
    for _, kind in _OP.findall(ptx):
        if kind == "f64":
            n64 += 1
        else:
            n32 += 1
    return n64, n32


def ptxas_resources(ptx, cc, ptxas):
    """{'registers', 'spill_stores', 'spill_loads', 'stack'} of the first entry in ``ptx``."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "k.ptx"
        src.write_text(ptx)
        r = subprocess.run([ptxas, "-v", f"-arch=sm_{cc[0]}{cc[1]}", str(src), "-o",
                            str(Path(tmp) / "k.cubin")], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"ptxas failed: {r.stderr[-2000:]}")
    out = r.stderr + r.stdout
    regs = re.search(r"Used (\d+) registers", out)
    spill = re.search(r"(\d+) bytes spill stores, (\d+) bytes spill loads", out)
    stack = re.search(r"(\d+) bytes stack frame", out)
    return {"registers": int(regs.group(1)) if regs else 0,
            "spill_stores": int(spill.group(1)) if spill else 0,
            "spill_loads": int(spill.group(2)) if spill else 0,
            "stack": int(stack.group(1)) if stack else 0}


def engine_ptx(params, real, cc=(9, 0), names=None):
    """PTX of every kernel of ``backends.cuda.KERNELS`` (or of those in ``names``) for
    particle data of type ``real``, the reduction's record of type ``params``'.  Returns
    {name: ptx}."""
    import numba
    import numpy as np
    from numba import cuda
    from sphles.backends import cuda as cb
    out = {}
    prm = numba.typeof(cb.real_params(params, np.dtype(real).type))
    for name, (fn, kinds) in cb.KERNELS.items():
        if not names or name in names:
            out[name], _ = cuda.compile_ptx(cb.kernel_source(fn, real),
                                            cb.signature(kinds, real, prm), cc=cc)
    return out


def pass_ptx(passes, scheme, params, real, cc=(9, 0), names=None, switches=None):
    """PTX of the kernels of ``passes`` (a scheme's, or an SFS model's) with the fields of
    ``scheme``, for particle data of type ``real`` and the parameter record ``params``;
    ``switches``: the record's constants compiled in (None: those a run of ``params``
    compiles, ``scheme.switch_values``; (): none, the generic kernels).  Returns {name: ptx}
    by ``names`` (pass -> kernel name; default '<scheme>.<pass>')."""
    from numba import cuda
    from sphles.backends import cuda as cb
    fields = {fd.name: fd for fd in scheme.fields}
    if switches is None:
        switches = scheme.switch_values(params)
    out = {}
    for p in passes:
        name = (names or {}).get(p.name, f"{scheme.name}.{p.name}")
        fn = cb.kernel_source(cb.pass_kernel(p, params.kid), real, switches)
        out[name], _ = cuda.compile_ptx(fn, cb.pass_signature(p, fields, params, real), cc=cc)
    return out


def scheme_params(method, overrides=()):
    """(scheme, parameter record) of ``[scheme] method`` in the default configuration with
    ``overrides`` where they make one for that method, else in its default configuration
    (the switches of the record compile into the scheme's kernels)."""
    from sphles import load_config
    from sphles.config import ConfigError
    from sphles.schemes import get_scheme
    sc = get_scheme(method)
    try:
        cfg = load_config(None, [f'scheme.method="{method}"'] + list(overrides))
    except ConfigError:
        cfg = load_config(None, [f'scheme.method="{method}"'])
    return sc, sc.make_params(cfg, None)


def compile_all(cc=(9, 0), names=None, models=("sigma",), generic=False, overrides=()):
    """{(kernel, precision): PTX} for the engine's kernels, every pass of both schemes
    ('<scheme>.<pass>') and the eddy-viscosity pass of the named SFS models
    ('eddy_viscosity[<function>]'); the schemes' switches those of the default
    configuration with ``overrides`` (``generic``: none, every code path)."""
    os.environ["NUMBA_ENABLE_CUDASIM"] = "0"
    import numpy as np
    import numba.cuda.dispatcher as dispatcher

    class StandInDevice:          # nested device functions ask for the current device's cc
        compute_capability = cc

    dispatcher.get_current_device = lambda: StandInDevice()
    from sphles.sfs import eddy_viscosity_pass, get_model
    wc, prm = scheme_params("wcmfm", overrides)
    dp, prm_dp = scheme_params("delta_plus_sph", overrides)
    sw = () if generic else None
    sfs = [eddy_viscosity_pass(get_model(m).function) if get_model(m).function is not None
           else None for m in models]
    def wanted(scheme, passes):
        return [p for p in passes if not names or f"{scheme.name}.{p.name}" in names]
    out = {}
    for real in (np.float64, np.float32):
        prec = np.dtype(real).name
        ptx = engine_ptx(prm, real, cc=cc, names=names)
        ptx.update(pass_ptx(wanted(wc, wc.passes), wc, prm, real, cc=cc, switches=sw))
        ptx.update(pass_ptx(wanted(dp, dp.passes), dp, prm_dp, real, cc=cc, switches=sw))
        for m, p in zip(models, sfs):
            if p is None:
                continue
            name = f"eddy_viscosity[{get_model(m).function.__name__}]"
            if not names or name in names:
                ptx.update(pass_ptx([p], wc, prm, real, cc=cc, names={p.name: name},
                                    switches=sw))
        for m in models:             # a model's own passes: '<model>.<pass>'
            model = get_model(m)
            if not model.passes:
                continue
            sc, sp = (dp, prm_dp) if model.schemes == ("delta_plus_sph",) else (wc, prm)
            sc = dataclasses.replace(sc, fields=sc.fields + tuple(
                f for f in model.fields if not sc.has_field(f.name)))
            own = {q.name: f"{m}.{q.name}" for q in model.passes}
            ptx.update(pass_ptx([q for q in model.passes if not names or own[q.name] in names],
                                sc, sp, real, cc=cc, names=own, switches=sw))
        out.update({(k, prec): v for k, v in ptx.items()})
    return out


def measure(cc=(9, 0), names=None, models=("sigma",), generic=False, overrides=()):
    """Rows {kernel, precision, registers, spill_stores, spill_loads, stack, f64_ops,
    f32_ops} for every kernel and precision (``generic``, ``overrides``: see
    :func:`compile_all`)."""
    ptxas = ptxas_path()
    if ptxas is None:
        raise RuntimeError("no ptxas: pip install -e '.[cuda]' (nvidia-cuda-nvcc ships it)")
    rows = []
    for (k, prec), ptx in compile_all(cc, names, models, generic, overrides).items():
        row = {"kernel": k, "precision": prec}
        row.update(ptxas_resources(ptx, cc, ptxas))
        row["f64_ops"], row["f32_ops"] = float_ops(ptx)
        rows.append(row)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cc", default="9.0", help="compute capability (default 9.0: H100)")
    p.add_argument("--kernels", nargs="*", help="only these kernels (default: all)")
    p.add_argument("--json", help="also write the rows to this JSON file")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="the kernels of the default configuration with this override "
                        "(repeatable)")
    p.add_argument("--generic", action="store_true",
                   help="the generic kernels (every code path, no switch a constant)")
    p.add_argument("--all-models", action="store_true",
                   help="the kernels of every built-in SFS model (default: sigma's)")
    a = p.parse_args(argv)
    cc = tuple(int(c) for c in a.cc.split("."))
    models = (("sigma", "smagorinsky", "wale", "vreman", "high_pass_sigma", "noise_drag",
               "lagrangian_dynamic", "delta_les") if a.all_models else ("sigma",))
    rows = measure(cc, a.kernels, models, a.generic, a.set)
    print(f"sm_{cc[0]}{cc[1]}: registers / spill stores+loads (bytes) / stack; "
          "float32 build: f64 and f32 ops in the PTX")
    for method in ("wcmfm", "delta_plus_sph"):
        sc, prm = scheme_params(method, a.set)
        sw = () if a.generic else sc.switch_values(prm)
        print(f"{method} switches: " + (", ".join(f"{k} = {v}" for k, v in sw)
                                        or "none (generic)"))
    print(f"{'kernel':28s} {'float64':>20s} {'float32':>20s} {'f32 build f64/f32 ops':>22s}")
    by = {(r["kernel"], r["precision"]): r for r in rows}
    for k in dict.fromkeys(r["kernel"] for r in rows):
        cells = []
        for prec in ("float64", "float32"):
            r = by[(k, prec)]
            cells.append(f"{r['registers']:3d} / {r['spill_stores']}+{r['spill_loads']} / "
                         f"{r['stack']}")
        r32 = by[(k, "float32")]
        tot = r32["f64_ops"] + r32["f32_ops"]
        share = f"{r32['f64_ops']}/{r32['f32_ops']} ({100 * r32['f64_ops'] / tot:.0f} %)" \
            if tot else "-"
        print(f"{k:28s} {cells[0]:>20s} {cells[1]:>20s} {share:>22s}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
