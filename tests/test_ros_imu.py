"""The IMU's samples in the run folder, in the bag and over ROS 2 nodes.

- the series keep ``imu_gyro`` and ``imu_accel`` (NaN where the IMU did not sample),
  only when the IMU is enabled, and ``read_run`` gives them back;
- ``sensor_msgs/Imu`` (topic ``imu``): the batch serializer writes rosbags' bytes, and
  rosbags and ``mcap-ros2-support`` decode the bag's messages to the series' values;
- a lockstep run over nodes with the IMU fused (at the mocap's rate and at half of it)
  is the in-process run, bit for bit; ``observer.use_imu`` without an IMU is refused.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict

import numpy as np
import pytest
import yaml

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")
mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")

from flatfloor.cli import main  # noqa: E402
from flatfloor.core.errors import ConfigError  # noqa: E402
from flatfloor.core.messages import Measurement  # noqa: E402
from flatfloor.experiments import resolve_config, run_experiment  # noqa: E402
from flatfloor.io.runfolder import read_run  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros import codec  # noqa: E402
from flatfloor.ros.dds import RosSettings  # noqa: E402
from flatfloor.ros.interfaces import TOPICS, resolve_name, run_topics, topic  # noqa: E402
from flatfloor.ros.runner import DETERMINISTIC_METRICS  # noqa: E402
from flatfloor.ros.typestore import typestore  # noqa: E402
from flatfloor.sim.sensors import SensorConfig  # noqa: E402

DOMAIN = 170 + (os.getpid() % 20) * 3  # 170..229: apart from the other node tests' domains (30..167)
IMU = {"sensors": {"imu": {"enabled": True}}, "observer": {"use_imu": True}}


def _scenario(seed: int = 4) -> dict:
    """The first 5 s segment of the paper's circle."""
    return {"waypoints": circle().to_dict()["waypoints"][:2], "scenario": "arc", "seed": seed}


def _read_bag(path) -> dict[str, list[tuple[int, bytes]]]:
    out = defaultdict(list)
    with open(path, "rb") as fh:
        for _, channel, message in mcap_reader.make_reader(fh).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, bytes(message.data)))
    return out


def _channels(path) -> set[str]:
    with open(path, "rb") as fh:
        return {c.topic for c in mcap_reader.make_reader(fh).get_summary().channels.values()}


@pytest.fixture(scope="module")
def imu_run(tmp_path_factory):
    """An in-process run with the IMU at half the mocap's rate, fused."""
    out = tmp_path_factory.mktemp("imu") / "run"
    overrides = {"sensors": {"imu": {"enabled": True, "rate_hz": 50.0}}, "observer": {"use_imu": True}}
    result = run_experiment(resolve_config(_scenario(), overrides=overrides), out, figures=False)
    return out, result


# ---------------------------------------------------------------------- messages
def test_imu_message_carries_the_channels_and_rep145_covariances():
    sensors = SensorConfig.from_dict({"rate_hz": 100.0, "imu": {"enabled": True, "rate_hz": 50.0}})
    gyro_var, accel_var = codec.imu_variances(sensors)
    assert gyro_var == pytest.approx(sensors.imu.gyro_sigma**2 * 50.0)
    assert accel_var == pytest.approx(sensors.imu.accel_sigma**2 * 50.0)
    store = typestore()
    msg = codec.imu_message(0.125, np.array([-0.5, 0.25]), 3_000_000_007, (gyro_var, accel_var))
    wire = store.deserialize_cdr(store.serialize_cdr(msg, "sensor_msgs/msg/Imu"), "sensor_msgs/msg/Imu")
    assert wire.header.frame_id == codec.BODY_FRAME and codec.stamp_ns(wire.header.stamp) == 3_000_000_007
    assert wire.orientation_covariance[0] == -1.0  # REP 145: no orientation
    assert wire.angular_velocity_covariance[8] == gyro_var and np.count_nonzero(wire.angular_velocity_covariance) == 1
    cov = wire.linear_acceleration_covariance
    assert cov[0] == cov[4] == accel_var and np.count_nonzero(cov) == 2
    channels = codec.imu_from(wire)
    assert channels["gyro"].tolist() == [0.125] and channels["accel"].tolist() == [-0.5, 0.25]
    # a tick where the IMU sampled: every fresh channel listed, as the suite lists them
    y = np.arange(7.0)
    pose, twist, joint = codec.measurement_messages(Measurement(3.0, y), 3_000_000_007)
    meas = codec.measurement_from(pose, twist, joint, 3.0, wire)
    assert set(meas.channels) == {"pose", "velocity", "wheel_speed", "gyro", "accel"}
    assert np.array_equal(meas.y, y) and meas.channels["gyro"].tolist() == [0.125]
    assert codec.measurement_from(pose, twist, joint, 3.0).channels is None  # without: as before


