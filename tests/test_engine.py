"""The pass engine (sphles.engine, docs/extending.md): a pass of each pair shape written once
runs on every backend through the one loop of its shape, against a brute-force evaluation;
and the layering the engine stands for: no import circle in the package, backends that
import nothing from a scheme and name no scheme or pass."""
import ast
import math
from pathlib import Path

import numba
import numpy as np
import pytest

from sphles import load_config
from sphles.engine import ANTISYMMETRIC, GATHER, Pass
from sphles.integrate import Simulation
from sphles.jit import physics

SRC = Path(__file__).resolve().parents[1] / "src" / "sphles"


# -- a pass of each pair shape, written as a user would (the fields of delta+-SPH) ------------
@physics
def pull_side(ins, k, prm):
    x, H = ins
    return (H[k],)


@physics
def pull_init(ins, i, Si, prm):
    return 0.0, 0.0, 0.0, 0.0, 0.0


@physics
def pull_pair(dx, dy, dz, r2, Sa, Sb, prm, kid):
    """a's share: x_ab r_ab (a 'flux': b receives its negative, x_ba r_ab), r_ab (a sum b
    shares) and r_ab (a maximum)."""
    r = math.sqrt(r2)
    return dx * r, dy * r, dz * r, r, r


@physics
def pull_finish(acc, ins, outs, i, prm):
    force, drho, vsig = outs
    for c in range(3):
        force[i, c] = acc[c]
    drho[i] = acc[3]
    vsig[i] = acc[4]


#: F_i = sum_j x_ij r_ij, S_i = sum_j r_ij, M_i = max_j r_ij over r_ij < max(H_i, H_j)
PULL = Pass("pull", ("x", "H"), ("force", "drho", "vsig"), shape=ANTISYMMETRIC,
            side=pull_side, init=pull_init, pair=pull_pair, finish=pull_finish,
            mirror="---++", maxima=1)


@physics
def count_init(ins, i, prm):
    return 0.0


@physics
def count_pair(acc, ins, i, j, dx, dy, dz, r2, prm, kid):
    x, H = ins
    return acc + 1.0 if r2 < H[i] * H[i] else acc


@physics
def count_finish(acc, ins, outs, i, prm):
    outs[0][i] = acc


#: the number of neighbours within H_i
COUNT = Pass("count", ("x", "H"), ("drho",), shape=GATHER, init=count_init, pair=count_pair,
             finish=count_finish)


def _backend(kind, threads=2, n=6, jitter=0.4):
    """A backend of ``kind`` holding a jittered lattice with varied H (delta+-SPH's fields)
    and the two passes above, its neighbour structure built."""
    cfg = load_config(None, [f"case.n={n}", "scheme.n_ngb=64", f"case.jitter={jitter}",
                             'scheme.method="delta_plus_sph"', "run.progress_interval=1000"])
    sim = Simulation(cfg)
    st = sim.state
    rng = np.random.default_rng(5)
    H = st.H * (0.8 + 0.2 * rng.random(st.n))          # unequal supports: max(H_i, H_j)
    if kind == "cpu":
        from sphles.backends.cpu import CPUBackend as cls
    else:
        from sphles.backends.cuda import CUDABackend as cls
    be = cls(sim.params, sim.box, st.n, np.float64, 0.1, sim.scheme,
             sim.scheme.passes + (PULL, COUNT), threads=threads)
    be.upload({"x": st.x, "v": st.v, "m": st.m, "H": H, "ids": st.ids})
    be.update_neighbours(force=True)
    return be


def _brute_force(x, H, box):
    d = x[None, :, :] - x[:, None, :]
    d -= box * np.round(d / box)                        # minimum image, x_j - x_i
    r = np.sqrt((d ** 2).sum(axis=2))
    near = (r < np.maximum(H[:, None], H[None, :])) & (r > 0)
    F = (d * (r * near)[:, :, None]).sum(axis=1)
    S = (r * near).sum(axis=1)
    M = np.where(near, r, 0.0).max(axis=1)
    count = ((r < H[:, None]) & (r > 0)).sum(axis=1)
    return F, S, M, count


