"""``flatfloor plan``: plan minimum-effort trajectories through waypoints.

    flatfloor plan circle -o plan.json
    flatfloor plan my_waypoints.yaml -o plan.json --knots 31

The scenario is a built-in name (``circle``, ``line``, ``semicircle``) or a YAML file
with a ``waypoints:`` list and an optional ``planner:`` mapping
(``knots_per_segment``, ``R``, ...). The plan file (JSON, or NPZ by suffix) holds the
trajectory (``t``, ``x``, ``u``, ``xdot``) and the solver's statistics;
:meth:`flatfloor.core.trajectory.Trajectory.load` and :meth:`flatfloor.planning.Plan.load`
read it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

from flatfloor.core.errors import ConfigError
from flatfloor.model.platform import Platform
from flatfloor.planning import CollocationPlanner, SegmentResult, from_yaml, scenario_names, scenario_waypoints


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan`` command."""
    p = subparsers.add_parser(
        "plan",
        help="plan minimum-effort trajectories through waypoints (Hermite-Simpson + IPOPT)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help=f"a waypoint YAML file, or one of {list(scenario_names())}")
    p.add_argument("-o", "--output", default="plan.json", type=Path,
                   help="plan file to write (.json or .npz; default plan.json)")
    p.add_argument("--knots", type=int, default=None, metavar="N", help="knots per segment (default: the file's, else 21)")
    p.add_argument("--platform", type=Path, default=None, metavar="FILE", help="platform YAML (default: the ESA platform)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=handler)


def _load(scenario: str):
    """Waypoints and the ``planner:`` mapping for a name or a YAML file."""
    path = Path(scenario)
    if scenario in scenario_names() and not path.is_file():
        return scenario_waypoints(scenario), {}
    if not path.is_file():
        raise ConfigError(f"scenario {scenario!r}: no such file and not a built-in scenario {list(scenario_names())}")
    waypoints = from_yaml(path)
    data = yaml.safe_load(path.read_text())
    planner = data.get("planner", {}) if isinstance(data, dict) else {}
    if planner is None:
        planner = {}
    if not isinstance(planner, dict):
        raise ConfigError(f"scenario file {path}: 'planner' must be a mapping (knots_per_segment, R, ...)")
    return waypoints, planner


def handler(args: argparse.Namespace) -> int:
    waypoints, planner_cfg = _load(args.scenario)
    platform = Platform.load(args.platform) if args.platform else Platform.default()
    planner = CollocationPlanner.from_config(platform, planner_cfg, knots_per_segment=args.knots)
    planner.check(waypoints)  # refuse before showing progress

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

    times = 1e3 * plan.segment_times
    iters = np.array([s.iterations for s in plan.segments])
    print(f"planned {waypoints.name!r}: {n} segment(s), {waypoints.t0:g} .. {waypoints.tf:g} s, "
          f"{planner.knots} knots per segment ({plan.trajectory.n_knots} knots in all)")
    print(f"  total cost ({planner.cost_quadrature} of u'Ru over the knots): {plan.total_cost:.6g}")
    print(f"  solve time: {plan.solve_time:.3f} s in all; per segment median {np.median(times):.1f} ms, "
          f"max {times.max():.1f} ms; IPOPT iterations median {np.median(iters):g}, max {iters.max()}")
    print(f"  max collocation defect: {max(s.max_defect for s in plan.segments):.2e}")
    print(f"wrote {out}")
    return 0
