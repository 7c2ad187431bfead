"""Tables of the noise-mitigation experiment (docs/noise_mitigation.md) from analysed runs.

    python benchmarks/noise_bands.py RUN_DIR [RUN_DIR ...] [--times 9 14] [--pairs]
    python benchmarks/noise_bands.py --study runs/noise [--times 9 14] [--pairs]

Per run (``sphles analyze`` output in RUN_DIR/analysis/analysis.h5 and series.csv):

- e_v at the given times and the peak of eps_t = -de_v/dt (smoothed over 0.5, as
  benchmarks/compare_dns.py), next to the DNS (Re = 5000 series of Incompact3d, the paper's
  fig. 4 reference) or, for Re = 100 runs, the spectral reference of validation/;
- at each time with a snapshot: the energy of fixed spectral bands in units of k_kern =
  2 pi / D_K (resolved, deficit, noise), the peculiar velocity u_pec and the R-index
  (``sphles.diagnostics.bands``, which ``sphles report`` uses too).
- ``--pairs``: what the SFS model withdraws per band, E_X - E_Y, at each time, for every
  run Y with an SFS model and the run X whose configuration differs from Y's only in the
  [sfs] section (the same run without the model; "–" for a band without energy: at 24^3,
  k_kern = 3.8 and the resolved band k <= 1.9 holds only the shell k = 1, empty for the
  TGV).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from sphles.diagnostics.bands import run_bands, sfs_pairs, withdrawn_cells


def series(run):
    from sphles.io.series import read_series
    s = read_series(Path(run) / "series.csv")
    return np.asarray(s["t"]), np.asarray(s["e_v"])


def smoothed_rate(t, e, window=0.5):
    """-de_v/dt by differences over +-window/2 (interpolated), on the run's own times."""
    lo, hi = t - 0.5 * window, t + 0.5 * window
    ok = (lo >= t[0]) & (hi <= t[-1])
    r = -(np.interp(hi, t, e) - np.interp(lo, t, e)) / window
    return t[ok], r[ok]


def reference(run):
    """(label, t, e_v) of the reference for a run's Reynolds number."""
    from sphles.config import load_config
    cfg = load_config(Path(run) / "config.toml")
    re = cfg.fluid.rho_ref * cfg.case.velocity / cfg.fluid.eta if cfg.fluid.eta > 0 else math.inf
    if abs(re - 100) < 1:
        p = Path(__file__).resolve().parents[1] / "validation" / "reference" / "tgv_re100_n64.csv"
        d = np.loadtxt(p, delimiter=",", comments="#")
        return "spectral Re 100", d[:, 0], d[:, 1]
    from sphles.reference import dns_series
    d = dns_series(5000)
    return "DNS Re 5000", np.asarray(d["t"]), np.asarray(d["e_v"])


def run_rows(runs, times):
    rows = []
    for run in runs:
        t, e = series(run)
        tr, r = smoothed_rate(t, e)
        i = int(np.argmax(r)) if len(r) else 0
        row = dict(run=Path(run).name, e_v={w: float(np.interp(w, t, e)) for w in times
                                            if w <= t[-1] + 1e-9},
                   peak=(float(tr[i]), float(r[i])) if len(r) else (math.nan, math.nan),
                   snaps=run_bands(run, times),
                   config=(Path(run) / "config.toml").read_text())
        rows.append(row)
    return rows


def print_tables(rows, runs, times, pairs, out=sys.stdout):
    label, rt, re = reference(runs[0])
    rr_t, rr = smoothed_rate(rt, re)
    j = int(np.argmax(rr))
    out.write(f"| run | " + " | ".join(f"e_v({w:g})" for w in times) + " | eps_t peak (t) |\n")
    out.write("|---|" + "---|" * (len(times) + 1) + "\n")
    out.write(f"| {label} | " + " | ".join(f"{np.interp(w, rt, re):.5f}" for w in times)
              + f" | {rr[j]:.5f} ({rr_t[j]:.2f}) |\n")
    for row in rows:
        cells = []
        for w in times:
            v = row["e_v"].get(w)
            cells.append("–" if v is None else
                         f"{v:.5f} ({100 * (v / np.interp(w, rt, re) - 1):+.1f} %)")
        out.write(f"| {row['run']} | " + " | ".join(cells)
                  + f" | {row['peak'][1]:.5f} ({row['peak'][0]:.2f}) |\n")
    for w in times:
        have = [r for r in rows if w in r["snaps"]]
        if not have:
            continue
        out.write(f"\nt = {w:g}: band energies (k in units of k_kern), peculiar velocity "
                  "u_pec = sqrt(|tau_imp|/rho) (mass mean / 95th pct), R-index (mean / 5 / 50 / "
                  "95th pct)\n\n| run | resolved | deficit | noise | u_pec | R |\n"
                  "|---|---|---|---|---|---|\n")
        for r in have:
            s = r["snaps"][w]
            b = s["bands"]
            out.write(f"| {r['run']} | {b['resolved']:.3e} | {b['deficit']:.3e} | "
                      f"{b['noise']:.3e} | {s['pec'][0]:.4f} / {s['pec'][1]:.4f} | "
                      + " / ".join(f"{q:.3f}" for q in s["R"]) + " |\n")
        if pairs:
            by = {r["run"]: r for r in have}
            lines = []
            for base, sfs, f in sfs_pairs({r["run"]: r["config"] for r in have}):
                cells = withdrawn_cells(by[base]["snaps"][w]["bands"],
                                        by[sfs]["snaps"][w]["bands"])
                lines.append(f"| {base} | {sfs} | {f:g} | " + " | ".join(cells) + " |\n")
            if lines:
                out.write(f"\nt = {w:g}: what the SFS model withdraws per band, E - E_SFS "
                          "(share of E)\n\n| run | with SFS | f | resolved | deficit | noise |\n"
                          "|---|---|---|---|---|---|\n")
                out.writelines(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="*")
    p.add_argument("--study", help="a study directory (its study.json lists the runs)")
    p.add_argument("--times", type=float, nargs="+", default=[9.0, 14.0])
    p.add_argument("--pairs", action="store_true")
    a = p.parse_args(argv)
    runs = list(a.runs)
    if a.study:
        st = json.loads((Path(a.study) / "study.json").read_text())
        names = st.get("order") or list(st["runs"])
        missing = [n for n in names if not (Path(a.study) / n / "series.csv").exists()]
        if missing:             # a study run in parts (sphles study --only): the rest later
            print(f"not run yet (left out): {', '.join(missing)}", file=sys.stderr)
        runs += [str(Path(a.study) / n) for n in names if n not in missing]
    if not runs:
        p.error("no runs")
    rows = run_rows(runs, a.times)
    print_tables(rows, runs, a.times, a.pairs)


if __name__ == "__main__":
    main()
