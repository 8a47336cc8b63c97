"""What each block does at a tick, written once.

The in-process loop (:func:`flatfloor.system.executor.run_closed_loop`), the open-loop
run (:mod:`flatfloor.system.open_loop`) and every ROS 2 node call these functions; a
node only moves their inputs and outputs between DDS and them. At an event tick the
blocks run in the order of the block diagram:

1. :func:`sense` (measurement ticks): the sensors sample the true state;
2. :func:`estimate`: the observer predicts over the intervals since the tick it last
   handled, each with the command applied over it (:func:`predict_intervals`), then
   fuses the measurement if this is a measurement tick;
3. :func:`control` (controller ticks): the controller, then the allocator;
4. :func:`modulate` (modulator ticks): valve states and wheel torque;
5. :func:`log` (measurement ticks): a series row;
6. :func:`actuate`: the plant integrates to the next event tick, inputs held.

With a fault detector, :func:`detect` runs after :func:`estimate` (fed the same
intervals; an update at the detector's ticks), and when its believed health changes (a
detection, or tracked efficiencies it hands on: ``detector.online_efficiency``)
:func:`reconfigure` hands the new thruster health to the components that take it, before
the controller runs at that tick.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from flatfloor.core.interfaces import Allocator, Controller, FaultDetector, Modulator, Observer
from flatfloor.core.messages import Estimate, FaultDetection, Measurement, ThrusterHealth, ValveCommand
from flatfloor.sim.plant import PlantBackend
from flatfloor.sim.sensors import Sensors
from flatfloor.system.log import SeriesLog
from flatfloor.system.schedule import Schedule

__all__ = ["sense", "predict_intervals", "estimate", "detect", "reconfigure", "control", "modulate", "actuate", "log"]


def sense(sensors: Sensors, t: float, x_true: np.ndarray) -> Measurement:
    """The sensors' sample of the true state ``x_true`` (7,) at time ``t`` (s)."""
    return sensors.measure(t, x_true)


def predict_intervals(schedule: Schedule, last: int, tick: int) -> list[tuple[int, int]]:
    """The intervals the observer predicts over from tick ``last`` to ``tick``: one per
    stretch between event ticks, as ``(steps, modulator tick)`` where the command of
    that modulator tick (the latest at the interval's start) is the one applied."""
    out = []
    j = last
    while j < tick:
        nxt = min(schedule.next_tick(j), tick)
        out.append((nxt - j, schedule.last_modulation(j)))
        j = nxt
    return out


def estimate(observer: Observer, dt: float, intervals: Iterable[tuple[int, ValveCommand]],
             meas: Measurement | None, current: Estimate) -> Estimate:
    """Predict over ``intervals`` (``(steps, command applied)``, steps of ``dt`` s),
    then fuse ``meas`` if given; returns the observer's newest estimate (``current``,
    the last one, when there was nothing to do).

    An observer with a ``predict_update(dt, command, measurement)`` method (the same
    as ``predict`` then ``update``, in one step: the Kalman filter's single compiled
    call) gets the last interval and the measurement through it."""
    intervals = tuple(intervals)
    est = current
    for steps, command in intervals[:-1]:
        est = observer.predict(steps * dt, command)
    if intervals:
        steps, command = intervals[-1]
        fused = getattr(observer, "predict_update", None) if meas is not None else None
        if fused is not None:
            return fused(steps * dt, command, meas)
        est = observer.predict(steps * dt, command)
    return observer.update(meas) if meas is not None else est


def detect(detector: FaultDetector, dt: float, intervals: Iterable[tuple[int, ValveCommand]], t: float,
           meas: Measurement | None, est: Estimate | None) -> list[FaultDetection]:
    """Feed the fault detector the intervals (``(steps, command applied)``, steps of
    ``dt`` s), then, if ``meas`` is given (a detector tick), update it at time ``t`` (s);
    returns the faults declared now."""
    for steps, command in intervals:
        detector.predict(steps * dt, command)
    if meas is None:
        return []
    return detector.update(t, meas, est)


def health_revision(detector: FaultDetector, found: list[FaultDetection], handed: int) -> int | None:
    """The revision of the detector's health to hand on after an update that found
    ``found``, or None when it has not changed since revision ``handed`` was. A detector
    that counts its health's changes (``health_revision``) may change it without a
    detection (``detector.online_efficiency``); one that does not, only on a detection.
    A count, not a comparison of the healths: this runs at every detector update (20 us
    against 0.1)."""
    revision = getattr(detector, "health_revision", None)
    if not found and (revision is None or revision == handed):
        return None
    return handed if revision is None else revision


def reconfigure(health: ThrusterHealth, *components: object) -> None:
    """Hand ``health`` to every component that reconfigures on it (``set_health``)."""
    for component in components:
        set_health = getattr(component, "set_health", None)
        if callable(set_health):
            set_health(health)


def control(controller: Controller, allocator: Allocator | None, t: float, est: Estimate) -> np.ndarray:
    """The continuous input (nu,) at time ``t`` (s): the controller's, made
    realisable by the allocator if there is one."""
    u = controller.command(t, est)
    if allocator is not None:
        u = allocator.allocate(u, est)
    return u


def modulate(modulator: Modulator, t: float, u: np.ndarray) -> ValveCommand:
    """Valve states and wheel torque for the input ``u`` at time ``t`` (s)."""
    return modulator.modulate(t, u)


def actuate(plant: PlantBackend, command: ValveCommand, steps: int) -> np.ndarray:
    """Integrate the plant ``steps`` ticks with ``command`` held; the new true state."""
    return plant.advance(command.valves, command.tau, steps)


def log(series: SeriesLog, plant: PlantBackend, tick: int, t: float, x_true: np.ndarray, meas: Measurement,
        command: ValveCommand, est: Estimate | None = None, u: np.ndarray | None = None) -> int:
    """Log a series row for measurement tick ``tick`` (with the plant's floor push);
    returns the row (a per-sample check, e.g. a divergence guard, reads it there).
    The channels outside ``y`` that the log keeps (the IMU's) go in with it."""
    row = series.record(tick, t, x_true, meas, command, plant.floor_wrench, est, u)
    if series.channels:
        series.put_channels(row, meas)
    return row
