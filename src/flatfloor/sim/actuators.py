"""The actuators, written once for every plant: solenoid valves with minimum dwell
times, and the wheel motor with its torque and speed limits.

Both plants hold a command over a call of ``advance(valves, tau, n_steps)``. The rules:

- **Valves.** A valve that is commanded to switch does so at the first base step its
  dwell allows: ``min_on`` ticks after it opened, ``min_off`` ticks after it closed
  (with ``enforce`` off, at once). Under a held command each valve switches at most
  once per call, so :func:`plan_valve_switches` fixes that tick when the call starts.
  A *new* command (a change of the commanded state) that arrives before the dwell has
  passed is held back and counted once as a violation.
- **Wheel motor.** The torque is clipped to ``+-max_torque`` (:func:`clip_torque`); at
  the speed limit a torque that would spin the wheel further is cut to zero
  (:func:`limit_wheel_speed`), as the motor driver does.

The functions are numba-compiled: the native plant's kernel calls them per base step,
and :class:`flatfloor.sim.mujoco_plant.MujocoPlant` calls the same functions from Python.
All arrays are updated in place; ticks are int64 counts of the base step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.jit import njit

if TYPE_CHECKING:
    from flatfloor.model.platform import Platform

__all__ = ["NEVER", "ValveBank", "ThrusterSettings", "plan_valve_switches", "apply_valve_switches", "clip_torque",
           "limit_wheel_speed"]

#: ``switch_at`` entry for "this valve does not switch during the call".
NEVER = -1


@njit
def plan_valve_switches(cmd, valve_on, last_cmd, last_switch, violations, tick0, min_on, min_off, enforce,
                        switch_at):  # pragma: no cover - compiled
    """Plan the switches of a command held from tick ``tick0``; counts violations.

    Parameters
    ----------
    cmd : (n,) bool
        Commanded valve states, held over the call.
    valve_on, last_switch : (n,) bool, (n,) int64
        Applied states and the tick each last switched.
    last_cmd : (n,) bool
        The previous call's command (updated to ``cmd``).
    violations : (n,) int64
        Incremented for each new command that comes before its dwell time.
    tick0, min_on, min_off : int
        First tick of the call and the dwell times in ticks.
    enforce : bool
        Apply the dwell times (else switch at once).
    switch_at : (n,) int64, out
        The tick each valve will switch at, or :data:`NEVER`.
    """
    for i in range(cmd.shape[0]):
        switch_at[i] = NEVER
        if cmd[i] != valve_on[i]:
            need = min_on if valve_on[i] else min_off
            ready = last_switch[i] + need
            if enforce and tick0 < ready:
                if cmd[i] != last_cmd[i]:
                    violations[i] += 1
                switch_at[i] = ready
            else:
                switch_at[i] = tick0
        last_cmd[i] = cmd[i]


@njit
def apply_valve_switches(tick, cmd, switch_at, valve_on, last_switch, openings, opened):  # pragma: no cover - compiled
    """Switch the valves planned for ``tick``; ``opened`` (n,) bool out marks the valves
    that opened now (a new pulse). Returns the number of valves switched."""
    switched = 0
    for i in range(cmd.shape[0]):
        opened[i] = False
        if switch_at[i] == tick:
            valve_on[i] = cmd[i]
            last_switch[i] = tick
            switched += 1
            if cmd[i]:
                openings[i] += 1
                opened[i] = True
    return switched


@njit
def clip_torque(tau, max_torque):  # pragma: no cover - compiled
    """Motor torque within ``+-max_torque`` (N m); returns ``(tau, clipped)``."""
    if tau > max_torque:
        return max_torque, True
    if tau < -max_torque:
        return -max_torque, True
    return tau, False


@njit
def limit_wheel_speed(tau, omega, max_speed):  # pragma: no cover - compiled
    """The torque a wheel at speed ``omega`` (rad/s) takes: zero when at its speed limit
    and ``tau`` would spin it further; returns ``(tau, saturated)``."""
    if (omega >= max_speed and tau > 0.0) or (omega <= -max_speed and tau < 0.0):
        return 0.0, True
    return tau, False


@dataclass
class ValveBank:
    """The valves' state both plants keep: applied states, switch ticks, the last
    command, and the opening and violation counts (arrays of ``n``, updated in place by
    the compiled functions)."""

    valve_on: np.ndarray
    last_switch: np.ndarray
    last_cmd: np.ndarray
    openings: np.ndarray
    violations: np.ndarray
    switch_at: np.ndarray
    opened: np.ndarray

    @classmethod
    def closed(cls, n: int) -> ValveBank:
        """All ``n`` valves closed, as if long ago: they may open at once."""
        return cls(
            valve_on=np.zeros(n, dtype=np.bool_),
            last_switch=np.full(n, -(10**9), dtype=np.int64),
            last_cmd=np.zeros(n, dtype=np.bool_),
            openings=np.zeros(n, dtype=np.int64),
            violations=np.zeros(n, dtype=np.int64),
            switch_at=np.full(n, NEVER, dtype=np.int64),
            opened=np.zeros(n, dtype=np.bool_),
        )


@dataclass(frozen=True)
class ThrusterSettings:
    """What both plants derive from the platform and the plant config for their valves:
    each thruster's true thrust (N, the nominal times ``thrust_scale``) and the dwell
    times in plant ticks."""

    thrust: np.ndarray
    min_on_ticks: int
    min_off_ticks: int

    @classmethod
    def of(cls, platform: Platform, thrust_scale: object, dt: float) -> ThrusterSettings:
        """From ``platform``, ``plant.thrust_scale`` (None or one factor per thruster) and
        the plant step ``dt`` (s); refuses a scale of the wrong length."""
        n = platform.n_thrusters
        scale = np.ones(n) if thrust_scale is None else np.asarray(thrust_scale, float)
        if scale.shape != (n,):
            raise ConfigError(f"plant.thrust_scale must list {n} factors (one per thruster), got {scale.size}")
        return cls(platform.thrust * scale, int(round(platform.valves.min_on_time / dt)),
                   int(round(platform.valves.min_off_time / dt)))
