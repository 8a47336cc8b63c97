"""flatfloor's messages <-> ROS 2 messages (rosbags message objects).

Every conversion that a lockstep run depends on is exact: doubles go through as
doubles, and the measured yaw goes through the quaternion of ``PoseStamped`` without
losing a bit (:func:`yaw_to_quaternion` picks, among the unit quaternions within a few
ulps of ``(cos theta/2, sin theta/2)``, one that :func:`quaternion_to_yaw` maps back
to the same double). Times are integer nanoseconds of sim time from
:class:`SimClock`, so a stamp names a plant tick without rounding.

Frames: ``world`` (the floor's frame, in which mocap reports pose and velocity) and
``base_link`` (the platform). ``nav_msgs/Odometry`` twists are in ``base_link`` as
REP 105 asks; everything else stays in ``world`` as flatfloor computes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.messages import Y_CHANNELS, Estimate, Measurement, ThrusterHealth, ValveCommand
from flatfloor.core.signals import NX, X
from flatfloor.core.trajectory import Trajectory
from flatfloor.ros.typestore import typestore
from flatfloor.sim.sensors.config import SensorConfig

__all__ = [
    "WORLD_FRAME", "BODY_FRAME", "WHEEL_JOINT", "SimClock", "yaw_to_quaternion", "quaternion_to_yaw",
    "stamp", "stamp_ns", "header", "clock", "measurement_messages", "measurement_from", "ground_truth",
    "estimate_message", "estimate_from", "safe_stop_from", "health_from", "same_health", "odometry", "control_message", "control_from", "command_messages",
    "command_from", "floor_wrench", "trajectory_message", "trajectory_from", "path_message", "log_message",
    "LOG_LEVELS", "clock_payloads", "measurement_payloads", "odometry_payloads", "floor_wrench_payloads",
    "estimate_payloads", "control_payloads", "command_payloads", "imu_variances", "imu_message", "imu_from",
    "imu_payloads",
]

WORLD_FRAME = "world"
BODY_FRAME = "base_link"
WHEEL_JOINT = "reaction_wheel"
LOG_LEVELS = {"debug": 10, "info": 20, "warn": 30, "error": 40, "fatal": 50}
"""``rcl_interfaces/msg/Log`` severities."""

_NS = 1_000_000_000


def _t(name: str):
    return typestore().types[name]


@dataclass(frozen=True)
class SimClock:
    """Plant ticks <-> sim time: ``t = t0 + tick * dt`` (s, the loop's own float
    arithmetic) and ``stamp = t0_ns + tick * dt_ns`` (integer ns, exact).

    Attributes
    ----------
    t0 : float
        Start of the run (s): the trajectory's first time.
    dt : float
        Plant step (s); must be a whole number of nanoseconds.
    """

    t0: float
    dt: float

    def __post_init__(self) -> None:
        dt_ns = round(self.dt * _NS)
        if dt_ns < 1 or abs(dt_ns - self.dt * _NS) > 1e-3:
            raise ValueError(f"plant.dt = {self.dt} s is not a whole number of nanoseconds; use e.g. 0.001")

    @property
    def t0_ns(self) -> int:
        return round(self.t0 * _NS)

    @property
    def dt_ns(self) -> int:
        return round(self.dt * _NS)

    def time(self, tick: int) -> float:
        """Sim time of ``tick`` (s), computed as the loop computes it."""
        return self.t0 + tick * self.dt

    def ns(self, tick: int) -> int:
        """Stamp of ``tick`` (ns)."""
        return self.t0_ns + tick * self.dt_ns

    def tick(self, ns: int) -> int | None:
        """The tick a stamp names, or None if it falls between ticks."""
        q, r = divmod(ns - self.t0_ns, self.dt_ns)
        return int(q) if r == 0 else None


# ---------------------------------------------------------------------- time, yaw
def stamp(ns: int):
    """``builtin_interfaces/Time`` of ``ns`` nanoseconds (nanosec always in [0, 1e9))."""
    sec, nanosec = divmod(int(ns), _NS)
    return _t("builtin_interfaces/msg/Time")(sec, nanosec)


def stamp_ns(time_msg) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(time_msg.sec) * _NS + int(time_msg.nanosec)


def header(ns: int, frame: str = WORLD_FRAME):
    return _t("std_msgs/msg/Header")(stamp(ns), frame)


def clock(ns: int):
    """``rosgraph_msgs/Clock`` at ``ns``."""
    return _t("rosgraph_msgs/msg/Clock")(stamp(ns))


def quaternion_to_yaw(z: float, w: float) -> float:
    """Yaw (rad) of a rotation about z given by quaternion ``(0, 0, z, w)``."""
    return 2.0 * math.atan2(z, w)


def yaw_to_quaternion(theta: float) -> tuple[float, float]:
    """``(z, w)`` of the rotation by ``theta`` about z, chosen so that
    :func:`quaternion_to_yaw` returns ``theta`` exactly (for ``theta`` in [-pi, pi];
    other angles come back wrapped). The pair is a unit quaternion to 1e-16."""
    theta = float(theta)
    z, w = math.sin(0.5 * theta), math.cos(0.5 * theta)
    if not -math.pi <= theta <= math.pi or quaternion_to_yaw(z, w) == theta:
        return z, w
    for steps in range(1, 8):
        for direction in (math.inf, -math.inf):
            zn, wn = z, w
            for _ in range(steps):
                zn = math.nextafter(zn, direction)
                wn = math.nextafter(wn, direction)
            if quaternion_to_yaw(zn, w) == theta:
                return zn, w
            if quaternion_to_yaw(z, wn) == theta:
                return z, wn
    return z, w  # not reached for the angles a wrap produces; off by an ulp at worst


def _quaternion(theta: float):
    z, w = yaw_to_quaternion(theta)
    return _t("geometry_msgs/msg/Quaternion")(0.0, 0.0, z, w)


def _vector(x: float, y: float, z: float):
    return _t("geometry_msgs/msg/Vector3")(float(x), float(y), float(z))


def _pose(x: float, y: float, theta: float):
    return _t("geometry_msgs/msg/Pose")(_t("geometry_msgs/msg/Point")(float(x), float(y), 0.0), _quaternion(theta))


def _twist(vx: float, vy: float, wz: float):
    return _t("geometry_msgs/msg/Twist")(_vector(vx, vy, 0.0), _vector(0.0, 0.0, wz))


# ---------------------------------------------------------------------- sensors
def measurement_messages(measurement: Measurement, ns: int) -> tuple:
    """Mocap and encoder sample -> ``(PoseStamped, TwistStamped, JointState)``: pose and
    velocity in ``world``, the wheel's speed relative to the body as the velocity of
    joint ``reaction_wheel``. A channel that was not sampled (a lost mocap frame) is
    sent as NaN, as mocap drivers report a lost rigid body; :func:`measurement_from`
    turns it back into a missing channel."""
    y = measurement.y
    if measurement.channels is not None and not all(measurement.fresh(name) for name in Y_CHANNELS):
        y = y.copy()
        for name, rows in Y_CHANNELS.items():
            if not measurement.fresh(name):
                y[list(rows)] = np.nan
    hdr = header(ns, WORLD_FRAME)
    pose = _t("geometry_msgs/msg/PoseStamped")(hdr, _pose(y[X.x], y[X.y], y[X.theta]))
    twist = _t("geometry_msgs/msg/TwistStamped")(hdr, _twist(y[X.xdot], y[X.ydot], y[X.thetadot]))
    joint = _t("sensor_msgs/msg/JointState")(
        header(ns, BODY_FRAME), [WHEEL_JOINT], np.zeros(0), np.array([float(y[X.omega_rw])]), np.zeros(0)
    )
    return pose, twist, joint


def measurement_from(pose, twist, joint, t: float, imu=None) -> Measurement:
    """The :class:`~flatfloor.sim.sensors.Measurement` at ``t`` (s) the three messages
    carry, with the IMU's channels (:func:`imu_from`) when an ``imu`` sample is given:
    then ``channels`` lists every fresh channel, as the sensor suite's does."""
    y = np.empty(NX)
    p, q = pose.pose.position, pose.pose.orientation
    y[X.x], y[X.y], y[X.theta] = p.x, p.y, quaternion_to_yaw(q.z, q.w)
    lin, ang = twist.twist.linear, twist.twist.angular
    y[X.xdot], y[X.ydot], y[X.thetadot] = lin.x, lin.y, ang.z
    try:
        index = list(joint.name).index(WHEEL_JOINT)
    except ValueError:
        raise ValueError(f"joint_states: no joint named {WHEEL_JOINT!r} (got {list(joint.name)})") from None
    y[X.omega_rw] = joint.velocity[index]
    if imu is None and np.all(np.isfinite(y)):
        return Measurement(t, y)
    fresh = {name: y[list(rows)] for name, rows in Y_CHANNELS.items() if np.all(np.isfinite(y[list(rows)]))}
    if imu is not None:
        fresh.update(imu_from(imu))
    return Measurement(t, y, fresh)  # NaN channels were not sampled (a lost mocap frame)


