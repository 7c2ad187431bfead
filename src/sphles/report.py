"""``sphles report DIR``: one HTML page of a study (``sphles study``), with its figures.

Writes ``DIR/report/index.html`` and the PNGs beside it (relative ``<img src>``, so the
folder can be copied or served).  It reads only what the runs wrote (``series.csv``,
``analysis/analysis.h5``, ``config.toml``) and the study's ``study.json``, so it works
during a study too: unfinished runs are drawn as far as they got and marked.

Figures follow the paper (Okraschevski et al. 2026) panel by panel, each from the runs the
study file tags with the figure's name (``figures = [...]`` in ``[[run]]``):

- 4: tracers (particle ID) and eta* = eta_SFS / eta before and after the dissipation peak
  (t = 6 and 12, the paper's 9 -+ 3) in the plane x = pi;
- 5: (a) e_v(t), (b) eps_t(t) against the DNS; (c,d) E(k)/(e_v L_c) at t = 14 with the
  kernel wavenumber k_kern = 2 pi / D_K of each run;
- 6: the R-index (eq. 4.7) at x = pi, t = 14;
- 7: (a,c) the filter width Delta, (b,d) the neighbour number: e_v, eps_t and spectra;
- 8: (a-c) e_v of the Lagrangian and Eulerian runs, (d,e) |v| and (f) rho at t = 14;

plus the tables of e_v and eps_t at t = 5, 9, 14 against the DNS, the density deviation
of the fig. 8 runs, the runs with their wall times, and the machine.

Planar (2-D) runs (case.dimension = 2) are drawn and tabled like the others, their spectra
the 2-D ones of ``sphles analyze``, but never against the DNS (the 3-D Taylor-Green
vortex): no DNS curve in a figure of planar runs only, no DNS difference in their table
rows, and a note on the page saying so.
"""
from __future__ import annotations

import html
import json
import math
import string
import time
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .analysis_plots import plot_run_slices, plot_spectra, spectrum_curve  # noqa: E402
from .diagnostics.analyze import config_dimension, read_analysis  # noqa: E402
from .diagnostics.bands import BANDS, run_bands, sfs_pairs, withdrawn_cells  # noqa: E402
from .io.series import read_series  # noqa: E402
from .plots import smooth_dissipation  # noqa: E402
from .reference import dns_series  # noqa: E402
from .study import STUDY_FILE, checkpoint_time  # noqa: E402

#: DNS series drawn and tabled (Incompact3d, Dairay et al. 2017; the paper's Re = 1e4 DNS
#: is not public, Re = 5000 is the closest shipped).
DNS_RE = 5000
TABLE_TIMES = (5.0, 9.0, 14.0)
SPECTRUM_TIME = 14.0
#: times of the band tables (the paper's spectra are at t = 14; t = 9 is near the DNS's
#: dissipation peak); the snapshots must have been analysed
BAND_TIMES = (9.0, 14.0)
TRACER_TIMES = (6.0, 12.0)
DPI = 110


