"""ROS 2 messages, names and settings: every DDS type matches its ROS 2 definition,
every conversion of flatfloor's messages is exact, topics and the DDS config follow
ROS 2's conventions and stay on loopback."""

from __future__ import annotations

import math
import typing

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl import types as idl  # noqa: E402
from cyclonedds.idl._type_normalize import get_extended_type_hints  # noqa: E402
from rosbags.typesys.base import Nodetype  # noqa: E402

from flatfloor import ConfigError  # noqa: E402
from flatfloor.core.messages import (  # noqa: E402
    Estimate,
    Measurement,  # noqa: E402
    ValveCommand,
)
from flatfloor.core.trajectory import Trajectory  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros import codec  # noqa: E402
from flatfloor.ros.dds import RosSettings, cyclonedds_xml  # noqa: E402
from flatfloor.ros.interfaces import TOPICS, dds_topic_name, topic  # noqa: E402
from flatfloor.ros.launch import LaunchSpec  # noqa: E402
from flatfloor.ros.msgs import IDL_TYPES, SERVICE_HEADER_FIELDS  # noqa: E402
from flatfloor.ros.nodes.planner import _split_header, encode_request  # noqa: E402
from flatfloor.ros.nodes.recorder import cdr_stamp_ns  # noqa: E402
from flatfloor.ros.typestore import CUSTOM_TYPES, msgtype_to_dds, store_name, typestore  # noqa: E402

STORE = typestore()
_PRIMITIVES = {idl.int32: "int32", idl.uint32: "uint32", idl.int64: "int64", idl.uint64: "uint64",
               idl.uint8: "uint8", idl.float64: "float64", bool: "bool", str: "string"}
_ROS_NAMES = {cls: name for name, cls in IDL_TYPES.items()}


def _describe_idl(annotation):
    """A cyclonedds field annotation in rosbags' (Nodetype, details) terms."""
    if annotation in _PRIMITIVES:
        return (Nodetype.BASE, (_PRIMITIVES[annotation], 0))
    if isinstance(annotation, type) and issubclass(annotation, IdlStruct):
        return (Nodetype.NAME, _ROS_NAMES[annotation])
    if isinstance(annotation, idl.typedef):  # pragma: no cover - not used by our types
        return _describe_idl(annotation.subtype)
    if isinstance(annotation, idl.sequence):
        return (Nodetype.SEQUENCE, (_describe_idl(annotation.subtype), 0))
    if isinstance(annotation, idl.array):
        return (Nodetype.ARRAY, (_describe_idl(annotation.subtype), annotation.length))
    raise AssertionError(f"unexpected annotation {annotation!r}")


def _ros_fields(msgtype: str):
    """rosbags' fields, with nested type names normalised to package/msg/Name."""
    return [(name, desc) for name, desc in STORE.fielddefs[store_name(msgtype)][1]]


@pytest.mark.parametrize("msgtype", sorted(IDL_TYPES))
def test_every_dds_type_has_ros2s_type_name_and_field_layout(msgtype):
    cls = IDL_TYPES[msgtype]
    assert cls.__idl_typename__.replace(".", "::") == msgtype_to_dds(msgtype)
    hints = get_extended_type_hints(cls)
    ours = [(name, _describe_idl(ann)) for name, ann in hints.items()]
    if "/srv/" in msgtype:  # rmw_cyclonedds_cpp's request header comes first
        assert [name for name, _ in ours[:2]] == list(SERVICE_HEADER_FIELDS)
        ours = ours[2:]
    assert ours == _ros_fields(msgtype)


def _sample(msgtype: str, seed: int):
    """A rosbags message of ``msgtype`` with non-trivial values in every field."""
    rng = np.random.default_rng(seed)
    cls = STORE.types[msgtype]

    def value(desc):
        kind, detail = desc
        if kind == Nodetype.BASE:
            base = detail[0]
            if base == "string":
                return "frame_" + str(int(rng.integers(0, 1000)))
            if base == "bool":
                return bool(rng.integers(0, 2))
            if base == "float64":
                return float(rng.normal())
            if base.startswith("uint"):
                return int(rng.integers(0, 2**31 if base != "uint8" else 255))
            return int(rng.integers(-(2**30), 2**30))
        if kind == Nodetype.NAME:
            return _sample(detail, int(rng.integers(0, 10**6)))
        inner, length = detail
        n = length if kind == Nodetype.ARRAY else int(rng.integers(1, 5))
        if inner[0] == Nodetype.BASE and inner[1][0] == "float64":
            return rng.normal(size=n)
        if inner[0] == Nodetype.BASE and inner[1][0] == "bool":
            return rng.integers(0, 2, size=n).astype(bool)
        if inner[0] == Nodetype.BASE and inner[1][0] == "uint8":
            return rng.integers(0, 255, size=n).astype(np.uint8)
        return [value(inner) for _ in range(n)]

    return cls(*[value(desc) for _, desc in _ros_fields(msgtype)])


