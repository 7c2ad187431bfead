"""Command line: ``sphles run | analyze | plot | study | report | bench``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import ConfigError, load_config, schema_markdown


def _cmd_run(args):
    from .integrate import SimulationError
    from .runner import Interrupted, resume, run
    try:
        if args.resume:
            if args.config:
                raise ConfigError("--resume RUN_DIR takes no CONFIG (the run's config.toml "
                                  "is used; change values with --set)")
            out = Path(args.resume)
            resume(out, args.set or [])
        else:
            cfg = load_config(args.config, args.set or [])
            out = Path(args.output or cfg.run.output_dir)
            run(cfg, out, force=args.force)
    except SimulationError:
        return 3
    except Interrupted as e:
        return 128 + e.signum
    from .parallel import world
    if not args.no_plot and world().rank == 0:
        from .plots import plot_energy
        p = plot_energy([out], out / "energy.png")
        print(f"plot: {p}")
    return 0


def _cmd_plot(args):
    from .plots import plot_energy
    out = Path(args.output or (Path(args.run_dirs[0]) / "energy.png"))
    for rd in args.run_dirs:
        if not (Path(rd) / "series.csv").exists():
            raise ConfigError(f"{rd}: no series.csv (not a sphles run directory)")
    labels = args.labels
    if labels is not None and len(labels) != len(args.run_dirs):
        raise ConfigError(f"--labels: {len(labels)} labels for {len(args.run_dirs)} runs")
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_energy(args.run_dirs, out, labels=labels, reference=not args.no_reference)
    print(f"plot: {out}")
    _plot_analysis(args, out.parent, labels)
    return 0


def _plot_analysis(args, outdir, labels):
    """Spectra and slice comparisons from the runs' analysis/ (``sphles analyze``)."""
    from .analysis_plots import default_plot_time, plot_run_slices, plot_run_spectra
    from .diagnostics.analyze import read_analysis, time_tags
    analyses = [read_analysis(rd) for rd in args.run_dirs]
    if not any(analyses):
        print("plot: no analysis/ in these runs (run `sphles analyze RUN_DIR` for spectra "
              "and slices)")
        return
    times = args.time if args.time else [default_plot_time(analyses)]
    outdir = Path(args.out_dir) if args.out_dir else outdir
    outdir.mkdir(parents=True, exist_ok=True)
    for t, tag in zip(times, time_tags(times)):
        p = plot_run_spectra(args.run_dirs, outdir / f"spectrum_{tag}.png", t, labels)
        if p:
            print(f"plot: {p}")
        for field in args.slices:
            p = plot_run_slices(args.run_dirs, outdir / f"{field}_compare_{tag}.png", field,
                                t, labels)
            if p:
                print(f"plot: {p}")


def _cmd_analyze(args):
    from .diagnostics.analyze import AnalyzeOptions, analyze_run
    rd = Path(args.run_dir)
    if not rd.is_dir():
        raise ConfigError(f"{rd}: not a directory")
    opts = AnalyzeOptions(grid_size=args.grid, grid_method=args.grid_method,
                          slice_axis=args.slice_axis, slice_position=args.slice_position,
                          pixels=args.pixels, slices=not args.no_slices,
                          xdmf=not args.no_xdmf, times=args.time, kernel=args.kernel,
                          eta=args.eta)
    try:
        res = analyze_run(rd, opts)
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None
    from .analysis_plots import draw_snapshot_slices
    for r in res:
        draw_snapshot_slices(r, rd / "analysis")
    total = sum(r.seconds for r in res)
    print(f"analyze: {len(res)} snapshots in {total:.1f} s; output {rd / 'analysis'}")
    return 0


def _cmd_study(args):
    from .study import main_study
    rc, report_dir = main_study(args)
    if report_dir is not None:
        from .report import write_report
        print(f"report: {write_report(report_dir)}")
    return rc


def _cmd_report(args):
    from .report import write_report
    rd = Path(args.study_dir)
    if not rd.is_dir():
        raise ConfigError(f"{rd}: not a directory")
    print(f"report: {write_report(rd, Path(args.output) if args.output else None)}")
    return 0


def _cmd_bench(args):
    from .bench import main as bench_main
    return bench_main(args)


