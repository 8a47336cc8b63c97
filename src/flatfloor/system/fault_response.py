"""What the loop does when a thruster fault is declared: reconfigure, or stop safely.

On each detection (:func:`flatfloor.system.ticks.detect`), and on any other change of the
health the detector believes (``detector.online_efficiency``: its tracked efficiencies),
the new thruster health goes to the components that take it (:func:`flatfloor.system.ticks.reconfigure`: the allocator
rebuilds over the healthy thrusters and counters a stuck-open one's wrench, the
modulator stops firing a failed thruster, the observer predicts with the true thrusts).
A stuck-open thruster whose wrench the others cannot cancel with margin
(:func:`flatfloor.control.allocation.counter_duty` above ``max_counter_duty``) starts a
*safe stop*: a copy of the controller is reset onto holding the pose estimated at that
moment, with zero velocity, and takes over (the remaining thrusters and the wheel hold
the platform; the original, which sweeps may share between runs, is left as it was);
the run ends ``safe_stop_hold_s`` later with status ``safe_stop``.

The decision and the hold are written once, in :func:`safe_stop_for` and
:func:`hold_of`: the in-process loop calls them through :class:`FaultResponse`, and over
ROS 2 the observer node (which hosts the detector) decides and its estimates carry the
safe stop to the controller node (which holds) and the simulator node (which ends the run).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flatfloor.control.allocation import counter_duty
from flatfloor.core.interfaces import Controller, FaultDetector
from flatfloor.core.messages import Estimate, FaultDetection, ThrusterHealth
from flatfloor.core.signals import NX
from flatfloor.core.trajectory import Trajectory
from flatfloor.model.platform import Platform
from flatfloor.system import ticks

__all__ = ["FaultResponse", "hold_of", "hold_trajectory", "safe_stop_for"]


def hold_trajectory(x: np.ndarray, t0: float, duration: float, nu: int) -> Trajectory:
    """A reference that holds the pose of ``x`` (7,) at rest from ``t0`` (s) for ``duration`` (s)."""
    return _hold(x, t0, t0 + duration, nu)


def _hold(x: np.ndarray, t0: float, t1: float, nu: int) -> Trajectory:
    hold = np.zeros(NX)
    hold[:3] = x[:3]
    return Trajectory(np.array([t0, t1]), np.tile(hold, (2, 1)), np.zeros((2, nu)), np.zeros((2, NX)))


def safe_stop_for(platform: Platform, health: ThrusterHealth, t: float, x: np.ndarray, *,
                  max_counter_duty: float, hold_s: float) -> dict | None:
    """The safe stop ``health`` calls for at time ``t`` (s) with the pose estimate ``x`` (7,):
    ``{t_start, t_end, reason, x_start}``, or None when the healthy thrusters can cancel every
    stuck-open one within ``max_counter_duty`` (:func:`~flatfloor.control.allocation.counter_duty`)."""
    duty = counter_duty(platform, health)
    if duty <= max_counter_duty:
        return None
    names = [platform.thrusters[i].name for i in np.flatnonzero(health.stuck_open)]
    reason = (f"safe stop at t = {t:.3f} s: stuck-open thruster(s) {names} need "
              + (f"{duty:.0%} duty of the healthy ones to counter" if np.isfinite(duty) else
                 "more than the healthy thrusters can give to counter")
              + f" (over detector.max_counter_duty = {max_counter_duty:g}); holding the pose for {hold_s:g} s")
    return {"t_start": t, "t_end": t + hold_s, "reason": reason, "x_start": [float(v) for v in x]}


def hold_of(safe_stop: dict, nu: int) -> Trajectory:
    """The reference a safe stop ``{t_start, t_end, x_start, ...}`` holds (:func:`hold_trajectory`)."""
    return _hold(np.asarray(safe_stop["x_start"], dtype=float), safe_stop["t_start"], safe_stop["t_end"], nu)


@dataclass
class FaultResponse:
    """The loop's side of fault handling (see the module notes).

    Parameters
    ----------
    detector : FaultDetector
    platform : Platform
        The model (the layout the counter check runs on).
    components : tuple
        The components reconfigured on a detection (allocator, modulator, observer, ...).
    max_counter_duty : float
        Largest duty the healthy thrusters may need to cancel a stuck-open wrench.
    hold_s : float
        How long the safe stop holds the platform before the run ends (s).
    on_hold : callable, optional
        Called with the hold trajectory when a safe stop starts (e.g. to re-aim a guard).
    """

    detector: FaultDetector
    platform: Platform
    components: tuple[object, ...]
    max_counter_duty: float = 0.7
    hold_s: float = 10.0
    on_hold: Callable[[Trajectory], None] | None = None
    detections: list[FaultDetection] = field(default_factory=list)
    safe_stop: dict | None = None
    """``{t_start, t_end, reason, x_start}`` once a safe stop has started."""
    hold_controller: Controller | None = None
    """The controller holding the platform during a safe stop (the loop's from then on)."""

    revision: int = 0
    """The detector's ``health_revision`` last handed on (0: the nominal health, as at the start)."""
    reconfigurations: int = 0
    """How many times the components were handed a new health."""

    def handle(self, found: list[FaultDetection], t: float, est: Estimate, controller: Controller) -> None:
        """After a detector update at time ``t`` (s): reconfigure when the detector's health
        changed (the faults ``found`` now, or, with ``detector.online_efficiency``, the tracked
        efficiencies it hands on); start a safe stop if a stuck-open thruster cannot be
        countered (then :attr:`hold_controller` is set)."""
        revision = ticks.health_revision(self.detector, found, self.revision)
        if revision is None:
            return
        self.revision = revision
        health = self.detector.health
        self.detections.extend(found)
        self.reconfigurations += 1
        ticks.reconfigure(health, *self.components)
        if self.safe_stop is not None:
            return
        stop = safe_stop_for(self.platform, health, t, est.x, max_counter_duty=self.max_counter_duty,
                             hold_s=self.hold_s)
        if stop is not None:
            hold = hold_of(stop, self.platform.nu)
            self.hold_controller = copy.deepcopy(controller)
            self.hold_controller.reset(hold)
            if self.on_hold is not None:
                self.on_hold(hold)
            self.safe_stop = stop

    def ends(self, t: float) -> bool:
        """True when a safe stop's hold is over at time ``t`` (s)."""
        return self.safe_stop is not None and t >= self.safe_stop["t_end"] - 1e-9
