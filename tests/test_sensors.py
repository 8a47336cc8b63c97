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


# ---------------------------------------------------------------- the sensor seam
from flatfloor.core.interfaces import Sensor  # noqa: E402
from flatfloor.core.messages import Measurement  # noqa: E402
from flatfloor.model.floor import Floor  # noqa: E402
from flatfloor.model.platform import Platform  # noqa: E402
from flatfloor.sim.plant import Plant, PlantConfig  # noqa: E402
from flatfloor.sim.sensors import Encoder, Imu, ImuConfig, Mocap  # noqa: E402
from flatfloor.sim.sensors.imu import floor_gravity  # noqa: E402
from flatfloor.sim.sensors.quaternion import compose_yaw  # noqa: E402
from flatfloor.sim.streams import STREAM_INDEX, NormalBlocks, RandomStreams  # noqa: E402

QUIET_IMU = ImuConfig(enabled=True, gyro_sigma=0.0, gyro_bias_sigma=0.0, accel_sigma=0.0, accel_bias_sigma=0.0)


def test_built_in_sensors_satisfy_the_protocol():
    rng = np.random.default_rng(0)
    for sensor in (Mocap(SensorConfig(), rng), Encoder(SensorConfig(), rng), Imu(ImuConfig(), rng, 100.0)):
        assert isinstance(sensor, Sensor)
        values = sensor.measure(0.0, np.zeros(7))
        assert set(values) <= {c.name for c in sensor.channels}
        for c in sensor.channels:
            if c.name in values:
                assert values[c.name].shape == (c.size,)


def test_old_sensor_sections_still_load_and_imu_section_is_validated():
    old = SensorConfig.from_dict({"rate_hz": 50.0, "sigma_position": 2e-3})
    assert old.rate_hz == 50.0 and old.sigma_position == 2e-3 and not old.imu.enabled
    cfg = SensorConfig.from_dict({"imu": {"enabled": True, "rate_hz": 50.0, "gyro_sigma": 1e-4}})
    assert cfg.imu.enabled and cfg.imu.gyro_sigma == 1e-4 and cfg.imu_decimation == 2
    with pytest.raises(ConfigError, match=r"sensors.imu: unknown key\(s\) \['gyro_noise'\]"):
        SensorConfig.from_dict({"imu": {"gyro_noise": 1.0}})
    with pytest.raises(ConfigError, match="sensors.imu.accel_sigma must be zero or a positive"):
        SensorConfig.from_dict({"imu": {"accel_sigma": -1.0}})
    with pytest.raises(ConfigError, match=r"sensors.mocap_rate_hz = 30 Hz must be the suite's rate .* divided"):
        SensorConfig(mocap_rate_hz=30.0)
    with pytest.raises(ConfigError, match="sensors.imu.rate_hz = 200 Hz must be the suite's rate"):
        SensorConfig(imu=ImuConfig(rate_hz=200.0))


