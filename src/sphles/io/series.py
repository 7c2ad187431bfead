"""The time series ``series.csv``: one row per step (or per ``series_interval`` steps).

eps_t = -de_v/dt is the central difference over the neighbouring steps (forward at the first
step, backward at the last), so each row is written one step late.
"""
import math

COLUMNS = ("t", "step", "dt", "e_v", "eps_t", "eps_visc", "eps_sfs", "mass", "momentum_x",
           "momentum_y", "momentum_z", "rho_min", "rho_max", "mach_max", "kappa_max",
           "h_min", "h_max", "e_int", "e_tot", "volume_ratio", "closure_median", "closure_max")


class SeriesWriter:
    """Streams rows to a CSV file; flushes every row so a crash keeps the series so far."""

    def __init__(self, path, interval=1, append=False):
        self.path = path
        self.interval = interval
        self.fh = open(path, "a" if append else "w", buffering=1)
        if not append:
            self.fh.write(",".join(COLUMNS) + "\n")
        self.prev = None      # (t, e_v) of the step before the pending row
        self.pending = None   # row dict waiting for the next step's e_v

    def add(self, row):
        if self.pending is not None:
            self._emit(self.pending, self.prev, (row["t"], row["e_v"]))
            self.prev = (self.pending["t"], self.pending["e_v"])
        self.pending = row

    def _emit(self, row, before, after):
        a = before if before is not None else (row["t"], row["e_v"])
        b = after if after is not None else (row["t"], row["e_v"])
        row = dict(row)
        row["eps_t"] = -(b[1] - a[1]) / (b[0] - a[0]) if b[0] != a[0] else math.nan
        if row["step"] % self.interval == 0 or after is None:
            self.fh.write(",".join(_fmt(row[c]) for c in COLUMNS) + "\n")

    def close(self):
        if self.pending is not None:
            self._emit(self.pending, self.prev, None)
            self.pending = None
        self.fh.close()


def _fmt(v):
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def read_series(path):
    """Read series.csv into a dict of numpy arrays keyed by column name."""
    import numpy as np
    data = np.genfromtxt(path, delimiter=",", names=True)
    data = np.atleast_1d(data)
    return {k: data[k] for k in data.dtype.names}
