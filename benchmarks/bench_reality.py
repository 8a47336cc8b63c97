"""A run on the hardware reality against the same run on the ideal one: the paper's
200 s circle on the default map, default preset, same plan. Target (issue 11): the
hardware run is >= 100x real time. Medians over repeats, interleaved (ideal, hardware,
ideal, ...) so a shared machine's load hits both alike; the ratio is the figure to
compare between machines.

    python -m benchmarks reality [--quick]
"""

from __future__ import annotations

import statistics

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints

TARGET = 100.0


def main(argv: list[str]) -> int:
    repeats = 2 if "--quick" in argv else 5
    base = resolve_config("circle", preset="default", overrides={"floor": "default"})
    plan, _ = plan_waypoints(build_setup(base))
    configs = {
        "ideal": base,
        "hardware": resolve_config("circle", preset="default",
                                   overrides={"floor": "default", "reality": {"preset": "hardware", "seed": 0}}),
    }
    for cfg in configs.values():  # compile and warm up once
        run_experiment(cfg, None, plan=plan, figures=False)
    walls: dict[str, list[float]] = {name: [] for name in configs}
    duration = 0.0
    for _ in range(repeats):
        for name, cfg in configs.items():
            m = run_experiment(cfg, None, plan=plan, figures=False).metrics
            walls[name].append(m["wall_s"])
            duration = m["duration_s"]
    rates = {name: duration / statistics.median(w) for name, w in walls.items()}
    for name, rate in rates.items():
        print(f"  {name:>8} reality: loop median {statistics.median(walls[name]):.2f} s for {duration:.0f} s "
              f"= {rate:.0f}x real time")
    print(f"  hardware / ideal speed: {rates['hardware'] / rates['ideal']:.2f}")
    met = rates["hardware"] >= TARGET
    print(f"target hardware reality >= {TARGET:.0f}x real time: {'met' if met else 'NOT met'}")
    return 0 if met else 1
