"""Plant speed: simulated seconds per wall second, plant + sensors at a 1 kHz base step.

The plant integrates RK4 at 1 ms with the floor's push re-evaluated at every stage;
the sensors sample at 100 Hz. The caller advances the plant one sensor period per call
(as the closed loop does), and, for comparison, one base step per call.
Medians over repeats; the machine is shared, so also look at the spread.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from flatfloor import Platform
from flatfloor.model.floor import Floor
from flatfloor.sim.plant import Plant
from flatfloor.sim.sensors import SensorConfig, Sensors

SIM_SECONDS = 60.0
REPEATS = 5


def _run(floor: Floor, steps_per_call: int) -> float:
    platform = Platform.default()
    plant = Plant(platform, floor)
    sensors = Sensors(SensorConfig(), np.random.default_rng(0))
    period = sensors.config.period_ticks(plant.dt)
    x = plant.reset(np.array([0.5, 1.5, 0.0, 0.01, 0.0, 0.0, 0.0]))
    valves = np.zeros(platform.n_thrusters, dtype=bool)
    n_ticks = int(SIM_SECONDS / plant.dt)
    start = time.perf_counter()
    tick = 0
    while tick < n_ticks:
        if tick % period == 0:
            sensors.measure(tick * plant.dt, x)
            valves[:] = False
            valves[(tick // period) % platform.n_thrusters] = (tick // period) % 7 == 0  # some pulses
        x = plant.advance(valves, 0.1, steps_per_call)
        tick += steps_per_call
    return SIM_SECONDS / (time.perf_counter() - start)


def main(argv: list[str]) -> int:
    _run(Floor.flat(), 10)  # compile / warm the caches
    print(f"plant + sensors, {SIM_SECONDS:.0f} s simulated per repeat, {REPEATS} repeats, base step 1 ms")
    for label, floor in (("flat floor", Floor.flat()), ("default map", Floor.default())):
        for steps, how in ((10, "one sensor period (10 ms) per call"), (1, "one base step per call")):
            rates = [_run(floor, steps) for _ in range(REPEATS)]
            print(f"  {label:<12} {how:<38} median {statistics.median(rates):7.0f}x real time "
                  f"(min {min(rates):.0f}, max {max(rates):.0f})")
    return 0