def build_parser():
    p = argparse.ArgumentParser(prog="sphles", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a TOML configuration")
    r.add_argument("config", nargs="?", help="TOML file (defaults are used if omitted)")
    r.add_argument("--output", "-o", help="output directory (default: run.output_dir)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a configuration value (TOML syntax), repeatable")
    r.add_argument("--no-plot", action="store_true", help="do not draw energy.png")
    r.add_argument("--force", action="store_true",
                   help="overwrite an output directory that holds a previous run")
    r.add_argument("--resume", metavar="RUN_DIR",
                   help="continue RUN_DIR from its checkpoint.h5 (bit for bit)")
    r.add_argument("--help-config", action="store_true",
                   help="print every configuration option and exit")
    r.set_defaults(func=_cmd_run)
    an = sub.add_parser("analyze", help="spectra, implicit SFS, R-index, slices and XDMF "
                        "of a run's snapshots (into RUN_DIR/analysis/)")
    an.add_argument("run_dir")
    an.add_argument("--grid", type=int, default=None, metavar="N_G",
                    help="spectrum grid cells per dimension (default N^(1/3))")
    an.add_argument("--grid-method", choices=("nearest", "kernel"), default="nearest",
                    help="particles to grid: nearest particle (default) or kernel "
                    "interpolation")
    an.add_argument("--time", type=float, nargs="+", metavar="T",
                    help="analyse only the snapshots at these times")
    an.add_argument("--slice-axis", choices=("x", "y", "z"), default="x",
                    help="normal of the slice plane (default x)")
    an.add_argument("--slice-position", type=float, default=None,
                    help="position of the slice plane (default: box centre, x = pi)")
    an.add_argument("--pixels", type=int, default=256, help="slice pixels per side")
    an.add_argument("--no-slices", action="store_true", help="skip the slice images")
    an.add_argument("--no-xdmf", action="store_true", help="do not write XDMF files")
    an.add_argument("--kernel", default=None, help="kernel for tau_imp (default: the run's)")
    an.add_argument("--eta", type=float, default=None,
                    help="dynamic viscosity for eta* (default: the run's)")
    an.set_defaults(func=_cmd_analyze)
    pl = sub.add_parser("plot", help="plot e_v(t), eps_t(t) of one or more runs, and their "
                        "spectra and slices if analysed")
    pl.add_argument("run_dirs", nargs="+")
    pl.add_argument("--output", "-o", help="PNG path (default RUN_DIR/energy.png)")
    pl.add_argument("--no-reference", action="store_true", help="omit the DNS curves")
    pl.add_argument("--labels", nargs="+", help="legend labels, one per run")
    pl.add_argument("--time", type=float, nargs="+", metavar="T",
                    help="times of the spectrum/slice figures (default 14, else the latest "
                    "analysed)")
    pl.add_argument("--slices", nargs="*", default=["R"], metavar="FIELD",
                    help="slice fields to compare side by side (default R; e.g. eta_star "
                    "speed tracer_id)")
    pl.add_argument("--out-dir", help="directory of the spectrum and slice figures "
                    "(default: that of --output)")
    pl.set_defaults(func=_cmd_plot)
    st = sub.add_parser("study", help="run a study: several runs from one base configuration "
                        "(resumable), then write its report")
    st.add_argument("study", help="study TOML file (e.g. examples/studies/paper_small.toml)")
    st.add_argument("--output", "-o", help="study directory (default runs/studies/<name>)")
    st.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                    help="override for every run, after the study's own (repeatable)")
    st.add_argument("--jobs", "-j", type=int, default=1,
                    help="runs at a time, each with cores/jobs threads (default 1)")
    st.add_argument("--force", action="store_true",
                    help="redo every run, even finished ones")
    st.add_argument("--redo", nargs="+", metavar="NAME", help="redo these runs")
    st.add_argument("--only", nargs="+", metavar="PATTERN",
                    help="run only the runs these names or shell patterns match (e.g. "
                         "'*_hi'); the others are left as they are")
    st.add_argument("--dry-run", action="store_true",
                    help="print what would be done and exit")
    st.add_argument("--progress-interval", type=float, default=30.0,
                    help="seconds between study progress lines (default 30)")
    st.add_argument("--no-report", action="store_true",
                    help="do not write DIR/report/ at the end")
    st.set_defaults(func=_cmd_study)
    rp = sub.add_parser("report", help="an HTML report of a study directory "
                        "(DIR/report/index.html with its figures)")
    rp.add_argument("study_dir")
    rp.add_argument("--output", "-o", help="report directory (default STUDY_DIR/report)")
    rp.set_defaults(func=_cmd_report)
    b = sub.add_parser("bench", help="time full steps of the Taylor-Green vortex")
    b.add_argument("--n", type=int, nargs="+", default=[32])
    b.add_argument("--n-ngb", type=float, default=128.0)
    b.add_argument("--precision", choices=("float64", "float32"), default="float64")
    b.add_argument("--threads", type=int, nargs="+", default=[0],
                   help="thread counts to run (0: all); e.g. --threads 1 2")
    b.add_argument("--backend", choices=("cpu", "cuda"), default="cpu",
                   help="backend to time (cuda: one GPU; pip install -e .[cuda])")
    b.add_argument("--steps", type=int, default=5)
    b.add_argument("--repeats", type=int, default=3)
    b.add_argument("--json", help="write the results as JSON to this path")
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["run"] and "--help-config" in argv:
        print(schema_markdown())
        return 0
    args = build_parser().parse_args(argv)
    from .parallel import MPIUnavailable, world
    try:
        comm = world()
    except MPIUnavailable as e:
        print(f"sphles: error: {e}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except ConfigError as e:
        if comm.rank == 0:       # every rank finds the same error; one prints it
            print(f"sphles: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sphles: interrupted", file=sys.stderr)
        return 130
    except Exception:
        if not comm.parallel:
            raise
        # an unexpected error on one rank: print it and end every rank (no rank waits
        # forever in a collective the failed one will never reach)
        import traceback
        traceback.print_exc()
        sys.stderr.flush()
        comm.comm.Abort(1)


if __name__ == "__main__":
    sys.exit(main())
