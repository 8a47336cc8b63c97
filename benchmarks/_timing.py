"""Timing helpers the benchmarks share (the machine is shared and noisy: medians)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn()``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run_in_tree(src: Path, script: str, *args: str) -> dict:
    """Run ``script`` (Python source printing one JSON line last) in a fresh process on
    the flatfloor source tree ``src``; returns that JSON."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    done = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def alternating(trees: dict[str, Path], script: str, rounds: int, *args: str) -> dict[str, list[dict]]:
    """:func:`run_in_tree` on each tree in turn, ``rounds`` times, so that a change of the
    machine's load hits every tree alike; the results by tree name."""
    rows: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(rounds):
        for name, src in trees.items():
            rows[name].append(run_in_tree(src, script, *args))
    return rows


def loop_timer(cpu_clock: str) -> str:
    """The opening lines of a child script (for :func:`run_in_tree`) that time every
    tracking loop of the tree it runs on: ``flatfloor.experiments.run.run_closed_loop``
    is wrapped so that each call appends ``(wall s, CPU s)`` to the list ``times``, CPU
    by ``time.<cpu_clock>`` (``process_time``, or ``thread_time`` to leave out other
    threads such as BLAS workers). Imports ``R`` (that module), ``resolve_config`` and
    ``run_experiment``, and json, statistics, sys, time."""
    return f"""
import json, statistics, sys, time
import flatfloor.experiments.run as R
from flatfloor.experiments import resolve_config, run_experiment
inner = R.run_closed_loop
times = []
def timed(*args, **kwargs):
    c, w = time.{cpu_clock}(), time.perf_counter()
    out = inner(*args, **kwargs)
    times.append((time.perf_counter() - w, time.{cpu_clock}() - c))
    return out
R.run_closed_loop = timed
"""
