"""Open-loop simulation: the plant and sensors driven by a fixed command schedule
(no controller), e.g. the ``flatfloor simulate`` demo or a system-identification run.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.signals import NX
from flatfloor.sim.sensors import Sensors
from flatfloor.system.executor import LoopResult

__all__ = ["Pulse", "DEMO_SCHEDULE", "simulate_schedule"]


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


def simulate_schedule(
    plant,
    sensors: Sensors,
    x0: np.ndarray,
    duration: float,
    schedule: Sequence[Pulse] = DEMO_SCHEDULE,
    progress: Callable[[float, float], None] | None = None,
) -> LoopResult:
    """Run the plant from ``x0`` for ``duration`` s under ``schedule``; samples logged
    at the sensor rate (keys of :mod:`flatfloor.io.runfolder`)."""
    dt = plant.dt
    n = plant.platform.n_thrusters
    for k, pulse in enumerate(schedule):
        bad = [i for i in pulse.thrusters if not 0 <= i < n]
        if bad or pulse.stop <= pulse.start:
            raise ConfigError(f"schedule[{k}]: needs start < stop and thrusters in 0..{n - 1}, got {pulse}")
    p_meas = sensors.config.period_ticks(dt)
    n_total = int(round(duration / dt))
    # Ticks at which the commands change, plus every measurement tick.
    edges = sorted({int(round(p.start / dt)) for p in schedule} | {int(round(p.stop / dt)) for p in schedule})

    def command_at(tick: int) -> tuple[np.ndarray, float]:
        t = tick * dt
        valves = np.zeros(n, dtype=bool)
        tau = 0.0
        for p in schedule:
            if p.start <= t + 1e-12 < p.stop:
                valves[list(p.thrusters)] = True
                tau += p.tau
        return valves, tau

    x = plant.reset(np.asarray(x0, float))
    rows = n_total // p_meas + 1
    log = {
        "t": np.empty(rows), "x_true": np.empty((rows, NX)), "y_meas": np.empty((rows, NX)),
        "valves": np.empty((rows, n), dtype=bool), "tau": np.empty(rows), "floor_wrench": np.empty((rows, 3)),
    }
    wall0 = _time.perf_counter()
    tick, row = 0, 0
    while True:
        valves, tau = command_at(tick)
        if tick % p_meas == 0:
            log["t"][row] = tick * dt
            log["x_true"][row] = x
            log["y_meas"][row] = sensors.measure(tick * dt, x).y
            log["valves"][row] = valves
            log["tau"][row] = tau
            log["floor_wrench"][row] = plant.floor_wrench
            row += 1
        if tick >= n_total:
            break
        nxt = tick + p_meas - tick % p_meas
        nxt = min([nxt, n_total] + [e for e in edges if e > tick])
        x = plant.advance(valves, tau, nxt - tick)
        tick = nxt
        if progress is not None:
            progress(tick * dt, duration)
    wall = _time.perf_counter() - wall0
    return LoopResult({k: v[:row] for k, v in log.items()}, plant.stats, wall, n_total * dt)
