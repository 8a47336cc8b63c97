"""``flatfloor plot``: (re)draw the figures of a run folder into RUN_DIR/figures/.

    flatfloor plot RUN_DIR [--dpi 110]
"""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot", help="draw a run folder's figures (ground track, coordinates, velocities, actuation, ...)",
        description="Draw the figures of a run folder (like the paper's Figs. 5-8) as PNG into RUN_DIR/figures/.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder written by 'flatfloor run' or 'simulate'")
    p.add_argument("--dpi", type=int, default=110, help="resolution of the PNG files (default: %(default)s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flatfloor.core.errors import ConfigError
    from flatfloor.io.runfolder import read_run
    from flatfloor.viz.figures import plot_run

    if args.dpi < 1:
        raise ConfigError(f"--dpi {args.dpi}: expected a positive resolution in dots per inch, e.g. --dpi 110")
    for path in plot_run(read_run(args.run_dir), dpi=args.dpi):
        print(path)
    return 0
