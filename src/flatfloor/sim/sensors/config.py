"""Settings of the sensor suite: the suite's rate, mocap and encoder noise (as before the
suite was split into sensors, so old ``sensors:`` sections still load) and the IMU."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.options import make_config

__all__ = ["SensorConfig", "ImuConfig", "decimation"]

#: Standard gravity (m/s^2), to turn datasheet micro-g into SI.
G0 = 9.80665


def _check_rate(section: str, rate: float | None) -> None:
    if rate is not None and not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f"{section} must be a positive number of Hz (or omitted for the suite's rate), got {rate}")


def samples_at(call: int, every: int) -> bool:
    """True when a sensor at ``1/every`` of the suite's rate samples at the suite's call
    ``call``: calls ``0, every, 2 every, ...`` (the rule :class:`~flatfloor.sim.sensors.Sensors` runs)."""
    return every == 1 or call % every == 0


def decimation(section: str, rate_hz: float | None, suite_rate_hz: float) -> int:
    """How many suite periods one sample of a sensor at ``rate_hz`` spans (None = 1);
    refuses rates faster than the suite or not an integer fraction of it."""
    if rate_hz is None:
        return 1
    ratio = suite_rate_hz / rate_hz
    k = round(ratio)
    if k < 1 or abs(k - ratio) > 1e-9 * max(1.0, ratio):
        raise ConfigError(
            f"{section} = {rate_hz:g} Hz must be the suite's rate sensors.rate_hz = {suite_rate_hz:g} Hz divided "
            f"by a whole number (e.g. {suite_rate_hz:g}, {suite_rate_hz / 2:g}, {suite_rate_hz / 10:g} Hz); "
            "raise sensors.rate_hz for a faster sensor"
        )
    return k


@dataclass(frozen=True)
class ImuConfig:
    """A planar IMU: a z-gyro and a 2-axis body-frame accelerometer at the centre of mass.

    Each output is the sensor's integrated increment over its sample period divided by
    the period (delta-theta/T, delta-v/T), plus a bias and white noise. Defaults are a
    MEMS-grade part (``docs/model.md``, "IMU").

    Attributes
    ----------
    enabled : bool
        Add the IMU to the suite.
    rate_hz : float or None
        Sample rate (Hz); None = the suite's ``sensors.rate_hz``.
    gyro_sigma : float
        Gyro white-noise density (rad/s/sqrt(Hz)); per sample ``gyro_sigma * sqrt(rate_hz)``.
    gyro_bias_sigma : float
        Sigma of the gyro bias drawn once per run (rad/s).
    gyro_bias_walk : float
        Random-walk rate of the gyro bias (rad/s/sqrt(s)); 0 = constant bias.
    accel_sigma : float
        Accelerometer white-noise density per axis (m/s^2/sqrt(Hz)).
    accel_bias_sigma : float
        Sigma of each accelerometer axis' bias, drawn once per run (m/s^2).
    accel_bias_walk : float
        Random-walk rate of the accelerometer biases (m/s^2/sqrt(s)); 0 = constant.
    """

    enabled: bool = False
    rate_hz: float | None = None
    gyro_sigma: float = math.radians(0.014)
    gyro_bias_sigma: float = math.radians(0.1)
    gyro_bias_walk: float = 0.0
    accel_sigma: float = 175e-6 * G0
    accel_bias_sigma: float = 0.02
    accel_bias_walk: float = 0.0

    def __post_init__(self) -> None:
        _check_rate("sensors.imu.rate_hz", self.rate_hz)
        for name in ("gyro_sigma", "gyro_bias_sigma", "gyro_bias_walk", "accel_sigma", "accel_bias_sigma",
                     "accel_bias_walk"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= 0 and math.isfinite(value)):
                raise ConfigError(f"sensors.imu.{name} must be zero or a positive number, got {value!r}")


@dataclass(frozen=True)
class SensorConfig:
    """Rates and noise of the sensors: motion capture, wheel encoder and (optional) IMU.

    Attributes
    ----------
    rate_hz : float
        The suite's rate (Hz): the loop samples the sensors once per period. Must divide
        the plant rate. Mocap and encoder run at it unless given their own rates.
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
    mocap_rate_hz, encoder_rate_hz : float or None
        Own rates of mocap and encoder (Hz), ``rate_hz`` divided by a whole number;
        None = ``rate_hz``.
    imu : ImuConfig
        The IMU (``sensors: {imu: {enabled: true, ...}}``); off by default.
    """

    rate_hz: float = 100.0
    sigma_position: float = 1e-3
    sigma_angle: float = math.radians(0.1)
    sigma_velocity: float = 5e-3
    sigma_rate: float = math.radians(0.3)
    sigma_wheel: float = 0.05
    mocap_rate_hz: float | None = None
    encoder_rate_hz: float | None = None
    imu: ImuConfig = field(default_factory=ImuConfig)

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ConfigError(f"sensors.rate_hz must be a positive number of Hz, got {self.rate_hz}")
        for name in ("sigma_position", "sigma_angle", "sigma_velocity", "sigma_rate", "sigma_wheel"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f"sensors.{name} must be zero or a positive number, got {value}")
        if not isinstance(self.imu, ImuConfig):
            raise ConfigError(f"sensors.imu must be a mapping of IMU settings, got {self.imu!r}")
        for name in ("mocap_rate_hz", "encoder_rate_hz"):
            _check_rate(f"sensors.{name}", getattr(self, name))
            decimation(f"sensors.{name}", getattr(self, name), self.rate_hz)
        decimation("sensors.imu.rate_hz", self.imu.rate_hz, self.rate_hz)

    @classmethod
    def from_dict(cls, data: dict | None) -> SensorConfig:
        """Build from a config mapping; unknown keys (here and under ``imu``) are refused
        with the allowed list."""
        data = dict(data or {})
        imu = data.pop("imu", None)
        if imu is not None and not isinstance(imu, ImuConfig):
            if not isinstance(imu, dict):
                raise ConfigError(f"sensors.imu must be a mapping of IMU settings, got {imu!r}")
            data["imu"] = make_config(ImuConfig, dict(imu), "sensors.imu", noun="key")
        elif imu is not None:
            data["imu"] = imu
        return make_config(cls, data, "sensors", noun="key")

    @property
    def sigmas(self) -> np.ndarray:
        """Noise sigma per entry of ``Measurement.y``, shape (7,), in state order (angle: the rotation's)."""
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

    @property
    def mocap_decimation(self) -> int:
        """Suite periods per mocap sample."""
        return decimation("sensors.mocap_rate_hz", self.mocap_rate_hz, self.rate_hz)

    @property
    def encoder_decimation(self) -> int:
        """Suite periods per encoder sample."""
        return decimation("sensors.encoder_rate_hz", self.encoder_rate_hz, self.rate_hz)

    @property
    def imu_decimation(self) -> int:
        """Suite periods per IMU sample."""
        return decimation("sensors.imu.rate_hz", self.imu.rate_hz, self.rate_hz)

    def imu_reports_at(self, call: int) -> bool:
        """True when the suite's call ``call`` (0 at the run's start) gives IMU channels: the
        IMU is sampled at calls ``0, k, 2k, ...`` (:func:`samples_at`, ``k`` its decimation)
        and its first sample has no increment yet (:class:`flatfloor.sim.sensors.imu.Imu`).
        What a consumer of the samples (the ROS observer node) waits for."""
        return self.imu.enabled and call > 0 and samples_at(call, self.imu_decimation)

    def period_ticks(self, dt: float) -> int:
        """Suite period in plant base steps; refuses rates that do not divide the plant rate."""
        ticks = round(1.0 / (self.rate_hz * dt))
        if ticks < 1 or abs(ticks * dt * self.rate_hz - 1.0) > 1e-9:
            raise ConfigError(
                f"sensors.rate_hz = {self.rate_hz} Hz does not divide the plant rate {1 / dt:g} Hz; "
                "choose a divisor (e.g. 100, 200, 250, 500 Hz at a 1 kHz plant)"
            )
        return ticks
