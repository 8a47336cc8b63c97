"""ROS 2 bags (rosbag2, MCAP storage) of runs, written with rosbags.

Every run writes ``RUN_DIR/bag/`` (``bag.mcap`` and ``metadata.yaml``), readable by
``ros2 bag info``, Foxglove and PlotJuggler, with the topics and types of
:mod:`flatfloor.ros.interfaces` (topic names resolved in the root namespace, e.g.
``/pose``) and each message's sim-time stamp as its bag time:

- a run over ROS 2 nodes in real time (or any graph, e.g. the real platform's) is
  recorded as it happens by the recorder node (:class:`BagWriter` fed with the
  samples taken off DDS);
- an in-process run, and a lockstep run over nodes, is converted from its run folder
  by :func:`write_run_bag` (the same function for both, so their bags can be compared
  message for message): the
  series rows (one per measurement tick) give ``/clock``, the sensor topics,
  ``ground_truth/odom``, ``wrench/floor``, ``estimate`` and ``odom``; ``control`` is
  written at the controller's ticks and the two command topics at the modulator's
  ticks, as far as they fall on measurement ticks (else at every row, holding the
  value); the plan (``plan.json``) gives ``planned_trajectory`` and
  ``planned_path``; ``events.jsonl`` (runs over nodes) gives ``/rosout``. The
  estimate's covariance is not in the series: such a bag carries zeros there.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Final

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from flatfloor.core.errors import ConfigError
from flatfloor.core.messages import Estimate, Measurement, ValveCommand
from flatfloor.io.bagoptions import BagOptions
from flatfloor.io.runfolder import read_run, record_outputs
from flatfloor.ros import codec
from flatfloor.ros.interfaces import TOPICS, TopicSpec, resolve_name
from flatfloor.ros.typestore import typestore
from flatfloor.system.schedule import Schedule

__all__ = ["BAG_DIR", "BAG_VERSION", "BagWriter", "run_schedule", "write_run_bag", "offered_qos"]

BAG_DIR = "bag"
BAG_VERSION: Final = 8
"""rosbag2 metadata version written (the one ROS 2 Jazzy writes)."""

_INFINITE = QosTime(9223372036, 854775807)


def offered_qos(profile: str) -> list[Qos]:
    """The QoS a topic's publisher offers, as rosbag2 records it (for ``ros2 bag play``)."""
    durability = QosDurability.VOLATILE if profile == "default" else QosDurability.TRANSIENT_LOCAL
    depth = {"default": 10, "latched": 1, "rosout": 1000}[profile]
    return [Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, durability, _INFINITE, _INFINITE,
                QosLiveliness.AUTOMATIC, _INFINITE, False)]


def _clear(path: Path) -> None:
    """Remove an earlier bag at ``path`` (refusing to remove anything else)."""
    if not path.exists():
        return
    if not path.is_dir() or any(p.suffix not in (".mcap", ".yaml", ".db3") for p in path.iterdir()):
        raise ConfigError(f"{path} exists and is not a bag; remove it or choose another run folder")
    shutil.rmtree(path)


