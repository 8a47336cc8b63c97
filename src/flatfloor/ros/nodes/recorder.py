"""The recorder node: every topic of the graph into a ROS 2 bag, as it happens.

Like ``ros2 bag record``, with sim time: it records what is on the wire, the loop's
topics (:data:`~flatfloor.ros.interfaces.TOPICS`) and the transforms
(``TF_TOPICS``). Each sample is written with the stamp it carries (``header.stamp``,
``Clock.clock``, ``Log.stamp``: the first field of every flatfloor topic's type; for
``/tf`` and ``/tf_static`` the first transform's ``header.stamp``), so the bag's time
line is the run's. Samples are taken off
DDS as CDR bytes and written as they are, unparsed. A sample repeated byte for byte
on a topic (a re-announced tick) is written once (``/rosout`` lines excepted). The bag is closed (with its
``metadata.yaml``) when the node is stopped; with ``--out`` it goes to
``RUN_DIR/bag``.
"""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

from flatfloor.io.bagoptions import BagOptions
from flatfloor.ros.bag import BAG_DIR, BagWriter
from flatfloor.ros.interfaces import TF_TOPICS, TOPICS, TopicSpec, run_topics
from flatfloor.ros.nodes.base import RosNode

__all__ = ["RecorderNode", "cdr_stamp_ns", "tf_stamp_ns", "RECORDED_TOPICS", "recorded_topics"]

RECORDED_TOPICS = TOPICS + TF_TOPICS
"""What the recorder can record: everything flatfloor's nodes publish (a run records
:func:`recorded_topics`: ``imu`` only with the IMU enabled)."""


def recorded_topics(*, imu: bool) -> tuple[TopicSpec, ...]:
    """The topics the recorder records in a run, with or without the IMU."""
    return run_topics(imu=imu) + TF_TOPICS

_STAMP = struct.Struct("<iI")


def cdr_stamp_ns(data: bytes) -> int:
    """Stamp (ns) of a sample whose type starts with a ``builtin_interfaces/Time``
    (directly or as ``header.stamp``)."""
    sec, nanosec = _STAMP.unpack_from(data, 4) if data[1] == 1 else struct.unpack_from(">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def tf_stamp_ns(data: bytes) -> int:
    """Stamp (ns) of a ``tf2_msgs/TFMessage``: its first transform's (0 if empty)."""
    count = struct.unpack_from("<I" if data[1] == 1 else ">I", data, 4)[0]
    return cdr_stamp_ns(data[:4] + data[8:]) if count else 0


class RecorderNode(RosNode):
    """Records the topics of :func:`recorded_topics` (the run's config says whether ``imu``).

    ``bag_path`` (default ``RUN_DIR/bag``, or ``./bag`` without a run folder)."""

    role = "recorder"

    def __init__(self, config, settings, *, bag_path: str | Path | None = None, **kwargs) -> None:
        super().__init__(config, settings, **kwargs)
        if bag_path is None:
            bag_path = (self.out if self.out is not None else Path(".")) / BAG_DIR
        self.bag_path = Path(bag_path)
        self.topics = recorded_topics(imu=self.setup.sensor_config.imu.enabled)
        self._subs = {spec.key: self.participant.subscription(spec) for spec in self.topics}
        self._seen: dict[str, set[bytes]] = {spec.key: set() for spec in self.topics}
        self._stamp = {spec.key: tf_stamp_ns if spec in TF_TOPICS else cdr_stamp_ns for spec in self.topics}
        self.counts = {spec.key: 0 for spec in self.topics}

    def run(self) -> int:
        epoch = BagOptions.from_config(self.config).epoch_ns(None)  # the launcher fixed it to the run's start
        bag = BagWriter(self.bag_path, topics=self.topics, namespace=self.settings.namespace, epoch_ns=epoch)
        try:
            self.ready()
            while not self.stopping:
                self._drain(bag)
                self.spin(0.1)
            # Stopped: take what is still queued (the simulator waited for our acks).
            for _ in range(5):
                if not self._drain(bag):
                    break
                self.spin(0.02)
        finally:
            bag.close()
        self.counts = dict(bag.counts)
        return 0

    def _drain(self, bag: BagWriter) -> int:
        n = 0
        for key, sub in self._subs.items():
            for data in sub.take_raw():
                if key != "rosout":  # log lines are never re-announced; two equal ones are two lines
                    digest = hashlib.blake2b(data, digest_size=16).digest()
                    if digest in self._seen[key]:
                        continue
                    self._seen[key].add(digest)
                bag.write(key, self._stamp[key](data), data)
                n += 1
        return n
