"""The Kalman filter against simulated truth: consistency (NEES) and what the IMU adds.

The harness drives the native plant open loop with seeded random valve and wheel
commands that respect the valves' dwell times (so the commands the filter is fed are
the inputs the plant applies), samples the sensor suite each 10 ms, and runs the filter
as the closed loop does (update, then predict over the period with the command held).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from flatfloor import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import ValveCommand
from flatfloor.estimation import KalmanObserver
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.sim.plant import Plant, PlantConfig
from flatfloor.sim.reality import PlantEffects
from flatfloor.sim.sensors import ImuConfig, SensorConfig, Sensors
from flatfloor.sim.sensors.imu import floor_gravity
from flatfloor.sim.streams import RandomStreams

PERIOD = 10  # base steps of 1 ms per measurement
X0 = np.array([0.5, 1.5, 0.4, 0.01, -0.02, 0.05, 3.0])
#: Process noise for a truth that has none (a nominal plant on a flat floor).
TIGHT = {"accel_noise": 1e-6, "angular_accel_noise": 1e-6, "wheel_accel_noise": 1e-6}


def _run(seed, sensor_config, options, seconds=6.0, floor=None, effects=None):
    """Errors ``x_est - x_true`` (K, 7), covariances (K, 7, 7), the observer and the sensors."""
    platform = Platform.default()
    floor = Floor.flat() if floor is None else floor
    plant_config = PlantConfig()
    streams = RandomStreams(seed)
    plant = Plant(platform, floor, plant_config, rng=streams.generator("plant"), effects=effects)
    sensors = Sensors(sensor_config, streams, gravity=floor_gravity(floor, platform))
    observer = KalmanObserver(BuildContext(platform, sensor_config, plant_config.dt, floor), **options)
    commands = np.random.default_rng(10_000 + seed)
    x = plant.reset(X0)
    est = observer.reset(sensors.measure(0.0, x))
    command = ValveCommand(np.zeros(8, dtype=bool), 0.0)
    errors, covariances = [], []
    for k in range(1, int(seconds * 100) + 1):
        if k % 30 == 1:  # a new command every 0.3 s: longer than both dwell times
            command = ValveCommand(commands.random(8) < 0.15, float(commands.normal(0.0, 0.1)))
        x = plant.advance(command.valves, command.tau, PERIOD)
        observer.predict(PERIOD * 1e-3, command)
        est = observer.update(sensors.measure(k * PERIOD * 1e-3, x))
        err = est.x - x
        err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
        errors.append(err)
        covariances.append(est.covariance)
    return np.array(errors), np.array(covariances), observer, sensors


def _mean_final_nees(sensor_config, options, runs=30):
    nees = []
    for seed in range(runs):
        err, cov, _, _ = _run(seed, sensor_config, options, seconds=2.0)
        nees.append(err[-1] @ np.linalg.solve(cov[-1], err[-1]))
    return float(np.mean(nees)), runs


def _band(runs, dof=7):
    return chi2.ppf(0.025, dof * runs) / runs, chi2.ppf(0.975, dof * runs) / runs


@pytest.mark.parametrize("sensor_config, options", [
    (SensorConfig(), TIGHT),
    (SensorConfig(mocap_rate_hz=20.0, imu=ImuConfig(enabled=True)), {**TIGHT, "use_imu": True}),
], ids=["mocap+encoder", "slow-mocap+imu"])
def test_filter_is_consistent_nees_in_its_chi_square_band(sensor_config, options):
    """Mean NEES of the 7-state estimate at the end of 30 seeded runs (independent)
    lies in the 95 % band of chi^2(7 * 30) / 30. A filter that over- or under-corrects
    leaves it: applying half the gain to the state gives a mean NEES of 18.7 (band 5.7-8.4)."""
    mean, runs = _mean_final_nees(sensor_config, options)
    lo, hi = _band(runs)
    assert lo < mean < hi, f"mean NEES {mean:.2f} outside [{lo:.2f}, {hi:.2f}]"


def test_imu_beats_slow_mocap_on_the_rate():
    """Mocap at 10 Hz on the default map with thrust noise: the gyro cuts the filter's
    rate error well below mocap alone (the same mocap draws in both runs)."""
    config = SensorConfig(mocap_rate_hz=10.0, imu=ImuConfig(enabled=True))
    kw = dict(seconds=10.0, floor=Floor.load("default"), effects=PlantEffects(thrust_noise=0.05))
    plain, _, _, _ = _run(3, config, {}, **kw)
    fused, _, observer, sensors = _run(3, config, {"use_imu": True}, **kw)
    skip = 100  # first second: priors settling
    rms_plain = float(np.sqrt(np.mean(plain[skip:, 5] ** 2)))
    rms_fused = float(np.sqrt(np.mean(fused[skip:, 5] ** 2)))
    assert rms_fused < 0.5 * rms_plain, (rms_fused, rms_plain)
    # ... and learns the gyro bias to within three of its own sigmas.
    true_bias = sensors.sensors["imu"].gyro_bias
    sigma = math.sqrt(observer.covariance[7, 7])
    assert abs(observer.imu_bias[0] - true_bias) < 3 * sigma < 0.2 * abs(true_bias)


def test_use_imu_needs_an_imu():
    ctx = BuildContext(Platform.default(), SensorConfig(), 1e-3, Floor.flat())
    with pytest.raises(ConfigError, match=r"observer.use_imu needs an IMU: set sensors: \{imu: \{enabled: true\}\}"):
        KalmanObserver(ctx, use_imu=True)


@pytest.mark.parametrize("sensor_config, options", [
    (SensorConfig(), {"estimate_disturbance": True}),
    (SensorConfig(), {"use_velocity": False}),
    (SensorConfig(mocap_rate_hz=20.0, encoder_rate_hz=50.0), {"estimate_disturbance": True}),
    (SensorConfig(imu=ImuConfig(enabled=True)), {"use_imu": True, "estimate_disturbance": True}),
], ids=["disturbance", "pose-only", "slow-mocap", "imu"])
def test_the_ticks_fused_predict_update_is_predict_then_update_bit_for_bit(sensor_config, options):
    """``ticks.estimate`` hands the last interval and the measurement to the filter's
    ``predict_update`` (one compiled call): the same estimates, bit for bit, as
    ``predict`` then ``update``, with held channels, an IMU and a stuck-open thruster."""
    from flatfloor.core.messages import ThrusterHealth
    from flatfloor.system import ticks

    platform = Platform.default()
    context = BuildContext(platform, sensor_config, 1e-3, Floor.flat())
    fused, plain = KalmanObserver(context, **options), KalmanObserver(context, **options)
    plant = Plant(platform, Floor.flat(), PlantConfig(), rng=RandomStreams(4).generator("plant"))
    sensors = Sensors(sensor_config, RandomStreams(4))
    commands = np.random.default_rng(4)
    x = plant.reset(X0)
    meas = sensors.measure(0.0, x)
    est = fused.reset(meas)
    plain.reset(meas)
    for k in range(1, 301):
        if k == 150:  # a stuck-open thruster the filter is told of
            health = ThrusterHealth(np.ones(8), np.eye(8, dtype=bool)[3])
            fused.set_health(health)
            plain.set_health(health)
        command = ValveCommand(commands.random(8) < 0.15, float(commands.normal(0.0, 0.1)))
        x = plant.advance(command.valves, command.tau, PERIOD)
        meas = sensors.measure(k * PERIOD * 1e-3, x)
        intervals = ((4, command), (6, command)) if k % 3 == 0 else ((PERIOD, command),)
        est = ticks.estimate(fused, 1e-3, intervals, meas, est)
        for steps, cmd in intervals:
            plain.predict(steps * 1e-3, cmd)
        ref = plain.update(meas)
        assert est.t == ref.t
        np.testing.assert_array_equal(est.x, ref.x)
        np.testing.assert_array_equal(est.covariance, ref.covariance)
        np.testing.assert_array_equal(est.disturbance, ref.disturbance)
    np.testing.assert_array_equal(fused.covariance, plain.covariance)
    assert ticks.estimate(fused, 1e-3, (), None, est) is est  # nothing to do: the current estimate
    np.testing.assert_array_equal(ticks.estimate(fused, 1e-3, ((5, command),), None, est).x,
                                  plain.predict(5e-3, command).x)
