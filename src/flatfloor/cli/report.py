"""``flatfloor report``: one self-contained HTML page of a run folder.

    flatfloor report RUN_DIR [-o RUN_DIR/report.html] [--video FILE.mp4] [--no-figures]
"""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report", help="write a self-contained HTML report of a run folder",
        description="Write RUN_DIR/report.html: metrics, the paper's Table 2 beside them when the run is one "
                    "of its cases, the figures and the video (RUN_DIR/run.mp4 or any *.mp4), all inlined.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder written by 'flatfloor run' or 'simulate'")
    p.add_argument("-o", "--output", default=None, metavar="FILE", help="HTML file (default: RUN_DIR/report.html)")
    p.add_argument("--video", default=None, metavar="FILE", help="MP4 to inline (default: RUN_DIR/run.mp4 or any *.mp4)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures when the folder has none")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flatfloor.io.runfolder import read_run
    from flatfloor.viz.report import write_report

    path = write_report(read_run(args.run_dir), args.output, make_figures=not args.no_figures, video=args.video)
    print(path)
    return 0