def _to_idl(msg, cls):
    """The rosbags message ``msg`` as an instance of the Cyclone type ``cls``."""
    hints = get_extended_type_hints(cls)
    values = []
    for name, ann in hints.items():
        if name in SERVICE_HEADER_FIELDS:
            values.append(0)
            continue
        v = getattr(msg, name)
        if isinstance(ann, type) and issubclass(ann, IdlStruct):
            v = _to_idl(v, ann)
        elif isinstance(ann, (idl.sequence, idl.array)):
            sub = ann.subtype
            if isinstance(sub, type) and issubclass(sub, IdlStruct):
                v = [_to_idl(e, sub) for e in v]
            else:
                v = [e.item() if hasattr(e, "item") else e for e in v]
        values.append(v)
    return cls(*values)


@pytest.mark.parametrize("msgtype", sorted(t for t in IDL_TYPES if "/srv/" not in t))
def test_every_type_serialises_to_the_same_bytes_with_cyclone_and_rosbags(msgtype):
    msg = _sample(msgtype, seed=len(msgtype))
    ros_bytes = bytes(STORE.serialize_cdr(msg, msgtype))
    cyclone_bytes = _to_idl(msg, IDL_TYPES[msgtype]).serialize()
    assert ros_bytes[:4] == b"\x00\x01\x00\x00"  # CDR little endian, XCDR1, as ROS 2 sends it
    assert cyclone_bytes.rstrip(b"\0") == ros_bytes.rstrip(b"\0")
    back = IDL_TYPES[msgtype].deserialize(ros_bytes)
    assert back == _to_idl(msg, IDL_TYPES[msgtype])
    again = STORE.deserialize_cdr(cyclone_bytes, msgtype)
    assert bytes(STORE.serialize_cdr(again, msgtype)) == ros_bytes


def test_service_samples_carry_rmw_cyclonedds_request_header():
    wp = circle(n_states=4)
    data = encode_request(wp, client=0x1234_5678_9ABC_DEF0, sequence=7)
    client, sequence, body = _split_header(data)
    assert (client, sequence) == (0x1234_5678_9ABC_DEF0, 7)
    req = STORE.deserialize_cdr(body, store_name("flatfloor_msgs/srv/PlanTrajectory_Request"))
    assert np.array_equal(req.times, wp.times) and np.array_equal(np.reshape(req.states, (-1, 7)), wp.states)
    idl_req = IDL_TYPES["flatfloor_msgs/srv/PlanTrajectory_Request"].deserialize(data)
    assert idl_req.client_guid == 0x1234_5678_9ABC_DEF0 and idl_req.sequence_number == 7
    assert idl_req.name == wp.name


def test_custom_types_come_from_the_shipped_msg_files():
    for name in CUSTOM_TYPES:
        assert store_name(name) in STORE.types
    msgdef, _ = STORE.generate_msgdef("flatfloor_msgs/msg/Estimate", ros_version=2)
    assert "float64[7] state" in msgdef and "std_msgs/Header header" in msgdef
    assert STORE.hash_rihs01("flatfloor_msgs/msg/ThrusterCommand").startswith("RIHS01_")


# ---------------------------------------------------------------------- exact conversions
def test_measured_yaw_goes_through_the_quaternion_bit_for_bit():
    rng = np.random.default_rng(1)
    # angles as the sensors produce them: wrapped by (a + pi) % 2 pi - pi
    angles = (rng.uniform(-50, 50, 20000) + math.pi) % (2 * math.pi) - math.pi
    angles = np.concatenate([angles, [0.0, -math.pi, math.pi / 2, -math.pi / 2]])
    for a in angles:
        z, w = codec.yaw_to_quaternion(float(a))
        assert codec.quaternion_to_yaw(z, w) == a
        assert abs(z * z + w * w - 1.0) < 1e-15


