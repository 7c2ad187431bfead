"""The paper's criterion (fig. 1) for every SFS run of a study: what the model withdraws
from each band against the run that differs from it only in [sfs], at t = 9 and 14, and
whether it takes the noise and spares the rest (issue 46; docs/sfs_models.md).

    python benchmarks/sfs_criterion.py runs/sfs_models [--times 9 14] [--markdown out.md]
        [--figure out.png --runs dplus_48 dplus_hps_48 ...]

A run *meets the criterion* at a time when it withdraws at least half of the noise band's
energy (k > k_kern), the deficit band (k_kern/2 < k <= k_kern) holds at least the energy of
the run without a model, and at most 10 % of the resolved band (k <= k_kern/2) is withdrawn.
Printed beside it: e_v at t = 9 and 14 against the DNS (Incompact3d Re = 5000, the shipped
series nearest the paper's Re = 1e4), the time and value of the dissipation peak (eps_t =
-de_v/dt smoothed over 0.2, the report's) against the DNS's, the mass-weighted mean peculiar
velocity u_pec and the mean R-index at t = 14.  The runs must have been analysed (the
study's ``analyze = true``).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from sphles.diagnostics.bands import run_bands, sfs_pairs
from sphles.plots import smooth_dissipation
from sphles.reference import dns_series

#: the criterion's limits (module docstring)
NOISE_MIN, DEFICIT_MIN, RESOLVED_MAX = 0.5, 0.0, 0.10


def read_series(run):
    with open(run / "series.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t"]) for r in rows])
    e = np.array([float(r["e_v"]) for r in rows])
    return t, e


def peak(t, e):
    eps = smooth_dissipation(t, e, window=0.2)
    k = int(np.nanargmax(eps))
    return float(t[k]), float(eps[k])


def shares(base, model):
    """{band: withdrawn share of the base run's energy} (positive: withdrawn)."""
    return {b: (base[b] - model[b]) / base[b] if base[b] > 0 else float("nan") for b in base}


def evaluate(study, times=(9.0, 14.0)):
    study = Path(study)
    runs = {p.parent.name: (p.parent / "config.toml").read_text()
            for p in sorted(study.glob("*/config.toml"))}
    dns = dns_series(5000)
    t_dns_peak, eps_dns_peak = peak(dns["t"], dns["e_v"])
    rows = []
    pairs = sfs_pairs(runs)
    bases = sorted({b for b, _, _ in pairs}, key=list(runs).index)
    for name in bases:                         # the runs without a model, for reference
        run = study / name
        if not (run / "series.csv").exists():
            continue
        t, e = read_series(run)
        bb = run_bands(run, times)
        tp, ep = peak(t, e)
        last = max(times)
        rows.append({"run": name, "base": None, "t_end": float(t[-1]),
                     "peak": (tp, ep, tp / t_dns_peak - 1.0),
                     "e_v": {w: (float(np.interp(w, t, e))
                                 / float(np.interp(w, dns["t"], dns["e_v"])) - 1.0)
                             if t[-1] >= w else float("nan") for w in times},
                     "shares": {}, "meets": {},
                     "pec": bb[last]["pec"][0] if last in bb else float("nan"),
                     "pec_base": float("nan"),
                     "R": bb[last]["R"][0] if last in bb else float("nan")})
    for base, name, f in pairs:
        run = study / name
        if not (run / "series.csv").exists():
            continue
        t, e = read_series(run)
        bb, bm = run_bands(study / base, times), run_bands(run, times)
        row = {"run": name, "base": base, "t_end": float(t[-1])}
        tp, ep = peak(t, e)
        row["peak"] = (tp, ep, tp / t_dns_peak - 1.0)
        row["e_v"] = {w: (float(np.interp(w, t, e)) / float(np.interp(w, dns["t"], dns["e_v"]))
                          - 1.0) if t[-1] >= w else float("nan") for w in times}
        row["shares"], row["meets"] = {}, {}
        for w in times:
            if w in bb and w in bm:
                s = shares(bb[w]["bands"], bm[w]["bands"])
                row["shares"][w] = s
                row["meets"][w] = (s["noise"] >= NOISE_MIN and -s["deficit"] >= DEFICIT_MIN
                                   and s["resolved"] <= RESOLVED_MAX)
        last = max(times)
        row["pec"] = bm[last]["pec"][0] if last in bm else float("nan")
        row["pec_base"] = bb[last]["pec"][0] if last in bb else float("nan")
        row["R"] = bm[last]["R"][0] if last in bm else float("nan")
        rows.append(row)
    return rows, (t_dns_peak, eps_dns_peak)


def table(rows, dns_peak, times=(9.0, 14.0)):
    head = (["run", "e_v(9) vs DNS", "e_v(14) vs DNS", "eps_t peak: t (vs DNS), value"]
            + [f"withdrawn at t = {w:g}: resolved / deficit / noise" for w in times]
            + ["criterion", "u_pec(14) (base)", "R(14)"])
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["run"], f"{100 * r['e_v'][times[0]]:+.1f} %",
                 f"{100 * r['e_v'][times[1]]:+.1f} %",
                 f"{r['peak'][0]:.2f} ({100 * r['peak'][2]:+.0f} %), {r['peak'][1]:.4f}"]
        for w in times:
            s = r["shares"].get(w)
            cells.append("–" if s is None else " / ".join(
                f"{100 * s[b]:+.0f} %" for b in ("resolved", "deficit", "noise")))
        met = [f"{w:g}: {'yes' if r['meets'][w] else 'no'}" for w in times if w in r["meets"]]
        if r["base"] is None:
            cells += ["(no model)", f"{r['pec']:.4f}", f"{r['R']:.3f}"]
        else:
            cells += [", ".join(met) or "–", f"{r['pec']:.4f} ({r['pec_base']:.4f})",
                      f"{r['R']:.3f}"]
        out.append("| " + " | ".join(cells) + " |")
    out.append(f"\nDNS (Incompact3d Re = 5000): eps_t peak at t = {dns_peak[0]:.2f}, "
               f"{dns_peak[1]:.4f}. Withdrawn: the share of the band's energy in the run "
               "without a model that the model removes (negative: the model's run holds more).")
    return "\n".join(out)


