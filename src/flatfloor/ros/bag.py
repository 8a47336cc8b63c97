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
  message for message; ``flatfloor run`` makes the same bytes from the loop's rows
  while it runs, through :class:`RunBag`, which :func:`write_run_bag` uses too): the
  series rows (one per measurement tick) give ``/clock``, the sensor topics (``imu``,
  with the IMU enabled, at the rows where it sampled: ``imu_gyro`` finite),
  ``ground_truth/odom``, ``wrench/floor``, ``estimate`` and ``odom``; ``control`` is
  written at the controller's ticks and the two command topics at the modulator's
  ticks, as far as they fall on measurement ticks (else at every row, holding the
  value); the plan (``plan.json``) gives ``planned_trajectory`` and
  ``planned_path``; ``events.jsonl`` (runs over nodes) gives ``/rosout``. The
  estimate's covariance is not in the series: such a bag carries zeros there.
  The series topics are packed a topic at a time (:mod:`flatfloor.ros.cdr_batch`,
  the bytes rosbags' serializer writes) and their chunks built in bulk
  (:meth:`BagWriter.write_batches`); rosbags writes the schemas, channels, summary
  and ``metadata.yaml``.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from io import BytesIO
from pathlib import Path
from typing import Any, Final

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from flatfloor.core.errors import ConfigError
from flatfloor.io.bagoptions import BagOptions
from flatfloor.io.runfolder import read_run, record_outputs
from flatfloor.ros import codec
from flatfloor.ros.interfaces import TOPICS, TopicSpec, resolve_name, run_topics
from flatfloor.ros.typestore import typestore
from flatfloor.sim.sensors.config import SensorConfig
from flatfloor.system.schedule import Schedule

__all__ = ["BAG_DIR", "BAG_VERSION", "BagWriter", "RunBag", "run_schedule", "write_run_bag", "offered_qos"]

BAG_DIR = "bag"
BAG_VERSION: Final = 8
"""rosbag2 metadata version written (the one ROS 2 Jazzy writes)."""

_INFINITE = QosTime(9223372036, 854775807)

Batch = tuple[str, np.ndarray, np.ndarray]
"""``(topic key, stamps (n,) ns, payloads (n, size) uint8)``: one topic's messages."""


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
        self._stream: _ChunkStream | None = None

    def write(self, key: str, ns: int, data: bytes | memoryview) -> None:
        """Write serialised CDR ``data`` on topic ``key`` at sim time ``ns`` (bag time
        ``epoch_ns + ns``), after any messages of :meth:`write_batches` still waiting."""
        if self._stream is not None:
            self.flush_batches()
        self._writer.write(self._connections[key], self.epoch_ns + int(ns), data)
        self.counts[key] += 1

    def write_message(self, key: str, ns: int, msg) -> None:
        """Serialise ``msg`` (rosbags) and write it."""
        self.write(key, ns, self._serialize(msg, self._specs[key].msgtype))

    def write_batches(self, batches: Sequence[Batch]) -> None:
        """Write many messages at once: each batch is one topic's stamps (sim time, ns)
        and CDR payloads (:mod:`flatfloor.ros.cdr_batch`); all are merged by stamp (equal
        stamps in the order of ``batches``) and written as zstd chunks, their MCAP
        records and indexes built as arrays (rosbags' storage writes one message at a
        time, ~40x slower for a run's bag).

        Successive calls continue one stream (for a run written as its rows come, each
        call's stamps after the last call's): a chunk is closed after the message whose
        running byte count reaches the next multiple of :data:`_CHUNK_BYTES` (about
        1 MiB), counted over the whole stream, and the messages after the last such
        point wait for the next call, :meth:`flush_batches`, a one-by-one
        :meth:`write` or :meth:`close`. So the chunks, and the bag's bytes, are the
        same however the stream's messages were split into calls."""
        storage: Any = self._writer.storage  # rosbags' McapWriter (its chunk list, file and statistics)
        if storage is None or not hasattr(storage, "chunks"):
            raise RuntimeError(f"{self.path}: write_batches needs an open MCAP bag")
        records, stamps, widths = [], [], []
        for key, ns, payloads in batches:
            n, size = payloads.shape
            rec = np.empty((n, _MESSAGE_HEAD.itemsize + size), dtype=np.uint8)
            head = rec[:, :_MESSAGE_HEAD.itemsize].view(_MESSAGE_HEAD).reshape(n)
            log = self.epoch_ns + np.asarray(ns, dtype=np.int64)
            head["op"], head["length"], head["channel"], head["sequence"] = 0x05, rec.shape[1] - 9, \
                self._connections[key].id, 0
            head["log_time"], head["publish_time"] = log, log
            rec[:, _MESSAGE_HEAD.itemsize:] = payloads
            records.append(rec)
            stamps.append(log)
            widths.append(rec.shape[1])
            self.counts[key] += n
        if not records or not sum(len(r) for r in records):
            return
        if self._stream is None:
            if storage.chunk.bio.tell():  # messages written one by one before: their own chunk first
                storage.close_chunk()
            self._stream = _ChunkStream()
        which = np.concatenate([np.full(len(r), k) for k, r in enumerate(records)])
        local = np.concatenate([np.arange(len(r)) for r in records])
        log = np.concatenate(stamps)
        order = np.argsort(log, kind="stable")
        which, local, log = which[order], local[order], log[order]
        sizes = np.asarray(widths, dtype=np.int64)[which]
        channels = np.asarray([self._connections[key].id for key, _, _ in batches], dtype=np.uint16)[which]
        views = [memoryview(r.tobytes()) for r in records]
        parts = [views[k][j * widths[k]:(j + 1) * widths[k]] for k, j in zip(which.tolist(), local.tolist())]
        for data, chunk_channels, chunk_log, offsets in self._stream.add(parts, sizes, channels, log):
            _write_chunk(storage, data, chunk_channels, chunk_log, offsets)
        for rec, (key, _, _) in zip(records, batches):
            if len(rec):
                cid = self._connections[key].id
                storage.channel_stats[cid] += len(rec)
                self._writer.counts[cid] += len(rec)
        lo, hi = int(log.min()), int(log.max())
        storage.message_start_time = min(storage.message_start_time, lo)
        storage.message_end_time = max(storage.message_end_time, hi)
        self._writer.min_timestamp = min(self._writer.min_timestamp, lo)
        self._writer.max_timestamp = max(self._writer.max_timestamp, hi)

    def flush_batches(self) -> None:
        """Write the messages of :meth:`write_batches` still waiting for their chunk to
        fill as a last chunk, and end that stream (the next call starts another)."""
        stream, self._stream = self._stream, None
        if stream is not None and (last := stream.rest()) is not None:
            _write_chunk(self._writer.storage, *last)

    def close(self) -> Path:
        """Finish the bag (writes ``metadata.yaml``); returns its path."""
        self.flush_batches()
        self._writer.close()
        return self.path

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_MESSAGE_HEAD = np.dtype({"names": ["op", "length", "channel", "sequence", "log_time", "publish_time"],
                          "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"], "offsets": [0, 1, 9, 11, 15, 23],
                          "itemsize": 31})
