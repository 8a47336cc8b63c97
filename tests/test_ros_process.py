"""The node processes of a launch live and die with it:

- SIGTERM or SIGKILL to ``flatfloor run --nodes`` leaves no process behind after 2 s;
- a node that dies while the launch starts fails it within seconds, naming the node
  and its exit code (no wait for the start-up timeout);
- ``--interface nosuch0`` is one clean error before any node starts.

Short runs: two 5 s segments of the paper's circle.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

from flatfloor.cli import main  # noqa: E402
from flatfloor.experiments import resolve_config  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros.dds import RosSettings  # noqa: E402
from flatfloor.ros.launch import LaunchError  # noqa: E402
from flatfloor.ros.runner import run_nodes  # noqa: E402

DOMAIN = 32 + (os.getpid() % 23) * 3  # 32..98, apart from the other test modules' domains


def _scenario(tmp_path: Path) -> Path:
    path = tmp_path / "arc2.yaml"
    path.write_text(yaml.safe_dump({"waypoints": circle().to_dict()["waypoints"][:2], "scenario": "arc", "seed": 3}))
    return path


def _gone(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    try:
        return "zombie" in status.read_text()
    except FileNotFoundError:
        return True


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGKILL, -9)], ids=["sigterm", "sigkill"])
def test_a_signal_to_run_nodes_leaves_no_process_after_two_seconds(tmp_path, sig, code):
    """SIGTERM: the launcher stops its nodes; SIGKILL: the kernel tells them (parent-death signal)."""
    cmd = [sys.executable, "-m", "flatfloor", "run", str(_scenario(tmp_path)), "--nodes", "--no-figures",
           "--out", str(tmp_path / "run")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    pids: list[int] = []
    sim_ready = threading.Event()

    def read() -> None:
        for line in proc.stderr:
            pids.extend(int(p) for p in re.findall(r"starting \(pid (\d+)\)", line))
            if "sim: ready" in line:
                sim_ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert sim_ready.wait(240), "the simulator never became ready"
        assert len(pids) == 6
        proc.send_signal(sig)
        sent = time.monotonic()
        proc.wait(timeout=10)
        while time.monotonic() - sent < 2.0 and not all(_gone(p) for p in pids):
            time.sleep(0.05)
        assert all(_gone(p) for p in pids), [p for p in pids if not _gone(p)]
        assert time.monotonic() - sent <= 2.2
        assert proc.returncode == code
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        for pid in pids:
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)


def test_a_node_killed_while_the_launch_starts_fails_it_fast_by_name(tmp_path):
    killed: dict = {}
    box: dict = {}

    def on_event(kind, node, text):
        # the simulator is up and waits for its first command: the controller dies
        if kind == "state" and node == "sim" and text.startswith("ready") and "at" not in killed:
            os.kill(box["launcher"].procs["controller"].pid, signal.SIGKILL)
            killed["at"] = time.monotonic()

    with pytest.raises(LaunchError, match=r"node controller exited with code -9 while the launch was starting"):
        run_nodes(resolve_config(str(_scenario(tmp_path))), tmp_path / "run", figures=False,
                  settings=RosSettings(domain_id=DOMAIN, startup_timeout_s=120.0), on_event=on_event,
                  on_launcher=lambda launcher: box.__setitem__("launcher", launcher))
    assert time.monotonic() - killed["at"] < 8.0  # detected and stopped; not the 120 s start-up timeout
    assert all(not p.alive for p in box["launcher"].procs.values())


def test_an_unknown_interface_fails_before_any_node_starts(tmp_path, capsys):
    code = main(["run", str(_scenario(tmp_path)), "--nodes", "--interface", "nosuch0", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "ros.interface 'nosuch0'" in err and "no such network interface" in err
    assert "Traceback" not in err and "starting" not in err and not (tmp_path / "r" / "nodes").exists()
