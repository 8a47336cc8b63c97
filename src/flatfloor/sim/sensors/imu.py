"""A planar IMU: z-gyro and 2-axis accelerometer, as integrated increments over a sample.

A real IMU integrates its rate and specific force internally and reports the increments
over each sample period (delta-theta, delta-v); divided by the period ``T`` these are the
period's mean rate and mean specific force. From two consecutive true states
``x_a`` (at ``t - T``) and ``x_b`` (at ``t``), for a sensor at the centre of mass:

    gyro  = (theta_b - theta_a) / T                                   + b_g + n_g
    accel = R(theta_m)^T (v_b - v_a - T g_m) / (T sinc(dtheta / 2))    + b_a + n_a

with ``theta_m`` the mid-period heading, ``dtheta = theta_b - theta_a`` and ``g_m`` the
mean in-plane gravitational acceleration along the floor's slope (the trapezoid of its
values at ``x_a`` and ``x_b``): an accelerometer measures specific force, so the floor's
push, which is gravity on a tilted floor, is not sensed; thrust is. Dividing by
``sinc(dtheta/2)`` makes the mean exact for a force that is constant in the body frame
and a constant turn rate (thrusters are body-fixed); the correction is 4e-8 at 0.1 rad/s
and 100 Hz. The gyro mean is exact.

Biases are drawn once per run (``N(0, bias_sigma^2)``) and optionally walk
(``walk * sqrt(T) * N(0, 1)`` per sample); white noise has density ``sigma``, so its
per-sample sigma is ``sigma / sqrt(T)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from flatfloor.core.interfaces import Channel
from flatfloor.core.signals import X
from flatfloor.sim.sensors.config import ImuConfig

__all__ = ["Imu", "GravityField", "floor_gravity"]

#: In-plane gravitational acceleration (world frame, m/s^2, shape (2,)) at a true state.
GravityField = Callable[[np.ndarray], np.ndarray]


class Imu:
    """Gyro (rad/s) and body-frame accelerometer (m/s^2): mean rate and specific force
    over each sample period, with biases and white noise.

    Parameters
    ----------
    config : ImuConfig
    rng : numpy.random.Generator
        This sensor's own stream: three normals for the biases at construction, then per
        sample the bias walks (if any) and three noise normals.
    rate_hz : float
        Sample rate (Hz), ``config.rate_hz`` or the suite's.
    gravity : callable, optional
        In-plane gravity at a true state (:data:`GravityField`); None = a level floor.

    Notes
    -----
    The first call only records the state (there is no increment yet) and returns no
    channels. Build one per run.
    """

    channels: tuple[Channel, ...] = (Channel("gyro", "rad/s", 1), Channel("accel", "m/s^2", 2))

    def __init__(self, config: ImuConfig, rng: np.random.Generator, rate_hz: float,
                 gravity: GravityField | None = None) -> None:
        self.config = config
        self.rate_hz = rate_hz
        self.rng = rng
        self.gravity = gravity
        self.gyro_bias = float(config.gyro_bias_sigma * rng.standard_normal())
        self.accel_bias = config.accel_bias_sigma * rng.standard_normal(2)
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None

    def _g(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(2) if self.gravity is None else np.asarray(self.gravity(x), float)

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """Mean rate and specific force since the previous call, with bias and noise."""
        x = np.array(x, dtype=float)
        g = self._g(x)
        last, self._last = self._last, (t, x, g)
        if last is None:
            return {}
        t_a, x_a, g_a = last
        period = t - t_a
        if not period > 0:
            raise ValueError(f"IMU sampled at t = {t} s, not after its previous sample at {t_a} s")
        cfg, rng = self.config, self.rng
        dtheta = x[X.theta] - x_a[X.theta]
        theta_m = x_a[X.theta] + 0.5 * dtheta
        half = 0.5 * dtheta
        sinc = math.sin(half) / half if abs(half) > 1e-12 else 1.0
        f_world = (x[3:5] - x_a[3:5]) / period - 0.5 * (g_a + g)
        c, s = math.cos(theta_m), math.sin(theta_m)
        f_body = np.array([c * f_world[0] + s * f_world[1], -s * f_world[0] + c * f_world[1]]) / sinc
        if cfg.gyro_bias_walk > 0:
            self.gyro_bias += cfg.gyro_bias_walk * math.sqrt(period) * float(rng.standard_normal())
        if cfg.accel_bias_walk > 0:
            self.accel_bias = self.accel_bias + cfg.accel_bias_walk * math.sqrt(period) * rng.standard_normal(2)
        noise = rng.standard_normal(3) / math.sqrt(period)
        gyro = dtheta / period + self.gyro_bias + cfg.gyro_sigma * noise[0]
        accel = f_body + self.accel_bias + cfg.accel_sigma * noise[1:]
        return {"gyro": np.array([gyro]), "accel": accel}


def floor_gravity(floor, platform) -> GravityField | None:
    """The in-plane gravity a tilted floor exerts, per unit mass, as the plant applies it
    (the floor's push over the mass); None for a flat floor."""
    if floor.is_flat:
        return None

    def gravity(x: np.ndarray) -> np.ndarray:
        return floor.wrench(x, platform)[:2] / platform.mass

    return gravity
