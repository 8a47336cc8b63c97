"""Every run writes a ROS 2 bag (MCAP) into its run folder; read back here with the
independent ``mcap`` reader: topics, types, message counts and time stamps."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags")
mcap_reader = pytest.importorskip("mcap.reader")

from flatfloor.experiments import resolve_config, run_experiment  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros.bag import write_run_bag  # noqa: E402
from flatfloor.ros.interfaces import TOPICS, resolve_name  # noqa: E402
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
    assert set(listed) == {resolve_name(spec.name) for spec in TOPICS}
    messages, summary = read_bag(bag / "bag.mcap")
    schemas = {s.name: s for s in summary.schemas.values()}
    for channel in summary.channels.values():
        spec = next(s for s in TOPICS if resolve_name(s.name) == channel.topic)
        assert channel.message_encoding == "cdr"
        assert schemas[spec.msgtype].encoding == "ros2msg"
        assert listed[channel.topic] == (spec.msgtype, len(messages.get(channel.topic, [])))
    assert meta["message_count"] == sum(len(v) for v in messages.values())


def test_bag_counts_and_stamps_follow_the_run_series(run_dir):
    with np.load(run_dir / "timeseries.npz") as z:
        t, valves, tau, y = z["t"], z["valves"], z["tau"], z["y_meas"]
    messages, _ = read_bag(run_dir / "bag" / "bag.mcap")
    stamps = np.rint(t * 1e9).astype(np.int64)
    for name in ("/clock", "/pose", "/twist", "/joint_states", "/ground_truth/odom", "/wrench/floor", "/estimate"):
        times = np.array([m[0] for m in messages[name]])
        assert np.array_equal(times, stamps), name  # one per measurement (100 Hz), at its sim time
    # the default preset modulates at 50 Hz: every other row; the controller likewise
    mod_rows = np.flatnonzero(np.rint(t / 1e-3).astype(int) % 20 == 0)
    cmd_times = np.array([m[0] for m in messages["/thrusters_command"]])
    assert np.array_equal(cmd_times, stamps[mod_rows])
    assert len(messages["/control"]) == len(mod_rows) == len(messages["/wrench/reaction_wheel"])
    assert [m[0] for m in messages["/planned_trajectory"]] == [0]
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
