"""The multi-rate closed loop, in one place.

Time is an integer count of plant base steps (ticks); the rates come from the run
config through :class:`~flatfloor.system.schedule.Schedule`. At each event tick the
blocks due run in the order of the block diagram, each through its tick function
(:mod:`flatfloor.system.ticks`, the functions the ROS 2 nodes call too):

1. the observer predicts over the interval just integrated with the command that was
   applied, the sensors sample and the observer fuses the sample (mocap rate);
2. the controller computes a continuous input from the estimate, the allocator makes
   it realisable (controller rate);
3. the modulator turns it into valve states and a wheel torque (modulator rate);
4. a series row is logged (mocap rate), and the optional ``stop`` check sees it;
5. the plant integrates up to the next event tick, inputs held.

With a fault ``response`` (:class:`~flatfloor.system.fault_response.FaultResponse`),
its detector is fed after the observer and updated at its rate; a change of the health
it believes (a detection, or with ``detector.online_efficiency`` the tracked efficiencies)
reconfigures the tracker before the controller runs, and a safe stop ends the run
with status ``safe_stop``.

Nothing here knows which implementation of a block it runs.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import OutOfMapError
from flatfloor.core.interfaces import Allocator, Controller, Modulator, Observer
from flatfloor.core.messages import ValveCommand
from flatfloor.sim.plant import PlantBackend, PlantStats
from flatfloor.sim.sensors import Sensors
from flatfloor.system import ticks
from flatfloor.system.fault_response import FaultResponse
from flatfloor.system.log import SeriesLog
from flatfloor.system.schedule import Schedule

__all__ = ["LoopResult", "RowsCallback", "StopCheck", "run_closed_loop"]

ProgressCallback = Callable[[float, float], None]
"""``progress(simulated_s, total_s)``, called now and then during a run."""

RowsCallback = Callable[[SeriesLog, int, bool], None]
"""``on_rows(log, n, done)``: the first ``n`` rows of ``log`` are logged and final;
called now and then during a run (with the progress reports, ``done`` False) and once
when it ends, however it ends (``done`` True): e.g. to write a run's bag while it runs."""

StopCheck = Callable[[SeriesLog, int], "bool | str | None"]
"""``stop(log, row)``, called after each logged row; True or a reason string ends the
run there (e.g. a divergence guard reading ``log.t[row]``, ``log.x_true[row]``)."""


@dataclass
class LoopResult:
    """Series logged at the mocap rate (keys of :mod:`flatfloor.io.runfolder`),
    the plant's counters, the wall time of the loop (s), the simulated time (s) and
    whether a ``stop`` check ended the run early."""

    series: dict[str, np.ndarray]
    stats: PlantStats
    wall_s: float
    duration_s: float
    stopped: bool = False
    status: str = "ok"
    """How the run ended: ``ok``, ``diverged`` (a stop check, e.g. a guard, or the
    platform leaving the map), ``safe_stop`` (an uncounterable thruster fault) or
    ``interrupted`` (Ctrl-C)."""
    reason: str | None = None
    """Why the run ended early (None when ``ok``)."""
    response: FaultResponse | None = None
    """The fault response, with its detections and safe stop, when there was one."""


