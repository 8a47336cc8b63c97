"""The controller side's cost per tick, alone: TVLQR ``command`` (re-timing included),
``allocate`` and ``modulate`` of the default preset on the ESA circle (200 s, 50 Hz:
10 001 controller ticks), fed the plan's own states with a seeded error, and the
TVLQR set-up (linearise, discretise, Riccati) on the same plan. CPU time
(``time.process_time``), medians over repeats.

With ``FLATFLOOR_CONTROL_BASELINE_SRC`` set to another source tree (e.g. a
``git archive`` of an earlier commit of this layout) both trees are timed, in fresh
processes, alternating: the ratio is the figure to quote on a shared machine.
"""

from __future__ import annotations

import os
import statistics
from pathlib import Path

from benchmarks._timing import alternating

REPEATS = 5
ROUNDS = 2

_CHILD = """
import json, statistics, sys, time
import numpy as np
import flatfloor.experiments.run as R
from flatfloor.core.messages import Estimate
from flatfloor.experiments import resolve_config
from flatfloor.system.registry import build_component
config = resolve_config("circle", preset="default")
setup = R.build_setup(config)
traj = R.plan_waypoints(setup)[0].trajectory
ctx = setup.context
ctl = build_component("controller", config["controller"], ctx)
alloc = build_component("allocator", config["allocator"], ctx)
mod = build_component("modulator", config["modulator"], ctx)
period = 1.0 / ctl.rate_hz
times = traj.t0 + period * np.arange(int(traj.duration / period + 1e-9) + 1)
rng = np.random.default_rng(0)
states = traj.state_at(times) + rng.normal(0.0, 1.0, (len(times), 7)) * [0.003, 0.003, 0.005, 0.002, 0.002, 0.003, 0.5]
estimates = [Estimate(t, x, np.eye(7), rng.normal(0.0, 0.05, 3)) for t, x in zip(times, states)]
setups, ticks = [], []
for _ in range(int(sys.argv[1]) + 1):
    c = time.process_time()
    ctl.reset(traj)
    setups.append(time.process_time() - c)
    mod.reset()
    alloc.reset()
    c = time.process_time()
    for t, est in zip(times, estimates):
        mod.modulate(t, alloc.allocate(ctl.command(t, est), est))
    ticks.append(time.process_time() - c)
print(json.dumps({"setup": statistics.median(setups[1:]), "loop": statistics.median(ticks[1:]), "ticks": len(times)}))
"""



def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parents[1] / "src"
    base = os.environ.get("FLATFLOOR_CONTROL_BASELINE_SRC")
    trees = {"this tree": here, **({"baseline": Path(base)} if base else {})}
    rows = alternating(trees, _CHILD, ROUNDS, str(REPEATS))
    summary = {}
    for name, runs in rows.items():
        loop = statistics.median(r["loop"] for r in runs)
        setup = statistics.median(r["setup"] for r in runs)
        ticks = runs[0]["ticks"]
        summary[name] = (loop, setup)
        print(f"controller side, {name}: command + allocate + modulate {loop / ticks * 1e6:.1f} us CPU per tick "
              f"({loop:.2f} s for {ticks} ticks); TVLQR set-up {setup:.2f} s CPU")
    if "baseline" in summary:
        (lp, st), (blp, bst) = summary["this tree"], summary["baseline"]
        print(f"  this tree / baseline ({base}): per tick {lp / blp:.2f}, set-up {st / bst:.2f} (below 1: faster)")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    return 0
