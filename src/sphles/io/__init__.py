"""Input/output: HDF5 snapshots (GIZMO/GADGET layout), time series, atomic writes, and
``load_yt`` (a snapshot as a yt dataset in SI units)."""
from .yt_dataset import load_yt  # noqa: F401
