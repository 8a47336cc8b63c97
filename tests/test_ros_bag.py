"""Every run writes a ROS 2 bag (MCAP, zstd chunks) into its run folder; read back here
with the independent ``mcap`` reader and with rosbags' reader: topics, types, message
counts, time stamps, compression, the bag's epoch and ``--no-bag``."""

from __future__ import annotations

import json
import time
from collections import defaultdict

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags")
mcap_reader = pytest.importorskip("mcap.reader")

from flatfloor.experiments import resolve_config, run_experiment  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros.bag import write_run_bag  # noqa: E402
from flatfloor.ros.interfaces import TOPICS, resolve_name, run_topics  # noqa: E402
from flatfloor.ros.typestore import typestore  # noqa: E402


def _scenario(n_waypoints: int = 3, **extra) -> dict:
    """The first segments of the paper's circle (5 s each), a short closed-loop run."""
    return {"waypoints": circle().to_dict()["waypoints"][:n_waypoints], "scenario": "arc", "seed": 4, **extra}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("inproc") / "run"
    run_experiment(resolve_config(_scenario()), out, figures=False)
    return out


def read_bag(path):
    """``{topic: [(log_time, schema_name, data), ...]}`` and the summary, with mcap."""
    messages = defaultdict(list)
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            messages[channel.topic].append((message.log_time, schema.name, message.data))
    return messages, summary


def test_in_process_run_writes_a_ros2_bag_with_every_topic(run_dir):
    bag = run_dir / "bag"
    assert (bag / "metadata.yaml").is_file() and (bag / "bag.mcap").is_file()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    listed = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in meta["topics_with_message_count"]}
    assert set(listed) == {resolve_name(spec.name) for spec in run_topics(imu=False)}  # no IMU: no /imu
    messages, summary = read_bag(bag / "bag.mcap")
    schemas = {s.name: s for s in summary.schemas.values()}
    for channel in summary.channels.values():
        spec = next(s for s in TOPICS if resolve_name(s.name) == channel.topic)
        assert channel.message_encoding == "cdr"
        assert schemas[spec.msgtype].encoding == "ros2msg"
        assert listed[channel.topic] == (spec.msgtype, len(messages.get(channel.topic, [])))
    assert meta["message_count"] == sum(len(v) for v in messages.values())


def _epoch(run_dir) -> int:
    return json.loads((run_dir / "metrics.json").read_text())["started_unix_ns"]


def test_bag_counts_and_stamps_follow_the_run_series(run_dir):
    with np.load(run_dir / "timeseries.npz") as z:
        t, valves, tau, y = z["t"], z["valves"], z["tau"], z["y_meas"]
    messages, _ = read_bag(run_dir / "bag" / "bag.mcap")
    stamps = np.rint(t * 1e9).astype(np.int64)
    epoch = _epoch(run_dir)
    for name in ("/clock", "/pose", "/twist", "/joint_states", "/ground_truth/odom", "/wrench/floor", "/estimate"):
        times = np.array([m[0] for m in messages[name]]) - epoch
        assert np.array_equal(times, stamps), name  # one per measurement (100 Hz), at its sim time after the epoch
    # the default preset modulates at 50 Hz: every other row; the controller likewise
    mod_rows = np.flatnonzero(np.rint(t / 1e-3).astype(int) % 20 == 0)
    cmd_times = np.array([m[0] for m in messages["/thrusters_command"]]) - epoch
    assert np.array_equal(cmd_times, stamps[mod_rows])
    assert len(messages["/control"]) == len(mod_rows) == len(messages["/wrench/reaction_wheel"])
    assert [m[0] - epoch for m in messages["/planned_trajectory"]] == [0]
    store = typestore()
    for row, (_stamp, schema, data) in zip(mod_rows, messages["/thrusters_command"]):
        assert np.array_equal(store.deserialize_cdr(data, schema).valves, valves[row])
    wheel = [store.deserialize_cdr(d, s).wrench.torque.z for _, s, d in messages["/wrench/reaction_wheel"]]
    assert np.array_equal(wheel, tau[mod_rows])
    poses = [store.deserialize_cdr(d, s).pose.position for _, s, d in messages["/pose"]]
    assert np.array_equal([[p.x, p.y] for p in poses], y[:, :2])
    clock = store.deserialize_cdr(messages["/clock"][-1][2], "rosgraph_msgs/msg/Clock").clock
    assert clock.sec * 10**9 + clock.nanosec == stamps[-1]