def test_slow_mocap_is_fresh_every_kth_call_and_held_between():
    cfg = SensorConfig(mocap_rate_hz=20.0, imu=ImuConfig(enabled=True))
    sensors = Sensors(cfg, RandomStreams(1))
    x = np.array([0.5, 1.0, 0.2, 0.0, 0.0, 0.0, 3.0])
    ms = [sensors.measure(0.01 * k, x) for k in range(11)]
    for k, m in enumerate(ms):
        assert m.fresh("pose") == (k % 5 == 0) and m.fresh("velocity") == (k % 5 == 0)
        assert m.fresh("wheel_speed")
        assert m.fresh("gyro") == (k > 0)  # the IMU's first call has no increment
        if k % 5:
            np.testing.assert_array_equal(m.y[:6], ms[5 * (k // 5)].y[:6])
    assert ms[1].y[6] != ms[0].y[6]
    assert len({id(m.y) for m in ms}) == len(ms)  # each measurement owns its y: a held one never changes
    for m in ms:  # y is the latest of each channel, fresh ones included
        if m.fresh("pose"):
            np.testing.assert_array_equal(m.y, np.concatenate([m.channels["pose"], m.channels["velocity"],
                                                               m.channels["wheel_speed"]]))
    assert Measurement(0.0, x).fresh("pose") and not Measurement(0.0, x).fresh("gyro")


def _drift_states(floor, thrusters=(), tau=0.0, seconds=2.0, x0=(0.5, 1.5, 0.3, 0.02, -0.01, 0.15, 2.0)):
    platform = Platform.default()
    plant = Plant(platform, floor, PlantConfig(enforce_valve_timing=False))
    x = plant.reset(np.array(x0))
    valves = np.zeros(platform.n_thrusters, dtype=bool)
    valves[list(thrusters)] = True
    out = [x]
    for _ in range(int(seconds * 100)):
        out.append(plant.advance(valves, tau, 10))
    return platform, np.array(out)


def test_imu_is_the_mean_rate_and_body_frame_specific_force():
    platform, xs = _drift_states(Floor.flat(), thrusters=(3, 6), tau=0.2)  # +x body push, wheel torque
    imu = Imu(QUIET_IMU, np.random.default_rng(0), 100.0)
    assert imu.measure(0.0, xs[0]) == {}
    f_body = platform.wrench_matrix[:2, 1:] @ (platform.thrust * np.isin(np.arange(8), (3, 6))) / platform.mass
    for k in range(1, len(xs)):
        out = imu.measure(0.01 * k, xs[k])
        assert out["gyro"][0] == pytest.approx((xs[k, 2] - xs[k - 1, 2]) / 0.01, rel=1e-12)
        # Exact for a constant turn rate; the wheel torque changes it by 2e-4 rad/s per
        # period, which leaves ~1e-8 m/s^2 (the increment's curvature, second order).
        np.testing.assert_allclose(out["accel"], f_body, atol=3e-8)


def test_imu_does_not_sense_the_floor_push():
    floor = Floor.load("default")
    platform, xs = _drift_states(floor, seconds=3.0)
    gravity = floor_gravity(floor, platform)
    assert np.max(np.abs(gravity(xs[0]))) > 1e-4  # the map does push
    imu = Imu(QUIET_IMU, np.random.default_rng(0), 100.0, gravity)
    naive = Imu(QUIET_IMU, np.random.default_rng(0), 100.0)
    imu.measure(0.0, xs[0]), naive.measure(0.0, xs[0])
    sensed = np.array([imu.measure(0.01 * k, xs[k])["accel"] for k in range(1, len(xs))])
    kinematic = np.array([naive.measure(0.01 * k, xs[k])["accel"] for k in range(1, len(xs))])
    assert np.max(np.abs(sensed)) < 1e-3 * np.max(np.abs(kinematic))


def test_imu_noise_and_bias_statistics():
    cfg = ImuConfig(enabled=True)
    biases = np.array([[Imu(cfg, np.random.default_rng(s), 100.0).gyro_bias,
                        *Imu(cfg, np.random.default_rng(s), 100.0).accel_bias] for s in range(4000)])
    np.testing.assert_allclose(biases.std(axis=0), [cfg.gyro_bias_sigma, cfg.accel_bias_sigma, cfg.accel_bias_sigma],
                               rtol=0.05)
    imu = Imu(cfg, np.random.default_rng(3), 50.0)
    x = np.zeros(7)
    imu.measure(0.0, x)
    out = np.array([np.r_[imu.measure(0.02 * k, x)["gyro"], imu.measure(0.02 * k + 0.02, x)["accel"]]
                    for k in range(1, 2 * N, 2)])  # alternate calls: gyro from one, accel from the next
    np.testing.assert_allclose(out.mean(axis=0), [imu.gyro_bias, *imu.accel_bias], atol=5 * cfg.accel_sigma)
    np.testing.assert_allclose(out.std(axis=0), np.array([cfg.gyro_sigma, cfg.accel_sigma, cfg.accel_sigma])
                               * math.sqrt(50.0), rtol=0.03)


def test_imu_bias_walks_when_asked():
    cfg = replace_imu(gyro_bias_walk=1e-3, gyro_sigma=0.0, gyro_bias_sigma=0.0)
    finals = []
    for s in range(400):
        imu = Imu(cfg, np.random.default_rng(s), 100.0)
        imu.measure(0.0, np.zeros(7))
        for k in range(1, 101):
            g = imu.measure(0.01 * k, np.zeros(7))["gyro"][0]
        finals.append(g)
    assert np.std(finals) == pytest.approx(1e-3 * 1.0, rel=0.1)  # walk * sqrt(1 s)


def replace_imu(**kw):
    from dataclasses import replace

    return replace(ImuConfig(enabled=True), **kw)


def test_streams_are_stable_per_name():
    assert len(set(STREAM_INDEX.values())) == len(STREAM_INDEX)
    a = RandomStreams(11).generator("encoder").standard_normal(3)
    kids = np.random.SeedSequence(11).spawn(STREAM_INDEX["encoder"] + 1)
    np.testing.assert_array_equal(a, np.random.default_rng(kids[-1]).standard_normal(3))
    with pytest.raises(ConfigError, match="no random stream named 'lidar'"):
        RandomStreams(0).generator("lidar")


def _noise_draws(thrust_noise, seed=4):
    from flatfloor.experiments.run import build_setup, make_plant, make_sensors
    from flatfloor.system.config import resolve_config

    config = resolve_config("line", overrides={"floor": "default", "seed": seed, "sensors": {"imu": {"enabled": True}},
                                               "reality": {"thrust_noise": thrust_noise}})
    setup = build_setup(config)
    streams = RandomStreams(seed)
    sensors = make_sensors(setup, streams)
    plant = make_plant(setup, streams.generator("plant"))
    x = plant.reset(np.array([0.5, 1.5, 0.1, 0.0, 0.0, 0.0, 0.0]))
    valves = np.zeros(8, dtype=bool)
    draws, states = [], []
    for k in range(60):
        valves[:] = False
        valves[k % 8] = k % 3 == 0
        m = sensors.measure(0.01 * k, x)
        err = m.y - x
        err[2] = (err[2] + np.pi) % (2 * np.pi) - np.pi
        draws.append(err)
        states.append(x)
        x = plant.advance(valves, 0.1, 10)
    imu = sensors.sensors["imu"]
    return np.array(draws), np.array(states), (imu.gyro_bias, *imu.accel_bias)


def test_plant_thrust_noise_leaves_every_sensor_draw_unchanged():
    quiet, x_quiet, bias_quiet = _noise_draws(0.0)
    noisy, x_noisy, bias_noisy = _noise_draws(0.2)
    assert np.max(np.abs(x_quiet - x_noisy)) > 1e-4  # the thrust noise does act on the plant
    np.testing.assert_allclose(noisy, quiet, rtol=0, atol=1e-12)
    assert bias_noisy == bias_quiet
    again, x_again, _ = _noise_draws(0.2)
    np.testing.assert_array_equal(again, noisy)
    np.testing.assert_array_equal(x_again, x_noisy)


class _Odometer:
    """A plug-in sensor: distance from the origin, at a given rate."""

    def __init__(self, rate_hz, name="range"):
        from flatfloor.core.interfaces import Channel

        self.rate_hz = rate_hz
        self.channels = (Channel(name, "m", 1),)
        self._name = name

    def measure(self, t, x):
        return {self._name: np.array([math.hypot(x[0], x[1])])}


def test_plug_in_sensors_join_the_suite_at_their_rate():
    odo = _Odometer(50.0)
    assert isinstance(odo, Sensor)
    sensors = Sensors(SensorConfig(), RandomStreams(0), extra=[("odometer", odo)])
    x = np.array([3.0, 4.0, 0, 0, 0, 0, 0])
    ms = [sensors.measure(0.01 * k, x) for k in range(4)]
    assert [m.fresh("range") for m in ms] == [True, False, True, False]
    assert ms[0].channels["range"][0] == 5.0
    assert sensors.channels["range"] == ("odometer", "m", 1)
    with pytest.raises(ConfigError, match="sensor 'odometer' rate_hz = 30 Hz must be the suite's rate"):
        Sensors(SensorConfig(), RandomStreams(0), extra=[("odometer", _Odometer(30.0))])
    with pytest.raises(ConfigError, match="channel 'pose' is already produced by another sensor"):
        Sensors(SensorConfig(), RandomStreams(0), extra=[("odometer", _Odometer(50.0, name="pose"))])
    with pytest.raises(ConfigError, match="two sensors are named 'mocap'"):
        Sensors(SensorConfig(), RandomStreams(0), extra=[("mocap", _Odometer(50.0))])


def test_noise_drawn_in_blocks_is_the_per_sample_draws_bit_for_bit():
    # mocap and encoder draw their noise a block of samples at a time: the run must
    # not change, whatever the block size, across block boundaries
    scale = np.array([1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3])
    for block in (1, 7, 256):
        blocks = NormalBlocks(np.random.default_rng(11), scale, block=block)
        one_by_one = np.random.default_rng(11)
        for _ in range(600):
            expected = one_by_one.standard_normal(6)
            expected *= scale
            assert np.array_equal(blocks.next(), expected)
    with pytest.raises(ValueError, match="block must be at least 1"):
        NormalBlocks(np.random.default_rng(0), 1.0, block=0)


def test_mocap_and_encoder_samples_are_those_of_per_sample_draws():
    config = SensorConfig()
    x = np.array([0.3, -0.2, 3.1, 0.01, -0.02, 0.003, 5.0])
    mocap, encoder = Mocap(config, np.random.default_rng(4)), Encoder(config, np.random.default_rng(5))
    rng_m, rng_e = np.random.default_rng(4), np.random.default_rng(5)
    for k in range(300):
        got = mocap.measure(0.01 * k, x)
        noise = rng_m.standard_normal(6) * config.sigmas[:6]
        assert np.array_equal(got["velocity"], noise[3:] + x[3:6])
        assert np.array_equal(got["pose"][:2], noise[:2] + x[:2])
        assert got["pose"][2] == compose_yaw(x[2], noise[2])
        assert np.array_equal(encoder.measure(0.01 * k, x)["wheel_speed"],
                              rng_e.standard_normal(1) * config.sigma_wheel + x[6])


@pytest.mark.parametrize("block", [1, 7, 256])
def test_uniforms_drawn_in_blocks_are_the_per_sample_draws_with_normals_between(block):
    # the mocap's burst chain and outlier draws: blocks of uniforms, and now and then
    # normals from the same stream, in the order the per-sample draws make them
    from flatfloor.sim.streams import UniformBlocks

    uniforms = UniformBlocks(np.random.default_rng(21), 2, block=block)
    one_by_one = np.random.default_rng(21)
    when = np.random.default_rng(0).random(2000) < 0.02
    when[[block - 1, block, 2 * block - 1]] = True  # at and across block ends
    for draw_normals in when:
        assert uniforms.next() == one_by_one.random(2).tolist()
        if draw_normals:
            assert np.array_equal(uniforms.standard_normal(3), one_by_one.standard_normal(3))
    with pytest.raises(ValueError, match="block must be at least 1"):
        UniformBlocks(np.random.default_rng(0), 2, block=0)
    legacy = UniformBlocks(np.random.Generator(np.random.MT19937(3)), 2)  # no advance: one sample at a time
    reference = np.random.Generator(np.random.MT19937(3))
    assert legacy.block == 1
    for _ in range(50):
        assert legacy.next() == reference.random(2).tolist()
    assert np.array_equal(legacy.standard_normal(2), reference.standard_normal(2))


def test_mocap_effects_draw_as_the_per_frame_formulation():
    # latency ring, burst chain, outliers: the frames of the per-frame draws (a deque
    # of past states, two uniforms a frame, three normals on an outlier), bit for bit
    from collections import deque

    from flatfloor.sim.reality.draw import MocapEffects

    config = SensorConfig()
    effects = MocapEffects(latency=0.03, dropout_rate=0.05, dropout_burst=3.0, outlier_rate=0.02,
                           outlier_position=0.05, outlier_angle=0.1)
    mocap = Mocap(config, np.random.default_rng(8), effects, np.random.default_rng(9))
    noise, gaps = NormalBlocks(np.random.default_rng(8), config.sigmas[:6]), np.random.default_rng(9)
    past: deque = deque(maxlen=4)
    p_start, in_burst = 0.05 / (3.0 * 0.95), False
    states = np.random.default_rng(1).normal(size=(3000, 7)) * [1, 1, 3, 0.1, 0.1, 0.1, 10]
    lost = outliers = 0
    for k, x in enumerate(states):
        got = mocap.measure(0.01 * k, x)
        past.append(x[:6].copy())
        u = gaps.random(2)
        in_burst = (u[0] >= 1 / 3.0) if in_burst else (u[0] < p_start)
        n = noise.next().copy()
        if in_burst:
            assert got == {}
            lost += 1
            continue
        if u[1] < 0.02:
            gross = gaps.standard_normal(3)
            n[:2] += 0.05 * gross[:2]
            n[2] += 0.1 * gross[2]
            outliers += 1
        expected = n + past[0]
        expected[2] = compose_yaw(past[0][2], n[2])
        assert np.array_equal(np.concatenate([got["pose"], got["velocity"]]), expected)
    assert mocap.dropped == lost > 50 and outliers > 20 and mocap.frames == len(states)


def _states(n, seed=1):
    """True states that cross the angle's wrap and leave [-pi, pi) (an unwrapped heading)."""
    x = np.random.default_rng(seed).normal(size=(n, 7)) * [1, 1, 3, 0.1, 0.1, 0.1, 10]
    x[::7, 2] = math.pi - 1e-5
    x[3::7, 2] = -math.pi
    x[5::11, 2] = 7.0 + x[5::11, 2]
    return x


def test_the_suites_one_call_frame_is_the_per_sensor_path_bit_for_bit():
    # the ideal mocap + encoder frame runs in one compiled call: y and every channel
    # must be what Mocap.measure and Encoder.measure give on the same streams, across
    # noise blocks (256 samples) and the angle's wrap, each y a new array
    config = SensorConfig(sigma_angle=0.5)  # large angle noise: many frames wrap
    suite = Sensors(config, RandomStreams(3))
    assert suite._frames is not None  # the fast path is the one under test
    streams = RandomStreams(3)
    mocap, encoder = Mocap(config, streams.generator("mocap")), Encoder(config, streams.generator("encoder"))
    last = None
    for k, x in enumerate(_states(700)):
        got = suite.measure(0.01 * k, x)
        expected = {**mocap.measure(0.01 * k, x), **encoder.measure(0.01 * k, x)}
        assert got.t == 0.01 * k and got.channels is not None and list(got.channels) == list(expected)
        for name, value in expected.items():
            assert got.channels[name].tobytes() == value.tobytes(), (k, name)
        assert got.y.tobytes() == np.concatenate(list(expected.values())).tobytes()
        assert -math.pi <= got.y[2] < math.pi
        assert last is None or not np.shares_memory(last.y, got.y)  # a handed-out y is never written again
        last = got
    with pytest.raises(ValueError, match="true state x"):
        Sensors(config, RandomStreams(3)).measure(0.0, np.zeros(5))


def test_the_suites_one_call_frame_with_mocap_effects_is_the_per_sensor_path_bit_for_bit():
    # a drawn reality's latency ring, dropout bursts and outliers in the compiled frame:
    # y, the fresh channels (a lost frame has the wheel speed only, the mocap's entries
    # held) and the counters must be what Mocap.measure and Encoder.measure give on the
    # same streams, across noise and uniform blocks and outliers' normals between
    from flatfloor.sim.reality.draw import MocapEffects

    config = SensorConfig(sigma_angle=0.5)
    effects = MocapEffects(latency=0.03, dropout_rate=0.05, dropout_burst=3.0, outlier_rate=0.03,
                           outlier_position=0.05, outlier_angle=0.1)
    suite = Sensors(config, RandomStreams(5), mocap_effects=effects)
    assert suite._frames is not None  # the fast path is the one under test
    streams = RandomStreams(5)
    mocap = Mocap(config, streams.generator("mocap"), effects, streams.generator("mocap_gaps"))
    encoder = Encoder(config, streams.generator("encoder"))
    held = np.zeros(7)
    last = None
    for k, x in enumerate(_states(1500)):
        got = suite.measure(0.01 * k, x)
        expected = {**mocap.measure(0.01 * k, x), **encoder.measure(0.01 * k, x)}
        assert got.channels is not None and list(got.channels) == list(expected), k
        for name, value in expected.items():
            assert got.channels[name].tobytes() == value.tobytes(), (k, name)
        if "pose" in expected:
            held = np.concatenate([expected["pose"], expected["velocity"], expected["wheel_speed"]])
        else:
            held[6:] = expected["wheel_speed"]
        assert got.y.tobytes() == held.tobytes(), k
        assert last is None or not np.shares_memory(last.y, got.y)
        last = got
    ours = suite.sensors["mocap"]
    assert ours.frames == mocap.frames == 1500 and ours.dropped == mocap.dropped > 30


def test_add_noise_is_the_python_formula_bit_for_bit():
    from flatfloor.sim.sensors.frame import add_noise

    states = _states(3000, seed=2)
    noise = np.random.default_rng(3).normal(size=(3000, 7)) * [1e-3, 1e-3, 2.0, 5e-3, 5e-3, 5e-3, 0.05]
    for x, n in zip(states, noise):
        for width in (6, 7):
            got = n[:width].copy()
            add_noise(got, x)
            expected = n[:width] + x[:width]
            expected[2] = compose_yaw(float(x[2]), float(n[2]))
            assert got.tobytes() == expected.tobytes()


def test_claimed_noise_blocks_keep_the_stream_order():
    # claim() hands out the rest of a block; next() then starts the following block:
    # every per-sample draw is handed out once, in order
    scale = np.array([1.0, 2.0])
    blocks = NormalBlocks(np.random.default_rng(4), scale, block=8)
    reference = np.random.default_rng(4).standard_normal((24, 2)) * scale
    assert blocks.unread == 0
    first = [blocks.next() for _ in range(3)]
    assert blocks.unread == 5
    rest = blocks.claim()
    assert rest.shape == (5, 2) and blocks.unread == 0
    whole = blocks.claim()  # none left: a new block, whole
    after = blocks.next()
    assert np.array_equal(np.vstack([*first, rest, whole, after]), reference[:17])
    assert blocks.unread == 7


def test_a_suite_sensor_sampled_on_its_own_takes_the_next_unclaimed_draw():
    # the suite claims its mocap's and encoder's noise a block at a time; sampling the
    # mocap directly in between takes the first draw after the claimed block, and the
    # suite goes on with no draw used twice or skipped (one sensor at a time once the
    # two sensors' blocks are out of step)
    config = SensorConfig()
    suite = Sensors(config, RandomStreams(5))
    draws = RandomStreams(5)
    mocap_noise = draws.generator("mocap").standard_normal((600, 6)) * config.sigmas[:6]
    wheel_noise = draws.generator("encoder").standard_normal(600) * config.sigma_wheel
    x = np.array([0.5, -1.0, 0.2, 0.01, 0.02, 0.003, 4.0])
    got = []
    for k in range(520):
        got.append(suite.measure(0.01 * k, x).y)
        if k == 100:
            direct = suite.sensors["mocap"].measure(0.0, x)
            assert np.array_equal(direct["velocity"], mocap_noise[256, 3:] + x[3:6])
    got = np.array(got)
    order = [*range(256), *range(257, 521)]  # the suite's mocap draws: all but the one taken directly
    assert np.array_equal(got[:, 3:6], mocap_noise[order, 3:] + x[3:6])
    assert np.array_equal(got[:, :2], mocap_noise[order, :2] + x[:2])
    assert np.array_equal(got[:, 6], wheel_noise[:520] + x[6])


@pytest.mark.parametrize("imu_rate", [None, 50.0, 25.0])
def test_the_imu_reports_at_the_calls_the_config_says(imu_rate):
    # SensorConfig.imu_reports_at is what the ROS observer node waits for: it must be
    # exactly the calls at which the suite's measurement carries IMU channels.
    cfg = SensorConfig.from_dict({"rate_hz": 100.0, "imu": {"enabled": True, "rate_hz": imu_rate}})
    suite = Sensors(cfg, np.random.default_rng(2))
    x = np.zeros(7)
    for call in range(13):
        x[3] = 0.01 * call
        meas = suite.measure(0.01 * call, x)
        assert meas.fresh("gyro") == meas.fresh("accel") == cfg.imu_reports_at(call), call
    assert not SensorConfig.from_dict({"rate_hz": 100.0}).imu_reports_at(4)