def test_imu_payloads_are_rosbags_bytes():
    rng = np.random.default_rng(1)
    gyro, accel = rng.standard_normal(5), rng.standard_normal((5, 2))
    ns = np.array([0, 7, 1_000_000_000, 1_999_999_999, 12_345_678_901_234])
    variances = (1e-5, 3e-4)
    batch = codec.imu_payloads(gyro, accel, ns, variances)
    store = typestore()
    for k in range(5):
        one = codec.imu_message(gyro[k], accel[k], int(ns[k]), variances)
        assert batch[k].tobytes() == bytes(store.serialize_cdr(one, "sensor_msgs/msg/Imu")), k


# ---------------------------------------------------------------------- run folder, bag
def test_run_folder_keeps_the_imu_samples_where_the_imu_sampled(imu_run):
    out, result = imu_run
    run = read_run(out)
    s = run.series
    n = len(s["t"])
    assert s["imu_gyro"].shape == (n,) and s["imu_accel"].shape == (n, 2)
    sampled = np.isfinite(s["imu_gyro"])
    # 50 Hz of a 100 Hz suite: rows 2, 4, ... (row 0 has no increment yet); NaN elsewhere
    assert np.array_equal(np.flatnonzero(sampled), np.arange(2, n, 2))
    assert np.array_equal(np.isfinite(s["imu_accel"]).all(axis=1), sampled)
    assert not np.isfinite(s["imu_accel"][~sampled]).any()
    for key in ("imu_gyro", "imu_accel"):
        assert np.array_equal(s[key], result.loop.series[key], equal_nan=True), key
    # the gyro is the yaw rate plus bias and noise (0.1 deg/s bias sigma, ~0.1 deg/s noise at 50 Hz)
    rate = s["x_true"][sampled, 5]
    assert np.max(np.abs(s["imu_gyro"][sampled] - rate)) < np.radians(1.0)
    assert np.std(s["imu_gyro"][sampled] - rate) > 0


def test_a_run_without_the_imu_keeps_its_series_and_bag_topics(tmp_path):
    out = tmp_path / "run"
    run_experiment(resolve_config(_scenario()), out, figures=False)
    with np.load(out / "timeseries.npz") as z:
        assert not [k for k in z.files if k.startswith("imu")]
    assert _channels(out / "bag" / "bag.mcap") == {resolve_name(s.name) for s in run_topics(imu=False)}
    assert {resolve_name(s.name) for s in TOPICS} - _channels(out / "bag" / "bag.mcap") == {"/imu"}