def imu_variances(sensors: SensorConfig) -> tuple[float, float]:
    """Per-sample white-noise variances of the configured IMU, ``(gyro (rad/s)^2,
    accelerometer per axis (m/s^2)^2)``: noise density squared times the IMU's rate
    (:mod:`flatfloor.sim.sensors.imu`: per-sample sigma ``sigma / sqrt(T)``). The biases
    are not in them (they are the filter's to estimate)."""
    imu = sensors.imu
    rate = imu.rate_hz or sensors.rate_hz
    return imu.gyro_sigma**2 * rate, imu.accel_sigma**2 * rate


def imu_message(gyro: float, accel: np.ndarray, ns: int, variances: tuple[float, float] = (0.0, 0.0)):
    """An IMU sample -> ``sensor_msgs/Imu`` in ``base_link``: ``gyro`` (rad/s) as
    ``angular_velocity.z``, ``accel`` (2,) (m/s^2) as ``linear_acceleration.x/y``.

    Covariances per REP 145: no orientation is given, so ``orientation_covariance[0]``
    is -1 (the orientation, identity, is to be ignored); ``angular_velocity_covariance``
    has the gyro's variance at z-z and ``linear_acceleration_covariance`` the
    accelerometer's at x-x and y-y (``variances``, :func:`imu_variances`); every other
    entry is 0, unknown: the planar IMU does not measure x/y rates or z acceleration,
    sent as 0."""
    accel = np.asarray(accel, dtype=float)
    orientation_cov = np.zeros(9)
    orientation_cov[0] = -1.0
    rate_cov, accel_cov = np.zeros(9), np.zeros(9)
    rate_cov[8] = variances[0]
    accel_cov[0] = accel_cov[4] = variances[1]
    return _t("sensor_msgs/msg/Imu")(
        header(ns, BODY_FRAME), _t("geometry_msgs/msg/Quaternion")(0.0, 0.0, 0.0, 1.0), orientation_cov,
        _vector(0.0, 0.0, gyro), rate_cov, _vector(accel[0], accel[1], 0.0), accel_cov,
    )


