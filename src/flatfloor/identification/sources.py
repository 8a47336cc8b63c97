"""Logs for identification from a run folder or a ROS 2 bag, as :class:`IdentLog`.

A run folder (``flatfloor run --out RUN_DIR``) gives ``y_meas`` (pose and wheel speed as
measured), ``valves`` and ``tau`` (as commanded) from ``timeseries.npz``. A bag (a run
folder's ``bag/``, or what a lab records on its platform with ``ros2 bag record``)
gives the same from the topics of :mod:`flatfloor.ros.interfaces`, each message at
its header stamp:

==========================  ================================  =========================
topic                       type                              used
==========================  ================================  =========================
``/pose``                   ``geometry_msgs/msg/PoseStamped``  x, y, yaw of the marker
``/joint_states``           ``sensor_msgs/msg/JointState``     velocity of ``reaction_wheel``
``/thrusters_command``      ``flatfloor_msgs/msg/ThrusterCommand``  valve states
``/wrench/reaction_wheel``  ``geometry_msgs/msg/WrenchStamped``     torque.z, wheel command
==========================  ================================  =========================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flatfloor.identification.data import IdentificationError, IdentLog
from flatfloor.io.runfolder import read_run

__all__ = ["BAG_TOPICS", "log_from_run", "log_from_bag", "load_log", "run_nominal"]

BAG_TOPICS = {"pose": "/pose", "joint_states": "/joint_states", "thrusters_command": "/thrusters_command",
              "wheel_command": "/wrench/reaction_wheel"}
"""The topics identification reads from a bag (flatfloor key -> ROS 2 name)."""


def log_from_run(path: str | Path) -> tuple[IdentLog, dict]:
    """The log of run folder ``path`` and its config."""
    run = read_run(path)
    s = run.series
    y = np.asarray(s["y_meas"], dtype=float)
    t = np.asarray(s["t"], dtype=float)
    log = IdentLog(t=t, pose=y[:, :3].copy(), wheel_t=t.copy(), wheel_speed=y[:, 6].copy(), cmd_t=t.copy(),
                   valves=np.asarray(s["valves"], dtype=bool), tau=np.asarray(s["tau"], dtype=float),
                   source=str(path))
    return log, run.config


def _bag_dir(path: Path) -> Path:
    if (path / "bag" / "metadata.yaml").is_file():
        return path / "bag"
    if path.suffix == ".mcap" or path.suffix == ".db3":
        return path.parent
    return path


def log_from_bag(path: str | Path, namespace: str = "") -> IdentLog:
    """The log of a rosbag2 folder (MCAP or sqlite3) with the topics of :data:`BAG_TOPICS`
    (relative names resolved in ``namespace``); an error names every missing topic."""
    from rosbags.highlevel import AnyReader

    from flatfloor.ros.codec import WHEEL_JOINT, quaternion_to_yaw, stamp_ns
    from flatfloor.ros.typestore import typestore

    root = _bag_dir(Path(path))
    if not (root / "metadata.yaml").is_file():
        raise IdentificationError(f"bag {path}: no metadata.yaml; pass a rosbag2 folder (ros2 bag record -o DIR) "
                                  "or a run folder")
    prefix = "/" + namespace.strip("/") if namespace.strip("/") else ""
    names = {k: (v if k == "clock" else prefix + v) for k, v in BAG_TOPICS.items()}
    pose_t, pose, wheel_t, wheel, cmd_t, valves, tau_t, tau = [], [], [], [], [], [], [], []
    with AnyReader([root], default_typestore=typestore()) as reader:
        have = {c.topic for c in reader.connections}
        missing = [f"{v} ({k})" for k, v in names.items() if v not in have]
        if missing:
            raise IdentificationError(f"bag {path}: missing topic(s) {', '.join(missing)}; record them "
                                      f"(docs/identification.md); the bag has {sorted(have)}")
        conns = [c for c in reader.connections if c.topic in names.values()]
        for conn, _, data in reader.messages(connections=conns):
            msg: Any = reader.deserialize(data, conn.msgtype)
            ts = stamp_ns(msg.header.stamp) * 1e-9
            if conn.topic == names["pose"]:
                p, q = msg.pose.position, msg.pose.orientation
                pose_t.append(ts)
                pose.append((p.x, p.y, quaternion_to_yaw(q.z, q.w)))
            elif conn.topic == names["joint_states"]:
                try:
                    k = list(msg.name).index(WHEEL_JOINT)
                except ValueError:
                    continue
                wheel_t.append(ts)
                wheel.append(float(msg.velocity[k]))
            elif conn.topic == names["thrusters_command"]:
                cmd_t.append(ts)
                valves.append(np.array(msg.valves, dtype=np.bool_))
            else:
                tau_t.append(ts)
                tau.append(float(msg.wrench.torque.z))
    empty = [k for k, v in (("pose", pose_t), ("joint_states", wheel_t), ("thrusters_command", cmd_t),
                            ("wheel_command", tau_t)) if not v]
    if empty:
        raise IdentificationError(f"bag {path}: no messages on {', '.join(names[k] for k in empty)}")
    order = np.argsort(pose_t, kind="stable")
    ct = np.asarray(cmd_t)
    co = np.argsort(ct, kind="stable")
    tt, tv = np.asarray(tau_t), np.asarray(tau)
    to = np.argsort(tt, kind="stable")
    idx = np.clip(np.searchsorted(tt[to], ct[co], side="right") - 1, 0, tt.size - 1)
    wo = np.argsort(wheel_t, kind="stable")
    return IdentLog(t=np.asarray(pose_t)[order], pose=np.asarray(pose, dtype=float)[order],
                    wheel_t=np.asarray(wheel_t)[wo], wheel_speed=np.asarray(wheel, dtype=float)[wo],
                    cmd_t=ct[co], valves=np.asarray(valves, dtype=bool)[co], tau=tv[to][idx], source=str(path))


def load_log(path: str | Path) -> tuple[IdentLog, dict | None]:
    """A run folder (with ``timeseries.npz``) or a bag; the run's config, None for a bag."""
    p = Path(path)
    if (p / "timeseries.npz").is_file():
        return log_from_run(p)
    if p.exists():
        return log_from_bag(p), None
    raise IdentificationError(f"{path}: no such run folder or bag")


def run_nominal(config: dict | None):
    """The nominal platform and the floor map a run folder's config names (None, None for a bag)."""
    if config is None:
        return None, None
    from flatfloor.model.floor import Floor
    from flatfloor.model.platform import Platform

    spec = config.get("platform", "default")
    platform = Platform.from_dict(spec, source="run config") if isinstance(spec, dict) else Platform.load(spec)
    return platform, Floor.load(str(config.get("floor", "flat")))
