"""flatfloor's participants on the ROS 2 graph, and the guard on a launch's topics.

What ``rmw_cyclonedds_cpp`` does, so that ``ros2 node list`` and rqt_graph see the
nodes (checked against ros2/rmw_cyclonedds ``rmw_node.cpp`` and ros2/rmw_dds_common):

- participant USER_DATA ``enclave=/;`` (the root enclave); flatfloor adds
  ``flatfloor_run=TOKEN;`` (a random token per launch, handed to its nodes in
  ``$FLATFLOOR_RUN_TOKEN``), a key ROS 2 ignores;
- one ``ros_discovery_info`` sample per participant (DDS topic ``ros_discovery_info``,
  no ``rt/`` prefix; type ``rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_``;
  reliable, transient local, keep last 1), re-published whenever the node gets a
  reader or writer: the participant's GID and its node's namespace, name and the GIDs
  of its readers and writers. A GID is the entity's 16-byte DDS GUID
  (``rmw_dds_common/msg/Gid`` is ``char[16]`` since Iron; Humble's 24-byte GID does
  not match this type).

:class:`ForeignPublisherWatch` reads DDS's built-in ``DCPSParticipant`` and
``DCPSPublication`` topics and reports every publisher on a guarded topic whose
participant does not carry the launch's token: a second run on the same domain, or any
process writing valve commands into the loop.
"""

from __future__ import annotations

import secrets
import time
import uuid
from dataclasses import dataclass

import numpy as np
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant, BuiltinTopicDcpsPublication
from cyclonedds.core import Policy

from flatfloor.ros.interfaces import TF_TOPICS, TOPICS, dds_topic_name, resolve_name
from flatfloor.ros.typestore import typestore

__all__ = ["RUN_TOKEN_ENV", "DISCOVERY_TOPIC", "DISCOVERY_TYPE", "new_run_token", "participant_user_data",
           "parse_user_data", "gid_of", "ros_node_name", "DiscoveryInfo", "ForeignPublisher", "ForeignPublisherWatch",
           "guarded_topics"]

RUN_TOKEN_ENV = "FLATFLOOR_RUN_TOKEN"
"""Environment variable that hands a launch's token to its nodes."""
DISCOVERY_TOPIC = "ros_discovery_info"
DISCOVERY_TYPE = "rmw_dds_common/msg/ParticipantEntitiesInfo"
UNKNOWN_PARTICIPANT_S = 3.0
"""Seconds a publication may name a participant not (yet) discovered before it counts as foreign."""


def new_run_token() -> str:
    """A fresh launch token (16 hex digits)."""
    return secrets.token_hex(8)


def participant_user_data(run_token: str | None = None) -> bytes:
    """USER_DATA of a participant: ``enclave=/;`` as rmw_cyclonedds sets it, plus
    ``flatfloor_run=TOKEN;`` for a launch's nodes."""
    text = "enclave=/;"
    if run_token:
        text += f"flatfloor_run={run_token};"
    return text.encode()


def parse_user_data(data: bytes | None) -> dict[str, str]:
    """``key=value;`` pairs of a USER_DATA (as rmw_dds_common parses them)."""
    out: dict[str, str] = {}
    for item in (data or b"").decode(errors="replace").split(";"):
        key, sep, value = item.partition("=")
        if sep:
            out[key.strip()] = value
    return out


def gid_of(entity) -> bytes:
    """The GID of a Cyclone entity: its 16-byte GUID, as rmw_cyclonedds copies it."""
    return entity.guid.bytes


def ros_node_name(name: str) -> str:
    """``name`` as a valid ROS node name (letters, digits, ``_``; not starting with a digit)."""
    out = "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in name) or "node"
    return out if not out[0].isdigit() else f"n{out}"


def _node_namespace(namespace: str) -> str:
    return resolve_name("", namespace).rstrip("/") or "/"


