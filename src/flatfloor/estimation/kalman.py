"""Kalman filter on the platform model (extended: the model rotates body forces by the
estimated heading), fed with the binary thrusts and the wheel torque actually
commanded, and the noisy mocap and encoder samples.

State of the filter: the platform state (7) and, with ``estimate_disturbance``, the
external world wrench ``d = [F_x, F_y, M_z]`` as a random walk (the floor's push,
which changes slowly as the platform moves over the map). The prediction is one RK4
step of the model's own dynamics (:func:`flatfloor.model.platform.rigid_body_rhs`,
compiled), and its state-transition matrix is the exact (analytic) Jacobian of that
same step (:mod:`flatfloor.estimation.linearization`; it was the central difference, 21
steps per prediction). The filter runs at the mocap rate inside the closed loop, so predict and
update are compiled (numba) rather than CasADi calls, whose Python overhead alone
would halve the loop's speed. The angle innovation is wrapped, so the estimate
crosses +-pi without a jump.

Each update fuses the channels that are fresh in the measurement
(:meth:`flatfloor.core.messages.Measurement.fresh`), so mocap and encoder may run
slower than the loop's measure rate. With ``use_imu`` the filter adds the IMU's biases
``[b_g, b_ax, b_ay]`` as states (random walks) and fuses its two channels:

- gyro, the mean rate over the IMU period ``T``: ``h = thetadot + b_g + delta``, where
  ``delta`` = (the filter's predicted heading increment over the period) / T minus its
  predicted ``thetadot`` now. ``delta`` depends on the inputs and the disturbance torque
  only (the rotational dynamics are linear in ``thetadot``), so ``dh/dthetadot = 1``,
  ``dh/db_g = 1`` and ``dh/dM_z = -T / (2 I_b)``.
- accelerometer, the mean body-frame specific force: ``h = F_b / m + b_a``, with
  ``F_b`` the thrusters' mean body force over the period from the commands. The floor's
  push is gravity along the slope, which an accelerometer does not sense, so on this
  platform the accelerometer carries no information about the 7 states: it calibrates
  its own bias, and its innovation is a thrust residual (a thruster that under- or
  over-delivers shows there first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.jit import njit
from flatfloor.core.messages import Y_CHANNELS, Estimate, Measurement, ThrusterHealth, ValveCommand
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX, X
from flatfloor.estimation.linearization import rk4_step_jacobian
from flatfloor.model.kernels import NO_FLOOR, rk4_step

_Y_NAMES = frozenset(Y_CHANNELS)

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
    use_imu : bool
        Fuse the IMU (needs ``sensors.imu.enabled``); adds its three bias states, whose
        priors and walks are the IMU's configured bias sigmas and walks.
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
    use_imu: bool = False


# The model parameters of the filter's kernels, one float array (each argument of a
# compiled call costs time on every call from Python).
_M_MASS, _M_BODY_INERTIA, _M_WHEEL_INERTIA, _M_COM_X, _M_COM_Y = range(5)


@njit
def _predict(z, p, thrust, valves, tau, dt, q_rate, n_dyn, wrench, model):  # pragma: no cover - compiled
    """In place: ``z <- step(z)``, ``P <- Phi P Phi' + Q dt`` with ``Phi = d step / dz``,
    the input ``u = [tau, thrust * valves]`` held over ``dt``.

    The first 7 entries of ``z`` are the platform state, the next 3 the disturbance when
    ``n_dyn`` is 10 (7: none); any further entries (IMU biases) are random walks
    (identity rows). ``Phi``'s first 7 rows are the step's analytic Jacobian
    (:func:`~flatfloor.estimation.linearization.rk4_step_jacobian`), the rest the
    identity's, and the products use that structure (explicit loops: a BLAS call costs
    more than it computes on 10 x 10)."""
    nz = z.shape[0]
    u = np.empty(thrust.shape[0] + 1)
    u[0] = tau
    for i in range(thrust.shape[0]):
        u[1 + i] = thrust[i] if valves[i] else 0.0
    mass, body_inertia, wheel_inertia = model[_M_MASS], model[_M_BODY_INERTIA], model[_M_WHEEL_INERTIA]
    com_x, com_y = model[_M_COM_X], model[_M_COM_Y]
    wx, wy, wz = (z[7], z[8], z[9]) if n_dyn == 10 else (0.0, 0.0, 0.0)
    x_next = rk4_step(z[:7], u, wx, wy, wz, dt, wrench, mass, body_inertia, wheel_inertia, com_x, com_y, *NO_FLOOR)
    a = rk4_step_jacobian(z, u, wx, wy, wz, dt, n_dyn, wrench, mass, body_inertia, wheel_inertia, com_x, com_y)
    for i in range(7):
        z[i] = x_next[i]
    m = np.empty((7, nz))  # the first 7 rows of Phi P (the others are P's)
    for i in range(7):
        for c in range(nz):
            acc = 0.0
            for k in range(n_dyn):
                acc += a[i, k] * p[k, c]
            m[i, c] = acc
    # Phi P Phi': rows/columns of the first 7 from m and a, the rest P's; symmetric,
    # so the lower triangle is computed and mirrored.
    out = np.empty((nz, nz))
    for r in range(nz):
        row = m if r < 7 else p
        for c in range(min(r + 1, 7)):
            acc = 0.0
            for k in range(n_dyn):
                acc += row[r, k] * a[c, k]
            out[r, c] = acc
        for c in range(7, r + 1):
            out[r, c] = p[r, c]
    for r in range(nz):
        for c in range(r + 1):
            v = out[r, c] + 0.5 * (q_rate[r, c] + q_rate[c, r]) * dt
            p[r, c] = v
            p[c, r] = v


@njit
def _update_linear(z, p, innovation, h, r):  # pragma: no cover - compiled
    """In place: Kalman update with innovation (m,), measurement matrix ``h`` (m, nz)
    and noise ``r`` (m, m) (Joseph form)."""
    nz = z.shape[0]
    ph = p @ h.T
    s = h @ ph + r
    gain = np.linalg.solve(s, ph.T).T
    z += gain @ innovation
    i_kh = np.eye(nz) - gain @ h
    p[:, :] = i_kh @ p @ i_kh.T + gain @ r @ gain.T


@njit
def _update(z, p, y, measured, r, angle_row):  # pragma: no cover - compiled
    """In place: Kalman update with ``H`` selecting ``measured`` states (Joseph form);
    the innovation at ``angle_row`` (-1: none) is wrapped to [-pi, pi).

    ``H`` is not formed: ``H P`` is rows of ``P``, ``H P H'`` entries of it, the gain a
    Cholesky solve, and ``(I - K H) P (I - K H)' + K R K'`` is
    ``T - T[:, H] K' + K R K'`` with ``T = P - K P[H, :]``; explicit loops (a BLAS or
    LAPACK call costs more than it computes on 10 x 10). The result is symmetrised
    (lower triangle mirrored)."""
    nz = z.shape[0]
    m = measured.shape[0]
    innovation = np.empty(m)
    for a in range(m):
        innovation[a] = y[measured[a]] - z[measured[a]]
    if angle_row >= 0:
        innovation[angle_row] = (innovation[angle_row] + math.pi) % (2.0 * math.pi) - math.pi
    # S = H P H' + R, its Cholesky factor L, and K' = S^-1 H P (m, nz). Each sum runs
    # in order into its own output entry, the loop over the outputs innermost (no chain
    # of dependent additions).
    low = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = p[measured[i], measured[j]] + r[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            low[i, j] = math.sqrt(acc) if i == j else acc / low[j, j]
    gain_t = np.empty((m, nz))
    for i in range(m):  # forward: L w = H P, all columns at once
        for c in range(nz):
            gain_t[i, c] = p[measured[i], c]
        for k in range(i):
            lik = low[i, k]
            for c in range(nz):
                gain_t[i, c] -= lik * gain_t[k, c]
        d = low[i, i]
        for c in range(nz):
            gain_t[i, c] /= d
    for i in range(m - 1, -1, -1):  # back: L' K' = w
        for k in range(i + 1, m):
            lki = low[k, i]
            for c in range(nz):
                gain_t[i, c] -= lki * gain_t[k, c]
        d = low[i, i]
        for c in range(nz):
            gain_t[i, c] /= d
    for i in range(nz):
        acc = 0.0
        for a in range(m):
            acc += gain_t[a, i] * innovation[a]
        z[i] += acc
    t = p.copy()  # T = (I - K H) P = P - K (H P)
    for i in range(nz):
        for a in range(m):
            g = gain_t[a, i]
            ma = measured[a]
            for c in range(nz):
                t[i, c] -= g * p[ma, c]
    kr = np.zeros((nz, m))  # K R
    diagonal = True
    for a in range(m):
        for b in range(m):
            if a != b and r[a, b] != 0.0:
                diagonal = False
    for i in range(nz):
        if diagonal:  # the same sums without their zero terms
            for b in range(m):
                kr[i, b] = gain_t[b, i] * r[b, b]
        else:
            for a in range(m):
                g = gain_t[a, i]
                for b in range(m):
                    kr[i, b] += g * r[a, b]
    for i in range(nz):  # P = T (I - K H)' + K R K' = T - T[:, H] K' + K R K'
        for c in range(i + 1):
            p[i, c] = t[i, c]
        for a in range(m):
            w = kr[i, a] - t[i, measured[a]]
            for c in range(i + 1):
                p[i, c] += w * gain_t[a, c]
        for c in range(i):
            p[c, i] = p[i, c]


@njit
def _predict_update(z, p, thrust, valves, tau, dt, q_rate, n_dyn, wrench, model, y, measured, r, angle_row,
                    z_out, cov_out):  # pragma: no cover - compiled
    """:func:`_predict` then :func:`_update`, one call from Python instead of two; the
    new ``z`` copied into ``z_out`` and its states' covariance ``P[:7, :7]`` into
    ``cov_out`` (the estimate's arrays, made here rather than by numpy copies)."""
    _predict(z, p, thrust, valves, tau, dt, q_rate, n_dyn, wrench, model)
    _update(z, p, y, measured, r, angle_row)
    for i in range(z.shape[0]):
        z_out[i] = z[i]
    for i in range(cov_out.shape[0]):
        for j in range(cov_out.shape[1]):
            cov_out[i, j] = p[i, j]


class KalmanObserver:
    """Extended Kalman filter; build with ``KalmanObserver(context, **options)``.

    State ``z``: the platform state (7), then the disturbance ``[F_x, F_y, M_z]`` (3)
    with ``estimate_disturbance``, then the IMU biases ``[b_g, b_ax, b_ay]`` (3) with
    ``use_imu``.
    """

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(KalmanConfig, options, "observer")
        for name in ("accel_noise", "angular_accel_noise", "wheel_accel_noise", "force_walk", "torque_walk"):
            if not getattr(cfg, name) >= 0:
                raise ConfigError(f"observer.{name} must be zero or positive, got {getattr(cfg, name)}")
        imu = context.sensors.imu
        if cfg.use_imu and not imu.enabled:
            raise ConfigError("observer.use_imu needs an IMU: set sensors: {imu: {enabled: true}}")
        self.platform = context.platform
        self._has_d = bool(cfg.estimate_disturbance)
        self._n_dyn = NX + 3 if self._has_d else NX  # the states the dynamics move
        self._ib = NX + (3 if self._has_d else 0)  # first IMU bias index
        self._nz = self._ib + (3 if cfg.use_imu else 0)
        self._wrench = np.ascontiguousarray(self.platform.wrench_matrix)
        self._model = np.array([self.platform.mass, self.platform.body_inertia, self.platform.wheel.inertia,
                                *self.platform.center_of_mass], dtype=float)
        self._thrust = self.platform.thrust
        self._stuck_open = np.zeros(self.platform.n_thrusters, dtype=bool)
        self._any_stuck = False
        self._force_per_input = np.ascontiguousarray(self.platform.wrench_matrix[:2])
        measured = list(range(NX)) if cfg.use_velocity else [X.x, X.y, X.theta, X.omega_rw]
        self._measured = np.array(measured, dtype=np.int64)
        self._r_diag = context.sensors.sigmas**2
        self._r = np.diag(self._r_diag[self._measured])
        self._angle_row = measured.index(X.theta)
        # Which measured entries each y channel carries (subsets fused when only some are fresh).
        self._channel_rows = {name: [i for i in rows if i in measured] for name, rows in Y_CHANNELS.items()}
        self._imu = imu
        q = np.zeros(self._nz)
        q[X.xdot] = q[X.ydot] = cfg.accel_noise**2
        q[X.thetadot] = cfg.angular_accel_noise**2
        q[X.omega_rw] = cfg.wheel_accel_noise**2
        if cfg.estimate_disturbance:
            q[NX:NX + 2] = cfg.force_walk**2
            q[NX + 2] = cfg.torque_walk**2
        if cfg.use_imu:
            q[self._ib] = imu.gyro_bias_walk**2
            q[self._ib + 1:self._ib + 3] = imu.accel_bias_walk**2
        self._q_rate = np.diag(q)
        self._z = np.zeros(self._nz)
        self._p = np.eye(self._nz)
        self._use_imu = bool(cfg.use_imu)
        self._t = 0.0
        self._reset_imu_window()

    def _reset_imu_window(self) -> None:
        """Start a new IMU period: predicted heading increment, thrust impulse, duration."""
        self._imu_dtheta = 0.0
        self._imu_impulse = np.zeros(2)
        self._imu_dt = 0.0

    def _estimate(self, z: np.ndarray | None = None, cov: np.ndarray | None = None) -> Estimate:
        """The estimate now, from copies ``z`` of the filter state and ``cov`` of its
        states' covariance (made here when not given)."""
        if z is None or cov is None:
            z, cov = self._z.copy(), self._p[:NX, :NX].copy()  # one copy of z; x and d are views of it
        return Estimate(self._t, z[:NX], cov, z[NX:NX + 3] if self._has_d else np.zeros(3))

    @property
    def imu_bias(self) -> np.ndarray:
        """Estimated IMU biases ``[b_g, b_ax, b_ay]`` (rad/s, m/s^2); zeros without ``use_imu``."""
        return self._z[self._ib:self._ib + 3].copy() if self.config.use_imu else np.zeros(3)

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of the whole filter state ``z`` (copy)."""
        return self._p.copy()

    def reset(self, measurement: Measurement) -> Estimate:
        """Start at the first measurement (unmeasured velocities at zero, biases at zero)."""
        cfg = self.config
        self._z = np.zeros(self._nz)
        self._z[self._measured] = measurement.y[self._measured]
        p0 = np.zeros(self._nz)
        p0[:NX] = 1.0  # unmeasured states: broad prior
        p0[self._measured] = np.diag(self._r)
        if self._has_d:
            p0[NX:NX + 2] = cfg.initial_force_sigma**2
            p0[NX + 2] = cfg.initial_torque_sigma**2
        if cfg.use_imu:
            p0[self._ib] = self._imu.gyro_bias_sigma**2
            p0[self._ib + 1:self._ib + 3] = self._imu.accel_bias_sigma**2
        self._p = np.diag(p0)
        self._t = measurement.t
        self._reset_imu_window()
        return self._estimate()

    def set_health(self, health: ThrusterHealth) -> None:
        """Predict with the thrusts ``health`` believes (a fault detector's): a weak
        thruster's scale, none from a dead one, a stuck-open one always on."""
        self._thrust = self.platform.thrust * np.where(health.stuck_open, 1.0, health.efficiency)
        self._stuck_open = np.asarray(health.stuck_open, dtype=bool).copy()
        self._any_stuck = bool(self._stuck_open.any())
        if self._has_d:  # the push estimate had taken part of the fault: let it re-converge
            self._p[NX:NX + 2, NX:NX + 2] += np.eye(2) * self.config.initial_force_sigma**2
            self._p[NX + 2, NX + 2] += self.config.initial_torque_sigma**2

    def _valves(self, command: ValveCommand) -> np.ndarray:
        valves = command.valves
        if not (isinstance(valves, np.ndarray) and valves.dtype == np.bool_):
            valves = np.asarray(valves, dtype=np.bool_)
        if self._any_stuck:
            valves = valves | self._stuck_open  # a stuck-open valve thrusts
        return valves

    def _imu_window(self, dt: float, command: ValveCommand, valves: np.ndarray, theta0: float) -> None:
        """Add an interval to the IMU period's predicted increments."""
        u = np.empty(self.platform.nu)
        u[0] = command.tau
        u[1:] = self._thrust * valves
        self._imu_dtheta += self._z[X.theta] - theta0
        self._imu_impulse += (self._force_per_input @ u) * dt
        self._imu_dt += dt

    def predict(self, dt: float, command: ValveCommand) -> Estimate:
        valves = self._valves(command)
        theta0 = self._z.item(X.theta)
        _predict(self._z, self._p, self._thrust, valves, float(command.tau), dt, self._q_rate, self._n_dyn,
                 self._wrench, self._model)
        self._t += dt
        if self._use_imu:  # the IMU period's predicted increments
            self._imu_window(dt, command, valves, theta0)
        return self._estimate()

    def _rows(self, measurement: Measurement) -> tuple[np.ndarray, np.ndarray, int] | None:
        """The update's ``(measured entries, their noise R, angle row)`` for the fresh
        channels of ``measurement``; None when none is fresh."""
        channels = measurement.channels
        if channels is None or _Y_NAMES <= channels.keys():
            return self._measured, self._r, self._angle_row
        rows = [i for name, part in self._channel_rows.items() if measurement.fresh(name) for i in part]
        if not rows:
            return None
        measured = np.array(rows, dtype=np.int64)
        return measured, np.diag(self._r_diag[measured]), rows.index(X.theta) if X.theta in rows else -1

    def update(self, measurement: Measurement) -> Estimate:
        """Fuse the fresh channels of ``measurement`` (all of ``y`` for a measurement
        without channels)."""
        rate_predicted = self._z.item(X.thetadot)  # before this update: the IMU's delta is the prediction's
        rows = self._rows(measurement)
        if rows is not None:
            _update(self._z, self._p, measurement.y, *rows)
        if self._use_imu and measurement.fresh("gyro"):
            self._fuse_imu(measurement, rate_predicted)
        self._t = measurement.t
        return self._estimate()

    def predict_update(self, dt: float, command: ValveCommand, measurement: Measurement) -> Estimate:
        """:meth:`predict` over ``dt`` then :meth:`update` with ``measurement``, bit for
        bit, in one compiled call when it can be (no IMU, some channel fresh): the
        closed loop does this at every measurement (:func:`flatfloor.system.ticks.estimate`)."""
        rows = None if self._use_imu else self._rows(measurement)
        if rows is None:
            self.predict(dt, command)
            return self.update(measurement)
        z, cov = np.empty(self._nz), np.empty((NX, NX))
        _predict_update(self._z, self._p, self._thrust, self._valves(command), float(command.tau), dt, self._q_rate,
                        self._n_dyn, self._wrench, self._model, measurement.y, *rows, z, cov)
        self._t = measurement.t
        return self._estimate(z, cov)

    def _fuse_imu(self, measurement: Measurement, rate_predicted: float) -> None:
        """Fuse gyro and accelerometer means over the IMU period that ends now."""
        period = self._imu_dt
        if period <= 0.0:
            return
        imu, ib, z = self._imu, self._ib, self._z
        h = np.zeros((3, self._nz))
        h[0, X.thetadot] = 1.0
        h[0, ib] = 1.0
        delta = self._imu_dtheta / period - rate_predicted  # predicted: the period's mean rate minus the rate now
        if self._has_d:
            h[0, NX + 2] = -0.5 * period / self.platform.body_inertia
        h[1, ib + 1] = h[2, ib + 2] = 1.0
        predicted = np.array([z[X.thetadot] + z[ib] + delta,
                              *(self._imu_impulse / (self.platform.mass * period) + z[ib + 1:ib + 3])])
        channels = measurement.channels or {}
        observed = np.array([channels["gyro"][0], *channels["accel"]])
        r = np.diag([imu.gyro_sigma**2, imu.accel_sigma**2, imu.accel_sigma**2]) / period
        _update_linear(z, self._p, observed - predicted, h, r)
        self._reset_imu_window()