def test_measurement_round_trips_exactly_through_pose_twist_and_joint_state():
    rng = np.random.default_rng(2)
    for k in range(200):
        y = rng.normal(size=7)
        y[2] = (y[2] * 3 + math.pi) % (2 * math.pi) - math.pi
        t = 0.01 * k
        msgs = codec.measurement_messages(Measurement(t, y), round(t * 1e9))
        wire = [STORE.deserialize_cdr(STORE.serialize_cdr(m, m.__msgtype__), m.__msgtype__) for m in msgs]
        back = codec.measurement_from(*wire, t)
        assert np.array_equal(back.y, y) and back.t == t


def test_estimate_control_command_and_trajectory_round_trip_exactly():
    rng = np.random.default_rng(3)
    est = Estimate(1.5, rng.normal(size=7), rng.normal(size=(7, 7)), rng.normal(size=3))
    m = codec.estimate_message(est, 1_500_000_000)
    back = codec.estimate_from(STORE.deserialize_cdr(STORE.serialize_cdr(m, m.__msgtype__), m.__msgtype__), 1.5)
    assert np.array_equal(back.x, est.x) and np.array_equal(back.covariance, est.covariance)
    assert np.array_equal(back.disturbance, est.disturbance)
    u = rng.normal(size=9)
    c = codec.control_message(u, 7)
    wire = STORE.deserialize_cdr(STORE.serialize_cdr(c, c.__msgtype__), c.__msgtype__)
    assert np.array_equal(codec.control_from(wire), u)
    cmd = ValveCommand(rng.integers(0, 2, 8).astype(bool), 0.123)
    v, w = codec.command_messages(cmd, 7)
    v, w = (STORE.deserialize_cdr(STORE.serialize_cdr(x, x.__msgtype__), x.__msgtype__) for x in (v, w))
    back = codec.command_from(v, w)
    assert np.array_equal(back.valves, cmd.valves) and back.tau == cmd.tau
    t = np.array([0.0, 0.5, 1.0, 1.0, 2.0])
    traj = Trajectory(t, rng.normal(size=(5, 7)), rng.normal(size=(5, 9)), rng.normal(size=(5, 7)))
    tm = codec.trajectory_message(traj, 0, "x")
    back = codec.trajectory_from(STORE.deserialize_cdr(STORE.serialize_cdr(tm, tm.__msgtype__), tm.__msgtype__))
    for name in ("t", "x", "u", "xdot"):
        assert np.array_equal(getattr(back, name), getattr(traj, name))


def test_an_estimate_carries_a_safe_stop_exactly_and_refuses_a_malformed_one():
    rng = np.random.default_rng(4)
    est = Estimate(2.0, rng.normal(size=7), np.eye(7), np.zeros(3))
    stop = {"t_start": 6.52, "t_end": 8.52, "x_start": [float(v) for v in rng.normal(size=7)], "reason": "why"}
    m = codec.estimate_message(est, 2_000_000_000, None, stop)
    wire = STORE.deserialize_cdr(STORE.serialize_cdr(m, m.__msgtype__), m.__msgtype__)
    assert codec.safe_stop_from(wire) == {k: stop[k] for k in ("t_start", "t_end", "x_start")}
    plain = codec.estimate_message(est, 2_000_000_000)
    assert codec.safe_stop_from(STORE.deserialize_cdr(STORE.serialize_cdr(plain, m.__msgtype__), m.__msgtype__)) is None
    wire.safe_stop = np.array([6.52, 8.52])
    with pytest.raises(ValueError, match="Estimate.safe_stop must be empty or"):
        codec.safe_stop_from(wire)


def test_malformed_plan_message_is_refused_by_field():
    traj = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 7)), np.zeros((2, 9)), np.zeros((2, 7)))
    msg = codec.trajectory_message(traj, 0)
    msg.u = np.zeros(5)
    with pytest.raises(ValueError, match="'u' has 5 values, expected 18"):
        codec.trajectory_from(msg)


def test_sim_clock_stamps_name_ticks_exactly():
    clock = codec.SimClock(t0=2.5, dt=1e-3)
    for tick in (0, 1, 999, 123456):
        assert clock.tick(clock.ns(tick)) == tick
        assert clock.time(tick) == 2.5 + tick * 1e-3
    assert clock.tick(clock.ns(10) + 1) is None
    t = codec.stamp(-1_500_000_000)
    assert (t.sec, t.nanosec) == (-2, 500_000_000) and codec.stamp_ns(t) == -1_500_000_000
    with pytest.raises(ValueError, match="plant.dt"):
        codec.SimClock(0.0, 1e-10 / 3)


