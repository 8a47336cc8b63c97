"""``flatfloor run ...`` with each stage of the command timed (wall and CPU s), for
``bench_runcmd``: ``python -m benchmarks._runcmd_stages TIMINGS.jsonl run circle --out DIR``.

The stage functions are wrapped where the command looks them up, each when its module
is first imported (in whichever process imports it: the figure and bag code only in the
output worker, as in the command itself); each call appends one JSON line ``{stage,
wall, cpu, pid}`` to TIMINGS (the output worker and the process it forks write their
own lines, with their pids). The TVLQR set-up's wall time is read from the run's
``metrics.json`` (``controller_setup_s``).
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import json
import os
import resource
import sys
import time
from collections.abc import Callable

_START = time.perf_counter()


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


class _WrapOnImport(importlib.abc.MetaPathFinder):
    """Runs ``hooks[module](module)`` right after ``module`` is first executed; the
    execution of a module in ``timed`` (its imports included) is reported to
    ``record`` as the stage ``timed[module]``."""

    def __init__(self, hooks: dict[str, Callable], timed: dict[str, str], record: Callable) -> None:
        self.hooks, self.timed, self.record = hooks, timed, record

    def find_spec(self, name, path, target=None):
        hook, stage = self.hooks.get(name), self.timed.get(name)
        if hook is None and stage is None:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return spec
        execute = spec.loader.exec_module

        def exec_module(module):
            wall, cpu = time.perf_counter(), _cpu()
            execute(module)
            if stage is not None:
                self.record(stage, time.perf_counter() - wall, _cpu() - cpu)
            if hook is not None:
                hook(module)

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def main(argv: list[str]) -> int:
    out, args = argv[0], argv[1:]
    start_cpu = _cpu()

    def record(stage: str, wall: float, cpu: float) -> None:
        with open(out, "a") as fh:
            fh.write(json.dumps({"stage": stage, "wall": wall, "cpu": cpu, "pid": os.getpid()}) + "\n")

    def wrap(owner, attr: str, stage: str) -> None:
        inner = getattr(owner, attr)

        def timed(*a, **k):
            wall, cpu = time.perf_counter(), _cpu()
            try:
                return inner(*a, **k)
            finally:
                record(stage, time.perf_counter() - wall, _cpu() - cpu)

        setattr(owner, attr, timed)

    import flatfloor.cli
    import flatfloor.cli._config as cli_config
    import flatfloor.cli.run as cli_run

    flatfloor.cli.build_parser()  # imports every command module, as main() does
    record("imports", time.perf_counter() - _START, _cpu() - start_cpu)
    wrap(cli_config, "config_from_args", "resolve")
    cli_run.config_from_args = cli_config.config_from_args  # imported by name; the rest at call time

    def wraps(*pairs: tuple[str, str]) -> Callable:
        return lambda module: [wrap(module, attr, stage) for attr, stage in pairs]

    hooks = {
        "flatfloor.experiments.setup": wraps(("build_setup", "setup"), ("plan_waypoints", "plan")),
        "flatfloor.experiments.run": wraps(
            ("preflight", "setup"), ("run_closed_loop", "loop"), ("run_metrics", "metrics"),
            ("write_run", "npz+config+metrics"), ("build_component", "components")),
        "flatfloor.experiments.outputs": lambda module: (
            wrap(module, "_prepare", "worker set-up"), wrap(module.OutputWorker, "write", "bag||figures"),
            wrap(module.OutputWorker, "take_plan", "plan (wait)")),
        "flatfloor.ros.bag": wraps(("write_run_bag", "bag")),
        "flatfloor.experiments.streamed_bag": lambda module: (
            wrap(module.StreamedBag, "add", "bag (rows, in the loop)"), wrap(module.StreamedBag, "finish_into", "bag")),
        "flatfloor.viz.figures": wraps(("plot_run", "figures")),
        "flatfloor.control.tvlqr": lambda module: wrap(module.TVLQRController, "reset", "tvlqr"),
    }
    timed = {"flatfloor.experiments.run": "imports (tracker)"}
    loaded = [name for name in hooks if name in sys.modules]
    if loaded:
        raise RuntimeError(f"{loaded} were imported before the stages could be wrapped")
    sys.meta_path.insert(0, _WrapOnImport(hooks, timed, record))
    import flatfloor.io.runfolder as runfolder
    import flatfloor.planning.protocol as protocol  # imported by the command modules

    wrap(runfolder, "_move_into_place", "rename")
    wrap(protocol.Plan, "save", "plan.json")
    import flatfloor.core.jit as jit  # imported by the command modules

    wrap(jit, "prepare", "numba set-up")
    wall, cpu = time.perf_counter(), _cpu()
    sys.argv = ["flatfloor", *args]
    code = flatfloor.cli.main()  # as the program runs it (argv None: its exit path too)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    record("command", time.perf_counter() - wall, _cpu() - cpu)
    record("total", time.perf_counter() - _START, _cpu())
    record("children", 0.0, children.ru_utime + children.ru_stime)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
