"""Command line: ``sphles run | plot | bench``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import ConfigError, load_config, schema_markdown


def _cmd_run(args):
    from .integrate import SimulationError
    from .runner import run
    cfg = load_config(args.config, args.set or [])
    out = Path(args.output or cfg.run.output_dir)
    try:
        run(cfg, out)
    except SimulationError:
        return 3
    if not args.no_plot:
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
    plot_energy(args.run_dirs, out, reference=not args.no_reference)
    print(f"plot: {out}")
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
    r.add_argument("--help-config", action="store_true",
                   help="print every configuration option and exit")
    r.set_defaults(func=_cmd_run)
    pl = sub.add_parser("plot", help="plot e_v(t), eps_t(t) of one or more runs")
    pl.add_argument("run_dirs", nargs="+")
    pl.add_argument("--output", "-o", help="PNG path (default RUN_DIR/energy.png)")
    pl.add_argument("--no-reference", action="store_true", help="omit the DNS curves")
    pl.set_defaults(func=_cmd_plot)
    b = sub.add_parser("bench", help="time full steps of the Taylor-Green vortex")
    b.add_argument("--n", type=int, nargs="+", default=[32])
    b.add_argument("--n-ngb", type=float, default=128.0)
    b.add_argument("--precision", choices=("float64", "float32"), default="float64")
    b.add_argument("--threads", type=int, default=0)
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
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"sphles: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
