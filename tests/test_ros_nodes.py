"""Runs with every component in its own process, over DDS on loopback.

- a lockstep run over nodes is the in-process run, bit for bit (series, metrics, bag);
- killing the controller trips the simulator's fail-safe within the timeout, the bag
  recorded live holds everything up to then (and after), and a restarted controller
  resumes;
- ``flatfloor launch`` in real time: paced by the wall clock, the planner answers
  requests, Ctrl-C stops every node cleanly and leaves a readable bag.

Each test uses its own DDS domain (derived from the process id) so that concurrent
runs on the machine do not meet.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")
mcap_reader = pytest.importorskip("mcap.reader")

from flatfloor.cli import main  # noqa: E402
from flatfloor.experiments import resolve_config, run_experiment  # noqa: E402
from flatfloor.planning.waypoints import circle, line  # noqa: E402
from flatfloor.ros.dds import Participant, RosSettings  # noqa: E402
from flatfloor.ros.interfaces import topic  # noqa: E402
from flatfloor.ros.launch import NodeSpec  # noqa: E402
from flatfloor.ros.nodes.planner import PlanClient  # noqa: E402
from flatfloor.ros.runner import DETERMINISTIC_METRICS, run_nodes  # noqa: E402
from flatfloor.ros.typestore import typestore  # noqa: E402

DOMAIN = 30 + (os.getpid() % 23) * 3  # 30..98: below the ephemeral port range, as ROS 2 advises


def _scenario(n_waypoints: int, seed: int = 3) -> dict:
    """The first segments of the paper's circle (5 s each)."""
    return {"waypoints": circle().to_dict()["waypoints"][:n_waypoints], "scenario": "arc", "seed": seed}


def _read_bag(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out = defaultdict(list)
    with open(path, "rb") as fh:
        for _, channel, message in mcap_reader.make_reader(fh).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, bytes(message.data)))
    return out


def _events(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]


def _assert_same_messages(a: dict, b: dict) -> None:
    """The in-process bag ``a`` carries the node bag's (``b``) messages."""
    # The in-process bag is made from the run folder, which lacks the estimate's
    # covariance (zeros there) and names the plan after the scenario: those fields
    # aside, the wire carries the same messages, byte for byte, at the same times.
    store = typestore()
    partial = {"/estimate": ("flatfloor_msgs/msg/Estimate", "covariance"), "/odom": ("nav_msgs/msg/Odometry", None),
               "/planned_trajectory": ("flatfloor_msgs/msg/Trajectory", "name")}
    for name in a:
        if name not in partial:
            assert a[name] == b[name], name
            continue
        msgtype, skip = partial[name]
        assert [t for t, _ in a[name]] == [t for t, _ in b[name]], name
        for (_, da), (_, db) in zip(a[name], b[name]):
            ma, mb = store.deserialize_cdr(da, msgtype), store.deserialize_cdr(db, msgtype)
            if name == "/odom":  # covariances aside
                for m in (ma, mb):
                    m.pose.covariance = np.zeros(36)
                    m.twist.covariance = np.zeros(36)
            else:
                setattr(ma, skip, getattr(mb, skip))
            assert store.serialize_cdr(ma, msgtype) == store.serialize_cdr(mb, msgtype), name


