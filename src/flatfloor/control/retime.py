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

Each update is one compiled call (:func:`_update_kernel`), sampling the plan through a
:class:`~flatfloor.core.trajectory.Cursor` (the segment search starts where the last
one ended).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.jit import njit
from flatfloor.core.signals import NX, X
from flatfloor.core.trajectory import sample_state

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
        self._cursor = trajectory.cursor()
        self._state = np.zeros(2)  # [clock time of the last update, tau]
        self._ref = np.empty(NX)
        self.reset(trajectory.t0)

    def reset(self, t: float) -> None:
        """Start with ``tau = t`` at clock time ``t``."""
        self._state[0] = float(t)
        self._state[1] = float(min(max(t, self.trajectory.t0), self.trajectory.tf))

    @property
    def tau(self) -> float:
        """The last reference time (s)."""
        return float(self._state[1])

    def update(self, t: float, x: np.ndarray) -> float:
        """Reference time at clock time ``t`` for the estimated state ``x`` (7,)."""
        c = self._cursor
        return _update_kernel(c.knots, c.x, c.xdot, c.hint, self._state, self._ref, float(t), float(x[X.x]),
                              float(x[X.y]), self.max_rate_change, self.max_ahead, self.min_speed, self.deadband)


_PX, _PY, _VX, _VY = X.x, X.y, X.xdot, X.ydot
"""State indices the kernel reads (plain ints: compiled in as constants)."""


@njit
def _clamp(v, lo, hi):  # pragma: no cover - compiled
    """``min(max(v, lo), hi)`` with Python's semantics (a NaN ``v`` stays NaN)."""
    if lo > v:
        v = lo
    if hi < v:
        v = hi
    return v


@njit
def _update_kernel(knots, xs, xdots, hint, state, ref, t, px, py, max_rate_change, max_ahead, min_speed,
                   deadband):  # pragma: no cover - compiled
    """One :meth:`ReferenceClock.update` (module notes), in place on ``state`` = [clock
    time, tau]; ``ref`` (7,) is scratch for the reference samples, ``hint`` (1,) the
    segment search's start (:func:`~flatfloor.core.trajectory.sample_state`). The dot
    products are ``np.dot`` (BLAS, as numpy's ``@``): the numpy formulation's bits."""
    t0, tf = knots[0], knots[knots.shape[0] - 1]
    dt = t - state[0]
    if 0.0 > dt:
        dt = 0.0
    prev = state[1]
    nominal = prev + dt
    tau = nominal
    p = np.array([px, py])
    v = np.empty(2)
    err = np.empty(2)
    target = p
    retime = True
    if deadband > 0.0:
        # The first deadband m of along-track error is the feedback's: re-time on the
        # position moved back along the path by the deadband, if it is beyond it.
        sample_state(knots, xs, xdots, _clamp(nominal, t0, tf), hint, ref)
        v[0], v[1] = ref[_VX], ref[_VY]
        speed = np.hypot(v[0], v[1])
        if speed < min_speed:
            retime = False
        else:
            err[0], err[1] = p[0] - ref[_PX], p[1] - ref[_PY]
            along = np.dot(err, v) / speed
            if abs(along) <= deadband:
                retime = False
            else:
                target = p - math.copysign(deadband, along) * v / speed
    if retime:
        for _ in range(2):  # Gauss-Newton on |p_ref(tau) - target|^2
            sample_state(knots, xs, xdots, _clamp(tau, t0, tf), hint, ref)
            v[0], v[1] = ref[_VX], ref[_VY]
            speed2 = np.dot(v, v)
            if speed2 < min_speed**2:
                break
            err[0], err[1] = target[0] - ref[_PX], target[1] - ref[_PY]
            tau += np.dot(err, v) / speed2
    tau = _clamp(tau, prev + (1.0 - max_rate_change) * dt, prev + (1.0 + max_ahead) * dt)
    if not math.isfinite(tau):
        tau = nominal
    state[0] = t
    state[1] = _clamp(tau, t0, tf)
    return state[1]
