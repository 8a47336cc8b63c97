"""The bag's messages packed a topic at a time (flatfloor.ros.cdr_batch) are, byte for
byte, what rosbags' serializer writes for the same messages made one by one by
flatfloor.ros.codec: every message type of a run's series, on random rows with the
awkward values (NaN, angles past +-pi, negative stamps' neighbours, booleans)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rosbags")

from flatfloor.core.messages import Estimate, Measurement, ValveCommand  # noqa: E402
from flatfloor.ros import codec  # noqa: E402
from flatfloor.ros.cdr_batch import layout  # noqa: E402
from flatfloor.ros.typestore import typestore  # noqa: E402

N = 300


@pytest.fixture(scope="module")
def rows():
    rng = np.random.default_rng(11)
    x = rng.normal(size=(N, 7)) * [2.0, 2.0, 3.0, 0.1, 0.1, 0.2, 50.0]
    x[:5, 2] = [math.pi, -math.pi, 7.0, -12.5, 0.0]  # the wrap's edges and beyond
    x[5, :] = np.nan  # a lost mocap frame: NaN through
    ns = np.sort(rng.integers(0, 400 * 10**9, size=N))
    ns[:3] = [0, 999_999_999, 10**9]
    return x, ns


def _serialized(messages, msgtype):
    store = typestore()
    return np.array([np.frombuffer(bytes(store.serialize_cdr(m, msgtype)), dtype=np.uint8) for m in messages])


def test_clock_and_measurement_payloads_equal_rosbags_bytes(rows):
    x, ns = rows
    assert np.array_equal(codec.clock_payloads(ns),
                          _serialized([codec.clock(int(k)) for k in ns], "rosgraph_msgs/msg/Clock"))
    singles = [codec.measurement_messages(Measurement(0.0, x[i]), int(ns[i])) for i in range(N)]
    packed = codec.measurement_payloads(x, ns)
    types = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TwistStamped", "sensor_msgs/msg/JointState")
    for k, msgtype in enumerate(types):
        want = _serialized([m[k] for m in singles], msgtype)
        assert want.shape == packed[k].shape, msgtype
        assert np.array_equal(packed[k], want), msgtype


def test_odometry_wrench_and_estimate_payloads_equal_rosbags_bytes(rows):
    x, ns = rows
    packed = codec.odometry_payloads(x, ns)
    want = _serialized([codec.odometry(x[i], int(ns[i])) for i in range(N)], "nav_msgs/msg/Odometry")
    finite = np.all(np.isfinite(x), axis=1)
    assert np.array_equal(packed[finite], want[finite])
    # a NaN state: NaN in the same fields (the NaN's sign bit from the body-frame rotation may differ)
    store = typestore()
    for i in np.flatnonzero(~finite):
        got, ref = (store.deserialize_cdr(bytes(p[i]), "nav_msgs/msg/Odometry").twist.twist.linear for p in (packed, want))
        assert math.isnan(got.x) and math.isnan(got.y) and math.isnan(ref.x) and math.isnan(ref.y)
    w = x[:, :3] * 0.01
    assert np.array_equal(codec.floor_wrench_payloads(w, ns),
                          _serialized([codec.floor_wrench(w[i], int(ns[i])) for i in range(N)],
                                      "geometry_msgs/msg/WrenchStamped"))
    d = x[:, 3:6]
    no_cov = np.zeros((7, 7))
    want = [codec.estimate_message(Estimate(0.0, x[i], no_cov, d[i]), int(ns[i])) for i in range(N)]
    assert np.array_equal(codec.estimate_payloads(x, d, ns), _serialized(want, "flatfloor_msgs/msg/Estimate"))


@pytest.mark.parametrize("n_thrusters", [1, 8, 13])
def test_command_payloads_equal_rosbags_bytes(rows, n_thrusters):
    x, ns = rows
    rng = np.random.default_rng(n_thrusters)
    u = rng.normal(size=(N, 1 + n_thrusters))
    valves = rng.random((N, n_thrusters)) < 0.3
    tau = u[:, 0] * 0.1
    assert np.array_equal(codec.control_payloads(u, ns),
                          _serialized([codec.control_message(u[i], int(ns[i])) for i in range(N)],
                                      "flatfloor_msgs/msg/ContinuousCommand"))
    packed = codec.command_payloads(valves, tau, ns)
    singles = [codec.command_messages(ValveCommand(valves[i], float(tau[i])), int(ns[i])) for i in range(N)]
    assert np.array_equal(packed[0], _serialized([m[0] for m in singles], "flatfloor_msgs/msg/ThrusterCommand"))
    assert np.array_equal(packed[1], _serialized([m[1] for m in singles], "geometry_msgs/msg/WrenchStamped"))


def test_layout_finds_every_number_and_refuses_unknown_fields():
    lay = layout("nav_msgs/msg/Odometry", codec.odometry(np.zeros(7), 0))
    assert lay.fields["pose.covariance"][1:] == ("<f8", 36)
    assert lay.fields["header.stamp.sec"] == (4, "<i4", 1)  # right after the encapsulation header
    # the string frame ids push the doubles to 8-byte alignment (counted after the header)
    assert all((offset - 4) % np.dtype(dtype).itemsize == 0 for offset, dtype, _ in lay.fields.values())
    with pytest.raises(KeyError, match="no numeric field"):
        lay.pack(2, {"pose.pose.position.q": np.zeros(2)})