class ReportRun:
    """What the report needs of one run directory."""

    def __init__(self, name, run_dir, label="", figures=None, record=None, planned_config=""):
        self.name, self.dir = name, Path(run_dir)
        self.record = record or {}
        self.config = {}
        p = self.dir / "config.toml"
        if p.exists():
            self.config = tomllib.loads(p.read_text())
        elif planned_config:
            # not started: the configuration the study resolved for it (study.json)
            self.config = tomllib.loads(planned_config)
        self.label = _format_label(label or name, self.config)
        self.figures = {f: _format_label(lab, self.config) for f, lab in (figures or {}).items()}
        self.series = None
        if (self.dir / "series.csv").exists():
            try:
                s = read_series(self.dir / "series.csv")
                if len(s["t"]) >= 1:
                    self.series = s
            except (ValueError, IndexError):
                self.series = None
        self.analysis = read_analysis(self.dir) if self.dir.is_dir() else {}
        self.status = self._status()
        self.eps_t = (smooth_dissipation(self.series["t"], self.series["e_v"], window=0.2)
                      if self.series is not None else None)

    def get(self, section, key, default=None):
        return self.config.get(section, {}).get(key, default)

    @property
    def t_end(self):
        return float(self.get("run", "t_end", 20.0))

    @property
    def t_reached(self):
        return float(self.series["t"][-1]) if self.series is not None else 0.0

    @property
    def method(self):
        return self.get("scheme", "method", "wcmfm")

    @property
    def dimension(self):
        """2 for a planar run, else 3 (``diagnostics.analyze.config_dimension``)."""
        return config_dimension(self.config)

    @property
    def sfs(self):
        return self.get("sfs", "model", "none") != "none" and float(
            self.get("sfs", "filter_width", 0.0)) > 0

    def _status(self):
        """One line on how far the run got (read once: the checkpoint is an HDF5 file)."""
        st = self.record.get("status")
        ck = checkpoint_time(self.dir)
        if ck is not None and ck >= self.t_end * (1 - 1e-12):
            return "complete"
        if st == "failed":
            return f"stopped by the state check at t = {self.t_reached:.3g}"
        if st == "running":
            return f"running (t = {self.t_reached:.3g})"
        if self.series is None:
            return "not started"
        return f"incomplete (t = {self.t_reached:.3g})"


# (plain text for figure titles, HTML) of each scheme.method
METHOD_NAMES = {"wcmfm": ("WCMFM", "WCMFM"), "delta_plus_sph": ("delta+-SPH", "&delta;+-SPH")}


def _both_ways(flags, phrase):
    """' + phrase', ', without and with phrase' or '' as flags are all, some or none set."""
    if flags and all(flags):
        return f" + {phrase}"
    return f", without and with {phrase}" if any(flags) else ""


def fig5_title(runs):
    """Fig. 5's title from what its runs are: their methods, whether WCMFM runs use
    noise mitigation (shifting, density diffusion; delta+-SPH has both by definition)
    and whether they use an SFS model."""
    names = list(dict.fromkeys(METHOD_NAMES.get(r.method, (r.method,))[0] for r in runs))
    wc = [r for r in runs if r.method == "wcmfm"]
    mitigated = [r.get("scheme", "shifting", "auto") not in ("auto", "none")
                 or float(r.get("scheme", "density_diffusion", -1.0)) > 0 for r in wc]
    title = " and ".join(names)
    if len(names) == 1:
        title += _both_ways(mitigated, "noise mitigation")
    elif any(mitigated):
        title += " (WCMFM" + _both_ways(mitigated, "noise mitigation") + ")"
    models = sorted({r.get("sfs", "model", "none").upper() for r in runs if r.sfs})
    return title + _both_ways([r.sfs for r in runs], " / ".join(models) or "SFS")


def _format_label(label, config):
    """``label`` with {n}, {n_ngb}, {f} from the run's configuration."""
    vals = {"n": config.get("case", {}).get("n", "?"),
            "n_ngb": config.get("scheme", {}).get("n_ngb", "?"),
            "f": config.get("sfs", {}).get("filter_width", "?")}
    try:
        label = string.Formatter().vformat(label, (), vals)
    except (KeyError, IndexError, ValueError):
        pass
    return label.replace("^3", "³")


def load_runs(study_dir):
    """(study record, [ReportRun]) of a study directory; without ``study.json`` every
    sub-directory holding a series.csv is a run (no figure tags)."""
    study_dir = Path(study_dir)
    p = study_dir / STUDY_FILE
    if p.exists():
        rec = json.loads(p.read_text())
        runs = []
        for name in rec.get("order", []):
            d = rec.get("definition", {}).get(name, {})
            runs.append(ReportRun(name, study_dir / name, d.get("label", name),
                                  d.get("figures", {}), rec.get("runs", {}).get(name),
                                  d.get("config", "")))
        return rec, runs
    runs = [ReportRun(d.name, d) for d in sorted(study_dir.iterdir())
            if d.is_dir() and (d / "series.csv").exists()]
    return {"name": study_dir.name}, runs


