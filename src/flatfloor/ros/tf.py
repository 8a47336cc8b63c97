"""``/tf`` and ``/tf_static`` of the platform, as ``tf2_ros`` broadcasters send them.

- ``/tf`` (``tf2_msgs/TFMessage``, QoS ``default``): ``world`` -> ``base_link`` at the
  mocap rate, from the simulator's **ground truth**. The simulator is the world here,
  as Gazebo is when it publishes a model's pose: the transform says where the platform
  is, for viewers (RViz, Foxglove) and for checking the estimate against it. The
  estimate has its own topic (``odom``, ``nav_msgs/Odometry``) and must not be a
  second source of the same transform (tf2 allows one parent per frame).
- ``/tf_static`` (QoS ``latched``: transient local, keep last 1, one message with every
  transform, as ``StaticTransformBroadcaster``): ``base_link`` -> ``thruster_<i>`` for
  each thruster (origin at its mount point, x axis along its force on the platform)
  and ``base_link`` -> ``reaction_wheel`` (at the centre of mass).

Stamps are sim time (the run's ``/clock``); the static transforms carry the run's
start.
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.signals import X
from flatfloor.ros import codec
from flatfloor.ros.interfaces import tf_topic
from flatfloor.ros.typestore import typestore

__all__ = ["TfBroadcaster", "static_transforms", "body_transform", "THRUSTER_FRAME", "WHEEL_FRAME"]

THRUSTER_FRAME = "thruster_{index}"
WHEEL_FRAME = "reaction_wheel"


def _types():
    store = typestore()
    return (store.types["geometry_msgs/msg/TransformStamped"], store.types["geometry_msgs/msg/Transform"],
            store.types["geometry_msgs/msg/Vector3"], store.types["geometry_msgs/msg/Quaternion"],
            store.types["tf2_msgs/msg/TFMessage"])


def _transform(ns: int, parent: str, child: str, x: float, y: float, yaw: float):
    stamped, transform, vector, quaternion, _ = _types()
    z, w = codec.yaw_to_quaternion(yaw)
    return stamped(codec.header(ns, parent), child,
                   transform(vector(float(x), float(y), 0.0), quaternion(0.0, 0.0, z, w)))


def body_transform(x: np.ndarray, ns: int):
    """``world`` -> ``base_link`` of state ``x`` (7,) at stamp ``ns`` (a TFMessage)."""
    return _types()[4]([_transform(ns, codec.WORLD_FRAME, codec.BODY_FRAME, x[X.x], x[X.y], float(x[X.theta]))])


def static_transforms(platform, ns: int):
    """``base_link`` -> every thruster and the wheel (a TFMessage)."""
    out = [_transform(ns, codec.BODY_FRAME, THRUSTER_FRAME.format(index=i), t.position[0], t.position[1],
                      math.atan2(t.direction[1], t.direction[0]))
           for i, t in enumerate(platform.thrusters)]
    out.append(_transform(ns, codec.BODY_FRAME, WHEEL_FRAME, 0.0, 0.0, 0.0))
    return _types()[4](out)


class TfBroadcaster:
    """The simulator's transforms: call :meth:`publish` with each true state; the
    static transforms go out with the first one.

    Parameters
    ----------
    participant : flatfloor.ros.dds.Participant
    platform : flatfloor.model.platform.Platform
    """

    def __init__(self, participant, platform) -> None:
        self.platform = platform
        self._tf = participant.publisher(tf_topic("tf"))
        self._static = participant.publisher(tf_topic("tf_static"))
        self._static_sent = False

    def publish(self, x: np.ndarray, ns: int) -> None:
        """``world`` -> ``base_link`` of true state ``x`` at sim time ``ns``."""
        if not self._static_sent:
            self._static.publish(static_transforms(self.platform, ns))
            self._static_sent = True
        if self._tf.has_readers:
            self._tf.publish(body_transform(x, ns))
