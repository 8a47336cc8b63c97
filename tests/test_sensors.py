"""Statistics of the sensor noise and the handling of orientation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatfloor import ConfigError
from flatfloor.sim.sensors import SensorConfig, Sensors, quaternion_multiply, quaternion_yaw, quaternion_z

N = 20000


def _samples(x, config=None, seed=0):
    config = SensorConfig() if config is None else config
    sensors = Sensors(config, np.random.default_rng(seed))
    return np.array([sensors.measure(0.0, x).y for _ in range(N)])


def test_noise_is_zero_mean_with_configured_sigmas():
    x = np.array([0.5, 2.0, 0.3, 0.01, -0.02, 0.001, 4.0])
    config = SensorConfig()
    y = _samples(x, config)
    err = y - x
    err[:, 2] = (err[:, 2] + np.pi) % (2 * np.pi) - np.pi
    sig = config.sigmas
    # Mean within 4 standard errors, sigma within 3 %.
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sig / math.sqrt(N))
    np.testing.assert_allclose(err.std(axis=0), sig, rtol=0.03)
    # Position noise is independent between the axes.
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.03


def test_orientation_stays_wrapped_across_pi():
    x = np.array([0.0, 0.0, math.pi - 1e-4, 0, 0, 0, 0])
    y = _samples(x, SensorConfig(sigma_angle=math.radians(1.0)))
    assert np.all(y[:, 2] >= -math.pi) and np.all(y[:, 2] < math.pi)
    assert np.any(y[:, 2] < 0)  # some samples wrapped to the other side
    err = (y[:, 2] - x[2] + np.pi) % (2 * np.pi) - np.pi
    assert err.std() == pytest.approx(math.radians(1.0), rel=0.03)
    assert abs(err.mean()) < 4 * math.radians(1.0) / math.sqrt(N)


def test_unwrapped_true_angle_is_measured_wrapped():
    y = _samples(np.array([0, 0, 7.0, 0, 0, 0, 0]), SensorConfig(sigma_angle=0.0))
    assert y[0, 2] == pytest.approx(7.0 - 2 * math.pi)


def test_quaternion_composition_adds_z_rotations():
    a, b = 2.9, 0.5
    q = quaternion_multiply(quaternion_z(a), quaternion_z(b))
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert quaternion_yaw(q) == pytest.approx(a + b - 2 * math.pi)


def test_same_seed_same_measurements():
    x = np.ones(7)
    np.testing.assert_array_equal(_samples(x, seed=5)[:10], _samples(x, seed=5)[:10])
    assert not np.array_equal(_samples(x, seed=5)[:10], _samples(x, seed=6)[:10])


def test_bad_sensor_config():
    with pytest.raises(ConfigError, match="sensors.sigma_position must be zero or a positive"):
        SensorConfig(sigma_position=-1.0)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['sigma_pos'\]"):
        SensorConfig.from_dict({"sigma_pos": 1.0})
    with pytest.raises(ConfigError, match="does not divide the plant rate"):
        SensorConfig(rate_hz=300.0).period_ticks(1e-3)
    assert SensorConfig(rate_hz=100.0).period_ticks(1e-3) == 10
