"""ROS 2 message definitions, from rosbags' type store.

The standard types (``builtin_interfaces``, ``std_msgs``, ``geometry_msgs``,
``sensor_msgs``, ``nav_msgs``, ``rosgraph_msgs``, ``rcl_interfaces``) are rosbags'
copy of ROS 2 Jazzy's definitions; flatfloor's own types are registered from the
``.msg`` / ``.srv`` files of the ``flatfloor_msgs`` package shipped in
``flatfloor/data/ros/flatfloor_msgs`` (a buildable ROS 2 package: copy it into a
colcon workspace to echo the custom topics on a ROS 2 machine).

The store serialises every message flatfloor puts on the wire or into a bag (CDR,
little endian, XCDR1 as ROS 2 uses it), so the bytes are rosbags', not ours.
"""

from __future__ import annotations

import functools
from importlib import resources

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype
from rosbags.typesys.store import Typestore

__all__ = ["STORE", "CUSTOM_PACKAGE", "CUSTOM_TYPES", "typestore", "custom_definitions", "msgtype_to_dds",
           "store_name"]

STORE = Stores.ROS2_JAZZY
"""The ROS 2 distribution whose standard definitions are used (identical for these
types from Humble to Kilted)."""

CUSTOM_PACKAGE = "flatfloor_msgs"

CUSTOM_TYPES = (
    "flatfloor_msgs/msg/ThrusterCommand",
    "flatfloor_msgs/msg/ContinuousCommand",
    "flatfloor_msgs/msg/Estimate",
    "flatfloor_msgs/msg/Trajectory",
    "flatfloor_msgs/srv/PlanTrajectory_Request",
    "flatfloor_msgs/srv/PlanTrajectory_Response",
)


def _package_dir():
    return resources.files("flatfloor") / "data" / "ros" / CUSTOM_PACKAGE


def custom_definitions() -> dict[str, str]:
    """Text of each custom type's definition, by type name (``pkg/msg/Name``; a service
    gives ``pkg/srv/Name_Request`` and ``pkg/srv/Name_Response``)."""
    out: dict[str, str] = {}
    base = _package_dir()
    for entry in sorted((base / "msg").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".msg"):
            out[f"{CUSTOM_PACKAGE}/msg/{entry.name[:-4]}"] = entry.read_text()
    for entry in sorted((base / "srv").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".srv"):
            request, sep, response = entry.read_text().partition("\n---\n")
            if not sep:
                raise ValueError(f"{entry}: a service definition needs a '---' line between request and response")
            name = f"{CUSTOM_PACKAGE}/srv/{entry.name[:-4]}"
            out[f"{name}_Request"] = request
            out[f"{name}_Response"] = response
    return out


@functools.cache
def typestore() -> Typestore:
    """The type store: ROS 2 Jazzy's standard types plus ``flatfloor_msgs`` (built once)."""
    store = get_typestore(STORE)
    types: dict = {}
    for name, text in custom_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def msgtype_to_dds(msgtype: str) -> str:
    """The DDS type name ROS 2 uses for ``msgtype``:
    ``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def store_name(msgtype: str) -> str:
    """The type store's key for ``msgtype``: the name itself for messages; rosbags has
    no service namespace and keeps ``pkg/srv/Name_Request`` as ``pkg/srv/msg/Name_Request``."""
    return normalize_msgtype(msgtype)