def _value_at(s, key, t):
    """Series value at time t by linear interpolation (nan outside the series)."""
    if s is None or t > s["t"][-1] + 1e-9 or t < s["t"][0] - 1e-9:
        return math.nan
    return float(np.interp(t, s["t"], s[key]))


def _style(run, k):
    return {"color": f"C{k % 10}", "ls": "--" if run.sfs else "-", "lw": 1.5}


def _styles(runs):
    """Each run's line style, the colour counting only the runs with a series (those the
    energy panels draw), so that a run has one colour in a figure's energy and spectra."""
    styles, k = [], 0
    for r in runs:
        styles.append(_style(r, k))
        k += r.series is not None
    return styles


# ------------------------------------------------------------------------------ figures

def plot_energy_panels(runs, path, title, labels, eps=True, dns=True):
    """e_v(t) (and eps_t(t)) of runs against the DNS; returns path or None."""
    runs_l = [(r, lab, st) for r, lab, st in zip(runs, labels, _styles(runs))
              if r.series is not None]
    if not runs_l:
        return None
    n = 2 if eps else 1
    fig, axs = plt.subplots(1, n, figsize=(6.0 * n, 4.4), squeeze=False,
                            constrained_layout=True)
    a1 = axs[0][0]
    a2 = axs[0][1] if eps else None
    if dns and any(r.dimension == 3 for r, _, _ in runs_l):    # the DNS is 3-D
        d = dns_series(DNS_RE)
        a1.plot(d["t"], d["e_v"], "k-", lw=1.2, label=f"DNS Re = {DNS_RE}")
        if eps:
            a2.plot(d["t"], d["eps_t"], "k-", lw=1.2, label=f"DNS Re = {DNS_RE}")
    for r, lab, st in runs_l:
        suffix = "" if r.status == "complete" else f" ({r.status})"
        a1.plot(r.series["t"], r.series["e_v"], label=lab + suffix, **st)
        if eps:
            a2.plot(r.series["t"], r.eps_t, label=lab + suffix, **st)
    a1.set_xlabel("t [s]")
    a1.set_ylabel(r"$e_v$ [m$^2$/s$^2$]")
    a1.set_title("(a) averaged kinetic energy")
    if eps:
        a2.set_xlabel("t [s]")
        a2.set_ylabel(r"$\epsilon_t = -\mathrm{d}e_v/\mathrm{d}t$ [m$^2$/s$^3$]")
        a2.set_title("(b) averaged dissipation rate")
    for a in [a1] + ([a2] if eps else []):
        a.set_xlim(0, max(r.t_end for r, _, _ in runs_l))
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def plot_ev_groups(groups, path, titles):
    """One e_v(t) panel per group of (run, label) (fig. 8a-c); returns path or None."""
    if not any(r.series is not None for g in groups for r, _ in g):
        return None
    n = len(groups)
    fig, axs = plt.subplots(1, n, figsize=(5.0 * n, 4.2), squeeze=False,
                            constrained_layout=True)
    d = dns_series(DNS_RE)
    for ax, g, title in zip(axs[0], groups, titles):
        if any(r.dimension == 3 for r, _ in g):
            ax.plot(d["t"], d["e_v"], "k-", lw=1.2, label=f"DNS Re = {DNS_RE}")
        for k, (r, lab) in enumerate(g):
            if r.series is None:
                continue
            suffix = "" if r.status == "complete" else f" ({r.status})"
            ax.plot(r.series["t"], r.series["e_v"], label=lab + suffix, **_style(r, k))
        ax.set_xlabel("t [s]")
        ax.set_ylabel(r"$e_v$ [m$^2$/s$^2$]")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def plot_spectra_at(runs, labels, path, t, title):
    curves = []
    for r, lab, st in zip(runs, labels, _styles(runs)):
        c = spectrum_curve(r.analysis, t, lab)
        if c is not None:
            curves.append(dict(c, color=st["color"], ls=st["ls"]))
    if not curves:
        return None
    return plot_spectra(curves, path, title=title)


