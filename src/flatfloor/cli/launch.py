"""``flatfloor launch LAUNCH.yaml``: start a set of ROS 2 nodes, show their state, stop them."""

from __future__ import annotations

import argparse

from flatfloor.core.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser(
        "launch",
        help="start a set of ROS 2 nodes from a launch file; stop them on Ctrl-C or when the scenario ends",
        description="Start the nodes a launch file lists (each its own process), print their states and logs, "
        "and stop them all cleanly on Ctrl-C or when the simulator finishes. With 'out:' in the launch file the "
        "run folder is completed (metrics, figures, bag). See docs/ros2.md for the format.",
    )
    p.add_argument("launch_file", help="launch YAML (config, nodes, ros, out)")
    p.add_argument("--quiet", action="store_true", help="print only state changes, warnings and errors")
    p.add_argument("--no-figures", action="store_true", help="skip drawing the figures of the run folder")
    from flatfloor.cli._ros import add_ros_arguments

    add_ros_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        from flatfloor.ros.launch import Launcher, LaunchSpec
        from flatfloor.ros.runner import finalize_run
    except ImportError as exc:
        raise ConfigError(f"flatfloor launch needs the 'ros' extra (pip install flatfloor[ros]): {exc}") from exc
    from flatfloor.cli._nodes import NodeReporter, exit_terminated, print_states, sigterm_terminates
    from flatfloor.cli._ros import ros_settings

    spec = LaunchSpec.from_file(args.launch_file)
    spec.settings = ros_settings(args, spec.settings)
    reporter = NodeReporter(quiet=args.quiet)
    with sigterm_terminates() as register:
        launcher = Launcher(spec, on_event=reporter)
        register(launcher)
        where = "private" if spec.settings.private else "given"
        print(f"launching {len(spec.nodes)} node(s) on DDS domain {launcher.settings.domain_id} ({where}; "
              f"{spec.settings.interface or 'loopback only'}, {spec.settings.mode}); Ctrl-C stops them", flush=True)
        try:
            code = launcher.run()
        finally:
            reporter.close()
            launcher.close()
    print_states(launcher.states())
    if launcher.terminated:
        exit_terminated("flatfloor launch: terminated (SIGTERM); every node was stopped")
    if spec.out is not None and code == 0 and (spec.out / "metrics.json").is_file():
        metrics = finalize_run(spec.out, figures=not args.no_figures)
        print(f"e_xy {metrics['e_xy'] * 100:.2f} cm  firings {metrics['firings_per_s']:.2f}/s  "
              f"fail-safe trips {metrics.get('failsafe_trips', 0)}")
        print(f"run folder: {spec.out}")
    return code
