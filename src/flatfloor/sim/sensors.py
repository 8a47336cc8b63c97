"""Sensors: motion-capture pose and velocity, and the wheel encoder (paper section 3.1).

Noise is zero-mean Gaussian (AWGN), drawn from the run's generator. Position and
linear velocity get 2-D noise added in the plane, the angular velocity gets additive
noise, and the orientation is perturbed the way the paper does it: a noise angle is
turned into a unit quaternion about z and composed with the true orientation, so the
measured angle stays on the circle (wrapped to [-pi, pi)).

Default sigmas (the paper gives none; FACTS.md, "The facility"):

==================  =========  ==============================================
quantity            sigma      why
==================  =========  ==============================================
position            1 mm       what air-bearing labs quote for their mocap
angle               0.1 deg    idem
linear velocity     5 mm/s     a mocap system's filtered velocity (a raw
                               difference of 1 mm poses at 100 Hz would be
                               0.14 m/s; systems publish smoothed values)
angular velocity    0.3 deg/s  idem, for the yaw rate
wheel speed         0.05 rad/s encoder speed estimate at 100 Hz (~0.5 rpm)
==================  =========  ==============================================

Measurement rate: 100 Hz for both (a typical mocap rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.messages import Measurement
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX, X

__all__ = ["SensorConfig", "Measurement", "Sensors", "quaternion_z", "quaternion_multiply", "quaternion_yaw"]


@dataclass(frozen=True)
class SensorConfig:
    """Rates and noise of the motion-capture system and the wheel encoder.

    Attributes
    ----------
    rate_hz : float
        Measurement rate of mocap and encoder (Hz). Must divide the plant rate.
    sigma_position : float
        Per-axis position noise (m).
    sigma_angle : float
        Orientation noise angle (rad), applied as a quaternion rotation.
    sigma_velocity : float
        Per-axis linear velocity noise (m/s).
    sigma_rate : float
        Angular velocity noise (rad/s).
    sigma_wheel : float
        Wheel-speed noise of the encoder (rad/s).
    """

    rate_hz: float = 100.0
    sigma_position: float = 1e-3
    sigma_angle: float = math.radians(0.1)
    sigma_velocity: float = 5e-3
    sigma_rate: float = math.radians(0.3)
    sigma_wheel: float = 0.05

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ConfigError(f"sensors.rate_hz must be a positive number of Hz, got {self.rate_hz}")
        for name in ("sigma_position", "sigma_angle", "sigma_velocity", "sigma_rate", "sigma_wheel"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f"sensors.{name} must be zero or a positive number, got {value}")

    @classmethod
    def from_dict(cls, data: dict | None) -> SensorConfig:
        """Build from a config mapping; unknown keys are refused with the allowed list."""
        return make_config(cls, dict(data or {}), "sensors", noun="key")

    @property
    def sigmas(self) -> np.ndarray:
        """Noise sigma per state entry, shape (7,), in state order (angle: the rotation's)."""
        return np.array(
            [
                self.sigma_position,
                self.sigma_position,
                self.sigma_angle,
                self.sigma_velocity,
                self.sigma_velocity,
                self.sigma_rate,
                self.sigma_wheel,
            ]
        )

    def period_ticks(self, dt: float) -> int:
        """Measurement period in plant base steps; refuses rates that do not divide the plant rate."""
        ticks = round(1.0 / (self.rate_hz * dt))
        if ticks < 1 or abs(ticks * dt * self.rate_hz - 1.0) > 1e-9:
            raise ConfigError(
                f"sensors.rate_hz = {self.rate_hz} Hz does not divide the plant rate {1 / dt:g} Hz; "
                "choose a divisor (e.g. 100, 200, 250, 500 Hz at a 1 kHz plant)"
            )
        return ticks


def quaternion_z(angle: float | np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of a rotation by ``angle`` (rad) about z; shape (..., 4)."""
    half = 0.5 * np.asarray(angle, dtype=float)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def quaternion_multiply(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product ``q * r`` of quaternions ``[w, x, y, z]`` (shapes broadcast, (..., 4))."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q, float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(r, float), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw angle (rad, in [-pi, pi)) of quaternions ``[w, x, y, z]`` that rotate about z."""
    q = np.asarray(q, float)
    yaw = 2.0 * np.arctan2(q[..., 3], q[..., 0])
    return (yaw + np.pi) % (2.0 * np.pi) - np.pi


class Sensors:
    """Motion capture and wheel encoder: noisy samples of the true state.

    Parameters
    ----------
    config : SensorConfig
    rng : numpy.random.Generator
        The run's generator (handed in, never global).
    """

    def __init__(self, config: SensorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self._sigmas = config.sigmas

    def measure(self, t: float, x: np.ndarray) -> Measurement:
        """A noisy sample of the true state ``x`` (7,) at time ``t``."""
        noise = self.rng.standard_normal(NX) * self._sigmas
        y = np.asarray(x, dtype=float) + noise
        y[X.theta] = _compose_yaw(float(x[X.theta]), float(noise[X.theta]))
        return Measurement(t, y)


def _compose_yaw(theta: float, noise_angle: float) -> float:
    """Yaw of ``q(theta) * q(noise_angle)`` for rotations about z, wrapped to [-pi, pi).

    The scalar form of :func:`quaternion_multiply` for two z-rotations (the measurement
    hot path runs at the mocap rate, where numpy's per-call overhead would dominate).
    """
    ca, sa = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cb, sb = math.cos(0.5 * noise_angle), math.sin(0.5 * noise_angle)
    w = ca * cb - sa * sb
    z = ca * sb + sa * cb
    yaw = 2.0 * math.atan2(z, w)
    return (yaw + math.pi) % (2.0 * math.pi) - math.pi
