"""The plant: the true state of the platform on its floor, integrated at a fixed base step.

Inputs are what the hardware takes: eight (or n) valve states and a wheel motor torque.
The plant

- integrates :func:`flatfloor.model.platform.rigid_body_rhs` with classical RK4 at the base
  step ``dt`` (1 ms by default), inputs held over the step, the floor's push
  re-evaluated at every RK4 stage from the air-bearing positions;
- enforces the valves' minimum on and off times: a command that would switch a valve
  too early is held until the switch is allowed, and counted as a violation;
- clips the wheel torque to the motor's limit, and cuts it when the wheel is at its
  speed limit and the torque would spin it further (a saturated wheel cannot spin up);
  valves and motor are :mod:`flatfloor.sim.actuators`, shared with the MuJoCo plant;
- counts valve openings, impulse, and the time the wheel spent clipped or saturated.

Time is counted in integer ticks of ``dt``. The loop over base steps runs in one
numba-compiled kernel per call of :meth:`Plant.advance`, so the caller pays Python
overhead once per control or measurement period, not once per millisecond.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from flatfloor.core.errors import ConfigError, OutOfMapError
from flatfloor.core.interfaces import DEFAULT_PLANT_DT
from flatfloor.core.jit import njit
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX
from flatfloor.model.floor import Floor, floor_push_at
from flatfloor.model.kernels import rk4_step_into
from flatfloor.model.platform import Platform
from flatfloor.sim.actuators import (
    ThrusterSettings,
    ValveBank,
    apply_valve_switches,
    blowdown_factor,
    clip_torque,
    faulted_command,
    limit_wheel_speed,
    plan_valve_switches,
    thrust_level,
    wheel_friction,
)
from flatfloor.sim.faults import FaultSchedule
from flatfloor.sim.reality.draw import PlantEffects
from flatfloor.sim.streams import NormalBlocks

__all__ = ["PlantConfig", "PlantStats", "PlantBackend", "PlantReadouts", "Plant"]




@dataclass(frozen=True)
class PlantConfig:
    """Settings of the plant (how it integrates; what it integrates is the platform,
    the floor and the :class:`~flatfloor.sim.reality.PlantEffects` it is given).

    Attributes
    ----------
    dt : float
        Base integration step (s). 1 ms resolves the 100 ms minimum valve pulse to 1 %.
    enforce_valve_timing : bool
        Hold valves for their minimum on/off times (as the hardware driver does).
    """

    dt: float = DEFAULT_PLANT_DT
    enforce_valve_timing: bool = True

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ConfigError(f"plant.dt must be a positive step in s (e.g. 0.001), got {self.dt}")

    @classmethod
    def from_dict(cls, data: dict | None) -> PlantConfig:
        """Build from a config mapping; unknown keys are refused with the allowed list."""
        return make_config(cls, dict(data or {}), "plant", noun="key")


@dataclass
class PlantStats:
    """What the plant counted since :meth:`Plant.reset`.

    Attributes
    ----------
    openings : (n,) int array
        Valve openings (off -> on transitions) per thruster.
    impulse : float
        Total thruster impulse (N s), all thrusters.
    valve_violations : (n,) int array
        Valve commands (changes of the commanded state) that came before the valve had
        been on / off for its minimum time, and were held back.
    wheel_saturated_s : float
        Time the wheel torque was cut because the wheel was at its speed limit (s).
    wheel_torque_clipped_s : float
        Time the commanded torque exceeded the motor limit and was clipped (s).
    wheel_saturated_high_s, wheel_saturated_low_s : float
        The part of ``wheel_saturated_s`` at the upper (+max_speed) and the lower
        (-max_speed) end of the wheel's range (s).
    """

    openings: np.ndarray
    impulse: float = 0.0
    valve_violations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    wheel_saturated_s: float = 0.0
    wheel_torque_clipped_s: float = 0.0
    wheel_saturated_high_s: float = 0.0
    wheel_saturated_low_s: float = 0.0


# The plant's float state is one array (each argument of a compiled call costs time
# on every call from Python): the true state, the state at the start of the last call
# (for an error message), the floor wrench at the end of it, the counters, then per
# thruster the pulse factor, the factor of pulses starting in this call, the thrust
# level and the thrust this call (nominal, or a fault's).
_F_X, _F_X_BEFORE, _F_FLOOR = 0, 7, 14
_S_IMPULSE, _S_SAT_TICKS, _S_CLIP_TICKS, _S_SAT_HI_TICKS, _S_SAT_LO_TICKS = 17, 18, 19, 20, 21
_F_PER_THRUSTER = 22
_F_PULSE, _F_FRESH, _F_LEVEL, _F_THRUST = 0, 1, 2, 3  # rows of the per-thruster block

# A plant's fixed parameters: floats (``_P_*``), and ints (``_I_*``, then each valve's
# open delay and close delay in ticks).
(_P_DT, _P_BLOWDOWN, _P_MASS, _P_BODY_INERTIA, _P_WHEEL_INERTIA, _P_COM_X, _P_COM_Y, _P_MAX_TORQUE, _P_MAX_SPEED,
 _P_TORQUE_GAIN, _P_VISCOUS, _P_COULOMB, _P_FLOOR_SCALE, _P_GX0, _P_GY0, _P_CELL) = range(16)
_I_MIN_ON, _I_MIN_OFF, _I_ENFORCE, _I_FLAT, _I_DELAYS = 0, 1, 2, 3, 4

_NO_NOISE = np.zeros(0)
"""The kernel's ``noise`` when no pulse factors are drawn (the last ones hold)."""


