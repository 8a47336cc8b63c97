"""The ``flatfloor`` command line.

Each sub-command lives in its own module under :mod:`flatfloor.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a handler
``(args) -> int``. Commands are found by module name, so a new command is a new file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from flatfloor import __version__
from flatfloor.core.errors import FlatfloorError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every command of :mod:`flatfloor.cli`."""
    parser = argparse.ArgumentParser(
        prog="flatfloor",
        description="Simulate an air-bearing platform on a flat floor, plan and track its trajectories.",
    )
    parser.add_argument("--version", action="version", version=f"flatfloor {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (2 for a usage or input error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FlatfloorError as exc:
        print(f"flatfloor {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flatfloor {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
