"""``flatfloor floor``: look at floor maps.

    flatfloor floor show [MAP] [-o OUT.png] [--circle] [--full] [--platform NAME|FILE]
    flatfloor floor info [MAP] [--platform NAME|FILE]

``MAP`` is ``default`` (the shipped map), ``flat``, or the path of a map PNG (its YAML
beside it) or of a map YAML. The floor's push (``m g |grad h|``) is quoted for the
platform given (default: the ESA platform).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from flatfloor.model.floor import GRAVITY, Floor
from flatfloor.model.platform import Platform

_MAP_HELP = "'default' (shipped map), 'flat', or a map PNG / YAML path (default: %(default)s)"
_PLATFORM_HELP = ("platform whose mass the push is quoted for: a shipped name (default, freeflyer, ...) "
                  "or a platform YAML (default: %(default)s)")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("floor", help="show or describe a floor elevation map",
                                   description="Show or describe a floor elevation map.")
    sub = parser.add_subparsers(dest="floor_command", metavar="ACTION", required=True)

    show = sub.add_parser("show", help="draw a map: height, slope arrows, floor area",
                          description="Draw a floor map (height in colour, downhill arrows, floor-area outline) "
                                      "to an image file.")
    show.add_argument("map", nargs="?", default="default", metavar="MAP", help=_MAP_HELP)
    show.add_argument("-o", "--output", default="floor.png", metavar="OUT",
                      help="image to write, format from the suffix (default: %(default)s)")
    show.add_argument("--circle", action="store_true",
                      help="draw the paper's test circle (radius 0.5 m about (0.5, 2.0))")
    show.add_argument("--full", action="store_true", help="show the whole map, not only the floor area")
    show.add_argument("--dpi", type=int, default=120, help="resolution of the image (default: %(default)s)")
    show.add_argument("--platform", default="default", metavar="NAME|FILE", help=_PLATFORM_HELP)
    show.set_defaults(func=_show)

    info = sub.add_parser("info", help="print a map's grid, extent, floor area and relief",
                          description="Print a floor map's grid, extent, floor area and relief.")
    info.add_argument("map", nargs="?", default="default", metavar="MAP", help=_MAP_HELP)
    info.add_argument("--platform", default="default", metavar="NAME|FILE", help=_PLATFORM_HELP)
    info.set_defaults(func=_info)


def _check_image_output(output: str, dpi: int) -> None:
    """Refuse an image path whose format matplotlib cannot write, a missing folder or
    a non-positive ``--dpi``, before any drawing."""
    from pathlib import Path

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from flatfloor.core.errors import ConfigError

    if dpi < 1:
        raise ConfigError(f"--dpi {dpi}: expected a positive resolution in dots per inch, e.g. --dpi 120")
    path = Path(output)
    formats = sorted(FigureCanvasAgg(Figure()).get_supported_filetypes())
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in formats:
        raise ConfigError(f"-o {output}: unknown image format {path.suffix or '(no suffix)'!r}; "
                          f"use one of {', '.join('.' + f for f in formats)}")
    if not path.absolute().parent.is_dir():
        raise ConfigError(f"-o {output}: the folder {path.absolute().parent} does not exist; create it first")


def _show(args: argparse.Namespace) -> int:
    from flatfloor.viz.floor_plot import PAPER_CIRCLE, save_floor_figure

    platform = Platform.load(args.platform)
    _check_image_output(args.output, args.dpi)
    floor = Floor.load(args.map)
    path = save_floor_figure(floor, args.output, dpi=args.dpi, full_extent=args.full,
                             circle=PAPER_CIRCLE if args.circle else None, mass=platform.mass,
                             platform_name=platform.name)
    print(path)
    return 0


def _info(args: argparse.Namespace) -> int:
    platform = Platform.load(args.platform)
    floor = Floor.load(args.map)
    xa, xb, ya, yb = floor.floor_area
    print(f"floor: {floor.name}")
    if floor.is_flat:
        print("flat: zero height and zero push everywhere")
        print(f"nominal floor area: x [{xa:g}, {xb:g}] m, y [{ya:g}, {yb:g}] m")
        return 0
    ex = floor.extent
    ny, nx = floor.shape
    x, y = floor.node_coordinates()
    inside = np.ix_((y >= ya) & (y <= yb), (x >= xa) & (x <= xb))
    gy, gx = np.gradient(floor.heights, floor.cell)
    slope = np.hypot(gx, gy)[inside]
    print(f"grid: {nx} x {ny} nodes, cell {floor.cell:g} m")
    print(f"extent: x [{ex[0]:g}, {ex[1]:g}] m, y [{ex[2]:g}, {ex[3]:g}] m")
    print(f"floor area: x [{xa:g}, {xb:g}] m, y [{ya:g}, {yb:g}] m")
    print(f"relief on the floor area: {floor.relief() * 1e3:.3f} mm peak-to-peak")
    print(f"slope on the floor area: rms {math.sqrt(np.mean(slope**2)):.3g}, max {slope.max():.3g} (m/m)")
    push = platform.mass * GRAVITY * slope
    print(f"push m g |slope| on {platform.name} ({platform.mass:g} kg): rms {math.sqrt(np.mean(push**2)):.3g} N, "
          f"max {push.max():.3g} N")
    gen = floor.metadata.get("generator")
    if isinstance(gen, dict):
        if "seed" in gen:
            print(f"generator seed: {gen['seed']}")
        circle = gen.get("circle")
        if isinstance(circle, dict) and {"centre", "radius"} <= set(circle):
            # The generator's own push figures are for the platform it was made for; recompute them.
            (cx, cy), r = circle["centre"], float(circle["radius"])
            phi = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
            states = np.zeros((phi.size, 7))
            states[:, 0], states[:, 1] = cx + r * np.cos(phi), cy + r * np.sin(phi)
            states[:, 2] = float(circle.get("heading", 0.0))
            wrench = floor.wrench(states, platform)
            force = np.hypot(wrench[:, 0], wrench[:, 1])
            print(f"push along the generator's circle (r {r:g} m about ({cx:g}, {cy:g})) on {platform.name}: "
                  f"rms {math.sqrt(np.mean(force**2)):.3g} N, max {force.max():.3g} N, "
                  f"torque rms {math.sqrt(np.mean(wrench[:, 2]**2)):.3g} N m")
    return 0
