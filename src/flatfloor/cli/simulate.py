"""``flatfloor simulate``: the simulator demo, written as a run folder."""

from __future__ import annotations

import argparse

from flatfloor.cli._config import add_config_arguments, config_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="run the simulator demo (thrusters, wheel, drift on the floor) into a run folder",
        description="Fire a couple of thrusters, spin the wheel and drift on the floor, open loop, on the "
        "config's platform, floor, plant and sensors; writes the time series, metrics and a ground-track plot.",
    )
    p.add_argument("--out", default="runs/simulate", help="run folder to write (default: runs/simulate)")
    p.add_argument("--config", dest="scenario", default="circle", metavar="SCENARIO",
                   help="a scenario YAML whose platform, floor, plant and sensors to use (default: the defaults)")
    add_config_arguments(p, plant=True)
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds, > 0 (default: 30)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing non-empty --out folder whole")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from flatfloor.cli._progress import sim_progress
    from flatfloor.core.errors import ConfigError
    from flatfloor.experiments.demo import run_demo

    if not args.duration > 0 or args.duration == float("inf"):
        raise ConfigError(f"--duration {args.duration:g}: expected a positive number of simulated seconds, e.g. 30")
    config = config_from_args(args)
    with sim_progress("simulating", args.duration) as progress:
        result, m = run_demo(args.out, config=config, duration=args.duration, progress=progress,
                             overwrite=args.overwrite)
    fs = m["final_state"]
    print(f"simulated {m['duration_s']:.1f} s in {m['wall_s']:.3f} s wall ({m['real_time_factor']:.0f}x real time)")
    print(f"final pose: x = {fs['x']:.4f} m, y = {fs['y']:.4f} m, theta = {fs['theta']:.4f} rad; "
          f"travelled {m['distance_m']:.3f} m")
    print(f"valve openings {m['openings']}, impulse {m['impulse_Ns']:.2f} N s, "
          f"angular momentum {m['angular_momentum_start']:.4f} -> {m['angular_momentum_end']:.4f} kg m^2/s")
    print(f"run folder: {args.out}")
    return 0
