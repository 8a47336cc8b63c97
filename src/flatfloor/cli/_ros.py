"""The DDS options that ``node``, ``launch`` and ``run --nodes`` share."""

from __future__ import annotations

import argparse

from flatfloor.core.errors import ConfigError


def add_ros_arguments(p: argparse.ArgumentParser) -> None:
    """The DDS options shared by ``node``, ``launch`` and ``run --nodes``."""
    g = p.add_argument_group("ROS 2 / DDS")
    g.add_argument("--domain-id", type=int,
                   help="DDS domain (ROS_DOMAIN_ID; default: $ROS_DOMAIN_ID, else a private domain of the launch; "
                        "a single 'flatfloor node': 0)")
    g.add_argument("--interface", help="network interface or address to use (default: loopback only)")
    g.add_argument("--namespace", help="ROS namespace of the topics (default: the root)")
    g.add_argument("--mode", choices=("lockstep", "realtime"), help="lockstep (default, deterministic) or realtime")
    g.add_argument("--command-timeout", type=float, metavar="S",
                   help="wall seconds without a command before the fail-safe trips (default 0.5)")
    g.add_argument("--startup-timeout", type=float, metavar="S",
                   help="wall seconds to wait for the plan and the first command (default 120)")
    g.add_argument("--realtime-factor", type=float, metavar="F",
                   help="sim seconds per wall second in realtime mode and in fail-safe (default 1)")
    g.add_argument("--cpus", metavar="LIST", help="pin the node processes to these CPUs, e.g. 0 or 0,1")


def ros_settings(args: argparse.Namespace, base=None, *, single_node: bool = False):
    """:class:`~flatfloor.ros.dds.RosSettings` from the options (over ``base``).

    The domain: ``--domain-id``, else the base's (a launch file's), else
    ``$ROS_DOMAIN_ID``, else private (a launch reserves one) or, for a ``single_node``
    that has no launch to reserve one, 0 as in ROS 2."""
    from flatfloor.ros.dds import RosSettings, environment_domain

    base = base or RosSettings()
    domain = args.domain_id
    if domain is None and base.domain_id is None:
        domain = environment_domain()
        if domain is None and single_node:
            domain = 0
    cpus = None
    if args.cpus:
        try:
            cpus = tuple(int(c) for c in args.cpus.split(","))
        except ValueError:
            raise ConfigError(f"--cpus {args.cpus!r}: expected CPU numbers separated by commas, e.g. 0 or 0,1") \
                from None
    return base.with_(domain_id=domain, interface=args.interface, namespace=args.namespace, mode=args.mode,
                      command_timeout_s=args.command_timeout, startup_timeout_s=args.startup_timeout,
                      realtime_factor=args.realtime_factor, cpus=cpus)
