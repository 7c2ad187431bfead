"""``sphles analyze RUN_DIR``: the paper's diagnostics for every snapshot of a run.

For each ``RUN_DIR/snapshot_NNNN.h5`` (time t, tag ``tXX`` = t with two decimals, more if
two snapshots would share a tag) it writes into ``RUN_DIR/analysis/``:

- ``spectrum_tXX.csv``: columns ``k, E``, integer shells, sum E dk = e_v (``spectrum.py``);
- ``analysis.h5``, group ``snapshot_NNNN`` (replaced when re-analysed, other groups kept):
  attributes Time, Step, tag, e_v, e_grid, mapping_ratio, grid_size, grid_method, H_mean,
  D_K, k_kern, eta, kernel, slice_axis, slice_position; datasets ParticleIDs, ImplicitSFS
  (N, 6: xx xy xz yy yz zz), ImplicitSFSNorm, RIndex (ID order, as the snapshot),
  ``spectrum/k``, ``spectrum/E`` and ``slices/<field>`` (the slice images, with attributes
  extent and axes);
- the slices of R, eta_star (when the run has an SFS model and eta > 0), speed, density,
  tracer_id and tracer_<axis>0 (initial position along the second in-plane axis; z for the
  plane x = pi), returned in each :class:`SnapshotResult` for drawing
  (``sphles.analysis_plots.draw_snapshot_slices`` writes ``<field>_tXX.png``: this module
  computes, the plotting module draws);

and ``RUN_DIR/snapshot_NNNN.xmf`` and ``RUN_DIR/snapshots.xmf`` for ParaView (``io/xdmf.py``).

A planar run (the run's case.dimension = 2, its snapshots' Header/Dimension = 2; a snapshot
of another dimension than the run's is refused) is analysed in 2-D: the planar kernel id,
the 2-D spectrum on an N_g^2 grid (square boxes; ``spectrum.py``), the implicit SFS with the
2-D kernel (only xx, xy, yy non-zero), and one slice, the plane z = 0 itself (columns x,
rows y; ``slice_axis`` and ``slice_position`` do not apply); the attribute ``dimension``
says which.
"""
from __future__ import annotations

import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..io.atomic import atomic_path
from ..io.snapshots import INITIAL_STATE, SnapshotError, file_dimension, read_snapshot
from ..kernels import kernel_dimension, kernel_id
from .implicit_sfs import implicit_sfs, tau_norm_and_r
from .slices import AXES, initial_positions, plane_axes, slice_map
from .energy import kinetic_energy
from .spectrum import energy_spectrum, kernel_wavenumber, write_spectrum_csv

ANALYSIS_FILE = "analysis.h5"


@dataclass
class AnalyzeOptions:
    grid_size: int | None = None          # N_g (default N^(1/3))
    grid_method: str = "nearest"           # or "kernel"
    slice_axis: str = "x"
    slice_position: float | None = None    # default: box centre (x = pi)
    pixels: int = 256
    slices: bool = True
    xdmf: bool = True
    times: list | None = None              # analyse only snapshots at these times
    kernel: str | None = None              # default: the run's config
    eta: float | None = None               # default: the run's config


@dataclass
class SnapshotResult:
    path: Path
    time: float
    tag: str
    files: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)
    slices: dict = field(default_factory=dict)      # field name -> image (pixels^2)
    extent: tuple = ()                              # (u0, u1, w0, w1) of the images
    axes_labels: tuple = ("y", "z")
    plane: str = ""                                 # e.g. "x = 3.142"
    kernel_radius: float = float("nan")             # mean H, drawn as a circle


def list_snapshots(run_dir):
    """Snapshots of a run directory, sorted by name."""
    return sorted(Path(run_dir).glob("snapshot_[0-9]*.h5"))


def snapshot_header(path):
    with h5py.File(path, "r") as h:
        a = h["Header"].attrs
        return float(a.get("Time", 0.0)), int(a.get("Step", -1))


def time_tags(times):
    """Tags 't%.2f' (more decimals if needed) that tell distinct times apart; equal times
    share a tag."""
    times = [float(t) for t in times]
    for dec in range(2, 10):
        tags = [f"t{t:.{dec}f}" for t in times]
        if len({(g, t) for g, t in zip(tags, times)}) == len(set(tags)):
            return tags
    return [f"t{t!r}" for t in times]


