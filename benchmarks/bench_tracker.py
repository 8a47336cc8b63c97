"""Closed-loop speed: the paper's 200 s circle, plant at 1 ms with the full tracker
(mocap 100 Hz, Kalman filter, TVLQR + allocation + modulation at the preset's rate).

Planning and the TVLQR set-up (linearisation, discretisation, Riccati) are timed
separately from the loop. Medians over repeats.
"""

from __future__ import annotations

import statistics

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints

REPEATS = 3


def main(argv: list[str]) -> int:
    config = resolve_config("circle", preset="default")
    plans = [plan_waypoints(build_setup(config)) for _ in range(REPEATS)]
    plan = plans[0][0]
    print(f"planning the 40-segment circle: median {statistics.median(p[1] for p in plans):.3f} s")
    for preset in ("default", "paper"):
        for floor in ("flat", "default"):
            cfg = resolve_config("circle", preset=preset, overrides={"floor": floor})
            runs = [run_experiment(cfg, None, plan=plan, figures=False).metrics for _ in range(REPEATS)]
            wall = statistics.median(m["wall_s"] for m in runs)
            setup = statistics.median(m["controller_setup_s"] for m in runs)
            print(f"  {preset:>7} preset, {floor:>7} floor: loop {wall:.2f} s for {runs[0]['duration_s']:.0f} s "
                  f"= {runs[0]['duration_s'] / wall:.0f}x real time; TVLQR set-up {setup:.2f} s")
    return 0
