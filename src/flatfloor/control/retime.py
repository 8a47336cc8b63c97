"""Re-timing of a tracked reference: the reference time follows the platform along the
path, so a platform held back or pushed ahead is not steered to a stale point.

A tracker indexes its plan by a reference time ``tau`` instead of the clock ``t``.
Each call advances ``tau`` by the elapsed time, then moves it to the along-track
projection of the estimated position onto the planned path (Gauss-Newton steps on
``|p_ref(tau) - p|^2`` linearised with the reference velocity), and finally bounds its
rate: ``(1 - max_rate_change) dt <= dtau <= (1 + max_ahead) dt`` (``max_ahead``
defaults to ``max_rate_change``). With the default ``max_rate_change = 1`` the
reference holds (never runs backwards) when the platform is held back and runs at most
twice as fast when it is ahead; a larger ``max_ahead`` lets it catch up with a
platform that slid far ahead, which would otherwise be steered back to a point it has
passed. With a ``deadband`` only the along-track error beyond it moves ``tau``: the
tracker's feedback keeps the plan's timing for the usual small errors, and re-timing
takes over when the platform slid ahead or was held back. Where the plan
is at rest (speed below ``min_speed``) the position says nothing about time, and
``tau`` advances with the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.signals import X

__all__ = ["ReferenceClock", "RetimeOptions"]


@dataclass(frozen=True)
class RetimeOptions:
    """A tracker's re-timing options (its config inherits them).

    Attributes
    ----------
    retime : bool
        Index the plan by a :class:`ReferenceClock` instead of the clock, so that a
        platform pushed ahead or held back is not steered back to a stale point.
    retime_rate : float
        Bound on ``|dtau/dt - 1|``, in ``[0, 1]`` (1: the reference may stop, never
        run backwards).
    retime_ahead : float
        Bound on ``dtau/dt - 1`` when the platform is ahead (default 4: the reference
        may run at 5x the clock to catch up with a platform that slid ahead).
    retime_deadband : float, m
        Along-track error left to the feedback (default 0.01 m, several times the
        default tracker's mean error on the map, so a run that goes to plan keeps the
        clock's time; :class:`ReferenceClock`).
    """

    retime: bool = False
    retime_rate: float = 1.0
    retime_ahead: float = 4.0
    retime_deadband: float = 0.01

    def clock(self, trajectory) -> ReferenceClock | None:
        """The reference clock on ``trajectory`` (None without ``retime``)."""
        if not self.retime:
            return None
        return ReferenceClock(trajectory, self.retime_rate, max_ahead=self.retime_ahead,
                              deadband=self.retime_deadband)


class ReferenceClock:
    """Reference time ``tau`` (s) for a tracker on ``trajectory`` (see the module).

    Parameters
    ----------
    trajectory : Trajectory
        The plan; ``tau`` stays within ``[t0, tf]``.
    max_rate_change : float
        Bound on ``|dtau/dt - 1|``, in ``[0, 1]`` (0: no re-timing).
    min_speed : float, m/s
        Below this planned speed the projection is skipped.
    max_ahead : float, optional
        Bound on ``dtau/dt - 1`` when the platform is ahead (>= 0); default
        ``max_rate_change``.
    deadband : float, m
        Along-track error left to the tracker's feedback: only the part beyond it moves
        ``tau`` (0: all of it). With a deadband above the tracker's usual error the
        reference keeps the clock's time on a run that goes to plan.
    """

    def __init__(self, trajectory, max_rate_change: float = 1.0, min_speed: float = 1e-4,
                 max_ahead: float | None = None, deadband: float = 0.0) -> None:
        if not (isinstance(max_rate_change, (int, float)) and 0.0 <= max_rate_change <= 1.0):
            raise ConfigError(f"controller.retime_rate must be in [0, 1] (bound on |dtau/dt - 1|), got {max_rate_change!r}")
        if max_ahead is not None and not (isinstance(max_ahead, (int, float)) and max_ahead >= 0.0):
            raise ConfigError(f"controller.retime_ahead must be zero or positive (bound on dtau/dt - 1 when ahead), "
                              f"got {max_ahead!r}")
        self.trajectory = trajectory
        self.max_rate_change = float(max_rate_change)
        self.max_ahead = self.max_rate_change if max_ahead is None else float(max_ahead)
        if not (isinstance(deadband, (int, float)) and deadband >= 0.0):
            raise ConfigError(f"controller.retime_deadband must be a distance >= 0 (m), got {deadband!r}")
        self.min_speed = float(min_speed)
        self.deadband = float(deadband)
        self.reset(trajectory.t0)

    def reset(self, t: float) -> None:
        """Start with ``tau = t`` at clock time ``t``."""
        self._t = float(t)
        self._tau = float(min(max(t, self.trajectory.t0), self.trajectory.tf))

    @property
    def tau(self) -> float:
        """The last reference time (s)."""
        return self._tau

    def _beyond_deadband(self, tau: float, p: np.ndarray) -> np.ndarray | None:
        """The position to re-time on: ``p`` moved back along the path by the deadband,
        or None when its along-track error at ``tau`` is within the deadband (or the
        plan is at rest there)."""
        traj = self.trajectory
        ref = traj.state_at(min(max(tau, traj.t0), traj.tf))
        v = np.array([ref[X.xdot], ref[X.ydot]])
        speed = float(np.hypot(v[0], v[1]))
        if speed < self.min_speed:
            return None
        along = float((p - ref[[X.x, X.y]]) @ v) / speed
        if abs(along) <= self.deadband:
            return None
        return p - math.copysign(self.deadband, along) * v / speed

    def update(self, t: float, x: np.ndarray) -> float:
        """Reference time at clock time ``t`` for the estimated state ``x`` (7,)."""
        traj = self.trajectory
        dt = max(float(t) - self._t, 0.0)
        nominal = self._tau + dt
        tau = nominal
        p = np.array([x[X.x], x[X.y]])
        # The first deadband m of along-track error is the feedback's.
        target = self._beyond_deadband(nominal, p) if self.deadband > 0.0 else p
        for _ in range(2 if target is not None else 0):
            ref = traj.state_at(min(max(tau, traj.t0), traj.tf))
            v = np.array([ref[X.xdot], ref[X.ydot]])
            speed2 = float(v @ v)
            if speed2 < self.min_speed**2:
                break
            tau += float((target - ref[[X.x, X.y]]) @ v) / speed2
        tau = min(max(tau, self._tau + (1.0 - self.max_rate_change) * dt), self._tau + (1.0 + self.max_ahead) * dt)
        if not math.isfinite(tau):
            tau = nominal
        self._t = float(t)
        self._tau = float(min(max(tau, traj.t0), traj.tf))
        return self._tau