def test_bag_has_the_imu_samples_that_rosbags_and_mcap_ros2_decode(imu_run):
    out, _ = imu_run
    s = read_run(out).series
    sampled = np.isfinite(s["imu_gyro"])
    gyro_var, accel_var = codec.imu_variances(SensorConfig.from_dict(read_run(out).config["sensors"]))
    store = typestore()
    decoder = mcap_ros2_decoder.DecoderFactory()
    epoch = json.loads((out / "metrics.json").read_text())["started_unix_ns"]
    got_rosbags, got_mcap, times = [], [], []
    with open(out / "bag" / "bag.mcap", "rb") as fh:
        for schema, channel, message in mcap_reader.make_reader(fh).iter_messages(topics=["/imu"]):
            assert schema.name == topic("imu").msgtype == "sensor_msgs/msg/Imu"
            a = store.deserialize_cdr(message.data, "sensor_msgs/msg/Imu")
            b = decoder.decoder_for(channel.message_encoding, schema)(message.data)
            got_rosbags.append([a.angular_velocity.z, a.linear_acceleration.x, a.linear_acceleration.y])
            got_mcap.append([b.angular_velocity.z, b.linear_acceleration.x, b.linear_acceleration.y])
            assert b.header.frame_id == "base_link" and b.orientation_covariance[0] == -1.0
            assert b.angular_velocity_covariance[8] == gyro_var and b.linear_acceleration_covariance[4] == accel_var
            times.append(message.log_time - epoch)
    want = np.column_stack([s["imu_gyro"][sampled], s["imu_accel"][sampled]])
    assert np.array_equal(np.array(got_rosbags), want) and np.array_equal(np.array(got_mcap), want)
    assert np.array_equal(np.array(times), np.rint(s["t"][sampled] * 1e9).astype(np.int64))


# ---------------------------------------------------------------------- nodes
def test_observer_node_with_use_imu_but_no_imu_is_refused():
    from flatfloor.ros.nodes.observer import ObserverNode

    config = resolve_config(_scenario(), overrides={"observer": {"use_imu": True}})
    with pytest.raises(ConfigError, match="observer.use_imu needs an IMU"):
        ObserverNode(config, RosSettings(domain_id=DOMAIN + 2))


@pytest.mark.parametrize("imu_rate, offset", [(None, 0), (50.0, 1)], ids=["imu-at-mocap-rate", "imu-at-half-rate"])
def test_lockstep_run_over_nodes_with_the_imu_is_the_in_process_run(tmp_path, capsys, imu_rate, offset):
    scenario = tmp_path / "arc.yaml"
    scenario.write_text(yaml.safe_dump(_scenario()))
    epoch = 1_700_000_000_000_000_000  # one bag epoch for both, so that their record times compare
    items = ["sensors.imu.enabled=true", "observer.use_imu=true", f"bag.epoch={epoch}"]
    if imu_rate is not None:
        items.append(f"sensors.imu.rate_hz={imu_rate}")
    sets = [arg for item in items for arg in ("--set", item)]
    assert main(["run", str(scenario), "--out", str(tmp_path / "inproc"), "--no-figures", *sets]) == 0
    code = main(["run", str(scenario), "--nodes", "--out", str(tmp_path / "nodes"), "--domain-id",
                 str(DOMAIN + offset), "--no-figures", "--startup-timeout", "600", *sets])
    assert code == 0, capsys.readouterr().err
    with np.load(tmp_path / "inproc" / "timeseries.npz") as a, np.load(tmp_path / "nodes" / "timeseries.npz") as b:
        assert set(a.files) == set(b.files) and {"imu_gyro", "imu_accel"} <= set(a.files)
        for key in a.files:
            assert np.array_equal(a[key], b[key], equal_nan=True), key
        every = 1 if imu_rate is None else 2
        assert np.array_equal(np.flatnonzero(np.isfinite(a["imu_gyro"])), np.arange(every, len(a["t"]), every))
        assert np.all(np.isfinite(b["x_est"]))
    reference = json.loads((tmp_path / "inproc" / "metrics.json").read_text())
    nodes = json.loads((tmp_path / "nodes" / "metrics.json").read_text())
    for key in DETERMINISTIC_METRICS:
        assert nodes[key] == reference[key], key
    a, b = _read_bag(tmp_path / "inproc" / "bag" / "bag.mcap"), _read_bag(tmp_path / "nodes" / "bag" / "bag.mcap")
    assert a["/imu"] == b["/imu"] and len(a["/imu"]) == int(np.isfinite(np.load(
        tmp_path / "inproc" / "timeseries.npz")["imu_gyro"]).sum())  # off the wire = from the series, byte for byte
    for name in ("/pose", "/twist", "/joint_states", "/ground_truth/odom", "/control", "/thrusters_command"):
        assert a[name] == b[name], name
