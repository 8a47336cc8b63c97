"""A second plant, built on MuJoCo: an independent cross-check of :class:`flatfloor.sim.plant.Plant`.

The MuJoCo model is generated from the :class:`~flatfloor.model.platform.Platform` data
(:func:`platform_mjcf`):

- the platform body (everything but the rotor) sits on three joints in the world,
  ``slide x``, ``slide y``, ``hinge z`` (``qpos[0:3] = x, y, theta``);
- the rotor is a child body on a ``hinge z`` (``qpos[3]`` its angle relative to the body,
  ``qvel[3] = omega_rw``, what the encoder reads), driven by a motor actuator
  (``ctrl = tau``); MuJoCo applies the reaction on the body itself;
- each thruster is a site at its mount with an actuator whose gear points along the
  thrust direction (site frame = body frame), so MuJoCo turns the force with the body
  at every RK4 stage, as :func:`~flatfloor.model.platform.rigid_body_rhs` does;
- the floor's push is not MuJoCo contact (sub-millimetre relief on a 2 cm grid is far
  below what contact can resolve): it is the floor's wrench, from the map gradient at
  the air bearings (:func:`flatfloor.model.floor.floor_push_at`), applied as
  ``xfrc_applied`` on the body;
- no gravity, no contacts, ``integrator = RK4``, ``timestep = dt``.

Mass and inertia: the rotor sits on the z axis through the centre of mass, so it adds
mass but no inertia about z except its own, ``I_w``. The body gets ``m - m_r`` and
``I - I_w`` about z, so the stack has ``m`` and ``I`` (rotor included) exactly as in
:class:`Platform`. With ``q = (theta, phi)`` (phi the rotor angle relative to the body)
the rotational mass matrix is ``[[I, I_w], [I_w, I_w]]`` and the generalised forces are
``(M_thr + M_ext, tau)``: subtracting the rows gives ``I_b thetaddot = M_thr + M_ext -
tau`` and ``I_w (thetaddot + phiddot) = tau``, the rigid-body model of ``platform.py``.

Where it differs from :class:`Plant`
------------------------------------
``xfrc_applied`` is held over a MuJoCo step, whereas :class:`Plant` re-evaluates the
floor at each RK4 stage. Holding the start-of-step value would lag the push by
``dt / 2`` and cost ~1e-4 m over a minute on the default map; this plant evaluates the
push once per step at the pose predicted for mid-step (``q + qdot dt / 2``), which
leaves an error of order ``dt^2`` per step. Measured against :class:`Plant`: rounding
(1e-15 m) on a flat floor; 2.3e-8 m after 60 s of open-loop pulses on the default map
(``tests/test_mujoco_plant.py``); 2e-9 m and the same valve sequence over the 40 s
closed-loop line run. Valve timing, torque clipping, the speed cut and all counters
are :mod:`flatfloor.sim.actuators`, the same compiled functions :class:`Plant` runs. Speed: about 60 000 steps/s (``Plant``: ~10x that).
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.signals import NX
from flatfloor.model.floor import Floor, floor_push_at
from flatfloor.model.platform import Platform
from flatfloor.sim.actuators import (
    ThrusterSettings,
    ValveBank,
    apply_valve_switches,
    clip_torque,
    faulted_command,
    limit_wheel_speed,
    plan_valve_switches,
)
from flatfloor.sim.faults import FaultSchedule
from flatfloor.sim.plant import PlantConfig, PlantReadouts, PlantStats

__all__ = ["MujocoPlant", "platform_mjcf", "ROTOR_MASS_FRACTION"]

ROTOR_MASS_FRACTION = 4.01 / 221.67
"""Rotor mass as a fraction of the stack mass (paper Table 1). The platform data has no
rotor mass; it only splits the mass between two bodies on the same axis and has no
effect on the dynamics."""


def _f(v: float) -> str:
    return repr(float(v))


def platform_mjcf(platform: Platform, dt: float, *, visual: str = "", rotor_visual: str = "",
                  worldbody_extra: str = "", assets: str = "", z0: float = 0.0) -> str:
    """MJCF text of the platform on its planar joints.

    Parameters
    ----------
    platform : Platform
    dt : float
        Timestep (s).
    visual, rotor_visual : str
        Extra MJCF (geoms, sites) placed inside the platform body and the rotor body;
        the plant uses none. Geoms should have ``contype="0" conaffinity="0"``.
    worldbody_extra, assets : str
        Extra MJCF for the world body (floor, markers) and the ``<asset>`` section.
    z0 : float
        Height of the body frame above the world origin (m), for drawing.

    Returns
    -------
    str
        MJCF with bodies ``platform`` and ``rotor``, joints ``x``, ``y``, ``theta``,
        ``rotor``, sites ``thruster<i>`` and actuators ``wheel`` (ctrl = N m) and
        ``thruster<i>`` (ctrl = N).
    """
    m, inertia, i_w = platform.mass, platform.inertia, platform.wheel.inertia
    m_r = ROTOR_MASS_FRACTION * m
    m_b = m - m_r
    i_b = inertia - i_w
    # Only izz matters in the plane; ixx, iyy are a plausible cylinder, kept large
    # enough for MuJoCo's triangle inequality (ixx + iyy >= izz).
    height = sum(mod.height for mod in platform.modules) or 1.0
    radius = max((mod.radius for mod in platform.modules), default=0.35)
    i_xy = max(m_b * (3 * radius**2 + height**2) / 12.0, 0.6 * i_b)
    i_rxy = 0.6 * i_w
    sites = []
    acts = []
    for i, t in enumerate(platform.thrusters):
        px, py = t.position
        dx, dy = t.direction
        sites.append(f'<site name="thruster{i}" pos="{_f(px)} {_f(py)} 0" size="0.01" group="5"/>')
        acts.append(
            f'<general name="thruster{i}" site="thruster{i}" gear="{_f(dx)} {_f(dy)} 0 0 0 0" '
            f'ctrllimited="false"/>'
        )
    return f"""<mujoco model="flatfloor platform">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(dt)}" integrator="RK4" gravity="0 0 0">
    <flag contact="disable" gravity="disable" energy="disable"/>
  </option>
  <asset>{assets}</asset>
  <worldbody>
    {worldbody_extra}
    <body name="platform" pos="0 0 {_f(z0)}">
      <joint name="x" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="y" type="slide" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <joint name="theta" type="hinge" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <inertial pos="0 0 0" mass="{_f(m_b)}" diaginertia="{_f(i_xy)} {_f(i_xy)} {_f(i_b)}"/>
      {''.join(sites)}
      {visual}
      <body name="rotor" pos="0 0 0">
        <joint name="rotor" type="hinge" axis="0 0 1" limited="false" damping="0" armature="0"/>
        <inertial pos="0 0 0" mass="{_f(m_r)}" diaginertia="{_f(i_rxy)} {_f(i_rxy)} {_f(i_w)}"/>
        {rotor_visual}
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="wheel" joint="rotor" gear="1" ctrllimited="false"/>
    {''.join(acts)}
  </actuator>