@njit
def _advance_kernel(fs, flags, counts, cmd, tau_cmd, n_steps, tick0, ip, fp, lags, wrench, heights,
                    bearings, noise):  # pragma: no cover - compiled
    """Integrate ``n_steps`` RK4 steps in place: the float state ``fs`` (layout ``_F_*``)
    and the valve bank (``flags``, ``counts``: :class:`ValveBank`'s blocks), with the
    fixed parameters ``ip``, ``fp`` (``_I_*``, ``_P_*``) and ``lags`` (rise, fall, each
    (n, 2)); writes the floor wrench at the end; returns whether the state is finite.
    ``noise`` (n,) are the relative thrust errors of the pulses that start in this call
    (their factors ``1 + noise``; empty: the last call's factors hold).

    Valves and wheel motor follow :mod:`flatfloor.sim.actuators` (the rules both plants
    share); the thrust follows each valve's delays and rise/fall (:func:`thrust_level`),
    scaled by the tank's blowdown; the wheel bearing's friction acts on the rotor."""
    n = flags.shape[1]
    x = fs[_F_X:_F_X + 7]
    fs[_F_X_BEFORE:_F_X_BEFORE + 7] = x
    per = fs[_F_PER_THRUSTER:_F_PER_THRUSTER + 4 * n].reshape((4, n))
    pulse_factor, fresh_factor, level, thrust = per[_F_PULSE], per[_F_FRESH], per[_F_LEVEL], per[_F_THRUST]
    valve_on, last_cmd, opened = flags[0], flags[1], flags[2]
    last_switch, openings, violations, switch_at = counts[0], counts[1], counts[2], counts[3]
    open_ticks, close_ticks = ip[_I_DELAYS:_I_DELAYS + n], ip[_I_DELAYS + n:_I_DELAYS + 2 * n]
    rise, fall = lags[0], lags[1]
    if noise.shape[0] == n:
        for i in range(n):
            fresh_factor[i] = 1.0 + noise[i]
    dt, mass, blowdown = fp[_P_DT], fp[_P_MASS], fp[_P_BLOWDOWN]
    body_inertia, wheel_inertia, com_x, com_y = fp[_P_BODY_INERTIA], fp[_P_WHEEL_INERTIA], fp[_P_COM_X], fp[_P_COM_Y]
    max_speed, torque_gain, viscous, coulomb = fp[_P_MAX_SPEED], fp[_P_TORQUE_GAIN], fp[_P_VISCOUS], fp[_P_COULOMB]
    floor_scale, gx0, gy0, cell = fp[_P_FLOOR_SCALE], fp[_P_GX0], fp[_P_GY0], fp[_P_CELL]
    flat = ip[_I_FLAT] != 0
    u = np.zeros(n + 1)
    tau, clipped = clip_torque(tau_cmd, fp[_P_MAX_TORQUE])  # the command is held over the call
    plan_valve_switches(cmd, valve_on, last_cmd, last_switch, violations, tick0, ip[_I_MIN_ON], ip[_I_MIN_OFF],
                        ip[_I_ENFORCE] != 0, switch_at)
    for s in range(n_steps):
        tick = tick0 + s
        if apply_valve_switches(tick, cmd, switch_at, valve_on, last_switch, openings, opened):
            for i in range(n):
                if opened[i]:
                    pulse_factor[i] = fresh_factor[i]
        tank = blowdown_factor(blowdown, fs[_S_IMPULSE])
        for i in range(n):
            u[1 + i] = thrust_level(i, tick, valve_on, last_switch, open_ticks, close_ticks, rise, fall,
                                    level, thrust[i] * pulse_factor[i] * tank)
            fs[_S_IMPULSE] += u[1 + i] * dt
        t_eff, saturated = limit_wheel_speed(tau, x[6], max_speed)
        if saturated:
            fs[_S_SAT_TICKS] += 1.0
            fs[_S_SAT_HI_TICKS if x[6] > 0.0 else _S_SAT_LO_TICKS] += 1.0
        if clipped:
            fs[_S_CLIP_TICKS] += 1.0
        u[0] = t_eff * torque_gain - wheel_friction(x[6], viscous, coulomb)
        rk4_step_into(x, x, u, 0.0, 0.0, 0.0, dt, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
                      floor_scale, flat, heights, gx0, gy0, cell, bearings)
    fx, fy, mz = floor_push_at(flat, heights, gx0, gy0, cell, bearings, mass, com_x, com_y, x[0], x[1], x[2])
    fs[_F_FLOOR] = floor_scale * fx
    fs[_F_FLOOR + 1] = floor_scale * fy
    fs[_F_FLOOR + 2] = floor_scale * mz
    finite = True
    for j in range(7):
        finite = finite and math.isfinite(x[j])
    return finite


