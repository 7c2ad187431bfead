"""Input/output: HDF5 snapshots (GIZMO/GADGET layout), time series, atomic writes."""
