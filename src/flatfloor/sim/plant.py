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
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from flatfloor.core.errors import ConfigError, OutOfMapError
from flatfloor.core.interfaces import DEFAULT_PLANT_DT
from flatfloor.core.jit import njit
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX
from flatfloor.model.floor import Floor, floor_wrench_at
from flatfloor.model.kernels import rk4_step
from flatfloor.model.platform import Platform
from flatfloor.sim.actuators import (
    ThrusterSettings,
    ValveBank,
    apply_valve_switches,
    clip_torque,
    limit_wheel_speed,
    plan_valve_switches,
)

__all__ = ["PlantConfig", "PlantStats", "PlantBackend", "PlantReadouts", "Plant"]




@dataclass(frozen=True)
class PlantConfig:
    """Settings of the plant.

    Attributes
    ----------
    dt : float
        Base integration step (s). 1 ms resolves the 100 ms minimum valve pulse to 1 %.
    enforce_valve_timing : bool
        Hold valves for their minimum on/off times (as the hardware driver does).
    thrust_scale : tuple of float or None
        Per-thruster factor on the nominal thrust (model error studies); None = all 1.
    thrust_noise : float
        Relative sigma of each pulse's thrust: every valve opening draws its own factor
        ``1 + thrust_noise * N(0, 1)`` from the run's generator (valve repeatability).
    mass_scale, inertia_scale : float
        The true platform's mass and stack inertia relative to the model's (the
        controller and observer keep the nominal values): model error studies.
    floor_scale : float
        Factor on the floor's push (a rougher or smoother floor than the map says).
    latency : float
        Delay (s) between a command reaching the plant and the valves and motor acting
        on it (bus and driver latency); rounded to whole base steps.
    """

    dt: float = DEFAULT_PLANT_DT
    enforce_valve_timing: bool = True
    thrust_scale: tuple[float, ...] | None = None
    thrust_noise: float = 0.0
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    floor_scale: float = 1.0
    latency: float = 0.0

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ConfigError(f"plant.dt must be a positive step in s (e.g. 0.001), got {self.dt}")
        if not (0.0 <= self.thrust_noise < 1.0):
            raise ConfigError(f"plant.thrust_noise must be a relative sigma in [0, 1), got {self.thrust_noise}")
        for name in ("mass_scale", "inertia_scale"):
            if not (getattr(self, name) > 0 and math.isfinite(getattr(self, name))):
                raise ConfigError(f"plant.{name} must be a positive factor (1 = the model's value), got {getattr(self, name)}")
        if not (self.latency >= 0 and math.isfinite(self.latency)):
            raise ConfigError(f"plant.latency must be zero or a positive delay in s, got {self.latency}")
        if not (self.floor_scale >= 0 and math.isfinite(self.floor_scale)):
            raise ConfigError(f"plant.floor_scale must be zero or a positive factor, got {self.floor_scale}")

    @property
    def nominal(self) -> bool:
        """True when the plant is the model itself (no model error, no thrust noise)."""
        return (
            self.thrust_scale is None
            and self.thrust_noise == 0.0
            and self.mass_scale == 1.0
            and self.inertia_scale == 1.0
            and self.floor_scale == 1.0
            and self.latency == 0.0
        )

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
    """

    openings: np.ndarray
    impulse: float = 0.0
    valve_violations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    wheel_saturated_s: float = 0.0
    wheel_torque_clipped_s: float = 0.0


# Layout of the kernel's scratch counters (float64 array).
_S_IMPULSE, _S_SAT_TICKS, _S_CLIP_TICKS = 0, 1, 2


@njit
def _advance_kernel(
    x, valve_on, last_switch, last_cmd, openings, violations, switch_at, opened, counters, pulse_factor,
    fresh_factor, cmd, tau_cmd, n_steps, tick0, dt, min_on_ticks, min_off_ticks, enforce,
    thrust, wrench, mass, body_inertia, wheel_inertia, max_torque, max_speed, floor_scale,
    flat, heights, gx0, gy0, cell, bearings,
):  # pragma: no cover - compiled
    """Integrate ``n_steps`` RK4 steps in place; returns the floor wrench at the end.

    Valves and wheel motor follow :mod:`flatfloor.sim.actuators` (the rules both plants share)."""
    n = thrust.shape[0]
    u = np.zeros(n + 1)
    tau, clipped = clip_torque(tau_cmd, max_torque)  # the command is held over the call
    plan_valve_switches(cmd, valve_on, last_cmd, last_switch, violations, tick0, min_on_ticks, min_off_ticks,
                        enforce, switch_at)
    for s in range(n_steps):
        tick = tick0 + s
        if apply_valve_switches(tick, cmd, switch_at, valve_on, last_switch, openings, opened):
            for i in range(n):
                if opened[i]:
                    pulse_factor[i] = fresh_factor[i]
        for i in range(n):
            u[1 + i] = thrust[i] * pulse_factor[i] if valve_on[i] else 0.0
            counters[_S_IMPULSE] += u[1 + i] * dt
        t_eff, saturated = limit_wheel_speed(tau, x[6], max_speed)
        if saturated:
            counters[_S_SAT_TICKS] += 1.0
        if clipped:
            counters[_S_CLIP_TICKS] += 1.0
        u[0] = t_eff
        x[:] = rk4_step(x, u, 0.0, 0.0, 0.0, dt, wrench, mass, body_inertia, wheel_inertia,
                        floor_scale, flat, heights, gx0, gy0, cell, bearings)
    fx, fy, mz = floor_wrench_at(flat, heights, gx0, gy0, cell, bearings, mass, x[0], x[1], x[2])
    return floor_scale * fx, floor_scale * fy, floor_scale * mz


def _scaled(platform: Platform, mass_scale: float, inertia_scale: float) -> Platform:
    """The platform with its mass and stack inertia scaled (the rotor unchanged)."""
    if mass_scale == 1.0 and inertia_scale == 1.0:
        return platform
    inertia = platform.inertia * inertia_scale
    if inertia <= platform.wheel.inertia:
        raise ConfigError(f"plant.inertia_scale = {inertia_scale} leaves the stack lighter than its rotor; use a factor near 1")
    return replace(platform, mass=platform.mass * mass_scale, inertia=inertia)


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
        The model. With ``config.mass_scale`` / ``inertia_scale`` the true platform
        differs from it (:attr:`true_platform`).
    floor : Floor
    config : PlantConfig
    rng : numpy.random.Generator, optional
        The run's generator; needed when ``config.thrust_noise`` > 0.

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
    ) -> None:
        self.config = config or PlantConfig()
        if self.config.thrust_noise > 0 and rng is None:
            raise ConfigError("plant.thrust_noise > 0 needs the run's random generator: pass rng=")
        self.platform = platform
        self.true_platform = _scaled(platform, self.config.mass_scale, self.config.inertia_scale)
        self.floor = floor
        self.rng = rng
        n = platform.n_thrusters
        dt = self.config.dt
        valves = ThrusterSettings.of(platform, self.config.thrust_scale, dt)
        self._thrust, self._min_on_ticks, self._min_off_ticks = valves.thrust, valves.min_on_ticks, valves.min_off_ticks
        self._floor_data = floor.kernel_data()
        self._wrench = np.ascontiguousarray(platform.wrench_matrix)
        self._fresh = np.ones(n)
        self._delay_ticks = int(round(self.config.latency / dt))
        self._bearings = np.ascontiguousarray(platform.bearing_positions)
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
        self._x = x = x0.copy()
        self._tick = 0
        self._bank = ValveBank.closed(n)
        self._counters = np.zeros(3)
        self._pulse_factor = np.ones(n)
        self._pending: deque = deque()  # (apply_tick, valves, tau) not yet acting
        self._applied_cmd = np.zeros(n, dtype=np.bool_)
        self._applied_tau = 0.0
        self._floor_wrench = self.config.floor_scale * self.floor.wrench(x, self.true_platform)  # raises off the map
        return self.state

    def advance(self, valves: np.ndarray, tau: float, n_steps: int = 1) -> np.ndarray:
        """Command valve states ``valves`` (n bools) and wheel torque ``tau`` (N m) and
        integrate ``n_steps`` base steps; returns the new true state (7,).

        The command takes effect ``config.latency`` after it is given (at once by
        default); until then the previous command holds."""
        self._state("advance()")
        cmd = np.asarray(valves, dtype=np.bool_)
        if cmd.shape != (self.platform.n_thrusters,):
            raise ValueError(f"valves must be {self.platform.n_thrusters} booleans, got shape {cmd.shape}")
        if n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {n_steps}")
        if self._delay_ticks == 0:
            self._integrate(cmd, float(tau), int(n_steps))
        else:
            self._pending.append((self._tick + self._delay_ticks, cmd.copy(), float(tau)))
            end = self._tick + int(n_steps)
            while self._tick < end:
                while self._pending and self._pending[0][0] <= self._tick:
                    _, self._applied_cmd, self._applied_tau = self._pending.popleft()
                nxt = min(end, self._pending[0][0]) if self._pending else end
                self._integrate(self._applied_cmd, self._applied_tau, nxt - self._tick)
        return self._state().copy()

    def _state(self, caller: str = "state") -> np.ndarray:
        """The true state array itself (7,); refuses before :meth:`reset`."""
        if self._x is None:
            raise RuntimeError(f"Plant.{caller} before reset(x0): give the plant its initial state first")
        return self._x

    def _integrate(self, cmd: np.ndarray, tau: float, n_steps: int) -> None:
        """Run the kernel for ``n_steps`` with ``cmd`` and ``tau`` applied."""
        p = self.true_platform
        x = self._state()  # the kernel integrates it in place
        x_before, tick_before = x.copy(), self._tick
        if self.config.thrust_noise > 0:  # factors for pulses that start during this call
            assert self.rng is not None  # __init__ refuses thrust_noise > 0 without rng
            self._fresh = 1.0 + self.config.thrust_noise * self.rng.standard_normal(p.n_thrusters)
        b = self._bank
        fw = _advance_kernel(
            x, b.valve_on, b.last_switch, b.last_cmd, b.openings, b.violations, b.switch_at, b.opened,
            self._counters, self._pulse_factor, self._fresh,
            cmd, tau, n_steps, self._tick, self.config.dt, self._min_on_ticks, self._min_off_ticks,
            self.config.enforce_valve_timing,
            self._thrust, self._wrench, p.mass, p.body_inertia, p.wheel.inertia, p.wheel.max_torque,
            p.wheel.max_speed, self.config.floor_scale, *self._floor_data, self._bearings,
        )
        self._tick += n_steps
        self._floor_wrench = np.array(fw)
        if math.isfinite(x.sum()) or np.all(np.isfinite(x)):  # one reduction on the hot path
            return
        if not self.floor.is_flat:  # the kernel's floor read-out is NaN off the map
            raise OutOfMapError(
                f"an air bearing left the floor map {self.floor.name} between t = {tick_before * self.config.dt:.3f} s and "
                f"t = {self.time:.3f} s, from (x = {x_before[0]:.3f} m, y = {x_before[1]:.3f} m, "
                f"theta = {x_before[2]:.3f} rad); keep the plan on the map or use a larger map"
            )
        raise FloatingPointError(f"plant state became non-finite at t = {self.time:.3f} s (left the floor map?): {x}")

    @property
    def stats(self) -> PlantStats:
        """Counters since reset (copies)."""
        dt = self.config.dt
        return PlantStats(
            openings=self._bank.openings.copy(),
            impulse=float(self._counters[_S_IMPULSE]),
            valve_violations=self._bank.violations.copy(),
            wheel_saturated_s=float(self._counters[_S_SAT_TICKS] * dt),
            wheel_torque_clipped_s=float(self._counters[_S_CLIP_TICKS] * dt),
        )
