"""Open-loop simulation: the plant and sensors driven by a fixed command schedule
(no controller), e.g. the ``flatfloor simulate`` demo or a system-identification run.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.messages import ValveCommand
from flatfloor.sim.sensors import Sensors
from flatfloor.system import ticks
from flatfloor.system.executor import LoopResult
from flatfloor.system.log import SeriesLog
from flatfloor.system.schedule import Schedule

__all__ = ["Pulse", "DEMO_SCHEDULE", "open_loop_schedule", "simulate_schedule"]


@dataclass(frozen=True)
class Pulse:
    """Open the valves ``thrusters`` and/or apply wheel torque ``tau`` (N m) from
    ``start`` to ``stop`` (s)."""

    start: float
    stop: float
    thrusters: tuple[int, ...] = ()
    tau: float = 0.0


DEMO_SCHEDULE: tuple[Pulse, ...] = (
    Pulse(0.0, 1.0, thrusters=(3, 6)),   # T3 + T6: pure +x body force, 20 N for 1 s
    Pulse(3.0, 3.5, thrusters=(0, 4)),   # T0 + T4: pure torque, +7 N m for 0.5 s
    Pulse(5.0, 8.0, tau=0.5),            # wheel spins up; the body turns back
    Pulse(12.0, 12.3, thrusters=(1,)),   # one thruster alone: force and torque
)
"""The demo: a push, a spin, the wheel, one lone thruster, then drift."""


def open_loop_schedule(dt: float, sensors_hz: float, duration: float) -> Schedule:
    """The schedule of an open-loop run: only the sensors run (the command table
    stands in for controller and modulator, at the sensor rate)."""
    return Schedule.for_rates(dt, sensors_hz, sensors_hz, sensors_hz, duration)


def simulate_schedule(
    plant,
    sensors: Sensors,
    x0: np.ndarray,
    duration: float,
    schedule: Sequence[Pulse] = DEMO_SCHEDULE,
    progress: Callable[[float, float], None] | None = None,
) -> LoopResult:
    """Run the plant from ``x0`` for ``duration`` s under ``schedule`` (pulses);
    samples logged at the sensor rate (keys of :mod:`flatfloor.io.runfolder`)."""
    dt = plant.dt
    n = plant.platform.n_thrusters
    for k, pulse in enumerate(schedule):
        bad = [i for i in pulse.thrusters if not 0 <= i < n]
        if bad or pulse.stop <= pulse.start:
            raise ConfigError(f"schedule[{k}]: needs start < stop and thrusters in 0..{n - 1}, got {pulse}")
    clock = open_loop_schedule(dt, sensors.config.rate_hz, duration)
    n_total = clock.n_total
    # Ticks at which the commands change: extra event ticks beside the measurement ticks.
    edges = sorted({int(round(p.start / dt)) for p in schedule} | {int(round(p.stop / dt)) for p in schedule})

    def command_at(tick: int) -> ValveCommand:
        t = tick * dt
        valves = np.zeros(n, dtype=bool)
        tau = 0.0
        for p in schedule:
            if p.start <= t + 1e-12 < p.stop:
                valves[list(p.thrusters)] = True
                tau += p.tau
        return ValveCommand(valves, tau)

    x = plant.reset(np.asarray(x0, float))
    log = SeriesLog(clock, n, plant.platform.nu, closed_loop=False, channels=sensors.channels)
    wall0 = _time.perf_counter()
    tick = 0
    while True:
        command = command_at(tick)
        if clock.measures(tick):
            meas = ticks.sense(sensors, tick * dt, x)
            ticks.log(log, plant, tick, tick * dt, x, meas, command)
        if tick >= n_total:
            break
        nxt = min([clock.next_tick(tick)] + [e for e in edges if e > tick])
        x = ticks.actuate(plant, command, nxt - tick)
        tick = nxt
        if progress is not None:
            progress(tick * dt, duration)
    wall = _time.perf_counter() - wall0
    return LoopResult(log.series(), plant.stats, wall, n_total * dt)