def test_lockstep_run_over_nodes_is_the_in_process_run(tmp_path, capsys):
    scenario = tmp_path / "arc.yaml"
    scenario.write_text(yaml.safe_dump(_scenario(4)))
    epoch = 1_700_000_000_000_000_000  # one bag epoch for both, so that their record times compare
    reference = run_experiment(resolve_config(str(scenario), overrides={"bag": {"epoch": epoch}}), tmp_path / "inproc",
                               figures=False)
    code = main(["run", str(scenario), "--nodes", "--out", str(tmp_path / "nodes"), "--domain-id", str(DOMAIN),
                 "--no-figures", "--set", f"bag.epoch={epoch}"])
    assert code == 0, capsys.readouterr().err
    nodes = json.loads((tmp_path / "nodes" / "metrics.json").read_text())
    for key in DETERMINISTIC_METRICS:
        assert nodes[key] == reference.metrics[key], key
    assert nodes["failsafe_trips"] == 0 and nodes["nodes"] is True
    with np.load(tmp_path / "nodes" / "timeseries.npz") as z:
        for key, value in reference.loop.series.items():
            assert np.array_equal(z[key], value), key
    for name in ("config.yaml", "plan.json", "events.jsonl", "nodes/cyclonedds.xml", "nodes/sim.log"):
        assert (tmp_path / "nodes" / name).is_file(), name
    a, b = _read_bag(tmp_path / "inproc" / "bag" / "bag.mcap"), _read_bag(tmp_path / "nodes" / "bag" / "bag.mcap")
    assert set(a) | {"/rosout", "/tf", "/tf_static"} == set(b)  # the node bag is recorded off the wire
    _assert_same_messages(a, b)
    store = typestore()
    wire_cov = store.deserialize_cdr(b["/estimate"][-1][1], "flatfloor_msgs/msg/Estimate").covariance
    assert np.all(np.diag(wire_cov.reshape(7, 7)) > 0)  # the wire has the covariance the folder lacks
    assert [json.loads(line)["message"] for line in (tmp_path / "nodes" / "events.jsonl").read_text().splitlines()] \
        == ["run started", "run finished"]


def _in_process_and_over_nodes(tmp_path: Path, capsys, sets: list[str], domain: int, code: int = 0) -> tuple[dict, dict]:
    """Run three circle segments (seed 2) with ``sets`` in-process and over nodes in
    lockstep; both must exit ``code`` and log the same series, bit for bit. Returns
    their metrics (in-process, nodes)."""
    scenario = tmp_path / "arc.yaml"
    scenario.write_text(yaml.safe_dump(_scenario(3, seed=2)))
    assert main(["run", str(scenario), "--out", str(tmp_path / "inproc"), "--no-figures", *sets]) == code
    got = main(["run", str(scenario), "--nodes", "--out", str(tmp_path / "nodes"), "--domain-id", str(domain),
                "--no-figures", "--startup-timeout", "600", *sets])
    assert got == code, capsys.readouterr().err
    with np.load(tmp_path / "inproc" / "timeseries.npz") as a, np.load(tmp_path / "nodes" / "timeseries.npz") as b:
        for key in a.files:
            assert np.array_equal(a[key], b[key]), key
    inproc, nodes = (json.loads((tmp_path / run / "metrics.json").read_text()) for run in ("inproc", "nodes"))
    return inproc, nodes


def test_lockstep_run_over_nodes_with_a_fault_is_the_in_process_run(tmp_path, capsys):
    # The observer node hosts the detector; the health it declares reaches the allocator
    # and the modulator with the estimate and the input of that tick, as in-process.
    sets = ["--set", "bag.enabled=false", "--fault", "6:T5:stuck_open"]
    reference, nodes = _in_process_and_over_nodes(tmp_path, capsys, sets, DOMAIN + 1)
    (found,) = reference["faults_detected"]
    assert (found["thruster"], found["mode"]) == ("T5", "stuck_open")
    for key in (*DETERMINISTIC_METRICS, "faults_detected", "false_alarms", "faults_missed"):
        assert nodes[key] == reference[key], key
    kinds = [e.get("kind") for e in _events(tmp_path / "nodes")]
    assert "fault" in kinds and "fault_detected" in kinds


def test_lockstep_run_over_nodes_ends_in_the_in_process_safe_stop(tmp_path, capsys):
    # A duty limit below the 50 % the ESA layout needs makes a stuck-open T5 uncounterable:
    # the observer node decides the safe stop, the controller node holds, the simulator ends
    # the run at the hold's end, all as in-process, bit for bit.
    sets = ["--set", "bag.enabled=false", "--fault", "6:T5:stuck_open", "--set", "detector.max_counter_duty=0.3",
            "--set", "detector.safe_stop_hold_s=2"]
    reference, nodes = _in_process_and_over_nodes(tmp_path, capsys, sets, DOMAIN + 2, code=5)
    assert reference["status"] == nodes["status"] == "safe_stop"
    assert nodes["status_reason"] == reference["status_reason"]
    for key in (*DETERMINISTIC_METRICS, "faults_detected", "safe_stop", "duration_s"):
        assert nodes[key] == reference[key], key
    assert reference["duration_s"] < 14.0  # the run ended at the hold's end, before the plan's
    assert "safe_stop" in [e.get("kind") for e in _events(tmp_path / "nodes")]


