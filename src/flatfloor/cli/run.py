"""``flatfloor run``: plan, track and write a run folder."""

from __future__ import annotations

import argparse

from flatfloor.cli._config import add_fault_argument, add_reality_arguments, config_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="plan and track a scenario in closed loop; write a run folder",
        description="Plan the scenario's waypoints, track the plan with the preset's tracker on the simulated "
        "platform, and write a run folder (config, time series, metrics.json, figures, bag). Exit code 0 when the "
        "run's status is ok; 3 diverged (a guard stopped it), 4 fail-safe, 5 safe stop (a stuck-open thruster the "
        "others could not counter), 130 interrupted (the partial run is saved); 2 for bad input.",
    )
    p.add_argument("scenario", help="circle, line, semicircle, or a scenario YAML (waypoints + config sections)")
    p.add_argument("--out", required=True, help="run folder to write")
    p.add_argument("--floor", help="flat, default, or a map PNG (default: the scenario's, else default)")
    p.add_argument("--seed", type=int, help="seed of the run's generator (default: 0)")
    p.add_argument("--preset", help="default or paper, or a preset YAML (default: default)")
    p.add_argument("--plant", choices=("native", "mujoco"), help="plant backend (default: native)")
    add_reality_arguments(p)
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value, e.g. --set controller.rate_hz=20 (repeatable)")
    add_fault_argument(p)
    p.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    p.add_argument("--no-bag", action="store_true", help="do not write the ROS 2 bag (RUN_DIR/bag)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing non-empty --out folder whole (else it is refused)")
    p.add_argument("--nodes", action="store_true",
                   help="run each component as its own ROS 2 node process over DDS (see docs/ros2.md)")
    from flatfloor.cli._ros import add_ros_arguments

    add_ros_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.nodes:
        from flatfloor.cli._nodes import run_over_nodes

        return run_over_nodes(args)
    from flatfloor.experiments.outputs import output_worker

    config = config_from_args(args)
    if args.no_bag:
        config["bag"] = {**(config.get("bag") or {}), "enabled": False}
    with output_worker(bag=not args.no_bag, figures=not args.no_figures, plan=config) as outputs:
        return _plan_track_write(args, config, outputs)


def _plan_track_write(args: argparse.Namespace, config: dict, outputs) -> int:
    """Plan, track and write the run folder. ``outputs`` (a worker forked before the
    tracker is imported, or None) plans while this process imports the tracker and
    sets numba up, and writes the bag and figures (its imports overlap the loop)."""
    from flatfloor.cli import exit_for_status
    from flatfloor.cli._progress import segment_progress, sim_progress
    from flatfloor.core.jit import prepare
    from flatfloor.experiments import run_experiment
    from flatfloor.experiments.run import build_setup, plan_waypoints, preflight

    setup = build_setup(config)
    preflight(setup, args.out, overwrite=args.overwrite)
    if outputs is not None:
        prepare()  # numba's set-up, which the TVLQR set-up would pay for, while the worker plans
    with segment_progress() as seg:
        planned = outputs.take_plan(seg) if outputs is not None else None
        plan, plan_s = planned if planned is not None else plan_waypoints(setup, seg)
    print(f"planned {plan.n_segments} segments in {plan_s:.2f} s (cost {plan.total_cost:.4g})")
    with sim_progress("tracking", plan.trajectory.duration) as tick:
        result = run_experiment(config, args.out, plan=plan, plan_s=plan_s, progress=tick,
                                figures=not args.no_figures, overwrite=args.overwrite, outputs=outputs)
    m = result.metrics
    print(f"tracked {m['duration_s']:.0f} s in {m['wall_s']:.2f} s wall ({_num(m['real_time_factor'], '.0f')}x "
          f"real time; controller set-up {m['controller_setup_s']:.2f} s)")
    print(f"e_x {m['e_x'] * 100:.2f} cm  e_y {m['e_y'] * 100:.2f} cm  e_xy {m['e_xy'] * 100:.2f} cm  "
          f"e_theta {m['e_theta_deg']:.2f} deg (max {m['e_xy_max'] * 100:.2f} cm, {m['e_theta_max_deg']:.1f} deg)")
    print(f"firings {_num(m['firings_per_s'], '.2f')}/s  impulse {m['impulse_Ns']:.1f} N s  "
          f"wheel saturated {m['wheel_saturated_s']:.1f} s  valve violations {m['valve_violations']}")
    for f in m.get("faults_detected") or []:
        late = "" if f["t_fault"] is None else f" ({f['t_detected'] - f['t_fault']:.2f} s after the fault)"
        print(f"fault detected: {f['thruster']} {f['mode']} at t = {f['t_detected']:.2f} s{late}")
    print(f"run folder: {args.out} (status {m['status']})")
    return exit_for_status("run", m, args.out)


def _num(value, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)
