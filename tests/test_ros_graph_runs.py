"""Whole runs over nodes as private, guarded ROS 2 graphs:

- two default ``run --nodes`` at once (private domains) each give their in-process
  run, bit for bit: series and metrics;
- a run's graph as an independent Cyclone reader sees it: every node on
  ``ros_discovery_info`` with USER_DATA ``enclave=/;``, ``/tf`` and ``/tf_static``;
  and a publisher from outside the run on its valve topic is refused: the run fails,
  naming the participant and the topic.

Short runs: two 5 s segments of the paper's circle.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from flatfloor.experiments import resolve_config, run_experiment  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros import graph  # noqa: E402
from flatfloor.ros.dds import Participant, RosSettings  # noqa: E402
from flatfloor.ros.interfaces import topic  # noqa: E402
from flatfloor.ros.launch import DEFAULT_NODES, ForeignPublisherError  # noqa: E402
from flatfloor.ros.msgs import GRAPH_IDL_TYPES, IDL_TYPES  # noqa: E402
from flatfloor.ros.runner import DETERMINISTIC_METRICS, run_nodes  # noqa: E402

DOMAIN = 33 + (os.getpid() % 22) * 3  # 33..96, apart from the other test modules' domains


def _scenario(tmp_path: Path, seed: int) -> Path:
    path = tmp_path / f"arc2-{seed}.yaml"
    path.write_text(yaml.safe_dump({"waypoints": circle().to_dict()["waypoints"][:2], "scenario": "arc",
                                    "seed": seed}))
    return path


def test_two_concurrent_default_node_runs_each_give_their_in_process_run(tmp_path):
    seeds = (0, 1)
    procs = {seed: subprocess.Popen(
        [sys.executable, "-m", "flatfloor", "run", str(_scenario(tmp_path, seed)), "--nodes", "--no-figures",
         "--out", str(tmp_path / f"nodes{seed}")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True) for seed in seeds}
    try:
        references = {seed: run_experiment(resolve_config(str(_scenario(tmp_path, seed))), tmp_path / f"inproc{seed}",
                                           figures=False) for seed in seeds}
        outputs = {seed: proc.communicate(timeout=600) for seed, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    domains = set()
    for seed, proc in procs.items():
        assert proc.returncode == 0, outputs[seed][1][-3000:]
        domains |= {int(d) for d in re.findall(r"DDS domain (\d+) \(private\)", outputs[seed][1])}
    assert len(domains) == 2  # each run on a domain of its own
    series = {}
    for seed in seeds:
        out, ref = tmp_path / f"nodes{seed}", references[seed]
        metrics = json.loads((out / "metrics.json").read_text())
        for key in DETERMINISTIC_METRICS:
            assert metrics[key] == ref.metrics[key], (seed, key)
        with np.load(out / "timeseries.npz") as z:
            series[seed] = {key: z[key].copy() for key in z.files}
        for key, value in ref.loop.series.items():
            assert np.array_equal(series[seed][key], value), (seed, key)
    assert not np.array_equal(series[0]["y_meas"], series[1]["y_meas"])  # different seeds: different runs


def _reader(dp, name: str, msgtype: str, *, latched: bool):
    types = {**IDL_TYPES, **GRAPH_IDL_TYPES}
    qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
              Policy.Durability.TransientLocal if latched else Policy.Durability.Volatile, Policy.History.KeepAll)
    return DataReader(dp, Topic(dp, name, types[msgtype]), qos=qos)


def test_a_runs_graph_is_visible_and_a_foreign_publisher_is_refused(tmp_path):
    seen: dict = {}

    def look_and_intrude(launcher):
        # An independent participant on the run's domain (raw Cyclone, no flatfloor node).
        dp = DomainParticipant(launcher.settings.domain_id)
        infos = _reader(dp, graph.DISCOVERY_TOPIC, graph.DISCOVERY_TYPE, latched=True)
        static = _reader(dp, "rt/tf_static", "tf2_msgs/msg/TFMessage", latched=True)
        tf = _reader(dp, "rt/tf", "tf2_msgs/msg/TFMessage", latched=False)
        participants = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
        nodes: dict = {}
        user_data: dict = {}
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (set(DEFAULT_NODES) <= set(nodes) and seen.get("tf")):
            for info in infos.take(N=64):
                for node in info.node_entities_info_seq:
                    nodes[node.node_name] = (bytes(info.gid.data), node)
            for s in participants.take(N=64):
                if s.qos is not None and Policy.Userdata in s.qos:
                    user_data[s.key.bytes] = s.qos[Policy.Userdata].data
            seen.setdefault("static", []).extend(static.take(N=8))
            seen.setdefault("tf", []).extend(tf.take(N=64))
            time.sleep(0.05)
        seen["nodes"], seen["user_data"] = nodes, user_data
        # Now someone outside the run writes valve commands.
        seen["intruder"] = Participant("intruder", RosSettings(domain_id=launcher.settings.domain_id))
        seen["intruder_pub"] = seen["intruder"].publisher(topic("thrusters_command"))

    with pytest.raises(ForeignPublisherError, match=r"participant .* publishes on rt/thrusters_command") as err:
        run_nodes(resolve_config(str(_scenario(tmp_path, 3))), tmp_path / "run", figures=False,
                  settings=RosSettings(domain_id=DOMAIN), launcher_hook=look_and_intrude)
    intruder_guid = seen["intruder"].dp.guid
    assert str(intruder_guid) in str(err.value) and "enclave=/;" in str(err.value)
    nodes, user_data = seen["nodes"], seen["user_data"]
    assert set(DEFAULT_NODES) <= set(nodes)
    for name in DEFAULT_NODES:
        gid, node = nodes[name]
        assert node.node_namespace == "/" and node.writer_gid_seq  # every node writes (at least /rosout)
        assert graph.parse_user_data(user_data[gid])["enclave"] == "/"
    assert len(nodes["sim"][1].reader_gid_seq) >= 5 and len(nodes["recorder"][1].reader_gid_seq) >= 16
    (static,) = seen["static"]
    frames = {(t.header.frame_id, t.child_frame_id) for t in static.transforms}
    assert ("base_link", "thruster_0") in frames and ("base_link", "reaction_wheel") in frames
    moving = seen["tf"][-1].transforms[0]
    assert (moving.header.frame_id, moving.child_frame_id) == ("world", "base_link")