def imu_from(msg) -> dict[str, np.ndarray]:
    """The channels a ``sensor_msgs/Imu`` carries: ``{"gyro": (1,), "accel": (2,)}``."""
    a = msg.linear_acceleration
    return {"gyro": np.array([float(msg.angular_velocity.z)]), "accel": np.array([float(a.x), float(a.y)])}


_POSE_ROWS = np.array([X.x, X.y, X.theta])
_TWIST_ROWS = np.array([X.xdot, X.ydot, X.thetadot])
_ROS6 = np.array([0, 1, 5])  # x, y, rz in ROS's (x, y, z, rx, ry, rz) covariance
_ROS6_FLAT = (6 * _ROS6[:, None] + _ROS6[None, :]).reshape(-1)


def _covariance6(c3: np.ndarray | None) -> np.ndarray:
    """A 6 x 6 ROS covariance (x, y, z, rx, ry, rz), flat, from a planar 3 x 3 one (x, y, yaw)."""
    out = np.zeros(36)
    if c3 is not None:
        out[_ROS6_FLAT] = c3.reshape(-1)
    return out


def odometry(x: np.ndarray, ns: int, covariance: np.ndarray | None = None):
    """``nav_msgs/Odometry`` of a state ``x`` (7,): pose in ``world``, twist in
    ``base_link`` (REP 105); covariances from the 7 x 7 ``covariance`` if given."""
    theta = float(x[X.theta])
    c, s = math.cos(theta), math.sin(theta)
    vx, vy = c * x[X.xdot] + s * x[X.ydot], -s * x[X.xdot] + c * x[X.ydot]
    pose_cov = twist_cov = None
    if covariance is not None:
        pose_cov = covariance[_POSE_ROWS][:, _POSE_ROWS]
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        twist_cov = rot @ covariance[_TWIST_ROWS][:, _TWIST_ROWS] @ rot.T
    wrapped = (theta + math.pi) % (2.0 * math.pi) - math.pi
    return _t("nav_msgs/msg/Odometry")(
        header(ns, WORLD_FRAME),
        BODY_FRAME,
        _t("geometry_msgs/msg/PoseWithCovariance")(_pose(x[X.x], x[X.y], wrapped), _covariance6(pose_cov)),
        _t("geometry_msgs/msg/TwistWithCovariance")(_twist(vx, vy, x[X.thetadot]), _covariance6(twist_cov)),
    )


