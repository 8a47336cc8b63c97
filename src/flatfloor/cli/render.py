"""``flatfloor render``: a video of a run folder (MuJoCo scene, offscreen).

    flatfloor render RUN_DIR [-o run.mp4] [--gif] [--camera top|follow|oblique]
                     [--speedup 10] [--width 640 --height 480] [--fps 30]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flatfloor.core.errors import FlatfloorError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render", help="render a run folder to an MP4 (or GIF) video",
        description="Replay a run folder in a MuJoCo scene (stack, thrusters with plumes, wheel, floor "
                    "coloured by height with exaggerated relief, reference and ground track) and write an "
                    "H.264 MP4. Needs the 'viz' extra and an offscreen OpenGL (EGL or OSMesa).",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder written by 'flatfloor run' or 'simulate'")
    p.add_argument("-o", "--output", default=None, metavar="FILE",
                   help="video file, .mp4 (or .gif for a GIF only); default RUN_DIR/run.mp4")
    p.add_argument("--gif", action="store_true", help="also write a GIF beside the MP4 (<= 15 fps, <= 480 px wide)")
    p.add_argument("--camera", choices=("top", "follow", "oblique"), default="top", help="view (default: %(default)s)")
    p.add_argument("--speedup", type=float, default=10.0, help="run seconds per video second (default: %(default)s)")
    p.add_argument("--width", type=int, default=640, help="frame width, even (default: %(default)s)")
    p.add_argument("--height", type=int, default=480, help="frame height, even (default: %(default)s)")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate (default: %(default)s)")
    p.add_argument("--start", type=float, default=None, metavar="S", help="first run time to show (s)")
    p.add_argument("--end", type=float, default=None, metavar="S", help="last run time to show (s)")
    p.add_argument("--relief", type=float, default=0.04, metavar="M",
                   help="peak-to-peak height the floor relief is exaggerated to on screen, m (default: %(default)s)")
    p.add_argument("--shadows", action="store_true", help="cast shadows (about twice as slow with software GL)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        from flatfloor.viz import render
    except ImportError as exc:
        raise FlatfloorError(f"rendering needs the 'viz' extra ({exc}); install it: pip install -e '.[viz]'") from exc
    from tqdm import tqdm

    from flatfloor.io.runfolder import read_run

    run_folder = read_run(args.run_dir)
    if args.output is not None and not Path(args.output).absolute().parent.is_dir():
        raise FlatfloorError(f"-o {args.output}: the folder {Path(args.output).absolute().parent} does not exist; "
                             "create it first")
    options = render.RenderOptions(
        camera=args.camera, speedup=args.speedup, width=args.width, height=args.height, fps=args.fps,
        relief_height=args.relief, t_start=args.start, t_end=args.end, shadows=args.shadows,
    )
    backend = render.gl_backend()
    bar = tqdm(total=None, unit="frame", desc=f"render ({backend})", file=sys.stderr, disable=args.quiet)

    def progress(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
            bar.refresh()
        bar.update(done - bar.n)

    try:
        paths = render.render_run(run_folder, args.output, options, gif=args.gif, progress=progress)
    finally:
        bar.close()
    for path in paths:
        print(path)
    return 0