def _results(be):
    be.run_pass("pull")
    out = {k: np.array(v) for k, v in be.to_host(["x", "H", "ids", "force", "drho",
                                                  "vsig"]).items()}
    be.run_pass("count")
    out["count"] = np.array(be.to_host(["drho"])["drho"])
    o = np.argsort(out["ids"])
    return {k: v[o] for k, v in out.items()}


def test_an_antisymmetric_and_a_gather_pass_against_brute_force_on_the_cpu():
    """Each pair once, its shares to both particles (a flux's negative, a sum's same, a
    maximum): the brute-force sums over every pair with r < max(H_i, H_j); the flux sums to
    zero over the particles (each pair's two shares are exact negatives); bit for bit the
    same on one thread and on two (the chunked reduction)."""
    one = _results(_backend("cpu", threads=1))
    two = _results(_backend("cpu", threads=2))
    for k in one:
        assert np.array_equal(one[k], two[k]), k
    F, S, M, count = _brute_force(one["x"], one["H"], 2 * np.pi)
    assert np.max(np.abs(one["force"] - F)) < 1e-12 * np.max(np.abs(F))
    assert np.max(np.abs(one["drho"] - S)) < 1e-12 * np.max(S)
    assert np.array_equal(one["vsig"], M)
    assert np.array_equal(one["count"], count)
    assert np.all(count > 10)
    assert np.max(np.abs(one["force"].sum(axis=0))) < 1e-14 * np.abs(F).sum()


def test_the_same_passes_on_the_cuda_backend():
    """The CUDA backend's kernels of the two shapes (each pair evaluated from both sides in
    id order): the CPU's results to round-off (other summation order), the maxima and counts
    exactly, and each pair's shares exact negatives (the flux sums to zero)."""
    pytest.importorskip("numba.cuda")
    from numba import cuda
    if not (numba.config.ENABLE_CUDASIM or cuda.is_available()):
        pytest.skip("no CUDA device and NUMBA_ENABLE_CUDASIM=0")
    cpu = _results(_backend("cpu"))
    gpu = _results(_backend("cuda"))
    assert np.array_equal(gpu["ids"], cpu["ids"])
    for k in ("force", "drho"):
        assert np.max(np.abs(gpu[k] - cpu[k])) < 1e-12 * np.max(np.abs(cpu[k])), k
    assert np.array_equal(gpu["vsig"], cpu["vsig"])
    assert np.array_equal(gpu["count"], cpu["count"])
    assert np.max(np.abs(gpu["force"].sum(axis=0))) < 1e-14 * np.abs(gpu["force"]).sum()


def test_a_pass_is_refused_without_the_functions_of_its_shape():
    with pytest.raises(ValueError, match="needs the functions side"):
        Pass("p", ("x",), ("drho",), shape=ANTISYMMETRIC, init=pull_init, pair=pull_pair,
             finish=pull_finish, mirror="-")
    with pytest.raises(ValueError, match="mirror"):
        Pass("p", ("x",), ("drho",), shape=ANTISYMMETRIC, side=pull_side, init=pull_init,
             pair=pull_pair, finish=pull_finish, mirror="-+-", maxima=1)
    with pytest.raises(ValueError, match="unknown shape"):
        Pass("p", ("x",), ("drho",), shape="scatter")


# -- the layering -----------------------------------------------------------------------------
def _modules():
    out = {}
    for p in SRC.rglob("*.py"):
        parts = p.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(name, path, modules):
    """Modules of the package that ``name`` imports anywhere (top level or in a function)."""
    package = path.name == "__init__.py"
    deps = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = name.split(".") if package else name.split(".")[:-1]
            if node.level:
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for a in node.names:
                deps.add(f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target)
        elif isinstance(node, ast.Import):
            deps.update(a.name for a in node.names)
    return {d for d in deps if d in modules and d != name}