# ------------------------------------------------------------------------------ tables

def _fmt(x, spec=".4f"):
    return "–" if x is None or not math.isfinite(x) else format(x, spec)


def energy_table(runs):
    """Rows of e_v and eps_t at TABLE_TIMES with the relative difference to the DNS (none
    for a planar run; no DNS row when every run is planar)."""
    d = dns_series(DNS_RE)
    dns_e = [float(np.interp(t, d["t"], d["e_v"])) for t in TABLE_TIMES]
    dns_eps = [float(np.interp(t, d["t"], d["eps_t"])) for t in TABLE_TIMES]
    head = ["run"] + [f"e_v({t:g})" for t in TABLE_TIMES] + [f"eps_t({t:g})"
                                                             for t in TABLE_TIMES]
    rows = [[f"DNS Re = {DNS_RE}"] + [_fmt(x) for x in dns_e] + [_fmt(x, ".5f")
                                                                  for x in dns_eps]]
    if runs and all(r.dimension == 2 for r in runs):
        rows = []
    for r in runs:
        if r.series is None:
            continue
        eps = r.eps_t
        cells = [r.label]
        cmp = r.dimension == 3
        for t, ref in zip(TABLE_TIMES, dns_e):
            v = _value_at(r.series, "e_v", t)
            cells.append(_fmt(v) + ("" if not (cmp and math.isfinite(v)) else
                                    f" ({(v / ref - 1) * 100:+.0f} %)"))
        for t, ref in zip(TABLE_TIMES, dns_eps):
            ok = r.series["t"][-1] + 1e-9 >= t
            v = float(np.interp(t, r.series["t"], eps)) if ok else math.nan
            cells.append(_fmt(v, ".5f") + ("" if not (cmp and math.isfinite(v)) else
                                           f" ({(v / ref - 1) * 100:+.0f} %)"))
        rows.append(cells)
    return head, rows


def band_tables(runs, times=BAND_TIMES):
    """[(t, (head, rows) of the band energies, u_pec and R of each analysed run, (head, rows)
    of what each SFS model withdraws per band or None)] at those of ``times`` that some run
    has an analysed snapshot at (``diagnostics/bands.py``)."""
    data = {r.name: run_bands(r.dir, times) for r in runs if r.analysis}
    out = []
    for t in times:
        have = [(r, data[r.name][t]) for r in runs if t in data.get(r.name, {})]
        if not have:
            continue
        head = ["run", "k_kern", "resolved", "deficit", "noise", "u_pec mean / 95th pct",
                "R mean / 5th / 50th / 95th pct"]
        rows = [[r.label, f"{b['k_kern']:.2f}"] + [f"{b['bands'][n]:.3e}" for n, _, _ in BANDS]
                + [f"{b['pec'][0]:.4f} / {b['pec'][1]:.4f}",
                   " / ".join(f"{q:.3f}" for q in b["R"])] for r, b in have]
        by = {r.name: (r, b) for r, b in have}
        prow = []
        for base, sfs, f in sfs_pairs({r.name: r.config for r, _ in have}):
            prow.append([by[sfs][0].label, by[base][0].label, f"{f:g}"]
                        + withdrawn_cells(by[base][1]["bands"], by[sfs][1]["bands"]))
        ptab = (["run with SFS", "run without", "f", "resolved", "deficit", "noise"], prow) \
            if prow else None
        out.append((t, (head, rows), ptab))
    return out


