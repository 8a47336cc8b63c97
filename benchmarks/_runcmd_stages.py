"""``flatfloor run ...`` with each stage of the command timed (wall and CPU s), for
``bench_runcmd``: ``python -m benchmarks._runcmd_stages TIMINGS.jsonl run circle --out DIR``.

The stage functions are wrapped where the command looks them up; each call appends
one JSON line ``{stage, wall, cpu, pid}`` to TIMINGS (the bag and half the figures run
in a forked process: its lines carry its pid). The TVLQR set-up's wall time is read from
the run's ``metrics.json`` (``controller_setup_s``).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time

_START = time.perf_counter()


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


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
    import flatfloor.experiments.run as run
    import flatfloor.io.runfolder as runfolder
    import flatfloor.planning.protocol as protocol
    import flatfloor.ros.bag as bag
    import flatfloor.viz.figures as figures

    flatfloor.cli.build_parser()  # imports every command module, as main() does
    record("imports", time.perf_counter() - _START, _cpu() - start_cpu)
    wrap(cli_config, "config_from_args", "resolve")
    cli_run.config_from_args = cli_config.config_from_args  # imported by name; the rest at call time
    for attr, stage in (("build_setup", "setup"), ("preflight", "setup"), ("plan_waypoints", "plan"),
                        ("run_closed_loop", "loop"),
                        ("run_metrics", "metrics"), ("write_run", "npz+config+metrics"),
                        ("_bag_beside_figures", "bag||figures")):
        wrap(run, attr, stage)
    wrap(protocol.Plan, "save", "plan.json")
    wrap(bag, "write_run_bag", "bag")
    wrap(figures, "plot_run", "figures")
    wrap(runfolder, "_move_into_place", "rename")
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