def ground_truth(x: np.ndarray, ns: int):
    """The simulator's true state as ``nav_msgs/Odometry`` (topic ``ground_truth/odom``)."""
    return odometry(x, ns)


def floor_wrench(wrench: np.ndarray, ns: int):
    """The floor's push ``[F_x, F_y, M_z]`` (world frame) as ``geometry_msgs/WrenchStamped``."""
    return _t("geometry_msgs/msg/WrenchStamped")(
        header(ns, WORLD_FRAME),
        _t("geometry_msgs/msg/Wrench")(_vector(wrench[0], wrench[1], 0.0), _vector(0.0, 0.0, wrench[2])),
    )


# ---------------------------------------------------------------------- estimate
def _health_fields(health: ThrusterHealth | None) -> tuple[np.ndarray, np.ndarray]:
    """A believed health as the messages carry it: empty arrays when all are healthy."""
    if health is None or health.healthy:
        return np.zeros(0, dtype=float), np.zeros(0, dtype=bool)
    return np.array(health.efficiency, dtype=float), np.array(health.stuck_open, dtype=bool)


def health_from(msg) -> ThrusterHealth | None:
    """The thruster health an ``Estimate`` or ``ContinuousCommand`` carries; None when
    it carries none (every thruster healthy)."""
    efficiency = np.asarray(msg.thruster_efficiency, dtype=float)
    if efficiency.size == 0:
        return None
    return ThrusterHealth(efficiency.copy(), np.array(msg.thruster_stuck_open, dtype=bool))


def same_health(a: ThrusterHealth | None, b: ThrusterHealth | None) -> bool:
    """True when two believed healths (None: all healthy, as a message without one) are the same."""
    if a is None or b is None:
        return a is b
    return bool(np.array_equal(a.efficiency, b.efficiency) and np.array_equal(a.stuck_open, b.stuck_open))


def estimate_message(estimate: Estimate, ns: int, health: ThrusterHealth | None = None,
                     safe_stop: dict | None = None):
    """:class:`~flatfloor.core.interfaces.Estimate` -> ``flatfloor_msgs/Estimate`` (exact),
    with the thruster ``health`` the detector believes (none: all healthy) and the
    ``safe_stop`` under way (:func:`flatfloor.system.fault_response.safe_stop_for`; none: none)."""
    stop = (np.array([safe_stop["t_start"], safe_stop["t_end"], *safe_stop["x_start"]], dtype=float)
            if safe_stop is not None else np.zeros(0, dtype=float))
    return _t("flatfloor_msgs/msg/Estimate")(
        header(ns, WORLD_FRAME),
        np.array(estimate.x, dtype=float),
        np.array(estimate.covariance, dtype=float).reshape(NX * NX),
        np.array(estimate.disturbance, dtype=float),
        *_health_fields(health),
        stop,
    )


