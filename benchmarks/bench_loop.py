"""The executor's own cost: the closed loop over 200 s at 1 kHz (mocap 100 Hz,
controller and modulator 50 Hz: 20 000 event ticks) with blocks that do no work, so
what is timed is the schedule, the tick functions and the series log alone. CPU time
(``time.process_time``), medians over repeats; compare with ``benchmarks tracker`` to
see the executor's share of a real run.
"""

from __future__ import annotations

import statistics
import time
from types import SimpleNamespace

import numpy as np

from flatfloor.core.messages import Estimate, Measurement, ValveCommand
from flatfloor.system.executor import run_closed_loop
from flatfloor.system.schedule import Schedule

REPEATS = 9
DURATION = 200.0
SCHEDULE = Schedule.for_rates(1e-3, 100.0, 50.0, 50.0, DURATION)

_X = np.zeros(7)
_EST = Estimate(0.0, _X, np.eye(7), np.zeros(3))
_CMD = ValveCommand(np.zeros(8, dtype=bool), 0.0)
_U = np.zeros(9)


class _Plant:
    dt = SCHEDULE.dt
    platform = SimpleNamespace(nu=9, n_thrusters=8)
    floor_wrench = np.zeros(3)
    stats = None

    def reset(self, x):
        return _X

    def advance(self, valves, tau, steps):
        return _X


class _Sensors:
    def measure(self, t, x):
        return Measurement(t, x)


class _Observer:
    def reset(self, meas):
        return _EST

    def predict(self, dt, command):
        return _EST

    def update(self, meas):
        return _EST


class _Controller:
    def command(self, t, est):
        return _U


class _Modulator:
    def reset(self):
        return None

    def modulate(self, t, u):
        return _CMD


def _state_at(t):
    return np.zeros((np.size(t), 7)) if np.ndim(t) else _X


_TRAJECTORY = SimpleNamespace(t0=0.0, tf=DURATION, duration=DURATION, state_at=_state_at)


def main(argv: list[str]) -> int:
    cpu = []
    for _ in range(REPEATS):
        start = time.process_time()
        run_closed_loop(_Plant(), _Sensors(), _Observer(), _Controller(), _Modulator(), _TRAJECTORY, SCHEDULE)
        cpu.append(time.process_time() - start)
    median = statistics.median(cpu)
    events = sum(1 for k in range(SCHEDULE.n_total + 1) if SCHEDULE.is_event(k))
    print(f"executor alone, {DURATION:.0f} s, {events} event ticks: median {median * 1e3:.0f} ms CPU "
          f"= {median / events * 1e6:.1f} us per event tick ({DURATION / median:.0f}x real time)")
    return 0