def density_table(runs, times=(2.0, 5.0, 9.0, 14.0, 20.0)):
    """max |rho - rho_ref| / rho_ref at a few times and over the whole run (fig. 8)."""
    head = ["run"] + [f"t = {t:g}" for t in times] + ["max (at t)", "status"]
    rows = []
    for r in runs:
        s = r.series
        if s is None:
            continue
        rho_ref = float(r.get("fluid", "rho_ref", 1.0))
        dev = np.maximum(s["rho_max"] - rho_ref, rho_ref - s["rho_min"]) / rho_ref
        cells = [r.label]
        for t in times:
            if t > s["t"][-1] + 1e-9:
                cells.append("–")
            else:
                i = int(np.searchsorted(s["t"], t - 1e-9))
                cells.append(f"{dev[i] * 100:.1f} %")
        k = int(np.argmax(dev))
        cells += [f"{dev[k] * 100:.1f} % ({s['t'][k]:.1f})", r.status]
        rows.append(cells)
    return head, rows


def runs_table(runs):
    head = ["run", "label", "N", "SFS", "frame / Riemann / tol.", "N_ngb", "status", "steps",
            "wall (run)", "wall (analysis)", "particle-updates/s"]
    rows = []
    for r in runs:
        n = int(r.get("case", "n", 0))
        steps = int(r.series["step"][-1]) if r.series is not None else 0
        wall = float(r.record.get("wall_run", 0.0))
        sfs = (f"{r.get('sfs', 'model')} f = {r.get('sfs', 'filter_width'):g}" if r.sfs
               else "none")
        scheme = (f"{r.get('scheme', 'frame', 'lagrangian')} / "
                  f"{r.get('scheme', 'riemann', 'hllc')} / "
                  f"{r.get('scheme', 'slope_limiter_tolerance', 1)}")
        d = r.dimension
        rate = steps * n ** d / wall if wall > 0 and steps else math.nan
        rows.append([r.name, r.label, f"{n}²" if d == 2 else f"{n}³", sfs, scheme,
                     f"{float(r.get('scheme', 'n_ngb', 0)):g}", r.status, str(steps),
                     _hms(wall), _hms(float(r.record.get("wall_analyze", 0.0))),
                     "–" if not math.isfinite(rate) else f"{rate / 1e6:.3f} M"])
    return head, rows


def _hms(sec):
    if not sec or not math.isfinite(sec):
        return "–"
    sec = int(round(sec))
    return f"{sec // 3600:d}:{sec // 60 % 60:02d}:{sec % 60:02d}"


# ------------------------------------------------------------------------------ page

CSS = """
body { font-family: sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
figure { margin: 1em 0; } figure img { max-width: 100%; height: auto;
       border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.8em 0; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th:first-child, td:first-child, td:nth-child(2), th:nth-child(2) { text-align: left; }
.note { color: #844; } code { background: #f4f4f4; padding: 0 3px; }
"""


def _table_html(head, rows):
    h = "<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"
    for row in rows:
        h += "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
    return h + "</table>"


class Page:
    def __init__(self, outdir):
        self.outdir, self.parts = Path(outdir), []

    def h2(self, text):
        self.parts.append(f"<h2>{html.escape(text)}</h2>")

    def p(self, text, cls=""):
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{text}</p>")

    def figure(self, path, caption):
        if path is None:
            return False
        rel = Path(path).relative_to(self.outdir).as_posix()
        self.parts.append(f'<figure><img src="{html.escape(rel)}" alt="{html.escape(rel)}">'
                          f"<figcaption>{caption}</figcaption></figure>")
        return True

    def missing(self, what):
        self.p(f"Not available yet: {html.escape(what)}.", "note")

    def table(self, head, rows):
        self.parts.append(_table_html(head, rows))


def _tagged(runs, fig):
    return [(r, r.figures[fig]) for r in runs if fig in r.figures]


def _slice_figure(page, tagged, field, t, fname, caption):
    if not tagged:
        return
    path = plot_run_slices([r.dir for r, _ in tagged], page.outdir / fname, field, t,
                           [lab for _, lab in tagged], [r.analysis for r, _ in tagged])
    if not page.figure(path, caption):
        page.missing(f"{field} slices at t = {t:g} (snapshots not analysed yet)")