def safe_stop_from(msg) -> dict | None:
    """The safe stop an ``Estimate`` carries, ``{t_start, t_end, x_start}`` (exact), or None."""
    values = np.asarray(msg.safe_stop, dtype=float)
    if values.size == 0:
        return None
    if values.size != 2 + NX:
        raise ValueError(f"Estimate.safe_stop must be empty or [t_start, t_end, x_start ({NX})], got {values.size} values")
    return {"t_start": float(values[0]), "t_end": float(values[1]), "x_start": [float(v) for v in values[2:]]}


def estimate_from(msg, t: float) -> Estimate:
    """``flatfloor_msgs/Estimate`` -> :class:`Estimate` at time ``t`` (s)."""
    return Estimate(t, np.array(msg.state, dtype=float), np.array(msg.covariance, dtype=float).reshape(NX, NX),
                    np.array(msg.disturbance, dtype=float))


# ---------------------------------------------------------------------- commands
def control_message(u: np.ndarray, ns: int, health: ThrusterHealth | None = None):
    """Continuous input ``u = [tau, f_0, ...]`` -> ``flatfloor_msgs/ContinuousCommand``,
    with the thruster ``health`` it was allocated for (none: all healthy)."""
    u = np.asarray(u, dtype=float)
    return _t("flatfloor_msgs/msg/ContinuousCommand")(header(ns, BODY_FRAME), float(u[0]), u[1:].copy(),
                                                      *_health_fields(health))


def control_from(msg) -> np.ndarray:
    """``flatfloor_msgs/ContinuousCommand`` -> ``u`` (nu,)."""
    return np.concatenate(([msg.wheel_torque], np.asarray(msg.thrust, dtype=float)))


def command_messages(command: ValveCommand, ns: int) -> tuple:
    """:class:`ValveCommand` -> ``(flatfloor_msgs/ThrusterCommand, geometry_msgs/WrenchStamped)``:
    the valves on ``thrusters_command``, the wheel torque as ``torque.z`` in
    ``base_link`` on ``wrench/reaction_wheel``."""
    hdr = header(ns, BODY_FRAME)
    valves = _t("flatfloor_msgs/msg/ThrusterCommand")(hdr, np.array(command.valves, dtype=bool))
    wheel = _t("geometry_msgs/msg/WrenchStamped")(
        hdr, _t("geometry_msgs/msg/Wrench")(_vector(0.0, 0.0, 0.0), _vector(0.0, 0.0, command.tau))
    )
    return valves, wheel


def command_from(valves_msg, wheel_msg) -> ValveCommand:
    """The two command messages -> :class:`ValveCommand`."""
    return ValveCommand(np.array(valves_msg.valves, dtype=bool), float(wheel_msg.wrench.torque.z))


# ---------------------------------------------------------------------- plans
def trajectory_message(trajectory: Trajectory, ns: int, name: str = "plan"):
    """:class:`~flatfloor.core.trajectory.Trajectory` -> ``flatfloor_msgs/Trajectory`` (exact)."""
    return _t("flatfloor_msgs/msg/Trajectory")(
        header(ns, WORLD_FRAME), str(name), int(trajectory.nu),
        np.array(trajectory.t), np.array(trajectory.x).reshape(-1), np.array(trajectory.u).reshape(-1),
        np.array(trajectory.xdot).reshape(-1),
    )


def trajectory_from(msg) -> Trajectory:
    """``flatfloor_msgs/Trajectory`` -> :class:`Trajectory`; a clear error if the arrays
    do not fit together."""
    t = np.asarray(msg.t, dtype=float)
    k, nu = t.size, int(msg.nu)
    sizes = {"x": (len(msg.x), k * NX), "u": (len(msg.u), k * nu), "xdot": (len(msg.xdot), k * NX)}
    for field_name, (got, want) in sizes.items():
        if got != want:
            raise ValueError(f"planned_trajectory: '{field_name}' has {got} values, expected {want} "
                             f"({k} knots x {NX if field_name != 'u' else nu})")
    return Trajectory(t, np.asarray(msg.x).reshape(k, NX), np.asarray(msg.u).reshape(k, nu),
                      np.asarray(msg.xdot).reshape(k, NX))


