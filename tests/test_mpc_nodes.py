"""The receding-horizon controller as a node: a lockstep run over nodes with
``controller.name=mpc`` is the in-process run, bit for bit (the node runs the same
tick functions), and reports the solver's statistics as the in-process run does."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import yaml

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

from flatfloor.cli import main  # noqa: E402
from flatfloor.planning.waypoints import circle  # noqa: E402
from flatfloor.ros.runner import DETERMINISTIC_METRICS  # noqa: E402

DOMAIN = 101 + (os.getpid() % 23) * 3  # 101..167: apart from tests/test_ros_nodes.py's 30..98

MPC = ["controller.name=mpc", "controller.rate_hz=10", "controller.disturbance_feedforward=true",
       "controller.time_budget_s=60"]
"""A budget no solve overruns: a fallback taken on wall time would make the runs differ."""


def test_lockstep_mpc_over_nodes_is_the_in_process_run(tmp_path, capsys):
    scenario = tmp_path / "arc.yaml"
    scenario.write_text(yaml.safe_dump({"waypoints": circle().to_dict()["waypoints"][:2], "scenario": "arc", "seed": 4}))
    sets = [arg for item in MPC for arg in ("--set", item)]
    assert main(["run", str(scenario), "--out", str(tmp_path / "inproc"), "--no-figures", *sets]) == 0
    code = main(["run", str(scenario), "--nodes", "--out", str(tmp_path / "nodes"), "--domain-id", str(DOMAIN),
                 "--no-figures", *sets])
    assert code == 0, capsys.readouterr().err
    with np.load(tmp_path / "inproc" / "timeseries.npz") as a, np.load(tmp_path / "nodes" / "timeseries.npz") as b:
        assert set(a.files) == set(b.files)
        for key in a.files:
            assert np.array_equal(a[key], b[key]), key
        assert np.any(a["u_cmd"] != 0)
    reference = json.loads((tmp_path / "inproc" / "metrics.json").read_text())
    nodes = json.loads((tmp_path / "nodes" / "metrics.json").read_text())
    for key in DETERMINISTIC_METRICS:
        assert nodes[key] == reference[key], key
    assert yaml.safe_load((tmp_path / "nodes" / "config.yaml").read_text())["controller"]["name"] == "mpc"
    for stats in (reference["controller_stats"], nodes["controller_stats"]):
        assert stats["solves"] == 51 and stats["fallbacks"] == 0  # 5 s at 10 Hz, both ends