def write_report(study_dir, outdir=None):
    """Write the report of ``study_dir``; returns the path of index.html."""
    study_dir = Path(study_dir)
    rec, runs = load_runs(study_dir)
    if not runs:
        from .config import ConfigError
        raise ConfigError(f"{study_dir}: no runs (no study.json and no sub-directory with "
                          "series.csv)")
    outdir = Path(outdir) if outdir else study_dir / "report"
    outdir.mkdir(parents=True, exist_ok=True)
    for old in outdir.glob("*.png"):
        old.unlink()
    page = Page(outdir)
    name = rec.get("name", study_dir.name)
    done = sum(r.status == "complete" for r in runs)
    page.p(f"Study <b>{html.escape(name)}</b>: {done} of {len(runs)} runs complete. "
           f"Written {time.strftime('%Y-%m-%d %H:%M')} from <code>{html.escape(str(study_dir))}"
           "</code>. Each run is an ordinary run directory (<code>sphles plot</code> and "
           "<code>sphles analyze</code> work on it). Units: SI (box 2&pi; m, "
           "&rho;<sub>ref</sub> = 1 kg/m<sup>3</sup>, V<sub>0</sub> = 1 m/s). "
           f"DNS: Incompact3d at Re = {DNS_RE} (Dairay et al. 2017), the closest published "
           "series to the paper's Re = 10<sup>4</sup>; &epsilon;<sub>t</sub> of the runs is "
           "&minus;de<sub>v</sub>/dt over a 0.2 s window. Dashed lines: runs with an SFS "
           "model.")
    tagged_any = any(r.figures for r in runs)
    planar = [r for r in runs if r.dimension == 2]
    if planar:
        page.p(f"Planar (2-D) runs: {html.escape(', '.join(r.name for r in planar))}. The DNS "
               "is the 3-D Taylor-Green vortex, so these runs are not compared with it (no "
               "DNS difference in their rows, no DNS curve in a figure of planar runs "
               "only); their spectra are the 2-D ones (N<sub>g</sub><sup>2</sup> grid, "
               "shells in |k|, &Sigma; E dk = e<sub>v</sub> per unit area) and their slices "
               "the plane z = 0.", "note")

    # fig. 4
    t4 = _tagged(runs, "4")
    if t4:
        page.h2("Figure 4: flow structures before and after the dissipation peak")
        for t in TRACER_TIMES:
            _slice_figure(page, t4, "tracer_id", t, f"fig4_tracers_t{t:g}.png",
                          f"Fig. 4(a-d) at t = {t:g} s: particles coloured by their ID "
                          "(flow tracers) in the plane x = &pi;; the circle is one kernel "
                          "support (radius H).")
        sig = [(r, lab) for r, lab in t4 if r.sfs]
        for t in TRACER_TIMES:
            _slice_figure(page, sig, "eta_star", t, f"fig4_eta_star_t{t:g}.png",
                          f"Fig. 4(e,f) at t = {t:g} s: scaled eddy viscosity "
                          "&eta;* = &eta;<sub>SFS</sub>/&eta;.")

    # fig. 5
    t5 = _tagged(runs, "5")
    if t5:
        page.h2("Figure 5: kinetic energy, dissipation and spectra")
        drawn = [r for r, _ in t5 if r.series is not None]  # the panels skip the others
        title = fig5_title(drawn or [r for r, _ in t5])
        page.figure(plot_energy_panels([r for r, _ in t5], outdir / "fig5_energy.png",
                                       title, [lab for _, lab in t5]),
                    "Fig. 5(a,b): e<sub>v</sub>(t) and &epsilon;<sub>t</sub>(t) against the "
                    "DNS.")
        p = plot_spectra_at([r for r, _ in t5], [lab for _, lab in t5],
                            outdir / "fig5_spectra.png", SPECTRUM_TIME,
                            f"scaled spectral energy density, t = {SPECTRUM_TIME:g} s")
        if not page.figure(p, "Fig. 5(c,d): E(k)/(e<sub>v</sub> L<sub>c</sub>) at t = 14 s "
                           "(L<sub>c</sub> = 1 m) with the k<sup>-5/3</sup> guide; dotted: "
                           "each run's kernel wavenumber k<sub>kern</sub> = 2&pi;/D<sub>K"
                           "</sub>. No DNS spectrum is shipped, so panel (c)'s DNS curve is "
                           "absent."):
            page.missing("spectra at t = 14 (snapshots not analysed yet)")

    # fig. 6
    t6 = _tagged(runs, "6")
    if t6:
        page.h2("Figure 6: implicit SFS, the R-index")
        _slice_figure(page, t6, "R", SPECTRUM_TIME, "fig6_R.png",
                      "Fig. 6: R-index (eq. 4.7) at x = &pi;, t = 14 s; "
                      "&tau;<sub>imp</sub>/&rho;vv = R/(1-R), so R = 0.25 is a third. The "
                      "circle is one kernel support.")

    # fig. 7: one pair of panels per method and resolution among the tagged runs
    first7 = True
    for fig, c, plain, title in (("7a", "c", "filter width Delta ({method} + SIGMA{n})",
                                  "the filter width &Delta; ({method} + SIGMA{n})"),
                                 ("7b", "d", "neighbour number N_ngb ({method}{n})",
                                  "the neighbour number N<sub>ngb</sub> ({method}{n})")):
        groups = {}
        for r, lab in _tagged(runs, fig):
            groups.setdefault((r.method, int(r.get("case", "n", 0))), []).append((r, lab))
        # a group none of whose runs has a series yet draws nothing: it neither gets a
        # figure nor makes the others' file names carry a method/resolution tag
        groups = {k: tg for k, tg in groups.items() if any(r.series is not None for r, _ in tg)}
        several = len(groups) > 1
        for (method, n), tg in groups.items():
            if first7:
                page.h2("Figure 7: filter width and neighbour number")
                first7 = False
            tag = f"_{method}_{n}" if several else ""
            res = f", {n}^3" if several else ""
            name_plain, name_html = METHOD_NAMES.get(method, (method, method))
            plain_g = plain.format(method=name_plain, n=res)
            title_g = title.format(method=name_html, n=res.replace("^3", "³"))
            page.figure(plot_energy_panels([r for r, _ in tg],
                                           outdir / f"fig{fig}_energy{tag}.png",
                                           plain_g, [lab for _, lab in tg]),
                        f"Fig. {fig}: influence of {title_g}: e<sub>v</sub> and "
                        "&epsilon;<sub>t</sub>.")
            p = plot_spectra_at([r for r, _ in tg], [lab for _, lab in tg],
                                outdir / f"fig7{c}_spectra{tag}.png", SPECTRUM_TIME,
                                f"spectra at t = {SPECTRUM_TIME:g} s")
            if not page.figure(p, f"Fig. 7{c}: spectra at t = 14 s for {title_g}; dotted: "
                               "k<sub>kern</sub>."):
                page.missing(f"fig. 7{c} spectra ({title_g})")

    # fig. 8
    groups = [_tagged(runs, f) for f in ("8a", "8b", "8c")]
    if any(groups):
        page.h2("Figure 8 (appendix A): Lagrangian and Eulerian frames")
        keep = [(g, t) for g, t in zip(groups, ("(a) same parameters",
                                                "(b) conservative slope limiter (tol. 0)",
                                                "(c) KT + tol. 0")) if g]
        page.figure(plot_ev_groups([g for g, _ in keep], outdir / "fig8_energy.png",
                                   [t for _, t in keep]),
                    "Fig. 8(a-c): e<sub>v</sub>(t) of the Lagrangian and Eulerian runs.")
        sl = _tagged(runs, "8d") + _tagged(runs, "8e")
        _slice_figure(page, sl, "speed", SPECTRUM_TIME, "fig8_speed.png",
                      "Fig. 8(d,e): velocity magnitude |v| at t = 14 s, x = &pi;.")
        _slice_figure(page, _tagged(runs, "8e"), "density", SPECTRUM_TIME,
                      "fig8_density.png",
                      "Fig. 8(f): density &rho; [kg/m<sup>3</sup>] at t = 14 s, x = &pi;.")
        f8 = []
        for g in groups:
            for r, _ in g:
                if r not in f8:
                    f8.append(r)
        page.p("Density deviation max<sub>i</sub> |&rho;<sub>i</sub> - &rho;<sub>ref</sub>|"
               "/&rho;<sub>ref</sub> of the fig. 8 runs (the paper reports 30 % for its "
               "unstable Eulerian run at 256<sup>3</sup>):")
        page.table(*density_table(f8))

    if not tagged_any:
        page.h2("Kinetic energy and dissipation")
        page.figure(plot_energy_panels(runs, outdir / "energy.png", "all runs",
                                       [r.label for r in runs]),
                    "All runs" + (" against the DNS." if len(planar) < len(runs) else "."))

    page.h2(f"e_v and eps_t at t = {', '.join(f'{t:g}' for t in TABLE_TIMES)} against the DNS")
    page.p(f"In brackets: the difference to the DNS at Re = {DNS_RE}. A dash: the run has not "
           "reached that time.")
    page.table(*energy_table(runs))
    bands = band_tables(runs)
    if bands:
        page.h2("Spectral bands: resolved, deficit and noise ranges (the paper's fig. 1)")
        page.p("Energy of the spectrum E(k) in fixed bands in units of the kernel wavenumber "
               "k<sub>kern</sub> = 2&pi;/D<sub>K</sub>: resolved k &le; k<sub>kern</sub>/2, "
               "deficit k<sub>kern</sub>/2 &lt; k &le; k<sub>kern</sub>, noise k &gt; "
               "k<sub>kern</sub>; the peculiar velocity u<sub>pec</sub> = "
               "(|&tau;<sub>imp</sub>|/&rho;)<sup>1/2</sup> (eqs. 4.5&ndash;4.6, mass-weighted "
               "mean and 95th percentile) and the R-index (eq. 4.7). An optimal SFS model "
               "would take energy from the noise in favour of the deficit range; the paper "
               "finds the eddy-viscosity model barely reducing the noise and exacerbating "
               "the deficit. Second table: what each SFS run withdraws per band from the run "
               "that differs from it only in its SFS model (share of that run's band).")
        for t, tab, ptab in bands:
            page.p(f"<b>t = {t:g} s</b>")
            page.table(*tab)
            if ptab:
                page.table(*ptab)
    page.h2("Runs, wall times and the machine")
    page.table(*runs_table(runs))
    m = rec.get("machine", {})
    if m:
        page.p(f"Machine: {html.escape(str(m.get('cpu', '?')))}, {m.get('cores', '?')} cores "
               f"(host {html.escape(str(m.get('host', '?')))}), Python "
               f"{html.escape(str(m.get('python', '?')))}, "
               f"{html.escape(str(m.get('platform', '')))}.")
    if rec.get("base"):
        page.p(f"Base configuration <code>{html.escape(rec['base'])}</code>; study overrides "
               f"<code>{html.escape(' '.join(rec.get('set', [])))}</code>; command-line "
               f"overrides <code>{html.escape(' '.join(rec.get('cli_set', [])) or '-')}"
               "</code>.")
    body = "\n".join(page.parts)
    text = (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>sphles study {html.escape(name)}</title><style>{CSS}</style></head>"
            f"<body><h1>sphles study: {html.escape(name)}</h1>\n{body}\n</body></html>\n")
    from .io.atomic import write_text_atomic
    index = outdir / "index.html"
    write_text_atomic(index, text)
    return index