def path_message(trajectory: Trajectory, ns: int, step: float = 0.5):
    """``nav_msgs/Path`` through the plan's states every ``step`` seconds (for viewers);
    each pose stamped with its planned time."""
    n = max(2, int(math.floor(trajectory.duration / step)) + 1)
    times = np.linspace(trajectory.t0, trajectory.tf, n)
    states = trajectory.state_at(times)
    pose_stamped = _t("geometry_msgs/msg/PoseStamped")
    poses = [pose_stamped(header(round(tk * _NS), WORLD_FRAME), _pose(s[X.x], s[X.y], s[X.theta]))
             for tk, s in zip(times, states)]
    return _t("nav_msgs/msg/Path")(header(ns, WORLD_FRAME), poses)


# ---------------------------------------------------------------------- logs
def log_message(ns: int, level: str, node: str, text: str, function: str = ""):
    """``rcl_interfaces/Log`` (the ``/rosout`` message) from node ``node``."""
    return _t("rcl_interfaces/msg/Log")(stamp(ns), LOG_LEVELS[level], node, text, "", function, 0)



# ---------------------------------------------------------------------- many at once
# The same conversions for a whole series (a bag written from a run folder): each
# builds a template message with the function above and writes the numbers of every
# row into copies of its bytes (flatfloor.ros.cdr_batch); the tests check the bytes
# against rosbags' serialisation of the messages made one by one.
def _stamp_columns(ns: np.ndarray, prefix: str = "header.stamp") -> dict[str, np.ndarray]:
    sec, nanosec = np.divmod(np.asarray(ns, dtype=np.int64), _NS)
    return {f"{prefix}.sec": sec, f"{prefix}.nanosec": nanosec}