def run_closed_loop(
    plant: PlantBackend,
    sensors: Sensors,
    observer: Observer,
    controller: Controller,
    modulator: Modulator,
    trajectory,
    schedule: Schedule,
    *,
    allocator: Allocator | None = None,
    progress: ProgressCallback | None = None,
    stop: StopCheck | None = None,
    response: FaultResponse | None = None,
    on_rows: RowsCallback | None = None,
) -> LoopResult:
    """Track ``trajectory`` from its first state on ``schedule``; returns the logged run.

    The controller must already be reset on the trajectory (its offline work is timed
    by the caller). ``schedule`` is the run's (:meth:`Schedule.from_config`); its
    ``n_total`` sets the duration.
    ``stop(log, row)`` is called after each logged row: a true result (True, or a
    reason string, e.g. :meth:`flatfloor.system.guards.DivergenceGuard.check`'s) ends
    the run there with status ``diverged``. The platform leaving the map and Ctrl-C
    also end the run early, with the samples so far and a status (``diverged``,
    ``interrupted``). ``response`` runs a fault detector and reacts to its detections
    (module notes); its detector must run at a multiple of the sensors' period.
    ``on_rows(log, n, done)`` (:data:`RowsCallback`) is told of the rows logged, now and
    then.
    """
    dt = schedule.dt
    t0 = trajectory.t0
    n_total = schedule.n_total
    platform = plant.platform

    x_true = plant.reset(trajectory.state_at(t0))
    modulator.reset()
    if allocator is not None:
        allocator.reset()
    meas = ticks.sense(sensors, t0, x_true)
    est = observer.reset(meas)
    detect_every = 1
    if response is not None:
        response.detector.reset(meas)
        detect_every = max(1, int(round(1.0 / (response.detector.rate_hz * dt))))
    u = np.zeros(platform.nu)
    command = ValveCommand(np.zeros(platform.n_thrusters, dtype=bool), 0.0)
    log = SeriesLog(schedule, platform.n_thrusters, platform.nu, channels=getattr(sensors, "channels", None))
    report_every = max(1, n_total // 200)
    next_report = 0

    sense, estimate, control, modulate, log_row, actuate = (
        ticks.sense, ticks.estimate, ticks.control, ticks.modulate, ticks.log, ticks.actuate)
    wall0 = _time.perf_counter()
    tick = 0
    steps = 0  # ticks integrated since the last event tick
    status, reason = "ok", None
    try:
        for tick, measures, controls, modulates, gap in schedule.events():
            t = t0 + tick * dt
            if tick > 0:
                if measures:
                    meas = sense(sensors, t, x_true)
                est = estimate(observer, dt, ((steps, command),), meas if measures else None, est)
                if response is not None:
                    due = measures and tick % detect_every == 0
                    found = ticks.detect(response.detector, dt, ((steps, command),), t, meas if due else None, est)
                    if due:  # a detection, or a health the detector hands on without one
                        response.handle(found, t, est, controller)
                        controller = response.hold_controller or controller
                    if response.ends(t):
                        status, reason = "safe_stop", response.safe_stop["reason"] if response.safe_stop else None
                        break
            if controls:
                u = control(controller, allocator, t, est)
            if modulates:
                command = modulate(modulator, t, u)
            if measures:
                row = log_row(log, plant, tick, t, x_true, meas, command, est, u)
                if stop is not None and (verdict := stop(log, row)):
                    status = "diverged"
                    reason = verdict if isinstance(verdict, str) else f"the stop check ended the run at t = {t:.3f} s"
                    break
            if gap == 0:  # tick == n_total
                break
            steps = gap
            x_true = actuate(plant, command, steps)
            if tick + steps >= next_report:
                if progress is not None:
                    progress((tick + steps) * dt, n_total * dt)
                if on_rows is not None:
                    on_rows(log, log.n, False)
                next_report = tick + steps + report_every
    except KeyboardInterrupt:
        status, reason = "interrupted", f"interrupted (Ctrl-C) at t = {t0 + tick * dt:.3f} s"
    except OutOfMapError as exc:
        status, reason = "diverged", str(exc)
    wall = _time.perf_counter() - wall0
    if on_rows is not None:
        on_rows(log, log.n, True)
    if status == "ok" and response is not None and response.safe_stop is not None:  # the run ended during the hold
        status, reason = "safe_stop", response.safe_stop["reason"]
    series = log.series(trajectory)
    if progress is not None and status == "ok":
        progress(tick * dt, n_total * dt)
    # the simulated time up to the last logged sample when the run ended early
    duration = tick * dt if status in ("ok", "safe_stop") and tick == n_total else (float(series["t"][-1]) - t0 if len(series["t"]) else 0.0)
    return LoopResult(series, plant.stats, wall, duration, status != "ok", status, reason, response)
