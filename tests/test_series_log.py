"""The series log keeps the sensor channels outside ``y`` (the IMU's, a plug-in
sensor's), NaN where they were not sampled; a suite of mocap and encoder adds none."""

from __future__ import annotations

import numpy as np

from flatfloor.core.interfaces import Channel
from flatfloor.core.messages import ValveCommand
from flatfloor.sim.sensors import SensorConfig, Sensors
from flatfloor.system.log import SeriesLog, channel_series
from flatfloor.system.schedule import Schedule


class _Sonar:
    """A plug-in sensor at a third of the suite's rate: the true x as its range."""

    channels = (Channel("range", "m", 1),)
    rate_hz = 100.0 / 3

    def measure(self, t, x):
        return {"range": np.array([x[0] + 1.0])}


def _log(sensors: Sensors, n_rows: int = 10) -> tuple[dict, np.ndarray]:
    schedule = Schedule.for_rates(1e-3, 100.0, 100.0, 100.0, (n_rows - 1) * 0.01)
    log = SeriesLog(schedule, 8, 9, closed_loop=False, channels=sensors.channels)
    command = ValveCommand(np.zeros(8, dtype=bool), 0.0)
    x = np.zeros(7)
    for row in range(n_rows):
        x = x + np.array([0.01, 0.0, 0.002, 0.0, 0.0, 0.2, 0.0])
        meas = sensors.measure(row * 0.01, x)
        log.put_channels(log.record(row * 10, row * 0.01, x, meas, command, np.zeros(3)), meas)
    return log.series(), x


def test_imu_and_plug_in_channels_are_logged_where_sampled():
    config = SensorConfig.from_dict({"imu": {"enabled": True, "rate_hz": 50.0}})
    sensors = Sensors(config, np.random.default_rng(0), extra=[("sonar", _Sonar())])
    assert channel_series(sensors.channels) == {"imu_gyro": ("gyro", 1), "imu_accel": ("accel", 2),
                                                "sonar_range": ("range", 1)}
    s, _ = _log(sensors)
    assert s["imu_gyro"].shape == (10,) and s["imu_accel"].shape == (10, 2) and s["sonar_range"].shape == (10,)
    assert np.flatnonzero(np.isfinite(s["imu_gyro"])).tolist() == [2, 4, 6, 8]  # row 0: no increment yet
    assert np.array_equal(np.isfinite(s["imu_accel"]).all(axis=1), np.isfinite(s["imu_gyro"]))
    assert np.flatnonzero(np.isfinite(s["sonar_range"])).tolist() == [0, 3, 6, 9]
    assert np.allclose(s["sonar_range"][[0, 3, 6, 9]], 1.0 + 0.01 * np.array([1, 4, 7, 10]))
    # the gyro: the mean rate over its 20 ms (0.2 rad/s) plus the bias and noise (rad/s)
    assert np.all(np.abs(s["imu_gyro"][[2, 4, 6, 8]] - 0.2) < 0.02)


def test_mocap_and_encoder_alone_add_no_series():
    s, _ = _log(Sensors(SensorConfig(), np.random.default_rng(0)))
    assert sorted(s) == ["floor_wrench", "t", "tau", "valves", "x_true", "y_meas"]


def test_a_recorded_row_is_what_was_given_and_a_wrong_width_is_refused():
    import pytest

    from flatfloor.core.messages import Estimate, Measurement

    schedule = Schedule.for_rates(1e-3, 100.0, 100.0, 100.0, 0.02)
    log = SeriesLog(schedule, 8, 9)
    rng = np.random.default_rng(0)
    x, y, fw, d, u = rng.normal(size=7), rng.normal(size=7), rng.normal(size=3), rng.normal(size=3), rng.normal(size=9)
    valves = rng.random(8) < 0.5
    est = Estimate(0.01, rng.normal(size=7), np.eye(7), d)
    assert log.record(10, 0.01, x, Measurement(0.01, y), ValveCommand(valves, 0.25), fw, est, u) == 0
    assert log.record(20, 0.02, y, Measurement(0.02, x), ValveCommand(~valves, -0.5), -fw) == 1  # no estimate, no u
    s = log.series(type("T", (), {"t0": 0.0, "tf": 1.0, "state_at": staticmethod(lambda t: np.zeros((len(t), 7)))}))
    assert s["t"].tolist() == [0.01, 0.02] and log.tick[:2].tolist() == [10, 20]
    assert np.array_equal(s["x_true"], [x, y]) and np.array_equal(s["y_meas"], [y, x])
    assert np.array_equal(s["valves"], [valves, ~valves]) and s["tau"].tolist() == [0.25, -0.5]
    assert np.array_equal(s["floor_wrench"], [fw, -fw])
    assert np.array_equal(s["x_est"][0], est.x) and np.isnan(s["x_est"][1]).all()
    assert np.array_equal(s["disturbance_est"][0], d) and np.isnan(s["disturbance_est"][1]).all()
    assert np.array_equal(s["u_cmd"][0], u) and np.isnan(s["u_cmd"][1]).all()
    with pytest.raises(ValueError, match="7 entries"):
        log.record(30, 0.03, x[:6], Measurement(0.03, y), ValveCommand(valves, 0.0), fw)
    with pytest.raises(IndexError, match="full"):
        for k in range(5):
            log.record(30 + k, 0.03, x, Measurement(0.03, y), ValveCommand(valves, 0.0), fw)