class PlantBackend(Protocol):
    """What the loop needs of a plant (:class:`Plant`, :class:`flatfloor.sim.mujoco_plant.MujocoPlant`)."""

    platform: Platform
    config: PlantConfig

    def reset(self, x0: np.ndarray) -> np.ndarray: ...

    def advance(self, valves: np.ndarray, tau: float, n_steps: int = 1) -> np.ndarray: ...

    @property
    def state(self) -> np.ndarray: ...

    @property
    def floor_wrench(self) -> np.ndarray: ...

    @property
    def stats(self) -> PlantStats: ...


class PlantReadouts:
    """Read-outs both plant backends share: time from the integer tick count ``_tick``
    and ``config.dt``, and copies of the applied valves and the floor wrench."""

    config: PlantConfig
    _tick: int
    _bank: ValveBank
    _floor_wrench: np.ndarray

    @property
    def dt(self) -> float:
        """Base step (s)."""
        return self.config.dt

    @property
    def tick(self) -> int:
        """Base steps since reset."""
        return self._tick

    @property
    def time(self) -> float:
        """Simulated time since reset (s), from the integer tick count."""
        return self._tick * self.config.dt

    @property
    def valves(self) -> np.ndarray:
        """Copy of the valve states actually applied (n bools)."""
        return self._bank.valve_on.copy()

    @property
    def floor_wrench(self) -> np.ndarray:
        """Floor wrench ``[F_x, F_y, M_z]`` (N, N, N m) at the current state."""
        return self._floor_wrench.copy()


