"""Both speed targets, and this tree against a baseline tree in the same minutes.

1. The closed loop on the ESA circle (200 s, default preset, default map; plant 1 kHz,
   mocap 100 Hz, TVLQR and modulator 50 Hz): x real time (target >= 150x), from the
   loop's wall time and from its CPU time (``time.process_time``; on a machine shared
   with other jobs the CPU time is the steadier figure, near the wall time of an idle
   machine).
2. The whole ``flatfloor run circle --out DIR`` (imports, planning, TVLQR set-up, loop,
   npz, figures, bag, atomic write) over the loop's wall time (target <= 3x), as
   ``benchmarks runcmd`` measures it; and the same in CPU time (the command's process
   and its children, the bag writer forked beside the figures, over the loop's CPU
   time): an upper bound of the wall ratio on an idle machine with a core to spare.

The loop is timed in a fresh process per tree, the trees alternating, each timing the
median of ``REPEATS`` runs of one plan. The baseline is the source tree named by
``FLATFLOOR_BASELINE_SRC`` (default ``/tmp/base/src``; make it with
``git archive 1f67e82 | tar -x -C /tmp/base``, the code before the one-executor
redesign); without it only this tree is timed. ``FLATFLOOR_OTHER_SRC`` names one more
tree to time in the same rounds (e.g. the code before a change: ``git archive <commit> src
| tar -x -C DIR``, then ``DIR/src``); ``--rounds=N`` sets the rounds (default 2).
``--no-runcmd`` skips part 2.
"""

from __future__ import annotations

import os
import statistics
from pathlib import Path

from benchmarks._timing import alternating, loop_timer, run_in_tree

REPEATS = 3
ROUNDS = 2

_CHILD = loop_timer("process_time") + """config = resolve_config("circle", preset="default")
plan = R.plan_waypoints(R.build_setup(config))[0]
run_experiment(config, None, plan=plan, figures=False)  # warm: numba kernels loaded
times.clear()
for _ in range(int(sys.argv[1])):
    metrics = run_experiment(config, None, plan=plan, figures=False).metrics
print(json.dumps({"wall": statistics.median(t[0] for t in times), "cpu": statistics.median(t[1] for t in times),
                  "duration": metrics["duration_s"], "e_xy_cm": 100 * metrics["e_xy"]}))
"""



_COMMAND_CPU = """
import json, resource, sys, tempfile, time, types
import flatfloor.system.executor as ex
ex._time = types.SimpleNamespace(perf_counter=time.process_time)  # metrics wall_s: the loop's CPU time
from flatfloor.cli import main
out = tempfile.mkdtemp() + "/run"
main(["run", "circle", "--out", out])
me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
m = json.load(open(out + "/metrics.json"))
print(json.dumps({"cpu": me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime,
                  "children": kids.ru_utime + kids.ru_stime, "loop": m["wall_s"]}))
"""



def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parents[1] / "src"
    base = Path(os.environ.get("FLATFLOOR_BASELINE_SRC", "/tmp/base/src"))
    trees = {"this tree": here, **({"baseline": base} if (base / "flatfloor").is_dir() else {})}
    other = os.environ.get("FLATFLOOR_OTHER_SRC")
    if other:
        trees["other"] = Path(other)
    rounds = next((int(a.split("=", 1)[1]) for a in argv if a.startswith("--rounds=")), ROUNDS)
    rows = alternating(trees, _CHILD, rounds, str(REPEATS))
    status = 0
    summary = {}
    for name, runs in rows.items():
        wall = statistics.median(r["wall"] for r in runs)
        cpu = statistics.median(r["cpu"] for r in runs)
        duration = runs[0]["duration"]
        summary[name] = (wall, cpu)
        print(f"closed loop, {name}: {duration:.0f} s circle in {wall:.2f} s wall = {duration / wall:.0f}x real time, "
              f"{cpu:.2f} s CPU = {duration / cpu:.0f}x (target >= 150x); e_xy {runs[0]['e_xy_cm']:.3f} cm")
        if name == "this tree" and duration / cpu < 150:
            status = 1
    if "baseline" in summary:
        (w, c), (bw, bc) = summary["this tree"], summary["baseline"]
        print(f"  this tree / baseline ({base}): wall {w / bw:.2f}, CPU {c / bc:.2f} (below 1: faster)")
    if "other" in summary:
        (w, c), (ow, oc) = summary["this tree"], summary["other"]
        print(f"  this tree / other ({other}): wall {w / ow:.2f}, CPU {c / oc:.2f} (below 1: faster)")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    if "--no-runcmd" not in argv:
        from benchmarks import bench_runcmd

        c = run_in_tree(here, _COMMAND_CPU)
        print(f"flatfloor run circle --out DIR, CPU time: whole command {c['cpu']:.1f} s ({c['children']:.1f} s in "
              f"child processes), loop {c['loop']:.1f} s: {c['cpu'] / c['loop']:.1f}x")

        status |= bench_runcmd.main(argv)
    return status