"""An MCAP Message record up to its data: opcode, record length, channel, sequence, times."""
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
_CHUNK_BYTES = 1 << 20
"""Uncompressed size after which a chunk is closed (rosbags' and rosbag2's order of size)."""


class _ChunkStream:
    """Where :meth:`BagWriter.write_batches`' messages are cut into chunks: after the
    message whose running byte count (over the whole stream) reaches the next
    multiple of :data:`_CHUNK_BYTES`. Keeps the messages since the last cut."""

    def __init__(self) -> None:
        self._total = 0  # bytes of the stream's messages so far
        self._parts: list[memoryview] = []
        self._sizes: list[np.ndarray] = []
        self._channels: list[np.ndarray] = []
        self._log: list[np.ndarray] = []

    def add(self, parts: list[memoryview], sizes: np.ndarray, channels: np.ndarray,
            log: np.ndarray) -> list[tuple[bytes, np.ndarray, np.ndarray, np.ndarray]]:
        """Take the next messages (record bytes, sizes, channels, log times, in stream
        order); returns the chunks now complete, as ``(data, channels, log, offsets)``."""
        ends = self._total + np.cumsum(sizes)
        before = np.concatenate(([self._total], ends[:-1]))
        cuts = (np.flatnonzero(ends // _CHUNK_BYTES > before // _CHUNK_BYTES) + 1).tolist()
        self._total = int(ends[-1])
        done = []
        lo = 0
        for hi in cuts:
            self._keep(parts[lo:hi], sizes[lo:hi], channels[lo:hi], log[lo:hi])
            done.append(self._take())
            lo = hi
        if lo < len(parts):
            self._keep(parts[lo:], sizes[lo:], channels[lo:], log[lo:])
        return done

    def rest(self) -> tuple[bytes, np.ndarray, np.ndarray, np.ndarray] | None:
        """The messages since the last cut as a last chunk, or None if there are none."""
        return self._take() if self._parts else None

    def _keep(self, parts, sizes, channels, log) -> None:
        self._parts += parts
        self._sizes.append(sizes)
        self._channels.append(channels)
        self._log.append(log)

    def _take(self) -> tuple[bytes, np.ndarray, np.ndarray, np.ndarray]:
        sizes = np.concatenate(self._sizes)
        chunk = (b"".join(self._parts), np.concatenate(self._channels), np.concatenate(self._log),
                 np.concatenate(([0], np.cumsum(sizes)[:-1])))
        self._parts, self._sizes, self._channels, self._log = [], [], [], []
        return chunk


def _u64(value: int) -> bytes:
    return int(value).to_bytes(8, "little")


def _string(text: str) -> bytes:
    data = text.encode()
    return len(data).to_bytes(4, "little") + data


def _write_chunk(storage, data: bytes, channels: np.ndarray, log: np.ndarray, offsets: np.ndarray) -> None:
    """Append one MCAP Chunk of message records ``data`` (their channels, log times and
    offsets in it) and its MessageIndex records to rosbags' MCAP storage, and queue its
    ChunkIndex for the summary, as its ``close_chunk`` does."""
    start, end = int(log.min()), int(log.max())
    compressed = storage.compressor(data)
    body = (_u64(start) + _u64(end) + _u64(len(data)) + (0).to_bytes(4, "little") + _string(storage.compression)
            + _u64(len(compressed)) + compressed)
    bio = storage.bio
    chunk_start = bio.tell()
    bio.write(b"\x06" + _u64(len(body)) + body)
    chunk_end = bio.tell()
    index_offsets = []
    for cid in sorted(set(channels.tolist()), key=channels.tolist().index):
        mine = channels == cid
        entries = np.empty(int(mine.sum()), dtype=_INDEX_ENTRY)
        entries["log_time"], entries["offset"] = log[mine], offsets[mine]
        record = int(cid).to_bytes(2, "little") + (entries.nbytes).to_bytes(4, "little") + entries.tobytes()
        index_offsets.append((cid, bio.tell()))
        bio.write(b"\x07" + _u64(len(record)) + record)
    index = BytesIO()
    for value in (start, end, chunk_start, chunk_end - chunk_start):
        index.write(_u64(value))
    index.write((len(index_offsets) * 10).to_bytes(4, "little"))
    for cid, offset in index_offsets:
        index.write(int(cid).to_bytes(2, "little") + _u64(offset))
    index.write(_u64(bio.tell() - chunk_end) + _string(storage.compression) + _u64(len(compressed)) + _u64(len(data)))
    storage.chunks.append(index)


def run_schedule(config: dict, duration: float) -> Schedule:
    """The loop's schedule of a run folder's config: its ``schedule`` section, or (a
    folder written before runs recorded it) the one its block rates declare."""
    if "schedule" in config:
        return Schedule.from_dict(config["schedule"])
    return Schedule.from_config(config, duration)


class RunBag:
    """A run's bag (see the module docstring), written as the run's rows come: the plan
    topics first, then :meth:`add_rows` (any split of the rows gives the same bytes,
    :meth:`BagWriter.write_batches`), then :meth:`finish` with the run's events.
    :func:`write_run_bag` makes one from a run folder in one go; a command's output
    worker (:mod:`flatfloor.experiments.outputs`) from the loop's rows while it runs.

    Parameters
    ----------
    path : path
        The bag directory (an earlier bag there is replaced).
    config : dict
        The run folder's config (its ``schedule``, ``bag``, ``sensors`` and
        ``scenario``).
    trajectory : Trajectory, optional
        The plan tracked (``planned_trajectory``, ``planned_path``); its ``t0`` is the
        bag's sim time 0, else ``t0``.
    started_unix_ns : int, optional
        The run's start (``metrics.json`` ``started_unix_ns``), for the bag's epoch.
    duration : float
        The run's length (s), for a config without ``schedule`` (older folders).
    """

    def __init__(self, path: str | Path, config: dict, trajectory=None, *, t0: float = 0.0,
                 started_unix_ns: int | None = None, duration: float = 0.0) -> None:
        settings = _run_bag_settings(config, trajectory, t0, started_unix_ns, duration)
        self.t0, self.schedule, self.imu_var, self.epoch_ns, self.topics, self._name = settings
        self._key = _settings_key(settings)
        self.clock = codec.SimClock(self.t0, self.schedule.dt)
        self.rows = 0
        self._bag = BagWriter(path, topics=self.topics, epoch_ns=self.epoch_ns)
        try:
            if trajectory is not None:
                t0_ns = self.clock.t0_ns
                self._bag.write_message("planned_trajectory", t0_ns,
                                        codec.trajectory_message(trajectory, t0_ns, self._name))
                self._bag.write_message("planned_path", t0_ns, codec.path_message(trajectory, t0_ns))
        except BaseException:
            self.abort()
            raise

    @staticmethod
    def key_of(config: dict, trajectory=None, *, t0: float = 0.0, started_unix_ns: int | None = None,
               duration: float = 0.0) -> tuple:
        """:meth:`key` of the bag these arguments would make (nothing is written)."""
        return _settings_key(_run_bag_settings(config, trajectory, t0, started_unix_ns, duration))

    @property
    def path(self) -> Path:
        return self._bag.path

    def key(self) -> tuple:
        """What the bag's messages depend on besides the rows and the plan (its sim
        time 0, schedule, IMU variances, epoch, topics and the plan's name): two bags
        of the same rows and plan are the same bag when their keys are equal."""
        return self._key

    def add_rows(self, s: dict) -> None:
        """Write the next rows of the series ``s`` (run-folder keys; rows after those
        written so far)."""
        if len(s["t"]):
            self._bag.write_batches(series_batches(s, self.clock, self.schedule, self.imu_var))
            self.rows += len(s["t"])

    def finish(self, events: Sequence[dict] = ()) -> Path:
        """Write the run's ``events`` (``events.jsonl`` rows) on ``/rosout`` and close
        the bag; returns its path."""
        for event in events:
            ns = round(float(event["t"]) * 1e9)
            level = event.get("level", "info")
            self._bag.write_message("rosout", ns, codec.log_message(ns, level if level in codec.LOG_LEVELS else "info",
                                                                    str(event.get("node", "sim")),
                                                                    str(event["message"])))
        return self._bag.close()

    def abort(self) -> None:
        """Close and remove the unfinished bag."""
        try:
            self._bag.close()
        finally:
            shutil.rmtree(self._bag.path, ignore_errors=True)


def _run_bag_settings(config: dict, trajectory, t0: float, started_unix_ns: int | None, duration: float) -> tuple:
    """``(t0, schedule, imu variances, epoch ns, topics, plan name)`` of a run's bag
    (:class:`RunBag`)."""
    sensors = SensorConfig.from_dict(config.get("sensors"))
    return (trajectory.t0 if trajectory is not None else float(t0), run_schedule(config, duration),
            codec.imu_variances(sensors) if sensors.imu.enabled else (0.0, 0.0),
            BagOptions.from_config(config).epoch_ns(started_unix_ns), run_topics(imu=sensors.imu.enabled),
            str(config.get("scenario") or "plan"))


def _settings_key(settings: tuple) -> tuple:
    """:func:`_run_bag_settings` as plain comparable values (:meth:`RunBag.key`)."""
    t0, schedule, imu_var, epoch_ns, topics, name = settings
    return (float(t0), schedule.to_dict(), tuple(float(v) for v in imu_var), int(epoch_ns),
            tuple(t.key for t in topics), name)


def write_run_bag(run_dir: str | Path, *, progress: Callable[[float, float], None] | None = None) -> Path:
    """Convert a run folder's series and plan into ``RUN_DIR/bag`` (see the module
    docstring); returns the bag's path. ``progress(done_s, total_s)`` is called as the
    topics are written.

    The series topics are packed a topic at a time (:mod:`flatfloor.ros.cdr_batch`:
    the bytes rosbags' serializer writes for each message) and written row by row in
    the order a recording of the loop has them."""
    run = read_run(run_dir)
    s = run.series
    t = np.asarray(s["t"], dtype=float)
    trajectory = None
    if run.plan_path.is_file():
        from flatfloor.planning.protocol import Plan

        trajectory = Plan.load(run.plan_path).trajectory
    t0 = trajectory.t0 if trajectory is not None else (float(t[0]) if t.size else 0.0)
    total = float(t[-1] - t0) if t.size else 0.0
    bag = RunBag(Path(run_dir) / BAG_DIR, run.config, trajectory, t0=t0,
                 started_unix_ns=run.metrics.get("started_unix_ns"), duration=total)
    try:
        bag.add_rows(s)
        if progress is not None:
            progress(total, total)
        bag.finish(read_events(run_dir))
    except BaseException:
        bag.abort()
        raise
    record_outputs(run_dir, sorted((Path(run_dir) / BAG_DIR).iterdir()))
    return Path(run_dir) / BAG_DIR


def series_batches(s: dict, clock: codec.SimClock, schedule: Schedule,
                   imu_var: tuple[float, float] = (0.0, 0.0)) -> list[Batch]:
    """The series topics of a run's rows, in :data:`TOPICS` order: every row gives
    ``/clock``, the sensor topics, ``ground_truth/odom`` and ``wrench/floor``; a row
    where the IMU sampled (``imu_gyro`` finite) ``imu``, its covariances from
    ``imu_var`` (:func:`flatfloor.ros.codec.imu_variances`); a row
    with a finite estimate ``estimate`` and ``odom``; ``control`` at the controller's
    ticks and the two command topics at the modulator's (at every row when their
    period is not a multiple of the sensors')."""
    t = np.asarray(s["t"], dtype=float)
    ticks = np.rint((t - clock.t0) / clock.dt).astype(np.int64)
    ns = clock.t0_ns + ticks * clock.dt_ns
    p_meas, p_ctrl, p_mod = schedule.measure, schedule.control, schedule.modulate
    ctrl_rows = ticks % p_ctrl == 0 if p_ctrl % p_meas == 0 else np.ones(t.size, dtype=bool)
    mod_rows = ticks % p_mod == 0 if p_mod % p_meas == 0 else np.ones(t.size, dtype=bool)
    y, x_true = np.asarray(s["y_meas"], dtype=float), np.asarray(s["x_true"], dtype=float)
    out: list[Batch] = [
        ("clock", ns, codec.clock_payloads(ns)),
        *zip(("pose", "twist", "joint_states"), (ns,) * 3, codec.measurement_payloads(y, ns)),
        *_imu_batches(s, ns, imu_var),
        ("ground_truth", ns, codec.odometry_payloads(x_true, ns)),
        ("floor_wrench", ns, codec.floor_wrench_payloads(np.asarray(s["floor_wrench"], dtype=float), ns)),
    ]
    if "x_est" in s:
        x_est = np.asarray(s["x_est"], dtype=float)
        rows = np.all(np.isfinite(x_est), axis=1)
        d = s.get("disturbance_est")
        d = np.zeros((t.size, 3)) if d is None else np.asarray(d, dtype=float)
        out.append(("estimate", ns[rows], codec.estimate_payloads(x_est[rows], d[rows], ns[rows])))
        out.append(("odom", ns[rows], codec.odometry_payloads(x_est[rows], ns[rows])))
    if "u_cmd" in s:
        u = np.asarray(s["u_cmd"], dtype=float)
        rows = ctrl_rows & np.all(np.isfinite(u), axis=1)
        out.append(("control", ns[rows], codec.control_payloads(u[rows], ns[rows])))
    valves, wheel = codec.command_payloads(np.asarray(s["valves"], dtype=bool)[mod_rows],
                                           np.asarray(s["tau"], dtype=float)[mod_rows], ns[mod_rows])
    out += [("thrusters_command", ns[mod_rows], valves), ("wheel_command", ns[mod_rows], wheel)]
    return out


def _imu_batches(s: dict, ns: np.ndarray, imu_var: tuple[float, float]) -> list[Batch]:
    """``imu`` at the rows where the IMU sampled (none without an IMU series)."""
    if "imu_gyro" not in s:
        return []
    gyro, accel = np.asarray(s["imu_gyro"], dtype=float), np.asarray(s["imu_accel"], dtype=float)
    rows = np.isfinite(gyro)
    return [("imu", ns[rows], codec.imu_payloads(gyro[rows], accel[rows], ns[rows], imu_var))]


def read_events(run_dir: str | Path) -> list[dict]:
    """The events of ``RUN_DIR/events.jsonl`` (a run over nodes), or [] if none."""
    path = Path(run_dir) / "events.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]



