"""A campaign on a real multi-process Dask cluster on loopback (a ``dask scheduler`` and
two ``dask worker`` processes started here), with one worker killed mid-campaign."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from flatfloor.cli import main
from flatfloor.experiments.campaign import load_campaign, run_campaign

SRC = Path(__file__).parents[1] / "src"
TINY = {"waypoints": [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 2.0, "x": 0.55, "y": 1.5},
                      {"t": 4.0, "x": 0.6, "y": 1.5}]}


def _dask(*args: str, log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "dask", *args], env=env, stdout=log.open("wb"),
                            stderr=subprocess.STDOUT)


@pytest.fixture
def cluster(tmp_path):
    """``(address, {name: worker process})`` of a scheduler and workers wA, wB on 127.0.0.1."""
    from distributed import Client

    info = tmp_path / "scheduler.json"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                   "--scheduler-file", str(info), log=tmp_path / "scheduler.log")]
    workers = {}
    try:
        deadline = time.monotonic() + 120
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for name in ("wA", "wB"):
            workers[name] = _dask("worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                                  "--no-dashboard", "--name", name, "--memory-limit", "0",
                                  log=tmp_path / f"{name}.log")
            procs.append(workers[name])
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def _campaign(folder: Path, seeds: str) -> Path:
    (folder / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    path = folder / "campaign.yaml"
    path.write_text(yaml.safe_dump({"name": "tiny", "scenarios": ["tiny.yaml"], "floors": ["flat"],
                                    "seeds": seeds, "batch_size": 1, "criteria": ["diverged == 0"]}))
    return path


def test_a_worker_killed_mid_campaign_loses_nothing_and_its_tasks_are_retried(cluster, tmp_path):
    from distributed import Client

    address, workers = cluster
    campaign = load_campaign(_campaign(tmp_path, "0..5"))
    out = tmp_path / "out"
    seen: dict = {}
    with Client(address, timeout="60s") as client:
        names = {w["name"]: addr for addr, w in client.scheduler_info()["workers"].items()}

        def kill_once(p):
            if p.rows and "lost" not in seen:
                seen["lost"] = client.processing()[names["wA"]]
                seen["stored"] = {f.name: f.read_bytes() for f in (out / "batches").glob("*.json")}
                workers["wA"].kill()
                workers["wA"].wait(timeout=20)

        result = run_campaign(campaign, out, client=client, progress=kill_once)
    assert workers["wA"].returncode == -9
    assert seen["lost"], "wA was killed while it held campaign tasks"
    assert result.complete and result.passed and len(result.rows) == 6
    assert all(r["status"] == "ok" for r in result.rows)
    for name, data in seen["stored"].items():  # what was finished before the kill is kept as it was
        assert (out / "batches" / name).read_bytes() == data
    alone = run_campaign(campaign, tmp_path / "alone", workers=0)  # the same runs in this process
    keys = ("e_xy", "e_theta_deg", "openings", "impulse_Ns")
    assert [[r[k] for k in keys] for r in result.rows] == [[r[k] for k in keys] for r in alone.rows]

    # the command on the same cluster by address (one worker left): runs stored there are skipped
    path = _campaign(tmp_path, "0..7")
    assert main(["campaign", str(path), "--out", str(out), "--scheduler", address, "--no-report"]) == 0
    rows = json.loads((out / "summary.json").read_text())["groups"][0]
    assert rows["n"] == 8 and rows["failures"] == 0


def test_a_bad_scheduler_address_is_refused_before_running(tmp_path, capsys):
    path = _campaign(tmp_path, "0..1")
    assert main(["campaign", str(path), "--out", str(tmp_path / "out"), "--scheduler", "localhost:8786"]) == 2
    assert "--scheduler 'localhost:8786': expected a Dask scheduler address such as tcp://" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