def config_dimension(config):
    """The spatial dimension of a run's configuration (the parsed TOML of its config.toml):
    case.dimension, 0 or absent resolved as config.py does (config.case_dimension)."""
    from ..config import case_dimension
    case = config.get("case", {}) if isinstance(config.get("case", {}), dict) else {}
    return int(case.get("dimension", 0)) or case_dimension(case.get("name", "taylor_green"),
                                                          case.get("file", ""))


@dataclass
class RunSettings:
    kernel: str
    eta: float | None
    sfs_active: bool
    cfg: object = None          # the validated Config, or None
    dimension: int | None = None   # the run's case.dimension (None: no config)


def _run_settings(run_dir, opts):
    """Kernel, eta and whether an SFS model is on, from the run's config.toml (read as
    plain TOML, so a configuration written by another sphles version still works) and the
    options; plus the validated Config where it loads (for the initial condition)."""
    import tomllib

    from ..config import ConfigError, load_config
    p = Path(run_dir) / "config.toml"
    raw, cfg = {}, None
    if p.exists():
        with open(p, "rb") as fh:
            raw = tomllib.load(fh)
        try:
            cfg = load_config(p)
        except ConfigError:
            cfg = _lenient_config(raw)
    sec = lambda name: raw.get(name, {}) if isinstance(raw.get(name, {}), dict) else {}  # noqa
    kernel = opts.kernel or sec("scheme").get("kernel", "wendland_c4")
    eta = opts.eta if opts.eta is not None else sec("fluid").get("eta", None)
    sfs = sec("sfs")
    active = sfs.get("model", "none") != "none" and float(sfs.get("filter_width", 0.0)) > 0
    dim = None
    if cfg is not None:
        dim = int(cfg.case.dimension)
    elif sec("case"):
        dim = config_dimension(raw)
    return RunSettings(kernel, None if eta is None else float(eta), active, cfg, dim)


def _lenient_config(raw):
    """A Config from the known keys of ``raw`` (unknown keys dropped), or None."""
    try:
        from ..config import SCHEMA, from_dict
        d = {sec: {k: v for k, v in vals.items() if k in SCHEMA[sec]}
             for sec, vals in raw.items() if sec in SCHEMA and isinstance(vals, dict)}
        return from_dict(d)
    except Exception:      # a configuration this version cannot make sense of
        return None


def _initial_state(run_dir, snaps, cfg, stream=None):
    """(x0, ids0) of the initial state: the step-0 snapshot if the run has one, else the
    start the run kept (``initial_state.h5``, written for a relaxed start), else the
    configured initial condition (None if none is available, and for a relaxed start
    without its file: rebuilding it would re-run the relaxation)."""
    kept = Path(run_dir) / INITIAL_STATE
    start = next((p for p in snaps if snapshot_header(p)[1] == 0),
                 kept if kept.is_file() else None)
    if start is not None:
        s = read_snapshot(start)
        return s["Coordinates"], s["ParticleIDs"]
    if cfg is not None and cfg.case.relax_steps > 0:
        if stream is not None:
            stream.write(f"analyze: {run_dir} has no {INITIAL_STATE} (a relaxed start, "
                         f"case.relax_steps = {cfg.case.relax_steps}): no initial-position "
                         f"slice (tracer_*0); rebuilding the start would re-run the "
                         f"relaxation\n")
        return None
    if cfg is not None:
        try:
            from ..cases import make_initial_state
            st = make_initial_state(cfg)
            return st.x, st.ids
        except Exception:   # an unknown or changed case: no tracer by initial position
            return None
    return None


