"""Guards of a run: limits checked before the work starts, and divergence checked
while the loop runs, so that a run never comes back wrong looking right.

Config section ``guards`` (every key optional)::

    guards:
      max_position_error_m: 0.25   # stop when |(x, y) - (x, y)_ref| exceeds this (m)
      max_heading_error_deg: 90    # ... or the *unwrapped* heading error exceeds this (deg)
      on_floor: true               # ... or the platform's centre leaves the floor area
      max_duration_s: 3600         # refuse longer runs before planning (s)
      max_memory_mb: 2000          # refuse runs whose arrays would need more (MB)

A run stopped by a guard keeps its samples up to the stop and gets status
``diverged`` (see :data:`RUN_STATUSES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.jit import njit
from flatfloor.core.options import section_config

if TYPE_CHECKING:
    from flatfloor.system.log import SeriesLog

__all__ = ["RUN_STATUSES", "GuardConfig", "DivergenceGuard", "check_limits", "estimated_memory_mb"]

RUN_STATUSES = ("ok", "diverged", "failsafe", "safe_stop", "interrupted")
"""``metrics.json`` ``status``: ``ok`` (ran to the end within the guards), ``diverged``
(a guard stopped it, or the platform left the map), ``failsafe`` (a run over nodes whose
simulator closed the valves for lack of commands), ``safe_stop`` (a stuck-open thruster
the others could not counter: the platform was held, then the run ended;
:mod:`flatfloor.system.fault_response`), ``interrupted`` (Ctrl-C)."""

_REF_BLOCK = 1024
"""Samples of the reference evaluated at a time (bounded memory, vectorised)."""

# The guard's numbers the compiled check reads (:func:`_within`), one float array.
(_G_FIRST, _G_T0, _G_DT, _G_MAX_XY, _G_MAX_HEADING, _G_POSITION, _G_AREA, _G_XA, _G_XB, _G_YA,
 _G_YB) = range(11)


@njit
def _within(t_col, x_true, row, ref, g):  # pragma: no cover - compiled
    """True when row ``row`` of the log (its time ``t_col``, true state ``x_true``) is
    within every guard, by the arithmetic of :meth:`DivergenceGuard._check`; False when
    it is not, or when its reference sample is outside the block ``ref`` (rows
    ``(x, y, theta)`` from sample ``g[_G_FIRST]``): the Python check then decides."""
    t = t_col[row]
    px, py, th = x_true[row, 0], x_true[row, 1], x_true[row, 2]
    i = int(round((t - g[_G_T0]) / g[_G_DT])) - int(g[_G_FIRST])
    if not (0 <= i < ref.shape[0]):
        return False
    if g[_G_POSITION] != 0.0 and not math.hypot(px - ref[i, 0], py - ref[i, 1]) <= g[_G_MAX_XY]:
        return False
    if not abs(th - ref[i, 2]) <= g[_G_MAX_HEADING]:
        return False
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(th)):
        return False
    if g[_G_AREA] != 0.0 and not (g[_G_XA] <= px <= g[_G_XB] and g[_G_YA] <= py <= g[_G_YB]):
        return False
    return True


@dataclass(frozen=True)
class GuardConfig:
    """The ``guards`` section of a run config (see the module docstring).

    Attributes
    ----------
    max_position_error_m : float
        Largest tolerated position error (m), > 0.
    max_heading_error_deg : float
        Largest tolerated unwrapped heading error (deg), > 0.
    on_floor : bool
        Stop when the platform's centre leaves the floor area.
    max_duration_s : float
        Longest run accepted (s), > 0.
    max_memory_mb : float
        Largest estimated memory of the run's arrays (MB), > 0.
    """

    max_position_error_m: float = 0.25
    max_heading_error_deg: float = 90.0
    on_floor: bool = True
    max_duration_s: float = 3600.0
    max_memory_mb: float = 2000.0

    def __post_init__(self) -> None:
        for name in ("max_position_error_m", "max_heading_error_deg", "max_duration_s", "max_memory_mb"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ConfigError(f"guards.{name} must be a positive number, got {value!r}")
        if not isinstance(self.on_floor, bool):
            raise ConfigError(f"guards.on_floor must be true or false, got {self.on_floor!r}")

    @classmethod
    def from_config(cls, config: dict) -> GuardConfig:
        """The guards of a resolved run config (defaults where not given)."""
        return section_config(cls, config, "guards")


def estimated_memory_mb(duration_s: float, sample_hz: float, controller_hz: float) -> float:
    """Peak memory (MB) of a run's arrays: the logged series (about 60 floats per
    sample) and the controller's set-up along the plan (about 1000 floats per
    controller step: Jacobians, discretisation blocks, gains)."""
    return (duration_s * sample_hz * 60 * 8 + duration_s * controller_hz * 1000 * 8) / 1e6


def check_limits(guards: GuardConfig, duration_s: float, sample_hz: float, controller_hz: float) -> None:
    """Refuse a run longer than ``guards.max_duration_s`` or whose arrays would need
    more than ``guards.max_memory_mb``, naming the key that raises the limit."""
    if not math.isfinite(duration_s) or duration_s > guards.max_duration_s:
        raise ConfigError(
            f"the run lasts {duration_s:g} s (last waypoint time), over guards.max_duration_s = "
            f"{guards.max_duration_s:g} s; check the waypoint times, or raise the limit with "
            f"--set guards.max_duration_s={max(duration_s, 0) * 1.01:.6g}"
        )
    need = estimated_memory_mb(duration_s, sample_hz, controller_hz)
    if need > guards.max_memory_mb:
        raise ConfigError(
            f"the run would need about {need:.0f} MB ({duration_s:g} s at {sample_hz:g} Hz samples, "
            f"{controller_hz:g} Hz controller), over guards.max_memory_mb = {guards.max_memory_mb:g}; "
            f"shorten it, or raise the limit with --set guards.max_memory_mb={need * 1.1:.0f}"
        )


class DivergenceGuard:
    """Checks each logged sample of a run against its reference.

    Parameters
    ----------
    config : GuardConfig
    trajectory : Trajectory
        The plan tracked (``state_at``, ``t0``, ``tf``).
    sample_dt : float
        Time between logged samples (s), starting at ``trajectory.t0``.
    floor_area : (xmin, xmax, ymin, ymax) or None
        The usable floor (m); None: not checked.
    """

    def __init__(self, config: GuardConfig, trajectory, sample_dt: float,
                 floor_area: tuple[float, float, float, float] | None) -> None:
        self.config = config
        self._trajectory = trajectory
        self._dt = float(sample_dt)
        self._area = floor_area if config.on_floor else None
        self._max_heading = math.radians(config.max_heading_error_deg)
        self._max_xy = config.max_position_error_m
        self._t0 = float(trajectory.t0)
        self._first = 0
        self._ref = np.empty((0, 3))  # rows (x, y, theta) of the reference from sample _first
        self._check_position = True
        area = self._area or (0.0, 0.0, 0.0, 0.0)
        self._numbers = np.array([0.0, self._t0, self._dt, self._max_xy, self._max_heading, 1.0,
                                  float(self._area is not None), *area])  # for _within (layout _G_*)

    def retarget(self, trajectory, *, position: bool = True) -> None:
        """Check the samples from now on against ``trajectory``, which starts at the
        current sample time; ``position=False`` drops the position-error check (a safe
        stop's hold is best effort: the heading and floor checks still apply)."""
        self._trajectory = trajectory
        self._t0 = float(trajectory.t0)
        self._check_position = position
        self._first = 0
        self._ref = np.empty((0, 3))
        self._numbers[[_G_FIRST, _G_T0, _G_POSITION]] = 0.0, self._t0, float(position)

    def _reference(self, k: int) -> list[float]:
        """``(x, y, theta)`` of the reference at sample ``k``, from a block evaluated at once."""
        i = k - self._first
        if not 0 <= i < len(self._ref):
            tr = self._trajectory
            times = tr.t0 + self._dt * np.arange(k, k + _REF_BLOCK)
            self._ref = np.ascontiguousarray(tr.state_at(np.clip(times, tr.t0, tr.tf))[:, :3])
            self._first, i = k, 0
            self._numbers[_G_FIRST] = k
        rx, ry, rth = self._ref[i].tolist()
        return [rx, ry, rth]

    def check(self, t: float, x: np.ndarray) -> str | None:
        """None while the sample at time ``t`` (s) of true state ``x`` (7,) is within
        the guards, else the reason (which guard, time, values, the key to change)."""
        px, py, th = x[:3].tolist()
        return self._check(float(t), px, py, th)

    def __call__(self, log: SeriesLog, row: int) -> str | None:
        """The loop's stop check (:data:`flatfloor.system.executor.StopCheck`):
        :meth:`check` on row ``row`` of ``log``. A row within the guards passes in one
        compiled call (:func:`_within`, the same arithmetic); any other, and the first
        of each reference block, goes through :meth:`check`, which says why."""
        x = log.x_true
        if _within(log.t, x, row, self._ref, self._numbers):
            return None
        return self._check(log.t.item(row), x.item(row, 0), x.item(row, 1), x.item(row, 2))

    def _check(self, t: float, px: float, py: float, th: float) -> str | None:
        rx, ry, rth = self._reference(int(round((t - self._t0) / self._dt)))
        e_xy = math.hypot(px - rx, py - ry)
        if self._check_position and not e_xy <= self._max_xy:  # NaN fails too
            return (f"position error {e_xy:.3g} m at t = {t:.3f} s exceeds guards.max_position_error_m = "
                    f"{self.config.max_position_error_m:g} m")
        e_th = abs(th - rth)
        if not e_th <= self._max_heading:
            return (f"heading error {math.degrees(e_th):.1f} deg (unwrapped) at t = {t:.3f} s exceeds "
                    f"guards.max_heading_error_deg = {self.config.max_heading_error_deg:g} deg")
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(th)):
            return f"the state became non-finite at t = {t:.3f} s"
        if self._area is not None:
            xa, xb, ya, yb = self._area
            if not (xa <= px <= xb and ya <= py <= yb):
                return (f"the platform left the floor area x [{xa:g}, {xb:g}] m, y [{ya:g}, {yb:g}] m at "
                        f"t = {t:.3f} s, at ({px:.3f}, {py:.3f}) m (guards.on_floor)")
        return None
