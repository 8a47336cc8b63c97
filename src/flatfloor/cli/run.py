"""``flatfloor run``: plan, track and write a run folder."""

from __future__ import annotations

import argparse

from flatfloor.cli._config import config_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="plan and track a scenario in closed loop; write a run folder",
        description="Plan the scenario's waypoints, track the plan with the preset's tracker on the simulated "
        "platform, and write a run folder (config, time series, metrics.json, figures).",
    )
    p.add_argument("scenario", help="circle, line, semicircle, or a scenario YAML (waypoints + config sections)")
    p.add_argument("--out", required=True, help="run folder to write")
    p.add_argument("--floor", help="flat, default, or a map PNG (default: the scenario's, else default)")
    p.add_argument("--seed", type=int, help="seed of the run's generator (default: 0)")
    p.add_argument("--preset", help="default or paper, or a preset YAML (default: default)")
    p.add_argument("--plant", choices=("native", "mujoco"), help="plant backend (default: native)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value, e.g. --set controller.rate_hz=20 (repeatable)")
    p.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    p.add_argument("--nodes", action="store_true",
                   help="run each component as its own ROS 2 node process over DDS (see docs/ros2.md)")
    from flatfloor.cli._ros import add_ros_arguments

    add_ros_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.nodes:
        from flatfloor.cli._nodes import run_over_nodes

        return run_over_nodes(args)
    from flatfloor.cli._progress import segment_progress, sim_progress
    from flatfloor.experiments import run_experiment
    from flatfloor.experiments.run import build_setup, plan_waypoints

    config = config_from_args(args)

    setup = build_setup(config)
    with segment_progress() as seg:
        plan, plan_s = plan_waypoints(setup, seg)
    print(f"planned {plan.n_segments} segments in {plan_s:.2f} s (cost {plan.total_cost:.4g})")
    with sim_progress("tracking", plan.trajectory.duration) as tick:
        result = run_experiment(config, args.out, plan=plan, progress=tick, figures=not args.no_figures)
    m = result.metrics
    m["plan_s"] = plan_s
    from flatfloor.io.runfolder import write_metrics

    write_metrics(args.out, m)
    print(f"tracked {m['duration_s']:.0f} s in {m['wall_s']:.2f} s wall ({m['real_time_factor']:.0f}x real time; "
          f"controller set-up {m['controller_setup_s']:.2f} s)")
    print(f"e_x {m['e_x'] * 100:.2f} cm  e_y {m['e_y'] * 100:.2f} cm  e_xy {m['e_xy'] * 100:.2f} cm  "
          f"e_theta {m['e_theta_deg']:.2f} deg")
    print(f"firings {m['firings_per_s']:.2f}/s  impulse {m['impulse_Ns']:.1f} N s  "
          f"wheel saturated {m['wheel_saturated_s']:.1f} s  valve violations {m['valve_violations']}")
    print(f"run folder: {args.out}")
    return 0
