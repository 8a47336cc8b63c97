"""``flatfloor check``: run the conformance checks on a component (yours too)."""

from __future__ import annotations

import argparse

import yaml


def register(sub) -> None:
    p = sub.add_parser(
        "check",
        help="check that a tracker component (built-in or plug-in) conforms to its interface",
        description="Build the component twice, drive it with seeded inputs, and check shapes, limits, valve "
        "dwell times (modulators), convergence (observers) and same-input-same-output.",
    )
    p.add_argument("kind", choices=("controller", "allocator", "modulator", "observer"))
    p.add_argument("name", help="built-in name, entry point, or dotted path 'package.module:Class'")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a constructor option (value parsed as YAML); repeatable")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from flatfloor.core.errors import ConfigError
    from flatfloor.system.checks import check_component

    section: dict = {"name": args.name}
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--option {item!r}: expected KEY=VALUE, e.g. --option rate_hz=20")
        section[key] = yaml.safe_load(value)
    problems = check_component(args.kind, section)
    if problems:
        for problem in problems:
            print(f"FAIL  {problem}")
        return 1
    print(f"ok    {args.kind} {args.name} conforms")
    return 0
