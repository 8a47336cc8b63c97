"""``flatfloor plan``: plan minimum-effort trajectories through waypoints.

    flatfloor plan circle -o plan.json
    flatfloor plan my_waypoints.yaml -o plan.json --knots 31
    flatfloor plan line --set planner.R=2.0 --platform my_platform.yaml --floor flat

The scenario is a built-in name (``circle``, ``line``, ``semicircle``) or a YAML file
with a ``waypoints:`` list and any config sections (``planner:``, ``platform:``,
``floor:``); the config is resolved as for ``flatfloor run`` and planned with the
planner its ``planner:`` section names, on its platform and floor. The plan file
(JSON, or NPZ by suffix) holds the trajectory (``t``, ``x``, ``u``, ``xdot``) and the
solver's statistics; :meth:`flatfloor.core.trajectory.Trajectory.load` and
:meth:`flatfloor.planning.Plan.load` read it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from flatfloor.cli._config import add_config_arguments, config_from_args
from flatfloor.planning import SegmentResult, scenario_names


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan`` command."""
    p = subparsers.add_parser(
        "plan",
        help="plan minimum-effort trajectories through waypoints (the config's planner)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help=f"a waypoint YAML file, or one of {list(scenario_names())}")
    p.add_argument("-o", "--output", default="plan.json", type=Path,
                   help="plan file to write (.json or .npz; default plan.json)")
    p.add_argument("--knots", type=int, default=None, metavar="N",
                   help="knots per segment (same as --set planner.knots_per_segment=N)")
    add_config_arguments(p, seed=False)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from flatfloor.experiments.run import build_setup
    from flatfloor.system.registry import build_component

    if args.knots is not None:
        args.set = [*args.set, f"planner.knots_per_segment={args.knots}"]
    setup = build_setup(config_from_args(args))
    planner = build_component("planner", setup.config["planner"], setup.context)
    waypoints = setup.waypoints
    check = getattr(planner, "check", None)
    if callable(check):
        check(waypoints)  # refuse before showing progress

    n = waypoints.n_segments
    bar = None
    if n > 1 and not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="segment", file=sys.stderr, desc="planning", leave=False, disable=None)

    def progress(i: int, total: int, result: SegmentResult) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix(iter=result.iterations, ms=f"{1e3 * result.solve_time:.1f}")

    try:
        plan = planner.plan(waypoints, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    out = plan.save(args.output)

    name = setup.config["scenario"]
    times = 1e3 * plan.segment_times
    iters = np.array([s.iterations for s in plan.segments])
    print(f"planned {name!r}: {n} segment(s), {waypoints.t0:g} .. {waypoints.tf:g} s, "
          f"{plan.trajectory.n_knots} knots in all; planner {setup.config['planner']['name']!r} on platform "
          f"{setup.platform.source!r}, floor {setup.config['floor']!r}")
    quadrature = setup.config["planner"].get("cost_quadrature")
    print(f"  total cost ({quadrature + ' of ' if quadrature else ''}u'Ru over the knots): {plan.total_cost:.6g}")
    print(f"  solve time: {plan.solve_time:.3f} s in all; per segment median {np.median(times):.1f} ms, "
          f"max {times.max():.1f} ms; solver iterations median {np.median(iters):g}, max {iters.max()}")
    print(f"  max collocation defect: {max(s.max_defect for s in plan.segments):.2e}")
    print(f"wrote {out}")
    return 0