</mujoco>
"""


class MujocoPlant(PlantReadouts):
    """True-state simulation of a platform on a floor, integrated by MuJoCo.

    Same interface and semantics as :class:`flatfloor.sim.plant.Plant` (valve dwell times,
    wheel torque clip and speed cut, counters); see the module docstring for the model
    and for how the floor's push is applied.

    Parameters
    ----------
    platform : Platform
    floor : Floor
    config : PlantConfig
    faults : FaultSchedule, optional
        Thruster faults of the true platform (:mod:`flatfloor.sim.faults`).
    """

    def __init__(self, platform: Platform, floor: Floor, config: PlantConfig | None = None,
                 faults: FaultSchedule | None = None) -> None:
        import mujoco

        self._mj = mujoco
        self.platform = platform
        self.floor = floor
        self.config = config or PlantConfig()
        self.faults = faults or FaultSchedule.none(platform, self.config.dt)
        if not platform.has_wheel:
            raise ConfigError(f"plant.backend 'mujoco': platform {platform.name!r} has no reaction wheel, which the "
                              "MuJoCo model needs (a rotor body); use the native plant")
        w = platform.wheel
        if platform.center_of_mass != (0.0, 0.0) or (w.viscous_friction, w.coulomb_friction, w.torque_gain) != (0, 0, 1):
            raise ConfigError(f"plant.backend 'mujoco' does not model platform {platform.name!r}'s centre-of-mass offset "
                              "or wheel friction and torque gain; use the native plant")
        n = platform.n_thrusters
        dt = self.config.dt
        valves = ThrusterSettings.of(platform, dt)
        if not valves.ideal:
            raise ConfigError(f"plant.backend 'mujoco' does not model platform {platform.name!r}'s valve delays or "
                              "thrust rise and fall; use the native plant")
        self._thrust, self._min_on_ticks, self._min_off_ticks = valves.thrust, valves.min_on_ticks, valves.min_off_ticks
        self._floor_data = floor.kernel_data()
        self._bearings = np.ascontiguousarray(platform.bearing_positions, dtype=np.float64)
        self.model = mujoco.MjModel.from_xml_string(platform_mjcf(platform, dt))
        self.data = mujoco.MjData(self.model)
        self._body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "platform")
        self._wheel_act = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel")
        self._thr_act = np.array(
            [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"thruster{i}") for i in range(n)]
        )
        self.reset(np.zeros(NX))

    # ------------------------------------------------------------------ read-outs
    @property
    def state(self) -> np.ndarray:
        """Copy of the true state (7,) ``[x, y, theta, xdot, ydot, thetadot, omega_rw]``."""
        d = self.data
        return np.array([d.qpos[0], d.qpos[1], d.qpos[2], d.qvel[0], d.qvel[1], d.qvel[2], d.qvel[3]])

    @property
    def rotor_angle(self) -> float:
        """Rotor angle relative to the body (rad), the integral of ``omega_rw``."""
        return float(self.data.qpos[3])

    @property
    def stats(self) -> PlantStats:
        """Counters since reset (copies)."""
        dt = self.config.dt
        return PlantStats(
            openings=self._bank.openings.copy(),
            impulse=float(self._impulse),
            valve_violations=self._bank.violations.copy(),
            wheel_saturated_s=float(self._sat_ticks * dt),
            wheel_torque_clipped_s=float(self._clip_ticks * dt),
            wheel_saturated_high_s=float(self._sat_high_ticks * dt),
            wheel_saturated_low_s=float((self._sat_ticks - self._sat_high_ticks) * dt),
        )

    # ------------------------------------------------------------------ stepping
    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Start again from state ``x0`` (7,) at tick 0 with all valves closed."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"initial state must be 7 finite numbers [x, y, theta, xdot, ydot, thetadot, omega_rw], got {x0}")
        n = self.platform.n_thrusters
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[:3] = x0[:3]
        self.data.qpos[3] = 0.0
        self.data.qvel[:] = (x0[3], x0[4], x0[5], x0[6])
        self._tick = 0
        self._bank = ValveBank.closed(n)
        self._impulse = 0.0
        self._sat_ticks = 0
        self._sat_high_ticks = 0
        self._clip_ticks = 0
        self._floor_wrench = self.floor.wrench(x0, self.platform) if not self.floor.is_flat else np.zeros(3)
        self._mj.mj_forward(self.model, self.data)
        return self.state

    def _push(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        return floor_push_at(*self._floor_data, self._bearings, self.platform.mass, *self.platform.center_of_mass, x, y, theta)

    def advance(self, valves: np.ndarray, tau: float, n_steps: int = 1) -> np.ndarray:
        """Hold valve commands ``valves`` (n bools) and wheel torque ``tau`` (N m) for
        ``n_steps`` base steps; returns the new true state (7,)."""
        cmd = np.asarray(valves, dtype=np.bool_)
        n = self.platform.n_thrusters
        if cmd.shape != (n,):
            raise ValueError(f"valves must be {n} booleans, got shape {cmd.shape}")
        if n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {n_steps}")
        if not self.faults:
            return self._advance_held(cmd, float(tau), int(n_steps), self._thrust)
        x = self.state
        for steps, forced, factor in self.faults.segments(self._tick, int(n_steps)):
            x = self._advance_held(faulted_command(cmd, forced), float(tau), steps, self._thrust * factor)
        return x

    def _advance_held(self, cmd: np.ndarray, tau: float, n_steps: int, thrust: np.ndarray) -> np.ndarray:
        """Hold ``cmd`` and ``tau`` for ``n_steps`` base steps with true thrusts ``thrust`` (n,)."""
        mj, m, d = self._mj, self.model, self.data
        wheel = self.platform.wheel
        dt = self.config.dt
        enforce = self.config.enforce_valve_timing
        tau, clipped = clip_torque(float(tau), wheel.max_torque)
        bank = self._bank
        plan_valve_switches(cmd, bank.valve_on, bank.last_cmd, bank.last_switch, bank.violations, self._tick,
                            self._min_on_ticks, self._min_off_ticks, enforce, bank.switch_at)
        end = self._tick + int(n_steps)
        pending = bool(np.any((bank.switch_at >= self._tick) & (bank.switch_at < end)))
        flat = self.floor.is_flat
        half = 0.5 * dt
        qpos, qvel, ctrl, xfrc = d.qpos, d.qvel, d.ctrl, d.xfrc_applied[self._body]
        if self.faults:  # a fault may have changed the thrust of an open valve
            ctrl[self._thr_act] = np.where(bank.valve_on, thrust, 0.0)
        for s in range(n_steps):
            tick = self._tick + s
            if pending and apply_valve_switches(tick, cmd, bank.switch_at, bank.valve_on, bank.last_switch,
                                                bank.openings, bank.opened):
                ctrl[self._thr_act] = np.where(bank.valve_on, thrust, 0.0)
            self._impulse += float(thrust[bank.valve_on].sum()) * dt
            t_eff, saturated = limit_wheel_speed(tau, qvel[3], wheel.max_speed)
            if saturated:
                self._sat_ticks += 1
                self._sat_high_ticks += qvel[3] > 0.0
            if clipped:
                self._clip_ticks += 1
            ctrl[self._wheel_act] = t_eff
            if not flat:
                fx, fy, mz = self._push(qpos[0] + half * qvel[0], qpos[1] + half * qvel[1], qpos[2] + half * qvel[2])
                if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(mz)):
                    # MuJoCo would reset the data on a non-finite force: stop here instead.
                    self._tick = tick
                    raise FloatingPointError(
                        f"floor push became non-finite at t = {self.time:.3f} s (an air bearing left the floor "
                        f"map at x = {qpos[0]:.4g} m, y = {qpos[1]:.4g} m); keep the platform on the map"
                    )
                xfrc[0], xfrc[1], xfrc[5] = fx, fy, mz
            mj.mj_step(m, d)
        self._tick += int(n_steps)
        x = self.state
        self._floor_wrench = np.array(self._push(x[0], x[1], x[2]))
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(self._floor_wrench)):
            raise FloatingPointError(
                f"plant state became non-finite at t = {self.time:.3f} s (left the floor map?): {x}"
            )
        return x
