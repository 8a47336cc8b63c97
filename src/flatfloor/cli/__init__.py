"""The ``flatfloor`` command line.

Each sub-command lives in its own module under :mod:`flatfloor.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a handler
``(args) -> int``. Commands are found by module name, so a new command is a new file.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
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


RUN_STATUS_EXIT = {"ok": 0, "diverged": 3, "failsafe": 4, "safe_stop": 5, "interrupted": 130}
"""Exit code of a command that ran a run, by the run's ``status`` (metrics.json)."""


def exit_for_status(command: str, metrics: dict, where: str | None = None) -> int:
    """The exit code for a run's ``metrics['status']``; reports any status but ``ok``
    (with its reason, and where the partial run was saved) on stderr."""
    status = metrics.get("status", "ok")
    code = RUN_STATUS_EXIT.get(status, 1)
    if code:
        saved = f"; the partial run is in {where}" if where else ""
        print(f"flatfloor {command}: run {status}: {metrics.get('status_reason') or 'no reason recorded'}{saved}",
              file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code: 0, 2 for a usage or input error,
    and for a run that did not end ``ok`` :data:`RUN_STATUS_EXIT` (3 diverged, 4
    fail-safe, 5 safe stop, 130 interrupted), and 143 after SIGTERM (:mod:`flatfloor.cli._signals`).

    Run as the program (``argv`` None), the objects left when the command is done are
    frozen out of the garbage collector (:func:`gc.freeze`): the interpreter's
    teardown then frees them without its collections' passes over every object
    (numba's, CasADi's), 0.09 s instead of 0.46-0.73 s after ``flatfloor run circle``.
    Every file is closed by then (the run folder is renamed into place before this
    returns); exit handlers still run. Called with ``argv`` (a test, a script), nothing
    is frozen."""
    code = _main(argv)
    if argv is None:
        gc.freeze()
    return code


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from flatfloor.cli._signals import EXIT_TERMINATED, Terminated, kill_descendants, terminate_on_sigterm

    try:
        with terminate_on_sigterm(args.command):
            return int(args.func(args) or 0)
    except FlatfloorError as exc:
        print(f"flatfloor {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flatfloor {args.command}: interrupted", file=sys.stderr)
        return _ended(130, argv)
    except Terminated as exc:
        kill_descendants()  # any worker the unwinding did not close
        print(exc, file=sys.stderr)
        return _ended(EXIT_TERMINATED, argv)


def _ended(code: int, argv: list[str] | None) -> int:
    """The exit code of an interrupted or terminated command. Run as the program
    (``argv`` None), end it here, after flushing, without the interpreter's teardown:
    that takes about a second (numba, CasADi) and would crash on a CasADi solver build
    abandoned in a worker thread (:func:`flatfloor.planning.interrupt.call_interruptibly`)."""
    if argv is None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(main())