def _quaternions(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`yaw_to_quaternion` of every angle: the same doubles (libm's sine and
    cosine, and the ulp search for the few angles whose pair does not map back)."""
    theta = np.asarray(theta, dtype=float)
    half = (0.5 * theta).tolist()
    z = np.fromiter(map(math.sin, half), dtype=float, count=theta.size)
    w = np.fromiter(map(math.cos, half), dtype=float, count=theta.size)
    back = 2.0 * np.fromiter(map(math.atan2, z.tolist(), w.tolist()), dtype=float, count=theta.size)
    for k in np.flatnonzero((back != theta) & (np.abs(theta) <= math.pi)).tolist():
        z[k], w[k] = yaw_to_quaternion(float(theta[k]))
    return z, w


def _pack(msgtype: str, template, n: int, columns: dict[str, np.ndarray]) -> np.ndarray:
    from flatfloor.ros.cdr_batch import layout

    return layout(msgtype, template).pack(n, columns)


def clock_payloads(ns: np.ndarray) -> np.ndarray:
    """CDR of :func:`clock` at each stamp, ``(n, size)`` uint8."""
    return _pack("rosgraph_msgs/msg/Clock", clock(0), len(ns), _stamp_columns(ns, "clock"))


def measurement_payloads(y: np.ndarray, ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CDR of :func:`measurement_messages` of each row of ``y`` (n, 7), every channel
    as it is (a NaN stays NaN): ``(pose, twist, joint_states)``."""
    n = len(ns)
    pose_t, twist_t, joint_t = measurement_messages(Measurement(0.0, np.zeros(NX)), 0)
    stamps = _stamp_columns(ns)
    z, w = _quaternions(y[:, X.theta])
    pose = _pack("geometry_msgs/msg/PoseStamped", pose_t, n, {
        **stamps, "pose.position.x": y[:, X.x], "pose.position.y": y[:, X.y], "pose.orientation.z": z,
        "pose.orientation.w": w})
    twist = _pack("geometry_msgs/msg/TwistStamped", twist_t, n, {
        **stamps, "twist.linear.x": y[:, X.xdot], "twist.linear.y": y[:, X.ydot],
        "twist.angular.z": y[:, X.thetadot]})
    joint = _pack("sensor_msgs/msg/JointState", joint_t, n, {**stamps, "velocity": y[:, X.omega_rw]})
    return pose, twist, joint


def odometry_payloads(x: np.ndarray, ns: np.ndarray) -> np.ndarray:
    """CDR of :func:`odometry` (no covariance) of each state row of ``x`` (n, 7)."""
    theta = np.asarray(x[:, X.theta], dtype=float)
    listed = theta.tolist()
    c = np.array([math.cos(v) for v in listed], dtype=float)
    s = np.array([math.sin(v) for v in listed], dtype=float)
    vx, vy = c * x[:, X.xdot] + s * x[:, X.ydot], -s * x[:, X.xdot] + c * x[:, X.ydot]
    z, w = _quaternions((theta + math.pi) % (2.0 * math.pi) - math.pi)
    return _pack("nav_msgs/msg/Odometry", odometry(np.zeros(NX), 0), len(ns), {
        **_stamp_columns(ns), "pose.pose.position.x": x[:, X.x], "pose.pose.position.y": x[:, X.y],
        "pose.pose.orientation.z": z, "pose.pose.orientation.w": w, "twist.twist.linear.x": vx,
        "twist.twist.linear.y": vy, "twist.twist.angular.z": x[:, X.thetadot]})


def floor_wrench_payloads(wrench: np.ndarray, ns: np.ndarray) -> np.ndarray:
    """CDR of :func:`floor_wrench` of each row of ``wrench`` (n, 3)."""
    return _pack("geometry_msgs/msg/WrenchStamped", floor_wrench(np.zeros(3), 0), len(ns), {
        **_stamp_columns(ns), "wrench.force.x": wrench[:, 0], "wrench.force.y": wrench[:, 1],
        "wrench.torque.z": wrench[:, 2]})


def estimate_payloads(x: np.ndarray, disturbance: np.ndarray, ns: np.ndarray) -> np.ndarray:
    """CDR of :func:`estimate_message` of each row (state (n, 7), disturbance (n, 3)),
    the covariance zero (a run folder does not keep it)."""
    template = estimate_message(Estimate(0.0, np.zeros(NX), np.zeros((NX, NX)), np.zeros(3)), 0)
    return _pack("flatfloor_msgs/msg/Estimate", template, len(ns),
                 {**_stamp_columns(ns), "state": x, "disturbance": disturbance})


def control_payloads(u: np.ndarray, ns: np.ndarray) -> np.ndarray:
    """CDR of :func:`control_message` of each row of ``u`` (n, nu)."""
    return _pack("flatfloor_msgs/msg/ContinuousCommand", control_message(np.zeros(u.shape[1]), 0), len(ns),
                 {**_stamp_columns(ns), "wheel_torque": u[:, 0], "thrust": u[:, 1:]})


def command_payloads(valves: np.ndarray, tau: np.ndarray, ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CDR of :func:`command_messages` of each row (valves (n, m) bool, torque (n,)):
    ``(thrusters_command, wrench/reaction_wheel)``."""
    valves_t, wheel_t = command_messages(ValveCommand(np.zeros(valves.shape[1], dtype=bool), 0.0), 0)
    stamps = _stamp_columns(ns)
    return (_pack("flatfloor_msgs/msg/ThrusterCommand", valves_t, len(ns), {**stamps, "valves": valves}),
            _pack("geometry_msgs/msg/WrenchStamped", wheel_t, len(ns), {**stamps, "wrench.torque.z": tau}))


def imu_payloads(gyro: np.ndarray, accel: np.ndarray, ns: np.ndarray,
                 variances: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """CDR of :func:`imu_message` of each IMU sample (gyro (n,), accel (n, 2))."""
    return _pack("sensor_msgs/msg/Imu", imu_message(0.0, np.zeros(2), 0, variances), len(ns), {
        **_stamp_columns(ns), "angular_velocity.z": gyro, "linear_acceleration.x": accel[:, 0],
        "linear_acceleration.y": accel[:, 1]})