class DiscoveryInfo:
    """Publishes a participant's ``ros_discovery_info`` sample.

    Parameters
    ----------
    participant : flatfloor.ros.dds.Participant
        Its ``readers``/``writers`` GID lists are announced.
    writer : flatfloor.ros.dds.Publisher
        On :data:`DISCOVERY_TOPIC` (latched), made by the participant.
    node_name : str or None
        The ROS node's name (None: a participant without a node).
    namespace : str
        The node's namespace (``''``: the root).
    """

    def __init__(self, participant, writer, node_name: str | None, namespace: str = "") -> None:
        self._participant = participant
        self._writer = writer
        self.node_name = node_name
        self.node_namespace = _node_namespace(namespace)
        store = typestore()
        self._gid = store.types["rmw_dds_common/msg/Gid"]
        self._node = store.types["rmw_dds_common/msg/NodeEntitiesInfo"]
        self._info = store.types[DISCOVERY_TYPE]
        self.publish()

    def message(self):
        """The current sample (rosbags message)."""
        p = self._participant
        nodes = []
        if self.node_name is not None:
            nodes.append(self._node(node_namespace=self.node_namespace, node_name=self.node_name,
                                    reader_gid_seq=[self._gid_msg(g) for g in p.readers],
                                    writer_gid_seq=[self._gid_msg(g) for g in p.writers]))
        return self._info(gid=self._gid_msg(p.gid), node_entities_info_seq=nodes)

    def _gid_msg(self, gid: bytes):
        return self._gid(data=np.frombuffer(gid, dtype=np.uint8).copy())

    def publish(self) -> None:
        self._writer.publish(self.message())


@dataclass(frozen=True)
class ForeignPublisher:
    """A publisher on a guarded topic from outside the launch."""

    topic: str
    participant: uuid.UUID
    user_data: str

    def describe(self) -> str:
        who = f"participant {self.participant}"
        return f"{who} (USER_DATA {self.user_data!r}) publishes on {self.topic}"


def guarded_topics(namespace: str = "") -> frozenset[str]:
    """The DDS topics only a launch's own nodes may publish on: every topic of
    :data:`~flatfloor.ros.interfaces.TOPICS` and ``TF_TOPICS`` but ``/rosout`` (which
    any ROS 2 tool watching the graph writes to)."""
    return frozenset(dds_topic_name(spec.name, namespace) for spec in TOPICS + TF_TOPICS if spec.key != "rosout")


class ForeignPublisherWatch:
    """Watches a domain for publishers on ``topics`` whose participant's USER_DATA lacks
    ``flatfloor_run=<run_token>``.

    Parameters
    ----------
    dp : cyclonedds.domain.DomainParticipant
        The watcher's participant (on the launch's domain).
    run_token : str
    topics : set of str
        DDS topic names (:func:`guarded_topics`).
    """

    def __init__(self, dp, run_token: str, topics: frozenset[str]) -> None:
        self.run_token = run_token
        self.topics = frozenset(topics)
        self._own = gid_of(dp)
        self._participants = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
        self._publications = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
        self._user_data: dict[uuid.UUID, bytes] = {}
        self._pending: dict[uuid.UUID, tuple[uuid.UUID, str, float]] = {}
        self.reported: set[uuid.UUID] = set()

    def _take_participants(self) -> None:
        while True:
            samples = self._participants.take(N=64)
            for sample in samples:
                if sample.qos is None:
                    continue
                policy = sample.qos[Policy.Userdata] if Policy.Userdata in sample.qos else None
                self._user_data[sample.key] = policy.data if policy is not None else b""
            if len(samples) < 64:
                return

    def _take_publications(self) -> None:
        now = time.monotonic()
        while True:
            samples = self._publications.take(N=64)
            for sample in samples:
                if sample.topic_name in self.topics and sample.key not in self.reported:
                    self._pending.setdefault(sample.key, (sample.participant_key, sample.topic_name, now))
            if len(samples) < 64:
                return

    def poll(self) -> list[ForeignPublisher]:
        """Publishers discovered since the last poll that are not the launch's."""
        self._take_participants()
        self._take_publications()
        found = []
        now = time.monotonic()
        for key, (participant, topic_name, seen) in list(self._pending.items()):
            data = self._user_data.get(participant)
            if data is None and now - seen < UNKNOWN_PARTICIPANT_S:
                continue
            del self._pending[key]
            if data is not None and parse_user_data(data).get("flatfloor_run") == self.run_token:
                continue
            self.reported.add(key)
            text = (data or b"").decode(errors="replace") if data is not None else "(participant never discovered)"
            found.append(ForeignPublisher(topic_name, participant, text))
        return found
