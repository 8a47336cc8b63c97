"""The topics of flatfloor's ROS 2 graph: names, types, QoS, who publishes.

Names are ROS 2 names; relative ones are resolved in the configured namespace
(default: the root, so ``pose`` is ``/pose``) and go on the wire as DDS topic
``rt/<name>`` (ROS 2's topic prefix). Topic names follow the lab's stack where it has
them (``pose``, ``thrusters_command``, ``wrench/reaction_wheel``,
``planned_trajectory``).

QoS profiles (ROS 2's names):

- ``default``: reliable, volatile, keep last 10 (``rmw_qos_profile_default``), for
  sensor and command data;
- ``latched``: reliable, transient local, keep last 1, so a node that starts or
  restarts late still gets the plan;
- ``rosout``: reliable, transient local, keep last 1000 (rcl's ``/rosout``).

flatfloor's own readers keep all samples (KEEP_ALL), so a node that lags behind never
loses one; writers keep the last 10 as ROS 2 does.
"""

from __future__ import annotations

from dataclasses import dataclass

from flatfloor.core.errors import ConfigError

__all__ = ["TopicSpec", "TOPICS", "OPTIONAL_TOPICS", "run_topics", "TF_TOPICS", "tf_topic", "SERVICES", "ServiceSpec", "topic", "dds_topic_name", "resolve_name"]


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the graph.

    Attributes
    ----------
    key : str
        flatfloor's handle for it (used in code and launch files).
    name : str
        ROS 2 name, relative (resolved in the namespace) or absolute (``/clock``).
    msgtype : str
        ROS 2 type, ``package/msg/Name``.
    qos : str
        QoS profile: ``default``, ``latched`` or ``rosout``.
    publisher : str
        The node role that publishes it.
    rate : str
        When it is published.
    doc : str
        What it carries.
    """

    key: str
    name: str
    msgtype: str
    qos: str
    publisher: str
    rate: str
    doc: str


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("clock", "/clock", "rosgraph_msgs/msg/Clock", "default", "sim",
              "every event tick", "sim time; a node in lockstep acts on each tick it announces"),
    TopicSpec("pose", "pose", "geometry_msgs/msg/PoseStamped", "default", "sim",
              "mocap rate", "motion-capture pose of the platform in world (noisy)"),
    TopicSpec("twist", "twist", "geometry_msgs/msg/TwistStamped", "default", "sim",
              "mocap rate", "motion-capture velocity in world (noisy)"),
    TopicSpec("joint_states", "joint_states", "sensor_msgs/msg/JointState", "default", "sim",
              "mocap rate", "wheel encoder: velocity of joint reaction_wheel relative to the body (noisy)"),
    TopicSpec("imu", "imu", "sensor_msgs/msg/Imu", "default", "sim",
              "IMU rate (sensors.imu.enabled only)",
              "IMU in base_link: z-gyro as angular_velocity.z, accelerometer as linear_acceleration.x/y (noisy)"),
    TopicSpec("ground_truth", "ground_truth/odom", "nav_msgs/msg/Odometry", "default", "sim",
              "mocap rate", "true state of the simulated platform (for evaluation only)"),
    TopicSpec("floor_wrench", "wrench/floor", "geometry_msgs/msg/WrenchStamped", "default", "sim",
              "mocap rate", "the floor's push on the platform, world frame (simulation only)"),
    TopicSpec("estimate", "estimate", "flatfloor_msgs/msg/Estimate", "default", "observer",
              "every event tick", "state estimate, covariance and disturbance estimate (exact doubles)"),
    TopicSpec("odom", "odom", "nav_msgs/msg/Odometry", "default", "observer",
              "mocap rate", "the estimate for standard tools (twist in base_link)"),
    TopicSpec("control", "control", "flatfloor_msgs/msg/ContinuousCommand", "default", "controller",
              "controller rate", "continuous input [tau, f_0..f_n-1] after allocation"),
    TopicSpec("thrusters_command", "thrusters_command", "flatfloor_msgs/msg/ThrusterCommand", "default",
              "modulator", "modulator rate", "valve states (the sim publishes all-closed in fail-safe)"),
    TopicSpec("wheel_command", "wrench/reaction_wheel", "geometry_msgs/msg/WrenchStamped", "default",
              "modulator", "modulator rate", "reaction-wheel motor torque as torque.z, base_link"),
    TopicSpec("planned_trajectory", "planned_trajectory", "flatfloor_msgs/msg/Trajectory", "latched",
              "planner", "once per plan", "the plan the controller tracks (knots; exact doubles)"),
    TopicSpec("planned_path", "planned_path", "nav_msgs/msg/Path", "latched", "planner",
              "once per plan", "the plan as poses every 0.5 s, for viewers"),
    TopicSpec("rosout", "/rosout", "rcl_interfaces/msg/Log", "rosout", "every node",
              "on events", "log lines: start, ready, fail-safe tripped and cleared, end of run"),
)


OPTIONAL_TOPICS: dict[str, str] = {"imu": "sensors.imu.enabled"}
"""Topics of :data:`TOPICS` a run has only with a setting on: key -> the setting. A
run without it publishes, records and bags none of them (its bag has no such
connection, as before the topic existed)."""


def run_topics(*, imu: bool) -> tuple[TopicSpec, ...]:
    """The loop's topics of a run: :data:`TOPICS`, ``imu`` only when the IMU is enabled."""
    return TOPICS if imu else tuple(spec for spec in TOPICS if spec.key != "imu")


