"""The multi-rate closed loop, in one place.

Time is an integer count of plant base steps (ticks). Each block declares its rate;
at a tick that is a multiple of a block's period, the block runs, in the order of the
block diagram:

1. sensors sample the true state, the observer fuses the sample (mocap rate);
2. the controller computes a continuous input from the estimate, the allocator makes
   it realisable (controller rate);
3. the modulator turns it into valve states and a wheel torque (modulator rate);
4. the plant integrates up to the next tick at which anything runs, inputs held, and
   the observer predicts over the same interval with the command that was applied.

Samples are logged at the mocap rate. Nothing here knows which implementation of a
block it runs.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError, OutOfMapError
from flatfloor.core.interfaces import Allocator, Controller, Modulator, Observer
from flatfloor.core.messages import ValveCommand
from flatfloor.core.signals import NX
from flatfloor.sim.plant import PlantBackend, PlantStats
from flatfloor.sim.sensors import Sensors

__all__ = ["LoopResult", "Schedule", "run_closed_loop", "period_ticks"]

ProgressCallback = Callable[[float, float], None]
"""``progress(simulated_s, total_s)``, called now and then during a run."""


@dataclass
class LoopResult:
    """Series logged at the mocap rate (keys of :mod:`flatfloor.io.runfolder`),
    the plant's counters, and the wall time of the loop (s)."""

    series: dict[str, np.ndarray]
    stats: PlantStats
    wall_s: float
    duration_s: float
    status: str = "ok"
    reason: str | None = None


def period_ticks(rate_hz: float, dt: float, what: str) -> int:
    """Period of a block running at ``rate_hz`` in plant ticks; refuses rates that do
    not divide the plant rate."""
    ticks = round(1.0 / (rate_hz * dt))
    if ticks < 1 or abs(ticks * dt * rate_hz - 1.0) > 1e-9:
        raise ConfigError(
            f"{what}.rate_hz = {rate_hz:g} Hz does not divide the plant rate {1 / dt:g} Hz; "
            "choose a divisor (e.g. 10, 20, 25, 50, 100 Hz at a 1 kHz plant)"
        )
    return ticks


@dataclass(frozen=True)
class Schedule:
    """When each block of the loop runs, in plant ticks (the loop's clock).

    A block runs at the ticks that are multiples of its period; the plant integrates
    from one *event tick* (a tick at which any block runs) to the next. Tick 0 runs
    every block; the run ends at tick ``n_total``. The in-process loop and the ROS 2
    nodes (:mod:`flatfloor.ros`) both follow this one schedule.

    Attributes
    ----------
    measure, control, modulate : int
        Periods of the sensors (and observer update), the controller (and allocator)
        and the modulator, in ticks (>= 1).
    n_total : int
        Last tick of the run (duration / plant step).
    """

    measure: int
    control: int
    modulate: int
    n_total: int

    @classmethod
    def for_blocks(
        cls, dt: float, sensor_rate_hz: float, controller_rate_hz: float, modulator_rate_hz: float, duration: float
    ) -> Schedule:
        """The schedule of blocks at these rates (Hz) on a plant step ``dt`` (s) over
        ``duration`` (s); refuses rates that do not divide the plant rate."""
        p_meas = period_ticks(sensor_rate_hz, dt, "sensors")
        p_ctrl = period_ticks(controller_rate_hz, dt, "controller")
        p_mod = period_ticks(modulator_rate_hz, dt, "modulator")
        return cls(p_meas, p_ctrl, p_mod, int(round(duration / dt)))

    def measures(self, tick: int) -> bool:
        """Sensors sample at ``tick`` (and the run's series logs a row)."""
        return tick % self.measure == 0

    def controls(self, tick: int) -> bool:
        """The controller (and the allocator) run at ``tick``."""
        return tick % self.control == 0

    def modulates(self, tick: int) -> bool:
        """The modulator runs at ``tick``."""
        return tick % self.modulate == 0

    def next_tick(self, tick: int) -> int:
        """The first event tick after ``tick`` (at most ``n_total``)."""
        nxt = min(tick + p - tick % p for p in (self.measure, self.control, self.modulate))
        return min(nxt, self.n_total)

    def last_control(self, tick: int) -> int:
        """The latest controller tick at or before ``tick``."""
        return tick - tick % self.control

    def last_modulation(self, tick: int) -> int:
        """The latest modulator tick at or before ``tick``."""
        return tick - tick % self.modulate

    @property
    def n_samples(self) -> int:
        """Rows the run logs (one per measurement tick)."""
        return self.n_total // self.measure + 1


