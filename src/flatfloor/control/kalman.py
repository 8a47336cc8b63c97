"""Kalman filter on the platform model (extended: the model rotates body forces by the
estimated heading), fed with the binary thrusts and the wheel torque actually
commanded, and the noisy mocap and encoder samples.

State of the filter: the platform state (7) and, with ``estimate_disturbance``, the
external world wrench ``d = [F_x, F_y, M_z]`` as a random walk (the floor's push,
which changes slowly as the platform moves over the map). The prediction is one RK4
step of the model's own dynamics (:attr:`flatfloor.Platform.casadi_dynamics`) with
its exact Jacobian, both from one CasADi function. The angle innovation is wrapped,
so the estimate crosses +-pi without a jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..sensors import Measurement
from ..signals import NX, X
from .options import make_config
from .protocols import BuildContext, Estimate, ValveCommand

__all__ = ["KalmanConfig", "KalmanObserver"]


@dataclass(frozen=True)
class KalmanConfig:
    """Settings of :class:`KalmanObserver`.

    Attributes
    ----------
    estimate_disturbance : bool
        Add the external wrench (3 states, random walk) to the filter.
    use_velocity : bool
        Fuse the mocap's velocities; otherwise only pose and wheel speed.
    accel_noise : float
        Process noise on the linear acceleration, m/s^2/sqrt(Hz) (unmodelled forces).
    angular_accel_noise : float
        Process noise on the angular acceleration, rad/s^2/sqrt(Hz).
    wheel_accel_noise : float
        Process noise on the wheel's acceleration, rad/s^2/sqrt(Hz).
    force_walk : float
        Random-walk rate of the disturbance force, N/sqrt(s).
    torque_walk : float
        Random-walk rate of the disturbance torque, N m/sqrt(s).
    initial_force_sigma, initial_torque_sigma : float
        Prior sigma of the disturbance (N, N m).
    """

    estimate_disturbance: bool = False
    use_velocity: bool = True
    accel_noise: float = 0.01
    angular_accel_noise: float = 0.005
    wheel_accel_noise: float = 0.5
    force_walk: float = 0.1
    torque_walk: float = 0.02
    initial_force_sigma: float = 1.0
    initial_torque_sigma: float = 0.2


class KalmanObserver:
    """Extended Kalman filter; build with ``KalmanObserver(context, **options)``."""

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(KalmanConfig, options, "observer")
        for name in ("accel_noise", "angular_accel_noise", "wheel_accel_noise", "force_walk", "torque_walk"):
            if not getattr(cfg, name) >= 0:
                raise ConfigError(f"observer.{name} must be zero or positive, got {getattr(cfg, name)}")
        self.platform = context.platform
        self._nz = NX + (3 if cfg.estimate_disturbance else 0)
        self._step = self._build_step()
        self._thrust = self.platform.thrust
        measured = list(range(NX)) if cfg.use_velocity else [X.x, X.y, X.theta, X.omega_rw]
        self._measured = np.array(measured)
        self._h = np.zeros((len(measured), self._nz))
        self._h[np.arange(len(measured)), self._measured] = 1.0
        self._r = np.diag(context.sensors.sigmas[self._measured] ** 2)
        self._angle_row = measured.index(X.theta)
        q = np.zeros(self._nz)
        q[X.xdot] = q[X.ydot] = cfg.accel_noise**2
        q[X.thetadot] = cfg.angular_accel_noise**2
        q[X.omega_rw] = cfg.wheel_accel_noise**2
        if cfg.estimate_disturbance:
            q[NX:NX + 2] = cfg.force_walk**2
            q[NX + 2] = cfg.torque_walk**2
        self._q_rate = np.diag(q)
        self._z = np.zeros(self._nz)
        self._p = np.eye(self._nz)
        self._t = 0.0

    def _build_step(self):
        """CasADi function ``(z, u, dt) -> (z_next, dz_next/dz)``: one RK4 step."""
        import casadi as ca

        f = self.platform.casadi_dynamics
        z = ca.SX.sym("z", self._nz)
        u = ca.SX.sym("u", self.platform.nu)
        dt = ca.SX.sym("dt")
        x = z[:NX]
        w = z[NX:] if self._nz > NX else ca.SX.zeros(3)
        k1 = f(x, u, w)
        k2 = f(x + 0.5 * dt * k1, u, w)
        k3 = f(x + 0.5 * dt * k2, u, w)
        k4 = f(x + dt * k3, u, w)
        x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z_next = ca.vertcat(x_next, z[NX:]) if self._nz > NX else x_next
        return ca.Function("kalman_step", [z, u, dt], [z_next, ca.jacobian(z_next, z)])

    def _estimate(self) -> Estimate:
        d = self._z[NX:].copy() if self._nz > NX else np.zeros(3)
        return Estimate(self._t, self._z[:NX].copy(), self._p[:NX, :NX].copy(), d)

    def reset(self, measurement: Measurement) -> Estimate:
        """Start at the first measurement (unmeasured velocities at zero)."""
        cfg = self.config
        self._z = np.zeros(self._nz)
        self._z[self._measured] = measurement.y[self._measured]
        p0 = np.zeros(self._nz)
        p0[:NX] = 1.0  # unmeasured states: broad prior
        p0[self._measured] = np.diag(self._r)
        if self._nz > NX:
            p0[NX:NX + 2] = cfg.initial_force_sigma**2
            p0[NX + 2] = cfg.initial_torque_sigma**2
        self._p = np.diag(p0)
        self._t = measurement.t
        return self._estimate()

    def predict(self, dt: float, command: ValveCommand) -> Estimate:
        u = np.empty(self.platform.nu)
        u[0] = command.tau
        u[1:] = self._thrust * command.valves
        z_next, phi = self._step(self._z, u, dt)
        self._z = np.asarray(z_next).ravel()
        phi = np.asarray(phi)
        self._p = phi @ self._p @ phi.T + self._q_rate * dt
        self._t += dt
        return self._estimate()

    def update(self, measurement: Measurement) -> Estimate:
        innovation = measurement.y[self._measured] - self._z[self._measured]
        a = self._angle_row
        innovation[a] = (innovation[a] + math.pi) % (2.0 * math.pi) - math.pi
        ph = self._p[:, self._measured]  # P H'
        s = ph[self._measured] + self._r  # H P H' + R
        gain = np.linalg.solve(s, ph.T).T
        self._z = self._z + gain @ innovation
        i_kh = np.eye(self._nz) - gain @ self._h
        self._p = i_kh @ self._p @ i_kh.T + gain @ self._r @ gain.T  # Joseph form
        self._t = measurement.t
        return self._estimate()
