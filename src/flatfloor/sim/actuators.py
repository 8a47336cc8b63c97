"""The actuators, written once for every plant: solenoid valves with minimum dwell
times, and the wheel motor with its torque and speed limits.

Both plants hold a command over a call of ``advance(valves, tau, n_steps)``. The rules:

- **Valves.** A valve that is commanded to switch does so at the first base step its
  dwell allows: ``min_on`` ticks after it opened, ``min_off`` ticks after it closed
  (with ``enforce`` off, at once). Under a held command each valve switches at most
  once per call, so :func:`plan_valve_switches` fixes that tick when the call starts.
  A *new* command (a change of the commanded state) that arrives before the dwell has
  passed is held back and counted once as a violation.
- **Faulty valves.** A failed valve (:mod:`flatfloor.sim.faults`) ignores its command:
  :func:`faulted_command` forces it closed or open before the rules above apply, and a
  weak thruster's thrust is scaled.
- **Thrust.** A valve's thrust starts ``open_delay`` after the driver opens it and ends
  ``close_delay`` after it closes it, and follows a first-order rise (``rise_time``) and
  decay (``fall_time``) in between (:func:`thrust_level`; all zero = a step at the
  switch). A delay is measured from the latest switch, so it must be shorter than the
  valve's dwell times (checked). A cold-gas tank that blows down delivers
  ``1 - blowdown * impulse_so_far`` of the thrust (:func:`blowdown_factor`).
- **Wheel motor.** The torque is clipped to ``+-max_torque`` (:func:`clip_torque`); at
  the speed limit a torque that would spin the wheel further is cut to zero
  (:func:`limit_wheel_speed`), as the motor driver does. The motor delivers
  ``torque_gain`` times that, less the bearing's friction (:func:`wheel_friction`).

The functions are numba-compiled: the native plant's kernel calls them per base step,
and :class:`flatfloor.sim.mujoco_plant.MujocoPlant` calls the same functions from Python.
All arrays are updated in place; ticks are int64 counts of the base step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.jit import njit

if TYPE_CHECKING:
    from flatfloor.model.platform import Platform

__all__ = ["NEVER", "ValveBank", "ThrusterSettings", "plan_valve_switches", "apply_valve_switches", "clip_torque",
           "limit_wheel_speed", "thrust_level", "blowdown_factor", "wheel_friction", "COULOMB_SMOOTHING",
           "faulted_command"]

#: Wheel speed (rad/s) below which Coulomb friction is ramped linearly to zero, so a
#: wheel at rest does not chatter between the friction's signs at the base step.
COULOMB_SMOOTHING = 0.01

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


@njit
def thrust_level(i, tick, valve_on, last_switch, open_ticks, close_ticks, rise, fall, level,
                 target):  # pragma: no cover - compiled
    """Thruster ``i``'s mean thrust (N) over the base step at ``tick``; updates ``level[i]``.

    The thrust heads for ``target`` (N) from ``open_ticks[i]`` after the valve opened,
    and for zero from ``close_ticks[i]`` after it closed, exponentially: ``rise[i]``
    (``fall[i]`` when falling) holds the fraction of the gap closed by the step's end
    and the step's mean fraction (both 1 = at once), so the impulse is exact."""
    since = tick - last_switch[i]
    flowing = since >= open_ticks[i] if valve_on[i] else since < close_ticks[i]
    goal = target if flowing else 0.0
    lag = rise if goal > level[i] else fall
    if lag[i, 0] >= 1.0:
        level[i] = goal
        return goal
    gap = goal - level[i]
    mean = level[i] + gap * lag[i, 1]
    level[i] += gap * lag[i, 0]
    return mean


@njit
def blowdown_factor(blowdown, impulse):  # pragma: no cover - compiled
    """The fraction of nominal thrust a tank delivers after ``impulse`` (N s) at a loss
    of ``blowdown`` per N s (0 = a regulated, constant supply)."""
    return max(0.0, 1.0 - blowdown * impulse)


@njit
def wheel_friction(omega, viscous, coulomb):  # pragma: no cover - compiled
    """Bearing friction torque on the rotor (N m, opposing ``omega``, rad/s):
    ``viscous * omega + coulomb * sign(omega)``, the sign ramped below
    :data:`COULOMB_SMOOTHING`."""
    return viscous * omega + coulomb * omega / max(abs(omega), COULOMB_SMOOTHING)


