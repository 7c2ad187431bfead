"""Figures of the turbulence diagnostics: slices (paper figs. 4, 6, 8d) and spectra (fig. 5c,d).

Every figure has a fixed size in pixels (``SLICE_SIZE_PX``, ``SPECTRUM_SIZE_PX``,
``panel_size_px``), saved without tight bounding boxes, so scripts and tests can rely on it.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from .diagnostics.analyze import read_analysis  # noqa: E402

DPI = 100
SLICE_FIGSIZE = (5.6, 4.6)
SLICE_SIZE_PX = (560, 460)            # (width, height)
SPECTRUM_FIGSIZE = (6.4, 4.8)
SPECTRUM_SIZE_PX = (640, 480)
PANEL_W, PANEL_H = 3.6, 3.4           # inches per panel of a comparison figure
CBAR_W = 1.0                          # inches added for the shared colour bar

#: Per-field drawing defaults: colour map, colour-bar label, value range policy.
SLICE_STYLE = {
    "R": {"cmap": "inferno", "label": r"$R$ (eq. 4.7)", "vmin": 0.0, "vmax": 0.25,
          "title": "R-index"},
    "eta_star": {"cmap": "viridis", "label": r"$\eta^* = \eta_{SFS}/\eta$", "vmin": 0.0,
                 "title": "scaled eddy viscosity"},
    "speed": {"cmap": "jet", "label": r"$|\mathbf{v}|$", "vmin": 0.0,
              "title": "velocity magnitude"},
    "density": {"cmap": "RdBu_r", "label": r"$\rho$", "title": "density"},
    "tracer_id": {"cmap": "turbo", "label": "particle ID", "full": True,
                  "title": "tracer: particle ID"},
    "tracer_x0": {"cmap": "twilight", "label": r"initial $x$", "full": True,
                  "title": "tracer: initial x"},
    "tracer_y0": {"cmap": "twilight", "label": r"initial $y$", "full": True,
                  "title": "tracer: initial y"},
    "tracer_z0": {"cmap": "twilight", "label": r"initial $z$", "full": True,
                  "title": "tracer: initial z"},
}


def field_title(field):
    """Human-readable name of a slice field."""
    return SLICE_STYLE.get(field, {}).get("title", field)
# Ranges: vmin/vmax fixed where given; otherwise the data minimum and the 99.5th
# percentile (the full data range for the tracers, "full").


def panel_size_px(ncols, nrows=1):
    """Pixel size (width, height) of :func:`plot_slice_panels` output."""
    return int(round((PANEL_W * ncols + CBAR_W) * DPI)), int(round(PANEL_H * nrows * DPI))


def _range(image, style, vmin, vmax):
    img = np.asarray(image, dtype=np.float64)
    fin = img[np.isfinite(img)]
    lo = vmin if vmin is not None else style.get("vmin")
    hi = vmax if vmax is not None else style.get("vmax")
    if lo is None:
        lo = float(fin.min()) if fin.size else 0.0
    if hi is None:
        if not fin.size:
            hi = 1.0
        else:
            hi = float(fin.max() if style.get("full") else np.percentile(fin, 99.5))
    if not hi > lo:
        hi = lo + (abs(lo) if lo != 0 else 1.0)
    return lo, hi


def _kernel_circle(ax, extent, radius):
    """A circle of the kernel support radius H (diameter D_K) in the upper right corner."""
    if radius is None or not (radius > 0):
        return
    x1, y1 = extent[1], extent[3]
    ax.add_patch(Circle((x1 - 1.15 * radius, y1 - 1.15 * radius), radius, fill=False,
                        ec="white", lw=1.0))


def _draw(ax, image, extent, field, vmin, vmax, cmap, kernel_radius, axes_labels):
    style = SLICE_STYLE.get(field, {"cmap": "viridis", "label": field})
    lo, hi = _range(image, style, vmin, vmax)
    im = ax.imshow(image, origin="lower", extent=extent, cmap=cmap or style["cmap"],
                   vmin=lo, vmax=hi, interpolation="nearest")
    _kernel_circle(ax, extent, kernel_radius)
    ax.set_xlabel(axes_labels[0])
    ax.set_ylabel(axes_labels[1])
    ax.set_aspect("equal")
    return im, style.get("label", field), _extend(image, lo, hi)


def _extend(image, lo, hi):
    """Colour-bar arrows where the data run beyond the colour range."""
    img = np.asarray(image, dtype=np.float64)
    fin = img[np.isfinite(img)]
    if not fin.size:
        return "neither"
    below, above = bool(fin.min() < lo), bool(fin.max() > hi)
    return {(False, False): "neither", (True, False): "min", (False, True): "max",
            (True, True): "both"}[(below, above)]


def _offset_in_label(fig, cbar, label):
    """Move matplotlib's colour-bar offset text (e.g. "1e-5+1.0019" for a nearly uniform
    field), which would land on the title, into the colour-bar label."""
    fig.canvas.draw()
    off = cbar.ax.yaxis.get_offset_text()
    text = off.get_text()
    if text:
        off.set_visible(False)
        cbar.set_label(f"{label}  [ticks: {text}]")
    return cbar


def plot_slice(image, extent, path, field, title="", vmin=None, vmax=None, cmap=None,
               kernel_radius=None, axes_labels=("y", "z")):
    """One slice image with a colour bar, ``SLICE_SIZE_PX`` pixels."""
    fig, ax = plt.subplots(figsize=SLICE_FIGSIZE)
    im, label, ext = _draw(ax, image, extent, field, vmin, vmax, cmap, kernel_radius,
                           axes_labels)
    _offset_in_label(fig, fig.colorbar(im, ax=ax, label=label, fraction=0.046, pad=0.04,
                                       extend=ext), label)
    ax.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.86, bottom=0.11, top=0.92)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def plot_slice_panels(panels, path, field, vmin=None, vmax=None, cmap=None,
                      axes_labels=("y", "z"), suptitle=""):
    """Several slices side by side with one shared colour range and colour bar.

    ``panels``: list of dicts with keys image, extent, title and optionally kernel_radius.
    """
    n = len(panels)
    width = PANEL_W * n + CBAR_W
    fig, axs = plt.subplots(1, n, figsize=(width, PANEL_H), squeeze=False)
    style = SLICE_STYLE.get(field, {})
    allv = np.concatenate([np.asarray(p["image"], float).ravel() for p in panels])
    lo, hi = _range(allv, style, vmin, vmax)
    im = None
    for ax, p in zip(axs[0], panels):
        im, label, _ = _draw(ax, p["image"], p["extent"], field, lo, hi, cmap,
                             p.get("kernel_radius"), axes_labels)
        ax.set_title(p.get("title", ""), fontsize=9)
    fig.subplots_adjust(left=0.6 / width, right=(PANEL_W * n - 0.1) / width, bottom=0.13,
                        top=0.86, wspace=0.35)
    cax = fig.add_axes([(PANEL_W * n + 0.1) / width, 0.15, 0.15 / width, 0.68])
    _offset_in_label(fig, fig.colorbar(im, cax=cax, label=label, extend=_extend(allv, lo, hi)),
                     label)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def plot_spectra(curves, path, title="", guide=True, L_c=1.0):
    """E(k) / (e_v L_c) of several runs on log axes, ``SPECTRUM_SIZE_PX`` pixels.

    ``curves``: list of dicts with keys k, E, e_v, label and optionally color, ls, k_kern
    (marked by a dotted vertical line in the curve's colour) and k_nyquist.  The y range
    spans at most 8 decades below the maximum.  The shell k = 0 (mean flow)
    is not drawn.  A k^(-5/3) guide is drawn through the first curve at k = 3.
    """
    fig, ax = plt.subplots(figsize=SPECTRUM_FIGSIZE)
    kmax = 1.0
    ymin, ymax = np.inf, 0.0
    kern_drawn = []
    for c in curves:
        k, E = np.asarray(c["k"]), np.asarray(c["E"])
        sel = (k > 0) & (E > 0)
        y = E[sel] / (c["e_v"] * L_c)
        (ln,) = ax.loglog(k[sel], y, lw=1.4, label=c.get("label", ""),
                          color=c.get("color"), ls=c.get("ls", "-"))
        if y.size:
            kmax = max(kmax, float(k[sel].max()))
            ymin = min(ymin, float(y.min()))
            ymax = max(ymax, float(y.max()))
        kk = c.get("k_kern")
        if kk is not None and math.isfinite(kk):
            lab = None
            if not any(abs(kk - d) < 1e-2 * kk for d in kern_drawn):
                lab = rf"$k_{{kern}} = 2\pi/D_K$ = {kk:.3g}"
                kern_drawn.append(kk)
            ax.axvline(kk, color=ln.get_color(), ls=":", lw=1.2, label=lab)
    if guide and curves:
        c = curves[0]
        k, E = np.asarray(c["k"]), np.asarray(c["E"])
        k0 = 3.0 if kmax >= 3.0 else 1.0
        i0 = int(np.argmin(np.abs(k - k0)))
        if E[i0] > 0:
            y0 = E[i0] / (c["e_v"] * L_c)
            kg = np.geomspace(k0, max(kmax, k0 * 2.0), 20)
            ax.loglog(kg, 2.0 * y0 * (kg / k0) ** (-5.0 / 3.0), "k--", lw=1.0,
                      label=r"$k^{-5/3}$")
    if np.isfinite(ymin) and ymax > 0:
        ax.set_ylim(max(ymin * 0.5, ymax * 1e-8), ymax * 3.0)
    ax.set_xlabel(r"$k$")
    ax.set_ylabel(r"$E(k)\,/\,(e_v L_c)$")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.13, right=0.96, bottom=0.11, top=0.92)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


# --------------------------------------------------------------------------------------
# Several run directories (``sphles plot``): read RUN_DIR/analysis/analysis.h5.

def _closest(entries, t):
    """The analysed snapshot whose time is closest to t (None if there is none)."""
    if not entries:
        return None
    return min(entries.values(), key=lambda e: (abs(float(e["attrs"]["Time"]) - t),
                                                -int(e["attrs"].get("Step", 0))))


def default_plot_time(analyses, preferred=14.0):
    """``preferred`` if some run has it, else the latest analysed time of the first run
    that has any."""
    times = [float(e["attrs"]["Time"]) for a in analyses for e in a.values()]
    if not times:
        return None
    if any(abs(t - preferred) <= 1e-6 * preferred for t in times):
        return preferred
    first = next(a for a in analyses if a)
    return max(float(e["attrs"]["Time"]) for e in first.values())


def _label(base, entry, t):
    ts = float(entry["attrs"]["Time"])
    return base if abs(ts - t) <= 1e-6 * max(1.0, abs(t)) else f"{base} (t = {ts:g})"


def draw_snapshot_slices(result, outdir):
    """``<field>_<tag>.png`` of each slice in an analysed snapshot
    (``diagnostics.analyze.SnapshotResult``); the paths are appended to ``result.files``."""
    for name, img in result.slices.items():
        png = Path(outdir) / f"{name}_{result.tag}.png"
        plot_slice(img, result.extent, png, name,
                   title=f"{field_title(name)},  t = {result.time:g},  {result.plane}",
                   kernel_radius=result.kernel_radius, axes_labels=result.axes_labels)
        result.files.append(png)
    return result.files


def spectrum_curve(entries, t, label):
    """The :func:`plot_spectra` curve of the analysed snapshot closest to time t
    (``entries`` as from ``read_analysis``), or None if it has no spectrum."""
    e = _closest(entries, t)
    if e is None or e["spectrum"] is None:
        return None
    a = e["attrs"]
    return {"k": e["spectrum"][0], "E": e["spectrum"][1], "e_v": float(a["e_v"]),
            "k_kern": float(a["k_kern"]), "label": _label(label, e, t)}


def _analyses(run_dirs, analyses):
    return analyses if analyses is not None else [read_analysis(rd) for rd in run_dirs]


def plot_run_spectra(run_dirs, path, t, labels=None, analyses=None):
    """E(k)/(e_v L_c) at time t (closest analysed snapshot) of several runs; returns the
    path, or None if no run has an analysed spectrum.  ``analyses``: the runs'
    ``read_analysis`` results if already loaded."""
    curves = [spectrum_curve(a, t, labels[i] if labels else Path(rd).name)
              for i, (rd, a) in enumerate(zip(run_dirs, _analyses(run_dirs, analyses)))]
    curves = [c for c in curves if c is not None]
    if not curves:
        return None
    return plot_spectra(curves, path, title=f"spectrum at t = {t:g}")


def plot_run_slices(run_dirs, path, field, t, labels=None, analyses=None):
    """The slice ``field`` at time t of several runs side by side with one colour bar;
    returns the path, or None if no run has that slice.  ``analyses``: the runs'
    ``read_analysis`` results if already loaded."""
    panels, axes = [], ("y", "z")
    for i, (rd, entries) in enumerate(zip(run_dirs, _analyses(run_dirs, analyses))):
        e = _closest(entries, t)
        if e is None or field not in e["slices"]:
            continue
        a = e["attrs"]
        base = labels[i] if labels else Path(rd).name
        panels.append({"image": e["slices"][field], "extent": tuple(a["slice_extent"]),
                       "kernel_radius": float(a["H_mean"]), "title": _label(base, e, t)})
        ax = str(a.get("slice_axes", "yz"))
        axes = (ax[0], ax[1])
        where = f"{a.get('slice_axis', 'x')} = {float(a.get('slice_position', np.nan)):.4g}"
    if not panels:
        return None
    return plot_slice_panels(panels, path, field, axes_labels=axes,
                             suptitle=f"{field_title(field)} at t = {t:g}, {where}")
