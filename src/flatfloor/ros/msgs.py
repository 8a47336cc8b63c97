"""The DDS types of the ROS 2 messages flatfloor speaks, as Cyclone DDS ``IdlStruct``\\ s.

Each class carries ROS 2's DDS type name (``package::msg::dds_::Name_``) and the fields
of the ROS 2 definition in order, so that Cyclone announces the same type a ROS 2 node
with ``rmw_cyclonedds_cpp`` does (topics match by type name). The tests compare every
class, field by field, with rosbags' definitions and check that both serialise to the
same bytes.

The classes define the topics' types; the bytes on the wire are made by rosbags' type
store (:mod:`flatfloor.ros.typestore`), which is faster and is the same code that
writes the bags. :data:`IDL_TYPES` maps each ROS type name to its class.

Services follow ``rmw_cyclonedds_cpp``'s wire layout: a request or reply sample is the
ROS message preceded by a header of the client's 64-bit id and a sequence number
(:class:`PlanTrajectory_Request_` and :class:`PlanTrajectory_Response_` spell them
out as the first two fields).
"""

# No "from __future__ import annotations": cyclonedds reads the annotations as types.
# Its IDL annotations (array[float64, 36], sequence[str], ...) are run-time constructs that
# mypy cannot read: those lines carry a "type: ignore" for that typing gap.

from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, bounded_str, float64, int32, int64, sequence, uint8, uint32, uint64

__all__ = ["IDL_TYPES", "GRAPH_IDL_TYPES", "SERVICE_HEADER_FIELDS"]

SERVICE_HEADER_FIELDS = ("client_guid", "sequence_number")
"""Fields ``rmw_cyclonedds_cpp`` puts in front of a service request or reply."""


# ---------------------------------------------------------------------- builtin_interfaces, std_msgs
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


# ---------------------------------------------------------------------- geometry_msgs
@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header
    twist: Twist


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: array[float64, 36]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type


@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3
    torque: Vector3


@dataclass
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header
    wrench: Wrench


# ---------------------------------------------------------------------- sensor_msgs, nav_msgs, rosgraph, rcl
@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]  # type: ignore[type-arg]  # cyclonedds IDL type
    position: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    velocity: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    effort: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header
    orientation: Quaternion
    orientation_covariance: array[float64, 9]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    angular_velocity: Vector3
    angular_velocity_covariance: array[float64, 9]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    linear_acceleration: Vector3
    linear_acceleration_covariance: array[float64, 9]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header
    poses: sequence[PoseStamped]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


@dataclass
class Log(IdlStruct, typename="rcl_interfaces::msg::dds_::Log_"):
    stamp: Time
    level: uint8
    name: str
    msg: str
    file: str
    function: str
    line: uint32


# ---------------------------------------------------------------------- tf2_msgs
@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped]  # type: ignore[type-arg]  # cyclonedds IDL type


# ---------------------------------------------------------------------- rmw_dds_common (the ROS graph)
@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    """``char[16] data``: a DDS GUID (rmw_dds_common since Iron; Humble had 24 bytes)."""

    data: array[uint8, 16]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: bounded_str[256]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    node_name: bounded_str[256]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    reader_gid_seq: sequence[Gid]  # type: ignore[type-arg]  # cyclonedds IDL type
    writer_gid_seq: sequence[Gid]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]  # type: ignore[type-arg]  # cyclonedds IDL type


# ---------------------------------------------------------------------- flatfloor_msgs
@dataclass
class ThrusterCommand(IdlStruct, typename="flatfloor_msgs::msg::dds_::ThrusterCommand_"):
    header: Header
    valves: sequence[bool]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class ContinuousCommand(IdlStruct, typename="flatfloor_msgs::msg::dds_::ContinuousCommand_"):
    header: Header
    wheel_torque: float64
    thrust: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    thruster_efficiency: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    thruster_stuck_open: sequence[bool]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class Estimate(IdlStruct, typename="flatfloor_msgs::msg::dds_::Estimate_"):
    header: Header
    state: array[float64, 7]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    covariance: array[float64, 49]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    disturbance: array[float64, 3]  # type: ignore[type-arg, valid-type]  # cyclonedds IDL type
    thruster_efficiency: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    thruster_stuck_open: sequence[bool]  # type: ignore[type-arg]  # cyclonedds IDL type
    safe_stop: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class Trajectory(IdlStruct, typename="flatfloor_msgs::msg::dds_::Trajectory_"):
    header: Header
    name: str
    nu: uint32
    t: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    x: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    u: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    xdot: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class PlanTrajectory_Request_(IdlStruct, typename="flatfloor_msgs::srv::dds_::PlanTrajectory_Request_"):
    client_guid: uint64
    sequence_number: int64
    name: str
    times: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type
    states: sequence[float64]  # type: ignore[type-arg]  # cyclonedds IDL type


@dataclass
class PlanTrajectory_Response_(IdlStruct, typename="flatfloor_msgs::srv::dds_::PlanTrajectory_Response_"):
    client_guid: uint64
    sequence_number: int64
    success: bool
    message: str
    trajectory: Trajectory
    cost: float64
    solve_time: float64


IDL_TYPES: dict[str, type] = {
    "builtin_interfaces/msg/Time": Time,
    "std_msgs/msg/Header": Header,
    "geometry_msgs/msg/Point": Point,
    "geometry_msgs/msg/Quaternion": Quaternion,
    "geometry_msgs/msg/Vector3": Vector3,
    "geometry_msgs/msg/Pose": Pose,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "geometry_msgs/msg/PoseWithCovariance": PoseWithCovariance,
    "geometry_msgs/msg/Twist": Twist,
    "geometry_msgs/msg/TwistStamped": TwistStamped,
    "geometry_msgs/msg/TwistWithCovariance": TwistWithCovariance,
    "geometry_msgs/msg/Wrench": Wrench,
    "geometry_msgs/msg/WrenchStamped": WrenchStamped,
    "sensor_msgs/msg/JointState": JointState,
    "sensor_msgs/msg/Imu": Imu,
    "nav_msgs/msg/Odometry": Odometry,
    "nav_msgs/msg/Path": Path,
    "geometry_msgs/msg/Transform": Transform,
    "geometry_msgs/msg/TransformStamped": TransformStamped,
    "tf2_msgs/msg/TFMessage": TFMessage,
    "rosgraph_msgs/msg/Clock": Clock,
    "rcl_interfaces/msg/Log": Log,
    "flatfloor_msgs/msg/ThrusterCommand": ThrusterCommand,
    "flatfloor_msgs/msg/ContinuousCommand": ContinuousCommand,
    "flatfloor_msgs/msg/Estimate": Estimate,
    "flatfloor_msgs/msg/Trajectory": Trajectory,
    "flatfloor_msgs/srv/PlanTrajectory_Request": PlanTrajectory_Request_,
    "flatfloor_msgs/srv/PlanTrajectory_Response": PlanTrajectory_Response_,
}
"""ROS type name -> Cyclone DDS type (the service types include the request header)."""

GRAPH_IDL_TYPES: dict[str, type] = {
    "rmw_dds_common/msg/Gid": Gid,
    "rmw_dds_common/msg/NodeEntitiesInfo": NodeEntitiesInfo,
    "rmw_dds_common/msg/ParticipantEntitiesInfo": ParticipantEntitiesInfo,
}
"""The types of ``ros_discovery_info`` (kept apart: ``char`` and bounded strings, which
the generic layout check of :data:`IDL_TYPES` does not describe; checked in
``tests/test_ros_graph.py``)."""