def test_lockstep_run_over_nodes_with_health_checks_is_the_in_process_run(tmp_path, capsys):
    # The modulator node fires the same health-check test pulses at the same ticks: T1, stuck
    # closed at 3 s and first commanded by the tracker at 6.9 s, is found by a test pulse.
    sets = ["--set", "bag.enabled=false", "--set", "modulator.health_check_s=2", "--fault", "3:T1:stuck_closed"]
    reference, nodes = _in_process_and_over_nodes(tmp_path, capsys, sets, DOMAIN + 2)
    (found,) = reference["faults_detected"]
    assert (found["thruster"], found["mode"]) == ("T1", "stuck_closed") and found["delay_s"] < 2.5
    for key in (*DETERMINISTIC_METRICS, "faults_detected", "false_alarms", "faults_missed"):
        assert nodes[key] == reference[key], key


def test_lockstep_run_over_nodes_with_online_efficiency_is_the_in_process_run(tmp_path, capsys):
    # The tracked efficiencies the observer node's detector hands on (no fault declared) reach
    # the observer, the allocator and the modulator at the ticks they do in-process. A small
    # hysteresis makes it hand them on a few times in these 15 s (5 times in-process).
    sets = ["--set", "bag.enabled=false", "--set", "detector.online_efficiency=true",
            "--set", "detector.online_min_change=0.02"]
    reference, nodes = _in_process_and_over_nodes(tmp_path, capsys, sets, DOMAIN + 1)
    assert reference["faults_detected"] == [] and nodes["faults_detected"] == []
    for key in DETERMINISTIC_METRICS:
        assert nodes[key] == reference[key], key
    # ... and the option acted: without it the run is another.
    assert main(["run", str(tmp_path / "arc.yaml"), "--out", str(tmp_path / "off"), "--no-figures",
                 "--set", "bag.enabled=false"]) == 0
    with np.load(tmp_path / "inproc" / "timeseries.npz") as a, np.load(tmp_path / "off" / "timeseries.npz") as b:
        assert not np.array_equal(a["x_true"], b["x_true"])


MULTI_RATE = ["controller.rate_hz=25", "modulator.rate_hz=50", "sensors.rate_hz=125"]
"""A rate per block: controller ticks every 40, modulator every 20, mocap every 8 ticks,
so some event ticks are modulator-only and some rows fall between controller ticks."""