def test_recorder_reads_the_stamp_of_every_topic_type_without_parsing():
    for spec in TOPICS:
        msg = _sample(spec.msgtype, seed=5)
        owner = msg.header if hasattr(msg, "header") else msg
        stamp_field = getattr(owner, "stamp", None) or msg.clock
        data = bytes(STORE.serialize_cdr(msg, spec.msgtype))
        assert cdr_stamp_ns(data) == codec.stamp_ns(stamp_field), spec.key


# ---------------------------------------------------------------------- names, config
def test_topics_use_ros2_names_and_the_labs_names():
    assert dds_topic_name("pose") == "rt/pose"
    assert dds_topic_name("/clock", "/lab") == "rt/clock"
    assert dds_topic_name("wrench/reaction_wheel", "lab/") == "rt/lab/wrench/reaction_wheel"
    names = {spec.name for spec in TOPICS}
    assert {"pose", "thrusters_command", "wrench/reaction_wheel", "planned_trajectory", "/clock", "/rosout"} <= names
    assert topic("planned_trajectory").qos == "latched"
    assert all(spec.msgtype in STORE.types and spec.msgtype in IDL_TYPES for spec in TOPICS)
    with pytest.raises(ConfigError, match="unknown topic 'posse'"):
        topic("posse")


def test_generated_dds_config_stays_on_loopback_unless_an_interface_is_named():
    xml = cyclonedds_xml(RosSettings())
    assert '<NetworkInterface address="127.0.0.1"/>' in xml
    assert "<AllowMulticast>false</AllowMulticast>" in xml and '<Peer address="127.0.0.1"/>' in xml
    xml = cyclonedds_xml(RosSettings(interface="eth0"))
    assert '<NetworkInterface name="eth0"/>' in xml and "127.0.0.1" not in xml
    assert '<NetworkInterface address="10.0.0.5"/>' in cyclonedds_xml(RosSettings(interface="10.0.0.5"))


@pytest.mark.parametrize("data, match", [
    ({"domain_id": 300}, "ros.domain_id must be an integer in 0..232"),
    ({"mode": "fast"}, r"ros.mode must be one of \('lockstep', 'realtime'\)"),
    ({"command_timeout_s": 0}, "ros.command_timeout_s must be a positive number"),
    ({"interface": "<eth0>"}, "ros.interface must be"),
    ({"cpus": 0}, r"ros.cpus must be a list of CPU numbers"),
    ({"domian_id": 3}, r"ros: unknown key\(s\) \['domian_id'\]"),
])
def test_ros_settings_refuse_bad_values_by_name(data, match):
    with pytest.raises(ConfigError, match=match):
        RosSettings.from_dict(data)


@pytest.mark.parametrize("data, match", [
    ({"nodes": ["sim"]}, "'config' is missing"),
    ({"config": "circle", "nodes": ["simulator"]}, r"nodes\[0\]: role must be one of"),
    ({"config": "circle", "nodes": [{"role": "sim", "respawn": "yes"}]}, "'respawn' must be true or false"),
    ({"config": "circle", "nodes": ["sim", "sim"]}, r"names must be unique; repeated: \['sim'\]"),
    ({"config": "circle", "node": ["sim"]}, r"unknown key\(s\) \['node'\]"),
    ({"config": "circle", "ros": {"mode": "x"}}, "ros.mode"),
])
def test_launch_file_errors_name_the_field(data, match):
    with pytest.raises(ConfigError, match=match):
        LaunchSpec.from_dict(data)


def test_launch_file_defaults_to_the_six_nodes_with_the_simulator_required(tmp_path):
    path = tmp_path / "launch.yaml"
    path.write_text("config: line\nout: run\nros: {domain_id: 9}\nnodes: [planner, observer, "
                    "{role: controller, respawn: true}, modulator, sim]\n")
    spec = LaunchSpec.from_file(path)
    assert spec.out == tmp_path / "run" and spec.settings.domain_id == 9
    assert [n.role for n in spec.nodes if n.required] == ["sim"]
    assert [n.name for n in spec.nodes if n.respawn] == ["controller"]
    assert len(LaunchSpec.from_dict({"config": "line"}).nodes) == 6


def test_annotations_are_types_not_strings():
    # cyclonedds resolves string annotations by module lookup; msgs.py must not defer them
    for cls in IDL_TYPES.values():
        assert not any(isinstance(a, str) for a in typing.get_type_hints(cls).values())
