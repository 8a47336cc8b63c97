"""flatfloor on the ROS 2 graph, seen by an independent Cyclone DDS reader in the test:

- the ``ros_discovery_info`` types are rmw_dds_common's (layout and bytes);
- a participant carries USER_DATA ``enclave=/;`` and publishes its node, readers and
  writers on ``ros_discovery_info`` (transient local: a late reader gets it);
- ``/tf`` and ``/tf_static`` of the platform;
- private domains: two launches never share one; an explicit domain is kept;
- a foreign publisher on a guarded topic is reported; one in the launch is not.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.idl import types as idl  # noqa: E402
from cyclonedds.idl._type_normalize import get_extended_type_hints  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from rosbags.typesys.base import Nodetype  # noqa: E402

from flatfloor.core.errors import ConfigError  # noqa: E402
from flatfloor.model.platform import Platform  # noqa: E402
from flatfloor.ros import graph  # noqa: E402
from flatfloor.ros.dds import PRIVATE_DOMAINS, DomainReservation, Participant, RosSettings, check_interface  # noqa: E402
from flatfloor.ros.interfaces import topic  # noqa: E402
from flatfloor.ros.msgs import GRAPH_IDL_TYPES, IDL_TYPES  # noqa: E402
from flatfloor.ros.nodes.recorder import tf_stamp_ns  # noqa: E402
from flatfloor.ros.tf import body_transform, static_transforms  # noqa: E402
from flatfloor.ros.typestore import typestore  # noqa: E402

STORE = typestore()
DOMAIN = 31 + (os.getpid() % 23) * 3  # 31..97, apart from test_ros_nodes' domains


def _wait(predicate, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    return predicate()


# ---------------------------------------------------------------------- types
def test_discovery_types_have_rmw_dds_commons_layout_and_bytes():
    names = {cls: name for name, cls in {**IDL_TYPES, **GRAPH_IDL_TYPES}.items()}
    for msgtype, cls in GRAPH_IDL_TYPES.items():
        assert cls.__idl_typename__.replace(".", "::") == msgtype.replace("/msg/", "::msg::dds_::") + "_"
        ours = []
        for name, ann in get_extended_type_hints(cls).items():
            if isinstance(ann, idl.bounded_str):
                ours.append((name, (Nodetype.BASE, ("string", ann.max_length))))
            elif isinstance(ann, idl.array):  # Gid: char[16] in ROS, 16 octets on the wire
                ours.append((name, (Nodetype.ARRAY, ((Nodetype.BASE, ("char", 0)), ann.length))))
            elif isinstance(ann, idl.sequence):
                ours.append((name, (Nodetype.SEQUENCE, ((Nodetype.NAME, names[ann.subtype]), 0))))
            else:
                ours.append((name, (Nodetype.NAME, names[ann])))
        assert ours == STORE.fielddefs[msgtype][1], msgtype
    gid = STORE.types["rmw_dds_common/msg/Gid"]
    node = STORE.types["rmw_dds_common/msg/NodeEntitiesInfo"](
        "/lab", "sim", [gid(np.arange(16, dtype=np.uint8))], [gid(np.arange(16, 32, dtype=np.uint8))] * 2)
    msg = STORE.types[graph.DISCOVERY_TYPE](gid(np.full(16, 7, dtype=np.uint8)), [node])
    data = bytes(STORE.serialize_cdr(msg, graph.DISCOVERY_TYPE))
    back = GRAPH_IDL_TYPES[graph.DISCOVERY_TYPE].deserialize(data)
    assert bytes(back.gid.data) == bytes([7] * 16) and back.node_entities_info_seq[0].node_name == "sim"
    assert bytes(back.node_entities_info_seq[0].writer_gid_seq[1].data) == bytes(range(16, 32))
    assert back.serialize() == data


def test_user_data_is_rmws_enclave_plus_the_launch_token():
    assert graph.participant_user_data() == b"enclave=/;"
    data = graph.participant_user_data("ab12")
    assert graph.parse_user_data(data) == {"enclave": "/", "flatfloor_run": "ab12"}
    assert graph.ros_node_name("test-client") == "test_client" and graph.ros_node_name("2x") == "n2x"


# ---------------------------------------------------------------------- on the wire
def test_a_participant_is_on_the_ros_graph_for_an_independent_reader():
    settings = RosSettings(domain_id=DOMAIN, namespace="/lab")
    node = Participant("observer", settings, run_token="t0k3n")
    pub = node.publisher(topic("estimate"))
    sub = node.subscription(topic("pose"))
    # An independent reader (its own participant, hand-written IDL types) joins late.
    watcher = Participant("watcher", settings, node=False)
    info_topic = Topic(watcher.dp, graph.DISCOVERY_TOPIC, GRAPH_IDL_TYPES[graph.DISCOVERY_TYPE])
    qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.TransientLocal,
              Policy.History.KeepAll)  # as rmw_cyclonedds reads it: the topic has no key
    reader = DataReader(watcher.dp, info_topic, qos=qos)
    participants = BuiltinDataReader(watcher.dp, BuiltinTopicDcpsParticipant)
    gid = node.gid

    def ours():
        return [s for s in reader.read(N=32) if bytes(s.gid.data) == gid]

    infos = _wait(ours)
    assert len(infos) == 1, "the transient-local ros_discovery_info reached a late reader"
    entities = infos[0].node_entities_info_seq
    assert [(e.node_namespace, e.node_name) for e in entities] == [("/lab", "observer")]
    assert {bytes(g.data) for g in entities[0].writer_gid_seq} >= {pub._writer.guid.bytes}
    assert bytes(entities[0].reader_gid_seq[0].data) == sub._reader.guid.bytes
    user_data = _wait(lambda: {s.key.bytes: s.qos[Policy.Userdata].data for s in participants.read(N=64)
                               if s.qos is not None and Policy.Userdata in s.qos}.get(gid))
    assert user_data == b"enclave=/;flatfloor_run=t0k3n;"
    # a watcher participant is no node: its own sample lists none
    own = _wait(lambda: [s for s in reader.read(N=32) if bytes(s.gid.data) == watcher.gid])
    assert own and list(own[0].node_entities_info_seq) == []


def test_foreign_publishers_on_guarded_topics_are_reported_by_participant():
    settings = RosSettings(domain_id=DOMAIN + 1)
    launcher = Participant("launch", settings, node=False, run_token="mine")
    watch = graph.ForeignPublisherWatch(launcher.dp, "mine", graph.guarded_topics())
    ours = Participant("modulator", settings, run_token="mine")
    ours.publisher(topic("thrusters_command"))
    viewer = Participant("rqt", settings)  # a ROS 2 tool: logs on /rosout, no loop topic
    viewer.publisher(topic("rosout"))
    time.sleep(1.0)
    assert watch.poll() == []
    intruder = Participant("intruder", settings, run_token="theirs")
    intruder.publisher(topic("thrusters_command"))
    found = _wait(watch.poll)
    assert [(f.topic, f.participant.bytes) for f in found] == [("rt/thrusters_command", intruder.gid)]
    assert "flatfloor_run=theirs" in found[0].describe() and "rt/thrusters_command" in found[0].describe()
    assert watch.poll() == []  # reported once


# ---------------------------------------------------------------------- tf
def test_tf_messages_carry_the_true_pose_and_the_thruster_frames():
    platform = Platform.default()
    x = np.array([1.5, -0.25, 2.0, 0.1, 0.2, 0.3, 4.0])
    msg = body_transform(x, 1_230_000_000)
    (tf,) = msg.transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("world", "base_link")
    assert (tf.transform.translation.x, tf.transform.translation.y) == (1.5, -0.25)
    assert math.isclose(2.0 * math.atan2(tf.transform.rotation.z, tf.transform.rotation.w), 2.0, abs_tol=1e-15)
    data = bytes(STORE.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
    assert tf_stamp_ns(data) == 1_230_000_000
    static = static_transforms(platform, 0)
    frames = {t.child_frame_id: t for t in static.transforms}
    assert set(frames) == {f"thruster_{i}" for i in range(platform.n_thrusters)} | {"reaction_wheel"}
    for i, thruster in enumerate(platform.thrusters):
        t = frames[f"thruster_{i}"].transform
        yaw = 2.0 * math.atan2(t.rotation.z, t.rotation.w)
        assert (t.translation.x, t.translation.y) == pytest.approx(thruster.position, abs=0)
        assert (math.cos(yaw), math.sin(yaw)) == pytest.approx(thruster.direction, abs=1e-12)


# ---------------------------------------------------------------------- domains, interface
def test_private_domains_are_exclusive_and_an_explicit_domain_is_kept(tmp_path):
    a, b = DomainReservation(RosSettings(), lock_dir=tmp_path), DomainReservation(RosSettings(), lock_dir=tmp_path)
    try:
        assert a.domain_id != b.domain_id and {a.domain_id, b.domain_id} <= set(PRIVATE_DOMAINS)
        assert 0 not in PRIVATE_DOMAINS and all(d <= 101 or 215 <= d <= 232 for d in PRIVATE_DOMAINS)
        explicit = DomainReservation(RosSettings(domain_id=a.domain_id), lock_dir=tmp_path)
        assert explicit.domain_id == a.domain_id and not explicit.held  # kept, though another launch has it
        first = a.domain_id
        a.release()
        c = DomainReservation(RosSettings(), lock_dir=tmp_path)
        assert c.domain_id == first  # released: free again
        c.release()
    finally:
        a.release()
        b.release()


def test_an_unknown_interface_is_one_clean_error():
    with pytest.raises(ConfigError, match=r"ros.interface 'nosuch0'.*no such network interface.*lo"):
        check_interface(RosSettings(interface="nosuch0"))
    with pytest.raises(ConfigError, match=r"ros.interface '192.0.2.77'.*no interface of this machine"):
        check_interface(RosSettings(interface="192.0.2.77"))
    check_interface(RosSettings(interface="lo"))
    check_interface(RosSettings(interface="127.0.0.1"))
    with pytest.raises(ConfigError, match="ros.domain_id must be an integer in 0..232"):
        RosSettings(domain_id=300)