def test_multi_rate_lockstep_run_over_nodes_is_the_in_process_run(tmp_path, capsys):
    scenario = tmp_path / "arc.yaml"
    scenario.write_text(yaml.safe_dump(_scenario(2, seed=5)))
    epoch = 1_700_000_000_000_000_000  # one bag epoch for both, so that their record times compare
    sets = [arg for item in [*MULTI_RATE, f"bag.epoch={epoch}"] for arg in ("--set", item)]
    assert main(["run", str(scenario), "--out", str(tmp_path / "inproc"), "--no-figures", *sets]) == 0
    code = main(["run", str(scenario), "--nodes", "--out", str(tmp_path / "nodes"), "--domain-id", str(DOMAIN + 2),
                 "--no-figures", *sets])
    assert code == 0, capsys.readouterr().err
    inproc = yaml.safe_load((tmp_path / "inproc" / "config.yaml").read_text())["schedule"]
    assert inproc == yaml.safe_load((tmp_path / "nodes" / "config.yaml").read_text())["schedule"]
    assert (inproc["controller"]["period_ticks"], inproc["modulator"]["period_ticks"],
            inproc["sensors"]["period_ticks"]) == (40, 20, 8)
    with np.load(tmp_path / "inproc" / "timeseries.npz") as a, np.load(tmp_path / "nodes" / "timeseries.npz") as b:
        assert set(a.files) == set(b.files)
        assert len(a["t"]) == int(round(a["t"][-1] - a["t"][0], 9) * 125) + 1  # a row per mocap tick
        for key in a.files:
            assert np.array_equal(a[key], b[key]), key
        assert np.all(np.isfinite(b["x_est"])) and np.all(np.isfinite(b["u_cmd"]))
    reference = json.loads((tmp_path / "inproc" / "metrics.json").read_text())
    nodes = json.loads((tmp_path / "nodes" / "metrics.json").read_text())
    for key in DETERMINISTIC_METRICS:
        assert nodes[key] == reference[key], key
    a, b = _read_bag(tmp_path / "inproc" / "bag" / "bag.mcap"), _read_bag(tmp_path / "nodes" / "bag" / "bag.mcap")
    # The converted bag has a message per series row (mocap tick); the wire also has
    # /clock, /estimate and the commands at the modulator-only event ticks. The topics
    # of the mocap and controller ticks are the same, byte for byte:
    rows = ("/pose", "/twist", "/joint_states", "/ground_truth/odom", "/wrench/floor", "/control")
    _assert_same_messages({k: v for k, v in a.items() if k in rows}, b)
    assert len(b["/clock"]) > len(a["/clock"])
    # controller ticks (every 40) are mocap ticks (every 8): /control at 25 Hz, not at every row
    assert len(a["/control"]) == (len(a["/clock"]) - 1) // 5 + 1


def test_killing_the_controller_trips_the_failsafe_and_a_restarted_one_resumes(tmp_path):
    timeout = 0.3
    settings = RosSettings(domain_id=DOMAIN + 1, command_timeout_s=timeout, realtime_factor=2.0)
    nodes = [NodeSpec("planner", "planner"), NodeSpec("recorder", "recorder"), NodeSpec("observer", "observer"),
             NodeSpec("controller", "controller", respawn=True), NodeSpec("modulator", "modulator"),
             NodeSpec("sim", "sim", required=True)]
    progress = {"t": 0.0}

    def on_event(kind, node, text):
        if kind == "progress":
            progress["t"] = float(text.split()[0])

    def kill_the_controller(launcher):
        deadline = time.monotonic() + 60
        while progress["t"] < 3.0 and time.monotonic() < deadline:
            launcher.poll(0.01)
        progress["killed_at"] = time.time()
        launcher.kill("controller", signal.SIGKILL)

    out = tmp_path / "run"
    config = resolve_config(_scenario(5), overrides={"bag": {"epoch": "zero"}})  # bag times = sim times
    result = run_nodes(config, out, settings=settings, nodes=nodes, on_event=on_event,
                       figures=False, launcher_hook=kill_the_controller)
    events = _events(out)
    trip = next(e for e in events if e["message"].startswith("fail-safe"))
    resume = next(e for e in events if e["message"].startswith("commands resumed"))
    assert trip["level"] == "warn" and events[-1]["message"] == "run finished"
    assert 0.0 <= trip["wall"] - progress["killed_at"] <= timeout + 1.0  # tripped within the timeout
    assert 3.0 <= trip["t"] < resume["t"] < 20.0
    assert result.metrics["failsafe_trips"] == 1 and result.metrics["duration_s"] == 20.0
    with np.load(out / "timeseries.npz") as z:
        t, valves, u = z["t"], z["valves"], z["u_cmd"]
    down = (t > trip["t"]) & (t < resume["t"])
    assert not valves[down].any()  # all valves closed while the controller was down
    # no input from the dead controller (its successor needs > 0.25 s of wall time to start)
    assert np.isnan(u[(t > trip["t"]) & (t < trip["t"] + 0.5)]).all() and not np.isnan(u[t <= trip["t"] - 0.3]).any()
    # The bag was recorded live off DDS: everything up to the kill, the fail-safe, the rest.
    bag = _read_bag(out / "bag" / "bag.mcap")
    store = typestore()
    control = np.array([stamp for stamp, _ in bag["/control"]])
    steps = np.diff(control)
    assert control[0] == 0 and set(steps[control[:-1] < trip["t"] * 1e9 - 0.3e9]) == {20_000_000}
    assert steps.max() > 0.5e9 and control[-1] == 20_000_000_000  # a gap while down, then to the end
    clock = [stamp for stamp, _ in bag["/clock"]]
    assert clock == sorted(set(clock)) and len(clock) == 2001 and len(bag["/pose"]) == 2001
    # every modulator tick while down has the simulator's all-closed command on the wire
    # (a late command of the restarted controller's chain may be there too, not applied)
    closed = {stamp for stamp, data in bag["/thrusters_command"]
              if not store.deserialize_cdr(data, "flatfloor_msgs/msg/ThrusterCommand").valves.any()}
    down_ticks = {stamp for stamp, _ in bag["/thrusters_command"] if trip["t"] * 1e9 <= stamp < resume["t"] * 1e9}
    assert down_ticks and down_ticks <= closed
    logs = [store.deserialize_cdr(data, "rcl_interfaces/msg/Log") for _, data in bag["/rosout"]]
    assert any(log.level == 30 and "fail-safe" in log.msg for log in logs)
    assert sum("controller ready" in log.msg for log in logs) == 2  # started, then restarted
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == sum(len(v) for v in bag.values())