class BagWriter:
    """A rosbag2 (MCAP) with a connection per topic of :data:`TOPICS`.

    The MCAP chunks are zstd-compressed (rosbag2's storage-level compression, what
    ``ros2 bag record --storage-preset-profile zstd_fast`` writes; read by ``ros2 bag``,
    the ``mcap`` library, Foxglove and rosbags); a run's bag is about 6x smaller than
    uncompressed.

    Parameters
    ----------
    path : path
        The bag directory (an earlier bag there is replaced).
    topics : sequence of TopicSpec
        Topics to record (default: all).
    namespace : str
        ROS namespace the relative names are resolved in.
    epoch_ns : int
        Added to every record time given to :meth:`write` (ns): the bag time of sim
        time 0 (see :class:`flatfloor.io.bagoptions.BagOptions`). Header stamps inside
        the messages are not changed.
    """

    def __init__(self, path: str | Path, topics: tuple[TopicSpec, ...] = TOPICS, namespace: str = "",
                 epoch_ns: int = 0) -> None:
        self.path = Path(path)
        _clear(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        store = typestore()
        self.epoch_ns = int(epoch_ns)
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._connections = {}
        for spec in topics:
            self._connections[spec.key] = self._writer.add_connection(
                resolve_name(spec.name, namespace), spec.msgtype, typestore=store,
                offered_qos_profiles=offered_qos(spec.qos),
            )
        self._specs = {spec.key: spec for spec in topics}
        self._serialize = store.serialize_cdr
        self.counts = {spec.key: 0 for spec in topics}

    def write(self, key: str, ns: int, data: bytes | memoryview) -> None:
        """Write serialised CDR ``data`` on topic ``key`` at sim time ``ns`` (bag time
        ``epoch_ns + ns``)."""
        self._writer.write(self._connections[key], self.epoch_ns + int(ns), data)
        self.counts[key] += 1

    def write_message(self, key: str, ns: int, msg) -> None:
        """Serialise ``msg`` (rosbags) and write it."""
        self.write(key, ns, self._serialize(msg, self._specs[key].msgtype))

    def close(self) -> Path:
        """Finish the bag (writes ``metadata.yaml``); returns its path."""
        self._writer.close()
        return self.path

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_schedule(config: dict, duration: float) -> Schedule:
    """The loop's schedule of a run folder's config: its ``schedule`` section, or (a
    folder written before runs recorded it) the one its block rates declare."""
    if "schedule" in config:
        return Schedule.from_dict(config["schedule"])
    return Schedule.from_config(config, duration)


def write_run_bag(run_dir: str | Path, *, progress: Callable[[float, float], None] | None = None) -> Path:
    """Convert a run folder's series and plan into ``RUN_DIR/bag`` (see the module
    docstring); returns the bag's path. ``progress(done_s, total_s)`` is called now and
    then."""
    run = read_run(run_dir)
    s, config = run.series, run.config
    t = np.asarray(s["t"], dtype=float)
    trajectory = None
    if run.plan_path.is_file():
        from flatfloor.planning.protocol import Plan

        trajectory = Plan.load(run.plan_path).trajectory
    t0 = trajectory.t0 if trajectory is not None else (float(t[0]) if t.size else 0.0)
    schedule = run_schedule(config, float(t[-1] - t0) if t.size else 0.0)
    dt = schedule.dt
    clock = codec.SimClock(t0, dt)
    p_meas, p_ctrl, p_mod = schedule.measure, schedule.control, schedule.modulate
    ctrl_aligned, mod_aligned = p_ctrl % p_meas == 0, p_mod % p_meas == 0
    ticks = np.rint((t - t0) / dt).astype(np.int64)
    has_est, has_u = "x_est" in s, "u_cmd" in s
    disturbance = s.get("disturbance_est")
    no_cov = np.zeros((7, 7))
    total = float(t[-1] - t0) if t.size else 0.0
    report_every = max(1, t.size // 100)
    epoch = BagOptions.from_config(config).epoch_ns(run.metrics.get("started_unix_ns"))
    with BagWriter(Path(run_dir) / BAG_DIR, epoch_ns=epoch) as bag:
        if trajectory is not None:
            name = str(config.get("scenario") or "plan")
            plan_msg = codec.trajectory_message(trajectory, clock.t0_ns, name)
            bag.write_message("planned_trajectory", clock.t0_ns, plan_msg)
            bag.write_message("planned_path", clock.t0_ns, codec.path_message(trajectory, clock.t0_ns))
        for i, tick in enumerate(ticks):
            ns = clock.ns(int(tick))
            bag.write_message("clock", ns, codec.clock(ns))
            pose, twist, joint = codec.measurement_messages(Measurement(float(t[i]), s["y_meas"][i]), ns)
            bag.write_message("pose", ns, pose)
            bag.write_message("twist", ns, twist)
            bag.write_message("joint_states", ns, joint)
            bag.write_message("ground_truth", ns, codec.ground_truth(s["x_true"][i], ns))
            bag.write_message("floor_wrench", ns, codec.floor_wrench(s["floor_wrench"][i], ns))
            if has_est and np.all(np.isfinite(s["x_est"][i])):
                d = disturbance[i] if disturbance is not None else np.zeros(3)
                est = Estimate(float(t[i]), s["x_est"][i], no_cov, d)
                bag.write_message("estimate", ns, codec.estimate_message(est, ns))
                bag.write_message("odom", ns, codec.odometry(est.x, ns))
            if has_u and np.all(np.isfinite(s["u_cmd"][i])) and (tick % p_ctrl == 0 or not ctrl_aligned):
                bag.write_message("control", ns, codec.control_message(s["u_cmd"][i], ns))
            if tick % p_mod == 0 or not mod_aligned:
                valves, wheel = codec.command_messages(ValveCommand(s["valves"][i], float(s["tau"][i])), ns)
                bag.write_message("thrusters_command", ns, valves)
                bag.write_message("wheel_command", ns, wheel)
            if progress is not None and i % report_every == 0:
                progress(float(t[i] - t0), total)
        for event in read_events(run_dir):
            ns = round(float(event["t"]) * 1e9)
            level = event.get("level", "info")
            bag.write_message("rosout", ns, codec.log_message(ns, level if level in codec.LOG_LEVELS else "info",
                                                              str(event.get("node", "sim")), str(event["message"])))
    record_outputs(run_dir, sorted((Path(run_dir) / BAG_DIR).iterdir()))
    return Path(run_dir) / BAG_DIR


def read_events(run_dir: str | Path) -> list[dict]:
    """The events of ``RUN_DIR/events.jsonl`` (a run over nodes), or [] if none."""
    path = Path(run_dir) / "events.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]