def test_bag_is_rewritten_from_the_run_folder(run_dir):
    first, _ = read_bag(run_dir / "bag" / "bag.mcap")
    write_run_bag(run_dir)  # replaces the bag, same content
    second, _ = read_bag(run_dir / "bag" / "bag.mcap")
    assert first == second


def test_bag_chunks_are_zstd_compressed_and_readable_by_rosbags(run_dir):
    mcap = run_dir / "bag" / "bag.mcap"
    with open(mcap, "rb") as fh:
        summary = mcap_reader.make_reader(fh).get_summary()
    chunks = list(summary.chunk_indexes)
    assert chunks and {c.compression for c in chunks} == {"zstd"}
    raw = sum(c.uncompressed_size for c in chunks)
    assert sum(c.compressed_size for c in chunks) < raw / 3  # the series compress well
    from rosbags.highlevel import AnyReader

    messages, _ = read_bag(mcap)
    with AnyReader([run_dir / "bag"], default_typestore=typestore()) as reader:
        counts = defaultdict(int)
        poses, stamps = [], []
        for connection, stamp, data in reader.messages():
            counts[connection.topic] += 1
            if connection.topic == "/pose":
                poses.append(reader.deserialize(data, connection.msgtype).pose.position.x)
                stamps.append(stamp)
    assert dict(counts) == {k: len(v) for k, v in messages.items()}
    assert stamps == [m[0] for m in messages["/pose"]]
    with np.load(run_dir / "timeseries.npz") as z:
        assert np.array_equal(poses, z["y_meas"][:, 0])


def test_bag_time_starts_at_the_runs_wall_clock_start_or_a_configured_epoch(run_dir, tmp_path):
    epoch = _epoch(run_dir)
    assert abs(epoch - time.time_ns()) < 3600e9  # this run's start, not 1970
    messages, _ = read_bag(run_dir / "bag" / "bag.mcap")
    assert min(m[0] for v in messages.values() for m in v) == epoch
    clock = typestore().deserialize_cdr(messages["/clock"][0][2], "rosgraph_msgs/msg/Clock").clock
    assert clock.sec == 0 and clock.nanosec == 0  # header stamps stay sim time
    out = tmp_path / "zero"
    run_experiment(resolve_config(_scenario(2, bag={"epoch": 5_000_000_000})), out, figures=False)
    first, _ = read_bag(out / "bag" / "bag.mcap")
    assert min(m[0] for v in first.values() for m in v) == 5_000_000_000


def test_no_bag_turns_the_bag_off(tmp_path):
    from flatfloor.cli import main
    from flatfloor.io.runfolder import read_run

    out = tmp_path / "nobag"
    scenario = tmp_path / "arc.yaml"
    scenario.write_text(yaml.safe_dump(_scenario(2)))
    assert main(["run", str(scenario), "--out", str(out), "--no-bag", "--no-figures"]) == 0
    assert not (out / "bag").exists()
    assert read_run(out).config["bag"]["enabled"] is False


def test_bad_bag_options_are_refused_by_field():
    from flatfloor.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"bag.epoch must be 'start', 'zero' or a non-negative integer"):
        run_experiment(resolve_config(_scenario(2, bag={"epoch": "yesterday"})), None)
    with pytest.raises(ConfigError, match=r"bag: unknown key\(s\) \['compress'\]"):
        run_experiment(resolve_config(_scenario(2, bag={"compress": True})), None)


def test_every_bag_message_decodes_with_mcap_ros2_as_with_rosbags(run_dir):
    decoder = pytest.importorskip("mcap_ros2.decoder")
    store = typestore()
    factory = decoder.DecoderFactory()
    counts: dict[str, int] = defaultdict(int)
    with open(run_dir / "bag" / "bag.mcap", "rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[factory])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            ours = store.deserialize_cdr(message.data, schema.name)
            header = getattr(decoded, "header", None)
            if header is not None:  # the same stamp through both decoders
                assert (header.stamp.sec, header.stamp.nanosec) == (ours.header.stamp.sec, ours.header.stamp.nanosec)
            if channel.topic == "/ground_truth/odom":
                assert decoded.pose.pose.position.x == ours.pose.pose.position.x
                assert decoded.twist.twist.linear.y == ours.twist.twist.linear.y
            counts[channel.topic] += 1
    assert counts["/clock"] == counts["/pose"] > 0 and counts["/thrusters_command"] > 0
