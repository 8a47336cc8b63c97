"""Kalman filter on the platform model (extended: the model rotates body forces by the
estimated heading), fed with the binary thrusts and the wheel torque actually
commanded, and the noisy mocap and encoder samples.

State of the filter: the platform state (7) and, with ``estimate_disturbance``, the
external world wrench ``d = [F_x, F_y, M_z]`` as a random walk (the floor's push,
which changes slowly as the platform moves over the map). The prediction is one RK4
step of the model's own dynamics (:func:`flatfloor.model.platform.rigid_body_rhs`,
compiled), and its state-transition matrix is the central-difference Jacobian of that
same step. The filter runs at the mocap rate inside the closed loop, so predict and
update are compiled (numba) rather than CasADi calls, whose Python overhead alone
would halve the loop's speed. The angle innovation is wrapped, so the estimate
crosses +-pi without a jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate, Measurement, ValveCommand
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX, X
from flatfloor.model.kernels import NO_FLOOR, rk4_step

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


@numba.njit(cache=True)
def _predict(z, p, u, dt, q_rate, wrench, mass, body_inertia, wheel_inertia):  # pragma: no cover - compiled
    """In place: ``z <- step(z)``, ``P <- Phi P Phi' + Q dt`` with ``Phi = d step / dz``."""
    nz = z.shape[0]
    has_d = nz > 7

    def step(zz):
        if has_d:
            return rk4_step(zz[:7], u, zz[7], zz[8], zz[9], dt, wrench, mass, body_inertia, wheel_inertia, *NO_FLOOR)
        return rk4_step(zz[:7], u, 0.0, 0.0, 0.0, dt, wrench, mass, body_inertia, wheel_inertia, *NO_FLOOR)

    x_next = step(z)
    phi = np.eye(nz)
    zz = z.copy()
    for j in range(nz):
        eps = 1e-6 * max(1.0, abs(z[j]))
        zz[j] = z[j] + eps
        plus = step(zz)
        zz[j] = z[j] - eps
        minus = step(zz)
        zz[j] = z[j]
        for i in range(7):
            phi[i, j] = (plus[i] - minus[i]) / (2.0 * eps)
    for i in range(7):
        z[i] = x_next[i]
    p[:, :] = phi @ p @ phi.T + q_rate * dt


@numba.njit(cache=True)
def _update(z, p, y, measured, r, angle_row):  # pragma: no cover - compiled
    """In place: Kalman update with ``H`` selecting ``measured`` states (Joseph form)."""
    nz = z.shape[0]
    m = measured.shape[0]
    innovation = np.empty(m)
    for a in range(m):
        innovation[a] = y[measured[a]] - z[measured[a]]
    innovation[angle_row] = (innovation[angle_row] + math.pi) % (2.0 * math.pi) - math.pi
    ph = np.empty((nz, m))
    for a in range(m):
        ph[:, a] = p[:, measured[a]]
    s = np.empty((m, m))
    for a in range(m):
        s[a, :] = ph[measured[a], :]
    s += r
    gain = np.linalg.solve(s, ph.T).T
    z += gain @ innovation
    i_kh = np.eye(nz)
    for a in range(m):
        i_kh[:, measured[a]] -= gain[:, a]
    p[:, :] = i_kh @ p @ i_kh.T + gain @ r @ gain.T


class KalmanObserver:
    """Extended Kalman filter; build with ``KalmanObserver(context, **options)``."""

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(KalmanConfig, options, "observer")
        for name in ("accel_noise", "angular_accel_noise", "wheel_accel_noise", "force_walk", "torque_walk"):
            if not getattr(cfg, name) >= 0:
                raise ConfigError(f"observer.{name} must be zero or positive, got {getattr(cfg, name)}")
        self.platform = context.platform
        self._nz = NX + (3 if cfg.estimate_disturbance else 0)
        self._model = (
            np.ascontiguousarray(self.platform.wrench_matrix),
            self.platform.mass,
            self.platform.body_inertia,
            self.platform.wheel.inertia,
        )
        self._thrust = self.platform.thrust
        measured = list(range(NX)) if cfg.use_velocity else [X.x, X.y, X.theta, X.omega_rw]
        self._measured = np.array(measured, dtype=np.int64)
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
        _predict(self._z, self._p, u, dt, self._q_rate, *self._model)
        self._t += dt
        return self._estimate()

    def update(self, measurement: Measurement) -> Estimate:
        _update(self._z, self._p, measurement.y, self._measured, self._r, self._angle_row)
        self._t = measurement.t
        return self._estimate()