def test_no_import_circle_in_the_package():
    """Static imports, function-level ones included (a lazy import only hides a circle)."""
    modules = _modules()
    graph = {m: _imports(m, p, modules) for m, p in modules.items()}
    state = {}

    def visit(m, path):
        state[m] = "open"
        for d in sorted(graph[m]):
            if state.get(d) == "open":
                raise AssertionError("import circle: " + " -> ".join(path + [m, d]))
            if d not in state:
                visit(d, path + [m])
        state[m] = "done"
    for m in sorted(graph):
        if m not in state:
            visit(m, [])


def test_backends_import_no_scheme_and_name_no_scheme_or_pass():
    from sphles.schemes import METHODS, get_scheme
    modules = _modules()
    schemes = [get_scheme(m) for m in METHODS]
    names = {sc.name for sc in schemes} | set(METHODS) | {"delta_plus", "wcmfm", "mfm",
                                                          "delta+-sph", "delta+-sph's"}
    passes = {p.name for sc in schemes for p in sc.passes}
    for m, path in modules.items():
        if not m.startswith("sphles.backends"):
            continue
        bad = {d for d in _imports(m, path, modules) if d.startswith("sphles.schemes")}
        assert not bad, f"{m} imports {bad}"
        tree = ast.parse(path.read_text())
        words = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                words.update(w.strip(".,:;()'\"`") for w in node.value.split())
            elif isinstance(node, ast.Name):
                words.add(node.id)
            elif isinstance(node, ast.Attribute):
                words.add(node.attr)
        words = {w.lower() for w in words}
        assert not words & {n.lower() for n in names}, (m, words & names)
        assert not words & passes, (m, words & passes)


# -- the worked example of docs/extending.md, run as written ----------------------------------
def _documented_pass(tmp_path):
    """The first python block of docs/extending.md, imported as a module of its own (a file:
    numba's cache and the GPU's source variants read functions from their files)."""
    import importlib.util
    import re
    text = (SRC.parents[1] / "docs" / "extending.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    path = tmp_path / "drag_pass.py"
    path.write_text(block)
    spec = importlib.util.spec_from_file_location("drag_pass", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("kind", ["cpu", "cuda"])
def test_the_documented_antisymmetric_pass(tmp_path, kind):
    """docs/extending.md's drag: F_i = -gamma sum_j W(r_ij, (H_i + H_j)/2) (v_i - v_j) over
    r_ij < max(H_i, H_j), against brute force; momentum conserved to round-off."""
    if kind == "cuda":
        pytest.importorskip("numba.cuda")
        from numba import cuda
        if not (numba.config.ENABLE_CUDASIM or cuda.is_available()):
            pytest.skip("no CUDA device and NUMBA_ENABLE_CUDASIM=0")
    mod = _documented_pass(tmp_path)
    from sphles.kernels import kernel_w
    be = _backend(kind)
    sch = be.scheme
    be2 = type(be)(be.params, be.box_array, be.n, np.float64, 0.1, sch,
                   sch.passes + (mod.DRAG_PASS,))
    host = be.to_host(["x", "v", "m", "H", "ids"])
    be2.upload(host)
    be2.upload({"force": np.zeros((be.n, 3))})
    be2.update_neighbours(force=True)
    be2.run_pass("drag")
    out = be2.to_host(["x", "v", "H", "ids", "force"])
    o = np.argsort(out["ids"])
    x, v, H, F = (np.array(out[k])[o] for k in ("x", "v", "H", "force"))
    d = x[None, :, :] - x[:, None, :]
    d -= 2 * np.pi * np.round(d / (2 * np.pi))
    r = np.sqrt((d ** 2).sum(axis=2))
    near = (r < np.maximum(H[:, None], H[None, :])) & (r > 0)
    Hm = 0.5 * (H[:, None] + H[None, :])
    W = np.where(near, np.vectorize(lambda q, h: kernel_w(be.params.kid, q, h))(r, Hm), 0.0)
    ref = -mod.DRAG * (W[:, :, None] * (v[:, None, :] - v[None, :, :])).sum(axis=1)
    assert np.max(np.abs(ref)) > 0
    assert np.max(np.abs(F - ref)) < 1e-12 * np.max(np.abs(ref))
    assert np.max(np.abs(F.sum(axis=0))) < 1e-14 * np.abs(F).sum()
