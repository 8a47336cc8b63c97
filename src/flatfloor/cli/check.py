"""``flatfloor check``: run the conformance checks on a component (yours too)."""

from __future__ import annotations

import argparse

from flatfloor.system.registry import TRACKER_KINDS


def register(sub) -> None:
    p = sub.add_parser(
        "check",
        help="check that a tracker component (built-in or plug-in) conforms to its interface",
        description="Validate the component's options against its options model, build it twice on the "
        "platform, drive it with seeded inputs, and check shapes, limits, valve dwell times (modulators), "
        "convergence (observers) and same-input-same-output.",
    )
    p.add_argument("kind", choices=TRACKER_KINDS)
    p.add_argument("name", help="built-in name, entry point, or dotted path 'package.module:Class'")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a constructor option (value parsed as YAML); repeatable")
    p.add_argument("--platform", metavar="FILE", help="platform YAML to check against (default: the ESA platform)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from flatfloor.core.errors import ConfigError
    from flatfloor.core.yamlio import parse_value
    from flatfloor.model.platform import Platform
    from flatfloor.system.checks import check_component, check_context

    section: dict = {"name": args.name}
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--option {item!r}: expected KEY=VALUE, e.g. --option rate_hz=20")
        section[key] = parse_value(value)
    platform = Platform.from_file(args.platform) if args.platform else Platform.default()
    problems = check_component(args.kind, section, check_context(platform))
    if problems:
        for problem in problems:
            print(f"FAIL  {problem}")
        return 1
    print(f"ok    {args.kind} {args.name} conforms on platform {platform.source!r}")
    return 0