class Plant(PlantReadouts):
    """True-state simulation of a platform on a floor.

    Parameters
    ----------
    platform : Platform
        The true platform (a drawn reality's, :mod:`flatfloor.sim.reality`, or the model
        itself): its mass, inertia, centre of mass, thrusters with their valve timing
        and the wheel with its friction are what the plant integrates.
    floor : Floor
        The true floor.
    config : PlantConfig
    rng : numpy.random.Generator, optional
        The run's ``plant`` stream; needed when ``effects.thrust_noise`` > 0.
    effects : PlantEffects, optional
        Per-pulse thrust noise, tank blowdown and command latency (default none).
    faults : FaultSchedule, optional
        Thruster faults of the true platform (:mod:`flatfloor.sim.faults`); none by default.

    Notes
    -----
    Data in, data out: :meth:`advance` takes the valve states (n bools) and the wheel
    torque (N m), holds them for ``n_steps`` base steps and returns the new state.
    The theta state is not wrapped (it is continuous); wrap it where it is reported.
    """

    def __init__(
        self,
        platform: Platform,
        floor: Floor,
        config: PlantConfig | None = None,
        rng: np.random.Generator | None = None,
        effects: PlantEffects | None = None,
        faults: FaultSchedule | None = None,
    ) -> None:
        self.config = config or PlantConfig()
        self.effects = effects or PlantEffects()
        self.faults = faults or FaultSchedule.none(platform, self.config.dt)
        if self.effects.thrust_noise > 0 and rng is None:
            raise ConfigError("reality.thrust_noise > 0 needs the run's random generator: pass rng=")
        self.platform = platform
        self.floor = floor
        self.rng = rng
        n = platform.n_thrusters
        dt = self.config.dt
        self._valves = v = ThrusterSettings.of(platform, dt)
        flat, heights, gx0, gy0, cell = floor.kernel_data()
        w = platform.wheel
        self._fp = np.array([dt, self.effects.blowdown, platform.mass, platform.body_inertia, w.inertia,
                             *platform.center_of_mass, w.max_torque, w.max_speed, w.torque_gain, w.viscous_friction,
                             w.coulomb_friction, 1.0, gx0, gy0, cell], dtype=float)
        self._ip = np.concatenate([[v.min_on_ticks, v.min_off_ticks, int(self.config.enforce_valve_timing), int(flat)],
                                   v.open_ticks, v.close_ticks]).astype(np.int64)
        self._lags = np.ascontiguousarray(np.stack([v.rise, v.fall]), dtype=float)
        self._heights = heights
        self._wrench = np.ascontiguousarray(platform.wrench_matrix)
        self._bearings = np.ascontiguousarray(platform.bearing_positions)
        self._delay_ticks = int(round(self.effects.command_latency / dt))
        # Per-pulse factors drawn a block at a time: the same draws as one call per advance.
        self._noise = NormalBlocks(rng, np.full(n, self.effects.thrust_noise)) if rng is not None and self.effects.thrust_noise > 0 \
            else None
        # The float state (layout _F_*) and its named parts: views the kernel writes through.
        self._fs = fs = np.zeros(_F_PER_THRUSTER + 4 * n)
        per = fs[_F_PER_THRUSTER:].reshape(4, n)
        self._pulse_factor, self._fresh, self._level, self._thrust = per[_F_PULSE], per[_F_FRESH], per[_F_LEVEL], \
            per[_F_THRUST]
        self._fresh[:] = 1.0
        self._floor_wrench = fs[_F_FLOOR:_F_FLOOR + 3]
        self._x: np.ndarray | None = None  # set by reset()

    @property
    def state(self) -> np.ndarray:
        """Copy of the true state (7,)."""
        return self._state().copy()

    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Start from state ``x0`` (7,) at tick 0 with all valves closed; returns the state.

        Raises :class:`~flatfloor.core.errors.OutOfMapError` if ``x0`` puts an air bearing
        off the floor map."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"initial state must be 7 finite numbers [x, y, theta, xdot, ydot, thetadot, omega_rw], got {x0}")
        n = self.platform.n_thrusters
        fresh = self._fresh.copy()  # the factors drawn last are kept, as the stream is
        self._fs[:] = 0.0
        self._fresh[:] = fresh
        self._pulse_factor[:] = 1.0
        self._thrust[:] = self._valves.thrust
        self._x = x = self._fs[_F_X:_F_X + NX]
        x[:] = x0
        self._tick = 0
        self._bank = ValveBank.closed(n)
        self._pending: deque = deque()  # (apply_tick, valves, tau) not yet acting
        self._applied_cmd = np.zeros(n, dtype=np.bool_)
        self._applied_tau = 0.0
        self._floor_wrench[:] = self.floor.wrench(x, self.platform)  # raises off the map
        return self.state

    def advance(self, valves: np.ndarray, tau: float, n_steps: int = 1) -> np.ndarray:
        """Command valve states ``valves`` (n bools) and wheel torque ``tau`` (N m) and
        integrate ``n_steps`` base steps; returns the new true state (7,).

        The command takes effect ``effects.command_latency`` after it is given (at once
        by default); until then the previous command holds."""
        x = self._state("advance()")
        cmd = np.asarray(valves, dtype=np.bool_)
        if cmd.shape != self._thrust.shape:
            raise ValueError(f"valves must be {self.platform.n_thrusters} booleans, got shape {cmd.shape}")
        if n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {n_steps}")
        if self._delay_ticks == 0:
            self._integrate(cmd, float(tau), int(n_steps))
        else:
            pending, tick = self._pending, self._tick
            pending.append((tick + self._delay_ticks, cmd.copy(), float(tau)))
            end = tick + int(n_steps)
            while tick < end:
                while pending and pending[0][0] <= tick:
                    _, self._applied_cmd, self._applied_tau = pending.popleft()
                nxt = min(end, pending[0][0]) if pending else end
                self._integrate(self._applied_cmd, self._applied_tau, nxt - tick)
                tick = self._tick
        return x.copy()

    def _state(self, caller: str = "state") -> np.ndarray:
        """The true state array itself (7,); refuses before :meth:`reset`."""
        if self._x is None:
            raise RuntimeError(f"Plant.{caller} before reset(x0): give the plant its initial state first")
        return self._x

    def _integrate(self, cmd: np.ndarray, tau: float, n_steps: int) -> None:
        """Run the kernel for ``n_steps`` with ``cmd`` and ``tau`` applied (split at the
        fault ticks, each stretch with the faulty valves forced and thrusts scaled)."""
        # the relative errors of pulses that start during this call (their factors 1 + noise)
        noise = self._noise.next() if self._noise is not None else _NO_NOISE
        if not self.faults:
            self._integrate_held(cmd, tau, n_steps, noise)
            return
        for steps, forced, factor in self.faults.segments(self._tick, n_steps):
            np.multiply(self._valves.thrust, factor, out=self._thrust)
            self._integrate_held(faulted_command(cmd, forced), tau, steps, noise)
            noise = _NO_NOISE

    def _integrate_held(self, cmd: np.ndarray, tau: float, n_steps: int, noise: np.ndarray) -> None:
        """Run the kernel for ``n_steps`` with ``cmd`` and ``tau`` held (the true thrusts
        are ``self._thrust``), the pulses starting now with thrust errors ``noise``
        (empty: the factors drawn last)."""
        b = self._bank
        tick0 = self._tick
        finite = _advance_kernel(self._fs, b.flags, b.counts, cmd, tau, n_steps, tick0, self._ip, self._fp,
                                 self._lags, self._wrench, self._heights, self._bearings, noise)
        self._tick = tick0 + n_steps
        if not finite:
            self._refuse_non_finite(tick0)

    def _refuse_non_finite(self, tick0: int) -> None:
        """Raise for a state that became non-finite in the kernel call from tick ``tick0``."""
        x, before = self._fs[_F_X:_F_X + NX], self._fs[_F_X_BEFORE:_F_X_BEFORE + NX]
        if not self.floor.is_flat:  # the kernel's floor read-out is NaN off the map
            raise OutOfMapError(
                f"an air bearing left the floor map {self.floor.name} between t = {tick0 * self.config.dt:.3f} s and "
                f"t = {self.time:.3f} s, from (x = {before[0]:.3f} m, y = {before[1]:.3f} m, "
                f"theta = {before[2]:.3f} rad); keep the plan on the map or use a larger map"
            )
        raise FloatingPointError(f"plant state became non-finite at t = {self.time:.3f} s (left the floor map?): {x}")

    @property
    def stats(self) -> PlantStats:
        """Counters since reset (copies)."""
        dt = self.config.dt
        return PlantStats(
            openings=self._bank.openings.copy(),
            impulse=float(self._fs[_S_IMPULSE]),
            valve_violations=self._bank.violations.copy(),
            wheel_saturated_s=float(self._fs[_S_SAT_TICKS] * dt),
            wheel_saturated_high_s=float(self._fs[_S_SAT_HI_TICKS] * dt),
            wheel_saturated_low_s=float(self._fs[_S_SAT_LO_TICKS] * dt),
            wheel_torque_clipped_s=float(self._fs[_S_CLIP_TICKS] * dt),
        )