def analyze_snapshot(path, tag, outdir, kid, kernel, eta, opts, x0ids=None, sfs_active=False):
    """Diagnostics of one snapshot; returns (SnapshotResult, attributes and datasets for
    its analysis.h5 group).  The eta* slice is made when eta > 0 and the run has an SFS
    model (``sfs_active``) or a non-zero EddyViscosity."""
    t0 = time.perf_counter()
    timings = {}
    dim = kernel_dimension(kid)
    snap = read_snapshot(path, dimension=dim)
    t_snap, step = snapshot_header(path)
    timings["read"] = time.perf_counter() - t0
    res = SnapshotResult(Path(path), t_snap, tag)
    box = snap["BoxLengths"]
    x = np.asarray(snap["Coordinates"], dtype=np.float64)
    v = np.asarray(snap["Velocities"], dtype=np.float64)
    m = np.asarray(snap["Masses"], dtype=np.float64)
    H = np.asarray(snap["SmoothingLength"], dtype=np.float64)
    rho = np.asarray(snap["Density"], dtype=np.float64)
    ids = np.asarray(snap["ParticleIDs"])

    t1 = time.perf_counter()
    # a planar run's box is (L_x, L_y, 1): its spectrum needs L_x = L_y
    cubic = bool(np.allclose(box[:dim], box[0], rtol=1e-12))
    if cubic:
        sp = energy_spectrum(snap, opts.grid_size, opts.grid_method, kid, dimension=dim)
        csv = outdir / f"spectrum_{tag}.csv"
        write_spectrum_csv(csv, sp["k"], sp["E"])
        res.files.append(csv)
    else:     # thin 2-D / 1-D cases: no 3-D shell spectrum
        sp = {"k": None, "E": None, "e_v": kinetic_energy(m, v, float(np.prod(box))),
              "e_grid": np.nan, "mapping_ratio": np.nan, "ng": 0, "method": "none"}
        shape = "square" if dim == 2 else "cubic"
        res.notes.append(f"no spectrum: the box {box[:dim].tolist()} is not {shape}")
    timings["spectrum"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    tau = implicit_sfs(x, v, m, H, box, kid)
    tn, R = tau_norm_and_r(tau, rho, v)
    timings["implicit_sfs"] = time.perf_counter() - t1

    H_mean = float(np.mean(H))
    attrs = {"Time": t_snap, "Step": step, "tag": tag, "e_v": sp["e_v"],
             "e_grid": sp["e_grid"], "mapping_ratio": sp["mapping_ratio"],
             "grid_size": sp["ng"], "grid_method": sp["method"], "H_mean": H_mean,
             "D_K": 2.0 * H_mean, "k_kern": kernel_wavenumber(H), "kernel": kernel,
             "eta": float(eta) if eta is not None else np.nan, "dimension": dim}
    data = {"ParticleIDs": ids, "ImplicitSFS": tau, "ImplicitSFSNorm": tn, "RIndex": R}
    if cubic:
        data["spectrum/k"], data["spectrum/E"] = sp["k"], sp["E"]
    slices = {}
    if opts.slices:
        t1 = time.perf_counter()
        if dim == 2:       # the plane of the run itself
            a, u, w = plane_axes("z")
            pos = 0.0
        else:
            a, u, w = plane_axes(opts.slice_axis)
            pos = 0.5 * box[a] if opts.slice_position is None else float(opts.slice_position)
        idx, extent = slice_map(x, box, a, pos, opts.pixels, dimension=dim)
        attrs["slice_axis"] = AXES[a]
        attrs["slice_position"] = pos
        slices["R"] = R[idx]
        if "EddyViscosity" in snap and eta and eta > 0 and (
                sfs_active or np.any(snap["EddyViscosity"] > 0)):
            slices["eta_star"] = np.asarray(snap["EddyViscosity"], float)[idx] / eta
        slices["speed"] = np.sqrt(np.einsum("ij,ij->i", v, v))[idx]
        slices["density"] = rho[idx]
        slices["tracer_id"] = ids[idx].astype(np.float64)
        if x0ids is not None:
            x0 = initial_positions(ids, *x0ids)
            slices[f"tracer_{AXES[w]}0"] = x0[:, w][idx]
        labels = (AXES[u], AXES[w])
        for name, img in slices.items():
            data[f"slices/{name}"] = img
        res.slices, res.extent, res.axes_labels = slices, tuple(extent), labels
        res.plane, res.kernel_radius = f"{AXES[a]} = {pos:.4g}", H_mean
        attrs["slice_extent"] = np.asarray(extent, dtype=np.float64)
        attrs["slice_axes"] = "".join(labels)
        timings["slices"] = time.perf_counter() - t1
    res.timings = timings
    res.seconds = time.perf_counter() - t0
    return res, attrs, data


def _write_groups(path, groups):
    """Add/replace groups in analysis.h5 atomically (existing other groups are kept)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if path.exists():
            shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a") as h:
            for name, (attrs, data) in groups.items():
                if name in h:
                    del h[name]
                g = h.create_group(name)
                for k, val in attrs.items():
                    g.attrs[k] = val
                for k, val in data.items():
                    g.create_dataset(k, data=val)
    return path


def analyze_run(run_dir, opts: AnalyzeOptions | None = None, stream=sys.stdout):
    """Analyse the snapshots of ``run_dir`` (see the module docstring); returns the list of
    :class:`SnapshotResult`."""
    opts = opts or AnalyzeOptions()
    run_dir = Path(run_dir)
    snaps = list_snapshots(run_dir)
    if not snaps:
        raise FileNotFoundError(f"{run_dir}: no snapshot_NNNN.h5 files")
    rs = _run_settings(run_dir, opts)
    kernel, eta, cfg = rs.kernel, rs.eta, rs.cfg
    # the run's dimension (its config), else the files'; read_snapshot refuses a snapshot
    # of another dimension
    dim = rs.dimension if rs.dimension is not None else file_dimension(snaps[0])
    kid = kernel_id(kernel, dim)
    headers = [snapshot_header(p) for p in snaps]
    tags = time_tags([t for t, _ in headers])
    sel = list(range(len(snaps)))
    if opts.times:
        sel = [i for i in sel if any(abs(headers[i][0] - float(t)) <= 1e-6 * max(1.0, abs(t))
                                     for t in opts.times)]
        if not sel:
            raise FileNotFoundError(f"{run_dir}: no snapshot at t = {opts.times}")
    # one analysis per distinct (time, step): the final snapshot often repeats the last
    # requested output time
    seen, todo = set(), []
    for i in sel:
        if headers[i] not in seen:
            seen.add(headers[i])
            todo.append(i)
    outdir = run_dir / "analysis"
    outdir.mkdir(exist_ok=True)
    x0ids = _initial_state(run_dir, snaps, cfg, stream) if opts.slices else None
    if dim == 2:
        stream.write(f"analyze: {run_dir} is a planar (2-D) run: 2-D spectrum, implicit SFS "
                     f"with the 2-D kernel, slices of the plane z = 0\n")
        if opts.slices and (opts.slice_axis != "x" or opts.slice_position is not None):
            stream.write("analyze:   --slice-axis/--slice-position ignored: a planar run's "
                         "slice is its plane z = 0\n")
    results, groups = [], {}
    for i in todo:
        try:
            res, attrs, data = analyze_snapshot(snaps[i], tags[i], outdir, kid, kernel, eta,
                                                opts, x0ids, rs.sfs_active)
        except SnapshotError as e:      # e.g. a 2-D file in a 3-D run directory
            from ..config import ConfigError
            raise ConfigError(str(e)) from None
        groups[snaps[i].stem] = (attrs, data)
        results.append(res)
        tm = "  ".join(f"{k} {v:.2f} s" for k, v in res.timings.items())
        stream.write(f"analyze: {snaps[i].name}  t = {res.time:g}  ({tm}; total "
                     f"{res.seconds:.2f} s)\n")
        for note in res.notes:
            stream.write(f"analyze:   {note}\n")
        stream.flush()
    h5 = _write_groups(outdir / ANALYSIS_FILE, groups)
    if opts.xdmf:
        from ..io.xdmf import write_series_xdmf, write_snapshot_xdmf
        for p in snaps:
            write_snapshot_xdmf(p, h5)
        write_series_xdmf(run_dir, snaps, h5)
    return results


def analysis_groups(run_dir):
    """(snapshot stem, its group) of ``RUN_DIR/analysis/analysis.h5`` in name order, the file
    open while iterating; nothing when the run has no analysis."""
    path = Path(run_dir) / "analysis" / ANALYSIS_FILE
    if not path.exists():
        return
    with h5py.File(path, "r") as h:
        for name in sorted(h):
            yield name, h[name]


def read_analysis(run_dir):
    """{snapshot stem: {'attrs': {...}, 'spectrum': (k, E), 'slices': {name: image}}} of
    ``RUN_DIR/analysis/analysis.h5`` (per-particle datasets are not loaded)."""
    out = {}
    for name, g in analysis_groups(run_dir):
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in g.attrs.items()}
        sl = {k: g["slices"][k][()] for k in g["slices"]} if "slices" in g else {}
        spec = (g["spectrum/k"][()], g["spectrum/E"][()]) if "spectrum" in g else None
        out[name] = {"attrs": attrs, "spectrum": spec, "slices": sl}
    return out
