"""Re-timing of a tracked reference: the reference time follows the platform along the
path, so a platform held back or pushed ahead is not steered to a stale point.

A tracker indexes its plan by a reference time ``tau`` instead of the clock ``t``.
Each call advances ``tau`` by the elapsed time, then moves it to the along-track
projection of the estimated position onto the planned path (Gauss-Newton steps on
``|p_ref(tau) - p|^2`` linearised with the reference velocity), and finally bounds its
rate: ``(1 - max_rate_change) dt <= dtau <= (1 + max_rate_change) dt``. With the
default ``max_rate_change = 1`` the reference holds (never runs backwards) when the
platform is held back and runs at most twice as fast when it is ahead. Where the plan
is at rest (speed below ``min_speed``) the position says nothing about time, and
``tau`` advances with the clock.
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.signals import X

__all__ = ["ReferenceClock"]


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
    """

    def __init__(self, trajectory, max_rate_change: float = 1.0, min_speed: float = 1e-4) -> None:
        if not (isinstance(max_rate_change, (int, float)) and 0.0 <= max_rate_change <= 1.0):
            raise ConfigError(f"controller.retime_rate must be in [0, 1] (bound on |dtau/dt - 1|), got {max_rate_change!r}")
        self.trajectory = trajectory
        self.max_rate_change = float(max_rate_change)
        self.min_speed = float(min_speed)
        self.reset(trajectory.t0)

    def reset(self, t: float) -> None:
        """Start with ``tau = t`` at clock time ``t``."""
        self._t = float(t)
        self._tau = float(min(max(t, self.trajectory.t0), self.trajectory.tf))

    @property
    def tau(self) -> float:
        """The last reference time (s)."""
        return self._tau

    def update(self, t: float, x: np.ndarray) -> float:
        """Reference time at clock time ``t`` for the estimated state ``x`` (7,)."""
        traj = self.trajectory
        dt = max(float(t) - self._t, 0.0)
        nominal = self._tau + dt
        tau = nominal
        p = np.array([x[X.x], x[X.y]])
        for _ in range(2):
            ref = traj.state_at(min(max(tau, traj.t0), traj.tf))
            v = np.array([ref[X.xdot], ref[X.ydot]])
            speed2 = float(v @ v)
            if speed2 < self.min_speed**2:
                break
            tau += float((p - ref[[X.x, X.y]]) @ v) / speed2
        r = self.max_rate_change
        tau = min(max(tau, self._tau + (1.0 - r) * dt), self._tau + (1.0 + r) * dt)
        if not math.isfinite(tau):
            tau = nominal
        self._t = float(t)
        self._tau = float(min(max(tau, traj.t0), traj.tf))
        return self._tau