TF_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("tf", "/tf", "tf2_msgs/msg/TFMessage", "default", "sim",
              "mocap rate", "world -> base_link from the simulator's ground truth (flatfloor.ros.tf)"),
    TopicSpec("tf_static", "/tf_static", "tf2_msgs/msg/TFMessage", "latched", "sim",
              "once", "base_link -> thruster_<i> and reaction_wheel"),
)
"""The transforms (kept apart from :data:`TOPICS`, the loop's topics: a ``TFMessage``
starts with a sequence, not a stamp; the recorder reads the first transform's)."""
_TF_BY_KEY = {spec.key: spec for spec in TF_TOPICS}


def tf_topic(key: str) -> TopicSpec:
    """``tf`` or ``tf_static``."""
    try:
        return _TF_BY_KEY[key]
    except KeyError:
        raise ConfigError(f"unknown tf topic {key!r}; tf topics: {sorted(_TF_BY_KEY)}") from None


@dataclass(frozen=True)
class ServiceSpec:
    """A ROS 2 service: request topic ``rq/<name>Request``, reply ``rr/<name>Reply``."""

    key: str
    name: str
    srvtype: str
    server: str
    doc: str

    @property
    def request_type(self) -> str:
        return f"{self.srvtype}_Request"

    @property
    def response_type(self) -> str:
        return f"{self.srvtype}_Response"


SERVICES: tuple[ServiceSpec, ...] = (
    ServiceSpec("plan_trajectory", "plan_trajectory", "flatfloor_msgs/srv/PlanTrajectory", "planner",
                "plan through waypoints; the planner also publishes the result on planned_trajectory"),
)

_BY_KEY = {spec.key: spec for spec in TOPICS}


def topic(key: str) -> TopicSpec:
    """The topic with handle ``key``."""
    try:
        return _BY_KEY[key]
    except KeyError:
        raise ConfigError(f"unknown topic {key!r}; topics: {sorted(_BY_KEY)}") from None


def resolve_name(name: str, namespace: str = "") -> str:
    """ROS 2 name resolution: a relative ``name`` goes into ``namespace``."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def dds_topic_name(name: str, namespace: str = "", prefix: str = "rt") -> str:
    """The DDS topic of ROS name ``name``: ``rt/pose`` for ``pose`` in the root."""
    return prefix + resolve_name(name, namespace)