def figure(study, runs, path, times=(9.0, 14.0)):
    """E(k) of ``runs`` at ``times`` (one panel each) with k_kern/2 and k_kern marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(times), figsize=(5.2 * len(times), 4.2), sharey=True)
    for ax, w in zip(np.atleast_1d(axes), times):
        k_kern = None
        for name in runs:
            f = Path(study) / name / "analysis" / f"spectrum_t{w:.2f}.csv"
            if not f.exists():
                continue
            d = np.loadtxt(f, delimiter=",", skiprows=1)
            ax.loglog(d[1:, 0], d[1:, 1], label=name)
            b = run_bands(Path(study) / name, (w,))
            k_kern = b[w]["k_kern"] if w in b else k_kern
        if k_kern:
            for q, ls in ((0.5, ":"), (1.0, "--")):
                ax.axvline(q * k_kern, color="k", ls=ls, lw=0.8)
        ax.set_title(f"t = {w:g} (dotted: k_kern/2, dashed: k_kern)")
        ax.set_xlabel("k")
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("E(k)")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("study")
    ap.add_argument("--times", nargs=2, type=float, default=[9.0, 14.0])
    ap.add_argument("--markdown", help="also write the table to this file")
    ap.add_argument("--figure", help="draw the spectra of --runs to this file")
    ap.add_argument("--runs", nargs="*", default=[])
    a = ap.parse_args(argv)
    if a.figure:
        figure(a.study, a.runs, a.figure, tuple(a.times))
    rows, dns_peak = evaluate(a.study, tuple(a.times))
    text = table(rows, dns_peak, tuple(a.times))
    print(text)
    if a.markdown:
        Path(a.markdown).write_text(text + "\n")


if __name__ == "__main__":
    main()