def faulted_command(cmd: np.ndarray, forced: np.ndarray) -> np.ndarray:
    """The command the true valves act on: ``cmd`` (n,) bool where ``forced`` (n,) int8 is
    -1 (a healthy valve), closed where it is 0 (stuck closed), open where 1 (stuck open)."""
    if not np.any(forced >= 0):
        return cmd
    return np.where(forced < 0, cmd, forced > 0)


@dataclass
class ValveBank:
    """The valves' state both plants keep: applied states, switch ticks, the last
    command, and the opening and violation counts (arrays of ``n``, updated in place by
    the compiled functions).

    The arrays are rows of two blocks, ``flags`` (3, n) bool (``valve_on``,
    ``last_cmd``, ``opened``) and ``counts`` (4, n) int64 (``last_switch``,
    ``openings``, ``violations``, ``switch_at``), so a compiled kernel takes the whole
    bank as two arguments (each argument costs a call from Python)."""

    valve_on: np.ndarray
    last_switch: np.ndarray
    last_cmd: np.ndarray
    openings: np.ndarray
    violations: np.ndarray
    switch_at: np.ndarray
    opened: np.ndarray
    flags: np.ndarray
    counts: np.ndarray

    @classmethod
    def closed(cls, n: int) -> ValveBank:
        """All ``n`` valves closed, as if long ago: they may open at once."""
        flags = np.zeros((3, n), dtype=np.bool_)
        counts = np.zeros((4, n), dtype=np.int64)
        counts[0] = -(10**9)
        counts[3] = NEVER
        return cls(valve_on=flags[0], last_switch=counts[0], last_cmd=flags[1], openings=counts[1],
                   violations=counts[2], switch_at=counts[3], opened=flags[2], flags=flags, counts=counts)


@dataclass(frozen=True)
class ThrusterSettings:
    """What both plants derive from the platform and the plant step for their valves:
    each thruster's thrust (N), the dwell
    times in plant ticks, each valve's delays (ticks), and its rise and fall per step
    (``(n, 2)``: the fraction of the gap closed in a step, and the step's mean fraction;
    see :func:`thrust_level`)."""

    thrust: np.ndarray
    min_on_ticks: int
    min_off_ticks: int
    open_ticks: np.ndarray
    close_ticks: np.ndarray
    rise: np.ndarray
    fall: np.ndarray

    @property
    def ideal(self) -> bool:
        """True when every valve switches its thrust as a step, with no delay."""
        return bool(not self.open_ticks.any() and not self.close_ticks.any()
                    and (self.rise[:, 0] >= 1.0).all() and (self.fall[:, 0] >= 1.0).all())

    @classmethod
    def of(cls, platform: Platform, dt: float) -> ThrusterSettings:
        """From ``platform`` and the plant step ``dt`` (s); refuses a valve delay as long
        as the dwell time it must fit in."""
        min_on, min_off = platform.valves.min_on_time, platform.valves.min_off_time
        for t in platform.thrusters:
            for key, dwell in (("open_delay", min_on), ("close_delay", min_off)):
                if getattr(t, key) > 0 and getattr(t, key) >= dwell:
                    raise ConfigError(f"platform thruster {t.name}: {key} = {getattr(t, key)} s must be shorter than "
                                      f"the valve's dwell time ({dwell} s) it is measured within")

        def lag(tau: float) -> tuple[float, float]:
            if tau <= 0:
                return (1.0, 1.0)
            closed = -math.expm1(-dt / tau)
            return (closed, 1.0 - closed * tau / dt)

        ts = platform.thrusters
        return cls(platform.thrust.copy(), int(round(min_on / dt)), int(round(min_off / dt)),
                   np.array([int(round(t.open_delay / dt)) for t in ts], dtype=np.int64),
                   np.array([int(round(t.close_delay / dt)) for t in ts], dtype=np.int64),
                   np.array([lag(t.rise_time) for t in ts]).reshape(-1, 2),
                   np.array([lag(t.fall_time) for t in ts]).reshape(-1, 2))