def test_launch_runs_in_real_time_serves_plans_and_stops_cleanly_on_ctrl_c(tmp_path):
    launch = tmp_path / "launch.yaml"
    launch.write_text(yaml.safe_dump({
        "config": _scenario(4), "out": "run",
        "ros": {"domain_id": DOMAIN + 2, "mode": "realtime", "command_timeout_s": 1.0},
        "nodes": ["planner", "recorder", "observer", "controller", "modulator", "sim"],
    }))
    proc = subprocess.Popen([sys.executable, "-m", "flatfloor", "launch", str(launch), "--quiet", "--no-figures"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        participant = Participant("test-client", RosSettings(domain_id=DOMAIN + 2))
        client = PlanClient(participant)
        reply = client.call(line(duration=20.0), timeout_s=60)
        assert reply.success and reply.trajectory.duration == 20.0
        bad = client.call(line(start=(50.0, 50.0)), timeout_s=30)
        assert not bad.success and "waypoint" in bad.message
        clock = participant.subscription(topic("clock"))
        deadline = time.monotonic() + 60
        while not clock.take() and time.monotonic() < deadline:  # the simulator has started
            participant.wait(0.1)
        time.sleep(2.0)  # real time: about two sim seconds
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    pids = [int(p) for p in re.findall(r"starting \(pid (\d+)\)", stderr)]
    assert len(pids) == 6
    for pid in pids:  # every node has exited
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()
    run = tmp_path / "run"
    events = _events(run)
    stopped = next(e for e in events if e["message"].startswith("run stopped"))
    started = next(e for e in events if e["message"] == "run started")
    wall, sim = stopped["wall"] - started["wall"], stopped["t"] - started["t"]
    assert sim > 0.5 and abs(wall - sim) < 0.25 * sim + 0.2  # paced by the wall clock
    with np.load(run / "timeseries.npz") as z:
        assert abs(z["t"][-1] - stopped["t"]) < 0.011
    bag = _read_bag(run / "bag" / "bag.mcap")  # closed cleanly by the recorder: readable
    assert len(bag["/pose"]) >= int(sim * 100) - 1 and bag["/planned_trajectory"]
    assert (run / "bag" / "metadata.yaml").is_file()


def test_node_command_prints_the_dds_config_and_names_missing_options(capsys):
    assert main(["node", "dds-config", "--domain-id", "5"]) == 0
    assert '<NetworkInterface address="127.0.0.1"/>' in capsys.readouterr().out
    assert main(["node", "sim"]) == 2
    assert "--config is required" in capsys.readouterr().err
    assert main(["node", "sim", "--config", "circle", "--cpus", "0,x"]) == 2
    assert "--cpus '0,x'" in capsys.readouterr().err
