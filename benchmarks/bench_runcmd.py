"""The whole command: ``flatfloor run circle --out DIR`` (imports, planning, TVLQR
set-up, the loop, figures, bag, atomic write) against the tracking loop's own wall
time (``metrics.json`` ``wall_s``), and the bag's size. Medians over repeats, each a
fresh process (the numba cache and the bytecode cache warm: one unmeasured run first,
with ``PYTHONDONTWRITEBYTECODE`` dropped from the commands' environment, as an
installed flatfloor has its ``.pyc`` files; else every flatfloor module is compiled
from source at each start, ~0.1 s), with the time of
each stage (``benchmarks/_runcmd_stages.py``; CPU of the forked bag-and-figures
process counted in ``cpu``).

Targets: whole command <= 3x the loop (wall); bag of the 200 s circle <= 10 MB.
On a shared machine the wall ratio is inflated by the other jobs; the critical-path
CPU estimate (:func:`_critical_cpu`) is printed beside it.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPEATS = 3
"""Measured runs (``python -m benchmarks runcmd --repeats=N`` to change)."""
STAGES = ("imports", "imports (tracker)", "resolve", "setup", "components", "plan", "numba set-up", "plan (wait)",
          "tvlqr", "loop", "metrics", "npz+config+metrics", "plan.json",
          "worker set-up", "bag (rows, in the loop)", "bag", "figures", "bag||figures", "rename")


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run_once(out: Path, timings: Path, extra: list[str]) -> tuple[float, float]:
    """Wall and CPU (s, child processes included) of one command."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    cpu, start = _children_cpu(), time.perf_counter()
    subprocess.run([sys.executable, "-m", "benchmarks._runcmd_stages", str(timings), "run", "circle", "--out", str(out),
                    *extra], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - start, _children_cpu() - cpu


def _stages(timings: Path, metrics: dict) -> dict[str, tuple[float, float]]:
    """``stage -> (wall, cpu)`` of one run: the sums of its timed calls (a stage run in
    both processes, the figures, is summed over them)."""
    sums: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0])
    for line in timings.read_text().splitlines():
        row = json.loads(line)
        sums[row["stage"]][0] += row["wall"]
        sums[row["stage"]][1] += row["cpu"]
    sums["loop"][0] = float(metrics["wall_s"])  # the loop's own clock (its CPU from the wrapper)
    sums["tvlqr"][0] = float(metrics["controller_setup_s"] or 0.0)  # the run's own clock (CPU from the wrapper)
    return {k: (v[0], v[1]) for k, v in sums.items()}


def _critical_cpu(timings: Path) -> float:
    """The command's critical path in CPU seconds, what its wall time would be on an
    idle machine with a core per busy process: the command's own process, plus what the
    busiest other process spent on the bag and figures beyond the command's own share of
    them (the output worker's set-up and early plan figure overlap the plan and the
    loop, so they are not on it). A model, for a shared machine where wall times are
    inflated; the wall ratio above is the measurement."""
    main_pid, main_cpu = None, 0.0
    outputs: dict[int, float] = defaultdict(float)
    for line in timings.read_text().splitlines():
        row = json.loads(line)
        if row["stage"] == "total":
            main_pid, main_cpu = row["pid"], row["cpu"]
        elif row["stage"] in ("bag", "figures"):
            outputs[row["pid"]] += row["cpu"]
    own = outputs.pop(main_pid, 0.0)
    return main_cpu + max(0.0, max(outputs.values(), default=0.0) - own)


def main(argv: list[str]) -> int:
    repeats = int(next((a.split("=", 1)[1] for a in argv if a.startswith("--repeats=")), REPEATS))
    root = Path(tempfile.mkdtemp(prefix="flatfloor-bench-runcmd-"))
    try:
        _run_once(root / "warm", root / "warm.jsonl", [])
        rows, stages = [], []
        for k in range(repeats):
            out, timings = root / f"run{k}", root / f"run{k}.jsonl"
            whole, cpu = _run_once(out, timings, [])
            metrics = json.loads((out / "metrics.json").read_text())
            stage = _stages(timings, metrics)
            stages.append(stage)
            rows.append((whole, metrics["wall_s"], cpu, (out / "bag" / "bag.mcap").stat().st_size / 1e6,
                         stage["loop"][1], _critical_cpu(timings)))
        whole = statistics.median(r[0] for r in rows)
        loop = statistics.median(r[1] for r in rows)
        cpu = statistics.median(r[2] for r in rows)
        bag_mb = statistics.median(r[3] for r in rows)
        ratio = statistics.median(r[0] / r[1] for r in rows)
        print("stage (median over repeats)   wall s    CPU s")
        for name in STAGES:
            walls = [s[name][0] for s in stages if name in s]
            cpus = [s[name][1] for s in stages if name in s]
            if walls:
                cpu_s = statistics.median(cpus)
                print(f"  {name:26s} {statistics.median(walls):7.2f}  " + ("      -" if cpu_s != cpu_s else f"{cpu_s:7.2f}"))
        loop_cpu = statistics.median(r[4] for r in rows)
        cpu_ratio = statistics.median(r[2] / r[4] for r in rows)
        print(f"  {'outside the loop':26s} {statistics.median(r[0] - r[1] for r in rows):7.2f}  "
              f"{statistics.median(r[2] - r[4] for r in rows):7.2f}")
        print(f"flatfloor run circle --out DIR: whole command {whole:.2f} s wall, {cpu:.2f} s CPU; tracking loop "
              f"{loop:.2f} s wall, {loop_cpu:.2f} s CPU: {ratio:.1f}x wall (target <= 3x), {cpu_ratio:.1f}x CPU; bag {bag_mb:.2f} MB "
              f"(target <= 10 MB); load average {os.getloadavg()[0]:.1f}")
        critical = statistics.median(r[5] for r in rows)
        print(f"critical path {critical:.2f} s CPU (the command's process and the longer output process beyond it) "
              f"for a {loop_cpu:.2f} s CPU loop: {statistics.median(r[5] / r[4] for r in rows):.1f}x (an idle-machine "
              "estimate, see _critical_cpu)")
        return 0 if ratio <= 3.0 and bag_mb <= 10.0 else 1
    finally:
        shutil.rmtree(root, ignore_errors=True)