def run_closed_loop(
    plant: PlantBackend,
    sensors: Sensors,
    observer: Observer,
    controller: Controller,
    modulator: Modulator,
    trajectory,
    *,
    allocator: Allocator | None = None,
    duration: float | None = None,
    progress: ProgressCallback | None = None,
    guard=None,
) -> LoopResult:
    """Track ``trajectory`` from its first state; returns the logged run.

    The controller must already be reset on the trajectory (its offline work is timed
    by the caller). ``duration`` defaults to the trajectory's. ``guard``
    (:class:`~flatfloor.system.guards.DivergenceGuard`) checks each logged sample; a
    guard's stop, the platform leaving the map and Ctrl-C end the run early with the
    samples so far and a status (``diverged``, ``interrupted``).
    """
    dt = plant.dt
    t0 = trajectory.t0
    duration = trajectory.duration if duration is None else duration
    schedule = Schedule.for_blocks(dt, sensors.config.rate_hz, controller.rate_hz, modulator.rate_hz, duration)
    n_total = schedule.n_total

    x_true = plant.reset(trajectory.state_at(t0))
    modulator.reset()
    if allocator is not None:
        allocator.reset()
    meas = sensors.measure(t0, x_true)
    est = observer.reset(meas)
    n = plant.platform.n_thrusters
    u = np.zeros(plant.platform.nu)
    command = ValveCommand(np.zeros(n, dtype=bool), 0.0)

    n_log = schedule.n_samples
    log_t = np.empty(n_log)
    log_x = np.empty((n_log, NX))
    log_y = np.empty((n_log, NX))
    log_est = np.empty((n_log, NX))
    log_d = np.empty((n_log, 3))
    log_u = np.empty((n_log, plant.platform.nu))
    log_valves = np.empty((n_log, n), dtype=bool)
    log_tau = np.empty(n_log)
    log_floor = np.empty((n_log, 3))
    row = 0
    report_every = max(1, n_total // 200)
    next_report = 0

    wall0 = _time.perf_counter()
    tick = 0
    status, reason = "ok", None
    try:
        while tick <= n_total:
            t = t0 + tick * dt
            if tick > 0 and schedule.measures(tick):
                meas = sensors.measure(t, x_true)
                est = observer.update(meas)
            if schedule.controls(tick):
                u = controller.command(t, est)
                if allocator is not None:
                    u = allocator.allocate(u, est)
            if schedule.modulates(tick):
                command = modulator.modulate(t, u)
            if schedule.measures(tick):
                log_t[row] = t
                log_x[row] = x_true
                log_y[row] = meas.y
                log_est[row] = est.x
                log_d[row] = est.disturbance
                log_u[row] = u
                log_valves[row] = command.valves
                log_tau[row] = command.tau
                log_floor[row] = plant.floor_wrench
                row += 1
                if guard is not None and (reason := guard.check(t, x_true)) is not None:
                    status = "diverged"
                    break
            if tick == n_total:
                break
            nxt = schedule.next_tick(tick)
            steps = nxt - tick
            x_true = plant.advance(command.valves, command.tau, steps)
            est = observer.predict(steps * dt, command)
            tick = nxt
            if progress is not None and tick >= next_report:
                progress(tick * dt, n_total * dt)
                next_report = tick + report_every
    except KeyboardInterrupt:
        status, reason = "interrupted", f"interrupted (Ctrl-C) at t = {t0 + tick * dt:.3f} s"
    except OutOfMapError as exc:
        status, reason = "diverged", str(exc)
    wall = _time.perf_counter() - wall0
    log_t = log_t[:row]
    series = {
        "t": log_t,
        "x_true": log_x[:row],
        "y_meas": log_y[:row],
        "x_est": log_est[:row],
        "disturbance_est": log_d[:row],
        "x_ref": trajectory.state_at(np.clip(log_t, trajectory.t0, trajectory.tf)),
        "u_cmd": log_u[:row],
        "valves": log_valves[:row],
        "tau": log_tau[:row],
        "floor_wrench": log_floor[:row],
    }
    if progress is not None and status == "ok":
        progress(n_total * dt, n_total * dt)
    duration = n_total * dt if status == "ok" else (float(log_t[-1]) - t0 if row else 0.0)  # up to the last sample
    return LoopResult(series, plant.stats, wall, duration, status, reason)
