"""XDMF descriptions of snapshots, so ParaView (and VisIt) open the HDF5 files directly.

``snapshot_NNNN.xmf`` next to ``snapshot_NNNN.h5`` describes one snapshot as a cloud of
points (Polyvertex topology, no connectivity): the geometry is PartType0/Coordinates, every
per-particle dataset of shape (N,) or (N, 3) becomes a scalar or vector attribute, and
(N, 3, 3) datasets such as VelocityGradient a 3x3 tensor.  Fields of the analysis file
(``analysis/analysis.h5``, group ``snapshot_NNNN``: the implicit SFS norm and the R-index)
are added when present, referenced by relative path.  ``snapshots.xmf`` is the temporal
collection of all snapshots of a run directory (ParaView shows it as one time series).

In ParaView: File > Open, pick ``snapshots.xmf`` (or one ``snapshot_NNNN.xmf``) and choose
the "Xdmf Reader" (XDMF 2) when asked; Apply; show it as "Points" (or "Point Gaussian") and
colour by any attribute.  The .xmf files contain only paths relative to themselves, so a
run directory can be moved as a whole.

Planar (2-D) snapshots (two-column Coordinates, Velocities, Acceleration and a 2x2
VelocityGradient: :mod:`sphles.io.snapshots`) are described as they are stored:
``GeometryType="XY"`` (ParaView places the points in the plane z = 0), (N, 2) datasets as
2-component "Vector" attributes and the (N, 2, 2) gradient as a "Matrix" attribute.
ParaView shows the 2-component arrays as arrays of two components (colour by a component or
the magnitude); for glyphs or stream lines, which need 3-component vectors, make one with
the Calculator filter (``Velocities_X*iHat + Velocities_Y*jHat``).  yt: its Gadget
frontend (``sphles.io.load_yt``) assumes three-column Coordinates (``dimensionality = 3``)
and cannot open a 2-D file; read it with ``sphles.io.snapshots.read_snapshot`` (which pads
z = 0) and pass the arrays to ``yt.load_particles`` with the bounding box
[[0, L_x], [0, L_y], [0, 1]].
"""
from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import escape

import h5py
import numpy as np

from .atomic import write_text_atomic

_HEAD = '<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n<Xdmf Version="2.0">\n'


def _number_type(dtype):
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return "Float", dt.itemsize
    if dt.kind == "u":
        # XDMF 2 readers have no 64-bit unsigned type; HDF5 converts on reading
        return ("Int", 8) if dt.itemsize == 8 else ("UInt", dt.itemsize)
    if dt.kind == "i":
        return "Int", dt.itemsize
    return None, None


def _data_item(ref, shape, dtype):
    nt, prec = _number_type(dtype)
    dims = " ".join(str(s) for s in shape)
    return (f'<DataItem Dimensions="{dims}" NumberType="{nt}" Precision="{prec}" '
            f'Format="HDF">{escape(ref)}</DataItem>')


def _attributes(h5path, group, rel, n, skip=("Coordinates",), prefix=""):
    """XML Attribute elements for the per-particle datasets of ``group`` in ``h5path``."""
    out = []
    with h5py.File(h5path, "r") as h:
        if group not in h:
            return out
        g = h[group]
        for name in sorted(g):
            d = g[name]
            if not isinstance(d, h5py.Dataset) or name in skip or d.shape[:1] != (n,):
                continue
            if _number_type(d.dtype)[0] is None:
                continue
            if d.ndim == 1:
                kind = "Scalar"
            elif d.shape[1:] in ((3,), (2,)):
                kind = "Vector"
            elif d.shape[1:] == (3, 3):
                kind = "Tensor"
            elif d.shape[1:] == (2, 2):
                kind = "Matrix"
            elif d.shape[1:] == (6,):
                kind = "Tensor6"
            else:
                continue
            item = _data_item(f"{rel}:/{group}/{name}", d.shape, d.dtype)
            out.append(f'<Attribute Name="{escape(prefix + name)}" AttributeType="{kind}" '
                       f'Center="Node">{item}</Attribute>')
    return out


def grid_xml(snapshot_path, xmf_dir, analysis_path=None):
    """The <Grid> element of one snapshot, with paths relative to ``xmf_dir``."""
    snapshot_path = Path(snapshot_path)
    rel = os.path.relpath(snapshot_path, xmf_dir)
    with h5py.File(snapshot_path, "r") as h:
        t = float(h["Header"].attrs.get("Time", 0.0))
        c = h["PartType0/Coordinates"]
        n, dtype = c.shape[0], c.dtype
        cols = c.shape[1] if c.ndim == 2 else 3
    geometry = "XY" if cols == 2 else "XYZ"
    lines = [f'<Grid Name="{escape(snapshot_path.stem)}" GridType="Uniform">',
             f'<Time Value="{t!r}"/>',
             f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}"/>',
             f'<Geometry GeometryType="{geometry}">',
             _data_item(f"{rel}:/PartType0/Coordinates", (n, cols), dtype),
             '</Geometry>']
    lines += _attributes(snapshot_path, "PartType0", rel, n)
    if analysis_path is not None and Path(analysis_path).exists():
        arel = os.path.relpath(analysis_path, xmf_dir)
        lines += _attributes(analysis_path, snapshot_path.stem, arel, n,
                             skip=("ParticleIDs",))
    lines.append("</Grid>")
    return "\n".join(lines), t


def write_snapshot_xdmf(snapshot_path, analysis_path=None):
    """Write ``snapshot_NNNN.xmf`` beside the snapshot; returns its path."""
    snapshot_path = Path(snapshot_path)
    out = snapshot_path.with_suffix(".xmf")
    grid, _ = grid_xml(snapshot_path, out.parent, analysis_path)
    write_text_atomic(out, _HEAD + "<Domain>\n" + grid + "\n</Domain>\n</Xdmf>\n")
    return out


def write_series_xdmf(run_dir, snapshots, analysis_path=None, name="snapshots.xmf"):
    """Write the temporal collection of ``snapshots`` into ``run_dir/name``."""
    run_dir = Path(run_dir)
    grids = []
    for p in snapshots:
        g, t = grid_xml(p, run_dir, analysis_path)
        grids.append((t, g))
    grids.sort(key=lambda a: a[0])
    body = "\n".join(g for _, g in grids)
    out = run_dir / name
    write_text_atomic(out, _HEAD + '<Domain>\n<Grid Name="TimeSeries" GridType="Collection" '
                      'CollectionType="Temporal">\n' + body + "\n</Grid>\n</Domain>\n</Xdmf>\n")
    return out
