"""``flatfloor node ROLE``: run one component as a ROS 2 node (its own process)."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from flatfloor.cli._config import add_config_arguments, config_from_args
from flatfloor.cli._ros import add_ros_arguments, ros_settings
from flatfloor.core.errors import ConfigError
from flatfloor.ros.roles import ROLES

TERMINATE_S = 1.5
"""Seconds a node has, after SIGTERM, before the kernel ends it."""


def register(sub) -> None:
    p = sub.add_parser(
        "node",
        help="run one component as a ROS 2 node over DDS (sim, observer, controller, modulator, planner, recorder)",
        description="Run one component of the run config as its own process, speaking ROS 2 topics over Cyclone "
        "DDS (loopback only unless --interface). 'flatfloor launch' starts a whole set; see docs/ros2.md. "
        "'flatfloor node dds-config' prints the Cyclone DDS XML for a ROS 2 process to join.",
    )
    p.add_argument("role", choices=ROLES + ("dds-config",), help="the node to run (or dds-config)")
    p.add_argument("--config", help="run config: circle, line, semicircle, or a scenario YAML (required for a node)")
    add_config_arguments(p)
    p.add_argument("--out", help="run folder (sim: series and metrics; planner: plan.json; recorder: bag/)")
    p.add_argument("--name", help="node name (default: the role)")
    p.add_argument("--bag", help="recorder: bag directory (default: OUT/bag, or ./bag)")
    add_ros_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    try:
        from flatfloor.ros.dds import cyclonedds_xml
    except ImportError as exc:
        raise ConfigError(f"flatfloor node needs the 'ros' extra (pip install flatfloor[ros]): {exc}") from exc
    settings = ros_settings(args, single_node=True)
    if args.role == "dds-config":
        sys.stdout.write(cyclonedds_xml(settings))
        return 0
    if not args.config:
        raise ConfigError("flatfloor node: --config is required (a scenario name like circle, or a YAML file)")
    from flatfloor.ros.dds import check_interface
    from flatfloor.ros.launch import PROTOCOL_PREFIX, die_with_launcher
    from flatfloor.ros.nodes import make_node

    die_with_launcher()
    check_interface(settings)

    if settings.cpus:
        available = os.sched_getaffinity(0)
        if not set(settings.cpus) <= available:
            raise ConfigError(f"ros.cpus {list(settings.cpus)}: this machine offers CPUs {sorted(available)}")
        os.sched_setaffinity(0, settings.cpus)  # before DDS starts its threads, which inherit it
    config = config_from_args(args, scenario=args.config)
    name = args.name or args.role

    def report(kind: str, text: str) -> None:
        if kind == "log":
            print(f"[{name}] {text}", file=sys.stderr, flush=True)
        else:
            print(f"{PROTOCOL_PREFIX}{kind} {text}", flush=True)

    kwargs = {"bag_path": args.bag} if args.role == "recorder" and args.bag else {}
    if args.role == "recorder":
        os.nice(10)  # the recorder is buffered by DDS: let the loop's nodes have the CPU first
    node = make_node(args.role, config, settings, out=args.out, name=name, report=report, **kwargs)

    def stop(signum, frame) -> None:
        node.stop()

    def terminate(signum, frame) -> None:
        # SIGTERM (also the launcher's death): stop cleanly, but be gone within
        # TERMINATE_S even if stuck in native code (SIGALRM's default action kills).
        node.stop()
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.setitimer(signal.ITIMER_REAL, TERMINATE_S)

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, terminate)
    return node.run()
